//! Planar rigid transforms, named by their frames.
//!
//! A [`Pose2`] read as a transform takes coordinates in its child frame to its parent's:
//! `map_from_base` places `base_link` in `map`. So `compose(map_from_odom, odom_from_base)`
//! is `map_from_base`, and [`transform_point`] turns a `point_in_base` into a `point_in_map`.
//! `Pose2` stays the wire type; these functions are the one place its algebra is written.
//! (3D mounts live in `perception::transform`.)

use std::collections::VecDeque;

use conav_protocol::Pose2;

/// ⌊v / size⌋: the index of the cell of `size` that holds `v`, cells counted from 0 (NaN
/// gives 0, and what is beyond `i64` saturates, as `floor() as i64` does). Every grid key is
/// made by it: without SSE4.1, `f64::floor` is a call into libm, and this is inline.
#[inline]
pub fn cell(v: f64, size: f64) -> i64 {
    let q = v / size;
    let i = q as i64;
    i.saturating_sub(i64::from((i as f64) > q))
}

/// `y.atan2(x)` within 2·10⁻⁸ rad, inline: for binning many points by bearing, where
/// libm's correctly rounded `atan2` cost as much as the rest of the work. The octant is
/// folded onto [0, 1] and arctan taken there by Abramowitz and Stegun's 4.4.49 polynomial.
/// Exact on the axes; (0, 0) gives 0.
#[inline]
pub fn bearing(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    const A: [f64; 8] = [
        -0.333_331_452_8,
        0.199_935_508_5,
        -0.142_088_994_4,
        0.106_562_639_3,
        -0.075_289_640_0,
        0.042_909_613_8,
        -0.016_165_736_7,
        0.002_866_225_7,
    ];
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ay > ax { (ax, ay) } else { (ay, ax) };
    if hi == 0.0 {
        return 0.0;
    }
    let t = lo / hi;
    let t2 = t * t;
    let p = A.iter().rev().fold(0.0, |p, a| p * t2 + a);
    let mut a = t + t * t2 * p;
    if ay > ax {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 {
        -a
    } else {
        a
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

/// `a_from_b ∘ b_from_c = a_from_c`.
pub fn compose(a_from_b: Pose2, b_from_c: Pose2) -> Pose2 {
    let [x, y] = transform_point(a_from_b, [b_from_c.x, b_from_c.y]);
    Pose2::new(x, y, wrap_angle(a_from_b.theta + b_from_c.theta))
}

/// `b_from_a` from `a_from_b`.
pub fn inverse(a_from_b: Pose2) -> Pose2 {
    let (s, c) = a_from_b.theta.sin_cos();
    Pose2::new(
        -c * a_from_b.x - s * a_from_b.y,
        s * a_from_b.x - c * a_from_b.y,
        wrap_angle(-a_from_b.theta),
    )
}

/// `b_from_c` from `a_from_b` and `a_from_c`: where c is, seen from b.
pub fn relative(a_from_b: Pose2, a_from_c: Pose2) -> Pose2 {
    let [x, y] = point_relative(a_from_b, [a_from_c.x, a_from_c.y]);
    Pose2::new(x, y, wrap_angle(a_from_c.theta - a_from_b.theta))
}

/// `point_in_a` from `a_from_b` and `point_in_b`.
pub fn transform_point(a_from_b: Pose2, point_in_b: [f64; 2]) -> [f64; 2] {
    Rigid2::of(a_from_b).apply(point_in_b)
}

/// `point_in_b` from `a_from_b` and `point_in_a`.
pub fn point_relative(a_from_b: Pose2, point_in_a: [f64; 2]) -> [f64; 2] {
    Rigid2::of(a_from_b).apply_inverse(point_in_a)
}

/// The point of segment `a`–`b` nearest `p`: its fraction along the segment (0 at `a`; 0
/// for a segment of no length) and its distance from `p`.
pub fn nearest_on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (t, (a[0] + t * d[0] - p[0]).hypot(a[1] + t * d[1] - p[1]))
}

/// `a_from_b` with its rotation's sine and cosine worked out once, for the many points
/// one pose places (a libm `sin_cos` per point cost more than the rest of the placing).
#[derive(Debug, Clone, Copy)]
pub struct Rigid2 {
    x: f64,
    y: f64,
    sin: f64,
    cos: f64,
}

impl Rigid2 {
    pub fn of(a_from_b: Pose2) -> Self {
        let (sin, cos) = a_from_b.theta.sin_cos();
        Self {
            x: a_from_b.x,
            y: a_from_b.y,
            sin,
            cos,
        }
    }

    /// The pose at (x, y) whose heading has this sine and cosine.
    pub fn from_sin_cos(x: f64, y: f64, [sin, cos]: [f64; 2]) -> Self {
        Self { x, y, sin, cos }
    }

    /// The heading's (sin, cos).
    pub fn sin_cos(&self) -> [f64; 2] {
        [self.sin, self.cos]
    }

    /// The heading's (sin, cos) turned by `by` rad: for the small turns between two poses
    /// a few milliseconds apart, by series (|by| ≤ 0.05 rad: within 10⁻¹⁶ of libm's, which
    /// costs a `sin_cos` and its rounding-mode switches each time); larger ones by libm.
    pub fn turned(sc: [f64; 2], by: f64) -> [f64; 2] {
        let (s, c) = if by.abs() <= 0.05 {
            let b2 = by * by;
            (
                by * (1.0 - b2 / 6.0 * (1.0 - b2 / 20.0 * (1.0 - b2 / 42.0))),
                1.0 - b2 / 2.0 * (1.0 - b2 / 12.0 * (1.0 - b2 / 30.0 * (1.0 - b2 / 56.0))),
            )
        } else {
            by.sin_cos()
        };
        [sc[0] * c + sc[1] * s, sc[1] * c - sc[0] * s]
    }

    /// `point_in_a` from `point_in_b`.
    #[inline]
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = (self.sin, self.cos);
        [self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]]
    }

    /// `point_in_b` from `point_in_a`.
    #[inline]
    pub fn apply_inverse(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = (self.sin, self.cos);
        let (dx, dy) = (p[0] - self.x, p[1] - self.y);
        [c * dx + s * dy, -s * dx + c * dy]
    }
}

