//! Localisation on a given map: each registered revolution is matched against the map's
//! occupancy grid, so the pose stays bounded to the map instead of drifting with the
//! odometry.
//!
//! The grid's occupied cells become a field of the nearest occupied cell's centre (so the
//! distance to it is exact and smooth, not stepped by the cells), capped at a reach.
//! The scan's returns in the chair's height band, placed by the odometry's pose, are pulled
//! onto it by a few Gauss–Newton steps over (x, y, yaw), with a robust kernel, and the
//! odometry's pose as a prior, so one revolution moves the pose a little and a steady
//! disagreement is corrected over a few.

use conav_protocol::grid::OCCUPIED;
use conav_protocol::{OccupancyGrid, Pose2};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::wrap_angle;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MatchConfig {
    /// Distances are computed up to this (m); a point farther from any wall is not used.
    pub reach_m: f64,
    /// The robust kernel's scale (m).
    pub kernel_m: f64,
    /// Gauss–Newton steps per revolution.
    pub iterations: usize,
    /// How far one revolution may move the pose from the odometry's (σ, m and rad).
    pub step_sigma_m: f64,
    pub step_sigma_rad: f64,
    /// A return's distance to the map is this uncertain (m).
    pub point_sigma_m: f64,
    /// Fewer matched returns than this and the revolution is not matched.
    pub min_points: usize,
}

impl Default for MatchConfig {
    fn default() -> Self {
        Self {
            reach_m: 0.5,
            kernel_m: 0.1,
            iterations: 5,
            step_sigma_m: 0.02,
            step_sigma_rad: 0.01,
            point_sigma_m: 0.05,
            min_points: 50,
        }
    }
}

/// For each cell of a grid, its nearest occupied cell within a reach.
#[derive(Debug, Clone)]
pub struct DistanceField {
    resolution_m: f64,
    origin: [f64; 2],
    width: usize,
    height: usize,
    reach_m: f64,
    /// Index of the nearest occupied cell (u32::MAX: none within the reach).
    nearest: Vec<u32>,
}

impl DistanceField {
    /// Two raster passes propagating each cell's nearest occupied cell from its
    /// neighbours (the 8SSEDT idea): exact or within a cell of it.
    pub fn new(grid: &OccupancyGrid, reach_m: f64) -> Self {
        let (w, h) = (grid.width as usize, grid.height as usize);
        let res = f64::from(grid.resolution_m);
        let none = u32::MAX;
        let mut nearest: Vec<u32> = grid
            .cells
            .iter()
            .enumerate()
            .map(|(i, &c)| if c == OCCUPIED { i as u32 } else { none })
            .collect();
        let d2 = |i: usize, n: u32| -> i64 {
            if n == none {
                return i64::MAX;
            }
            let (ax, ay) = ((i % w) as i64, (i / w) as i64);
            let (bx, by) = ((n as usize % w) as i64, (n as usize / w) as i64);
            (ax - bx).pow(2) + (ay - by).pow(2)
        };
        let relax = |i: usize, j: usize, nearest: &mut Vec<u32>| {
            let candidate = nearest[j];
            if d2(i, candidate) < d2(i, nearest[i]) {
                nearest[i] = candidate;
            }
        };
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if x > 0 {
                    relax(i, i - 1, &mut nearest);
                }
                if y > 0 {
                    relax(i, i - w, &mut nearest);
                    if x > 0 {
                        relax(i, i - w - 1, &mut nearest);
                    }
                    if x + 1 < w {
                        relax(i, i - w + 1, &mut nearest);
                    }
                }
            }
            for x in (0..w.saturating_sub(1)).rev() {
                relax(y * w + x, y * w + x + 1, &mut nearest);
            }
        }
        for y in (0..h).rev() {
            for x in (0..w).rev() {
                let i = y * w + x;
                if x + 1 < w {
                    relax(i, i + 1, &mut nearest);
                }
                if y + 1 < h {
                    relax(i, i + w, &mut nearest);
                    if x + 1 < w {
                        relax(i, i + w + 1, &mut nearest);
                    }
                    if x > 0 {
                        relax(i, i + w - 1, &mut nearest);
                    }
                }
            }
            for x in 1..w {
                relax(y * w + x, y * w + x - 1, &mut nearest);
            }
        }
        let reach_cells2 = ((reach_m / res).ceil() as i64 + 1).pow(2);
        for (i, n) in nearest.iter_mut().enumerate() {
            if d2(i, *n) > reach_cells2 {
                *n = none;
            }
        }
        Self {
            resolution_m: res,
            origin: [f64::from(grid.origin[0]), f64::from(grid.origin[1])],
            width: w,
            height: h,
            reach_m,
            nearest,
        }
    }

    /// The grid's cell edge (m).
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }

    /// The distance from `p` to the nearest occupied cell's centre (the likelihood field's
    /// distance), and its gradient; None outside the grid or beyond the reach. A grid built
    /// from scans has its walls' faces in the cells their returns fell in, so returns align
    /// with those centres to within half a cell, and better on average.
    pub fn sample(&self, p: [f64; 2]) -> Option<(f64, [f64; 2])> {
        let fx = (p[0] - self.origin[0]) / self.resolution_m;
        let fy = (p[1] - self.origin[1]) / self.resolution_m;
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (x, y) = (fx as usize, fy as usize);
        if x >= self.width || y >= self.height {
            return None;
        }
        let n = *self.nearest.get(y * self.width + x)?;
        if n == u32::MAX {
            return None;
        }
        let (nx, ny) = (
            (n as usize % self.width) as f64,
            (n as usize / self.width) as f64,
        );
        let centre = [
            self.origin[0] + (nx + 0.5) * self.resolution_m,
            self.origin[1] + (ny + 0.5) * self.resolution_m,
        ];
        let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
        let r = dx.hypot(dy);
        if r >= self.reach_m {
            return None;
        }
        let grad = if r > 1e-9 {
            [dx / r, dy / r]
        } else {
            [0.0, 0.0]
        };
        Some((r, grad))
    }
}

