//! Obstacle points from a LiDAR cloud, for the local grid, the MPC's barriers and the
//! safety supervisor.
//!
//! Each point is moved into `base_link`, then dropped if it is too near or too far, the
//! chair's own body (seat, rider, armrests: the sensor sees them too), on the floor
//! (below `floor_clearance_m`, so ground returns never look like obstacles) or above the
//! chair (`max_height_m`, so the ceiling and overhangs the chair passes under drop out).
//! What is left — a whiteboard's feet and board, a manikin, a wall — is collapsed onto the
//! floor and thinned to one point per `voxel_m` square.

use crate::hashing::CellSet;

use conav_protocol::PointCloud;

use super::transform::Rigid3;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObstacleConfig {
    pub min_range_m: f64,
    pub max_range_m: f64,
    pub floor_clearance_m: f64,
    pub max_height_m: f64,
    /// Where the chair's own returns can land, in `base_link`: x from, x to, y from, y to
    /// (m). It is larger than the seat and rider (`body`) by the sensor's range noise
    /// (3σ ≈ 9 cm), which smears their returns along the rays, and it holds the sensor.
    pub self_body: [f64; 4],
    /// The seat, backrest and rider themselves, in `base_link`: x from, x to, y from, y to,
    /// z from, z to (m). A return inside `self_body` is the chair's own only when its ray
    /// passes through this box: what the sensor sees beside the chair, where no ray meets
    /// the rider, is an obstacle however near it is (a door's jamb at the chair's side).
    /// Absent from older configurations and recordings: a box every ray meets, so all of
    /// `self_body` is the chair's own, as it was.
    #[serde(default = "every_ray_meets")]
    pub body: [f64; 6],
    pub voxel_m: f64,
    /// The sensor's vertical field of view, lowest and highest beam (deg): with it, what the
    /// sensor cannot see now (nearer than `min_range_m`, below its lowest beam or above its
    /// highest, behind the rider) is remembered, not forgotten for not being seen. Absent
    /// from older configurations and recordings: everything ages alike, as it did.
    #[serde(default)]
    pub vertical_fov_deg: Option<[f64; 2]>,
}

impl Default for ObstacleConfig {
    fn default() -> Self {
        Self {
            min_range_m: 0.3,
            max_range_m: 15.0,
            floor_clearance_m: 0.04,
            max_height_m: 1.45,
            self_body: [-0.52, 0.32, -0.42, 0.38],
            body: [-0.42, 0.22, -0.28, 0.28, 0.0, 1.4],
            voxel_m: 0.05,
            vertical_fov_deg: Some([-15.0, 15.0]),
        }
    }
}

