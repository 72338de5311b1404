//! The mapping side (the RTAB-Map role): keyframes with their scans in a pose graph, loop
//! closures found near where the graph says the chair has been before, verified by matching
//! the scan against the map those keyframes make, and the 2D grid projected again from the
//! keyframes whenever the graph is optimised.
//!
//! A keyframe is taken every 0.5 m or 10° of registered motion. When a new keyframe lies
//! close to one from well back along the path (closer than the drift since could explain),
//! its scan's returns in the chair's height band are searched for on a small grid of that
//! older keyframe and its neighbours; a pose where most of them fit becomes a loop edge, the
//! graph is optimised (a loop edge that disagrees with the rest is dropped), and the map is
//! rebuilt on the corrected poses.

use std::sync::Arc;

use conav_protocol::grid::OCCUPIED;
use conav_protocol::{OccupancyGrid, Pose2};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::map_check::{search, CheckConfig};
use super::map_match::DistanceField;
use super::occupancy::OccupancyMap;
use super::pose_graph::{Edge, PoseGraph};
use crate::geometry::{compose, inverse, relative, transform_point, wrap_angle};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KeyframeConfig {
    /// Look for loop closures (off: keyframes and the grid only, for comparison).
    pub close_loops: bool,
    /// A keyframe every this much travel (m) …
    pub every_m: f64,
    /// … or this much turn (rad, 10°).
    pub every_rad: f64,
    /// Loop candidates are keyframes at least this far back along the path (m): nearer
    /// ones overlap the local map already.
    pub loop_min_travel_m: f64,
    /// A candidate lies within this of the new keyframe (m) …
    pub loop_radius_m: f64,
    /// … plus this share of the path driven since it (the drift that may have built up).
    pub loop_growth: f64,
    /// The candidate's neighbours on each side that join its submap.
    pub submap_keyframes: usize,
    /// The verifying search covers this far (m) and this turn (rad) around the graph's pose.
    pub verify_m: f64,
    pub verify_rad: f64,
    /// A loop is taken only where this share of the scan's returns fits the submap.
    pub verify_fit: f64,
    /// A return this close to the submap's walls fits it (m).
    pub verify_tolerance_m: f64,
    /// At most one loop closure every this many keyframes.
    pub loop_every: usize,
    /// The odometry edges' uncertainty: σ of position (m) and heading (rad) per keyframe
    /// step, plus this share of the step's length and turn.
    pub odom_sigma_m: f64,
    pub odom_sigma_rad: f64,
    pub odom_sigma_per_step: f64,
    /// A loop edge's σ of position (m) and heading (rad): the submap's cell size.
    pub loop_sigma_m: f64,
    pub loop_sigma_rad: f64,
    /// A loop edge still this far off after optimising (χ², 3 degrees of freedom) is
    /// dropped as a false match.
    pub loop_gate_chi2: f64,
    /// Solve a closure (optimise the graph, project the grid again) off the control cycle,
    /// on a worker the main loop runs, and adopt it at the revolution after its result is
    /// handed in; off: within the revolution that found the loop.
    #[serde(default)]
    pub off_cycle: bool,
}

impl Default for KeyframeConfig {
    fn default() -> Self {
        Self {
            close_loops: true,
            every_m: 0.5,
            every_rad: 0.175,
            loop_min_travel_m: 12.0,
            loop_radius_m: 1.0,
            loop_growth: 0.02,
            submap_keyframes: 4,
            verify_m: 0.6,
            verify_rad: 0.15,
            verify_fit: 0.8,
            verify_tolerance_m: 0.1,
            loop_every: 4,
            odom_sigma_m: 0.005,
            odom_sigma_rad: 0.002,
            odom_sigma_per_step: 0.01,
            loop_sigma_m: 0.05,
            loop_sigma_rad: 0.01,
            loop_gate_chi2: 25.0,
            off_cycle: false,
        }
    }
}

/// One keyframe: where it was taken (as first estimated; the graph holds the optimised
/// pose), how far along the path, and its scan in `base_link`.
#[derive(Debug, Clone, PartialEq)]
pub struct Keyframe {
    pub travelled_m: f64,
    /// The returns in the chair's height band (x, y), for loop verification.
    pub band: Vec<[f32; 2]>,
    /// Every return kept for the grid (x, y, z above the floor), and the sensor's position.
    pub cloud: Vec<[f32; 3]>,
    pub sensor: [f32; 3],
}

