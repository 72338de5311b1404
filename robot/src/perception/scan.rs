//! The planar scan for user interfaces: the cloud's obstacle band, projected onto the floor.
//!
//! Points are moved into `base_link`, kept when they stand between `min_height_m` and
//! `max_height_m` above the floor (so the floor itself and the ceiling drop out), and the
//! nearest per angular bin is kept, as a laser scanner at floor level would see it.

use conav_protocol::{PointCloud, Scan};

use super::transform::Rigid3;
use crate::geometry::bearing;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScanConfig {
    pub beams: usize,
    pub min_height_m: f64,
    pub max_height_m: f64,
    pub range_min_m: f64,
    pub range_max_m: f64,
}

impl Default for ScanConfig {
    fn default() -> Self {
        Self {
            beams: 720,
            min_height_m: 0.05,
            max_height_m: 1.9,
            range_min_m: 0.1,
            range_max_m: 100.0,
        }
    }
}

/// Projects `cloud` into a scan in `base_link`.
pub fn project(cloud: &PointCloud, cfg: &ScanConfig) -> Scan {
    let base_from_lidar = Rigid3::from_mount(&cloud.base_from_lidar);
    let beams = cfg.beams.max(1);
    let increment = std::f64::consts::TAU / beams as f64;
    let angle_min = -std::f64::consts::PI;
    // The nearest range per bin (infinite: none); rounded once per bin at the end, which
    // gives what rounding every point would (rounding keeps order).
    let mut nearest = vec![f64::INFINITY; beams];
    let per_radian = beams as f64 / std::f64::consts::TAU;
    for p in &cloud.points {
        let q = base_from_lidar.apply([f64::from(p.x), f64::from(p.y), f64::from(p.z)]);
        if !(cfg.min_height_m..=cfg.max_height_m).contains(&q[2]) {
            continue;
        }
        let r = (q[0] * q[0] + q[1] * q[1]).sqrt();
        if !(cfg.range_min_m..=cfg.range_max_m).contains(&r) {
            continue;
        }
        let mut bin = ((bearing(q[1], q[0]) - angle_min) * per_radian) as usize;
        if bin >= beams {
            bin %= beams;
        }
        let slot = &mut nearest[bin];
        if r < *slot {
            *slot = r;
        }
    }
    // Millimetres are plenty for a display, and keep the JSON short.
    let ranges = nearest
        .into_iter()
        .map(|r| r.is_finite().then(|| (r * 1000.0).round() / 1000.0))
        .collect();
    Scan {
        stamp: cloud.stamp,
        frame: "base_link".into(),
        angle_min,
        angle_increment: increment,
        range_min: cfg.range_min_m,
        range_max: cfg.range_max_m,
        ranges,
        camera: Vec::new(),
        drops: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use conav_protocol::{CloudPoint, Mount};

    use super::*;

    #[test]
    fn keeps_the_nearest_obstacle_point_per_bin_and_drops_the_floor() {
        let mount = Mount {
            x: 0.2,
            z: 0.9,
            ..Mount::default()
        };
        let pt = |x: f32, y: f32, z: f32| CloudPoint {
            x,
            y,
            z,
            ..CloudPoint::default()
        };
        let cloud = PointCloud {
            stamp: 1.0,
            scan_duration_s: 0.1,
            base_from_lidar: mount,
            points: vec![pt(3.0, 0.0, 0.0), pt(2.0, 0.0, 0.1), pt(1.0, 0.0, -0.9)],
        };
        let scan = project(&cloud, &ScanConfig::default());
        let ahead = ((0.0 - scan.angle_min) / scan.angle_increment) as usize;
        assert_eq!(scan.ranges[ahead], Some(2.2));
        assert_eq!(
            scan.ranges.iter().flatten().count(),
            1,
            "floor point dropped"
        );
    }
}
