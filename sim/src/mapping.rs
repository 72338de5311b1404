//! A mapping drive: an operator drives the chair through the scenario's destinations by
//! joystick while the robot, in mapping mode, builds its occupancy grid from its own scans.
//!
//! The operator ([`crate::operator`]) steers by sight, that is on the scenario's geometry;
//! the robot gets only the joystick (manual mode) and its sensors, and what the drive
//! produces is only what those sensors built, placed by the robot's own pose estimate. The
//! scenario's named destinations go with the map as the operator's marks.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use conav_mapstore::{StoredEdge, StoredKeyframe, StoredMap};
use conav_protocol::{ChairId, Command, JoyCommand, Mode, OccupancyGrid, Place, Pose2};
use conav_robot::geometry::{compose, relative};
use conav_robot::slam::keyframes::KeyframeMap;
use conav_robot::{MapData, NodeConfig};

use crate::harness::{Harness, MapSource};
use crate::operator::{Operator, OperatorConfig};
use crate::scenario::Scenario;
use crate::sim::SimConfig;

/// How a mapping drive is going.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub time_s: f64,
    pub distance_m: f64,
    /// The destination being driven to (index in the route), and how many.
    pub leg: usize,
    pub legs: usize,
}

/// What a mapping drive built.
#[derive(Debug, Clone)]
pub struct BuiltMap {
    pub grid: OccupancyGrid,
    pub destinations: Vec<Place>,
    pub distance_m: f64,
    pub time_s: f64,
    /// Destinations of the route reached …
    pub reached: usize,
    /// … and those given up, each with why and where the chair was left (one line each).
    pub missed: Vec<String>,
    pub collisions: usize,
    /// The keyframes at their optimised poses, and the pose graph, as a map file keeps them.
    pub keyframes: Vec<StoredKeyframe>,
    pub edges: Vec<StoredEdge>,
    pub loop_closures: usize,
    /// How far the robot's pose estimate was from the truth at the end (m), as scored by
    /// the simulator.
    pub end_error_m: f64,
    /// The robot's pose estimate at the end, and the truth there.
    pub end_estimate: Pose2,
    pub end_truth: Pose2,
}

impl BuiltMap {
    /// How far from the truth the end would be on the odometry alone (m): the keyframes'
    /// sequential edges (what the LiDAR odometry measured from one to the next) chained
    /// from the first keyframe, with no loop closure, and the last stretch after the
    /// newest keyframe as the estimate moved over it. None without keyframes.
    pub fn odometry_end_error_m(&self) -> Option<f64> {
        let (first, last) = (self.keyframes.first()?, self.keyframes.last()?);
        let chained = self
            .edges
            .iter()
            .filter(|e| !e.is_loop)
            .fold(first.pose, |p, e| compose(p, e.measured));
        let end = compose(chained, relative(last.pose, self.end_estimate));
        Some((end.x - self.end_truth.x).hypot(end.y - self.end_truth.y))
    }

    pub fn map_data(&self) -> MapData {
        MapData {
            grid: self.grid.clone(),
            destinations: self.destinations.clone(),
        }
    }

    /// The map file's contents, with `source` for people.
    pub fn stored(&self, source: String) -> StoredMap {
        StoredMap {
            grid: self.grid.clone(),
            destinations: self.destinations.clone(),
            source,
            keyframes: self.keyframes.clone(),
            edges: self.edges.clone(),
            missing: self.missed.clone(),
        }
    }
}

/// The robot's keyframes and pose graph as a map file keeps them.
pub fn stored_graph(map: &KeyframeMap) -> (Vec<StoredKeyframe>, Vec<StoredEdge>) {
    let g = map.graph();
    let keyframes = map
        .frames()
        .iter()
        .zip(&g.nodes)
        .map(|(f, pose)| StoredKeyframe {
            pose: *pose,
            travelled_m: f.travelled_m,
            sensor: f.sensor,
            cloud: f.cloud.clone(),
        })
        .collect();
    let edges = g
        .edges
        .iter()
        .map(|e| StoredEdge {
            from: e.from,
            to: e.to,
            measured: e.measured,
            info: e.info,
            is_loop: e.is_loop,
        })
        .collect();
    (keyframes, edges)
}

