//! The node: one control cycle, inputs to outputs, time passed in.
//!
//! It knows nothing of Zenoh or of the wall clock: a main loop (a real chair's, the
//! simulator's harness, a replay, a test) hands it this cycle's sensor data and commands
//! and takes back the drive command, the state to publish and the events. Same inputs,
//! same outputs, on any machine at any load: [`crate::record`] checks it bit for bit.
//!
//! The cycle is a pipeline of stages (`stages/`), each with its own state and file, in the
//! order the data flows: health → localise → perceive → plan → arbitrate → solve → guard →
//! report. The guard runs last and on every path.

use conav_protocol::{
    ChairId, Command, Event, EventKind, LocalPlan, Mode, OccupancyGrid, Place, Pose2, PoseEstimate,
    PoseSource, SafetyState, SlamMode, Status, Twist2,
};

use crate::config::NodeConfig;
use crate::cycle::{read_inputs, Inputs, Outputs};
use crate::geometry::point_relative;
use crate::hal::Hal;
use crate::stages::arbitrate::{Arbiter, Intent};
use crate::stages::guard::{clearance, Guard, Watch};
use crate::stages::health::{Health, Verdict};
use crate::stages::localise::Localiser;
use crate::stages::owner::JoystickOwner;
use crate::stages::perceive::Perception;
use crate::stages::perceive::SEEN_BY_CAMERA;
use crate::stages::plan::{MapData, Motion, Phase, Planner};
use crate::stages::report::{self, BelowLidar};
use crate::stages::solve::Controller;
use crate::teleop::RateLimiter;
use conav_protocol::messages::SCAN_MAX_POINTS;

pub struct Node {
    cfg: NodeConfig,
    chair: ChairId,
    cycles: u64,
    map: Option<MapData>,
    map_pending: bool,
    /// While mapping: the operator's marks, and when the built grid is next adopted.
    mapping: Option<(Vec<(String, Pose2)>, f64)>,
    owner: JoystickOwner,
    health: Health,
    localiser: Localiser,
    perception: Perception,
    planner: Option<Planner>,
    arbiter: Arbiter,
    controller: Controller,
    guard: Guard,
    /// The command in force: what the drive was last told.
    command: RateLimiter,
}

impl Node {
    /// A node without a map: manual driving only.
    pub fn new(chair: ChairId, cfg: NodeConfig) -> Self {
        Self::build(chair, cfg, None, Pose2::default())
    }

    /// A node with a map and the chair's initial pose in it: every mode.
    pub fn with_map(chair: ChairId, cfg: NodeConfig, map: MapData, initial_pose: Pose2) -> Self {
        Self::build(chair, cfg, Some(map), initial_pose)
    }

    /// A node that builds its map as it drives (mapping mode): it knows only its initial
    /// pose and `marks` (named destinations an operator set); the grid its own scans build
    /// becomes its map, adopted again every `localise.adopt_grid_s`, so goals can be planned
    /// through the part of the building it has seen.
    pub fn mapping(
        chair: ChairId,
        mut cfg: NodeConfig,
        marks: Vec<(String, Pose2)>,
        initial_pose: Pose2,
    ) -> Self {
        cfg.localise.lidar_odometry = true;
        cfg.localise.build_grid = true;
        let mut node = Self::build(chair, cfg, None, initial_pose);
        node.mapping = Some((marks, f64::NEG_INFINITY));
        node
    }

    fn build(chair: ChairId, cfg: NodeConfig, map: Option<MapData>, map_from_odom: Pose2) -> Self {
        let mut localiser = Localiser::new(cfg.geometry, map_from_odom, cfg.localise);
        if let Some(m) = &map {
            // The grid holds what stands in the chair's height band.
            let o = &cfg.perception.obstacles;
            localiser.localise_in(&m.grid, [o.floor_clearance_m, o.max_height_m]);
        }
        Self {
            chair,
            cycles: 0,
            map_pending: map.is_some(),
            mapping: None,
            owner: JoystickOwner::new(cfg.owner),
            health: Health::new(cfg.health),
            localiser,
            perception: Perception::new(cfg.perception, map.as_ref().map(|m| m.grid.clone())),
            planner: map
                .as_ref()
                .map(|m| Planner::new(cfg.goal, cfg.geometry, m)),
            map,
            arbiter: Arbiter::new(cfg.drive, cfg.blend),
            controller: Controller::new(cfg.control),
            guard: Guard::default(),
            command: RateLimiter::default(),
            cfg,
        }
    }

