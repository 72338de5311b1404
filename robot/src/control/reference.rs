//! The references of shared control: the rider's rollout s_user, the plan's s_global, and
//! their blend ŝ = η·s_user + (1 − η)·s_global.

use conav_protocol::{Pose2, Twist2};

use super::mpc::step;
use crate::geometry::wrap_angle;

/// s_user: the rider's current command held over the horizon (N + 1 states from `from`).
pub fn user_rollout(from: Pose2, command: Twist2, horizon: usize, dt: f64) -> Vec<Pose2> {
    let mut out = Vec::with_capacity(horizon + 1);
    out.push(from);
    for _ in 0..horizon {
        let last = *out.last().unwrap_or(&from);
        out.push(step(last, command, dt));
    }
    out
}

/// A path to follow, with the index of the chair's last projection onto it.
#[derive(Debug, Clone, Default)]
pub struct PathTracker {
    pub points: Vec<[f64; 2]>,
    progress: usize,
}

impl PathTracker {
    pub fn new(points: Vec<[f64; 2]>) -> Self {
        Self {
            points,
            progress: 0,
        }
    }

    /// The remaining length from the chair's projection to the end (m).
    pub fn remaining_m(&self, at: Pose2) -> f64 {
        let Some(next) = self.points.get(self.progress + 1) else {
            return self
                .points
                .last()
                .map_or(0.0, |p| (p[0] - at.x).hypot(p[1] - at.y));
        };
        let mut total = (next[0] - at.x).hypot(next[1] - at.y);
        for w in self.points[self.progress + 1..].windows(2) {
            total += (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        }
        total
    }

    /// The path still to go: `at`'s projection on it (as [`PathTracker::sample`] finds
    /// it, from the last projection on, without moving it), then the points after it.
    pub fn ahead_of(&self, at: Pose2) -> Vec<[f64; 2]> {
        if self.points.len() < 2 {
            return self.points.clone();
        }
        let (seg, t) = self.nearest(at);
        let (a, b) = (self.points[seg], self.points[seg + 1]);
        let mut out = vec![[a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]];
        out.extend_from_slice(&self.points[seg + 1..]);
        out
    }

    /// Moves the projection forward to the segment nearest `at` (never backwards, and only
    /// within a few metres past the best match, so a path that folds back is followed in
    /// order).
    fn project(&mut self, at: Pose2) -> (usize, f64) {
        let (seg, t) = self.nearest(at);
        self.progress = seg;
        (seg, t)
    }

    /// The segment nearest `at` and the fraction along it, searched from the last
    /// projection to 3 m of path past the best match.
    fn nearest(&self, at: Pose2) -> (usize, f64) {
        let mut best = (self.progress, 0.0, f64::INFINITY);
        let mut walked = 0.0;
        for i in self.progress..self.points.len().saturating_sub(1) {
            // Look no farther than 3 m of path past the best match so far.
            if walked > 3.0 {
                break;
            }
            let (a, b) = (self.points[i], self.points[i + 1]);
            let len2 = (b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2);
            let (t, dist) = crate::geometry::nearest_on_segment([at.x, at.y], a, b);
            if dist < best.2 {
                best = (i, t, dist);
                // Count only the path after the match.
                walked = -(len2.sqrt() * t);
            }
            walked += len2.sqrt();
        }
        (best.0, best.1)
    }

    /// s_global: N + 1 states along the path from the chair's projection, spaced by the
    /// reference speed and stopping at the path's end, heading along the path.
    pub fn sample(&mut self, at: Pose2, v_ref: f64, horizon: usize, dt: f64) -> Vec<Pose2> {
        let mut out = Vec::with_capacity(horizon + 1);
        if self.points.len() < 2 {
            let hold = self
                .points
                .first()
                .map_or(at, |p| Pose2::new(p[0], p[1], at.theta));
            out.resize(horizon + 1, hold);
            return out;
        }
        let (mut seg, t) = self.project(at);
        let a = self.points[seg];
        let b = self.points[seg + 1];
        let mut pos = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        let mut heading = (b[1] - a[1]).atan2(b[0] - a[0]);
        out.push(Pose2::new(pos[0], pos[1], heading));
        for _ in 1..=horizon {
            let mut want = v_ref * dt;
            while want > 1e-9 && seg + 1 < self.points.len() {
                let (start, end) = (self.points[seg], self.points[seg + 1]);
                heading = (end[1] - start[1]).atan2(end[0] - start[0]);
                let left = (end[0] - pos[0]).hypot(end[1] - pos[1]);
                if left > want {
                    let f = want / left;
                    pos = [
                        pos[0] + f * (end[0] - pos[0]),
                        pos[1] + f * (end[1] - pos[1]),
                    ];
                    want = 0.0;
                } else {
                    pos = end;
                    want -= left;
                    if seg + 2 < self.points.len() {
                        seg += 1;
                    } else {
                        break;
                    }
                }
            }
            out.push(Pose2::new(pos[0], pos[1], heading));
        }
        out
    }
}

/// ŝ_k = η·s_user,k + (1 − η)·s_global,k (headings interpolated the short way round).
pub fn blend(user: &[Pose2], global: &[Pose2], eta: f64) -> Vec<Pose2> {
    user.iter()
        .zip(global)
        .map(|(u, g)| {
            Pose2::new(
                eta * u.x + (1.0 - eta) * g.x,
                eta * u.y + (1.0 - eta) * g.y,
                wrap_angle(g.theta + eta * wrap_angle(u.theta - g.theta)),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn global_samples_are_spaced_by_the_reference_speed_and_stop_at_the_end() {
        let mut path = PathTracker::new(vec![[0.0, 0.0], [10.0, 0.0]]);
        let s = path.sample(Pose2::new(1.0, 0.3, 0.0), 0.5, 25, 0.1);
        assert_eq!(s.len(), 26);
        assert!((s[0].x - 1.0).abs() < 1e-9 && s[0].y.abs() < 1e-9);
        assert!((s[1].x - 1.05).abs() < 1e-9);
        assert!(s.iter().all(|p| p.theta.abs() < 1e-9));
        let near_end = path.sample(Pose2::new(9.9, 0.0, 0.0), 0.5, 25, 0.1);
        assert!(near_end.iter().all(|p| p.x <= 10.0 + 1e-9));
        assert!((near_end[25].x - 10.0).abs() < 0.02, "{:?}", near_end[25]);
    }

    #[test]
    fn the_projection_moves_past_a_long_first_segment() {
        let mut path = PathTracker::new(vec![[0.0, 0.0], [3.3, -0.5], [4.1, -0.3], [5.4, 0.5]]);
        let s = path.sample(Pose2::new(3.56, -0.40, 0.2), 0.5, 5, 0.1);
        assert!(s[0].x > 3.5, "{:?}", s[0]);
    }

    #[test]
    fn blend_weights_positions_and_headings() {
        let u = vec![Pose2::new(0.0, 1.0, 1.0)];
        let g = vec![Pose2::new(0.0, 0.0, 0.0)];
        let b = blend(&u, &g, 0.25);
        assert!((b[0].y - 0.25).abs() < 1e-12 && (b[0].theta - 0.25).abs() < 1e-12);
        assert_eq!(blend(&u, &g, 0.0)[0], g[0]);
    }
}
