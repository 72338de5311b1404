//! The Velodyne VLP-16 model: 16 lasers from −15° to +15° every 2°, a column every 0.2°
//! of azimuth at 10 Hz, 100 m range, about 3 cm range noise, and per-point firing times.
//!
//! The head spins clockwise (seen from above) as the real one does, firing its lasers in
//! the VLP-16's interleaved order 2.304 µs apart; each column is cast from where the
//! sensor is at that instant, so a moving chair's cloud carries the same motion
//! distortion as a real one.

use conav_protocol::{CloudPoint, Mount, PointCloud, Pose2};

use crate::geometry::{Column, Solid, World};
use crate::rng::Rng;

/// Laser elevations (deg) in firing order (laser id 0..15), from the VLP-16 manual.
pub const VLP16_ELEVATIONS_DEG: [f64; 16] = [
    -15.0, 1.0, -13.0, 3.0, -11.0, 5.0, -9.0, 7.0, -7.0, 9.0, -5.0, 11.0, -3.0, 13.0, -1.0, 15.0,
];
/// Time between two lasers' firings (s).
pub const FIRING_INTERVAL_S: f64 = 2.304e-6;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LidarModel {
    /// `base_from_lidar`: on the right armrest, level.
    pub mount: Mount,
    pub rate_hz: f64,
    /// Columns per revolution (0.2° at 10 Hz).
    pub columns: usize,
    pub min_range_m: f64,
    pub max_range_m: f64,
    pub noise_std_m: f64,
}

impl Default for LidarModel {
    fn default() -> Self {
        Self {
            mount: Mount {
                x: 0.25,
                y: -0.36,
                z: 0.85,
                ..Mount::default()
            },
            rate_hz: 10.0,
            columns: 1800,
            min_range_m: 0.4,
            max_range_m: 100.0,
            noise_std_m: 0.03,
        }
    }
}

/// Ring index (0 = lowest beam) of each laser id.
fn ring_of_laser() -> [u8; 16] {
    let mut order: Vec<usize> = (0..16).collect();
    order.sort_by(|a, b| VLP16_ELEVATIONS_DEG[*a].total_cmp(&VLP16_ELEVATIONS_DEG[*b]));
    let mut ring = [0u8; 16];
    for (r, id) in order.into_iter().enumerate() {
        ring[id] = r as u8;
    }
    ring
}

/// Per-laser constants, computed once.
#[derive(Debug, Clone)]
pub struct Lasers {
    cos_e: [f64; 16],
    sin_e: [f64; 16],
    tan_e: [f64; 16],
    ring: [u8; 16],
}

impl Default for Lasers {
    fn default() -> Self {
        let e = VLP16_ELEVATIONS_DEG.map(f64::to_radians);
        Self {
            cos_e: e.map(f64::cos),
            sin_e: e.map(f64::sin),
            tan_e: e.map(f64::tan),
            ring: ring_of_laser(),
        }
    }
}

impl LidarModel {
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    pub fn column_interval_s(&self) -> f64 {
        self.period_s() / self.columns as f64
    }

    /// The sensor's azimuth of column `c` in its own frame (counter-clockwise, rad):
    /// the head turns clockwise, so azimuth falls as columns advance.
    pub fn azimuth(&self, c: usize) -> f64 {
        -(c as f64) * std::f64::consts::TAU / self.columns as f64
    }

    /// The sensor's position (x, y, z) and heading in the world when the chair is at `base`.
    pub fn pose_in_world(&self, base: Pose2) -> ([f64; 3], f64) {
        let (s, c) = base.theta.sin_cos();
        let (mx, my) = (f64::from(self.mount.x), f64::from(self.mount.y));
        (
            [
                base.x + c * mx - s * my,
                base.y + s * mx + c * my,
                f64::from(self.mount.z),
            ],
            base.theta + f64::from(self.mount.yaw),
        )
    }

    /// Casts column `c` from `base`, appending its returns (in the sensor frame, stamped
    /// `t_offset` after the revolution's start) to `out`.
    #[allow(clippy::too_many_arguments)]
    pub fn cast_column(
        &self,
        world: &World,
        extra: &[Solid],
        base: Pose2,
        c: usize,
        t_offset: f64,
        lasers: &Lasers,
        rng: &mut Rng,
        col: &mut Column,
        out: &mut Vec<CloudPoint>,
    ) {
        let (origin, heading) = self.pose_in_world(base);
        let az = self.azimuth(c);
        let (s, co) = (heading + az).sin_cos();
        world.column([origin[0], origin[1]], [co, s], extra, col);
        let (saz, caz) = az.sin_cos();
        for id in 0..16 {
            let max_h = self.max_range_m * lasers.cos_e[id];
            let Some(hit) = world.first_hit(col, origin[2], lasers.tan_e[id], max_h) else {
                continue;
            };
            let range = hit.horizontal_m / lasers.cos_e[id] + rng.gauss(self.noise_std_m);
            if !(self.min_range_m..=self.max_range_m).contains(&range) {
                continue;
            }
            let h = range * lasers.cos_e[id];
            out.push(CloudPoint {
                x: (h * caz) as f32,
                y: (h * saz) as f32,
                z: (range * lasers.sin_e[id]) as f32,
                t: (t_offset + id as f64 * FIRING_INTERVAL_S) as f32,
                ring: lasers.ring[id],
                intensity: hit.reflectivity,
            });
        }
    }

