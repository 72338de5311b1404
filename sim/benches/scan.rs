//! One full simulated VLP-16 revolution (16 × 1800 rays) in the study corridor, from the
//! course start and from the middle of the whiteboard zigzag, with the chair's own body
//! in view as in the simulator, cast through the grid of the corridor's solids; and the
//! same on a campus building's floor plan (150 m × 220 m at 5 cm, its walls as rectangles);
//! and the robot's obstacle memory taking one such revolution (folded in, carved by its
//! rays, aged), with the carving and without.

use conav_protocol::Pose2;
use conav_robot::planning::floors::campus;
use conav_sim::floor_plan;
use conav_sim::lidar::LidarModel;
use conav_sim::rng::Rng;
use conav_sim::scenario::resolve;
use conav_sim::sim::self_body_at;
use conav_sim::solid_grid::{Scene, SolidGrid};
use criterion::{criterion_group, criterion_main, Criterion};

fn full_scan(c: &mut Criterion) {
    let corridor = resolve("corridor").expect("built-in corridor");
    let lidar = LidarModel::default();
    let mut rng = Rng::new(7);
    let grid = SolidGrid::of(&corridor.world);
    let scene = Scene::new(&corridor.world, &grid);
    for (label, pose) in [
        ("start", corridor.start),
        ("zigzag", Pose2::new(12.0, 0.0, 0.3)),
    ] {
        let body = [self_body_at(pose)];
        c.bench_function(&format!("vlp16_full_scan_corridor_{label}"), |b| {
            b.iter(|| lidar.full_scan(scene, &body, pose, 0.0, &mut rng))
        });
    }
}

fn building_scan(c: &mut Criterion) {
    let plan = campus();
    let world = floor_plan::world(&plan, 2.5);
    let grid = SolidGrid::of(&world);
    let scene = Scene::new(&world, &grid);
    let lidar = LidarModel::default();
    let mut rng = Rng::new(7);
    println!(
        "campus plan: {} × {} cells, {} wall rectangles",
        plan.width,
        plan.height,
        world.solids.len()
    );
    // In a corridor crossing, where the view runs farthest, and in a room.
    for (label, pose) in [
        ("crossing", Pose2::new(73.35, 109.35, 0.4)),
        ("room", Pose2::new(76.5, 115.0, 1.0)),
    ] {
        let body = [self_body_at(pose)];
        c.bench_function(&format!("vlp16_full_scan_campus_{label}"), |b| {
            b.iter(|| lidar.full_scan(scene, &body, pose, 0.0, &mut rng))
        });
    }
}

fn memory_update(c: &mut Criterion) {
    use conav_protocol::grid::OccupancyGrid;
    use conav_robot::chair::ChairGeometry;
    use conav_robot::cycle::Inputs;
    use conav_robot::stages::localise::{LocaliseConfig, Localiser, Located};
    use conav_robot::stages::perceive::{Perception, PerceptionConfig};
    let corridor = resolve("corridor").expect("built-in corridor");
    let lidar = LidarModel::default();
    let grid = SolidGrid::of(&corridor.world);
    let scene = Scene::new(&corridor.world, &grid);
    let pose = Pose2::new(12.0, 0.0, 0.3);
    let body = [self_body_at(pose)];
    let mut rng = Rng::new(7);
    let localiser = Localiser::new(ChairGeometry::default(), pose, LocaliseConfig::default());
    let located = Located::at(pose);
    let revolution = |now: f64, rng: &mut Rng| Inputs {
        now,
        cloud: Some(lidar.full_scan(scene, &body, pose, now, rng)),
        ..Inputs::default()
    };
    let map = OccupancyGrid::new(0.05, 800, 160, [-8.0, -4.0, 0.0]);
    for (label, carve) in [
        ("carved", PerceptionConfig::default().carve),
        ("uncarved", None),
    ] {
        let cfg = PerceptionConfig {
            carve,
            ..PerceptionConfig::default()
        };
        let mut perception = Perception::new(cfg, Some(map.clone()));
        // A memory as a few seconds of standing there leave it.
        let mut now = 0.0;
        for _ in 0..30 {
            perception.update(&revolution(now, &mut rng), &localiser, &located);
            now += 0.1;
        }
        println!(
            "{label}: {} points remembered",
            perception.remembered().len()
        );
        let inputs = revolution(now, &mut rng);
        c.bench_function(&format!("obstacle_memory_update_corridor_{label}"), |b| {
            b.iter(|| perception.update(&inputs, &localiser, &located))
        });
    }
}

criterion_group!(benches, full_scan, building_scan, memory_update);
criterion_main!(benches);
