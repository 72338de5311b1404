//! The localisation's map at building scale, on the campus floor (150 m × 220 m at 5 cm,
//! 13.2 M cells; `conav_robot::planning::floors::campus`): the distance field that the map
//! check and map matching sample (built once per map; its memory is printed), and the
//! relocalisation search (±1.5 m, ±35°) for a chair the estimate has 0.8 m and 10° wrong,
//! with the pose it finds.

use conav_protocol::grid::{OccupancyGrid, OCCUPIED};
use conav_protocol::Pose2;
use conav_robot::planning::floors::campus;
use conav_robot::slam::map_check::{search, CheckConfig};
use conav_robot::slam::map_match::DistanceField;
use criterion::{criterion_group, criterion_main, Criterion};
use std::time::Instant;

/// A planar scan of `grid` from `pose`: 720 rays marched at 2.5 cm to 20 m, each return
/// where it first meets an occupied cell, in `base_link`.
fn scan(grid: &OccupancyGrid, pose: Pose2) -> Vec<[f64; 2]> {
    (0..720)
        .filter_map(|k| {
            let a = f64::from(k) * std::f64::consts::TAU / 720.0;
            let (s, c) = (pose.theta + a).sin_cos();
            (1..800).map(|i| 0.025 * f64::from(i)).find_map(|r| {
                let (x, y) = (pose.x + c * r, pose.y + s * r);
                let (cx, cy) = grid.cell_of(x, y)?;
                (grid.get(cx, cy) == Some(OCCUPIED)).then(|| [r * a.cos(), r * a.sin()])
            })
        })
        .collect()
}

fn building_map(c: &mut Criterion) {
    let grid = campus();
    let cfg = CheckConfig::default();
    let built = Instant::now();
    let field = DistanceField::new(&grid, cfg.tolerance_m);
    eprintln!(
        "campus distance field: {} cells, {:.0} MB, built in {:.2} s",
        grid.cells.len(),
        (grid.cells.len() * 4) as f64 / 1e6,
        built.elapsed().as_secs_f64()
    );
    // In a room off a corridor crossing near the middle of the building.
    let truth = Pose2::new(76.5, 115.0, 1.0);
    let points = scan(&grid, truth);
    let wrong = Pose2::new(
        truth.x + 0.8,
        truth.y - 0.3,
        truth.theta + 10f64.to_radians(),
    );
    let found = search(&field, &points, wrong, &cfg);
    eprintln!(
        "relocalisation from 0.85 m and 10 deg off, {} returns: {found:?} (truth {truth:?})",
        points.len()
    );
    c.bench_function("relocalisation_search_campus", |b| {
        b.iter(|| search(&field, &points, wrong, &cfg))
    });
    let mut g = c.benchmark_group("distance_field");
    g.sample_size(10);
    g.bench_function("campus_whole", |b| {
        b.iter(|| DistanceField::new(&grid, cfg.tolerance_m))
    });
    g.finish();
}

criterion_group!(benches, building_map);
criterion_main!(benches);
