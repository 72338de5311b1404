//! The 2D occupancy grid the planner can use, projected from the registered 3D scans the
//! way RTAB-Map does it: returns in the chair's height band (from just above the floor to
//! the chair's height and a margin) are obstacles, the cells a ray crosses on its way to
//! them and the floor's returns are free, the rest unknown. Log-odds per 5 cm cell, in
//! 64 × 64 chunks so the map grows where the chair goes.

use crate::hashing::CellMap;

use conav_protocol::grid::{OccupancyGrid, FREE, OCCUPIED, UNKNOWN};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OccupancyConfig {
    /// Cell edge (m): the planner's.
    pub resolution_m: f64,
    /// Returns from this high above the floor (m) …
    pub min_height_m: f64,
    /// … to this high are obstacles (m): the chair with its rider and a margin.
    pub max_height_m: f64,
    /// Rays are traced this far at most (m): beyond, free space is not claimed.
    pub max_ray_m: f64,
    /// Log-odds added for a hit and for a miss, and the clamp.
    pub hit: f64,
    pub miss: f64,
    pub clamp: f64,
    /// A cell is occupied above this probability, free below `free`.
    pub occupied: f64,
    pub free: f64,
}

impl Default for OccupancyConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.05,
            min_height_m: 0.04,
            max_height_m: 1.5,
            max_ray_m: 12.0,
            hit: 0.85,
            miss: -0.4,
            clamp: 3.5,
            occupied: 0.65,
            free: 0.25,
        }
    }
}

const CHUNK: i64 = 64;

#[derive(Debug, Clone)]
pub struct OccupancyMap {
    cfg: OccupancyConfig,
    chunks: CellMap<(i64, i64), Vec<f32>>,
    /// One scan's marks on a window around the sensor (see `integrate`), all 0 between
    /// scans.
    marks: Vec<u8>,
}

/// A cell's mark while a scan is folded in: crossed by a ray, or hit.
const CROSSED: u8 = 1;
const HIT: u8 = 2;

impl OccupancyMap {
    pub fn new(cfg: OccupancyConfig) -> Self {
        Self {
            cfg,
            chunks: CellMap::default(),
            marks: Vec::new(),
        }
    }

    pub fn resolution_m(&self) -> f64 {
        self.cfg.resolution_m
    }

    /// The heights (m above the floor) whose returns are obstacles.
    pub fn band(&self) -> [f64; 2] {
        [self.cfg.min_height_m, self.cfg.max_height_m]
    }

    /// Marks the cells under the chair's own box (`base_link`: x from, x to, y from, y to)
    /// at `pose` free: the chair stands there, and its seat hides the floor beneath from
    /// the LiDAR, so the planner would otherwise find the chair boxed in by unknown cells.
    pub fn clear_body(&mut self, pose: conav_protocol::Pose2, body: [f64; 4]) {
        let r = self.cfg.resolution_m;
        let (s, c) = pose.theta.sin_cos();
        let steps = |a: f64, b: f64| ((b - a) / (0.5 * r)).ceil().max(1.0) as usize;
        let (nx, ny) = (steps(body[0], body[1]), steps(body[2], body[3]));
        let mut cells = Vec::with_capacity((nx + 1) * (ny + 1));
        for i in 0..=nx {
            for j in 0..=ny {
                let bx = body[0] + (body[1] - body[0]) * i as f64 / nx as f64;
                let by = body[2] + (body[3] - body[2]) * j as f64 / ny as f64;
                cells.push(self.cell(pose.x + c * bx - s * by, pose.y + s * bx + c * by));
            }
        }
        cells.sort_unstable();
        cells.dedup();
        let clamp = self.cfg.clamp;
        for cell in cells {
            self.add(cell, -2.0 * clamp);
        }
    }

    /// Forgets every cell (before the grid is projected again).
    pub fn clear(&mut self) {
        self.chunks.clear();
    }