/// The seed of the survey drive [`surveyed`] makes.
pub const SURVEY_SEED: u64 = 0x5eed;

/// Raised whenever the survey drive or the robot's mapping changes what a survey builds, so
/// that maps kept from before are surveyed again.
pub const SURVEY_REVISION: u32 = 6;

/// The operator's joystick period (s): 20 Hz, as the UI streams it.
const STICK_PERIOD_S: f64 = 0.05;

/// A leg on which the chair moved less than `STALL_M` (m) in `STALL_S` (s) of pushing is
/// given up: the way the operator planned is held shut (by the robot's guard, or a gap
/// the footprint does not pass).
const STALL_M: f64 = 0.3;
const STALL_S: f64 = 30.0;

/// Where the chair is, and how far from `to`, for a line about a leg.
fn left_at(p: Pose2, to: Pose2) -> String {
    format!(
        "the chair stopped at ({:.2}, {:.2}), {:.1} m from it",
        p.x,
        p.y,
        (to.x - p.x).hypot(to.y - p.y)
    )
}

/// Drives `route` (destination names; the scenario's, but `start`, in file order when
/// empty), at most `limit_s` of simulated time per leg, and returns the grid built. None
/// when the robot registered no scan at all.
pub fn build_map(
    scenario: &Scenario,
    seed: u64,
    route: &[String],
    limit_s: f64,
    progress: impl FnMut(Progress),
) -> Option<BuiltMap> {
    build_map_with(
        scenario,
        seed,
        route,
        limit_s,
        NodeConfig::default(),
        progress,
    )
}

/// The same with the robot's settings given (e.g. loop closure off, to compare).
pub fn build_map_with(
    scenario: &Scenario,
    seed: u64,
    route: &[String],
    limit_s: f64,
    cfg: NodeConfig,
    progress: impl FnMut(Progress),
) -> Option<BuiltMap> {
    let route: Vec<Place> = if route.is_empty() {
        scenario
            .destinations
            .iter()
            .filter(|d| d.name != "start")
            .cloned()
            .collect()
    } else {
        places(scenario, route)
    };
    let chair = ChairId::new("mapper").ok()?;
    let h = Harness::build(
        scenario,
        chair,
        seed,
        SimConfig::default(),
        cfg,
        MapSource::Mapping,
    );
    map_on(h, scenario, &route, limit_s, progress).map(|(built, _)| built)
}

/// `scenario`'s destinations named in `names`, in that order (unknown names left out).
pub fn places(scenario: &Scenario, names: &[impl AsRef<str>]) -> Vec<Place> {
    (names.iter())
        .filter_map(|n| {
            (scenario.destinations.iter())
                .find(|d| d.name == n.as_ref())
                .cloned()
        })
        .collect()
}

