//! The references of shared control: the rider's rollout s_user, the plan's s_global, and
//! their blend ŝ = η·s_user + (1 − η)·s_global.

use conav_protocol::{Pose2, Twist2};
use serde::{Deserialize, Serialize};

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

    /// The heading of segment `i` (from point `i` to `i + 1`); None for a point repeated.
    fn heading_of(&self, i: usize) -> Option<f64> {
        let (a, b) = (self.points.get(i)?, self.points.get(i + 1)?);
        let d = [b[0] - a[0], b[1] - a[1]];
        (d[0].hypot(d[1]) > 1e-6).then(|| d[1].atan2(d[0]))
    }

    /// How sharply the path turns at point `i` (rad; 0 at its ends).
    fn turn_at(&self, i: usize) -> f64 {
        match (
            i.checked_sub(1).and_then(|h| self.heading_of(h)),
            self.heading_of(i),
        ) {
            (Some(a), Some(b)) => wrap_angle(b - a).abs(),
            _ => 0.0,
        }
    }

    /// s_global: N + 1 states along the path from the chair's projection, spaced by the
    /// reference speed and stopping at the path's end, heading along the path.
    ///
    /// With `turn`, a point where the path turns by more than `min_turn_rad` is a corner
    /// the chair turns on in place: the states come to it and stop, and turn there at
    /// `rate_radps` to the heading of the path beyond, before they go on. A chair at such a
    /// corner (within [`CORNER_M`] of it) turns from the heading it has. Without, the
    /// states only follow the path, and the MPC, seeing the turn within its horizon,
    /// starts it early: it cuts the corner.
    pub fn sample(
        &mut self,
        at: Pose2,
        v_ref: f64,
        horizon: usize,
        dt: f64,
        turn: Option<TurnInPlace>,
    ) -> Vec<Pose2> {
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
        let sharp = |i: usize| turn.is_some_and(|c| self.turn_at(i) > c.min_turn_rad);
        // The heading the states have; it differs from the path's while they turn.
        let mut facing = heading;
        if turn.is_some() {
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            let corner =
                if seg + 2 < self.points.len() && sharp(seg + 1) && (1.0 - t) * len <= CORNER_M {
                    seg += 1;
                    pos = self.points[seg];
                    Some(seg)
                } else if seg > 0 && sharp(seg) && t * len <= CORNER_M {
                    Some(seg)
                } else {
                    None
                };
            if let Some(h) = corner.and_then(|c| self.heading_of(c)) {
                heading = h;
                if wrap_angle(heading - at.theta).abs() > ALIGNED_RAD {
                    facing = at.theta;
                } else {
                    facing = heading;
                }
            }
        }
        out.push(Pose2::new(pos[0], pos[1], facing));
        for _ in 1..=horizon {
            if let Some(c) = turn {
                let err = wrap_angle(heading - facing);
                if err != 0.0 {
                    let step = c.rate_radps * dt;
                    facing = if err.abs() <= step {
                        heading
                    } else {
                        wrap_angle(facing + step * err.signum())
                    };
                    out.push(Pose2::new(pos[0], pos[1], facing));
                    continue;
                }
            }
            let mut want = v_ref * dt;
            let mut corner = false;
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
                        if sharp(seg) {
                            // Stop on the corner; the next states turn there.
                            corner = true;
                            break;
                        }
                    } else {
                        break;
                    }
                }
            }
            if corner {
                facing = heading;
                heading = self.heading_of(seg).unwrap_or(heading);
            } else {
                facing = heading;
            }
            out.push(Pose2::new(pos[0], pos[1], facing));
        }
        out
    }
}

/// A chair this near a corner it turns on in place (m along the path, before or after it)
/// is at it.
pub const CORNER_M: f64 = 0.15;

/// Within this of the path's heading beyond a corner (rad), a chair there has turned.
const ALIGNED_RAD: f64 = 0.05;

/// Where the path turns sharply the chair turns in place (see [`PathTracker::sample`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TurnInPlace {
    /// A point where the path's heading changes by more than this is such a corner (rad) …
    pub min_turn_rad: f64,
    /// … and the chair turns on it at this rate (rad/s).
    pub rate_radps: f64,
}

