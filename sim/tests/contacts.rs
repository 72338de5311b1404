//! The simulator's contacts, with the drive commanded directly (past the node).

use conav_sim::geometry::Outline;
use conav_sim::{resolve, Sim, SimConfig};

#[test]
fn driving_into_a_post_is_one_collision_and_the_chair_stops_at_it() {
    // The drive is commanded directly, past the node and its collision monitor (which
    // would stop the chair short of the post), to test the simulator's contacts.
    use conav_robot::hal::Drive;
    let corridor = resolve("corridor").unwrap();
    let mut sim = Sim::new(&corridor, SimConfig::default(), 5);
    sim.add_obstacle(
        "post",
        Outline::Circle {
            center: [1.5, 0.0],
            radius: 0.2,
        },
        [0.0, 1.0],
    );
    let mut events = Vec::new();
    for _ in 0..1200 {
        sim.send(conav_protocol::Twist2::new(0.5, 0.0));
        sim.step();
        events.extend(sim.take_events());
    }
    assert_eq!(events.len(), 1, "{events:?}");
    assert!(events[0].message.contains("post"));
    let x = sim.pose().x;
    assert!(x < 1.5 - 0.2 - 0.435 + 0.01 && x > 0.8, "{x}");
    assert_eq!(sim.collisions(), 1);
}
