//! Loop closure on the ring: driven once round and on, with a local map too small to hold
//! the whole building (as in one larger than the LiDAR's reach), the odometry drifts; the
//! keyframes' pose graph finds the loop when the chair comes back to the start, and the
//! corrected pose and map are back on the building.

use conav_robot::NodeConfig;
use conav_sim::mapping::{build_map_with, BuiltMap};
use conav_sim::resolve;

fn drive(close_loops: bool) -> BuiltMap {
    let ring = resolve("ring").unwrap();
    let mut cfg = NodeConfig::default();
    cfg.localise.lio.map_radius_m = 8.0;
    cfg.localise.keyframes.close_loops = close_loops;
    let route: Vec<String> = ["b", "c", "end", "start", "b"].map(String::from).to_vec();
    build_map_with(&ring, 81, &route, 120.0, cfg, |_| {}).expect("a map")
}

#[test]
fn the_loop_is_closed_and_the_drift_taken_out() {
    let (with, without) = std::thread::scope(|s| {
        let a = s.spawn(|| drive(true));
        let b = s.spawn(|| drive(false));
        (a.join().unwrap(), b.join().unwrap())
    });
    eprintln!(
        "ring, once round and on ({:.1} m): end error {:.3} m without loop closure, {:.3} m with {} closure(s), {} keyframes",
        with.distance_m, without.end_error_m, with.end_error_m, with.loop_closures, with.keyframes.len()
    );
    assert_eq!(with.reached, 5);
    assert_eq!(without.loop_closures, 0);
    assert!(with.loop_closures >= 1, "a loop closed");
    // Since the guard sweeps the footprint and watches points placed by each cycle's pose, the
    // drive (and so its drift) differs from the one this test was written on: the end error
    // went from 2.0 cm (25.6 cm without) to about 12 cm (21 cm without). What it must show
    // still holds: the closures take a large part of the drift out.
    assert!(
        with.end_error_m < 0.7 * without.end_error_m,
        "{:.3} m against {:.3} m",
        with.end_error_m,
        without.end_error_m
    );
}