    /// Its settings: an empty map like it is `OccupancyMap::new(map.config())`.
    pub fn config(&self) -> OccupancyConfig {
        self.cfg
    }

    fn cell(&self, x: f64, y: f64) -> (i64, i64) {
        let r = self.cfg.resolution_m;
        (crate::geometry::cell(x, r), crate::geometry::cell(y, r))
    }

    fn add(&mut self, c: (i64, i64), delta: f64) {
        let (delta, clamp) = (delta as f32, self.cfg.clamp as f32);
        let key = (c.0.div_euclid(CHUNK), c.1.div_euclid(CHUNK));
        let chunk = self
            .chunks
            .entry(key)
            .or_insert_with(|| vec![0.0; (CHUNK * CHUNK) as usize]);
        let i = (c.1.rem_euclid(CHUNK) * CHUNK + c.0.rem_euclid(CHUNK)) as usize;
        if let Some(v) = chunk.get_mut(i) {
            *v = (*v + delta).clamp(-clamp, clamp);
        }
    }

    fn log_odds(&self, c: (i64, i64)) -> Option<f32> {
        let chunk = self
            .chunks
            .get(&(c.0.div_euclid(CHUNK), c.1.div_euclid(CHUNK)))?;
        chunk
            .get((c.1.rem_euclid(CHUNK) * CHUNK + c.0.rem_euclid(CHUNK)) as usize)
            .copied()
    }

    /// Folds in one registered scan: the sensor's position and the points, both in `map`
    /// (z above the floor).
    pub fn integrate(&mut self, sensor_in_map: Vector3<f64>, points_in_map: &[Vector3<f64>]) {
        let cfg = self.cfg;
        let from = self.cell(sensor_in_map.x, sensor_in_map.y);
        // Each cell counts once per scan, a hit over a miss: every cell a ray reaches lies
        // within `max_ray_m` of the sensor, so a square window around it holds the scan's
        // marks, and the cells are listed as they are first marked.
        let half = (cfg.max_ray_m / cfg.resolution_m).ceil() as i64 + 2;
        let side = 2 * half + 1;
        let mut marks = std::mem::take(&mut self.marks);
        marks.resize((side * side) as usize, 0);
        let mut touched = Vec::new();
        let mut mark = |c: (i64, i64), m: u8| {
            let (x, y) = (c.0 - from.0 + half, c.1 - from.1 + half);
            if !(0..side).contains(&x) || !(0..side).contains(&y) {
                return;
            }
            let slot = &mut marks[(y * side + x) as usize];
            if *slot == 0 {
                touched.push(c);
            }
            *slot = (*slot).max(m);
        };
        for p in points_in_map {
            let (dx, dy) = (p.x - sensor_in_map.x, p.y - sensor_in_map.y);
            let planar = (dx * dx + dy * dy).sqrt();
            if !planar.is_finite() {
                continue;
            }
            let obstacle = (cfg.min_height_m..=cfg.max_height_m).contains(&p.z);
            let floor = p.z < cfg.min_height_m;
            if !obstacle && !floor {
                continue; // above the chair: says nothing of the floor below
            }
            let to = self.cell(p.x, p.y);
            // Free space along the ray (not past `max_ray_m`), then the end.
            let reach = (cfg.max_ray_m / planar.max(1e-9)).min(1.0);
            let end = (
                from.0 + ((to.0 - from.0) as f64 * reach).round() as i64,
                from.1 + ((to.1 - from.1) as f64 * reach).round() as i64,
            );
            trace(from, end, |c| {
                if c != to {
                    mark(c, CROSSED);
                }
            });
            if obstacle && reach >= 1.0 {
                mark(to, HIT);
            } else if floor && reach >= 1.0 {
                mark(to, CROSSED);
            }
        }
        for c in touched {
            let slot = &mut marks[((c.1 - from.1 + half) * side + (c.0 - from.0 + half)) as usize];
            let delta = if *slot == HIT { cfg.hit } else { cfg.miss };
            *slot = 0;
            self.add(c, delta);
        }
        self.marks = marks;
    }

