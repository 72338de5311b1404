//! A revolution made ready for registration: into `base_link`, the chair's own body and
//! what is out of range dropped, de-skewed, thinned.
//!
//! The VLP-16 fires its columns over 0.1 s while the chair moves; each point is carried to
//! where the chair was at the revolution's end, by the motion the wheel + gyro odometry
//! measured between the point's firing time and the end (the gyro's rotation over the
//! sweep, the wheels' distance). Without it a turning chair's walls smear and bend.

use crate::hashing::{CellMap, CellSet};

use conav_protocol::{PointCloud, Pose2};
use nalgebra::{Isometry3, Vector3};

use super::config::{LioConfig, ThinBy};
use crate::geometry::{cell, compose, inverse};
use crate::perception::transform::Rigid3;

/// A planar pose as a 3D rigid transform (yaw about z).
pub fn lift(p: Pose2) -> Isometry3<f64> {
    Isometry3::new(Vector3::new(p.x, p.y, 0.0), Vector3::new(0.0, 0.0, p.theta))
}

/// The scan in `base_link` at the revolution's end, and that end's time.
#[derive(Debug, Clone)]
pub struct Scan {
    pub end_s: f64,
    /// Thinned to `scan_voxel_m`, for the registration.
    pub points: Vec<Vector3<f64>>,
    /// Thinned to half of it, for the map (its voxels need several points for a plane).
    pub map_points: Vec<Vector3<f64>>,
    /// Thinned to one per `grid_m` square of the floor plan (per height band: floor, the
    /// chair's, above), for the occupancy grid.
    pub plan_points: Vec<Vector3<f64>>,
}

