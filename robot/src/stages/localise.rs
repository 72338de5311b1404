//! Stage 3, localise: where the chair is in `map`.
//!
//! Wheel + gyro odometry (`odom_from_base`) at every cycle, placed in the map by
//! `map_from_odom`: first the initial pose, as an operator sets it, then, at each LiDAR
//! revolution, the LiDAR-inertial odometry's registered pose (`slam::LidarOdometry`), so
//! the wheels carry the pose between revolutions and the scans correct their drift.
//! Everything downstream works in `map`. Short histories of both poses let the odometry
//! de-skew a revolution and perception place each point where the chair was when it fired.

use conav_protocol::{
    Event, EventKind, OccupancyGrid, PointCloud, Pose2, PoseEstimate, PoseSource, SlamMode, Twist2,
};
use serde::{Deserialize, Serialize};

use crate::chair::ChairGeometry;
use crate::cycle::Inputs;
use crate::geometry::{compose, relative, PoseHistory};
use crate::geometry::{inverse, wrap_angle};
use crate::hal::{EncoderReading, ImuSample};
use crate::slam::anywhere::{Hypotheses, Search, Verdict};
use crate::slam::keyframes::KeyframeConfig;
use crate::slam::lidar_odometry::{ClosureWork, Handed};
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

impl LocaliseConfig {
    /// The settings for a planar laser (one ring: a SICK or Hokuyo) in place of the
    /// VLP-16: vertical planes through its lines, a finer thinning and fewer matches
    /// needed (a 720-beam scan keeps a few hundred points, not 2,000), returns from 0.1 m,
    /// and every return an obstacle, since it sees neither the floor nor above its own height.
    pub fn planar_laser(mut self) -> Self {
        self.lio.single_ring = true;
        self.lio.scan_voxel_m = 0.1;
        self.lio.min_matches = 30;
        self.lio.min_range_m = 0.1;
        self.occupancy.min_height_m = -10.0;
        self.occupancy.max_height_m = 10.0;
        self
    }
}

/// What the localise stage hands on.
#[derive(Debug, Clone, PartialEq)]
pub struct Located {
    /// The pose in `map` now.
    pub pose: Pose2,
    /// At a LiDAR revolution: the pose and how it was found, for `state/pose`.
    pub estimate: Option<PoseEstimate>,
    /// The chair knows where it is on its map.
    pub localised: bool,
    /// The placement jumped (found again, set by a person, a loop closed): what was placed
    /// in `map` by the old pose is to be forgotten.
    pub relocated: bool,
    /// While mapping, every `adopt_grid_s`: the grid built so far, to become the map.
    pub built: Option<OccupancyGrid>,
    /// While mapping off the cycle: a loop found at this revolution, for the main loop's
    /// worker to solve (its id comes back in `Inputs::adopt_loop`).
    pub loop_work: Option<Handed<ClosureWork>>,
}

impl Located {
    /// The chair localised at `pose`, and nothing else this cycle (for tests and benches
    /// of the stages after this one).
    pub fn at(pose: Pose2) -> Self {
        Self {
            pose,
            estimate: None,
            localised: true,
            relocated: false,
            built: None,
            loop_work: None,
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
    /// Localising in a map it was given ([`Localiser::localise_in`]).
    on_map: bool,
    /// While mapping: when the built grid is next handed on as the map.
    next_adoption: Option<f64>,
    /// The search of the whole map under way, while lost.
    anywhere: Option<Anywhere>,
    /// The position was never known (the chair started without one): only the whole
    /// map's search can give it, and a chance fit at the placeholder counts for nothing.
    unknown: bool,
    /// A search of the whole map has said it cannot tell (said once until found).
    said_cannot: bool,
    /// The unknown position is yet to be announced (at the first search).
    announce: bool,
    cfg: LocaliseConfig,
}

/// The whole map's search for a lost chair: searching from one revolution, then, where
/// it found several places alike, following them as the chair moves. Each knows the
/// odometry's and the LiDAR odometry's poses at the revolution it searched.
#[derive(Debug, Clone)]
enum Anywhere {
    Searching {
        search: Box<Search>,
        band: Vec<[f64; 2]>,
        at: Revolution,
    },
    Following {
        places: Hypotheses,
        at: Revolution,
    },
}

/// A revolution's end: its time, `odom_from_base`, and the LiDAR odometry's `map_from_base`.
#[derive(Debug, Clone, Copy)]
struct Revolution {
    t: f64,
    odom: Pose2,
    lio: Pose2,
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
            on_map: false,
            next_adoption: None,
            anywhere: None,
            unknown: false,
            said_cannot: false,
            announce: false,
            cfg,
        }
    }

