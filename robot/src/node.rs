//! The node: one control cycle, inputs to outputs, time passed in.
//!
//! It knows nothing of Zenoh or of wall-clock time: the bus (or the simulator's harness,
//! or a test) hands it this cycle's sensor data and commands and takes back the drive
//! command, the state to publish, and the events. Same inputs, same outputs.
//!
//! A cycle: commands → odometry (pose in `map` = initial pose ∘ odometry) → perception
//! (obstacle points, local grid, replanning) → the mode's command (manual: the joystick
//! within limits; shared and autonomous: the MPC on the blended reference, every
//! `mpc.dt_s`) → the safety supervisor (e-stop, watchdogs, stop and slow zones) → drive.

use conav_protocol::{
    ChairId, Command, Event, LocalPlan, Mode, OccupancyGrid, Odometry as OdomMsg, PointCloud,
    Pose2, SafetyState, Scan, Severity, SolverReport, Status, Twist2,
};

use crate::config::NodeConfig;
use crate::hal::{EncoderReading, Hal, ImuSample};
use crate::navigation::{solver_report, MapData, Navigator};
use crate::odometry::{wrap_angle, Odometry};
use crate::perception::obstacles::obstacle_points;
use crate::perception::scan::{project, ScanConfig};
use crate::safety::{event, guard, Gate, Supervisor, EVENT_SAFETY_STOP};
use crate::teleop::{joystick_to_twist, RateLimiter};

/// Event kind raised when a sensor falls silent.
pub const EVENT_SENSOR_TIMEOUT: &str = "sensor_timeout";
/// Event kind raised when a mode cannot be entered.
pub const EVENT_MODE_REFUSED: &str = "mode_refused";
/// Encoders silent this long → stop (s).
const ENCODER_TIMEOUT_S: f64 = 0.2;
/// No LiDAR scan this long → stop in shared and autonomous modes (s).
const LIDAR_TIMEOUT_S: f64 = 0.5;

/// What the node receives in one cycle.
#[derive(Debug, Default)]
pub struct Inputs {
    pub now: f64,
    pub encoders: Option<EncoderReading>,
    pub imu: Vec<ImuSample>,
    pub cloud: Option<PointCloud>,
    pub commands: Vec<Command>,
}

/// What the node produces in one cycle.
#[derive(Debug, Clone)]
pub struct Outputs {
    /// The command the drive must execute now.
    pub command: Twist2,
    pub odom: OdomMsg,
    pub status: Status,
    pub events: Vec<Event>,
    /// The cloud received this cycle, passed on for publishing.
    pub cloud: Option<PointCloud>,
    pub scan: Option<Scan>,
    /// The map, on the first cycle (and whenever it changes).
    pub map: Option<OccupancyGrid>,
    pub global_plan: Option<conav_protocol::GlobalPlan>,
    pub local_plan: Option<LocalPlan>,
}

/// Raises an event when a condition starts, once per episode.
#[derive(Debug, Default, Clone, Copy)]
struct Edge(bool);

impl Edge {
    fn rises(&mut self, now_true: bool) -> bool {
        let rose = now_true && !self.0;
        self.0 = now_true;
        rose
    }
}

pub struct Node {
    cfg: NodeConfig,
    chair: ChairId,
    odometry: Odometry,
    supervisor: Supervisor,
    limiter: RateLimiter,
    scan_cfg: ScanConfig,
    last_encoder_s: Option<f64>,
    encoder_lost: Edge,
    cycles: u64,
    mode: Mode,
    nav: Option<Navigator>,
    map_from_odom: Pose2,
    map_pending: bool,
    last_cloud_s: Option<f64>,
    lidar_lost: Edge,
    obstacles_base: Vec<[f64; 2]>,
    /// Recent poses in `map`, to place each LiDAR point where the chair was when it fired.
    history: std::collections::VecDeque<(f64, Pose2)>,
    /// The MPC's command, held until the next solve, and when it was made.
    mpc_command: Option<(f64, Twist2)>,
    solver: Option<SolverReport>,
    safety_edge: Edge,
    /// η of the last MPC step.
    eta: f64,
}

/// How much pose history is kept for de-skewing (s): more than one LiDAR revolution.
const HISTORY_S: f64 = 0.5;

/// The pose at time `t`, interpolated in the history (clamped to its ends).
fn pose_at(history: &std::collections::VecDeque<(f64, Pose2)>, t: f64) -> Option<Pose2> {
    let (first, last) = (history.front()?, history.back()?);
    if t <= first.0 {
        return Some(first.1);
    }
    if t >= last.0 {
        return Some(last.1);
    }
    let i = history.partition_point(|(s, _)| *s <= t);
    let (t0, a) = history[i - 1];
    let (t1, b) = history[i];
    let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    Some(Pose2::new(
        a.x + f * (b.x - a.x),
        a.y + f * (b.y - a.y),
        wrap_angle(a.theta + f * wrap_angle(b.theta - a.theta)),
    ))
}

