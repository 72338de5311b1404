//! Stage 2, localise: where the chair is in `map`.
//!
//! Today: wheel + gyro odometry (`odom_from_base`) placed in the map by the initial pose
//! (`map_from_odom`), as an operator sets it. The SLAM stage will correct `map_from_odom`
//! from the LiDAR; everything downstream already works in `map`. A short history of
//! `map_from_base` lets perception place each LiDAR point where the chair was when it fired.

use conav_protocol::{Pose2, Twist2};
use serde::{Deserialize, Serialize};

use crate::config::ChairGeometry;
use crate::geometry::{compose, PoseHistory};
use crate::hal::{EncoderReading, ImuSample};
use crate::odometry::Odometry;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LocaliseConfig {
    /// Pose history kept for de-skewing (s): more than one LiDAR revolution.
    pub history_s: f64,
    /// Stationary gyro samples averaged for the bias before it only tracks drift.
    pub gyro_bias_window: f64,
}

impl Default for LocaliseConfig {
    fn default() -> Self {
        Self {
            history_s: 0.5,
            gyro_bias_window: 2000.0,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Localiser {
    odometry: Odometry,
    map_from_odom: Pose2,
    history: PoseHistory,
}

impl Localiser {
    pub fn new(geometry: ChairGeometry, map_from_odom: Pose2, cfg: LocaliseConfig) -> Self {
        Self {
            odometry: Odometry::new(geometry, cfg.gyro_bias_window),
            map_from_odom,
            history: PoseHistory::new(cfg.history_s),
        }
    }

    /// Folds in this cycle's encoder reading and IMU samples; returns `map_from_base`.
    pub fn update(
        &mut self,
        now: f64,
        encoders: Option<EncoderReading>,
        imu: &[ImuSample],
    ) -> Pose2 {
        if let Some(enc) = encoders {
            self.odometry.update(enc, imu);
        }
        let map_from_base = self.map_from_base();
        self.history.push(now, map_from_base);
        map_from_base
    }

    pub fn map_from_base(&self) -> Pose2 {
        compose(self.map_from_odom, self.odometry.pose())
    }

    pub fn odom_from_base(&self) -> Pose2 {
        self.odometry.pose()
    }

    /// The body velocity the odometry measures.
    pub fn twist(&self) -> Twist2 {
        self.odometry.twist()
    }

    /// `map_from_base` at a past instant (clamped to the history's span).
    pub fn map_from_base_at(&self, t: f64) -> Option<Pose2> {
        self.history.at(t)
    }
}
