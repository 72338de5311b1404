//! One full simulated VLP-16 revolution (16 × 1800 rays) in the study corridor, from the
//! course start and from the middle of the whiteboard zigzag, with the chair's own body
//! in view as in the simulator, cast through the grid of the corridor's solids; and the
//! same on a campus building's floor plan (150 m × 220 m at 5 cm, its walls as rectangles).

use conav_protocol::grid::{OccupancyGrid, OCCUPIED};
use conav_protocol::Pose2;
use conav_sim::floor_plan::walls;
use conav_sim::geometry::World;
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

/// A campus building's floor plan at 5 cm, 150 m × 220 m: corridors 2.4 m wide every 12 m
/// each way, the blocks between them rooms of 6 m with 1.2 m doors, walls 15 cm thick.
fn campus_plan() -> OccupancyGrid {
    let r = 0.05;
    let (w, h) = ((150.0 / r) as u32, (220.0 / r) as u32);
    let mut g = OccupancyGrid::new(r as f32, w, h, [0.0, 0.0, 0.0]);
    let wall_at = |v: f64, period: f64| (v % period) < 0.15;
    for cy in 0..h {
        for cx in 0..w {
            let (x, y) = (f64::from(cx) * r, f64::from(cy) * r);
            // Corridors along both axes, every 12 m (from 0.15 to 2.55 m of each period).
            let in_corridor = |v: f64| (0.15..2.55).contains(&(v % 12.0));
            let corridor = in_corridor(x) || in_corridor(y);
            let edge = x < 0.15 || y < 0.15 || x > 149.85 || y > 219.85;
            // Room walls every 6 m, each with a door 1.2 m wide beside the corridor.
            let room_wall = (wall_at(x, 6.0) && !(2.55..3.75).contains(&(y % 12.0)))
                || (wall_at(y, 6.0) && !(2.55..3.75).contains(&(x % 12.0)));
            if edge
                || (!corridor && room_wall)
                || wall_at(x - 2.55, 12.0) && !corridor && !(3.0..4.2).contains(&(y % 6.0))
            {
                g.cells[(cy * w + cx) as usize] = OCCUPIED;
            }
        }
    }
    g
}

fn building_scan(c: &mut Criterion) {
    let plan = campus_plan();
    let world = World {
        solids: walls(&plan, 2.5),
        floor: true,
        ceiling_m: Some(2.5),
        drops: Vec::new(),
    };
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

criterion_group!(benches, full_scan, building_scan);
criterion_main!(benches);