/// Obstacle points in `base_link` as it was when each was fired: (x, y, height, firing time
/// on the robot's clock), thinned.
pub fn obstacle_points(cloud: &PointCloud, cfg: &ObstacleConfig) -> Vec<[f64; 4]> {
    let base_from_lidar = Rigid3::from_mount(&cloud.base_from_lidar);
    let mut seen = CellSet::default();
    let mut out = Vec::new();
    let [bx0, bx1, by0, by1] = cfg.self_body;
    let sensor = base_from_lidar.apply([0.0; 3]);
    for p in &cloud.points {
        let local = [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
        let range = (local[0] * local[0] + local[1] * local[1] + local[2] * local[2]).sqrt();
        if !(cfg.min_range_m..=cfg.max_range_m).contains(&range) {
            continue;
        }
        let q = base_from_lidar.apply(local);
        if q[2] < cfg.floor_clearance_m || q[2] > cfg.max_height_m {
            continue;
        }
        if (bx0..=bx1).contains(&q[0])
            && (by0..=by1).contains(&q[1])
            && ray_meets_box(sensor, q, &cfg.body)
        {
            continue;
        }
        let key = (
            crate::geometry::cell(q[0], cfg.voxel_m),
            crate::geometry::cell(q[1], cfg.voxel_m),
        );
        if seen.insert(key) {
            out.push([q[0], q[1], q[2], cloud.stamp + f64::from(p.t)]);
        }
    }
    out
}

fn every_ray_meets() -> [f64; 6] {
    [-1e9, 1e9, -1e9, 1e9, -1e9, 1e9]
}

/// What the sensor can see now, from `ObstacleConfig`: its least range and the slopes of
/// its lowest and highest beams, worked out once for every point it is asked about.
pub struct View {
    min_d: f64,
    slopes: [f64; 2],
    body: [f64; 6],
}

impl View {
    /// A margin inside the edges: a point at an edge is seen only now and then.
    const MARGIN_M: f64 = 0.05;

    /// None without a field of view (`vertical_fov_deg`): then every point is in view.
    pub fn of(cfg: &ObstacleConfig) -> Option<Self> {
        let [lo, hi] = cfg.vertical_fov_deg?;
        Some(Self {
            min_d: cfg.min_range_m + 2.0 * Self::MARGIN_M,
            slopes: [lo.to_radians().tan(), hi.to_radians().tan()],
            body: cfg.body,
        })
    }

    /// True when `p` (x, y in `base_link`) is nearer the sensor at `sensor` than it sees
    /// at any height: the blind zone beside it.
    pub fn too_near(&self, sensor: [f64; 3], p: [f64; 2]) -> bool {
        (p[0] - sensor[0]).hypot(p[1] - sensor[1]) < self.min_d
    }

    /// True when the body (the rider, the seat) stands between the sensor at `sensor` and
    /// `p` (x, y, height in `base_link`): in the rider's shadow.
    pub fn shadowed(&self, sensor: [f64; 3], p: [f64; 3]) -> bool {
        meets_box(sensor, p, &self.body, 1.0)
    }

    /// True when the sensor, mounted at `sensor` (in `base_link`), can see the point `p`
    /// (x, y, height in `base_link`) now: far enough, within its beams, and not behind the
    /// body.
    pub fn sees(&self, sensor: [f64; 3], p: [f64; 3]) -> bool {
        let d = (p[0] - sensor[0]).hypot(p[1] - sensor[1]);
        let dz = p[2] - sensor[2];
        d >= self.min_d
            && dz >= d * self.slopes[0] + Self::MARGIN_M
            && dz <= d * self.slopes[1] - Self::MARGIN_M
            && !meets_box(sensor, p, &self.body, 1.0)
    }
}

/// True when the ray from `from` through `to`, on either side of `to`, meets the box
/// `[x0, x1, y0, y1, z0, z1]`: a return short of the box and one smeared beyond it are on
/// such a ray, one beside it is not.
fn ray_meets_box(from: [f64; 3], to: [f64; 3], b: &[f64; 6]) -> bool {
    meets_box(from, to, b, f64::INFINITY)
}

/// True when `from + t·(to − from)` lies in the box for some t in [0, `t_max`].
fn meets_box(from: [f64; 3], to: [f64; 3], b: &[f64; 6], t_max: f64) -> bool {
    let (mut near, mut far) = (0.0f64, t_max);
    for axis in 0..3 {
        let (lo, hi) = (b[2 * axis], b[2 * axis + 1]);
        let d = to[axis] - from[axis];
        if d.abs() < 1e-12 {
            if !(lo..=hi).contains(&from[axis]) {
                return false;
            }
            continue;
        }
        let (t0, t1) = ((lo - from[axis]) / d, (hi - from[axis]) / d);
        near = near.max(t0.min(t1));
        far = far.min(t0.max(t1));
        if near > far {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use conav_protocol::{CloudPoint, Mount};

    use super::*;

    #[test]
    fn keeps_obstacles_and_drops_floor_ceiling_body_and_duplicates() {
        let mount = Mount {
            x: 0.25,
            y: -0.36,
            z: 0.85,
            ..Mount::default()
        };
        // Points given in base_link, turned into the sensor frame.
        let pt = |x: f32, y: f32, z: f32| CloudPoint {
            x: x - 0.25,
            y: y + 0.36,
            z: z - 0.85,
            ..CloudPoint::default()
        };
        let cloud = PointCloud {
            stamp: 0.0,
            scan_duration_s: 0.1,
            base_from_lidar: mount,
            points: vec![
                pt(2.0, 0.0, 0.05),  // a whiteboard's foot: kept
                pt(2.01, 0.01, 1.2), // the same column higher up: thinned away
                pt(3.0, 1.0, 0.01),  // the floor
                pt(3.0, 1.0, 2.7),   // the ceiling
                pt(0.0, 0.1, 1.0),   // the rider
                pt(-1.5, 0.0, 0.5),  // something behind: kept
            ],
        };
        let pts = obstacle_points(&cloud, &ObstacleConfig::default());
        assert_eq!(pts.len(), 2, "{pts:?}");
        assert!((pts[0][0] - 2.0).abs() < 1e-6 && (pts[1][0] + 1.5).abs() < 1e-6);
    }

    #[test]
    fn beside_the_chair_on_the_sensors_side_is_an_obstacle_and_the_riders_smeared_returns_are_not()
    {
        let cfg = ObstacleConfig::default();
        let mount = Mount {
            x: 0.25,
            y: -0.36,
            z: 0.85,
            ..Mount::default()
        };
        let sensor = [0.25, -0.36, 0.85];
        // A point at `r` metres along the ray from the sensor toward `at` (base_link).
        let along = |at: [f64; 3], r: f64| {
            let d = [at[0] - sensor[0], at[1] - sensor[1], at[2] - sensor[2]];
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            CloudPoint {
                x: (d[0] / n * r) as f32,
                y: (d[1] / n * r) as f32,
                z: (d[2] / n * r) as f32,
                ..CloudPoint::default()
            }
        };
        let dist = |at: [f64; 3]| {
            ((at[0] - sensor[0]).powi(2)
                + (at[1] - sensor[1]).powi(2)
                + (at[2] - sensor[2]).powi(2))
            .sqrt()
        };
        let rider = [-0.3, -0.28, 0.9];
        let corner = [0.2, 0.26, 0.8];
        let jamb = [-0.1, -0.38, 0.8];
        let points = vec![
            along(rider, dist(rider) - 0.09),   // the rider's side, 3σ short
            along(rider, dist(rider) + 0.09),   // and 3σ long
            along(corner, dist(corner) + 0.09), // the far front corner, smeared out
            along(jamb, dist(jamb)),            // a jamb 6 cm beside the chair's right side
        ];
        let cloud = PointCloud {
            stamp: 0.0,
            scan_duration_s: 0.1,
            base_from_lidar: mount,
            points,
        };
        let pts = obstacle_points(&cloud, &cfg);
        assert_eq!(pts.len(), 1, "only the jamb: {pts:?}");
        assert!((pts[0][0] - jamb[0]).abs() < 1e-4 && (pts[0][1] - jamb[1]).abs() < 1e-4);
        // Every smeared return is inside the box the SLAM drops (self_body).
        let [bx0, bx1, by0, by1] = cfg.self_body;
        for p in &cloud.points[..3] {
            let q =
                Rigid3::from_mount(&mount).apply([f64::from(p.x), f64::from(p.y), f64::from(p.z)]);
            assert!(
                (bx0..=bx1).contains(&q[0]) && (by0..=by1).contains(&q[1]),
                "{q:?}"
            );
        }
    }

    #[test]
    fn a_configuration_without_the_body_keeps_the_whole_self_box_as_the_chairs_own() {
        let mut v = serde_json::to_value(ObstacleConfig::default()).unwrap();
        v.as_object_mut().unwrap().remove("body");
        let old: ObstacleConfig = serde_json::from_value(v).unwrap();
        // The ray to a jamb beside the chair's right side meets that body, as every ray
        // did before the body was configured; with today's body it does not.
        let (sensor, jamb) = ([0.25, -0.36, 0.85], [-0.1, -0.38, 0.8]);
        assert!(ray_meets_box(sensor, jamb, &old.body));
        assert!(!ray_meets_box(
            sensor,
            jamb,
            &ObstacleConfig::default().body
        ));
    }
}