/// The drive of [`build_map_with`] on harness `h` (a mapping node, built as the caller
/// needs it: recording, solving its closures off the cycle), through `route`; the map it
/// built and the harness as the drive left it.
pub fn map_on(
    mut h: Harness,
    scenario: &Scenario,
    route: &[Place],
    limit_s: f64,
    mut progress: impl FnMut(Progress),
) -> Option<(BuiltMap, Harness)> {
    let cfg = *h.node.config();
    let (geometry, limits) = (cfg.geometry, cfg.drive);
    let mut operator = Operator::new(scenario, geometry, limits, OperatorConfig::default());
    let (mut distance_m, mut last) = (0.0, h.truth().pose);
    let (mut reached, mut collisions) = (0, 0);
    let mut commands = vec![Command::Mode(Mode::Manual)];
    // Two seconds at rest: the gyro learns its bias.
    while h.sim.time_s() < 2.0 {
        h.step(std::mem::take(&mut commands));
    }
    let (mut next_report, mut next_stick) = (0.0, 0.0);
    let mut missed = Vec::new();
    for (leg, Place { name, pose: to }) in route.iter().enumerate() {
        let from = h.truth().pose;
        if let Err(e) = operator.head_for(from, *to) {
            missed.push(format!(
                "{name}: no way to it from ({:.2}, {:.2}): {e}",
                from.x, from.y
            ));
            continue;
        }
        let leg_end = h.sim.time_s() + limit_s;
        // Where the chair last moved `STALL_M` from, and when.
        let mut moved = (h.truth().pose, h.sim.time_s());
        let outcome = loop {
            let now = h.sim.time_s();
            if now >= leg_end {
                break Some(format!(
                    "{name}: not reached in {limit_s:.0} s; {}",
                    left_at(h.truth().pose, *to)
                ));
            }
            let stick = operator.stick(h.truth().pose);
            if now >= next_stick - 1e-9 {
                next_stick = now + STICK_PERIOD_S;
                let s = stick.unwrap_or_default();
                commands.push(Command::Joy(JoyCommand {
                    source: Some("operator".into()),
                    ..s.into()
                }));
            }
            let out = h.step(std::mem::take(&mut commands));
            collisions += out
                .events
                .iter()
                .filter(|e| e.kind == conav_protocol::EventKind::Collision)
                .count();
            let p = h.truth().pose;
            distance_m += (p.x - last.x).hypot(p.y - last.y);
            last = p;
            if (p.x - moved.0.x).hypot(p.y - moved.0.y) >= STALL_M {
                moved = (p, h.sim.time_s());
            } else if h.sim.time_s() - moved.1 >= STALL_S {
                break Some(format!(
                    "{name}: stalled for {STALL_S:.0} s; {}",
                    left_at(p, *to)
                ));
            }
            if h.sim.time_s() >= next_report {
                next_report += 5.0;
                progress(Progress {
                    time_s: h.sim.time_s(),
                    distance_m,
                    leg,
                    legs: route.len(),
                });
            }
            if stick.is_none() {
                break None;
            }
        };
        match outcome {
            None => reached += 1,
            Some(why) => missed.push(why),
        }
    }
    // Let go, and come to rest before the map is taken.
    let rest_end = h.sim.time_s() + 1.0;
    while h.sim.time_s() < rest_end {
        h.step(Vec::new());
    }
    let grid = h.node.localiser().built_grid(h.sim.time_s())?;
    let (est, truth) = (h.node.pose(), h.truth().pose);
    let graph = h.node.localiser().keyframes();
    let loop_closures = graph.map_or(0, KeyframeMap::loops);
    let (keyframes, edges) = graph.map(stored_graph).unwrap_or_default();
    let built = BuiltMap {
        grid,
        destinations: scenario.destinations.clone(),
        distance_m,
        time_s: h.sim.time_s(),
        reached,
        missed,
        collisions,
        keyframes,
        edges,
        loop_closures,
        end_error_m: (est.x - truth.x).hypot(est.y - truth.y),
        end_estimate: est,
        end_truth: truth,
    };
    Some((built, h))
}

/// A harness on the map a survey drive of `scenario` built ([`surveyed`]: driven once per
/// machine, then read from the cache), with default settings.
pub fn on_survey(scenario: &Scenario, chair: ChairId, seed: u64) -> Harness {
    on_survey_with(
        scenario,
        chair,
        seed,
        SimConfig::default(),
        NodeConfig::default(),
    )
}

/// The same with settings; the chair's start is its initial pose, as an operator would
/// set it.
pub fn on_survey_with(
    scenario: &Scenario,
    chair: ChairId,
    seed: u64,
    sim: SimConfig,
    node: NodeConfig,
) -> Harness {
    Harness::with_map(scenario, chair, seed, sim, node, surveyed(scenario))
}

/// The map a survey drive of `scenario` builds (every destination, [`SURVEY_SEED`]): what
/// a node starts with when it is given no map. Kept in memory for the process and on disk
/// in [`cache_dir`] (keyed by the scenario's content), so it is driven once per machine.
pub fn surveyed(scenario: &Scenario) -> MapData {
    surveyed_with(scenario, |_| {}).map
}

/// A survey's map, and where it is kept.
#[derive(Debug, Clone)]
pub struct Survey {
    pub map: MapData,
    pub path: PathBuf,
    /// Surveyed now, not read from the cache.
    pub fresh: bool,
    /// The destinations the survey drive did not reach, a line each (empty when it reached
    /// them all): the map lacks what lies beyond where it stopped.
    pub missing: Vec<String>,
}

