//! Navigation: goals, the global plan, the local obstacle grid, and the shared MPC.
//!
//! The navigator holds the map (the static occupancy grid with its named destinations) and
//! the chair's pose in it. A goal is planned on the footprint-aware costmap; every LiDAR
//! scan refreshes a rolling local grid around the chair (the static map plus whatever the
//! scan shows that the map does not), and when the path ahead runs into something new the
//! plan is made again around it. Each control step blends the rider's rollout with the plan
//! by η and hands the reference, with the nearest obstacle points, to the MPC.

use conav_protocol::grid::{OccupancyGrid, OCCUPIED};
use conav_protocol::{
    Event, GlobalPlan, GoalCommand, GoalState, GoalStatus, LocalPlan, Pose2, Preferences, Severity,
    SolverReport, Twist2,
};

use crate::control::blend::{Blend, BlendConfig};
use crate::control::mpc::{Mpc, MpcConfig, MpcReport, Obstacle};
use crate::control::reference::{blend, user_rollout, PathTracker};
use crate::planning::{plan, Costmap};
use crate::safety::event;

pub const EVENT_GOAL_REACHED: &str = "goal_reached";
pub const EVENT_GOAL_FAILED: &str = "goal_failed";
pub const EVENT_REPLANNED: &str = "replanned";
pub const EVENT_SOLVER_FALLBACK: &str = "solver_fallback";

/// Unexplained points count as an obstacle when more than `NEWS_CLUSTER_POINTS` others lie
/// within `NEWS_CLUSTER_M` of them.
const NEWS_CLUSTER_M: f64 = 0.12;
const NEWS_CLUSTER_POINTS: usize = 2;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavConfig {
    pub mpc: MpcConfig,
    pub blend: BlendConfig,
    /// Speed of the global reference (m/s).
    pub reference_speed_mps: f64,
    /// Within this distance of the goal (m), it is reached.
    pub goal_tolerance_m: f64,
    /// Extra margin around the footprint when planning (m).
    pub plan_margin_m: f64,
    /// Side of the rolling local grid (m).
    pub local_window_m: f64,
    /// How far ahead along the path the local grid is checked for new obstacles (m).
    pub lookahead_m: f64,
    /// Sensed points within this distance of a mapped obstacle are the map, not news (m).
    pub known_tolerance_m: f64,
    /// While the path is blocked and no new one is found, retry this often (s) …
    pub replan_retry_s: f64,
    /// … and give the goal up after this long (s).
    pub give_up_s: f64,
    /// Obstacle points farther than this from the chair are not given to the MPC (m).
    pub obstacle_reach_m: f64,
    /// Points closer together than this count as one barrier (m).
    pub obstacle_spacing_m: f64,
    /// Obstacle points are remembered this long after last seen (s): the VLP-16 cannot see
    /// a whiteboard's 10 cm feet within 2.8 m, so the chair must remember them from afar.
    pub memory_s: f64,
    /// … and forgotten beyond this distance from the chair (m).
    pub memory_radius_m: f64,
    /// From command to motion (s): the drive's latency plus part of its motor lag. Each
    /// solve starts from where the commands already sent will have taken the chair.
    pub actuation_delay_s: f64,
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            mpc: MpcConfig {
                chair_radius_m: 0.5,
                margin_m: 0.04,
                v_max: 0.8,
                ..MpcConfig::default()
            },
            blend: BlendConfig::default(),
            reference_speed_mps: 0.6,
            goal_tolerance_m: 0.25,
            plan_margin_m: 0.05,
            local_window_m: 10.0,
            lookahead_m: 4.0,
            known_tolerance_m: 0.15,
            replan_retry_s: 1.0,
            give_up_s: 20.0,
            obstacle_reach_m: 3.0,
            obstacle_spacing_m: 0.2,
            memory_s: 10.0,
            memory_radius_m: 7.0,
            actuation_delay_s: 0.2,
        }
    }
}

/// The map the robot navigates in.
#[derive(Debug, Clone)]
pub struct MapData {
    pub grid: OccupancyGrid,
    pub destinations: Vec<(String, Pose2)>,
}

