//! Loop closure on the ring: driven once round and on, with a local map too small to hold
//! the whole building (as in one larger than the LiDAR's reach), the odometry drifts; the
//! keyframes' pose graph finds the loop when the chair comes back to the start, and the
//! corrected pose and map are back on the building.

use conav_robot::NodeConfig;
use conav_sim::mapping::{build_map_with, BuiltMap};
use conav_sim::resolve;

fn drive() -> BuiltMap {
    let ring = resolve("ring").unwrap();
    let mut cfg = NodeConfig::default();
    cfg.localise.lio.map_radius_m = 8.0;
    let route: Vec<String> = ["b", "c", "end", "start", "b"].map(String::from).to_vec();
    build_map_with(&ring, 81, &route, 120.0, cfg, |_| {}).expect("a map")
}

#[test]
fn the_loop_is_closed_and_the_drift_taken_out() {
    // One drive, compared with itself: the end on the odometry alone is its keyframes'
    // sequential edges chained. (A second drive with loop closure off cost as much again
    // and drifted along another path.)
    let with = drive();
    let without = with.odometry_end_error_m().expect("keyframes");
    eprintln!(
        "ring, once round and on ({:.1} m): end error {:.3} m on the odometry alone, {:.3} m with {} closure(s), {} keyframes",
        with.distance_m, without, with.end_error_m, with.loop_closures, with.keyframes.len()
    );
    assert_eq!(with.reached, 5);
    assert!(with.loop_closures >= 1, "a loop closed");
    // What it must show: the closures take a large part of the drift out.
    assert!(
        with.end_error_m < 0.7 * without,
        "{:.3} m against {:.3} m",
        with.end_error_m,
        without
    );
}
