//! The LiDAR-inertial odometry closed loop with the simulated sensors: along a bare
//! corridor (walls only) the estimate does not slide along the axis, and the scans see the
//! degeneracy; the pose estimate tracks the truth better than the wheels alone.

use crate::support;

use conav_robot::NodeConfig;
use conav_sim::mapping::on_survey_with;
use conav_sim::{Harness, SimConfig};
use support::{chair, Script};

/// 40 m of bare corridor, 2.6 m wide, with a 2.7 m ceiling: nothing along its axis.
const BARE: &str = r#"
name = "bare corridor"
[world]
ceiling_m = 2.7
[chair]
start = { x = 0.0, y = 0.0 }
[[destination]]
name = "start"
pose = { x = 0.0, y = 0.0 }
[[destination]]
name = "end"
pose = { x = 30.0, y = 0.0 }
[[obstacle]]
kind = "box"
name = "north wall"
center = [15.0, 1.375]
size = [40.0, 0.15]
z = [0.0, 2.7]
[[obstacle]]
kind = "box"
name = "south wall"
center = [15.0, -1.375]
size = [40.0, 0.15]
z = [0.0, 2.7]
"#;

/// Drives straight at 0.5 of the stick for `seconds`; (true x, estimated x, degenerate
/// revolutions, revolutions).
fn drive(lidar: bool, seconds: f64) -> (f64, f64, usize, usize) {
    let bare = conav_sim::scenario::parse(BARE, "bare.toml").unwrap();
    let mut cfg = NodeConfig::default();
    cfg.localise.lidar_odometry = lidar;
    let mut h = on_survey_with(&bare, chair("bare"), 41, SimConfig::default(), cfg);
    let script = Script::new().joy(2.0, seconds, 0.5, 0.0);
    let (mut degenerate, mut revolutions, mut last_end) = (0, 0, f64::NAN);
    while h.sim.time_s() < seconds + 2.0 {
        let t = h.sim.time_s();
        h.step(script.due(t, h.period_s()));
        if let Some(r) = h.node.localiser().last_scan() {
            if r.end_s != last_end {
                last_end = r.end_s;
                revolutions += 1;
                degenerate += usize::from(r.degenerate > 0);
            }
        }
    }
    (h.truth().pose.x, h.node.pose().x, degenerate, revolutions)
}

#[test]
fn along_a_bare_corridor_the_estimate_does_not_slide() {
    let (truth_x, est_x, degenerate, revolutions) = drive(true, 16.0);
    assert!(truth_x > 5.0, "the chair drove: {truth_x:.2} m");
    assert!(
        degenerate * 2 > revolutions,
        "the axis is seen as degenerate: {degenerate} of {revolutions} revolutions"
    );
    let (_, wheels_x, _, _) = drive(false, 16.0);
    let err = (est_x - truth_x).abs();
    let wheels_err = (wheels_x - truth_x).abs();
    assert!(
        err < 0.02 * truth_x && err <= wheels_err + 0.02,
        "along the axis: {err:.3} m off after {truth_x:.2} m (wheels alone {wheels_err:.3} m)"
    );
}

#[test]
fn matched_against_an_accurate_map_the_pose_stays_within_a_few_centimetres() {
    use conav_protocol::Mode;
    use support::{goto, mode, run};
    let corridor = conav_sim::resolve("corridor").unwrap();
    let mut cfg = NodeConfig::default();
    cfg.localise.map_matching = true;
    // An exact floor plan (as from a building's drawings), drawn by this test from the
    // scenario: the matcher's precision on a map without error.
    let model = SimConfig::default().chair;
    let plan = conav_sim::raster::rasterize(
        &corridor.world,
        0.05,
        model.clearance_m,
        model.height_m,
        0.5,
    );
    let map = conav_robot::MapData {
        grid: plan,
        destinations: corridor.destinations.clone(),
    };
    let mut h = Harness::with_map(&corridor, chair("loc"), 61, SimConfig::default(), cfg, map);
    let script = Script::new()
        .at(2.0, mode(Mode::Autonomous))
        .at(2.0, goto("end"));
    let mut worst: f64 = 0.0;
    while h.sim.time_s() < 40.0 {
        let until = h.sim.time_s() + 0.02;
        run(&mut h, &script, until, |_| false);
        let (est, truth) = (h.node.pose(), h.truth().pose);
        worst = worst.max((est.x - truth.x).hypot(est.y - truth.y));
    }
    assert!(h.truth().pose.x > 10.0, "under way: {:?}", h.truth().pose);
    assert!(worst < 0.06, "the error stays bounded: worst {worst:.3} m");
}
