//! The RGB-D camera's costs on this machine: rendering plus read-back of one depth map (the
//! 672 × 376 image binned 4 × 4, 168 × 94, as the chair's camera delivers it) of the study
//! corridor with wgpu (on whatever adapter it finds: lavapipe, Mesa's CPU
//! Vulkan, where there is no GPU), the same frame by the CPU ray cast, the stereo noise, and
//! the robot's depth → obstacle points.
//!
//! The same frames on a campus building's floor plan (150 m × 220 m), by the GPU and the CPU.
//!
//! Frames are taken from 100 poses along the corridor's centre line (x from 0 to 25 m, facing
//! the end), each timed; median and p99 are printed per stage. Criterion then times one frame
//! of each stage from the middle pose.

use std::time::Instant;

use conav_protocol::Pose2;
use conav_robot::perception::depth::{depth_points, DepthConfig};
use conav_robot::perception::obstacles::ObstacleConfig;
use conav_robot::planning::floors::campus;
use conav_sim::camera::{cast_depth, stereo_noise, Camera, CameraModel, View};
use conav_sim::floor_plan;
use conav_sim::resolve;
use conav_sim::rng::Rng;
use criterion::{criterion_group, criterion_main, Criterion};

fn summary(name: &str, mut ms: Vec<f64>) {
    ms.sort_by(f64::total_cmp);
    let pick = |q: f64| ms[((ms.len() - 1) as f64 * q).round() as usize];
    eprintln!(
        "{name}: {} frames, median {:.2} ms, p99 {:.2} ms",
        ms.len(),
        pick(0.5),
        pick(0.99)
    );
}

fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t0 = Instant::now();
    let out = f();
    (out, t0.elapsed().as_secs_f64() * 1e3)
}

fn bench(c: &mut Criterion) {
    let corridor = resolve("corridor").expect("the built-in corridor");
    let world = &corridor.world;
    let poses: Vec<Pose2> = (0..100)
        .map(|i| Pose2::new(0.25 * f64::from(i), 0.0, 0.0))
        .collect();
    let model = CameraModel::default();
    let mut gpu = Camera::new(model, Rng::new(1));
    eprintln!("camera renderer: {}", gpu.renderer());
    let cfg = DepthConfig::default();
    let body = ObstacleConfig::default().self_body;
    let (mut render, mut cpu, mut noise, mut points) = (vec![], vec![], vec![], vec![]);
    let mut noise_alone = vec![];
    let mut rng = Rng::new(2);
    let mut scratch = Vec::new();
    let mut obstacles = 0usize;
    // Every point of every frame, folded: a faster depth → points must print the same.
    let mut checksum = 0xcbf2_9ce4_8422_2325u64;
    for (i, &pose) in poses.iter().enumerate() {
        render.push(timed(|| gpu.render(world, pose).1.len()).1);
        let (view, depth) = gpu.render(world, pose);
        let depth = depth.to_vec();
        noise_alone.push(timed(|| stereo_noise(&model, &view, &depth, &mut rng).len()).1);
        cpu.push(timed(|| cast_depth(world, &View::of(&model, pose), &mut scratch)).1);
        let (image, ms) = timed(|| gpu.capture(world, pose, 0.1 * i as f64));
        noise.push(ms);
        let (seen, ms) = timed(|| depth_points(&image, &cfg, body));
        points.push(ms);
        obstacles += seen.obstacles.len();
        for p in seen.obstacles.iter().chain(&seen.drops).flatten() {
            checksum = (checksum ^ p.to_bits()).wrapping_mul(0x0100_0000_01b3);
        }
    }
    summary(&format!("render + read-back ({})", gpu.renderer()), render);
    summary("CPU ray cast", cpu);
    summary("stereo noise alone", noise_alone);
    summary("capture (render + stereo noise)", noise);
    summary(
        &format!(
            "depth → obstacle points (at most {} columns, {} points a frame on average)",
            cfg.columns,
            obstacles / poses.len()
        ),
        points,
    );
    eprintln!("depth → points checksum over the frames: {checksum:016x}");

    let mid = poses[50];
    let mut group = c.benchmark_group("camera");
    group.sample_size(20);
    group.bench_function("render_168x94_gpu", |b| {
        b.iter(|| gpu.render(world, mid).1.len())
    });
    let view = View::of(&model, mid);
    group.bench_function("render_168x94_cpu_ray_cast", |b| {
        b.iter(|| cast_depth(world, &view, &mut scratch))
    });
    let image = gpu.capture(world, mid, 0.0);
    group.bench_function("depth_to_obstacle_points", |b| {
        b.iter(|| depth_points(&image, &cfg, body))
    });
    group.finish();
}

/// The same frame on a campus building's floor plan (150 m × 220 m at 5 cm, its walls as
/// 2,111 rectangles, `conav_robot::planning::floors::campus`): 100 poses down a corridor
/// through crossings, facing along it.
fn building(c: &mut Criterion) {
    let plan = campus();
    let world = floor_plan::world(&plan, 2.5);
    let poses: Vec<Pose2> = (0..100)
        .map(|i| Pose2::new(13.35 + 1.2 * f64::from(i), 109.35, 0.0))
        .collect();
    let model = CameraModel::default();
    let mut gpu = Camera::new(model, Rng::new(1));
    let (mut render, mut cpu, mut scratch) = (vec![], vec![], Vec::new());
    for &pose in &poses {
        render.push(timed(|| gpu.render(&world, pose).1.len()).1);
        cpu.push(timed(|| cast_depth(&world, &View::of(&model, pose), &mut scratch)).1);
    }
    summary(
        &format!(
            "campus ({} rectangles): render + read-back ({})",
            world.solids.len(),
            gpu.renderer()
        ),
        render,
    );
    summary("campus: CPU ray cast", cpu);
    let mid = poses[50];
    let mut group = c.benchmark_group("camera_campus");
    group.sample_size(20);
    group.bench_function("render_168x94_gpu", |b| {
        b.iter(|| gpu.render(&world, mid).1.len())
    });
    group.finish();
}

criterion_group!(benches, bench, building);
criterion_main!(benches);