    /// Runs one cycle.
    pub fn step(&mut self, inputs: Inputs) -> Outputs {
        let now = inputs.now;
        let mut events = Vec::new();
        self.owner.expire(now);
        for command in inputs.commands.iter().cloned() {
            self.take(command, now, &mut events);
        }
        let mut needs = self.arbiter.needs();
        // A silent stick is news when its silence stops something: the chair moving or a
        // goal under way. A resting rider's stalled tablet at a standstill raises nothing.
        let goal_active = self.planner.as_ref().is_some_and(Planner::has_active_goal);
        needs.joystick &= goal_active || self.command.current() != Twist2::default();
        let heard = (inputs.encoders.is_some(), inputs.cloud.is_some());
        if inputs.depth.is_some() {
            self.health.camera_heard(now, &mut events);
        }
        if !inputs.imu.is_empty() {
            self.health.imu_heard(now, &mut events);
        }
        let mut health = self.health.check(now, heard.0, heard.1, needs, &mut events);
        if health.rider_link_lost && self.arbiter.mode() == Mode::Autonomous {
            // The rider's device stopped streaming: the rider may no longer reach its
            // E-STOP, so the chair stops and waits for the goal to be resumed.
            self.guard.latch.hold();
            events.push(EventKind::JoystickTimeout.at(
                now,
                "the rider's input link was lost in autonomous mode: stopped; resume the goal to go on",
            ));
        }
        let (pose, pose_estimate) = self.localise(now, &inputs, &mut events);
        health.localised = !self.localiser.lost();
        if self.localiser.take_jump() {
            self.perception.forget();
            if let Some(p) = self.planner.as_mut() {
                p.forget_sensed();
            }
        }
        let sensed = (inputs.cloud.as_ref(), inputs.depth.as_ref());
        self.perception.update(sensed, &self.localiser, pose, now);
        let held = self.held(&health);
        self.plan(now, pose, held.is_some(), &mut events);
        let intent = self.arbiter.decide(now, &health, &self.guard.latch);
        let solved = self.controller.run(
            now,
            intent,
            pose,
            self.command.current(),
            self.planner.as_mut(),
            self.perception.remembered(),
            &mut events,
        );
        let proposed = match (intent, solved.command) {
            (Intent::Manual(target), _) => {
                self.command
                    .step(target, &self.cfg.drive, self.cfg.period_s)
            }
            (Intent::Track { .. }, Some(c)) => self.command.set(c),
            _ => self.command.halt(),
        };
        let watch = Watch {
            encoders_ok: health.encoders_ok,
            obstacles: self.perception.points_in_base(),
            drops: self.perception.drops_in_base(),
            speed_cap: health.speed_cap,
        };
        let (command, safety) = self.guard.check(
            now,
            proposed,
            watch,
            &self.cfg.geometry,
            &self.cfg.zones,
            &mut events,
        );
        if safety != SafetyState::Clear {
            self.command.set(command);
        }
        if let Some(p) = self.planner.as_mut() {
            let driven_by_plan = matches!(intent, Intent::Track { .. });
            p.guard_stopped(now, driven_by_plan && safety == SafetyState::Stop);
        }
        let waiting = held.or_else(|| self.blocked(safety)).map(str::to_owned);
        let mut out = self.report(inputs, command, safety, solved.local_plan, events, waiting);
        out.pose = pose_estimate;
        out
    }

    /// The localise stage: odometry every cycle; at each revolution, the LiDAR odometry and
    /// the `state/pose` it gives.
    fn localise(
        &mut self,
        now: f64,
        inputs: &Inputs,
        events: &mut Vec<Event>,
    ) -> (Pose2, Option<PoseEstimate>) {
        self.localiser.update(now, inputs.encoders, &inputs.imu);
        let estimate = inputs.cloud.as_ref().map(|cloud| {
            let body = self.cfg.perception.obstacles.self_body;
            let report = self.localiser.register(now, cloud, body, events).cloned();
            PoseEstimate {
                stamp: now,
                frame: "map".into(),
                pose: self.localiser.map_from_base(),
                source: match &report {
                    None => PoseSource::Odometry,
                    Some(r) if r.map_matched => PoseSource::Map,
                    Some(r) if r.trusted => PoseSource::LidarOdometry,
                    Some(_) => PoseSource::OdometryFallback,
                },
                matches: report.as_ref().map_or(0, |r| r.matches as u32),
                degenerate: report.as_ref().map_or(0, |r| r.degenerate as u32),
                map_fit: report.as_ref().and_then(|r| r.map_fit),
                lost: self.localiser.lost(),
                slam: match (&self.mapping, &self.map) {
                    (Some(_), _) => SlamMode::Mapping,
                    (None, Some(_)) => SlamMode::Localisation,
                    (None, None) => SlamMode::Odometry,
                },
            }
        });
        (self.localiser.map_from_base(), estimate)
    }