    /// The chair's position on its map is not known (it was switched on without one):
    /// it is lost until a search of the whole map finds it, or a person sets it. False
    /// (and nothing changes) where that search cannot run: no map, no LiDAR odometry, or
    /// the search switched off.
    pub fn position_unknown(&mut self) -> bool {
        if !(self.on_map && self.lio.is_some() && self.cfg.check.anywhere.enabled) {
            return false;
        }
        self.lost = true;
        self.unknown = true;
        self.announce = true;
        true
    }

    /// Maps as the chair drives: the grid its scans build is handed on as the map every
    /// `adopt_grid_s` ([`Located::built`]). Needs the LiDAR odometry and `build_grid`.
    pub fn map_as_it_drives(&mut self) {
        self.next_adoption = Some(f64::NEG_INFINITY);
    }

    /// Stage 3: this cycle's odometry; at a revolution, its registration and the pose it
    /// gives. `self_body`: the chair's own box in `base_link`, dropped from the cloud.
    pub fn step(
        &mut self,
        inputs: &Inputs,
        self_body: [f64; 4],
        events: &mut Vec<Event>,
    ) -> Located {
        let now = inputs.now;
        self.update(now, inputs.encoders, &inputs.imu);
        if let (Some(id), Some(lio)) = (inputs.adopt_loop, self.lio.as_mut()) {
            lio.hand_in(id, inputs.solved_loop.clone());
        }
        let mut loop_work = None;
        let estimate = inputs.cloud.as_ref().map(|cloud| {
            let report = self.register(now, cloud, self_body, events).cloned();
            loop_work = report.as_ref().and_then(|r| r.loop_work.clone());
            PoseEstimate {
                stamp: now,
                frame: "map".into(),
                pose: self.map_from_base(),
                source: match &report {
                    None => PoseSource::Odometry,
                    Some(r) if r.map_matched => PoseSource::Map,
                    Some(r) if r.trusted => PoseSource::LidarOdometry,
                    Some(_) => PoseSource::OdometryFallback,
                },
                matches: report.as_ref().map_or(0, |r| r.matches as u32),
                degenerate: report.as_ref().map_or(0, |r| r.degenerate as u32),
                map_fit: report.as_ref().and_then(|r| r.map_fit),
                lost: self.lost,
                slam: self.slam_mode(),
            }
        });
        Located {
            pose: self.map_from_base(),
            estimate,
            localised: !self.lost,
            relocated: std::mem::take(&mut self.jumped),
            built: self.adoption_due(now),
            loop_work,
        }
    }

    fn slam_mode(&self) -> SlamMode {
        if self.next_adoption.is_some() {
            SlamMode::Mapping
        } else if self.on_map {
            SlamMode::Localisation
        } else {
            SlamMode::Odometry
        }
    }

    /// While mapping, the grid built so far once `adopt_grid_s` has passed since the last.
    fn adoption_due(&mut self, now: f64) -> Option<OccupancyGrid> {
        let next = self.next_adoption.as_mut().filter(|next| now >= **next)?;
        let grid = self.lio.as_ref()?.occupancy()?.to_grid(now)?;
        *next = now + self.cfg.adopt_grid_s;
        Some(grid)
    }

    /// Localises in `grid` (the chair's map): with the LiDAR odometry on, each revolution's
    /// returns in `band` (m above the floor) are checked against it, and matched against it
    /// when map matching is switched on.
    pub fn localise_in(&mut self, grid: &OccupancyGrid, band: [f64; 2]) {
        let cfg = self.cfg;
        self.on_map = true;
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
        let end_s = report.end_s;
        self.last_scan = Some(report);
        self.search_anywhere(now, end_s, events);
        self.last_scan.as_ref()
    }