/// The same, reporting a survey drive's progress when one is needed. A cache that cannot
/// be read or written is surveyed again or skipped, with a warning.
pub fn surveyed_with(scenario: &Scenario, progress: impl FnMut(Progress)) -> Survey {
    /// A map and what it lacks, by scenario key.
    type Kept = HashMap<u64, (MapData, Vec<String>)>;
    static MAPS: OnceLock<Mutex<Kept>> = OnceLock::new();
    // The building as it was when surveyed: what was moved in since is not on the map.
    let scenario = &scenario.as_surveyed();
    let key = scenario_key(scenario);
    let path = survey_path(scenario, key);
    // Held through a survey, so that parallel tests survey a scenario once.
    let mut maps = MAPS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some((map, missing)) = maps.get(&key) {
        return Survey {
            map: map.clone(),
            path,
            fresh: false,
            missing: missing.clone(),
        };
    }
    let cached = path.exists().then(|| conav_mapstore::load(&path));
    let (map, missing, fresh) = match cached {
        Some(Ok(stored)) => (
            MapData {
                grid: stored.grid,
                destinations: stored.destinations,
            },
            stored.missing,
            false,
        ),
        other => {
            if let Some(Err(e)) = other {
                tracing::warn!("{e}: surveying {} again", scenario.name);
            }
            let (map, missing) = survey(scenario, &path, progress);
            (map, missing, true)
        }
    };
    maps.insert(key, (map.clone(), missing.clone()));
    Survey {
        map,
        path,
        fresh,
        missing,
    }
}

fn survey(
    scenario: &Scenario,
    path: &Path,
    progress: impl FnMut(Progress),
) -> (MapData, Vec<String>) {
    let Some(built) = build_map(scenario, SURVEY_SEED, &[], 300.0, progress) else {
        tracing::warn!("the survey of {} registered no scan", scenario.name);
        // Nothing known: goals cannot be planned, manual driving works.
        let map = MapData {
            grid: unknown_grid(scenario.start),
            destinations: scenario.destinations.clone(),
        };
        return (map, vec!["everything: the robot registered no scan".into()]);
    };
    let stored = built.stored(format!(
        "survey of {} ({}), seed {SURVEY_SEED}",
        scenario.name, scenario.source
    ));
    let saved = path
        .parent()
        .map_or(Ok(()), std::fs::create_dir_all)
        .map_err(|e| e.to_string())
        .and_then(|()| conav_mapstore::save(path, &stored).map_err(|e| e.to_string()));
    if let Err(e) = saved {
        tracing::warn!("cannot keep the surveyed map at {}: {e}", path.display());
    }
    (built.map_data(), built.missed)
}

/// Where surveyed maps are kept: `$CONAV_CACHE_DIR`, else `$XDG_CACHE_HOME/conav`, else
/// `~/.cache/conav`, else the system's temporary folder.
pub fn cache_dir() -> PathBuf {
    let env = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    env("CONAV_CACHE_DIR")
        .or_else(|| env("XDG_CACHE_HOME").map(|d| d.join("conav")))
        .or_else(|| env("HOME").map(|d| d.join(".cache").join("conav")))
        .unwrap_or_else(|| std::env::temp_dir().join("conav-cache"))
}

/// The file a survey of `scenario` is kept in: its name, content key and this version.
fn survey_path(scenario: &Scenario, key: u64) -> PathBuf {
    let safe: String = scenario
        .name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    cache_dir().join("maps").join(format!(
        "{safe}-{key:016x}-v{}.db",
        env!("CARGO_PKG_VERSION")
    ))
}

/// A fingerprint of the scenario's geometry and destinations: maps built of it are kept
/// under it.
pub fn scenario_key(scenario: &Scenario) -> u64 {
    conav_robot::fingerprint::fingerprint(&format!(
        "{SURVEY_REVISION}{:?}{:?}{:?}",
        scenario.world, scenario.destinations, scenario.start
    ))
}

/// A 10 m square of unknown cells around `at`, at the cell size the robot's own maps have.
fn unknown_grid(at: Pose2) -> OccupancyGrid {
    let cell_m = NodeConfig::default().localise.occupancy.resolution_m;
    let n = (10.0 / cell_m).round() as u32;
    let mut grid = OccupancyGrid::new(
        cell_m as f32,
        n,
        n,
        [at.x as f32 - 5.0, at.y as f32 - 5.0, 0.0],
    );
    grid.cells.fill(conav_protocol::grid::UNKNOWN);
    grid
}
