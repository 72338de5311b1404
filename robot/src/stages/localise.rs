//! Stage 2, localise: where the chair is in `map`.
//!
//! Wheel + gyro odometry (`odom_from_base`) at every cycle, placed in the map by
//! `map_from_odom`: first the initial pose, as an operator sets it, then, at each LiDAR
//! revolution, the LiDAR-inertial odometry's registered pose (`slam::LidarOdometry`), so
//! the wheels carry the pose between revolutions and the scans correct their drift.
//! Everything downstream works in `map`. Short histories of both poses let the odometry
//! de-skew a revolution and perception place each point where the chair was when it fired.

use conav_protocol::{Event, EventKind, PointCloud, Pose2, Twist2};
use serde::{Deserialize, Serialize};

use crate::chair::ChairGeometry;
use crate::geometry::{compose, PoseHistory};
use crate::geometry::{inverse, wrap_angle};
use crate::hal::{EncoderReading, ImuSample};
use crate::slam::keyframes::KeyframeConfig;
use crate::slam::map_check::CheckConfig;
use crate::slam::map_match::MatchConfig;
use crate::slam::occupancy::OccupancyConfig;
use crate::slam::{LidarOdometry, LioConfig, ScanReport};
use crate::wheel_odometry::Odometry;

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
    /// On a given map: the check that the scans still fit it, and the search when not.
    pub check: CheckConfig,
    /// Build a 2D occupancy grid from the registered scans (not yet used for planning).
    pub build_grid: bool,
    pub occupancy: OccupancyConfig,
    /// While building the grid: keyframes, loop closure and the pose graph.
    pub keyframes: KeyframeConfig,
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
            check: CheckConfig::default(),
            build_grid: false,
            occupancy: OccupancyConfig::default(),
            keyframes: KeyframeConfig::default(),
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
    /// Doubtful revolutions in a row (the scan did not fit the map), and whether the
    /// chair is lost.
    doubtful: u32,
    lost: bool,
    /// The placement jumped (found again, or set by a person) since last asked.
    jumped: bool,
    cfg: LocaliseConfig,
}

impl Localiser {
    pub fn new(geometry: ChairGeometry, map_from_odom: Pose2, cfg: LocaliseConfig) -> Self {
        Self {
            odometry: Odometry::new(geometry, cfg.gyro_bias_window),
            map_from_odom,
            history: PoseHistory::new(cfg.history_s),
            odom_history: PoseHistory::new(cfg.history_s),
            lio: cfg.lidar_odometry.then(|| {
                let mapping = cfg.build_grid.then_some((cfg.occupancy, cfg.keyframes));
                LidarOdometry::new(cfg.lio, mapping)
            }),
            last_scan: None,
            doubtful: 0,
            lost: false,
            jumped: false,
            cfg,
        }
    }

    /// Localises in `grid` (the chair's map): with the LiDAR odometry on, each revolution's
    /// returns in `band` (m above the floor) are checked against it, and matched against it
    /// when map matching is switched on.
    pub fn localise_in(&mut self, grid: &conav_protocol::OccupancyGrid, band: [f64; 2]) {
        let cfg = self.cfg;
        if let Some(lio) = self.lio.as_mut() {
            let matching = cfg.map_matching.then_some(cfg.matching);
            lio.localise_in(grid, matching, cfg.check, band);
        }
    }

    /// Registers a revolution (when the LiDAR odometry is on) and places the odometry in the
    /// map by it; on a given map, checks the scan still fits it, searches for the pose when
    /// it has not for a while, and says when the chair is lost or found (`events`).
    /// `self_body`: the chair's own box in `base_link`, dropped from the cloud.
    pub fn register(
        &mut self,
        now: f64,
        cloud: &PointCloud,
        self_body: [f64; 4],
        events: &mut Vec<Event>,
    ) -> Option<&ScanReport> {
        let lio = self.lio.as_mut()?;
        let history = &self.odom_history;
        let report = lio.process(cloud, |t| history.at(t), self_body, self.map_from_odom)?;
        if report.trusted {
            self.place_at(report.end_s, report.map_from_base);
        }
        if report.loop_closure.is_some() {
            // What was placed in `map` by the poses before the graph moved is off now.
            self.jumped = true;
        }
        if let Some(fit) = report.map_fit {
            self.check(now, fit, &report, events);
        }
        self.last_scan = Some(report);
        self.last_scan.as_ref()
    }

