//! Free space from a revolution's rays: a remembered obstacle point that most of this
//! revolution's rays at its bearing and height passed through, ending beyond it, is not
//! there.
//!
//! The memory keeps one point per square for seconds, so it gathers the range noise's
//! outliers in front of every surface (3 cm of noise puts returns 9–10 cm short of a wall
//! now and then), and it keeps a person who has walked on. The costmap's ray-trace
//! clearing (Nav2's obstacle layer) removes both; here each remembered point is looked up
//! in the revolution's range image, ring by ring, at the bearing the sensor saw it from
//! when it looked that way, rather than walking every ray through a grid.

use conav_protocol::PointCloud;
use serde::{Deserialize, Serialize};

/// When rays clear a remembered point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CarveConfig {
    /// A ray passed a point when it ends more than this beyond it (m). Most of the rays
    /// toward the point must have, so a point on a surface stays (the rays at its bearing
    /// end about where it is) and one well in front of it goes.
    pub beyond_m: f64,
    /// The rays that count pass within this of the point across (m) …
    pub lateral_m: f64,
    /// … at a height within this of the heights it was seen at (m) …
    pub band_m: f64,
    /// … and at least this many of them passed it (a lone long return is noise).
    pub rays: usize,
}

impl Default for CarveConfig {
    fn default() -> Self {
        Self {
            beyond_m: 0.05,
            lateral_m: 0.01,
            band_m: 0.1,
            rays: 2,
        }
    }
}

/// Azimuth bins per turn: the VLP-16's 0.2° at 10 Hz.
const BINS: usize = 1800;

/// A revolution as a range image: per azimuth bin and ring (in the sensor's frame at its
/// firing), the return's horizontal range (m; NaN where none) and its elevation (rad). A
/// bin's rings lie side by side, as a point's lookup reads them.
pub struct RangeImage {
    rings: usize,
    cells: Vec<[f32; 2]>,
    /// Per bin, the firing time of a return in it (NaN where none).
    times: Vec<f32>,
}

fn bin_of(azimuth: f64) -> usize {
    let turn = azimuth.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
    ((turn * BINS as f64) as usize).min(BINS - 1)
}

/// The bin of the bearing of (x, y), by libm's arctangent. (The inline
/// [`crate::geometry::bearing`] would be cheaper, but the simulated VLP-16 fires its
/// columns at exact multiples of the bins' width, on their edges, where only the exact
/// arctangent gives the bin it always gave: see docs/architecture.md.)
fn bin_toward(y: f64, x: f64) -> usize {
    bin_of(y.atan2(x))
}

impl RangeImage {
    pub fn of(cloud: &PointCloud) -> Self {
        let rings = cloud
            .points
            .iter()
            .map(|p| usize::from(p.ring) + 1)
            .max()
            .unwrap_or(0);
        let mut image = Self {
            rings,
            cells: vec![[f32::NAN; 2]; rings * BINS],
            times: vec![f32::NAN; BINS],
        };
        for p in &cloud.points {
            let range = p.x.hypot(p.y);
            if !(range.is_finite() && range > 0.0) {
                continue;
            }
            let b = bin_toward(f64::from(p.y), f64::from(p.x));
            image.cells[b * rings + usize::from(p.ring)] = [range, p.z.atan2(range)];
            image.times[b] = p.t;
        }
        image
    }

    /// When (after the stamp) the sensor looked toward `azimuth` (its frame), if a return
    /// there says.
    pub fn time_at(&self, azimuth: f64) -> Option<f64> {
        let t = self.times[bin_of(azimuth)];
        t.is_finite().then_some(f64::from(t))
    }

    /// True when the rays toward `p` (x, y in the sensor's frame then) — within
    /// `cfg.lateral_m` across, at an elevation between `elevations` — passed it: at least
    /// `cfg.rays` of them, and most, ended more than `cfg.beyond_m` beyond it. Rays that
    /// ended short of it (the rider in front of it) count against: it stays.
    pub fn passed(&self, p: [f64; 2], elevations: [f64; 2], cfg: &CarveConfig) -> bool {
        let (beyond, all) = self.rays_toward(p, elevations, cfg);
        beyond >= cfg.rays && 2 * beyond > all
    }