    /// Routes one command to the stage that owns it.
    fn take(&mut self, command: Command, now: f64, events: &mut Vec<Event>) {
        match command {
            Command::Joy(cmd) => {
                let Some(j) = self.owner.admit(&cmd, now, &self.cfg.drive, events) else {
                    return;
                };
                self.health.joystick_heard(j, now);
                self.arbiter.joystick(j, now);
                self.guard.latch.joystick(j, &self.cfg.drive);
            }
            Command::Estop(e) => events.extend(self.guard.latch.command(e.engaged, now)),
            Command::Mode(m) => {
                if self
                    .arbiter
                    .set_mode(m, self.planner.is_some(), now, events)
                {
                    self.controller.drop_held();
                    if m == Mode::Autonomous {
                        self.health.autonomous_from(now);
                    }
                }
            }
            Command::Goal(g) => match &mut self.planner {
                Some(p) => {
                    // Renewing or resuming a goal is the deliberate command that lets the
                    // plan drive again after an e-stop release; cancelling is not.
                    if !g.cancel {
                        self.guard.latch.resume();
                    }
                    p.command(g, now, events);
                }
                None => events.push(EventKind::ModeRefused.at(now, "goals need a map")),
            },
            Command::InitialPose(p) => self.localiser.set_pose(now, p.pose, events),
            Command::Preferences(prefs) => match &mut self.planner {
                Some(p) => p.set_preferences(prefs),
                None => events.push(EventKind::ModeRefused.at(now, "preferences need a map")),
            },
        }
    }

    /// The plan stage: the goal lifecycle on this cycle's pose and local grid.
    /// `held`: something outside the planner holds the chair, so a goal's lack of
    /// progress is no news.
    fn plan(&mut self, now: f64, pose: Pose2, held: bool, events: &mut Vec<Event>) {
        self.adopt_built_map(now);
        let Some(planner) = &mut self.planner else {
            return;
        };
        let news = self.perception.news();
        let motion = Motion {
            speed_mps: self.command.current().v,
            held,
        };
        planner.update(now, pose, motion, news, events);
        if planner.take_controller_reset() {
            self.controller.reset();
        }
    }