impl Default for TurnInPlace {
    fn default() -> Self {
        Self {
            min_turn_rad: 0.5,
            rate_radps: 0.6,
        }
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
        let s = path.sample(Pose2::new(1.0, 0.3, 0.0), 0.5, 25, 0.1, None);
        assert_eq!(s.len(), 26);
        assert!((s[0].x - 1.0).abs() < 1e-9 && s[0].y.abs() < 1e-9);
        assert!((s[1].x - 1.05).abs() < 1e-9);
        assert!(s.iter().all(|p| p.theta.abs() < 1e-9));
        let near_end = path.sample(Pose2::new(9.9, 0.0, 0.0), 0.5, 25, 0.1, None);
        assert!(near_end.iter().all(|p| p.x <= 10.0 + 1e-9));
        assert!((near_end[25].x - 10.0).abs() < 0.02, "{:?}", near_end[25]);
    }

    #[test]
    fn the_projection_moves_past_a_long_first_segment() {
        let mut path = PathTracker::new(vec![[0.0, 0.0], [3.3, -0.5], [4.1, -0.3], [5.4, 0.5]]);
        let s = path.sample(Pose2::new(3.56, -0.40, 0.2), 0.5, 5, 0.1, None);
        assert!(s[0].x > 3.5, "{:?}", s[0]);
    }

    /// An L: 2 m east, then 2 m north (a 90° corner at (2, 0)).
    fn corner() -> PathTracker {
        PathTracker::new(vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    }

    #[test]
    fn at_a_sharp_corner_the_states_stop_and_turn_in_place_before_going_on() {
        let turn = TurnInPlace::default();
        let s = corner().sample(Pose2::new(1.5, 0.0, 0.0), 0.5, 40, 0.1, Some(turn));
        // Along the first leg, heading east, up to the corner and not past it …
        let at_corner = s.iter().position(|p| (p.x - 2.0).abs() < 1e-9).unwrap();
        assert!(s[..=at_corner].iter().all(|p| p.theta == 0.0 && p.y == 0.0));
        // … then on the corner, turning at the rate (0.06 rad a step) to north …
        let turning: Vec<&Pose2> = s[at_corner..].iter().take_while(|p| p.y == 0.0).collect();
        let quarter = std::f64::consts::FRAC_PI_2;
        assert_eq!(turning.len(), 1 + (quarter / 0.06).ceil() as usize, "{s:?}");
        for w in turning.windows(2) {
            assert!((w[1].theta - w[0].theta - 0.06).abs() < 1e-9 || w[1].theta == quarter);
        }
        // … then up the second leg, heading north.
        let after = &s[at_corner + turning.len()..];
        assert!(!after.is_empty() && after.iter().all(|p| p.theta == quarter && p.y > 0.0));
        // Without it, the states round the corner with no stop.
        let plain = corner().sample(Pose2::new(1.5, 0.0, 0.0), 0.5, 40, 0.1, None);
        assert_eq!(plain.iter().filter(|p| p.x == 2.0 && p.y == 0.0).count(), 1);
    }

    #[test]
    fn a_chair_at_the_corner_turns_from_its_own_heading_and_a_gentle_bend_is_followed() {
        let turn = TurnInPlace::default();
        // Stopped 10 cm short of the corner, half turned: the states start on the corner at
        // the chair's heading and turn on from there.
        let s = corner().sample(Pose2::new(1.9, 0.02, 0.8), 0.5, 20, 0.1, Some(turn));
        assert_eq!((s[0].x, s[0].y, s[0].theta), (2.0, 0.0, 0.8));
        assert!((s[1].theta - 0.86).abs() < 1e-9, "{:?}", s[1]);
        // Turned already (within 0.05 rad): straight on up the leg.
        let s = corner().sample(Pose2::new(2.0, 0.05, 1.55), 0.5, 5, 0.1, Some(turn));
        assert!(s.iter().all(|p| p.theta == std::f64::consts::FRAC_PI_2));
        assert!(s[5].y > s[0].y + 0.2);
        // A bend of 20° is no corner: followed as without.
        let bend = || PathTracker::new(vec![[0.0, 0.0], [2.0, 0.0], [4.0, 0.728]]);
        assert_eq!(
            bend().sample(Pose2::new(1.5, 0.0, 0.0), 0.5, 20, 0.1, Some(turn)),
            bend().sample(Pose2::new(1.5, 0.0, 0.0), 0.5, 20, 0.1, None)
        );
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
