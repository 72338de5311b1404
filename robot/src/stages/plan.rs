//! Stage 6, plan: the goal lifecycle and the global path.
//!
//! A goal is an explicit state machine that runs every cycle in every mode:
//!
//! ```text
//!  cmd/goal ──▶ Planning ──path──▶ Following ──within tolerance, stopped──▶ Reached
//!                  │                 │    ▲
//!                  │ no path         │    │ new path around it
//!                  ▼                 ▼    │
//!               Failed ◀──give up── Blocked { since }      (cancel: ──▶ Cancelled)
//! ```
//!
//! Paths are planned on the footprint-aware costmap with the rider's preference layer and
//! what perception sees that the map lacks (its news), `plan_margin_m` clear of both. A
//! path is made again only when the way changes (Nav2's replanning on a blocked path, not on
//! a clock):
//! - something new lies inside the chair's own footprint at a point of the path ahead (a
//!   board wheeled in). Planned `plan_margin_m` clear of what it saw, the path is not made
//!   again when those points move by less (a pose estimate's jitter);
//! - a new map (one the chair built further) blocks the path;
//! - the goal or the preferences change;
//! - the chair is more than `off_path_m` from its path (a rider's push took it away);
//! - the collision monitor has held the chair short of something for `held_short_s` (the
//!   path passes too close to what stops it: a new path from where the chair stands, once
//!   a hold; a hold that lasts `give_up_s` gives the goal up).
//!
//! A blocked path is planned again around what blocks it, retried every `replan_retry_s`
//! and given up after `give_up_s`. A goal that comes no `progress_m` closer in
//! `no_progress_s` raises `no_progress`, once per episode.

use conav_protocol::grid::OccupancyGrid;
use conav_protocol::{
    Event, EventKind, GlobalPlan, GoalCommand, GoalState, GoalStatus, Place, Pose2, Preferences,
};
use serde::{Deserialize, Serialize};

use crate::chair::ChairGeometry;
use crate::control::reference::{PathTracker, TurnInPlace};
use crate::planning::astar::turnable;
use crate::planning::{plan, Costmap};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GoalConfig {
    /// Within this distance of the goal (m) …
    pub goal_tolerance_m: f64,
    /// … and slower than this (m/s), it is reached.
    pub reached_speed_mps: f64,
    /// Extra margin around the footprint when planning (m).
    pub plan_margin_m: f64,
    /// How far ahead along the path it is checked for what the map lacks (m) …
    pub lookahead_m: f64,
    /// … in steps of this length (m), starting past the chair's own footprint (m) …
    pub check_step_m: f64,
    pub check_skip_m: f64,
    /// … and it is blocked where such a point lies within the footprint grown by this (m).
    pub block_margin_m: f64,
    /// The chair farther than this from its path is planned for again (m) …
    pub off_path_m: f64,
    /// … and so is a chair the collision monitor has stopped for this long (s).
    pub held_short_s: f64,
    /// While the path is blocked and no new one is found, retry this often (s) …
    pub replan_retry_s: f64,
    /// … and give the goal up after this long (s).
    pub give_up_s: f64,
    /// An active goal that comes no `progress_m` (m) closer in `no_progress_s` (s) is
    /// reported as not progressing.
    pub progress_m: f64,
    pub no_progress_s: f64,
    /// Where the path turns sharply, the chair turns in place on the corner rather than
    /// cutting it ([`TurnInPlace`]), and the planner moves such a corner to where the
    /// chair's footprint can turn. Off by default (in the study's corridor it costs the
    /// autonomous trial 14 s and a shared one its arrival); for buildings with 0.9 m doors
    /// off narrow corridors. Absent from older configurations and recordings: off.
    #[serde(default)]
    pub turn_in_place: Option<TurnInPlace>,
}

impl Default for GoalConfig {
    fn default() -> Self {
        Self {
            goal_tolerance_m: 0.25,
            reached_speed_mps: 0.1,
            plan_margin_m: 0.05,
            lookahead_m: 4.0,
            check_step_m: 0.05,
            check_skip_m: 0.3,
            block_margin_m: 0.0,
            off_path_m: 2.0,
            held_short_s: 1.5,
            replan_retry_s: 1.0,
            give_up_s: 20.0,
            progress_m: 0.2,
            no_progress_s: 10.0,
            turn_in_place: None,
        }
    }
}

/// Why a path is made again when the collision monitor holds the chair short of it.
const HELD_SHORT: &str = "the chair was held short of its path";