/// Prepares `cloud`. `odom_at(t)` is `odom_from_base` at time `t` (None: unknown, the point
/// is kept as fired); `self_body` the chair's box in `base_link` (x from, x to, y from, y to).
pub fn preprocess(
    cloud: &PointCloud,
    odom_at: impl Fn(f64) -> Option<Pose2>,
    self_body: [f64; 4],
    cfg: &LioConfig,
    grid_m: Option<f64>,
) -> Scan {
    let base_from_lidar = Rigid3::from_mount(&cloud.base_from_lidar);
    let end_s = cloud.stamp + f64::from(cloud.scan_duration_s);
    let end_from_odom = odom_at(end_s).map(inverse);
    let [bx0, bx1, by0, by1] = self_body;
    let (min2, max2) = (cfg.min_range_m.powi(2), cfg.max_range_m.powi(2));
    let n = cloud.points.len();
    let mut thin = Thinning::new(cfg.thinning, n, 0.5 * cfg.scan_voxel_m);
    let mut seen_plan = CellSet::with_capacity_and_hasher(
        if grid_m.is_some() { n / 2 } else { 0 },
        Default::default(),
    );
    let mut plan_points = Vec::new();
    let mut deskew = Deskew::new(cloud.stamp, end_from_odom, &odom_at);
    for p in &cloud.points {
        let local = [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
        let range2 = local[0] * local[0] + local[1] * local[1] + local[2] * local[2];
        if !(min2..=max2).contains(&range2) || !range2.is_finite() {
            continue;
        }
        let q = base_from_lidar.apply(local);
        if (bx0..=bx1).contains(&q[0]) && (by0..=by1).contains(&q[1]) {
            continue;
        }
        let at_end = deskew.carry(f64::from(p.t), q);
        thin.add(at_end);
        if let Some(grid_m) = grid_m {
            let band = (at_end.z / 0.5).floor().clamp(-1.0, 4.0) as i64;
            if seen_plan.insert(pack([cell(at_end.x, grid_m), cell(at_end.y, grid_m), band])) {
                plan_points.push(at_end);
            }
        }
    }
    let (points, map_points) = thin.finish();
    Scan {
        end_s,
        points,
        map_points,
        plan_points,
    }
}

/// The two thinnings of a revolution (the map's cubes of `fine_m`, the registration's of
/// twice that), as [`ThinBy`] says.
enum Thinning {
    /// One cell set per thinning, sized for the whole revolution (no rehash on the way);
    /// the registration's cells are pairs of the map's (a point new to a coarse cell is
    /// new to its fine one), so only a fine cell's first point is looked up twice.
    First {
        fine_m: f64,
        seen: CellSet<u64>,
        seen_fine: CellSet<u64>,
        points: Vec<Vector3<f64>>,
        map_points: Vec<Vector3<f64>>,
    },
    /// Each fine cube's returns summed; the coarse cubes' centroids are made from the
    /// fine ones' at the end.
    Centroid { fine_m: f64, fine: Sums },
}

/// Cubes' sums of returns and their counts, in the order each cube was first met.
struct Sums {
    index: CellMap<u64, u32>,
    cubes: Vec<([i64; 3], Vector3<f64>, f64)>,
}

impl Sums {
    fn with_capacity(n: usize) -> Self {
        Self {
            index: CellMap::with_capacity_and_hasher(n, Default::default()),
            cubes: Vec::with_capacity(n),
        }
    }

    /// Adds `k` returns summing to `sum` to cube `key`.
    fn add(&mut self, key: [i64; 3], sum: Vector3<f64>, k: f64) {
        let next = self.cubes.len() as u32;
        let at = *self.index.entry(pack(key)).or_insert(next);
        match self.cubes.get_mut(at as usize) {
            Some(c) => {
                c.1 += sum;
                c.2 += k;
            }
            None => self.cubes.push((key, sum, k)),
        }
    }

    fn centroids(&self) -> Vec<Vector3<f64>> {
        self.cubes.iter().map(|(_, sum, k)| sum / *k).collect()
    }
}

impl Thinning {
    fn new(by: ThinBy, n: usize, fine_m: f64) -> Self {
        match by {
            ThinBy::First => Self::First {
                fine_m,
                seen: CellSet::with_capacity_and_hasher(n / 4, Default::default()),
                seen_fine: CellSet::with_capacity_and_hasher(n / 2, Default::default()),
                points: Vec::new(),
                map_points: Vec::new(),
            },
            ThinBy::Centroid => Self::Centroid {
                fine_m,
                fine: Sums::with_capacity(n / 2),
            },
        }
    }

    fn add(&mut self, p: Vector3<f64>) {
        let (Self::First { fine_m, .. } | Self::Centroid { fine_m, .. }) = self;
        let fine = [cell(p.x, *fine_m), cell(p.y, *fine_m), cell(p.z, *fine_m)];
        match self {
            Self::First {
                seen,
                seen_fine,
                points,
                map_points,
                ..
            } => {
                if seen_fine.insert(pack(fine)) {
                    map_points.push(p);
                    if seen.insert(pack(fine.map(|v| v.div_euclid(2)))) {
                        points.push(p);
                    }
                }
            }
            Self::Centroid { fine: sums, .. } => sums.add(fine, p, 1.0),
        }
    }

    /// The registration's points and the map's.
    fn finish(self) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        match self {
            Self::First {
                points, map_points, ..
            } => (points, map_points),
            Self::Centroid { fine, .. } => {
                let mut coarse = Sums::with_capacity(fine.cubes.len() / 2);
                for (key, sum, k) in &fine.cubes {
                    coarse.add(key.map(|v| v.div_euclid(2)), *sum, *k);
                }
                (coarse.centroids(), fine.centroids())
            }
        }
    }
}

/// A cell's three indices in one word, 21 bits each: distinct for every cell within a
/// million cells of the sensor (50 km at 5 cm), far beyond any range it returns.
fn pack(k: [i64; 3]) -> u64 {
    const MASK: u64 = (1 << 21) - 1;
    ((k[0] as u64 & MASK) << 42) | ((k[1] as u64 & MASK) << 21) | (k[2] as u64 & MASK)
}