/// `a⁻¹ ∘ b`: the pose b seen from a.
fn relative(a: Pose2, b: Pose2) -> Pose2 {
    let (s, c) = a.theta.sin_cos();
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    Pose2::new(
        c * dx + s * dy,
        -s * dx + c * dy,
        wrap_angle(b.theta - a.theta),
    )
}

fn compose(a: Pose2, b: Pose2) -> Pose2 {
    let (s, c) = a.theta.sin_cos();
    Pose2::new(
        a.x + c * b.x - s * b.y,
        a.y + s * b.x + c * b.y,
        wrap_angle(a.theta + b.theta),
    )
}

impl Node {
    /// A node without a map: manual driving only.
    pub fn new(chair: ChairId, cfg: NodeConfig) -> Self {
        Self {
            cfg,
            chair,
            odometry: Odometry::new(cfg.geometry),
            supervisor: Supervisor::new(cfg),
            limiter: RateLimiter::default(),
            scan_cfg: ScanConfig::default(),
            last_encoder_s: None,
            encoder_lost: Edge::default(),
            cycles: 0,
            mode: Mode::Manual,
            nav: None,
            map_from_odom: Pose2::default(),
            map_pending: false,
            last_cloud_s: None,
            lidar_lost: Edge::default(),
            obstacles_base: Vec::new(),
            history: std::collections::VecDeque::new(),
            mpc_command: None,
            solver: None,
            safety_edge: Edge::default(),
            eta: 0.0,
        }
    }

    /// A node with a map and the chair's initial pose in it: every mode.
    pub fn with_map(chair: ChairId, cfg: NodeConfig, map: MapData, initial_pose: Pose2) -> Self {
        let g = cfg.geometry;
        let mut node = Self::new(chair, cfg);
        node.nav = Some(Navigator::new(cfg.nav, map, g.length_m, g.width_m));
        node.map_from_odom = initial_pose;
        node.map_pending = true;
        node
    }

    pub fn config(&self) -> &NodeConfig {
        &self.cfg
    }

    pub fn navigator(&self) -> Option<&Navigator> {
        self.nav.as_ref()
    }

    /// The obstacle points the collision monitor watches, in `base_link`.
    pub fn watched_obstacles(&self) -> &[[f64; 2]] {
        &self.obstacles_base
    }

