//! The RGB-D camera, end to end: its depth against the geometry on both backends, a
//! whiteboard's foot below the LiDAR seen and avoided, a drop-off stopped short of in manual
//! driving, a turn in place beside a board, and a camera that stops delivering frames.

use crate::support;

use conav_protocol::{EventKind, Mode, Pose2};
use conav_robot::NodeConfig;
use conav_sim::camera::{cast_depth, Backend, Camera, CameraModel, View};
use conav_sim::geometry::{Solid, World};
use conav_sim::mapping::on_survey_with;
use conav_sim::scenario::parse;
use conav_sim::SimConfig;
use support::{chair, goto, mode, reached, run, Script};

/// A 12 m × 6 m hall with nothing in it but its walls, its end 9 m ahead of its start;
/// `extra` is more TOML.
fn hall(extra: &str) -> conav_sim::Scenario {
    hall_to(extra, 10.0)
}

/// The same with the end at x = `end_x`.
fn hall_to(extra: &str, end_x: f64) -> conav_sim::Scenario {
    let text = format!(
        r#"
name = "camera-hall"
[world]
ceiling_m = 3.0
[chair]
start = {{ x = 1.0, y = 3.0 }}
[[destination]]
name = "start"
pose = {{ x = 1.0, y = 3.0 }}
[[destination]]
name = "end"
pose = {{ x = {end_x}, y = 3.0 }}
[[obstacle]]
kind = "polygon"
name = "walls"
points = [[0.0, 0.0], [12.0, 0.0], [12.0, 6.0], [0.0, 6.0], [0.0, 5.9], [11.9, 5.9], [11.9, 0.1], [0.1, 0.1], [0.1, 5.9], [0.0, 5.9]]
z = [0.0, 3.0]
{extra}
"#
    );
    parse(&text, "camera-hall.toml").unwrap()
}

fn with_camera(enabled: bool) -> SimConfig {
    let mut cfg = SimConfig::default();
    cfg.camera.enabled = enabled;
    cfg
}

/// Without an adapter the camera casts on the CPU: a test's GPU half is skipped, and says
/// so, unless the machine must have one (scripts/test.sh sets CONAV_REQUIRE_GPU where it
/// installed Mesa's CPU Vulkan device). True when skipped.
fn skipped_without_an_adapter(renderer: &str) -> bool {
    if !renderer.starts_with("CPU ray cast (") {
        return false;
    }
    assert!(
        std::env::var_os("CONAV_REQUIRE_GPU").is_none(),
        "CONAV_REQUIRE_GPU is set, and the camera has no adapter: {renderer}"
    );
    eprintln!("the GPU half skipped: {renderer}");
    true
}

#[test]
fn a_box_at_a_known_distance_reads_true_on_both_backends() {
    // A level camera 0.3 m ahead of the axle; the box's face 2.7 m in front of the lens.
    let model = CameraModel {
        mount: conav_protocol::Mount {
            x: 0.3,
            z: 0.78,
            ..Default::default()
        },
        ..CameraModel::default()
    };
    let world = World {
        solids: vec![Solid::new(
            0,
            Solid::rectangle([3.25, 0.0], 0.5, 2.0, 0.0),
            0.0,
            1.5,
            100,
        )],
        floor: true,
        ceiling_m: None,
        drops: Vec::new(),
    };
    let pose = Pose2::new(0.0, 0.0, 0.0);
    let view = View::of(&model, pose);
    let (w, h) = (view.width, view.height);
    // The principal point lies between the four middle pixels; they see the face at 2.7 m
    // times the length of their ray's optical z = 1 scaling (x stays 2.7 m ahead).
    let centre = |depth: &[f32]| {
        let u = w / 2;
        let v = h / 2;
        f64::from(depth[(v * w + u) as usize])
    };
    let mut cpu = Vec::new();
    cast_depth(&world, &view, &mut cpu);
    // The centre ray is the optical axis to within half a pixel: its depth is 2.7 m / cos
    // of that half pixel, i.e. 2.7 m to far below a millimetre.
    assert!((centre(&cpu) - 2.7).abs() < 1e-3, "CPU: {}", centre(&cpu));
    let mut gpu = Camera::new(
        CameraModel {
            backend: Backend::Gpu,
            ..model
        },
        conav_sim::rng::Rng::new(1),
    );
    let renderer = gpu.renderer().to_owned();
    println!("camera renderer: {renderer}");
    if skipped_without_an_adapter(&renderer) {
        return;
    }
    let (_, depth) = gpu.render(&world, pose);
    assert!(
        (centre(depth) - 2.7).abs() < 1e-3,
        "{renderer}: {}",
        centre(depth)
    );
}

