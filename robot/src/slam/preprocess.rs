//! A revolution made ready for registration: into `base_link`, the chair's own body and
//! what is out of range dropped, de-skewed, thinned.
//!
//! The VLP-16 fires its columns over 0.1 s while the chair moves; each point is carried to
//! where the chair was at the revolution's end, by the motion the wheel + gyro odometry
//! measured between the point's firing time and the end (the gyro's rotation over the
//! sweep, the wheels' distance). Without it a turning chair's walls smear and bend.

use crate::hashing::CellSet;

use conav_protocol::{PointCloud, Pose2};
use nalgebra::{Isometry3, Point3, Vector3};

use super::config::LioConfig;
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
    let base_end_from_odom = odom_at(end_s).map(|p| lift(p).inverse());
    let [bx0, bx1, by0, by1] = self_body;
    let mut seen = CellSet::default();
    let mut seen_fine = CellSet::default();
    let mut seen_plan = CellSet::default();
    let mut plan_points = Vec::new();
    let mut points = Vec::new();
    let mut map_points = Vec::new();
    for p in &cloud.points {
        let local = [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
        let range = (local[0] * local[0] + local[1] * local[1] + local[2] * local[2]).sqrt();
        if !(cfg.min_range_m..=cfg.max_range_m).contains(&range) || !range.is_finite() {
            continue;
        }
        let q = base_from_lidar.apply(local);
        if (bx0..=bx1).contains(&q[0]) && (by0..=by1).contains(&q[1]) {
            continue;
        }
        let fired = Point3::new(q[0], q[1], q[2]);
        let at_end = match (&base_end_from_odom, odom_at(cloud.stamp + f64::from(p.t))) {
            (Some(end_from_odom), Some(odom_from_fired)) => {
                (end_from_odom * lift(odom_from_fired)) * fired
            }
            _ => fired,
        };
        let k = |v: f64, size: f64| (v / size).floor() as i64;
        let (coarse, fine) = (cfg.scan_voxel_m, 0.5 * cfg.scan_voxel_m);
        if seen.insert((
            k(at_end.x, coarse),
            k(at_end.y, coarse),
            k(at_end.z, coarse),
        )) {
            points.push(at_end.coords);
        }
        if seen_fine.insert((k(at_end.x, fine), k(at_end.y, fine), k(at_end.z, fine))) {
            map_points.push(at_end.coords);
        }
        if let Some(grid_m) = grid_m {
            let band = (at_end.z / 0.5).floor().clamp(-1.0, 4.0) as i64;
            if seen_plan.insert((k(at_end.x, grid_m), k(at_end.y, grid_m), band)) {
                plan_points.push(at_end.coords);
            }
        }
    }
    Scan {
        end_s,
        points,
        map_points,
        plan_points,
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
}