/// A loop found and verified at keyframe `to`, against the submap round keyframe `from`:
/// the pose graph with its loop edge, to be optimised and the grid projected again from
/// the keyframes at their new poses. That is the costly part of a closure (it grows with
/// the path), so it can be solved off the control cycle ([`LoopJob::solve`]) and adopted
/// later ([`KeyframeMap::adopt`]).
#[derive(Debug, Clone)]
pub struct LoopJob {
    /// Counts the jobs of one keyframe map from 1.
    pub id: u64,
    pub from: usize,
    pub to: usize,
    pub fit: f64,
    graph: PoseGraph,
    /// The keyframes 0..=`to`.
    frames: Vec<Arc<Keyframe>>,
    gate_chi2: f64,
}

/// A solved [`LoopJob`]: the optimised graph, or None where a loop edge disagreed with
/// the rest (the closure is not taken).
#[derive(Debug, Clone)]
pub struct LoopSolved {
    pub id: u64,
    pub graph: Option<PoseGraph>,
}

impl LoopJob {
    /// Optimises the graph and, where it holds, projects `occupancy` again from every
    /// keyframe at its optimised pose (`body`: the chair's box, free where it stood). A
    /// pure function of the job: the same on a worker thread as in the cycle.
    pub fn solve(&self, occupancy: &mut OccupancyMap, body: [f64; 4]) -> LoopSolved {
        let mut graph = self.graph.clone();
        let (_, dropped) = graph.optimise_consistent(10, self.gate_chi2);
        if !dropped.is_empty() {
            return LoopSolved {
                id: self.id,
                graph: None,
            };
        }
        occupancy.clear();
        for (frame, &pose) in self.frames.iter().zip(&graph.nodes) {
            project(occupancy, frame, pose, body);
        }
        LoopSolved {
            id: self.id,
            graph: Some(graph),
        }
    }
}

/// A loop closure: the keyframes it joined, how well the scan fit, and how far the newest
/// keyframe moved when the graph was optimised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopClosure {
    pub from: usize,
    pub to: usize,
    pub fit: f64,
    /// `map_new ∘ map_old⁻¹` of the newest keyframe: what moves the current estimate.
    pub correction: Pose2,
}

#[derive(Debug, Clone)]
pub struct KeyframeMap {
    cfg: KeyframeConfig,
    frames: Vec<Arc<Keyframe>>,
    graph: PoseGraph,
    travelled_m: f64,
    loops: usize,
    last_loop_at: Option<usize>,
    band: [f64; 2],
    /// The last job's id, and whether a job is out (no loop is looked for meanwhile).
    jobs: u64,
    pending: Option<u64>,
}

