//! The LiDAR-inertial odometry: one registration per revolution, predicted by the wheels
//! and the gyro, against a local map it keeps.
//!
//! The chair drives on a floor, so each registered pose is kept planar (x, y, yaw); the
//! map is built from the registered scans. Where a scan cannot be trusted (too few
//! matches), the prediction stands and the map is not fed.

use std::sync::Arc;

use conav_protocol::{OccupancyGrid, PointCloud, Pose2};
use nalgebra::{Isometry3, Point3, Vector3};

use super::anywhere::{spread, PlaceIndex, Search};
use super::config::LioConfig;
use super::keyframes::{integrate, KeyframeConfig, KeyframeMap, LoopClosure, LoopJob, LoopSolved};
use super::map_check::{fit, refine, search, CheckConfig};
use super::map_match::{match_scan, DistanceField, MatchConfig};
use super::occupancy::{OccupancyConfig, OccupancyMap};
use super::preprocess::{lift, preprocess};
use super::registration::register;
use super::threshold::AdaptiveThreshold;
use super::voxel_map::VoxelMap;
use crate::geometry::{compose, relative};

/// What one revolution did.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanReport {
    /// The revolution's end (robot clock, s).
    pub end_s: f64,
    /// `map_from_base` then.
    pub map_from_base: Pose2,
    /// Points registered, and how many found a plane.
    pub points: usize,
    pub matches: usize,
    pub iterations: usize,
    /// The revolution was matched against the given map (localisation), not only the local
    /// map (odometry).
    pub map_matched: bool,
    /// Directions the scan saw poorly, left mostly to the wheels (a bare corridor's axis),
    /// and the information of the weakest (in aligned points).
    pub degenerate: usize,
    pub weakest: f64,
    /// False when the scan matched too little and the prediction stood.
    pub trusted: bool,
    /// On a given map: the share of the band's returns on the map's walls at the pose.
    pub map_fit: Option<f64>,
    /// While mapping: the loop this revolution closed (found at its keyframe, or adopted
    /// from a job solved off the cycle).
    pub loop_closure: Option<LoopClosure>,
    /// A loop found at this revolution's keyframe, to be solved off the cycle.
    pub loop_work: Option<Handed<ClosureWork>>,
    /// The correspondence threshold used (m).
    pub threshold_m: f64,
}

#[derive(Debug, Clone)]
pub struct LidarOdometry {
    cfg: LioConfig,
    /// The map to localise in, when the chair has one, how to match against it (None: it
    /// is only checked against), and the heights its walls hold.
    field: Option<(DistanceField, Option<MatchConfig>, [f64; 2])>,
    check: CheckConfig,
    /// The given map's index for a search over all of it, when that search is on.
    index: Option<PlaceIndex>,
    /// The last revolution's returns in that band (`base_link`), for a pose search.
    last_band: Vec<[f64; 2]>,
    /// The 2D occupancy grid built from the keyframes, and the keyframes' pose graph,
    /// when mapping.
    occupancy: Option<(OccupancyMap, KeyframeMap)>,
    map: VoxelMap,
    threshold: AdaptiveThreshold,
    /// The last revolution's end: its time, `map_from_base`, `odom_from_base`.
    last: Option<(f64, Pose2, Pose2)>,
    /// Off the cycle: the closure out, and its result once handed in (adopted at the next
    /// revolution).
    work: Option<Handed<ClosureWork>>,
    done: Option<Handed<ClosureDone>>,
}

/// A value handed between the cycle and the main loop by reference (its equality: the
/// same value), for what a recording does not hold.
#[derive(Debug)]
pub struct Handed<T>(pub Arc<T>);

impl<T> Clone for Handed<T> {
    fn clone(&self) -> Self {
        Self(Arc::clone(&self.0))
    }
}

impl<T> PartialEq for Handed<T> {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// A loop closure's costly part, for a worker: the job, the chair's box, the grid's
/// settings.
#[derive(Debug, Clone)]
pub struct ClosureWork {
    pub job: LoopJob,
    body: [f64; 4],
    grid: OccupancyConfig,
}

/// What a worker made of a [`ClosureWork`]: the graph optimised and the grid projected
/// again (the same whoever made it).
#[derive(Debug, Clone)]
pub struct ClosureDone {
    pub solved: LoopSolved,
    occupancy: OccupancyMap,
}

impl ClosureWork {
    pub fn id(&self) -> u64 {
        self.job.id
    }