    /// Places the odometry so that the chair was at `map_from_base` at `t`.
    fn place_at(&mut self, t: f64, map_from_base: Pose2) {
        if let Some(odom_then) = self.odom_history.at(t) {
            let p = compose(map_from_base, inverse(odom_then));
            let corrected = Pose2::new(p.x, p.y, wrap_angle(p.theta));
            // The recent poses in `map` move with it, so this revolution's obstacle points
            // are placed where the corrected chair was.
            self.history
                .correct(compose(corrected, inverse(self.map_from_odom)));
            self.map_from_odom = corrected;
        }
    }

    /// The map check's verdict on one revolution that fit the map by `fit`.
    fn check(&mut self, now: f64, fit: f64, report: &ScanReport, events: &mut Vec<Event>) {
        let cfg = self.cfg.check;
        if fit >= cfg.min_fit {
            self.doubtful = 0;
            if std::mem::take(&mut self.lost) {
                events.push(EventKind::Relocalised.at(
                    now,
                    format!("the scans fit the map again ({:.0} %)", 100.0 * fit),
                ));
            }
            return;
        }
        self.doubtful += 1;
        let due = self.doubtful == cfg.doubtful_revolutions
            || (self.lost && self.doubtful.is_multiple_of(cfg.retry_revolutions.max(1)));
        if !due {
            return;
        }
        let at = report.map_from_base;
        let found = self.lio.as_ref().and_then(|lio| lio.search(at));
        match found {
            Some((pose, f)) if f >= cfg.accept_fit => {
                self.place_at(report.end_s, pose);
                if let Some(lio) = self.lio.as_mut() {
                    lio.restart();
                }
                self.doubtful = 0;
                self.lost = false;
                self.jumped = true;
                let moved = (pose.x - at.x).hypot(pose.y - at.y);
                let turned = wrap_angle(pose.theta - at.theta).to_degrees();
                events.push(EventKind::Relocalised.at(
                    now,
                    format!(
                        "the scans fit the map {:.0} % there: position corrected by {moved:.2} m and {turned:.0}°",
                        100.0 * f
                    ),
                ));
            }
            _ if !self.lost => {
                self.lost = true;
                let best = found.map_or(0.0, |(_, f)| f);
                events.push(EventKind::LocalisationLost.at(
                    now,
                    format!(
                        "only {:.0} % of the scan fits the map here, and {:.0} % at best within {:.1} m: \
                         set the chair's position on the map",
                        100.0 * fit,
                        100.0 * best,
                        cfg.search_m
                    ),
                ));
            }
            _ => {}
        }
    }

    /// A person says where the chair is (`cmd/initial_pose`): the localisation starts again
    /// from there, and checks it against the map as ever.
    pub fn set_pose(&mut self, now: f64, pose: Pose2, events: &mut Vec<Event>) {
        let p = compose(pose, inverse(self.odometry.pose()));
        let placed = Pose2::new(p.x, p.y, wrap_angle(p.theta));
        self.history
            .correct(compose(placed, inverse(self.map_from_odom)));
        self.map_from_odom = placed;
        if let Some(lio) = self.lio.as_mut() {
            lio.restart();
        }
        self.doubtful = 0;
        self.lost = false;
        self.jumped = true;
        events.push(EventKind::Relocalised.at(
            now,
            format!(
                "position set to ({:.2}, {:.2}) facing {:.0}°",
                pose.x,
                pose.y,
                pose.theta.to_degrees()
            ),
        ));
    }

    /// True once after the placement jumped: what was placed in `map` by the old pose is
    /// to be forgotten.
    pub fn take_jump(&mut self) -> bool {
        std::mem::take(&mut self.jumped)
    }

    /// The localisation does not know where the chair is on its map.
    pub fn lost(&self) -> bool {
        self.lost
    }

    /// The keyframes and their pose graph, while mapping.
    pub fn keyframes(&self) -> Option<&crate::slam::keyframes::KeyframeMap> {
        self.lio.as_ref()?.keyframes()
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