impl KeyframeMap {
    /// `band`: the heights (m above the floor) whose returns are walls, for verification.
    pub fn new(cfg: KeyframeConfig, band: [f64; 2]) -> Self {
        Self {
            cfg,
            frames: Vec::new(),
            graph: PoseGraph::default(),
            travelled_m: 0.0,
            loops: 0,
            last_loop_at: None,
            band,
            jobs: 0,
            pending: None,
        }
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn config(&self) -> &KeyframeConfig {
        &self.cfg
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Loop closures kept so far.
    pub fn loops(&self) -> usize {
        self.loops
    }

    pub fn graph(&self) -> &PoseGraph {
        &self.graph
    }

    pub fn frames(&self) -> &[Arc<Keyframe>] {
        &self.frames
    }

    /// True when a revolution registered at `pose` should become a keyframe.
    pub fn wants(&self, pose: Pose2) -> bool {
        let Some(last) = self.graph.nodes.last() else {
            return true;
        };
        let d = relative(*last, pose);
        d.x.hypot(d.y) >= self.cfg.every_m || d.theta.abs() >= self.cfg.every_rad
    }

    /// Adds a keyframe at `pose` with its scan (`base_link`: the returns kept for the grid
    /// and the sensor's position); a loop to close, if it finds and verifies one (none is
    /// looked for while a job is out).
    pub fn add(
        &mut self,
        pose: Pose2,
        cloud: &[Vector3<f64>],
        sensor: Vector3<f64>,
    ) -> Option<LoopJob> {
        let cfg = self.cfg;
        if let Some(&last) = self.graph.nodes.last() {
            let step = relative(last, pose);
            let moved = step.x.hypot(step.y);
            self.travelled_m += moved;
            let st = cfg.odom_sigma_m + cfg.odom_sigma_per_step * moved;
            let sr = cfg.odom_sigma_rad + cfg.odom_sigma_per_step * step.theta.abs();
            let k = self.graph.nodes.len();
            self.graph.edges.push(Edge {
                from: k - 1,
                to: k,
                measured: step,
                info: [st.powi(-2), st.powi(-2), sr.powi(-2)],
                is_loop: false,
            });
        }
        let band = cloud
            .iter()
            .filter(|p| (self.band[0]..=self.band[1]).contains(&p.z))
            .map(|p| [p.x as f32, p.y as f32])
            .collect();
        self.frames.push(Arc::new(Keyframe {
            travelled_m: self.travelled_m,
            band,
            cloud: cloud
                .iter()
                .map(|p| [p.x as f32, p.y as f32, p.z as f32])
                .collect(),
            sensor: [sensor.x as f32, sensor.y as f32, sensor.z as f32],
        }));
        self.graph.nodes.push(pose);
        self.find_loop()
    }

    /// Looks for a loop at the newest keyframe; the job that closes it, when verified.
    fn find_loop(&mut self) -> Option<LoopJob> {
        let cfg = self.cfg;
        let k = self.frames.len() - 1;
        if !cfg.close_loops || self.pending.is_some() {
            return None;
        }
        if self.last_loop_at.is_some_and(|at| k < at + cfg.loop_every) {
            return None;
        }
        let here = self.graph.nodes[k];
        let travelled = self.frames[k].travelled_m;
        let candidate = (0..k)
            .filter(|&j| travelled - self.frames[j].travelled_m >= cfg.loop_min_travel_m)
            .map(|j| {
                let p = self.graph.nodes[j];
                let gate =
                    cfg.loop_radius_m + cfg.loop_growth * (travelled - self.frames[j].travelled_m);
                (j, (p.x - here.x).hypot(p.y - here.y), gate)
            })
            .filter(|(_, d, gate)| d <= gate)
            .min_by(|a, b| a.1.total_cmp(&b.1))?
            .0;
        let (found, fit) = self.verify(candidate, k)?;
        let mut graph = self.graph.clone();
        graph.edges.push(Edge {
            from: candidate,
            to: k,
            measured: relative(self.graph.nodes[candidate], found),
            info: [
                cfg.loop_sigma_m.powi(-2),
                cfg.loop_sigma_m.powi(-2),
                cfg.loop_sigma_rad.powi(-2),
            ],
            is_loop: true,
        });
        self.last_loop_at = Some(k);
        self.jobs += 1;
        self.pending = Some(self.jobs);
        Some(LoopJob {
            id: self.jobs,
            from: candidate,
            to: k,
            fit,
            graph,
            frames: self.frames.clone(),
            gate_chi2: cfg.loop_gate_chi2,
        })
    }

    /// The job out, if one is.
    pub fn pending(&self) -> Option<u64> {
        self.pending
    }

    /// Takes `solved` (of `job`, the job out): the graph as optimised, the keyframes added
    /// since moved with the newest it held. The closure, when it held (None where its
    /// loop edge was dropped, or for a job that is not the one out).
    pub fn adopt(&mut self, job: &LoopJob, solved: &LoopSolved) -> Option<LoopClosure> {
        if self.pending != Some(job.id) || solved.id != job.id {
            return None;
        }
        self.pending = None;
        let optimised = solved.graph.as_ref()?;
        let k = job.to;
        let c = compose(optimised.nodes[k], inverse(self.graph.nodes[k]));
        let c = Pose2::new(c.x, c.y, wrap_angle(c.theta));
        // The edges the job's graph had before its loop edge, then those added since.
        let since = job.graph.edges.len() - 1;
        let mut graph = optimised.clone();
        graph
            .nodes
            .extend(self.graph.nodes[k + 1..].iter().map(|p| compose(c, *p)));
        graph.edges.extend_from_slice(&self.graph.edges[since..]);
        self.graph = graph;
        self.loops += 1;
        Some(LoopClosure {
            from: job.from,
            to: k,
            fit: job.fit,
            correction: c,
        })
    }

    /// Folds the keyframes after `to` into `occupancy` at their poses (the grid a job
    /// projected again holds keyframes 0..=`to`).
    pub fn project_after(&self, to: usize, occupancy: &mut OccupancyMap, body: [f64; 4]) {
        for (frame, &pose) in self.frames.iter().zip(&self.graph.nodes).skip(to + 1) {
            project(occupancy, frame, pose, body);
        }
    }

    /// Matches keyframe `k`'s wall returns against the submap around keyframe `j`; the
    /// pose of `k` where they fit, and how well, when they fit well enough.
    fn verify(&self, j: usize, k: usize) -> Option<(Pose2, f64)> {
        let cfg = self.cfg;
        let lo = j.saturating_sub(cfg.submap_keyframes);
        let hi = (j + cfg.submap_keyframes).min(k.saturating_sub(1));
        let mut points: Vec<[f64; 2]> = Vec::new();
        for i in lo..=hi {
            let pose = self.graph.nodes[i];
            points.extend(
                self.frames[i]
                    .band
                    .iter()
                    .map(|p| transform_point(pose, [f64::from(p[0]), f64::from(p[1])])),
            );
        }
        let grid = rasterise(&points, self.graph.nodes[j], 12.0, 0.05)?;
        let field = DistanceField::new(&grid, cfg.verify_tolerance_m);
        let scan: Vec<[f64; 2]> = self.frames[k]
            .band
            .iter()
            .map(|p| [f64::from(p[0]), f64::from(p[1])])
            .collect();
        let check = CheckConfig {
            tolerance_m: cfg.verify_tolerance_m,
            search_m: cfg.verify_m,
            search_rad: cfg.verify_rad,
            // A loop closure measures the drift: the best fit, not the one nearest the
            // drifted estimate (the verification's fit and the graph judge it).
            ambiguity: 0.0,
            near_m: 0.0,
            ..CheckConfig::default()
        };
        let (pose, fit) = search(&field, &scan, self.graph.nodes[k], &check)?;
        (fit >= cfg.verify_fit).then_some((pose, fit))
    }
}

/// Folds keyframe `frame`, taken at `pose`, into `occupancy`: the chair's box (`body`)
/// free, then its scan.
fn project(occupancy: &mut OccupancyMap, frame: &Keyframe, pose: Pose2, body: [f64; 4]) {
    occupancy.clear_body(pose, body);
    let wide = |p: [f32; 3]| p.map(f64::from);
    integrate(
        occupancy,
        pose,
        frame.cloud.iter().map(|p| wide(*p)),
        wide(frame.sensor),
    );
}

/// Folds a scan (`base_link`: returns and the sensor's position) into `occupancy`, the
/// chair at `pose`.
pub fn integrate(
    occupancy: &mut OccupancyMap,
    pose: Pose2,
    points: impl Iterator<Item = [f64; 3]>,
    sensor: [f64; 3],
) {
    let lift = |p: [f64; 3]| {
        let q = transform_point(pose, [p[0], p[1]]);
        Vector3::new(q[0], q[1], p[2])
    };
    let points: Vec<Vector3<f64>> = points.map(lift).collect();
    occupancy.integrate(lift(sensor), &points);
}

/// Marks `points` (in `map`) within `reach_m` of `centre` on a grid of `res_m`.
fn rasterise(
    points: &[[f64; 2]],
    centre: Pose2,
    reach_m: f64,
    res_m: f64,
) -> Option<OccupancyGrid> {
    let cells = (2.0 * reach_m / res_m).ceil() as u32;
    let origin = [centre.x - reach_m, centre.y - reach_m];
    let mut grid = OccupancyGrid::new(
        res_m as f32,
        cells,
        cells,
        [origin[0] as f32, origin[1] as f32, 0.0],
    );
    let mut any = false;
    for p in points {
        if let Some((cx, cy)) = grid.cell_of(p[0], p[1]) {
            let i = (cy * cells + cx) as usize;
            grid.cells[i] = OCCUPIED;
            any = true;
        }
    }
    any.then_some(grid)
}