/// A floor of 900 pillars (a world the GPU meshes only near the camera): at two poses 60 m
/// apart, the second well past where the first mesh was cut, the GPU's depths are the CPU
/// cast's.
#[test]
fn a_large_world_is_meshed_near_the_camera_and_renders_as_the_cpu_casts_it() {
    let solids: Vec<Solid> = (0..900u32)
        .map(|i| {
            let (x, y) = (
                3.0 * f64::from(i % 30) - 1.5,
                3.0 * f64::from(i / 30) - 43.5,
            );
            Solid::new(
                i as usize,
                Solid::rectangle([x, y], 0.4, 0.4, 0.3),
                0.0,
                2.0,
                100,
            )
        })
        .collect();
    let world = World {
        solids,
        floor: true,
        ceiling_m: None,
        drops: Vec::new(),
    };
    let model = CameraModel {
        backend: Backend::Gpu,
        ..CameraModel::default()
    };
    let mut gpu = Camera::new(model, conav_sim::rng::Rng::new(1));
    let renderer = gpu.renderer().to_owned();
    if skipped_without_an_adapter(&renderer) {
        return;
    }
    for pose in [Pose2::new(5.0, 0.2, 0.3), Pose2::new(60.0, 20.2, 2.0)] {
        let (view, depth) = gpu.render(&world, pose);
        let depth = depth.to_vec();
        let mut cpu = Vec::new();
        cast_depth(&world, &view, &mut cpu);
        let (mut same, mut pillars) = (0usize, 0usize);
        for (g, c) in depth.iter().zip(&cpu) {
            same += usize::from((g - c).abs() <= 0.02 + 0.01 * c);
            pillars += usize::from(*c > 0.0);
        }
        let share = same as f64 / cpu.len() as f64;
        eprintln!("{renderer} at {pose:?}: {share:.3} of the pixels as the CPU casts them");
        assert!(
            pillars > cpu.len() / 4,
            "the pillars are in view: {pillars}"
        );
        assert!(share > 0.97, "{renderer} at {pose:?}: {share:.3}");
    }
}

#[test]
fn without_an_adapter_the_camera_says_so_and_casts_on_the_cpu() {
    let model = CameraModel::default();
    let camera = Camera::with_backends(model, conav_sim::rng::Rng::new(1), wgpu_none());
    assert!(
        camera.renderer().starts_with("CPU ray cast (") && camera.renderer().contains("adapter"),
        "{}",
        camera.renderer()
    );
    let world = hall("").world;
    let mut camera = camera;
    let image = camera.capture(&world, Pose2::new(1.0, 3.0, 0.0), 0.0);
    let seen = image.depth_mm.iter().filter(|&&d| d > 0).count();
    assert!(seen > image.depth_mm.len() / 2, "{seen} pixels with depth");
}

fn wgpu_none() -> conav_sim::camera::Adapters {
    conav_sim::camera::Adapters::None
}

/// Drives to `end` in `m`, hands off (the rider's stick streams at rest in shared mode),
/// with a whiteboard wheeled in beside the path when the chair is 1.5 m from it: its panel
/// stands 0.45 m left of the path, and its feet reach 0.3 m across, into the path, 10 cm
/// high, where the LiDAR cannot see them.
fn past_a_board(m: Mode, camera: bool, seed: u64) -> (support::Run, u32) {
    let scenario = hall("");
    let mut h = on_survey_with(
        &scenario,
        chair("board"),
        seed,
        with_camera(camera),
        NodeConfig::default(),
    );
    let mut script = Script::new().at(2.0, mode(m)).at(2.0, goto("end"));
    if m == Mode::Shared {
        script = script.joy(0.0, 80.0, 0.0, 0.0);
    }
    let mut all = support::Run::default();
    let mut placed = false;
    while h.sim.time_s() < 80.0 {
        let until = h.sim.time_s() + 0.02;
        let r = run(&mut h, &script, until, reached);
        all.events.extend(r.events);
        all.trail.extend(r.trail);
        if r.done_at.is_some() {
            all.done_at = r.done_at;
            break;
        }
        if !placed && h.truth().pose.x >= 3.5 {
            h.sim
                .add_whiteboard("the whiteboard", [5.5, 3.45], 0.0, 1.2);
            placed = true;
        }
    }
    assert!(placed);
    (all, h.sim.collisions())
}

#[test]
fn a_whiteboard_foot_below_the_lidar_is_seen_by_the_camera_and_avoided() {
    for m in [Mode::Autonomous, Mode::Shared] {
        let (r, collisions) = past_a_board(m, true, 21);
        assert_eq!(collisions, 0, "{m:?}: {:?}", r.collisions());
        assert!(
            r.done_at.is_some(),
            "{m:?}: reached the end: {:?}",
            r.kinds()
        );
    }
}