    /// Why the chair is held still this cycle by something outside the planner, in the
    /// words a rider reads: the first of the holds that applies, or None.
    fn held(&self, health: &Verdict) -> Option<&'static str> {
        let mode = self.arbiter.mode();
        let latch = &self.guard.latch;
        let reason = if latch.engaged() {
            "e-stop engaged"
        } else if !health.encoders_ok {
            "the wheel encoders are silent"
        } else if latch.awaiting_neutral() {
            "awaiting neutral after the e-stop: let go of the joystick"
        } else if mode != Mode::Autonomous && health.joystick.is_none() {
            "waiting for the rider's joystick"
        } else if mode == Mode::Manual {
            return None;
        } else if !health.lidar_ok {
            "the LiDAR is silent"
        } else if !health.localised {
            "position lost: set the chair's position on the map"
        } else if latch.awaiting_resume() {
            "stopped: press Resume to go on"
        } else {
            return None;
        };
        Some(reason)
    }

    /// Why plan-driven motion is stopped by what lies ahead, when nothing else holds it.
    fn blocked(&self, safety: SafetyState) -> Option<&'static str> {
        if safety == SafetyState::Stop {
            return Some("stopped: something is very close");
        }
        if self.arbiter.mode() == Mode::Manual {
            return None;
        }
        match self.planner.as_ref().and_then(Planner::phase) {
            Some(Phase::Blocked { .. }) => Some("blocked by an obstacle: looking for a way round"),
            Some(Phase::Failed(_)) => Some("no path to the goal"),
            _ => None,
        }
    }

    /// While mapping, makes the grid built so far the node's map, every
    /// `localise.adopt_grid_s`.
    fn adopt_built_map(&mut self, now: f64) {
        let Some((marks, next)) = &mut self.mapping else {
            return;
        };
        if now < *next {
            return;
        }
        let Some(grid) = self.localiser.built_grid(now) else {
            return;
        };
        *next = now + self.cfg.localise.adopt_grid_s;
        let map = MapData {
            grid,
            destinations: marks.clone(),
        };
        match &mut self.planner {
            Some(p) => p.replace_map(self.cfg.geometry, &map),
            None => self.planner = Some(Planner::new(self.cfg.goal, self.cfg.geometry, &map)),
        }
        self.perception.set_map(map.grid.clone());
        self.map = Some(map);
        self.map_pending = true;
    }

    fn report(
        &mut self,
        inputs: Inputs,
        command: Twist2,
        safety: SafetyState,
        local_plan: Option<LocalPlan>,
        events: Vec<Event>,
        waiting: Option<String>,
    ) -> Outputs {
        self.cycles += 1;
        let eta = if self.arbiter.mode() == Mode::Shared {
            self.controller.eta()
        } else {
            0.0
        };
        self.arbiter.account(eta, self.cfg.period_s);
        let map = std::mem::take(&mut self.map_pending)
            .then(|| {
                self.map.as_ref().map(|m| OccupancyGrid {
                    stamp: inputs.now,
                    ..m.grid.clone()
                })
            })
            .flatten();
        let pose = self.localiser.map_from_base();
        let status = Status {
            stamp: inputs.now,
            chair: self.chair.to_string(),
            mode: self.arbiter.mode(),
            estop: self.guard.latch.engaged(),
            joystick_timeout: self.health.joystick_timed_out(),
            awaiting_neutral: self.guard.latch.awaiting_neutral(),
            awaiting_resume: self.guard.latch.awaiting_resume(),
            joystick_owner: self.owner.holder().map(str::to_owned),
            command,
            cycles: self.cycles,
            pose,
            eta,
            rider_share: self.arbiter.rider_share(),
            goal: self.planner.as_ref().and_then(|p| p.status(pose)),
            solver: self.controller.report().cloned(),
            safety,
            destinations: self
                .planner
                .as_ref()
                .map(|p| p.destinations().iter().map(|(n, _)| n.clone()).collect())
                .unwrap_or_default(),
            waiting,
            places: self
                .planner
                .as_ref()
                .map(|p| {
                    p.destinations()
                        .iter()
                        .map(|(name, pose)| Place {
                            name: name.clone(),
                            pose: *pose,
                        })
                        .collect()
                })
                .unwrap_or_default(),
            footprint_m: Some([self.cfg.geometry.length_m, self.cfg.geometry.width_m]),
            clearance_m: clearance(self.perception.points_in_base(), &self.cfg.geometry),
            devices: Vec::new(),
            cycle: None,
        };
        report::outputs(
            &self.cfg,
            inputs,
            command,
            self.localiser.odom_from_base(),
            self.localiser.twist(),
            status,
            events,
            map,
            self.planner.as_mut().and_then(Planner::take_plan),
            local_plan,
            self.below_lidar(),
        )
    }

    /// What only the camera sees, around the chair now: for the scan (built only when a
    /// revolution completed).
    fn below_lidar(&self) -> BelowLidar {
        let pose = self.localiser.map_from_base();
        let camera_only = self
            .perception
            .remembered()
            .iter()
            .zip(self.perception.seen_by())
            .filter(|(_, by)| **by == SEEN_BY_CAMERA)
            .map(|(p, _)| point_relative(pose, *p))
            .take(SCAN_MAX_POINTS)
            .collect();
        BelowLidar {
            camera: camera_only,
            drops: self
                .perception
                .drops_in_base()
                .iter()
                .copied()
                .take(SCAN_MAX_POINTS)
                .collect(),
        }
    }

    pub fn config(&self) -> &NodeConfig {
        &self.cfg
    }

    pub fn mode(&self) -> Mode {
        self.arbiter.mode()
    }

    /// The pose estimate in `map`.
    pub fn pose(&self) -> Pose2 {
        self.localiser.map_from_base()
    }

    /// The obstacle points the collision monitor watches, in `base_link`.
    pub fn watched_obstacles(&self) -> &[[f64; 2]] {
        self.perception.points_in_base()
    }

    /// The localisation stage, for tools and tests.
    pub fn localiser(&self) -> &Localiser {
        &self.localiser
    }

    /// The planner, when the node has a map.
    pub fn planner(&self) -> Option<&Planner> {
        self.planner.as_ref()
    }

    /// The controller, for tools and fault-injection tests.
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }
}

