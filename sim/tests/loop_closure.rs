//! Loop closure on the ring: driven once round and on, with a local map too small to hold
//! the whole building (as in one larger than the LiDAR's reach), the odometry drifts; the
//! keyframes' pose graph finds the loop when the chair comes back to the start, and the
//! corrected pose and map are back on the building. One drive (they cost 20 s each): with
//! the closures solved off the cycle, as `conav robot` and `conav sim` map, which goes
//! through the same solve and adoption as the cycle's own, later. (Handed back at the next
//! cycle, the drive is the cycle's own to the millimetre: 0.162 m and 0.023 m, 11 closures;
//! `cargo bench -p conav-sim --bench closures` drives both.)

use conav_protocol::ChairId;
use conav_robot::slam::closures::Closures;
use conav_robot::NodeConfig;
use conav_sim::mapping::{map_on, places};
use conav_sim::{resolve, Harness, MapSource, SimConfig};

const ROUTE: [&str; 5] = ["b", "c", "end", "start", "b"];

fn config() -> NodeConfig {
    let mut cfg = NodeConfig::default();
    cfg.localise.lio.map_radius_m = 8.0;
    cfg
}

/// Each closure found is handed back to the node a tenth of a second (5 cycles) after, as a
/// worker's result would come, and adopted at the revolution after that. The drift is taken
/// out (the end compared with the drive's own keyframes' sequential edges chained: the end
/// on the odometry alone), and the recording, which names the cycle each closure was handed
/// back at, replays bit for bit.
#[test]
fn a_loop_solved_off_the_cycle_takes_the_drift_out_and_replays_bit_for_bit() {
    let ring = resolve("ring").unwrap();
    let mut cfg = config();
    cfg.localise.keyframes.off_cycle = true;
    let h = Harness::build(
        &ring,
        ChairId::new("mapper").unwrap(),
        81,
        SimConfig::default(),
        cfg,
        MapSource::Mapping,
    )
    .recording()
    .solving_closures(Closures::after(5));
    let route = places(&ring, &ROUTE);
    let (built, mut h) = map_on(h, &ring, &route, 120.0, |_| {}).expect("a map");
    let without = built.odometry_end_error_m().expect("keyframes");
    eprintln!(
        "ring off the cycle ({:.1} m): end error {:.3} m on the odometry alone, {:.3} m with {} closure(s)",
        built.distance_m, without, built.end_error_m, built.loop_closures
    );
    assert_eq!(built.reached, 5);
    assert!(built.loop_closures >= 1, "a loop closed");
    assert!(
        built.end_error_m < 0.3 * without,
        "{:.3} m against {:.3} m",
        built.end_error_m,
        without
    );
    let rec = h.take_recording().expect("recording");
    let handed = rec.cycles.iter().filter(|c| c.adopt_loop.is_some()).count();
    assert!(
        handed >= built.loop_closures,
        "{handed} closures handed back"
    );
    let replayed = rec.replay().unwrap();
    let first_difference = rec.outputs.iter().zip(&replayed).position(|(a, b)| a != b);
    assert_eq!(
        first_difference, None,
        "outputs differ from cycle {first_difference:?}"
    );
}