/// The pose a fraction `f` of the way from `a` to `b` (heading the short way round).
pub fn interpolate(a: Pose2, b: Pose2, f: f64) -> Pose2 {
    Pose2::new(
        a.x + f * (b.x - a.x),
        a.y + f * (b.y - a.y),
        wrap_angle(a.theta + f * wrap_angle(b.theta - a.theta)),
    )
}

/// Recent stamped poses of one frame in another, to ask where the chair was at a past
/// instant (a LiDAR point's firing time).
#[derive(Debug, Clone)]
pub struct PoseHistory {
    span_s: f64,
    poses: VecDeque<(f64, Pose2)>,
}

impl PoseHistory {
    /// Keeps `span_s` seconds of poses.
    pub fn new(span_s: f64) -> Self {
        Self {
            span_s,
            poses: VecDeque::new(),
        }
    }

    /// Adds the pose at `t` (times must not decrease) and forgets what is too old.
    pub fn push(&mut self, t: f64, pose: Pose2) {
        self.poses.push_back((t, pose));
        while self.poses.front().is_some_and(|(s, _)| t - s > self.span_s) {
            self.poses.pop_front();
        }
    }

    /// Re-expresses every pose as `correction ∘ pose` (the frame they are in was moved).
    pub fn correct(&mut self, correction: Pose2) {
        for (_, p) in &mut self.poses {
            *p = compose(correction, *p);
        }
    }