/// The map the robot navigates in.
#[derive(Debug, Clone, PartialEq)]
pub struct MapData {
    pub grid: OccupancyGrid,
    pub destinations: Vec<Place>,
}

/// Where the chair is and how it moves, as the planner's lifecycle needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// The pose in `map`.
    pub pose: Pose2,
    /// The placement jumped this cycle: what the scans added was placed by a wrong pose.
    pub relocated: bool,
    /// The speed of the command in force (m/s).
    pub speed_mps: f64,
    /// Something outside the planner holds the chair (e-stop, watchdogs, a Resume awaited).
    pub held: bool,
}

/// The horizon the solve stage wants s_global over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Horizon {
    pub steps: usize,
    pub dt_s: f64,
    pub speed_mps: f64,
}

/// What the plan stage hands on.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Planned {
    /// s_global over the horizon asked for, while a path is followed.
    pub reference: Option<Vec<Pose2>>,
    /// A path made this cycle, to publish.
    pub path: Option<GlobalPlan>,
    /// The controller's warm start is stale (a new goal, a new path, a cancel).
    pub fresh: bool,
}

/// Where a goal is in its lifecycle.
#[derive(Debug, Clone)]
pub enum Phase {
    /// Accepted; the first path is being planned (or re-planned after new preferences).
    Planning,
    Following(PathTracker),
    /// The path ran into something new and no way round is known yet.
    Blocked {
        since: f64,
    },
    Reached,
    Failed(String),
    Cancelled,
}

impl Phase {
    fn active(&self) -> bool {
        matches!(
            self,
            Phase::Planning | Phase::Following(_) | Phase::Blocked { .. }
        )
    }

    fn wire(&self) -> GoalState {
        match self {
            Phase::Planning | Phase::Following(_) | Phase::Blocked { .. } => GoalState::Active,
            Phase::Reached => GoalState::Reached,
            Phase::Failed(_) => GoalState::Failed,
            Phase::Cancelled => GoalState::Cancelled,
        }
    }
}

struct Goal {
    target: Pose2,
    name: Option<String>,
    phase: Phase,
    /// Why the path is being made again, once it is.
    reason: Option<&'static str>,
    last_try: f64,
    /// The best remaining distance so far, since when, and whether its lack was told.
    progress: (f64, f64, bool),
}

impl Goal {
    fn describe(&self) -> String {
        self.name
            .clone()
            .unwrap_or_else(|| format!("({:.2}, {:.2})", self.target.x, self.target.y))
    }

    fn remaining_m(&self, pose: Pose2) -> f64 {
        match &self.phase {
            Phase::Following(path) => path.remaining_m(pose),
            _ => (self.target.x - pose.x).hypot(self.target.y - pose.y),
        }
    }
}

pub struct Planner {
    cfg: GoalConfig,
    geometry: ChairGeometry,
    costmap: Costmap,
    destinations: Vec<Place>,
    goal: Option<Goal>,
    new_plan: Option<GlobalPlan>,
    /// The controller must forget its warm start (a new goal, a new path, a cancel).
    controller_reset: bool,
    /// Since when the collision monitor has stopped the chair on its path, and whether
    /// that hold has made the path again already.
    held_short: Option<(f64, bool)>,
    /// A new map came: is the path still free on it?
    map_changed: bool,
}

impl Planner {
    pub fn new(cfg: GoalConfig, geometry: ChairGeometry, map: &MapData) -> Self {
        Self {
            cfg,
            geometry,
            costmap: Costmap::new(
                &map.grid,
                geometry.length_m,
                geometry.width_m,
                cfg.plan_margin_m,
            ),
            destinations: map.destinations.clone(),
            goal: None,
            new_plan: None,
            controller_reset: false,
            held_short: None,
            map_changed: false,
        }
    }

    pub fn destinations(&self) -> &[Place] {
        &self.destinations
    }

    /// Drops what the scans added to the costmap (placed by a pose now known wrong), and
    /// plans an active goal again.
    fn forget_sensed(&mut self) {
        self.costmap.set_sensed(&[]);
        self.plan_again("the position was corrected");
    }

    /// Makes an active goal's path again at the next cycle, for `why`.
    fn plan_again(&mut self, why: &'static str) {
        if let Some(g) = self.goal.as_mut().filter(|g| g.phase.active()) {
            if let Phase::Following(_) = g.phase {
                g.phase = Phase::Planning;
                g.reason = Some(why);
            }
            g.last_try = f64::NEG_INFINITY;
        }
    }

