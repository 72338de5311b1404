//! The robot on a map it builds as it goes: in mapping mode, with no map at first, the
//! chair plans through what it has seen and reaches a goal behind it. (A chair given only
//! a grid that a mapping drive built, the survey's, drives on it in every corridor test:
//! `navigation::autonomous_from_start_to_end_without_a_collision` checks the survey too.)

use crate::support;

use conav_protocol::{EventKind, Mode};
use conav_robot::NodeConfig;
use conav_sim::{resolve, Harness, SimConfig};
use support::{chair, goto, mode, reached, Script};

#[test]
fn in_mapping_mode_the_chair_plans_through_what_it_has_seen() {
    use conav_protocol::SlamMode;
    use conav_sim::harness::MapSource;
    let corridor = resolve("corridor").unwrap();
    let mut h = Harness::build(
        &corridor,
        chair("mapping"),
        53,
        SimConfig::default(),
        NodeConfig::default(),
        MapSource::Mapping,
    );
    // No map at first: a goal is refused until the first revolutions are in.
    let first = h.step(vec![goto("training")]);
    assert!(first
        .events
        .iter()
        .any(|e| e.kind == EventKind::ModeRefused));
    let (mut grids, mut modes) = (0, Vec::new());
    // The rider turns the chair round on the spot once (the seat hides what is behind),
    // then asks for the training area behind it.
    let script = Script::new()
        .joy(1.0, 13.0, 0.0, 0.6)
        .at(14.0, mode(Mode::Autonomous))
        .at(14.0, goto("training"));
    let mut r = support::Run::default();
    while h.sim.time_s() < 50.0 && r.done_at.is_none() {
        let out = h.step(script.due(h.sim.time_s(), h.period_s()));
        grids += usize::from(out.map.is_some());
        modes.extend(out.pose.as_ref().map(|p| p.slam));
        if reached(&out) {
            r.done_at = Some(h.sim.time_s());
        }
        r.events.extend(out.events);
    }
    assert!(
        r.done_at.is_some(),
        "reached the training area: {:?}",
        r.events
    );
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
    assert!(
        grids >= 5,
        "the growing map is published as it is adopted: {grids}"
    );
    assert!(modes.iter().all(|m| *m == SlamMode::Mapping));
    let p = h.truth().pose;
    assert!((p.x + 3.5).abs() < 0.4 && p.y.abs() < 0.4, "{p:?}");
}
