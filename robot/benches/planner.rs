//! The global planner and its costmap at building scale, on floors made in code
//! (`conav_robot::planning::floors`):
//! - a plan across a 100 m × 40 m floor at 5 cm (2000 × 800 cells), corner to corner;
//! - on a campus building, 150 m × 220 m at 5 cm (13.2 M cells): a plan between corridor
//!   crossings 100+ m apart, the costmap's update for a board the chair sees (the window
//!   it changes, as a re-plan takes it), and building the costmap whole (once per map);
//!   the time the coarse copy's landmarks take to make is printed.

use std::time::Instant;

use conav_robot::planning::floors::{campus, long_floor};
use conav_robot::planning::{plan, Costmap};
use criterion::{criterion_group, criterion_main, Criterion};

fn length_m(path: &[[f64; 2]]) -> f64 {
    path.windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}

fn global_plan(c: &mut Criterion) {
    let grid = long_floor();
    let costmap = Costmap::new(&grid, 0.87, 0.64, 0.05);
    let (start, goal) = ([2.0, 2.0], [98.0, 38.0]);
    let path = plan(&costmap, start, goal, &[]).expect("the floor is connected");
    eprintln!(
        "plan across 100 m x 40 m: {} waypoints, {:.1} m",
        path.len(),
        length_m(&path)
    );
    c.bench_function("global_plan_100x40m_5cm", |b| {
        b.iter(|| plan(&costmap, start, goal, &[]))
    });
}

fn campus_plan(c: &mut Criterion) {
    let grid = campus();
    let built = Instant::now();
    let mut costmap = Costmap::new(&grid, 0.87, 0.64, 0.05);
    eprintln!(
        "campus costmap: {} x {} cells built in {:.2} s",
        costmap.width,
        costmap.height,
        built.elapsed().as_secs_f64()
    );
    let made = Instant::now();
    let marks = costmap.landmarks().map_or(0, |m| m.cells.len());
    eprintln!(
        "campus landmarks: {marks} made in {:.2} s (at the first plan)",
        made.elapsed().as_secs_f64()
    );
    for (label, start, goal) in [
        ("110m", [13.35, 13.35], [73.35, 109.35]),
        ("200m", [1.35, 1.35], [133.35, 205.35]),
    ] {
        let path = plan(&costmap, start, goal, &[]).expect("the building is connected");
        eprintln!(
            "campus plan {label}: {:.1} m apart, a path of {:.1} m in {} waypoints",
            (goal[0] - start[0]).hypot(goal[1] - start[1]),
            length_m(&path),
            path.len()
        );
        c.bench_function(&format!("global_plan_campus_{label}_5cm"), |b| {
            b.iter(|| plan(&costmap, start, goal, &[]))
        });
    }
    // A board across a corridor, seen and then gone: each update is a window of the map.
    let board: Vec<[f64; 2]> = (0..20)
        .map(|k| [60.5 + 0.05 * f64::from(k), 73.35])
        .collect();
    let mut seen = false;
    c.bench_function("costmap_sensed_update_campus", |b| {
        b.iter(|| {
            seen = !seen;
            costmap.set_sensed(if seen { &board } else { &[] });
        })
    });
    let mut g = c.benchmark_group("costmap_build");
    g.sample_size(10);
    g.bench_function("campus_whole", |b| {
        b.iter(|| Costmap::new(&grid, 0.87, 0.64, 0.05))
    });
    g.finish();
}

criterion_group!(benches, global_plan, campus_plan);
criterion_main!(benches);