    /// Takes a new map (one the chair built further): the costmap is updated where it
    /// changed (rebuilt when the map's size or place did), under the same preferences and
    /// what was seen, and a path it blocks is planned again.
    pub fn replace_map(&mut self, geometry: ChairGeometry, map: &MapData) {
        // A map of the same size and place is taken where it changed; another, whole.
        if geometry != self.geometry || !self.costmap.update_static(&map.grid) {
            let prefs = self.costmap.preferences().clone();
            let sensed = self.costmap.sensed().to_vec();
            self.geometry = geometry;
            self.costmap = Costmap::new(
                &map.grid,
                geometry.length_m,
                geometry.width_m,
                self.cfg.plan_margin_m,
            );
            self.costmap.set_preferences(prefs);
            if !sensed.is_empty() {
                self.costmap.set_sensed(&sensed);
            }
        }
        self.destinations = map.destinations.clone();
        // Whether it blocks the path is checked from where the chair is, at the next cycle.
        self.map_changed = true;
    }

    pub fn has_active_goal(&self) -> bool {
        self.goal.as_ref().is_some_and(|g| g.phase.active())
    }

    /// The goal's phase, for tests and tools.
    pub fn phase(&self) -> Option<&Phase> {
        self.goal.as_ref().map(|g| &g.phase)
    }

    /// Takes a `cmd/goal`.
    pub fn command(&mut self, cmd: GoalCommand, now: f64, events: &mut Vec<Event>) {
        if cmd.resume {
            // Go on with the goal as it is (the e-stop latch is the node's to clear).
            return;
        }
        self.controller_reset = true;
        if cmd.cancel {
            if let Some(g) = self.goal.as_mut().filter(|g| g.phase.active()) {
                g.phase = Phase::Cancelled;
            }
            return;
        }
        let (target, name) = match (cmd.destination, cmd.pose) {
            (Some(d), _) => match self.destinations.iter().find(|p| p.name == d) {
                Some(p) => (p.pose, Some(d)),
                None => {
                    let known: Vec<&str> =
                        self.destinations.iter().map(|p| p.name.as_str()).collect();
                    let reason = format!("unknown destination {d:?} (known: {})", known.join(", "));
                    events.push(
                        EventKind::GoalFailed.at(now, format!("goal not accepted: {reason}")),
                    );
                    self.goal = Some(Goal {
                        target: Pose2::default(),
                        name: Some(d),
                        phase: Phase::Failed(reason),
                        reason: None,
                        last_try: now,
                        progress: (f64::INFINITY, now, false),
                    });
                    return;
                }
            },
            (None, Some(p)) => (p, None),
            (None, None) => return,
        };
        self.goal = Some(Goal {
            target,
            name,
            phase: Phase::Planning,
            reason: None,
            last_try: f64::NEG_INFINITY,
            progress: (f64::INFINITY, now, false),
        });
    }

    /// Tells whether the collision monitor stopped the chair's plan-driven motion this
    /// cycle.
    pub fn guard_stopped(&mut self, now: f64, stopped: bool) {
        let following = matches!(self.phase(), Some(Phase::Following(_)));
        self.held_short = match (stopped && following, self.held_short) {
            (false, _) => None,
            (true, Some(held)) => Some(held),
            (true, None) => Some((now, false)),
        };
    }

    /// Takes `cmd/preferences`: an active goal is planned again under them.
    pub fn set_preferences(&mut self, prefs: Preferences) {
        self.costmap.set_preferences(prefs);
        self.plan_again("the preferences changed");
    }

    /// Stage 6: one cycle of the goal's lifecycle, the chair as `motion` says, with what
    /// perception sees that the map lacks (`news`, map points); s_global when `want` asks.
    pub fn update(
        &mut self,
        now: f64,
        motion: Motion,
        news: &[[f64; 2]],
        want: Option<Horizon>,
        events: &mut Vec<Event>,
    ) -> Planned {
        if motion.relocated {
            self.forget_sensed();
        }
        self.lifecycle(now, motion, news, events);
        let pose = motion.pose;
        Planned {
            reference: want.and_then(|h| self.reference(pose, h.speed_mps, h.steps, h.dt_s)),
            path: self.new_plan.take(),
            fresh: std::mem::take(&mut self.controller_reset),
        }
    }