struct Goal {
    target: Pose2,
    name: Option<String>,
    state: GoalState,
    reason: Option<String>,
    path: Option<PathTracker>,
    blocked_since: Option<f64>,
    last_try: f64,
}

/// What a control step produced.
pub struct Control {
    /// The command, or None: stop (no goal in autonomous mode, goal reached, solver failed).
    pub command: Option<Twist2>,
    pub local_plan: Option<LocalPlan>,
    pub report: Option<MpcReport>,
}

pub struct Navigator {
    cfg: NavConfig,
    map: MapData,
    costmap: Costmap,
    length_m: f64,
    width_m: f64,
    goal: Option<Goal>,
    mpc: Mpc,
    pub blend: Blend,
    /// Remembered obstacle points (map frame), one per 5 cm cell: last seen, position.
    memory: std::collections::BTreeMap<(i64, i64), (f64, [f64; 2])>,
    /// The remembered points, as a list.
    sensed: Vec<[f64; 2]>,
    /// Of those, the ones the static map does not explain.
    news: Vec<[f64; 2]>,
    local: Option<Costmap>,
    pending_plan: Option<GlobalPlan>,
    events: Vec<Event>,
    /// The last solve failed: the next failure raises no new event.
    solver_failing: bool,
}

fn show(p: Pose2) -> String {
    format!("({:.2}, {:.2})", p.x, p.y)
}

impl Navigator {
    pub fn new(cfg: NavConfig, map: MapData, length_m: f64, width_m: f64) -> Self {
        let costmap = Costmap::new(&map.grid, length_m, width_m, cfg.plan_margin_m);
        Self {
            cfg,
            costmap,
            map,
            length_m,
            width_m,
            goal: None,
            mpc: Mpc::new(cfg.mpc),
            blend: Blend::new(cfg.blend),
            memory: std::collections::BTreeMap::new(),
            sensed: Vec::new(),
            news: Vec::new(),
            local: None,
            pending_plan: None,
            events: Vec::new(),
            solver_failing: false,
        }
    }

    /// The MPC, for tools and fault-injection tests.
    pub fn mpc_mut(&mut self) -> &mut Mpc {
        &mut self.mpc
    }

    pub fn map(&self) -> &MapData {
        &self.map
    }

    pub fn config(&self) -> &NavConfig {
        &self.cfg
    }

    /// The latest scan's points that the static map does not explain (map frame).
    pub fn news(&self) -> &[[f64; 2]] {
        &self.news
    }

    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    pub fn take_plan(&mut self) -> Option<GlobalPlan> {
        self.pending_plan.take()
    }

    pub fn has_active_goal(&self) -> bool {
        self.goal
            .as_ref()
            .is_some_and(|g| g.state == GoalState::Active)
    }

    pub fn set_preferences(&mut self, prefs: Preferences, now: f64, pose: Pose2) {
        self.costmap.set_preferences(prefs);
        if let Some(g) = &mut self.goal {
            if g.state == GoalState::Active {
                g.path = None;
                g.last_try = f64::NEG_INFINITY;
            }
        }
        self.replan_if_needed(now, pose);
    }

    /// Takes a `cmd/goal`.
    pub fn command(&mut self, cmd: GoalCommand, now: f64, pose: Pose2) {
        if cmd.cancel {
            if let Some(g) = &mut self.goal {
                if g.state == GoalState::Active {
                    g.state = GoalState::Cancelled;
                    g.path = None;
                }
            }
            self.mpc.reset();
            return;
        }
        let (target, name) = if let Some(d) = cmd.destination {
            match self.map.destinations.iter().find(|(n, _)| *n == d) {
                Some((_, p)) => (*p, Some(d)),
                None => {
                    let known: Vec<&str> = self
                        .map
                        .destinations
                        .iter()
                        .map(|(n, _)| n.as_str())
                        .collect();
                    let reason = format!("unknown destination {d:?} (known: {})", known.join(", "));
                    self.fail_new(Pose2::default(), Some(d), reason, now);
                    return;
                }
            }
        } else if let Some(p) = cmd.pose {
            (p, None)
        } else {
            return;
        };
        self.goal = Some(Goal {
            target,
            name,
            state: GoalState::Active,
            reason: None,
            path: None,
            blocked_since: None,
            last_try: f64::NEG_INFINITY,
        });
        self.mpc.reset();
        self.replan_if_needed(now, pose);
    }