/// Carries points fired during the sweep to the chair's pose at its end. The chair's
/// motion is planar, so each firing time's correction is a 2D rigid transform; it is
/// worked out once per 0.1 ms of the sweep (a column of the VLP-16 fires in 55 µs), at
/// the slot's middle: a chair turning at 1 rad/s is then placed within 0.05 mrad, 1.5 mm at
/// 30 m, far below the sensor's 3 cm.
struct Deskew<'a, F: Fn(f64) -> Option<Pose2>> {
    stamp_s: f64,
    end_from_odom: Option<Pose2>,
    odom_at: &'a F,
    /// The slot last worked out, and its correction as (sin, cos, x, y); None: unknown,
    /// the point is kept as fired.
    slot: Option<(i64, Option<[f64; 4]>)>,
}

/// The de-skew's time slot (s).
const DESKEW_SLOT_S: f64 = 1e-4;

impl<'a, F: Fn(f64) -> Option<Pose2>> Deskew<'a, F> {
    fn new(stamp_s: f64, end_from_odom: Option<Pose2>, odom_at: &'a F) -> Self {
        Self {
            stamp_s,
            end_from_odom,
            odom_at,
            slot: None,
        }
    }

    fn carry(&mut self, t: f64, q: [f64; 3]) -> Vector3<f64> {
        let slot = cell(t, DESKEW_SLOT_S);
        let correction = match self.slot {
            Some((s, c)) if s == slot => c,
            _ => {
                let mid = self.stamp_s + (slot as f64 + 0.5) * DESKEW_SLOT_S;
                let c = self.end_from_odom.zip((self.odom_at)(mid)).map(|(e, f)| {
                    let end_from_fired = compose(e, f);
                    let (s, c) = end_from_fired.theta.sin_cos();
                    [s, c, end_from_fired.x, end_from_fired.y]
                });
                self.slot = Some((slot, c));
                c
            }
        };
        match correction {
            Some([s, c, x, y]) => {
                Vector3::new(c * q[0] - s * q[1] + x, s * q[0] + c * q[1] + y, q[2])
            }
            None => Vector3::new(q[0], q[1], q[2]),
        }
    }
}

#[cfg(test)]
mod tests {
    use conav_protocol::{CloudPoint, Mount};

    use super::*;

    /// A wall at x = 3 m in the odom frame, scanned over 0.1 s while the chair turns at
    /// 1 rad/s about its origin: each point fired from the pose of its time.
    fn turning_scan() -> PointCloud {
        let mut points = Vec::new();
        for i in 0..200 {
            let t = 0.1 * f64::from(i) / 200.0;
            let yaw = 1.0 * t;
            let y_world = -1.5 + 3.0 * f64::from(i) / 200.0;
            // The wall point seen from base rotated by yaw.
            let (s, c) = yaw.sin_cos();
            let (x, y) = (c * 3.0 + s * y_world, -s * 3.0 + c * y_world);
            points.push(CloudPoint {
                x: x as f32,
                y: y as f32,
                z: 0.5,
                t: t as f32,
                ring: 0,
                intensity: 0,
            });
        }
        PointCloud {
            stamp: 0.0,
            scan_duration_s: 0.1,
            base_from_lidar: Mount::default(),
            points,
        }
    }

    #[test]
    fn deskewing_a_turning_scan_straightens_the_wall() {
        let cloud = turning_scan();
        let cfg = LioConfig {
            scan_voxel_m: 0.001,
            ..LioConfig::default()
        };
        let no_body = [0.0, 0.0, 0.0, 0.0];
        let odom_at = |t: f64| Some(Pose2::new(0.0, 0.0, t.clamp(0.0, 0.1)));
        let skewed = preprocess(&cloud, |_| None, no_body, &cfg, None);
        let deskewed = preprocess(&cloud, odom_at, no_body, &cfg, None);
        // At the end the chair faces yaw 0.1: the wall is the line x' = 3 rotated by −0.1.
        let spread = |pts: &[Vector3<f64>]| {
            let (s, c) = 0.1f64.sin_cos();
            let xs: Vec<f64> = pts.iter().map(|p| c * p.x - s * p.y).collect();
            let mean = xs.iter().sum::<f64>() / xs.len() as f64;
            xs.iter().map(|x| (x - mean).abs()).fold(0.0, f64::max)
        };
        assert!(spread(&skewed.points) > 0.05, "the raw scan is smeared");
        assert!(
            spread(&deskewed.points) < 0.002,
            "{}",
            spread(&deskewed.points)
        );
    }

