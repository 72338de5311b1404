//! Every setting of the LiDAR odometry, with its default and the reason for it.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LioConfig {
    /// Returns nearer than this are dropped (m): the sensor's own blind zone and the rider.
    pub min_range_m: f64,
    /// Returns farther than this are dropped (m): indoors nothing useful lies beyond, and
    /// far points are few and noisy.
    pub max_range_m: f64,
    /// The scan is thinned to one point per cube of this side before registration (m; the
    /// map's cubes are half of it): about 2,000 points a revolution in the corridor,
    /// enough to constrain six degrees.
    pub scan_voxel_m: f64,
    /// Which of a cube's returns stands for it after thinning (`first`, or `centroid`;
    /// docs/architecture.md has what each does to the estimate).
    #[serde(default)]
    pub thinning: ThinBy,
    /// The local map's voxels (m): each holds a plane fitted to its points; 0.4 m resolves a
    /// whiteboard's face and a wall's corner apart.
    pub map_voxel_m: f64,
    /// Points kept per map voxel: enough for a stable plane fit, few enough to stay fast.
    pub max_points_per_voxel: usize,
    /// Map voxels farther than this from the chair are forgotten (m).
    pub map_radius_m: f64,
    /// A voxel's points make a plane when the smallest spread (standard deviation) is below
    /// this fraction of the middle one: a wall with the VLP-16's 3 cm noise in a 0.4 m voxel
    /// is about 0.25, a leg or a line near 1.
    pub planarity: f64,
    /// ICP iterations at most, and the step under which it has converged (m or rad).
    pub max_iterations: usize,
    pub convergence: f64,
    /// The correspondence threshold before enough motion was seen to adapt it (m).
    pub initial_threshold_m: f64,
    /// The threshold adapts only from steps longer than this (m), as in KISS-ICP (a chair
    /// moves 2–8 cm a revolution).
    pub min_motion_m: f64,
    /// A direction of the registration whose information (eigenvalue of JᵀWJ, in units of
    /// fully aligned points) falls below this is reported degenerate (a bare corridor's axis).
    pub min_information: f64,
    /// A point's distance to its plane is this uncertain (m): the VLP-16's range noise.
    pub point_sigma_m: f64,
    /// The wheels' prediction of a revolution's motion is this uncertain: a base (m, rad)
    /// plus a share of the motion. Along what the scan cannot see, the prediction holds.
    pub odom_sigma_m: f64,
    pub odom_sigma_rad: f64,
    pub odom_sigma_per_motion: f64,
    /// The floor holds the chair: height, roll and pitch stay within this (m, rad).
    pub floor_sigma: f64,
    /// Fewer matched points than this and the scan is not trusted at all.
    pub min_matches: usize,
    /// The LiDAR is a planar laser (one ring: a SICK or Hokuyo on many wheelchairs): the
    /// local map's voxels hold the vertical plane through the line its returns draw on the
    /// floor plan (see `voxel_map`), and the floor prior holds height, roll and pitch.
    #[serde(default)]
    pub single_ring: bool,
}

impl Default for LioConfig {
    fn default() -> Self {
        Self {
            min_range_m: 0.5,
            max_range_m: 30.0,
            scan_voxel_m: 0.2,
            thinning: ThinBy::First,
            map_voxel_m: 0.4,
            max_points_per_voxel: 20,
            map_radius_m: 30.0,
            planarity: 0.3,
            max_iterations: 12,
            convergence: 5e-4,
            initial_threshold_m: 1.0,
            min_motion_m: 0.02,
            min_information: 40.0,
            point_sigma_m: 0.03,
            odom_sigma_m: 0.001,
            odom_sigma_rad: 0.001,
            odom_sigma_per_motion: 0.01,
            floor_sigma: 0.01,
            min_matches: 100,
            single_ring: false,
        }
    }
}

/// Which return stands for a cube of the scan after thinning.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThinBy {
    /// The first return to land in it (KISS-ICP's choice), in firing order.
    #[default]
    First,
    /// The centroid of its returns (PCL's voxel grid, as FAST-LIO and LIO-SAM thin). A
    /// first return carries the sensor's whole range noise, a centroid a fraction of it:
    /// in the corridor the odometry's lean across it (3–4 cm) goes, and on the ring with an
    /// 8 m local map its closures take out less of the drift (docs/architecture.md).
    Centroid,
}
