//! Manual driving in the corridor: the joystick drives, the seed reaches the sensors, the
//! odometry tracks the truth without seeing it, the collision monitor stops short of a post.

use crate::support;

use conav_protocol::EventKind;
use conav_sim::geometry::Outline;
use conav_sim::mapping::on_survey;
use conav_sim::resolve;
use support::{chair, run, Script};

/// Forward at 0.8, a left bend from 2 s to 3.2 s, then the stick let go at 5 s (the
/// watchdog stops the chair).
fn bend() -> Script {
    Script::new()
        .joy(0.0, 2.0, 0.8, 0.0)
        .joy(2.0, 3.2, 0.8, 0.5)
        .joy(3.2, 5.0, 0.8, 0.0)
}

/// The true and the estimated trajectory of the bend.
fn trajectories(seed: u64) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let mut h = on_survey(&resolve("corridor").unwrap(), chair("t"), seed);
    let script = bend();
    (0..400)
        .map(|_| {
            let t = h.sim.time_s();
            let odom = h.step(script.due(t, h.period_s())).odom.pose;
            let truth = h.truth().pose;
            (
                [truth.x, truth.y, truth.theta],
                [odom.x, odom.y, odom.theta],
            )
        })
        .unzip()
}

#[test]
fn same_seed_same_trajectory() {
    let (truth, odom) = trajectories(42);
    let (truth_again, odom_again) = trajectories(42);
    assert_eq!(truth, truth_again);
    assert_eq!(odom, odom_again);
    assert!(
        truth.last().unwrap()[0] > 2.0,
        "the chair drove: {:?}",
        truth.last()
    );
    // Manual driving is open loop, so only the estimate sees the sensor noise.
    assert_ne!(odom, trajectories(43).1, "the seed reaches the sensors");
}

#[test]
fn odometry_tracks_truth_without_seeing_it() {
    let mut h = on_survey(&resolve("corridor").unwrap(), chair("t"), 1);
    let script = bend();
    let mut odom = None;
    for _ in 0..300 {
        let t = h.sim.time_s();
        odom = Some(h.step(script.due(t, h.period_s())).odom.pose);
    }
    let odom = odom.unwrap();
    let truth = h.truth().pose;
    // The chair starts at the map origin, so odom and map agree up to drift.
    let err = (odom.x - truth.x).hypot(odom.y - truth.y);
    assert!(err < 0.1 && truth.x > 2.0, "odom {odom:?} truth {truth:?}");
}

#[test]
fn manual_follows_the_joystick() {
    let mut h = on_survey(&resolve("corridor").unwrap(), chair("m"), 13);
    let script = Script::new()
        .joy(0.0, 3.0, 0.5, 0.0)
        .joy(3.0, 6.0, 0.0, 0.6);
    let r = run(&mut h, &script, 6.0, |_| false);
    assert!(r.collisions().is_empty());
    let (at3, at6) = (r.at(3.0), r.at(6.0));
    assert!(
        at3.x > 0.8 && at3.y.abs() < 0.05,
        "drove straight ahead: {at3:?}"
    );
    assert!(
        at6.theta > at3.theta + 1.0,
        "turned left on the spot: {at6:?}"
    );
    assert!((at6.x - at3.x).abs() < 0.3, "stopped, then turned in place");
}

#[test]
fn the_collision_monitor_stops_a_manual_rider_short_of_the_post() {
    let mut h = on_survey(&resolve("corridor").unwrap(), chair("t"), 5);
    h.sim.add_obstacle(
        "post",
        Outline::Circle {
            center: [2.5, 0.0],
            radius: 0.2,
        },
        [0.0, 1.0],
    );
    let r = run(&mut h, &Script::new().joy(0.0, 8.0, 0.5, 0.0), 8.0, |_| {
        false
    });
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
    assert!(r.kinds().contains(&EventKind::SafetyStop));
    let gap = 2.5 - 0.2 - 0.435 - h.truth().pose.x;
    assert!(gap > 0.0 && gap < 0.3, "stopped {gap:.2} m short");
}