    pub fn navigator_mut(&mut self) -> Option<&mut Navigator> {
        self.nav.as_mut()
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The pose estimate in `map`.
    pub fn pose(&self) -> Pose2 {
        compose(self.map_from_odom, self.odometry.pose())
    }

    fn set_mode(&mut self, mode: Mode, now: f64, events: &mut Vec<Event>) {
        if mode != Mode::Manual && self.nav.is_none() {
            events.push(event(
                now,
                EVENT_MODE_REFUSED,
                Severity::Warning,
                format!("{mode:?} driving needs a map; staying in manual").to_lowercase(),
            ));
            return;
        }
        if mode != self.mode {
            self.mode = mode;
            self.mpc_command = None;
            if let Some(nav) = &mut self.nav {
                nav.blend.clear();
            }
        }
    }

    /// Runs one cycle.
    pub fn step(&mut self, inputs: Inputs) -> Outputs {
        let now = inputs.now;
        let mut events = Vec::new();
        for cmd in inputs.commands {
            match cmd {
                Command::Joy(j) => {
                    self.supervisor.on_joystick(j, now);
                    if let Some(nav) = &mut self.nav {
                        nav.blend.record(j, now);
                    }
                }
                Command::Estop(e) => events.extend(self.supervisor.on_estop(e.engaged, now)),
                Command::Mode(m) => self.set_mode(m, now, &mut events),
                Command::Goal(g) => {
                    let pose = self.pose();
                    match &mut self.nav {
                        Some(nav) => nav.command(g, now, pose),
                        None => events.push(event(
                            now,
                            EVENT_MODE_REFUSED,
                            Severity::Warning,
                            "goals need a map".into(),
                        )),
                    }
                }
                Command::Preferences(p) => {
                    let pose = self.pose();
                    if let Some(nav) = &mut self.nav {
                        nav.set_preferences(p, now, pose);
                    }
                }
            }
        }

        // Odometry, and the watchdog on the encoders.
        if let Some(enc) = inputs.encoders {
            self.odometry.update(enc, &inputs.imu);
            self.last_encoder_s = Some(now);
        }
        let encoders_fresh = self
            .last_encoder_s
            .is_some_and(|t| now - t <= ENCODER_TIMEOUT_S);
        if self
            .encoder_lost
            .rises(self.last_encoder_s.is_some() && !encoders_fresh)
        {
            events.push(event(
                now,
                EVENT_SENSOR_TIMEOUT,
                Severity::Critical,
                format!("wheel encoders silent for {ENCODER_TIMEOUT_S} s: stopping"),
            ));
        }
        let pose = self.pose();
        self.history.push_back((now, pose));
        while self
            .history
            .front()
            .is_some_and(|(t, _)| now - t > HISTORY_S)
        {
            self.history.pop_front();
        }

        // Perception: each point placed by the pose at its firing time (de-skewing), then
        // seen from where the chair is now.
        if let Some(cloud) = &inputs.cloud {
            let fired = obstacle_points(cloud, &self.cfg.obstacles);
            let points_map: Vec<[f64; 2]> = fired
                .iter()
                .map(|p| {
                    let at = pose_at(&self.history, p[2]).unwrap_or(pose);
                    let q = compose(at, Pose2::new(p[0], p[1], 0.0));
                    [q.x, q.y]
                })
                .collect();
            self.last_cloud_s = Some(now);
            // With a navigator, the supervisor watches what it remembers (it covers the
            // sensor's blind zone near the chair); without, the scan itself.
            let watched = match &mut self.nav {
                Some(nav) => {
                    nav.sense(points_map, pose, now);
                    nav.obstacles().to_vec()
                }
                None => points_map,
            };
            self.obstacles_base = watched
                .iter()
                .map(|p| {
                    let q = relative(pose, Pose2::new(p[0], p[1], 0.0));
                    [q.x, q.y]
                })
                .collect();
        }
        if let Some(nav) = &mut self.nav {
            nav.replan_if_needed(now, pose);
        }
        let lidar_fresh = self
            .last_cloud_s
            .is_some_and(|t| now - t <= LIDAR_TIMEOUT_S);

        // The mode's command, through the supervisor's gate.
        let (gate, watchdog) = self.supervisor.check(now);
        if self.mode != Mode::Autonomous {
            events.extend(watchdog);
        }
        let mut local_plan = None;
        let command = match (self.mode, gate) {
            (_, _) if !encoders_fresh || self.supervisor.estop_engaged() => self.limiter.halt(),
            (Mode::Manual, Gate::Drive(j)) => self
                .limiter
                .step(joystick_to_twist(j, &self.cfg), &self.cfg),
            (Mode::Manual, Gate::Stop) | (Mode::Shared, Gate::Stop) => self.limiter.halt(),
            _ if !lidar_fresh => {
                if self.lidar_lost.rises(true) {
                    events.push(event(
                        now,
                        EVENT_SENSOR_TIMEOUT,
                        Severity::Critical,
                        format!("LiDAR silent for {LIDAR_TIMEOUT_S} s: stopping"),
                    ));
                }
                self.limiter.halt()
            }
            (mode, gate) => {
                self.lidar_lost.rises(false);
                let user = match (mode, gate) {
                    (Mode::Shared, Gate::Drive(j)) => Some(joystick_to_twist(j, &self.cfg)),
                    _ => None,
                };
                let dt = self.cfg.nav.mpc.dt_s;
                let due = self.mpc_command.is_none_or(|(t, _)| now - t >= dt - 1e-9);
                // Shared and autonomous modes are only entered with a map (`set_mode`).
                if let (true, Some(nav)) = (due, self.nav.as_mut()) {
                    let eta = if mode == Mode::Shared {
                        nav.blend.eta(now)
                    } else {
                        0.0
                    };
                    let control = nav.control(now, pose, user, eta, self.limiter.current());
                    self.eta = control.local_plan.as_ref().map_or(eta, |lp| lp.eta);
                    self.solver = control.report.as_ref().map(solver_report);
                    local_plan = control.local_plan;
                    self.mpc_command = control.command.map(|c| (now, c));
                }
                match self.mpc_command {
                    Some((_, c)) => self.limiter.set(c),
                    None => self.limiter.halt(),
                }
            }
        };

        // The collision monitor, independent of the MPC.
        let g = self.cfg.geometry;
        let (command, safety) = guard(
            &self.obstacles_base,
            0.5 * g.length_m,
            0.5 * g.width_m,
            &self.cfg.zones,
            command,
        );
        if safety != SafetyState::Clear {
            self.limiter.set(command);
        }
        if self.safety_edge.rises(safety == SafetyState::Stop) {
            events.push(event(
                now,
                EVENT_SAFETY_STOP,
                Severity::Warning,
                "obstacle in the stop zone: motion toward it stopped".into(),
            ));
        }

        if let Some(nav) = &mut self.nav {
            events.extend(nav.take_events());
        }
        self.cycles += 1;
        let scan = inputs.cloud.as_ref().map(|c| project(c, &self.scan_cfg));
        let map = if std::mem::take(&mut self.map_pending) {
            self.nav.as_ref().map(|n| OccupancyGrid {
                stamp: now,
                ..n.map().grid.clone()
            })
        } else {
            None
        };
        let global_plan = self.nav.as_mut().and_then(Navigator::take_plan);
        let goal = self.nav.as_ref().and_then(|n| n.goal_status(pose));
        Outputs {
            command,
            odom: OdomMsg {
                stamp: now,
                frame: "odom".into(),
                child_frame: "base_link".into(),
                pose: self.odometry.pose(),
                twist: self.odometry.twist(),
            },
            status: Status {
                stamp: now,
                chair: self.chair.to_string(),
                mode: self.mode,
                estop: self.supervisor.estop_engaged(),
                joystick_timeout: self.supervisor.joystick_timed_out(),
                awaiting_neutral: self.supervisor.awaiting_neutral(),
                command,
                cycles: self.cycles,
                pose,
                eta: if self.mode == Mode::Shared {
                    self.eta
                } else {
                    0.0
                },
                goal,
                solver: self.solver.clone(),
                safety,
                destinations: self
                    .nav
                    .as_ref()
                    .map(|n| {
                        n.map()
                            .destinations
                            .iter()
                            .map(|(name, _)| name.clone())
                            .collect()
                    })
                    .unwrap_or_default(),
            },
            events,
            cloud: inputs.cloud,
            scan,
            map,
            global_plan,
            local_plan,
        }
    }
}

/// One cycle against real or simulated hardware: read every sensor, step, drive.
pub fn cycle(node: &mut Node, hal: &mut impl Hal, commands: Vec<Command>) -> Outputs {
    let mut imu = Vec::new();
    hal.take_samples(&mut imu);
    let inputs = Inputs {
        now: hal.now_s(),
        encoders: hal.read(),
        imu,
        cloud: hal.take_cloud(),
        commands,
    };
    let out = node.step(inputs);
    hal.send(out.command);
    out
}

#[cfg(test)]
mod tests {
    use conav_protocol::{Estop, Joystick};