    fn fail_new(&mut self, target: Pose2, name: Option<String>, reason: String, now: f64) {
        self.events.push(event(
            now,
            EVENT_GOAL_FAILED,
            Severity::Warning,
            format!("goal not accepted: {reason}"),
        ));
        self.goal = Some(Goal {
            target,
            name,
            state: GoalState::Failed,
            reason: Some(reason),
            path: None,
            blocked_since: None,
            last_try: now,
        });
    }

    /// The remembered obstacle points (map frame).
    pub fn obstacles(&self) -> &[[f64; 2]] {
        &self.sensed
    }

    /// Folds in a scan's obstacle points (map frame) seen at `now`, forgets what is old or
    /// far, and rebuilds the local grid around `pose`.
    pub fn sense(&mut self, scan_map: Vec<[f64; 2]>, pose: Pose2, now: f64) {
        let cell = 0.05;
        for p in scan_map {
            let key = ((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64);
            self.memory.insert(key, (now, p));
        }
        let (keep_s, radius) = (self.cfg.memory_s, self.cfg.memory_radius_m);
        self.memory.retain(|_, (seen, p)| {
            now - *seen <= keep_s && (p[0] - pose.x).hypot(p[1] - pose.y) <= radius
        });
        let points_map: Vec<[f64; 2]> = self.memory.values().map(|(_, p)| *p).collect();
        let tol = self.cfg.known_tolerance_m;
        let grid = &self.map.grid;
        let known = |p: &[f64; 2]| {
            let steps = (tol / f64::from(grid.resolution_m)).ceil() as i64;
            grid.cell_of(p[0], p[1]).is_some_and(|(cx, cy)| {
                (-steps..=steps).any(|dy| {
                    (-steps..=steps).any(|dx| {
                        let (x, y) = (i64::from(cx) + dx, i64::from(cy) + dy);
                        x >= 0 && y >= 0 && grid.get(x as u32, y as u32) == Some(OCCUPIED)
                    })
                })
            })
        };
        let unexplained: Vec<[f64; 2]> = points_map.iter().copied().filter(|p| !known(p)).collect();
        // A lone return is noise; something new shows up as a few points together.
        let r2 = NEWS_CLUSTER_M * NEWS_CLUSTER_M;
        self.news = unexplained
            .iter()
            .copied()
            .filter(|p| {
                unexplained
                    .iter()
                    .filter(|q| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) <= r2)
                    .count()
                    > NEWS_CLUSTER_POINTS
            })
            .collect();
        self.sensed = points_map;
        // The local grid only serves the blocked-path check, so only with a goal under way.
        self.local = self.has_active_goal().then(|| self.local_grid(pose));
    }

    /// The static map around `pose`, plus the scan's news, as a costmap.
    fn local_grid(&self, pose: Pose2) -> Costmap {
        let g = &self.map.grid;
        let res = g.resolution_m;
        let cells = (self.cfg.local_window_m / f64::from(res)).round() as u32;
        let half = 0.5 * self.cfg.local_window_m;
        // Aligned with the map's cells, so the static part is the map itself, not a resampling.
        let snap = |v: f64, o: f32| {
            f64::from(o) + ((v - half - f64::from(o)) / f64::from(res)).floor() * f64::from(res)
        };
        let origin = [
            snap(pose.x, g.origin[0]) as f32,
            snap(pose.y, g.origin[1]) as f32,
            0.0,
        ];
        let mut window = OccupancyGrid::new(res, cells, cells, origin);
        for cy in 0..cells {
            for cx in 0..cells {
                let (x, y) = window.center_of(cx, cy);
                let occupied = g
                    .cell_of(x, y)
                    .is_none_or(|(gx, gy)| g.get(gx, gy) != Some(0));
                if occupied {
                    window.cells[(cy * cells + cx) as usize] = OCCUPIED;
                }
            }
        }
        for p in &self.news {
            if let Some((cx, cy)) = window.cell_of(p[0], p[1]) {
                window.cells[(cy * cells + cx) as usize] = OCCUPIED;
            }
        }
        Costmap::new(&window, self.length_m, self.width_m, self.cfg.plan_margin_m)
    }

