//! A global plan across a 100 m × 40 m floor at 5 cm (2000 × 800 cells): outer walls, two
//! long corridors, a row of rooms with doorways, and pillars; from the south-west corner to
//! the north-east one. The costmap is built once; criterion times the plan.

use conav_protocol::grid::{OccupancyGrid, OCCUPIED};
use conav_robot::planning::{plan, Costmap};
use criterion::{criterion_group, criterion_main, Criterion};

fn floor() -> OccupancyGrid {
    let (w, h) = (2000u32, 800u32);
    let mut g = OccupancyGrid::new(0.05, w, h, [0.0, 0.0, 0.0]);
    for cy in 0..h {
        for cx in 0..w {
            let (x, y) = g.center_of(cx, cy);
            let outer = x < 0.2 || y < 0.2 || x > 99.8 || y > 39.8;
            // Room walls at y = 12 and y = 28, doors 1.2 m wide every 8 m, offset per wall.
            let room_wall =
                |wy: f64, offset: f64| (y - wy).abs() < 0.1 && ((x - offset).rem_euclid(8.0) > 1.2);
            // Partitions between rooms every 8 m across the middle band.
            let partition = (12.0..28.0).contains(&y) && (x.rem_euclid(8.0) - 4.0).abs() < 0.1;
            // Pillars 0.4 m square every 6 m in the corridors.
            let pillar = !(12.0..=28.0).contains(&y)
                && ((x - 3.0).rem_euclid(6.0) < 0.4)
                && (((y - 6.0).abs() < 0.2) || ((y - 34.0).abs() < 0.2));
            if outer || room_wall(12.0, 2.0) || room_wall(28.0, 6.0) || partition || pillar {
                g.cells[(cy * w + cx) as usize] = OCCUPIED;
            }
        }
    }
    g
}

fn global_plan(c: &mut Criterion) {
    let grid = floor();
    let costmap = Costmap::new(&grid, 0.87, 0.64, 0.05);
    let (start, goal) = ([2.0, 2.0], [98.0, 38.0]);
    let path = plan(&costmap, start, goal, &[]).expect("the floor is connected");
    let length: f64 = path
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum();
    eprintln!(
        "plan across 100 m x 40 m: {} waypoints, {length:.1} m",
        path.len()
    );
    c.bench_function("global_plan_100x40m_5cm", |b| {
        b.iter(|| plan(&costmap, start, goal, &[]))
    });
}

criterion_group!(benches, global_plan);
criterion_main!(benches);