/// Drives to `end` autonomously; when the chair is 1.5 m from it, a whiteboard's foot lying
/// on its own (0.6 m × 5 cm, 10 cm high) is across the path: nothing of it stands where the
/// LiDAR's beams are.
fn past_a_foot(camera: bool) -> (support::Run, u32) {
    let scenario = hall("");
    let mut h = on_survey_with(
        &scenario,
        chair("foot"),
        22,
        with_camera(camera),
        NodeConfig::default(),
    );
    let script = Script::new()
        .at(2.0, mode(Mode::Autonomous))
        .at(2.0, goto("end"));
    let mut all = support::Run::default();
    let mut placed = false;
    while h.sim.time_s() < 60.0 {
        let until = h.sim.time_s() + 0.02;
        let r = run(&mut h, &script, until, reached);
        all.events.extend(r.events);
        if r.done_at.is_some() {
            all.done_at = r.done_at;
            break;
        }
        if !placed && h.truth().pose.x >= 3.5 {
            let outline = Solid::rectangle([5.0 + 0.435, 3.0], 0.05, 0.6, 0.0);
            h.sim
                .add_obstacle("a whiteboard's foot", outline, [0.0, 0.1]);
            placed = true;
        }
    }
    assert!(placed);
    (all, h.sim.collisions())
}

#[test]
fn a_foot_on_its_own_is_touched_on_the_lidar_alone_and_avoided_with_the_camera() {
    let (r, collisions) = past_a_foot(false);
    assert!(collisions > 0, "the LiDAR alone: {:?}", r.kinds());
    let (r, collisions) = past_a_foot(true);
    assert_eq!(collisions, 0, "with the camera: {:?}", r.collisions());
    assert!(r.done_at.is_some(), "reached the end: {:?}", r.kinds());
}

/// A stair head across the hall from x = 6 m on: the floor ends, 2 m down.
const STAIRS: &str = r#"
[[obstacle]]
kind = "drop_off"
name = "the stair head"
points = [[6.0, 0.1], [11.9, 0.1], [11.9, 5.9], [6.0, 5.9]]
depth = 2.0
"#;

#[test]
fn full_speed_at_a_drop_off_in_manual_stops_short_and_turning_away_is_allowed() {
    let scenario = hall_to(STAIRS, 5.0);
    let mut h = on_survey_with(
        &scenario,
        chair("stairs"),
        31,
        with_camera(true),
        NodeConfig::default(),
    );
    // Full forward for 12 s: 1 m/s would reach the edge in 4.6 s.
    let script = Script::new().joy(0.0, 12.0, 1.0, 0.0);
    let r = run(&mut h, &script, 12.0, |_| false);
    let front = h.truth().pose.x + 0.5 * NodeConfig::default().geometry.length_m;
    assert_eq!(h.sim.falls(), 0, "{:?}", r.collisions());
    assert!(
        front <= 6.0 - 0.2,
        "stopped {:.2} m before the edge",
        6.0 - front
    );
    assert!(front > 4.5, "drove up to it: front at {front:.2}");
    let warned = r
        .events
        .iter()
        .find(|e| e.kind == EventKind::SafetyStop && e.message.contains("drop-off"));
    assert!(warned.is_some(), "{:?}", r.events);
    println!("stopped {:.2} m before the edge", 6.0 - front);
    // Turning away is allowed.
    let before = h.truth().pose.theta;
    let turn = Script::new().joy(12.0, 14.0, 0.0, 1.0);
    let r = run(&mut h, &turn, 14.0, |_| false);
    assert!(h.truth().pose.theta - before > 1.0, "{:?}", h.truth().pose);
    assert_eq!(h.sim.falls(), 0, "{:?}", r.collisions());
}

#[test]
fn turning_in_place_next_to_a_board_never_touches_it() {
    let mut h = on_survey_with(
        &hall(""),
        chair("turn"),
        41,
        with_camera(true),
        NodeConfig::default(),
    );
    // A board 4 cm beyond the chair's left front corner reach, its feet along the chair.
    h.sim
        .add_whiteboard("the whiteboard", [1.0, 3.0 + 0.32 + 0.30 + 0.06], 0.0, 1.2);
    let script = Script::new()
        .joy(0.0, 8.0, 0.0, 1.0)
        .joy(8.0, 16.0, 0.0, -1.0);
    let r = run(&mut h, &script, 16.0, |_| false);
    assert_eq!(h.sim.collisions(), 0, "{:?}", r.collisions());
}

#[test]
fn a_camera_that_stops_delivering_frames_is_reported_and_the_chair_slows() {
    let mut h = on_survey_with(
        &hall(""),
        chair("blind"),
        51,
        with_camera(true),
        NodeConfig::default(),
    );
    h.sim.fail_camera_from(3.0);
    let script = Script::new().joy(0.0, 8.0, 1.0, 0.0);
    let (r, speeds) = support::speeds(&mut h, &script, 8.0);
    let lost = r
        .events
        .iter()
        .find(|e| e.kind == EventKind::SensorTimeout && e.message.contains("camera"));
    let lost = lost.unwrap_or_else(|| panic!("{:?}", r.events));
    assert!((3.4..3.7).contains(&lost.stamp), "{lost:?}");
    let cap = NodeConfig::default().health.camera_lost_speed_mps;
    assert!(
        support::top_speed(&speeds, 2.0, 3.4) > 0.8,
        "full speed before"
    );
    assert!(
        support::top_speed(&speeds, 5.0, 8.0) <= cap + 0.03,
        "at most {cap} m/s after: {}",
        support::top_speed(&speeds, 5.0, 8.0)
    );
}