    /// While lost: a search of the whole map, started from a revolution and advanced by
    /// its budget each revolution after; when it is done, its place taken where it fits the
    /// map well and no other place fits nearly as well, else the places it found followed
    /// as the chair moves until one leads, else a new search from a newer revolution.
    fn search_anywhere(&mut self, now: f64, end_s: f64, events: &mut Vec<Event>) {
        let cfg = self.cfg.check;
        if !self.lost || !cfg.anywhere.enabled {
            self.anywhere = None;
            self.said_cannot = false;
            return;
        }
        let (Some(lio), Some(scan)) = (self.lio.as_ref(), self.last_scan.as_ref()) else {
            return;
        };
        let Some(odom) = self.odom_history.at(end_s) else {
            return;
        };
        let here = Revolution {
            t: now,
            odom,
            lio: scan.map_from_base,
        };
        let state = match self.anywhere.take() {
            None => {
                let Some(search) = lio.search_anywhere() else {
                    return;
                };
                if std::mem::take(&mut self.announce) {
                    events.push(EventKind::LocalisationLost.at(
                        now,
                        "the chair's position on its map is not known: searching the whole map",
                    ));
                }
                Anywhere::Searching {
                    search: Box::new(search),
                    band: lio.band().to_vec(),
                    at: here,
                }
            }
            Some(state) => state,
        };
        let found = match state {
            Anywhere::Searching {
                mut search,
                band,
                at,
            } => {
                if !lio.advance(&mut search, &band) {
                    self.anywhere = Some(Anywhere::Searching { search, band, at });
                    return;
                }
                match search.decision() {
                    Some(d) if d.fit >= cfg.accept_fit && d.unique() => Some((
                        d.pose,
                        at.odom,
                        at.t,
                        d.fit,
                        format!(
                            "nowhere else alike ({} headings searched",
                            search.progress().1
                        ),
                    )),
                    Some(d) if d.fit >= cfg.accept_fit => {
                        let places = Hypotheses::new(&d, cfg.anywhere);
                        self.anywhere = Some(Anywhere::Following { places, at });
                        return;
                    }
                    other => {
                        let why = match other {
                            Some(d) => format!(
                                "nowhere on the map fits the scans (at best {:.0} %, at ({:.2}, {:.2}))",
                                100.0 * d.fit,
                                d.pose.x,
                                d.pose.y
                            ),
                            None => "nowhere on the map fits the scans".to_string(),
                        };
                        self.cannot(now, &why, events);
                        return;
                    }
                }
            }
            Anywhere::Following { mut places, at } => {
                let motion = relative(at.lio, here.lio);
                let seen = lio.spread_band();
                match places.observe(motion, |p| lio.fit_of(&seen, p), cfg.accept_fit) {
                    Verdict::Found(leader) => {
                        let n = places.len();
                        // Carried by the odometry since the search: made exact again.
                        let (pose, fit) = lio
                            .refine(lio.band(), leader)
                            .map_or((leader, lio.fit_of(&seen, leader).unwrap_or(0.0)), |r| {
                                (r.0, r.1)
                            });
                        Some((pose, here.odom, at.t, fit, format!("the best of {n} places alike once the chair moved ({:.1} m, {:.0}°", motion.x.hypot(motion.y), motion.theta.to_degrees().abs())))
                    }
                    Verdict::Following(_) => {
                        self.anywhere = Some(Anywhere::Following { places, at });
                        None
                    }
                    Verdict::GaveUp { best, second } => {
                        let why = format!(
                            "({:.2}, {:.2}) and ({:.2}, {:.2}) look alike: drive or turn so that the scans see more",
                            best.x, best.y, second.x, second.y
                        );
                        self.cannot(now, &why, events);
                        None
                    }
                }
            }
        };
        let Some((pose, odom, started_s, fit, how)) = found else {
            return;
        };
        self.relocate(pose, odom);
        events.push(EventKind::Relocalised.at(
            now,
            format!(
                "found on the map at ({:.2}, {:.2}) facing {:.0}°: the scans fit {:.0} % there, {how}, in {:.1} s)",
                pose.x,
                pose.y,
                pose.theta.to_degrees(),
                100.0 * fit,
                now - started_s
            ),
        ));
    }

    /// The whole map's search could not tell where the chair is: said once until it is
    /// found; the next revolution starts a new search.
    fn cannot(&mut self, now: f64, why: &str, events: &mut Vec<Event>) {
        self.anywhere = None;
        if !self.said_cannot {
            events.push(EventKind::LocalisationLost.at(
                now,
                format!("the whole map searched: {why}; set the chair's position on the map"),
            ));
        }
        self.said_cannot = true;
    }

    /// Places the odometry so that the chair is at `map_from_base` where the odometry said
    /// `odom_from_base`, and starts the localisation again from there (found: whatever the
    /// whole map's search was doing or had said is done with).
    fn relocate(&mut self, map_from_base: Pose2, odom_from_base: Pose2) {
        let p = compose(map_from_base, inverse(odom_from_base));
        let placed = Pose2::new(p.x, p.y, wrap_angle(p.theta));
        self.history
            .correct(compose(placed, inverse(self.map_from_odom)));
        self.map_from_odom = placed;
        if let Some(lio) = self.lio.as_mut() {
            lio.restart();
        }
        self.doubtful = 0;
        self.lost = false;
        self.unknown = false;
        self.jumped = true;
        self.anywhere = None;
        self.said_cannot = false;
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
        if self.unknown {
            // Nothing is known to check or search around.
            return;
        }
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
        self.relocate(pose, self.odometry.pose());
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

    /// The keyframes and their pose graph, while mapping.
    pub fn keyframes(&self) -> Option<&crate::slam::keyframes::KeyframeMap> {
        self.lio.as_ref()?.keyframes()
    }

    /// The occupancy grid built from the scans so far, when one is built.
    pub fn built_grid(&self, stamp: f64) -> Option<OccupancyGrid> {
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