    /// True when the path ahead of `pose` runs into something new in the local grid: blocked
    /// there, though the static map leaves it free.
    fn path_blocked(&self, pose: Pose2) -> bool {
        let (Some(local), Some(path)) = (
            &self.local,
            self.goal.as_ref().and_then(|g| g.path.as_ref()),
        ) else {
            return false;
        };
        let mut walked = 0.0;
        let mut started = false;
        for w in path.points.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            let steps = (len / 0.05).ceil().max(1.0) as usize;
            for k in 0..=steps {
                let f = k as f64 / steps as f64;
                let p = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
                let d = (p[0] - pose.x).hypot(p[1] - pose.y);
                // Only ahead of the chair, past its own footprint.
                if !started {
                    started = d < 0.6;
                    continue;
                }
                if d < 0.6 {
                    continue;
                }
                walked += len / steps as f64;
                if walked > self.cfg.lookahead_m {
                    return false;
                }
                let q = [p[0] + 1e-3 * (b[0] - a[0]), p[1] + 1e-3 * (b[1] - a[1])];
                if !local.segment_free(p, q) && self.costmap.segment_free(p, q) {
                    return true;
                }
            }
        }
        false
    }

    /// Plans when there is an active goal without a path, or the path ahead is blocked.
    pub fn replan_if_needed(&mut self, now: f64, pose: Pose2) {
        let blocked = self.path_blocked(pose);
        let Some(goal) = &mut self.goal else { return };
        if goal.state != GoalState::Active {
            return;
        }
        if goal.path.is_some() && !blocked {
            goal.blocked_since = None;
            return;
        }
        if now - goal.last_try < self.cfg.replan_retry_s {
            return;
        }
        goal.last_try = now;
        let replanning = goal.path.is_some() || goal.blocked_since.is_some();
        if blocked {
            // Plan around what the scan shows.
            self.costmap.set_sensed(&self.news);
        }
        let via = self.costmap.preferences().via.clone();
        let target = goal.target;
        match plan(&self.costmap, [pose.x, pose.y], [target.x, target.y], &via) {
            Ok(points) => {
                let length_m = points
                    .windows(2)
                    .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
                    .sum();
                let goal = self.goal.as_mut().expect("checked above");
                goal.path = Some(PathTracker::new(points.clone()));
                goal.blocked_since = None;
                if replanning {
                    self.events.push(event(
                        now,
                        EVENT_REPLANNED,
                        Severity::Info,
                        format!(
                            "path blocked ahead: new path of {length_m:.1} m to {}",
                            show(target)
                        ),
                    ));
                }
                self.pending_plan = Some(GlobalPlan {
                    stamp: now,
                    frame: "map".into(),
                    goal: target,
                    length_m,
                    points,
                });
                self.mpc.reset();
            }
            Err(e) => {
                let give_up = self.cfg.give_up_s;
                let goal = self.goal.as_mut().expect("checked above");
                goal.path = None;
                let since = *goal.blocked_since.get_or_insert(now);
                if now - since >= give_up || !replanning {
                    goal.state = GoalState::Failed;
                    goal.reason = Some(e.to_string());
                    self.events.push(event(
                        now,
                        EVENT_GOAL_FAILED,
                        Severity::Warning,
                        format!("goal {}: {e}", show(target)),
                    ));
                }
            }
        }
    }

    /// Obstacle points for the MPC: within reach, nearest first, at most one per spacing.
    fn barrier_points(&self, pose: Pose2) -> Vec<Obstacle> {
        let reach = self.cfg.obstacle_reach_m;
        let mut near: Vec<(f64, [f64; 2])> = self
            .sensed
            .iter()
            .map(|p| ((p[0] - pose.x).hypot(p[1] - pose.y), *p))
            .filter(|(d, _)| *d <= reach)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        let spacing2 = self.cfg.obstacle_spacing_m.powi(2);
        let mut out: Vec<Obstacle> = Vec::new();
        for (_, p) in near {
            if out.len() >= self.cfg.mpc.max_obstacles {
                break;
            }
            if out
                .iter()
                .all(|o| (o.x - p[0]).powi(2) + (o.y - p[1]).powi(2) > spacing2)
            {
                out.push(Obstacle::point(p[0], p[1]));
            }
        }
        out
    }

    /// One MPC step. `user`: the rider's command (shared mode) or None; `eta`: the blend.
    pub fn control(
        &mut self,
        now: f64,
        pose: Pose2,
        user: Option<Twist2>,
        eta: f64,
        previous: Twist2,
    ) -> Control {
        let cfg = self.cfg;
        let n = cfg.mpc.horizon;
        let dt = cfg.mpc.dt_s;
        // Goal reached?
        if let Some(goal) = &mut self.goal {
            if goal.state == GoalState::Active {
                let d = (goal.target.x - pose.x).hypot(goal.target.y - pose.y);
                if d <= cfg.goal_tolerance_m && previous.v.abs() < 0.1 {
                    goal.state = GoalState::Reached;
                    goal.path = None;
                    self.events.push(event(
                        now,
                        EVENT_GOAL_REACHED,
                        Severity::Info,
                        format!(
                            "reached {}",
                            goal.name.clone().unwrap_or_else(|| show(goal.target))
                        ),
                    ));
                }
            }
        }
        let user_states = user.map(|u| user_rollout(pose, u, n, dt));
        let global_states = self
            .goal
            .as_mut()
            .filter(|g| g.state == GoalState::Active)
            .and_then(|g| g.path.as_mut())
            .map(|p| p.sample(pose, cfg.reference_speed_mps, n, dt));
        let (reference, eta) = match (&user_states, &global_states) {
            (Some(u), Some(g)) => (blend(u, g, eta), eta),
            (Some(u), None) => (u.clone(), 1.0),
            (None, Some(g)) => (g.clone(), 0.0),
            (None, None) => {
                self.mpc.reset();
                return Control {
                    command: None,
                    local_plan: None,
                    report: None,
                };
            }
        };
        // Plan from where the chair will be once the command in flight has acted.
        let start = crate::control::mpc::step(pose, previous, cfg.actuation_delay_s);
        let start = Pose2::new(start.x, start.y, crate::odometry::wrap_angle(start.theta));
        let obstacles = self.barrier_points(start);
        match self.mpc.solve(start, previous, &reference, &obstacles) {
            Ok(sol) => {
                self.solver_failing = false;
                let report = sol.report.clone();
                Control {
                    command: Some(sol.command),
                    local_plan: Some(LocalPlan {
                        stamp: now,
                        frame: "map".into(),
                        eta,
                        predicted: sol.states,
                        reference,
                        user: user_states.unwrap_or_default(),
                        global: global_states.unwrap_or_default(),
                        solver: solver_report(&report),
                    }),
                    report: Some(report),
                }
            }
            Err(f) => {
                if !std::mem::replace(&mut self.solver_failing, true) {
                    self.events.push(event(
                        now,
                        EVENT_SOLVER_FALLBACK,
                        Severity::Critical,
                        format!(
                            "MPC solve failed ({}, {:.1} ms): braking",
                            f.report.status,
                            f.report.solve_time_s * 1e3
                        ),
                    ));
                }
                Control {
                    command: None,
                    local_plan: None,
                    report: Some(f.report),
                }
            }
        }
    }

    pub fn goal_status(&self, pose: Pose2) -> Option<GoalStatus> {
        self.goal.as_ref().map(|g| GoalStatus {
            state: g.state,
            target: g.target,
            destination: g.name.clone(),
            remaining_m: g.path.as_ref().map_or_else(
                || (g.target.x - pose.x).hypot(g.target.y - pose.y),
                |p| p.remaining_m(pose),
            ),
            reason: g.reason.clone(),
        })
    }
}

pub fn solver_report(r: &MpcReport) -> SolverReport {
    SolverReport {
        status: r.status.clone(),
        ok: r.ok,
        iterations: r.iterations,
        solve_time_ms: r.solve_time_s * 1e3,
        slack_max: r.slack_max,
    }
}
