//! The robot on a map it built itself: a mapping drive of the corridor builds the grid from
//! the robot's own scans; a fresh chair given only that grid (and the named destinations)
//! drives autonomously from `start` to `end` on it without touching anything.

mod support;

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
