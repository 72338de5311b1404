//! Obstacle points from a LiDAR cloud, for the local grid, the MPC's barriers and the
//! safety supervisor.
//!
//! Each point is moved into `base_link`, then dropped if it is too near or too far, inside
//! the chair's own body (seat, rider, armrests: the sensor sees them too), on the floor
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
    /// The chair's own body in `base_link`: x from, x to, y from, y to (m). It is larger
    /// than the seat and rider by the sensor's range noise (3σ ≈ 9 cm), which smears their
    /// returns outward along the rays.
    pub self_body: [f64; 4],
    pub voxel_m: f64,
}

impl Default for ObstacleConfig {
    fn default() -> Self {
        Self {
            min_range_m: 0.3,
            max_range_m: 15.0,
            floor_clearance_m: 0.04,
            max_height_m: 1.45,
            self_body: [-0.52, 0.32, -0.42, 0.38],
            voxel_m: 0.05,
        }
    }
}

/// Obstacle points in `base_link` as it was when each was fired: (x, y, firing time on the
/// robot's clock), thinned.
pub fn obstacle_points(cloud: &PointCloud, cfg: &ObstacleConfig) -> Vec<[f64; 3]> {
    let base_from_lidar = Rigid3::from_mount(&cloud.base_from_lidar);
    let mut seen = CellSet::default();
    let mut out = Vec::new();
    let [bx0, bx1, by0, by1] = cfg.self_body;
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
        if (bx0..=bx1).contains(&q[0]) && (by0..=by1).contains(&q[1]) {
            continue;
        }
        let key = (
            crate::geometry::cell(q[0], cfg.voxel_m),
            crate::geometry::cell(q[1], cfg.voxel_m),
        );
        if seen.insert(key) {
            out.push([q[0], q[1], cloud.stamp + f64::from(p.t)]);
        }
    }
    out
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
}
