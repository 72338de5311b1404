//! Stage 2, localise: where the chair is in `map`.
//!
//! Wheel + gyro odometry (`odom_from_base`) at every cycle, placed in the map by
//! `map_from_odom`: first the initial pose, as an operator sets it, then, at each LiDAR
//! revolution, the LiDAR-inertial odometry's registered pose (`slam::LidarOdometry`), so
//! the wheels carry the pose between revolutions and the scans correct their drift.
//! Everything downstream works in `map`. Short histories of both poses let the odometry
//! de-skew a revolution and perception place each point where the chair was when it fired.

use conav_protocol::{PointCloud, Pose2, Twist2};
use serde::{Deserialize, Serialize};

use crate::config::ChairGeometry;
use crate::geometry::{compose, PoseHistory};
use crate::geometry::{inverse, wrap_angle};
use crate::hal::{EncoderReading, ImuSample};
use crate::odometry::Odometry;
use crate::slam::map_match::MatchConfig;
use crate::slam::occupancy::OccupancyConfig;
use crate::slam::{LidarOdometry, LioConfig, ScanReport};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LocaliseConfig {
    /// Pose history kept for de-skewing (s): more than one LiDAR revolution.
    pub history_s: f64,
    /// Stationary gyro samples averaged for the bias before it only tracks drift.
    pub gyro_bias_window: f64,
    /// Correct the odometry with the LiDAR at each revolution.
    pub lidar_odometry: bool,
    pub lio: LioConfig,
    /// Match each revolution against the chair's map, when it has one (localisation). Off:
    /// on an accurate map it bounds the error to about 2 cm, but on a map built with drift
    /// it can run away (see docs/architecture.md) until loop closure and a divergence check
    /// are in.
    pub map_matching: bool,
    pub matching: MatchConfig,
    /// Build a 2D occupancy grid from the registered scans (not yet used for planning).
    pub build_grid: bool,
    pub occupancy: OccupancyConfig,
    /// While mapping, the built grid becomes the planner's map this often (s): each
    /// adoption rebuilds the costmap and replans an active goal.
    pub adopt_grid_s: f64,
}

impl Default for LocaliseConfig {
    fn default() -> Self {
        Self {
            history_s: 0.5,
            gyro_bias_window: 2000.0,
            lidar_odometry: true,
            lio: LioConfig::default(),
            map_matching: false,
            matching: MatchConfig::default(),
            build_grid: false,
            occupancy: OccupancyConfig::default(),
            adopt_grid_s: 2.0,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Localiser {
    odometry: Odometry,
    map_from_odom: Pose2,
    history: PoseHistory,
    odom_history: PoseHistory,
    lio: Option<LidarOdometry>,
    last_scan: Option<ScanReport>,
    cfg: LocaliseConfig,
}

impl Localiser {
    pub fn new(geometry: ChairGeometry, map_from_odom: Pose2, cfg: LocaliseConfig) -> Self {
        Self {
            odometry: Odometry::new(geometry, cfg.gyro_bias_window),
            map_from_odom,
            history: PoseHistory::new(cfg.history_s),
            odom_history: PoseHistory::new(cfg.history_s),
            lio: cfg
                .lidar_odometry
                .then(|| LidarOdometry::new(cfg.lio, cfg.build_grid.then_some(cfg.occupancy))),
            last_scan: None,
            cfg,
        }
    }

    /// Localises in `grid` (the chair's map): the LiDAR odometry matches each revolution's
    /// returns in `band` (m above the floor) against it, when both are switched on.
    pub fn localise_in(&mut self, grid: &conav_protocol::OccupancyGrid, band: [f64; 2]) {
        let cfg = self.cfg;
        if let (true, Some(lio)) = (cfg.map_matching, self.lio.as_mut()) {
            lio.localise_in(grid, cfg.matching, band);
        }
    }

    /// Registers a revolution (when the LiDAR odometry is on) and places the odometry in the
    /// map by it. `self_body`: the chair's own box in `base_link`, dropped from the cloud.
    pub fn register(&mut self, cloud: &PointCloud, self_body: [f64; 4]) -> Option<&ScanReport> {
        let lio = self.lio.as_mut()?;
        let history = &self.odom_history;
        let report = lio.process(cloud, |t| history.at(t), self_body, self.map_from_odom)?;
        if report.trusted {
            if let Some(odom_end) = self.odom_history.at(report.end_s) {
                let p = compose(report.map_from_base, inverse(odom_end));
                let corrected = Pose2::new(p.x, p.y, wrap_angle(p.theta));
                // The recent poses in `map` move with it, so this revolution's obstacle
                // points are placed where the corrected chair was.
                self.history
                    .correct(compose(corrected, inverse(self.map_from_odom)));
                self.map_from_odom = corrected;
            }
        }
        self.last_scan = Some(report);
        self.last_scan.as_ref()
    }

    /// The occupancy grid built from the scans so far, when one is built.
    pub fn built_grid(&self, stamp: f64) -> Option<conav_protocol::OccupancyGrid> {
        self.lio.as_ref()?.occupancy()?.to_grid(stamp)
    }

    /// The last revolution's registration, when the LiDAR odometry runs.
    pub fn last_scan(&self) -> Option<&ScanReport> {
        self.last_scan.as_ref()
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
        self.odom_history.push(now, self.odometry.pose());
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