    fn lifecycle(&mut self, now: f64, motion: Motion, news: &[[f64; 2]], events: &mut Vec<Event>) {
        let pose = motion.pose;
        let cfg = self.cfg;
        let Some(goal) = self.goal.as_mut().filter(|g| g.phase.active()) else {
            return;
        };
        let distance = (goal.target.x - pose.x).hypot(goal.target.y - pose.y);
        if distance <= cfg.goal_tolerance_m && motion.speed_mps.abs() < cfg.reached_speed_mps {
            goal.phase = Phase::Reached;
            events.push(EventKind::GoalReached.at(now, format!("reached {}", goal.describe())));
            return;
        }
        self.check_progress(now, pose, motion.held, events);
        let changed = self.way_changed(now, pose, news);
        self.map_changed = false;
        if let Some((since, _)) = self.held_short {
            if now - since >= cfg.give_up_s {
                self.held_short = None;
                if let Some(goal) = self.goal.as_mut() {
                    let why = format!("held short of its path for {:.0} s", now - since);
                    events.push(
                        EventKind::GoalFailed.at(now, format!("goal {}: {why}", goal.describe())),
                    );
                    goal.phase = Phase::Failed(why);
                }
                return;
            }
        }
        let Some(goal) = self.goal.as_mut() else {
            return;
        };
        let following = matches!(goal.phase, Phase::Following(_));
        if following && changed.is_none() {
            return;
        }
        // A path that must be made again is followed until it may be.
        if now - goal.last_try < cfg.replan_retry_s {
            return;
        }
        goal.last_try = now;
        let reason = changed.or(goal.reason.take());
        if reason == Some(HELD_SHORT) {
            // Once a hold: a new path that the chair is held short of again ends in the
            // goal given up, not in a path made every few seconds.
            if let Some(held) = self.held_short.as_mut() {
                held.1 = true;
            }
        }
        let was_blocked = matches!(goal.phase, Phase::Blocked { .. });
        // Plan around what perception sees now (the costmap is rebuilt only when it differs).
        if self.costmap.sensed() != news {
            self.costmap.set_sensed(news);
        }
        let via = self.costmap.preferences().via.clone();
        let target = goal.target;
        let result =
            plan(&self.costmap, [pose.x, pose.y], [target.x, target.y], &via).map(|points| {
                match self.cfg.turn_in_place {
                    // Corners moved to where the chair can turn on them.
                    Some(turn) => turnable(&self.costmap, &points, turn.min_turn_rad),
                    None => points,
                }
            });
        let Some(goal) = self.goal.as_mut() else {
            return;
        };
        match result {
            Ok(points) => {
                let length_m = points
                    .windows(2)
                    .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
                    .sum();
                if let Some(why) = reason.or(was_blocked.then_some("the path was blocked")) {
                    events.push(EventKind::Replanned.at(
                        now,
                        format!("{why}: new path of {length_m:.1} m to {}", goal.describe()),
                    ));
                }
                let tracker = PathTracker::new(points.clone());
                // Progress is measured along the new path from here: a longer way round is
                // not a step back (the time since the last progress runs on).
                goal.progress.0 = tracker.remaining_m(pose);
                goal.phase = Phase::Following(tracker);
                self.new_plan = Some(GlobalPlan {
                    stamp: now,
                    frame: "map".into(),
                    goal: target,
                    length_m,
                    points,
                });
                self.controller_reset = true;
            }
            Err(e) => {
                let since = match goal.phase {
                    Phase::Blocked { since } => since,
                    _ => now,
                };
                let replanning = reason.is_some() || was_blocked;
                if now - since >= cfg.give_up_s || !replanning {
                    events.push(
                        EventKind::GoalFailed.at(now, format!("goal {}: {e}", goal.describe())),
                    );
                    goal.phase = Phase::Failed(e.to_string());
                } else {
                    goal.phase = Phase::Blocked { since };
                    goal.reason = reason;
                }
            }
        }
    }