    pub fn solve(&self) -> ClosureDone {
        let mut occupancy = OccupancyMap::new(self.grid);
        let solved = self.job.solve(&mut occupancy, self.body);
        ClosureDone { solved, occupancy }
    }
}

/// The planar part of a rigid transform.
fn planar(t: &Isometry3<f64>) -> Pose2 {
    let (_, _, yaw) = t.rotation.euler_angles();
    Pose2::new(t.translation.vector.x, t.translation.vector.y, yaw)
}

impl LidarOdometry {
    pub fn new(cfg: LioConfig, mapping: Option<(OccupancyConfig, KeyframeConfig)>) -> Self {
        Self {
            cfg,
            field: None,
            check: CheckConfig::default(),
            index: None,
            last_band: Vec::new(),
            occupancy: mapping.map(|(o, k)| {
                let grid = OccupancyMap::new(o);
                let band = grid.band();
                (grid, KeyframeMap::new(k, band))
            }),
            map: VoxelMap::of(&cfg),
            threshold: AdaptiveThreshold::new(
                cfg.initial_threshold_m,
                cfg.min_motion_m,
                cfg.max_range_m,
            ),
            last: None,
            work: None,
            done: None,
        }
    }

    /// The closure out, when one is: `done` is its result (None: solve it now, as a replay
    /// does), adopted at the next revolution. False when it is not the one out.
    pub fn hand_in(&mut self, id: u64, done: Option<Handed<ClosureDone>>) -> bool {
        let Some(work) = self.work.as_ref().filter(|w| w.0.id() == id) else {
            return false;
        };
        let done = done
            .filter(|d| d.0.solved.id == id)
            .unwrap_or_else(|| Handed(Arc::new(work.0.solve())));
        self.done = Some(done);
        true
    }

    /// Takes the closure handed in: the graph, the grid (with the keyframes since), the
    /// last pose and the local map move with it. The correction, where it held.
    fn adopt(&mut self, self_body: [f64; 4]) -> Option<LoopClosure> {
        let done = self.done.take()?;
        let work = self.work.take()?;
        let (occupancy, keyframes) = self.occupancy.as_mut()?;
        let closed = keyframes.adopt(&work.0.job, &done.0.solved)?;
        // The grid the worker made, moved in where nothing else holds it (a big map).
        *occupancy = Arc::try_unwrap(done.0).map_or_else(|d| d.occupancy.clone(), |d| d.occupancy);
        keyframes.project_after(work.0.job.to, occupancy, self_body);
        let c = closed.correction;
        if let Some((t, pose, odom)) = self.last {
            self.last = Some((t, compose(c, pose), odom));
            self.map = self.map.moved(&lift(c));
        }
        Some(closed)
    }

    /// The prediction's information (1/σ²) for a step of `moved_m` and `turned_rad`.
    fn prior(&self, moved_m: f64, turned_rad: f64) -> nalgebra::Vector6<f64> {
        let c = &self.cfg;
        let sigma_t = c.odom_sigma_m + c.odom_sigma_per_motion * moved_m;
        let sigma_yaw = c.odom_sigma_rad + c.odom_sigma_per_motion * turned_rad;
        let (floor, t, yaw) = (c.floor_sigma.powi(-2), sigma_t.powi(-2), sigma_yaw.powi(-2));
        nalgebra::Vector6::new(floor, floor, yaw, t, t, floor)
    }

    /// Localises in `grid` from now on: each revolution is checked against it, and matched
    /// against it too when `matching` is given. `band`: the heights (m above the floor)
    /// whose returns the grid holds.
    pub fn localise_in(
        &mut self,
        grid: &OccupancyGrid,
        matching: Option<MatchConfig>,
        check: CheckConfig,
        band: [f64; 2],
    ) {
        let anywhere = &check.anywhere;
        let mut reach = matching.map_or(0.0, |m| m.reach_m).max(check.tolerance_m);
        if anywhere.enabled {
            reach = reach.max(anywhere.coarse_tolerance_m);
        }
        let field = DistanceField::new(grid, reach);
        self.index = anywhere
            .enabled
            .then(|| PlaceIndex::new(grid, &field, anywhere.coarse_tolerance_m, anywhere));
        self.field = Some((field, matching, band));
        self.check = check;
    }

