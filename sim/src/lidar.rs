//! The Velodyne VLP-16 model: 16 lasers from −15° to +15° every 2°, a column every 0.2°
//! of azimuth at 10 Hz, 100 m range, 3 cm range noise (the datasheet's ±3 cm taken as σ:
//! five times the 6 mm the real capture's returns scatter, which `tests/sensor_models.rs`
//! measures and holds the model above), and per-point firing times.
//!
//! The head spins clockwise (seen from above) as the real one does, firing its lasers in
//! the VLP-16's interleaved order 2.304 µs apart; each column is cast from where the
//! sensor is at that instant, so a moving chair's cloud carries the same motion
//! distortion as a real one.

use conav_protocol::{CloudPoint, Mount, PointCloud, Pose2};

use conav_robot::geometry::Rigid2;

use crate::geometry::{Column, Fan, Solid};
use crate::rng::Rng;
use crate::solid_grid::Scene;

/// Time between two lasers' firings (s).
pub use conav_protocol::vlp16::FIRING_S as FIRING_INTERVAL_S;
/// Laser elevations (deg) in firing order (laser id 0..15), from the VLP-16 manual.
pub use conav_protocol::vlp16::VERTICAL_DEG as VLP16_ELEVATIONS_DEG;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LidarModel {
    /// `base_from_lidar`: on the right armrest, level.
    pub mount: Mount,
    pub rate_hz: f64,
    /// Columns per revolution (0.2° at 10 Hz).
    pub columns: usize,
    pub min_range_m: f64,
    pub max_range_m: f64,
    /// The range noise's σ (m).
    pub noise_std_m: f64,
    /// Model the real sensor's firing exactly: each laser at its own azimuth (the head
    /// turns while the 16 fire) and from its own vertical offset (the manual's), as a driver
    /// decoding its packets assumes. It costs a column cast per laser, 16 times the ray
    /// casting; off, the 16 lasers of a column share one azimuth and the sensor's origin.
    #[serde(default)]
    pub exact_firing: bool,
}

/// One column as the sensor measured it, for a simulated sensor that sends packets: each
/// laser's distance along its beam (m, 0 = no return) and reflectivity, by laser index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawColumn {
    /// The revolution's start (simulated s) and the column's index in it.
    pub revolution_start_s: f64,
    pub column: usize,
    pub returns: [(f32, u8); 16],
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
            exact_firing: false,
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

/// An angle's (sin, cos).
fn sin_cos(a: f64) -> [f64; 2] {
    let (s, c) = a.sin_cos();
    [s, c]
}

/// Per-laser constants, computed once.
#[derive(Debug, Clone)]
pub struct Lasers {
    cos_e: [f64; 16],
    sin_e: [f64; 16],
    tan_e: [f64; 16],
    /// The manual's vertical offset of each laser (m).
    offset: [f64; 16],
    ring: [u8; 16],
    /// Each column's azimuth in the sensor's frame as (sin, cos), and the mount's yaw's:
    /// a revolution would otherwise take three `sin_cos` a column.
    columns: Vec<[f64; 2]>,
    yaw: [f64; 2],
}

impl Lasers {
    /// The constants of `model`'s lasers and columns.
    pub fn of(model: &LidarModel) -> Self {
        let e = VLP16_ELEVATIONS_DEG.map(f64::to_radians);
        Self {
            cos_e: e.map(f64::cos),
            sin_e: e.map(f64::sin),
            tan_e: e.map(f64::tan),
            offset: conav_protocol::vlp16::VERTICAL_OFFSET_MM.map(|o| o * 1e-3),
            ring: ring_of_laser(),
            columns: (0..model.columns)
                .map(|c| sin_cos(model.azimuth(c)))
                .collect(),
            yaw: sin_cos(f64::from(model.mount.yaw)),
        }
    }
}