    /// The grid of every cell seen so far (free, occupied, or the probability in percent in
    /// between; unknown where nothing was seen), with `margin_m` of unknown around it.
    pub fn to_grid(&self, stamp: f64) -> Option<OccupancyGrid> {
        let (mut lo, mut hi) = ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN));
        for (cx, cy) in self.chunks.keys() {
            lo = (lo.0.min(cx * CHUNK), lo.1.min(cy * CHUNK));
            hi = (hi.0.max((cx + 1) * CHUNK), hi.1.max((cy + 1) * CHUNK));
        }
        if lo.0 > hi.0 {
            return None;
        }
        let (w, h) = ((hi.0 - lo.0) as u32, (hi.1 - lo.1) as u32);
        let r = self.cfg.resolution_m;
        let origin = [(lo.0 as f64 * r) as f32, (lo.1 as f64 * r) as f32, 0.0];
        let mut grid = OccupancyGrid::new(r as f32, w, h, origin);
        grid.stamp = stamp;
        for (i, v) in grid.cells.iter_mut().enumerate() {
            let c = (
                lo.0 + (i as i64 % i64::from(w)),
                lo.1 + (i as i64 / i64::from(w)),
            );
            *v = match self.log_odds(c) {
                None => UNKNOWN,
                Some(0.0) => UNKNOWN,
                Some(l) => {
                    let p = 1.0 - 1.0 / (1.0 + f64::from(l).exp());
                    if p >= self.cfg.occupied {
                        OCCUPIED
                    } else if p <= self.cfg.free {
                        FREE
                    } else {
                        (p * 100.0).round().clamp(1.0, 99.0) as u8
                    }
                }
            };
        }
        Some(grid)
    }
}

/// Every cell on the line from `a` to `b` (Bresenham), `a` and `b` included.
fn trace(a: (i64, i64), b: (i64, i64), mut visit: impl FnMut((i64, i64))) {
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = ((b.0 - a.0).signum(), (b.1 - a.1).signum());
    let (mut x, mut y, mut err) = (a.0, a.1, dx + dy);
    loop {
        visit((x, y));
        if (x, y) == b {
            return;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_seen_a_few_times_is_occupied_the_way_to_it_free_and_behind_it_unknown() {
        let mut map = OccupancyMap::new(OccupancyConfig::default());
        let wall: Vec<Vector3<f64>> = (0..40)
            .map(|i| Vector3::new(2.0, -1.0 + 0.05 * f64::from(i), 0.5))
            .collect();
        let sensor = Vector3::new(0.0, 0.0, 0.9);
        for _ in 0..4 {
            map.integrate(sensor, &wall);
        }
        let g = map.to_grid(1.0).unwrap();
        let at = |x: f64, y: f64| {
            g.cell_of(x, y)
                .and_then(|(cx, cy)| g.get(cx, cy))
                .unwrap_or(UNKNOWN)
        };
        assert_eq!(at(2.01, 0.0), OCCUPIED);
        assert_eq!(at(1.0, 0.0), FREE);
        assert_eq!(at(2.5, 0.0), UNKNOWN, "behind the wall");
        // Points above the chair say nothing; floor returns clear the floor.
        let mut map = OccupancyMap::new(OccupancyConfig::default());
        for _ in 0..4 {
            map.integrate(
                sensor,
                &[Vector3::new(1.0, 1.0, 2.5), Vector3::new(-1.0, 0.0, 0.0)],
            );
        }
        let g = map.to_grid(1.0).unwrap();
        let at = |x: f64, y: f64| g.cell_of(x, y).and_then(|(cx, cy)| g.get(cx, cy));
        assert_eq!(at(1.01, 1.01), Some(UNKNOWN));
        assert_eq!(at(-0.99, 0.01), Some(FREE));
    }
}