    /// Where the last revolution fits the given map best, near `around`, and how well.
    pub fn search(&self, around: Pose2) -> Option<(Pose2, f64)> {
        let (field, _, _) = self.field.as_ref()?;
        search(field, &self.last_band, around, &self.check)
    }

    /// The last revolution's returns in the map's band (`base_link`).
    pub fn band(&self) -> &[[f64; 2]] {
        &self.last_band
    }

    /// A search of the whole given map for where the last revolution was seen from; None
    /// without a map, with the search off, or with too few returns.
    pub fn search_anywhere(&self) -> Option<Search> {
        self.index.as_ref()?;
        let c = &self.check;
        Search::new(&self.last_band, c.tolerance_m, c.min_points, c.anywhere)
    }

    /// Advances `search` by its budget; true when it is done (or cannot go on: no map).
    /// `band`: the returns it searches for, to refine its places with.
    pub fn advance(&self, search: &mut Search, band: &[[f64; 2]]) -> bool {
        let (Some(index), Some((field, _, _))) = (self.index.as_ref(), self.field.as_ref()) else {
            return true;
        };
        search.advance(index, |p| refine(field, band, p, &self.check))
    }

    /// The last revolution's band, one return of each square of `anywhere.thin_m`, as the
    /// whole map's search weighs them.
    pub fn spread_band(&self) -> Vec<[f64; 2]> {
        spread(&self.last_band, self.check.anywhere.thin_m)
    }

    /// The share of `points` (`base_link`) on the given map's walls at `pose`.
    pub fn fit_of(&self, points: &[[f64; 2]], pose: Pose2) -> Option<f64> {
        let (field, _, _) = self.field.as_ref()?;
        fit(field, points, pose, &self.check)
    }

    /// Where `band` fits the given map best within 15 cm and 3° of `around`: the pose, its
    /// fit and its score.
    pub fn refine(&self, band: &[[f64; 2]], around: Pose2) -> Option<(Pose2, f64, f64)> {
        let (field, _, _) = self.field.as_ref()?;
        refine(field, band, around, &self.check)
    }

    /// Forgets the local map and the motion so far: the next revolution starts afresh from
    /// the placement it is given (after the pose was searched for or set).
    pub fn restart(&mut self) {
        let cfg = self.cfg;
        self.map = VoxelMap::of(&cfg);
        self.threshold =
            AdaptiveThreshold::new(cfg.initial_threshold_m, cfg.min_motion_m, cfg.max_range_m);
        self.last = None;
    }

    /// The occupancy grid built so far, when one is being built.
    pub fn occupancy(&self) -> Option<&OccupancyMap> {
        self.occupancy.as_ref().map(|(o, _)| o)
    }

    /// The keyframes and their pose graph, when mapping.
    pub fn keyframes(&self) -> Option<&KeyframeMap> {
        self.occupancy.as_ref().map(|(_, k)| k)
    }

    /// Voxels in the local map.
    pub fn map_voxels(&self) -> usize {
        self.map.len()
    }