    #[test]
    fn the_chair_and_far_points_are_dropped() {
        let mut cloud = turning_scan();
        cloud.points.push(CloudPoint {
            x: 0.1,
            y: 0.1,
            z: 0.3,
            ..CloudPoint::default()
        });
        cloud.points.push(CloudPoint {
            x: 80.0,
            ..CloudPoint::default()
        });
        let body = [-0.52, 0.32, -0.42, 0.38];
        let scan = preprocess(&cloud, |_| None, body, &LioConfig::default(), None);
        assert!(scan
            .points
            .iter()
            .all(|p| p.norm() > 0.5 && p.norm() < 30.0));
    }

    /// A wall 3.05 m ahead, seen by a sensor at the origin with 3 cm of range noise along
    /// its rays: the centroids keep one point per cube, as the first returns do, and the
    /// cubes on the wall (not those that only the noise's tail reached) stand much nearer
    /// to it.
    #[test]
    fn centroids_keep_every_cube_and_average_the_range_noise_out() {
        let mut points = Vec::new();
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for i in 0..100 {
            for j in 0..40 {
                // Off the cubes' faces, five rows and columns of returns to a cube.
                let (y, z) = (-0.99 + 0.02 * f64::from(i), 0.21 + 0.02 * f64::from(j));
                let ray = Vector3::new(3.05, y, z);
                // Box–Muller: a normal draw of the range error.
                let noise = 0.03
                    * (-2.0 * uniform().max(1e-12).ln()).sqrt()
                    * (std::f64::consts::TAU * uniform()).cos();
                let p = ray * (1.0 + noise / ray.norm());
                points.push(CloudPoint {
                    x: p.x as f32,
                    y: p.y as f32,
                    z: p.z as f32,
                    ..CloudPoint::default()
                });
            }
        }
        let cloud = PointCloud {
            stamp: 0.0,
            scan_duration_s: 0.1,
            base_from_lidar: Mount::default(),
            points,
        };
        let thinned = |thinning| {
            let cfg = LioConfig {
                thinning,
                ..LioConfig::default()
            };
            preprocess(&cloud, |_| None, [0.0; 4], &cfg, None)
        };
        let (first, centroid) = (thinned(ThinBy::First), thinned(ThinBy::Centroid));
        // Over the cubes the wall runs through, away from its edges (where the noise spills
        // a return or two into cubes of their own).
        let off_the_wall = |pts: &[Vector3<f64>], to: f64| {
            let on: Vec<f64> = (pts.iter())
                .filter(|p| {
                    (3.0..to).contains(&p.x) && p.y.abs() < 0.8 && (0.4..0.8).contains(&p.z)
                })
                .map(|p| (p.x - 3.05).powi(2))
                .collect();
            (on.iter().sum::<f64>() / on.len() as f64).sqrt()
        };
        assert_eq!(first.points.len(), centroid.points.len());
        assert_eq!(first.map_points.len(), centroid.map_points.len());
        // The registration's cubes (x from 3.0 to 3.2), then the map's (to 3.1).
        type Of = fn(&Scan) -> &[Vector3<f64>];
        let checks: [(Of, f64, f64); 2] =
            [(|s| &s.points, 3.2, 0.3), (|s| &s.map_points, 3.1, 0.5)];
        for (of, to, at_most) in checks {
            let (a, b) = (
                off_the_wall(of(&first), to),
                off_the_wall(of(&centroid), to),
            );
            assert!(
                a > 0.015 && b < at_most * a,
                "first returns {a:.4} m, centroids {b:.4} m"
            );
        }
    }
}