/// The result of matching one revolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    pub map_from_base: Pose2,
    pub points: usize,
    /// The mean distance of the matched returns to the map after matching (m).
    pub mean_distance_m: f64,
}

/// Matches `points_in_base` (x, y of returns in the chair's height band) placed by
/// `predicted` against `field`.
pub fn match_scan(
    field: &DistanceField,
    points_in_base: &[[f64; 2]],
    predicted: Pose2,
    cfg: &MatchConfig,
) -> Option<Match> {
    let mut pose = predicted;
    let point_info = cfg.point_sigma_m.powi(-2);
    let prior = Vector3::new(
        cfg.step_sigma_m.powi(-2),
        cfg.step_sigma_m.powi(-2),
        cfg.step_sigma_rad.powi(-2),
    );
    let mut used = 0;
    let mut sum = 0.0;
    for _ in 0..cfg.iterations {
        let (s, c) = pose.theta.sin_cos();
        let mut h = Matrix3::<f64>::zeros();
        let mut g = Vector3::<f64>::zeros();
        used = 0;
        sum = 0.0;
        for p in points_in_base {
            let q = [pose.x + c * p[0] - s * p[1], pose.y + s * p[0] + c * p[1]];
            let Some((r, grad)) = field.sample(q) else {
                continue;
            };
            let dq_dtheta = [-s * p[0] - c * p[1], c * p[0] - s * p[1]];
            let j = Vector3::new(
                grad[0],
                grad[1],
                grad[0] * dq_dtheta[0] + grad[1] * dq_dtheta[1],
            );
            let w = point_info / (1.0 + (r / cfg.kernel_m).powi(2)).powi(2);
            h += w * j * j.transpose();
            g += w * r * j;
            used += 1;
            sum += r;
        }
        if used < cfg.min_points {
            return None;
        }
        let e = Vector3::new(
            pose.x - predicted.x,
            pose.y - predicted.y,
            wrap_angle(pose.theta - predicted.theta),
        );
        let h = h + Matrix3::from_diagonal(&prior);
        let g = g + prior.component_mul(&e);
        let delta = h.cholesky()?.solve(&(-g));
        pose = Pose2::new(
            pose.x + delta.x,
            pose.y + delta.y,
            wrap_angle(pose.theta + delta.z),
        );
        if delta.norm() < 1e-5 {
            break;
        }
    }
    Some(Match {
        map_from_base: pose,
        points: used,
        mean_distance_m: sum / used.max(1) as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6 m × 4 m room's walls at 5 cm.
    fn room() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.05, 160, 120, [-1.0, -1.0, 0.0]);
        for cy in 0..120u32 {
            for cx in 0..160u32 {
                let (x, y) = g.center_of(cx, cy);
                // One row of cells on each face, as a grid built from scans has.
                let on = |v: f64, at: f64| (v - at).abs() < 0.026;
                let wall = (on(x, 0.025) || on(x, 5.975)) && (0.0..=4.0).contains(&y)
                    || (on(y, 0.025) || on(y, 3.975)) && (0.0..=6.0).contains(&x);
                if wall {
                    g.cells[(cy * 160 + cx) as usize] = OCCUPIED;
                }
            }
        }
        g
    }

    #[test]
    fn a_drifted_pose_is_pulled_back_onto_the_walls() {
        let field = DistanceField::new(&room(), 0.5);
        let truth = Pose2::new(2.0, 1.5, 0.2);
        // Returns from the walls as seen from the truth, in base_link.
        let (s, c) = truth.theta.sin_cos();
        let mut scan = Vec::new();
        for i in 0..120 {
            let t = f64::from(i) / 120.0;
            for w in [
                [6.0 * t, 0.0],
                [6.0 * t, 4.0],
                [0.0, 4.0 * t],
                [6.0, 4.0 * t],
            ] {
                let (dx, dy) = (w[0] - truth.x, w[1] - truth.y);
                scan.push([c * dx + s * dy, -s * dx + c * dy]);
            }
        }
        // Each revolution moves it a little (the prior): forty revolutions, four seconds.
        let mut pose = Pose2::new(2.12, 1.42, 0.23);
        for _ in 0..40 {
            pose = match_scan(&field, &scan, pose, &MatchConfig::default())
                .unwrap()
                .map_from_base;
        }
        // The wall cells' centres lie 2.5 cm inside the faces the returns came from: half a
        // cell is the grid's own resolution.
        let err = (pose.x - truth.x).hypot(pose.y - truth.y);
        assert!(
            err < 0.025 && (pose.theta - truth.theta).abs() < 0.005,
            "{pose:?}"
        );
        assert!((field.sample([1.0, 1.0]).is_none()), "beyond the reach");
    }
}