    /// Why the path being followed must be made again, if it must: something new inside
    /// the footprint ahead, the chair far from it, or held short of it.
    fn way_changed(&self, now: f64, pose: Pose2, news: &[[f64; 2]]) -> Option<&'static str> {
        let Some(Phase::Following(path)) = self.goal.as_ref().map(|g| &g.phase) else {
            return None;
        };
        let ahead = path.ahead_of(pose);
        let off_m = ahead
            .first()
            .map_or(0.0, |p| (p[0] - pose.x).hypot(p[1] - pose.y));
        if off_m > self.cfg.off_path_m {
            return Some("the chair left its path");
        }
        if self
            .held_short
            .is_some_and(|(t, replanned)| !replanned && now - t >= self.cfg.held_short_s)
        {
            return Some(HELD_SHORT);
        }
        if self.map_changed && !self.free_ahead(pose, &ahead) {
            return Some("the map changed on the path");
        }
        self.path_blocked(pose, &ahead, off_m, news)
            .then_some("something new blocks the path ahead")
    }

    /// True when the costmap leaves `path` free past the chair's own footprint.
    fn free_ahead(&self, pose: Pose2, path: &[[f64; 2]]) -> bool {
        let skip = self.cfg.check_skip_m;
        path.windows(2).all(|w| {
            let (a, b) = (w[0], w[1]);
            let near = |p: [f64; 2]| (p[0] - pose.x).hypot(p[1] - pose.y) < skip;
            (near(a) && near(b)) || self.costmap.segment_free(a, b)
        })
    }

    /// True when one of `news` lies inside the chair's footprint (grown by
    /// `block_margin_m`), heading along the path, at a point of `path` (from the chair's
    /// projection on, `off_m` from it) ahead of `pose`.
    fn path_blocked(&self, pose: Pose2, path: &[[f64; 2]], off_m: f64, news: &[[f64; 2]]) -> bool {
        let cfg = self.cfg;
        let half_l = 0.5 * self.geometry.length_m + cfg.block_margin_m;
        let half_w = 0.5 * self.geometry.width_m + cfg.block_margin_m;
        // Only what lies within reach of the stretch checked.
        let reach = off_m + cfg.lookahead_m + cfg.check_skip_m + half_l.hypot(half_w);
        let near: Vec<[f64; 2]> = news
            .iter()
            .filter(|q| (q[0] - pose.x).hypot(q[1] - pose.y) <= reach)
            .copied()
            .collect();
        if near.is_empty() {
            return false;
        }
        let mut walked = 0.0;
        for w in path.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            if len <= 0.0 {
                continue;
            }
            let (c, s) = ((b[0] - a[0]) / len, (b[1] - a[1]) / len);
            let steps = (len / cfg.check_step_m).ceil().max(1.0) as usize;
            for k in 0..=steps {
                let f = k as f64 / steps as f64;
                let p = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
                let d = (p[0] - pose.x).hypot(p[1] - pose.y);
                // Only past the chair's own footprint.
                if d < cfg.check_skip_m {
                    continue;
                }
                walked += len / steps as f64;
                if walked > cfg.lookahead_m {
                    return false;
                }
                let inside = near.iter().any(|q| {
                    let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
                    (c * dx + s * dy).abs() <= half_l && (-s * dx + c * dy).abs() <= half_w
                });
                if inside {
                    return true;
                }
            }
        }
        false
    }

    /// Raises `no_progress` once when an active goal has come no closer for a while in
    /// which nothing else held the chair (`held`: the wait restarts from now).
    fn check_progress(&mut self, now: f64, pose: Pose2, held: bool, events: &mut Vec<Event>) {
        let cfg = self.cfg;
        let Some(goal) = self.goal.as_mut() else {
            return;
        };
        if held {
            goal.progress.1 = now;
            return;
        }
        // Measured along the path followed: with none (planning, blocked) only time passes.
        let following = matches!(goal.phase, Phase::Following(_));
        let remaining = goal.remaining_m(pose);
        let (best, since, told) = goal.progress;
        if following && (remaining < best - cfg.progress_m || !best.is_finite()) {
            goal.progress = (remaining, now, false);
        } else if now - since >= cfg.no_progress_s && !told {
            goal.progress.2 = true;
            let waited = now - since;
            events.push(EventKind::NoProgress.at(
                now,
                format!("no progress toward {} for {waited:.0} s", goal.describe()),
            ));
        }
    }

    /// s_global: the path from the chair's projection on it, `n` steps of `dt` at `speed`;
    /// None unless a path is being followed.
    fn reference(&mut self, pose: Pose2, speed: f64, n: usize, dt: f64) -> Option<Vec<Pose2>> {
        match self.goal.as_mut().map(|g| &mut g.phase) {
            Some(Phase::Following(path)) => {
                Some(path.sample(pose, speed, n, dt, self.cfg.turn_in_place))
            }
            _ => None,
        }
    }

    pub fn status(&self, pose: Pose2) -> Option<GoalStatus> {
        self.goal.as_ref().map(|g| GoalStatus {
            state: g.phase.wire(),
            target: g.target,
            destination: g.name.clone(),
            remaining_m: g.remaining_m(pose),
            reason: match &g.phase {
                Phase::Failed(reason) => Some(reason.clone()),
                _ => None,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use conav_protocol::grid::OCCUPIED;
    use conav_protocol::EventKind;

    /// A 10 m × 6 m room at 5 cm with a wall up from the floor at x = 5 that leaves 1 m at
    /// the top: from (2, 1) to (8, 1) the way is 2.5 times the straight line.
    fn room() -> MapData {
        let mut grid = OccupancyGrid::new(0.05, 200, 120, [0.0, 0.0, 0.0]);
        for cy in 0..120u32 {
            for cx in 0..200u32 {
                let (x, y) = grid.center_of(cx, cy);
                let border = cx == 0 || cy == 0 || cx == 199 || cy == 119;
                if border || ((x - 5.0).abs() < 0.1 && y < 5.0) {
                    grid.cells[(cy * 200 + cx) as usize] = OCCUPIED;
                }
            }
        }
        MapData {
            grid,
            destinations: Vec::new(),
        }
    }

    fn motion(pose: Pose2, speed_mps: f64) -> Motion {
        Motion {
            pose,
            relocated: false,
            speed_mps,
            held: false,
        }
    }

    /// The events of `seconds` at 50 Hz with the chair at `pose(t, path)` (the path made
    /// last, once there is one).
    fn drive(
        planner: &mut Planner,
        seconds: f64,
        mut pose: impl FnMut(f64, &[[f64; 2]]) -> Pose2,
    ) -> Vec<Event> {
        let mut events = Vec::new();
        planner.command(
            GoalCommand {
                pose: Some(Pose2::new(8.0, 1.0, 0.0)),
                ..GoalCommand::default()
            },
            0.0,
            &mut events,
        );
        let mut path = Vec::new();
        for k in 0..(seconds * 50.0) as usize {
            let t = k as f64 / 50.0;
            // s_global asked for, as the solve stage does every cycle.
            let want = Some(Horizon {
                steps: 25,
                dt_s: 0.1,
                speed_mps: 0.4,
            });
            let out = planner.update(t, motion(pose(t, &path), 0.4), &[], want, &mut events);
            if let Some(p) = out.path {
                path = p.points;
            }
        }
        events
    }

    /// The point `d` metres along `path`.
    fn along(path: &[[f64; 2]], mut d: f64) -> Pose2 {
        for w in path.windows(2) {
            let len = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            if d <= len {
                let f = d / len;
                return Pose2::new(
                    w[0][0] + f * (w[1][0] - w[0][0]),
                    w[0][1] + f * (w[1][1] - w[0][1]),
                    0.0,
                );
            }
            d -= len;
        }
        let end = path.last().copied().unwrap_or([2.0, 1.0]);
        Pose2::new(end[0], end[1], 0.0)
    }

    #[test]
    fn a_way_round_longer_than_the_straight_line_is_progress_and_standing_still_is_not() {
        let map = room();
        let mut planner = Planner::new(GoalConfig::default(), ChairGeometry::default(), &map);
        // At 0.4 m/s along the path: 12 m in 30 s, and the path still 3 m longer than the
        // straight line to the goal at the start.
        let events = drive(&mut planner, 30.0, |t, path| {
            if path.is_empty() {
                Pose2::new(2.0, 1.0, 0.0)
            } else {
                along(path, 0.4 * t)
            }
        });
        let stuck = |e: &[Event]| e.iter().filter(|e| e.kind == EventKind::NoProgress).count();
        assert_eq!(stuck(&events), 0, "{events:?}");
        // Standing at the start, it is said once, 10 s after the goal came.
        let mut planner = Planner::new(GoalConfig::default(), ChairGeometry::default(), &map);
        let events = drive(&mut planner, 30.0, |_, _| Pose2::new(2.0, 1.0, 0.0));
        assert_eq!(stuck(&events), 1, "{events:?}");
        let said = events.iter().find(|e| e.kind == EventKind::NoProgress);
        assert!(
            said.is_some_and(|e| (e.stamp - 10.0).abs() < 0.05),
            "{said:?}"
        );
    }
}