    /// One whole revolution from a chair standing still at `base`.
    pub fn full_scan(
        &self,
        world: &World,
        extra: &[Solid],
        base: Pose2,
        stamp: f64,
        rng: &mut Rng,
    ) -> PointCloud {
        let lasers = Lasers::default();
        let mut col = Column::default();
        let mut points = Vec::with_capacity(self.columns * 16);
        let dt = self.column_interval_s();
        for c in 0..self.columns {
            self.cast_column(
                world,
                extra,
                base,
                c,
                c as f64 * dt,
                &lasers,
                rng,
                &mut col,
                &mut points,
            );
        }
        PointCloud {
            stamp,
            scan_duration_s: self.scan_duration_s(),
            base_from_lidar: self.mount,
            points,
        }
    }

    /// From the first firing to the last of a revolution (s).
    pub fn scan_duration_s(&self) -> f32 {
        ((self.columns - 1) as f64 * self.column_interval_s() + 15.0 * FIRING_INTERVAL_S) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Solid;

    /// A tall wall, 400 m wide, whose face is at `x` (no floor, no ceiling).
    fn wall_ahead(x: f64) -> World {
        let wall = Solid::new(
            0,
            Solid::rectangle([x + 0.1, 0.0], 0.2, 400.0, 0.0),
            0.0,
            10.0,
            100,
        );
        World {
            solids: vec![wall],
            floor: false,
            ceiling_m: None,
            drops: Vec::new(),
        }
    }

    #[test]
    fn rings_span_minus_15_to_15_every_2_degrees() {
        let rings = ring_of_laser();
        let mut by_ring = [0.0; 16];
        for id in 0..16 {
            by_ring[rings[id] as usize] = VLP16_ELEVATIONS_DEG[id];
        }
        for (r, e) in by_ring.iter().enumerate() {
            assert_eq!(*e, -15.0 + 2.0 * r as f64);
        }
    }

    #[test]
    fn a_wall_ahead_is_seen_at_its_distance_by_every_ring() {
        // A tall wall 3 m ahead of the sensor (near enough for the −15° ring to reach it
        // before it would dip below floor level), no floor, no noise.
        let lidar = LidarModel {
            noise_std_m: 0.0,
            mount: Mount {
                z: 0.85,
                ..Mount::default()
            },
            ..LidarModel::default()
        };
        let world = wall_ahead(3.0);
        let cloud = lidar.full_scan(&world, &[], Pose2::default(), 0.0, &mut Rng::new(0));
        let ahead: Vec<_> = cloud
            .points
            .iter()
            .filter(|p| p.y.abs() < 1e-4 && p.x > 0.0)
            .collect();
        assert_eq!(ahead.len(), 16, "one point per ring straight ahead");
        for p in ahead {
            let elev = f64::from(p.z).atan2(f64::from(p.x)).to_degrees();
            let expected = -15.0 + 2.0 * f64::from(p.ring);
            assert!((elev - expected).abs() < 1e-3, "ring {} at {elev}°", p.ring);
            assert!((f64::from(p.x) - 3.0).abs() < 1e-5, "{}", p.x);
        }
        // Column 90 looks 18° to the right (clockwise spin), fired 90 column intervals in.
        let right: Vec<_> = cloud
            .points
            .iter()
            .filter(|p| {
                p.ring == 7
                    && (f64::from(p.y).atan2(f64::from(p.x)).to_degrees() + 18.0).abs() < 1e-3
            })
            .collect();
        assert_eq!(right.len(), 1);
        assert!((f64::from(right[0].x) - 3.0).abs() < 1e-4);
        let t_expected = 90.0 * lidar.column_interval_s() + 14.0 * FIRING_INTERVAL_S;
        assert!(
            (f64::from(right[0].t) - t_expected).abs() < 1e-7,
            "laser id 14 is ring 7"
        );
    }

    #[test]
    fn noise_has_the_configured_spread() {
        let lidar = LidarModel::default();
        let world = wall_ahead(5.0);
        let base = Pose2::new(-0.25, 0.36, 0.0); // sensor at the origin
        let cloud = lidar.full_scan(&world, &[], base, 0.0, &mut Rng::new(3));
        let errs: Vec<f64> = cloud
            .points
            .iter()
            .filter(|p| p.x > 0.0)
            .map(|p| f64::from(p.x) - 5.0)
            .collect();
        let n = errs.len() as f64;
        let mean = errs.iter().sum::<f64>() / n;
        let std = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
        // x-error = range error × cos(elev) × cos(az): a little under 3 cm.
        assert!(
            mean.abs() < 0.003 && std > 0.015 && std < 0.03,
            "{mean} {std}"
        );
    }
}
