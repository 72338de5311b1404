//! SLAM on the chair, the LiDAR-inertial odometry first (the Faster-LIO role).
//!
//! Per revolution: [`preprocess`] moves the cloud into `base_link`, drops the chair's own
//! body and what is out of range, de-skews every point to the revolution's end with the
//! wheel + gyro odometry's motion over the sweep, and thins it; [`lidar_odometry`] predicts the
//! pose from the same odometry, registers the scan against the local [`voxel_map`]
//! (point-to-plane ICP in [`registration`], robust kernel, correspondence distance from the
//! [`threshold`]), keeps the wheels' word along any direction the scan cannot see (a bare
//! corridor's axis), and folds the scan into the map. Pure code on nalgebra: no I/O, so it
//! runs in the node, in tests and on recorded data alike ([`mapper`]: a bag's scans and
//! odometry mapped offline).

pub mod anywhere;
pub mod closures;
pub mod config;
pub mod envelope;
pub mod keyframes;
pub mod lidar_odometry;
pub mod map_check;
pub mod map_match;
pub mod mapper;
pub mod occupancy;
pub mod pose_graph;
pub mod preprocess;
pub mod registration;
pub mod threshold;
pub mod voxel_map;

pub use config::LioConfig;
pub use lidar_odometry::{LidarOdometry, ScanReport};