    /// The pose at `t`, interpolated (clamped to the ends); None while empty.
    pub fn at(&self, t: f64) -> Option<Pose2> {
        let (first, last) = (self.poses.front()?, self.poses.back()?);
        if t <= first.0 {
            return Some(first.1);
        }
        if t >= last.0 {
            return Some(last.1);
        }
        let i = self.poses.partition_point(|(s, _)| *s <= t);
        let (t0, a) = *self.poses.get(i.checked_sub(1)?)?;
        let (t1, b) = *self.poses.get(i)?;
        let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
        Some(interpolate(a, b, f))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bearing_is_atan2_within_its_bound() {
        let mut worst: f64 = 0.0;
        for i in 0..20_000 {
            let a = -std::f64::consts::PI + i as f64 * std::f64::consts::TAU / 20_000.0;
            for r in [1e-3, 0.7, 3.0, 120.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                worst = worst.max((bearing(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst < 2e-8, "{worst}");
        for (y, x) in [(0.0, 2.0), (2.0, 0.0), (0.0, -2.0), (-2.0, 0.0), (0.0, 0.0)] {
            assert_eq!(bearing(y, x), y.atan2(x), "({y}, {x})");
        }
    }

    #[test]
    fn a_heading_turned_by_series_is_libm_s_within_its_bound() {
        let mut worst: f64 = 0.0;
        for i in 0..2_000 {
            let theta = -3.2 + 6.4 * i as f64 / 2_000.0;
            let (s, c) = theta.sin_cos();
            for k in -50..=50 {
                let by = 0.001 * f64::from(k) + 1e-7 * i as f64;
                let [ts, tc] = Rigid2::turned([s, c], by);
                let (es, ec) = (theta + by).sin_cos();
                worst = worst.max((ts - es).abs()).max((tc - ec).abs());
            }
        }
        assert!(worst < 1e-15, "{worst}");
        // Beyond the series' reach, libm's.
        let [s, c] = Rigid2::turned([0.0, 1.0], 1.0);
        assert_eq!([s, c], [1f64.sin(), 1f64.cos()]);
    }

    #[test]
    fn a_cell_index_is_the_floor_of_the_quotient() {
        for v in [
            -2.5, -1.0, -0.999, -1e-12, -0.0, 0.0, 0.3, 0.5, 1.0, 7.77, 1e300, -1e300,
        ] {
            for size in [0.05, 0.1, 0.4, 1.0] {
                assert_eq!(cell(v, size), (v / size).floor() as i64, "{v} / {size}");
            }
        }
        assert_eq!(cell(f64::NAN, 0.1), 0);
    }

    fn close(a: Pose2, b: Pose2) -> bool {
        (a.x - b.x).abs() < 1e-12 && (a.y - b.y).abs() < 1e-12 && (a.theta - b.theta).abs() < 1e-12
    }

    #[test]
    fn compose_inverse_and_relative_agree() {
        let map_from_odom = Pose2::new(2.0, -1.0, 0.7);
        let odom_from_base = Pose2::new(0.5, 0.25, -2.9);
        let map_from_base = compose(map_from_odom, odom_from_base);
        assert!(close(
            compose(inverse(map_from_odom), map_from_base),
            odom_from_base
        ));
        assert!(close(
            relative(map_from_odom, map_from_base),
            odom_from_base
        ));
        assert!(close(
            compose(map_from_base, inverse(map_from_base)),
            Pose2::default()
        ));
        let point_in_base = [1.0, -0.5];
        let point_in_map = transform_point(map_from_base, point_in_base);
        let back = point_relative(map_from_base, point_in_map);
        assert!((back[0] - 1.0).abs() < 1e-12 && (back[1] + 0.5).abs() < 1e-12);
    }

    #[test]
    fn wrap_angle_stays_in_range() {
        for a in [-10.0, -3.2, 0.0, 3.2, 7.0, 100.0] {
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI);
            assert!(((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9);
        }
    }

    #[test]
    fn history_interpolates_the_short_way_round_and_forgets() {
        let mut h = PoseHistory::new(0.5);
        assert!(h.at(0.0).is_none());
        h.push(0.0, Pose2::new(0.0, 0.0, 3.0));
        h.push(0.1, Pose2::new(1.0, 0.0, -3.0));
        let mid = h.at(0.05).unwrap();
        assert!((mid.x - 0.5).abs() < 1e-12);
        assert!(mid.theta.abs() > 3.0, "through ±π, not through 0: {mid:?}");
        assert_eq!(h.at(-1.0).unwrap().x, 0.0);
        h.push(0.7, Pose2::new(7.0, 0.0, 0.0));
        assert_eq!(h.at(0.0).unwrap().x, 7.0, "older than 0.5 s forgotten");
    }
}