    use super::*;

    fn node() -> Node {
        Node::new(ChairId::new("test").unwrap(), NodeConfig::default())
    }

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

    const FWD: Command = Command::Joy(Joystick {
        forward: 1.0,
        turn: 0.0,
    });

    #[test]
    fn joystick_drives_then_silence_stops_after_the_timeout() {
        let mut n = node();
        let mut t = 0.0;
        let mut v = 0.0;
        for _ in 0..50 {
            t += 0.02;
            v = n.step(at(t, vec![FWD])).command.v;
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
            } else if stopped_at.is_some() {
                assert_eq!(out.command.v, 0.0, "no stale command after the stop");
            }
        }
        let waited = stopped_at.expect("stopped") - last_message;
        let timeout = NodeConfig::default().joystick_timeout_s;
        assert!(waited > timeout && waited <= timeout + 0.021, "{waited}");
    }

    #[test]
    fn estop_halts_at_once_and_ignores_the_joystick() {
        let mut n = node();
        for k in 1..=50 {
            n.step(at(0.02 * f64::from(k), vec![FWD]));
        }
        let out = n.step(at(1.02, vec![FWD, Command::Estop(Estop { engaged: true })]));
        assert_eq!(out.command, Twist2::default());
        assert!(out.status.estop);
        assert_eq!(out.events.len(), 1);
        for k in 0..20 {
            let out = n.step(at(1.04 + 0.02 * f64::from(k), vec![FWD]));
            assert_eq!(out.command, Twist2::default());
        }
    }

    #[test]
    fn silent_encoders_stop_the_chair() {
        let mut n = node();
        for k in 1..=50 {
            n.step(at(0.02 * f64::from(k), vec![FWD]));
        }
        let mut events = Vec::new();
        let mut last = 1.0;
        for k in 51..=120 {
            let inputs = Inputs {
                now: 0.02 * f64::from(k),
                commands: vec![FWD],
                ..Inputs::default()
            };
            let out = n.step(inputs);
            events.extend(out.events);
            last = out.command.v;
        }
        assert_eq!(last, 0.0);
        assert_eq!(
            events
                .iter()
                .filter(|e| e.kind == EVENT_SENSOR_TIMEOUT)
                .count(),
            1
        );
    }

    #[test]
    fn without_a_map_other_modes_are_refused() {
        let mut n = node();
        let out = n.step(at(0.02, vec![Command::Mode(Mode::Autonomous)]));
        assert_eq!(out.status.mode, Mode::Manual);
        assert!(out.events.iter().any(|e| e.kind == EVENT_MODE_REFUSED));
    }
}