/// One cycle against real or simulated hardware: read every sensor, step, drive.
pub fn cycle(node: &mut Node, hal: &mut impl Hal, commands: Vec<Command>) -> Outputs {
    let out = node.step(read_inputs(hal, commands));
    hal.send(out.command);
    out
}

#[cfg(test)]
mod tests {
    use conav_protocol::Estop;

    use super::*;
    use crate::hal::EncoderReading;

    fn node() -> Node {
        Node::new(ChairId::new("test").unwrap(), NodeConfig::default())
    }

    /// A cycle at `now` with the wheels at rest and `commands`.
    fn at(now: f64, commands: Vec<Command>) -> Inputs {
        Inputs {
            now,
            encoders: Some(EncoderReading {
                stamp: now,
                left_ticks: 0,
                right_ticks: 0,
            }),
            commands,
            ..Inputs::default()
        }
    }

    fn fwd() -> Command {
        Command::joy(1.0, 0.0)
    }

    #[test]
    fn joystick_drives_then_silence_stops_after_the_timeout() {
        let mut n = node();
        let mut t = 0.0;
        let mut v = 0.0;
        for _ in 0..50 {
            t += 0.02;
            v = n.step(at(t, vec![fwd()])).command.v;
        }
        assert!(v > 0.5, "accelerated to {v}");
        let last_message = t;
        let mut stopped_at = None;
        for _ in 0..100 {
            t += 0.02;
            let out = n.step(at(t, vec![]));
            if out.command.v == 0.0 && stopped_at.is_none() {
                stopped_at = Some(t);
                assert!(out.status.joystick_timeout);
                assert_eq!(out.events[0].kind, EventKind::JoystickTimeout);
            } else if stopped_at.is_some() {
                assert_eq!(out.command.v, 0.0, "no stale command after the stop");
            }
        }
        let waited = stopped_at.expect("stopped") - last_message;
        let timeout = NodeConfig::default().health.joystick_timeout_s;
        assert!(waited > timeout && waited <= timeout + 0.021, "{waited}");
    }

    #[test]
    fn estop_halts_at_once_and_ignores_the_joystick() {
        let mut n = node();
        for k in 1..=50 {
            n.step(at(0.02 * f64::from(k), vec![fwd()]));
        }
        let out = n.step(at(
            1.02,
            vec![fwd(), Command::Estop(Estop { engaged: true })],
        ));
        assert_eq!(out.command, Twist2::default());
        assert!(out.status.estop);
        assert_eq!(out.events.len(), 1);
        for k in 0..20 {
            let out = n.step(at(1.04 + 0.02 * f64::from(k), vec![fwd()]));
            assert_eq!(out.command, Twist2::default());
        }
    }

    #[test]
    fn silent_encoders_stop_the_chair() {
        let mut n = node();
        for k in 1..=50 {
            n.step(at(0.02 * f64::from(k), vec![fwd()]));
        }
        let mut events = Vec::new();
        let mut last = 1.0;
        for k in 51..=120 {
            let inputs = Inputs {
                now: 0.02 * f64::from(k),
                commands: vec![fwd()],
                ..Inputs::default()
            };
            let out = n.step(inputs);
            events.extend(out.events);
            last = out.command.v;
        }
        assert_eq!(last, 0.0);
        let timeouts = events.iter().filter(|e| e.kind == EventKind::SensorTimeout);
        assert_eq!(timeouts.count(), 1);
    }

    #[test]
    fn without_a_map_other_modes_goals_and_preferences_are_refused() {
        let mut n = node();
        let out = n.step(at(0.02, vec![Command::Mode(Mode::Autonomous)]));
        assert_eq!(out.status.mode, Mode::Manual);
        assert_eq!(out.events[0].kind, EventKind::ModeRefused);
        let goal = Command::Goal(conav_protocol::GoalCommand {
            destination: Some("end".into()),
            ..Default::default()
        });
        let out = n.step(at(0.04, vec![goal]));
        assert_eq!(out.events[0].kind, EventKind::ModeRefused);
    }
}
