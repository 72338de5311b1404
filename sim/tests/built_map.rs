//! The robot on a map it built itself: a mapping drive of the corridor builds the grid from
//! the robot's own scans; a fresh chair given only that grid (and the named destinations)
//! drives autonomously from `start` to `end` on it without touching anything.

use crate::support;

use conav_protocol::{EventKind, Mode};
use conav_robot::{MapData, NodeConfig};
use conav_sim::mapping::build_map;
use conav_sim::{resolve, Harness, SimConfig};
use support::{chair, goto, mode, reached, run, Script};

#[test]
fn a_chair_drives_the_corridor_on_the_map_it_built() {
    let corridor = resolve("corridor").unwrap();
    let built = build_map(&corridor, 51, &["end".to_owned()], 120.0, |_| {}).expect("a grid");
    assert_eq!(built.reached, 1, "the mapping drive reached the end");
    assert_eq!(built.collisions, 0);
    let map = MapData {
        grid: built.grid,
        destinations: built.destinations,
    };
    let mut h = Harness::with_map(
        &corridor,
        chair("own"),
        52,
        SimConfig::default(),
        NodeConfig::default(),
        map,
    );
    let script = Script::new()
        .at(2.0, mode(Mode::Autonomous))
        .at(2.0, goto("end"));
    let r = run(&mut h, &script, 120.0, reached);
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
    assert!(
        r.done_at.is_some(),
        "reached the end on its own map: {:?}",
        r.kinds()
    );
    let end = h.truth().pose;
    assert!((end.x - 25.0).abs() < 0.5 && end.y.abs() < 0.5, "{end:?}");
    assert!(!r.kinds().contains(&EventKind::GoalFailed));
}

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