    /// Of the rays toward `p`: (those that ended beyond it, all of them).
    fn rays_toward(&self, p: [f64; 2], elevations: [f64; 2], cfg: &CarveConfig) -> (usize, usize) {
        let d = p[0].hypot(p[1]);
        if d <= 0.0 {
            return (0, 0);
        }
        let (mut beyond, mut all) = (0, 0);
        let per_bin = std::f64::consts::TAU / BINS as f64;
        // At most half a turn either way, whatever the settings.
        let half = (((cfg.lateral_m / d) / per_bin).floor() as i64).min(BINS as i64 / 2);
        let centre = bin_toward(p[1], p[0]) as i64;
        let far = d + cfg.beyond_m;
        for k in centre - half..=centre + half {
            let b = k.rem_euclid(BINS as i64) as usize;
            for &[range, elevation] in &self.cells[b * self.rings..(b + 1) * self.rings] {
                let e = f64::from(elevation);
                if range.is_finite() && e >= elevations[0] && e <= elevations[1] {
                    all += 1;
                    beyond += usize::from(f64::from(range) > far);
                }
            }
        }
        (beyond, all)
    }
}

#[cfg(test)]
mod tests {
    use conav_protocol::{CloudPoint, Mount};

    use super::*;

    /// A cloud of one return per (ring, azimuth): rings at −15°…+15° every 2°, each
    /// return at horizontal range `range(azimuth, ring)`.
    fn cloud(range: impl Fn(f64, u8) -> f64) -> PointCloud {
        let mut points = Vec::new();
        for ring in 0..16u8 {
            let e = (-15.0 + 2.0 * f64::from(ring)).to_radians();
            for b in 0..BINS {
                let a = (b as f64 + 0.5) * std::f64::consts::TAU / BINS as f64;
                let r = range(a, ring);
                points.push(CloudPoint {
                    x: (r * a.cos()) as f32,
                    y: (r * a.sin()) as f32,
                    z: (r * e.tan()) as f32,
                    t: (b as f64 / BINS as f64 * 0.1) as f32,
                    ring,
                    intensity: 0,
                });
            }
        }
        PointCloud {
            stamp: 0.0,
            scan_duration_s: 0.1,
            base_from_lidar: Mount::default(),
            points,
        }
    }

    #[test]
    fn a_point_short_of_the_wall_is_passed_and_the_wall_and_a_pole_are_not() {
        let cfg = CarveConfig::default();
        // A wall 2 m ahead (x = 2), a pole 4 cm wide at 1.5 m to the left (+y).
        let image = RangeImage::of(&cloud(|a, _| {
            let pole = (a - std::f64::consts::FRAC_PI_2).abs() < 0.02 / 1.5;
            if pole {
                1.5
            } else if a.cos() > 0.3 {
                2.0 / a.cos()
            } else {
                10.0
            }
        }));
        let level = [-0.1, 0.1];
        // 6 cm short of the wall: the rays at its height ended beyond it.
        assert!(image.passed([1.94, 0.0], level, &cfg));
        assert!(image.rays_toward([1.94, 0.0], level, &cfg).1 >= cfg.rays);
        // On the wall, or 3 cm short of it: not passed.
        assert!(!image.passed([2.0, 0.0], level, &cfg));
        assert!(!image.passed([1.97, 0.5], level, &cfg));
        // The pole's face, and its edge 1.5 cm off its middle: no ray passed.
        assert!(!image.passed([0.0, 1.48], level, &cfg));
        assert!(!image.passed([0.015, 1.48], level, &cfg));
        // Behind the pole, hidden: the rays ended short of it, so it stays.
        assert!(!image.passed([0.0, 1.8], level, &cfg));
        // Only rays at the point's height count: a point seen 1 m up, 1 m away, is above
        // every ring there (±15° reaches 0.27 m).
        assert_eq!(image.rays_toward([1.0, 0.0], [0.7, 0.8], &cfg), (0, 0));
        // When the sensor looked toward a bearing.
        let t = image.time_at(std::f64::consts::PI).unwrap();
        assert!((t - 0.05).abs() < 1e-3, "{t}");
    }

    #[test]
    fn rays_that_met_something_in_front_keep_a_point_behind_it() {
        let cfg = CarveConfig::default();
        // A wall 2 m ahead; the lower half of the rings meet a body 0.6 m out first.
        let image = RangeImage::of(&cloud(|a, ring| {
            if a.cos() < 0.3 {
                10.0
            } else if ring < 8 {
                0.6
            } else {
                2.0 / a.cos()
            }
        }));
        // 10 cm short of the wall, seen high up: the upper rings reached it and ended
        // beyond.
        assert!(image.passed([1.9, 0.0], [0.05, 0.3], &cfg));
        // Seen at every height: half the rays met the body first, so they are not most,
        // and it stays.
        assert!(!image.passed([1.9, 0.0], [-0.3, 0.3], &cfg));
        // Low down only the blocked rings pass: it stays.
        assert!(!image.passed([1.9, 0.0], [-0.5, -0.15], &cfg));
    }
}