impl Lasers {
    /// The beams of lasers `ids`, each leaving from height `z0(id)`, out to `max_range_m`.
    fn fan(&self, max_range_m: f64, ids: std::ops::Range<usize>, z0: impl Fn(usize) -> f64) -> Fan {
        let mut fan = Fan {
            z0: [f64::INFINITY, f64::NEG_INFINITY],
            tan: [f64::INFINITY, f64::NEG_INFINITY],
            max_horizontal_m: 0.0,
        };
        for id in ids {
            let z = z0(id);
            fan.z0 = [fan.z0[0].min(z), fan.z0[1].max(z)];
            fan.tan = [
                fan.tan[0].min(self.tan_e[id]),
                fan.tan[1].max(self.tan_e[id]),
            ];
            fan.max_horizontal_m = fan.max_horizontal_m.max(max_range_m * self.cos_e[id]);
        }
        fan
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

    /// The sensor's position (x, y, z) in the world when the chair is at `base`, and its
    /// heading there as (sin, cos).
    fn pose_in_world(&self, base: &Rigid2, lasers: &Lasers) -> ([f64; 3], [f64; 2]) {
        let [s, c] = base.sin_cos();
        let [x, y] = base.apply([f64::from(self.mount.x), f64::from(self.mount.y)]);
        let [sy, cy] = lasers.yaw;
        (
            [x, y, f64::from(self.mount.z)],
            [s * cy + c * sy, c * cy - s * sy],
        )
    }

    /// Casts column `c` from `base`, appending its returns (in the sensor frame, stamped
    /// `t_offset` after the revolution's start) to `out`; returns each laser's distance along
    /// its beam (0 = none) and reflectivity, as the sensor would send them.
    #[allow(clippy::too_many_arguments)]
    pub fn cast_column(
        &self,
        scene: Scene<'_>,
        extra: &[Solid],
        base: &Rigid2,
        c: usize,
        t_offset: f64,
        lasers: &Lasers,
        rng: &mut Rng,
        col: &mut Column,
        out: &mut Vec<CloudPoint>,
    ) -> [(f32, u8); 16] {
        let (origin, [sh, ch]) = self.pose_in_world(base, lasers);
        let az = self.azimuth(c);
        // A beam from its offset origin reaches height o/cos ω + s·tan ω at s out.
        let z0 = |id: usize, offset: f64| origin[2] + offset / lasers.cos_e[id];
        // The column's direction in the world: the heading turned by the azimuth.
        let cast = |[saz, caz]: [f64; 2], fan: &Fan, col: &mut Column| {
            let at = [origin[0], origin[1]];
            let dir = [ch * caz - sh * saz, sh * caz + ch * saz];
            scene.grid.column(scene.world, fan, at, dir, extra, col);
        };
        // Without per-laser timing every laser of the column fires along one azimuth.
        let column_dir = (!self.exact_firing).then(|| {
            let dir = lasers
                .columns
                .get(c)
                .copied()
                .unwrap_or_else(|| sin_cos(az));
            cast(
                dir,
                &lasers.fan(self.max_range_m, 0..16, |_| origin[2]),
                col,
            );
            dir
        });
        // The head turns clockwise while the lasers fire.
        let turn_per_laser = FIRING_INTERVAL_S / self.column_interval_s() * std::f64::consts::TAU
            / self.columns as f64;
        let mut raw = [(0f32, 0u8); 16];
        for (id, slot) in raw.iter_mut().enumerate() {
            let (az, offset) = if self.exact_firing {
                let az = az - id as f64 * turn_per_laser;
                let offset = lasers.offset[id];
                cast(
                    sin_cos(az),
                    &lasers.fan(self.max_range_m, id..id + 1, |_| z0(id, offset)),
                    col,
                );
                (az, offset)
            } else {
                (az, 0.0)
            };
            let (sin_e, cos_e) = (lasers.sin_e[id], lasers.cos_e[id]);
            let max_h = self.max_range_m * cos_e;
            let Some(hit) = scene
                .world
                .first_hit(col, z0(id, offset), lasers.tan_e[id], max_h)
            else {
                continue;
            };
            let range = (hit.horizontal_m + offset * sin_e) / cos_e + rng.gauss(self.noise_std_m);
            if !(self.min_range_m..=self.max_range_m).contains(&range) {
                continue;
            }
            *slot = (range as f32, hit.reflectivity);
            let [saz, caz] = column_dir.unwrap_or_else(|| sin_cos(az));
            let h = range * cos_e - offset * sin_e;
            out.push(CloudPoint {
                x: (h * caz) as f32,
                y: (h * saz) as f32,
                z: (range * sin_e + offset * cos_e) as f32,
                t: (t_offset + id as f64 * FIRING_INTERVAL_S) as f32,
                ring: lasers.ring[id],
                intensity: hit.reflectivity,
            });
        }
        raw
    }

    /// One whole revolution from a chair standing still at `base`.
    pub fn full_scan(
        &self,
        scene: Scene<'_>,
        extra: &[Solid],
        base: Pose2,
        stamp: f64,
        rng: &mut Rng,
    ) -> PointCloud {
        let lasers = Lasers::of(self);
        let base = Rigid2::of(base);
        let mut col = Column::default();
        let mut points = Vec::with_capacity(self.columns * 16);
        let dt = self.column_interval_s();
        for c in 0..self.columns {
            self.cast_column(
                scene,
                extra,
                &base,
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
    use crate::geometry::{Solid, World};
    use crate::solid_grid::SolidGrid;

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
        let grid = SolidGrid::of(&world);
        let cloud = lidar.full_scan(
            Scene::new(&world, &grid),
            &[],
            Pose2::default(),
            0.0,
            &mut Rng::new(0),
        );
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
        let grid = SolidGrid::of(&world);
        let cloud = lidar.full_scan(Scene::new(&world, &grid), &[], base, 0.0, &mut Rng::new(3));
        let errs: Vec<f64> = cloud
            .points
            .iter()
            .filter(|p| p.x > 0.0)
            .map(|p| f64::from(p.x) - 5.0)
            .collect();
        let n = errs.len() as f64;
        let mean = errs.iter().sum::<f64>() / n;
        let std = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
        // x-error = range error × cos(elev) × cos(az): a little under the range's σ.
        let sigma = lidar.noise_std_m;
        assert!(
            mean.abs() < 0.1 * sigma && std > 0.5 * sigma && std < sigma,
            "{mean} {std}"
        );
    }

    /// Every obstacle point the robot keeps from a simulated revolution, with the chair's
    /// own seat and rider cast into it, in `base_link`.
    fn kept_near_the_chair(world: &World, seeds: std::ops::Range<u64>) -> Vec<[f64; 4]> {
        use conav_robot::perception::obstacles::{obstacle_points, ObstacleConfig};
        let lidar = LidarModel::default();
        let grid = SolidGrid::of(world);
        let body = [crate::sim::self_body_at(Pose2::default())];
        let mut kept = Vec::new();
        for seed in seeds {
            let cloud = lidar.full_scan(
                Scene::new(world, &grid),
                &body,
                Pose2::default(),
                0.0,
                &mut Rng::new(seed),
            );
            kept.extend(obstacle_points(&cloud, &ObstacleConfig::default()));
        }
        // Within 15 cm of the footprint: where a turn's corner reaches.
        let (hl, hw) = half_footprint();
        kept.retain(|p| p[0].abs() < hl + 0.15 && p[1].abs() < hw + 0.15);
        kept
    }

    /// The chair's half length and half width (m).
    fn half_footprint() -> (f64, f64) {
        let g = conav_robot::chair::ChairGeometry::default();
        (0.5 * g.length_m, 0.5 * g.width_m)
    }

    #[test]
    fn the_chairs_own_returns_are_dropped_and_a_jamb_beside_its_side_is_seen() {
        let open = World {
            solids: Vec::new(),
            floor: true,
            ceiling_m: None,
            drops: Vec::new(),
        };
        // Twenty revolutions with 3 cm range noise: no return of the seat or rider is kept
        // outside the footprint.
        let (hl, hw) = half_footprint();
        let phantoms: Vec<_> = kept_near_the_chair(&open, 0..20)
            .into_iter()
            .filter(|p| p[0].abs() > hl || p[1].abs() > hw)
            .collect();
        assert!(
            phantoms.is_empty(),
            "the chair's own returns kept: {phantoms:?}"
        );
        // A wall's end 5 cm from the chair's right side (the sensor's side), beside the
        // rider, as a door's jamb is when the chair is in the doorway: all of it within the
        // box where the chair's own returns can land.
        let jamb = Solid::new(
            0,
            Solid::rectangle([-0.25, -0.385], 0.2, 0.03, 0.0),
            0.0,
            2.0,
            100,
        );
        let world = World {
            solids: vec![jamb],
            ..open
        };
        let seen = kept_near_the_chair(&world, 0..1);
        assert!(
            seen.iter()
                .any(|p| p[1] < -0.35 && (-0.36..-0.14).contains(&p[0])),
            "the jamb is seen: {seen:?}"
        );
    }
}