    /// Registers one revolution. `odom_at(t)`: `odom_from_base` at time `t`;
    /// `map_from_odom`: the current placement of the odometry, for the first prediction.
    pub fn process(
        &mut self,
        cloud: &PointCloud,
        odom_at: impl Fn(f64) -> Option<Pose2>,
        self_body: [f64; 4],
        map_from_odom: Pose2,
    ) -> Option<ScanReport> {
        let grid_m = self
            .occupancy
            .as_ref()
            .map(|(o, _)| o.resolution_m())
            .or_else(|| self.field.as_ref().map(|(f, _, _)| f.resolution_m()));
        let scan = preprocess(cloud, &odom_at, self_body, &self.cfg, grid_m);
        let odom_end = odom_at(scan.end_s)?;
        let adopted = self.adopt(self_body);
        let predicted = match self.last {
            Some((_, map_pose, odom_pose)) => compose(map_pose, relative(odom_pose, odom_end)),
            None => compose(map_from_odom, odom_end),
        };
        let moved_m = self
            .last
            .map_or(0.0, |(_, _, o)| (odom_end.x - o.x).hypot(odom_end.y - o.y));
        let turned_rad = self.last.map_or(0.0, |(_, _, o)| {
            crate::geometry::wrap_angle(odom_end.theta - o.theta).abs()
        });
        let threshold_m = self
            .threshold
            .threshold_m()
            .max(3.0 * self.cfg.scan_voxel_m);
        let mut report = ScanReport {
            end_s: scan.end_s,
            map_from_base: predicted,
            points: scan.points.len(),
            matches: 0,
            iterations: 0,
            map_matched: false,
            degenerate: 0,
            weakest: 0.0,
            trusted: true,
            map_fit: None,
            loop_closure: adopted,
            loop_work: None,
            threshold_m,
        };
        if !self.map.is_empty() {
            let prior = self.prior(moved_m, turned_rad);
            let reg = register(
                &self.map,
                &scan.points,
                lift(predicted),
                &prior,
                threshold_m,
                &self.cfg,
            );
            report.matches = reg.matches;
            report.iterations = reg.iterations;
            report.degenerate = reg.degenerate.len();
            report.weakest = reg.weakest;
            report.trusted = reg.trusted;
            if reg.trusted {
                report.map_from_base = planar(&reg.pose);
                let correction = lift(predicted).inverse() * lift(report.map_from_base);
                self.threshold.update(&correction, moved_m);
            }
        }
        if let Some((field, matching, band)) = &self.field {
            self.last_band = scan
                .plan_points
                .iter()
                .filter(|p| (band[0]..=band[1]).contains(&p.z))
                .map(|p| [p.x, p.y])
                .collect();
            let matched = matching
                .as_ref()
                .and_then(|cfg| match_scan(field, &self.last_band, report.map_from_base, cfg));
            if let Some(m) = matched {
                report.map_from_base = m.map_from_base;
                report.map_matched = true;
            }
            report.map_fit = fit(field, &self.last_band, report.map_from_base, &self.check);
        }
        if report.trusted {
            let pose = lift(report.map_from_base);
            let in_map: Vec<Vector3<f64>> = scan
                .map_points
                .iter()
                .map(|p| (pose * Point3::from(*p)).coords)
                .collect();
            self.map.add(&in_map);
            self.map
                .remove_far(&pose.translation.vector, self.cfg.map_radius_m);
            if let Some((occupancy, keyframes)) = &mut self.occupancy {
                let m = &cloud.base_from_lidar;
                let sensor = Vector3::new(f64::from(m.x), f64::from(m.y), f64::from(m.z));
                let job = if keyframes.wants(report.map_from_base) {
                    keyframes.add(report.map_from_base, &scan.plan_points, sensor)
                } else {
                    None
                };
                let off_cycle = keyframes.config().off_cycle;
                // In the cycle: the graph optimised and the grid projected again now.
                let closed = job.as_ref().filter(|_| !off_cycle).and_then(|job| {
                    let solved = job.solve(occupancy, self_body);
                    keyframes.adopt(job, &solved)
                });
                if let Some(job) = job.filter(|_| off_cycle) {
                    let work = Handed(Arc::new(ClosureWork {
                        job,
                        body: self_body,
                        grid: occupancy.config(),
                    }));
                    report.loop_work = Some(work.clone());
                    self.work = Some(work);
                }
                match closed {
                    Some(c) => {
                        // The graph moved: the grid was projected again from every
                        // keyframe, and the estimate and the whole local map move with the
                        // newest keyframe (the map keeps what it held: started again from
                        // one revolution, the odometry after a closure would drift as it
                        // does at the start).
                        report.map_from_base = compose(c.correction, report.map_from_base);
                        report.loop_closure = Some(c);
                        self.map = self.map.moved(&lift(c.correction));
                    }
                    // Every revolution joins the grid; a projection again (after a loop
                    // closure) has the keyframes' alone, which cover the same ground.
                    None => {
                        integrate(
                            occupancy,
                            report.map_from_base,
                            scan.plan_points.iter().map(|p| [p.x, p.y, p.z]),
                            [sensor.x, sensor.y, sensor.z],
                        );
                        occupancy.clear_body(report.map_from_base, self_body);
                    }
                }
            }
        }
        self.last = Some((scan.end_s, report.map_from_base, odom_end));
        Some(report)
    }
}
