//! The hardware the node reads and drives, behind traits.
//!
//! The simulator implements these today; drivers for the VLP-16, the Witmotion IMU, the
//! wheel encoders and the R-Net motor board will implement them on the chair. The node
//! never sees anything else of the outside world. A clock is the main loop's: it stamps
//! [`crate::Inputs::now`]; the node itself reads none.

use conav_protocol::{DepthImage, PointCloud, Twist2};
use serde::{Deserialize, Serialize};

/// One IMU reading in the `base_link` frame (the IMU is mounted axis-aligned with it).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ImuSample {
    pub stamp: f64,
    /// Angular rate (rad/s) about x, y, z.
    pub gyro: [f64; 3],
    /// Specific force (m/s²) along x, y, z; at rest z reads +g.
    pub accel: [f64; 3],
}

/// Cumulative encoder counts of the two drive wheels (forward rotation counts up).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EncoderReading {
    pub stamp: f64,
    pub left_ticks: i64,
    pub right_ticks: i64,
}

/// The robot's clock, seconds since start. Simulated time in the simulator.
pub trait Clock {
    fn now_s(&self) -> f64;
}

/// A spinning LiDAR: hands over each completed revolution once.
pub trait Lidar {
    fn take_cloud(&mut self) -> Option<PointCloud>;
}

/// An RGB-D camera: hands over its latest depth frame once (a chair without one returns
/// None, and the node drives on the LiDAR alone).
pub trait Camera {
    fn take_depth(&mut self) -> Option<DepthImage>;
}

/// An inertial unit: hands over the samples taken since the last call.
pub trait Imu {
    fn take_samples(&mut self, out: &mut Vec<ImuSample>);
}

/// The wheel encoders: the latest cumulative counts, if the encoders answer.
pub trait Encoders {
    fn read(&mut self) -> Option<EncoderReading>;
}

/// The drive: takes a body velocity command (v forward m/s, w yaw rate rad/s).
pub trait Drive {
    fn send(&mut self, command: Twist2);
}

/// Everything the node needs from a chair, real or simulated.
pub trait Hal: Clock + Lidar + Camera + Imu + Encoders + Drive {}

impl<T: Clock + Lidar + Camera + Imu + Encoders + Drive> Hal for T {}
