//! Floors at 5 cm that the benchmarks plan, cast and store on: made in code so that every
//! figure is reproducible from this crate alone.

use conav_protocol::grid::{OccupancyGrid, OCCUPIED};

/// A campus building's floor plan at 5 cm, 150 m × 220 m (3000 × 4400 cells): corridors
/// 2.4 m wide every 12 m each way, the blocks between them rooms of 6 m with 1.2 m doors,
/// walls 15 cm thick. Corridor crossings are at (12 i + 1.35, 12 j + 1.35).
pub fn campus() -> OccupancyGrid {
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

/// A 100 m × 40 m floor at 5 cm (2000 × 800 cells): outer walls, two long corridors, a
/// row of rooms with doorways, and pillars.
pub fn long_floor() -> OccupancyGrid {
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

/// A bare hall at 5 cm, `length_m` × `width_m` inside walls 15 cm thick; its inner floor
/// runs from (0, 0) to (length, width).
pub fn hall(length_m: f64, width_m: f64) -> OccupancyGrid {
    const WALL_M: f64 = 0.15;
    let r = 0.05;
    let (nx, ny) = (
        ((length_m + 2.0 * WALL_M) / r).round() as u32,
        ((width_m + 2.0 * WALL_M) / r).round() as u32,
    );
    let mut g = OccupancyGrid::new(r as f32, nx, ny, [-WALL_M as f32, -WALL_M as f32, 0.0]);
    let wall = (WALL_M / r).round() as u32;
    for y in 0..ny {
        for x in 0..nx {
            if x < wall || y < wall || x >= nx - wall || y >= ny - wall {
                g.cells[(y * nx + x) as usize] = OCCUPIED;
            }
        }
    }
    g
}
