//! The node: one control cycle, inputs to outputs, time passed in.
//!
//! It knows nothing of Zenoh or of the wall clock: a main loop (a real chair's, the
//! simulator's harness, a replay, a test) hands it this cycle's sensor data and commands
//! and takes back the drive command, the state to publish and the events. Same inputs,
//! same outputs, on any machine at any load: [`crate::record`] checks it bit for bit.
//!
//! The cycle is a pipeline of stages (`stages/`), each with its own state and file, each
//! taking the typed results of the stages before it, in the order the data flows: health →
//! latch → localise → perceive → arbitrate → plan → solve → guard → report. The guard runs
//! last and on every path.

use conav_protocol::{ChairId, Command, Event, EventKind, Mode, Place, Pose2, Twist2};

use crate::config::NodeConfig;
use crate::cycle::{read_inputs, Inputs, Outputs};
use crate::hal::Hal;
use crate::slam::closures::Closures;
use crate::stages::arbitrate::Intent;
use crate::stages::guard::Watch;
use crate::stages::health::{Needs, Verdict};
use crate::stages::localise::Localiser;
use crate::stages::plan::{MapData, Planner};
use crate::stages::report::{self, Reporter, Results};
use crate::stages::solve::{Around, Controller};
use crate::stages::Stages;

pub struct Node {
    cfg: NodeConfig,
    stages: Stages,
    reporter: Reporter,
    /// While mapping: the operator's marks, the destinations of the map the chair builds.
    marks: Vec<Place>,
    /// What the last cycle found, for commands answered before the next.
    last: Option<LastCycle>,
}

/// The last cycle's time, watchdogs' verdict and localisation: what a command that arrives
/// before the next cycle is answered from ([`Node::answer`]).
#[derive(Debug, Clone, Copy)]
struct LastCycle {
    now: f64,
    verdict: Verdict,
    localised: bool,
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
        marks: Vec<Place>,
        initial_pose: Pose2,
    ) -> Self {
        cfg.localise.lidar_odometry = true;
        cfg.localise.build_grid = true;
        let mut node = Self::build(chair, cfg, None, initial_pose);
        node.stages.localiser.map_as_it_drives();
        node.marks = marks;
        node
    }

    fn build(chair: ChairId, cfg: NodeConfig, map: Option<MapData>, map_from_odom: Pose2) -> Self {
        let stages = Stages::new(&cfg, map.as_ref(), map_from_odom);
        let mut reporter = Reporter::new(chair, &cfg);
        if let Some(m) = map {
            reporter.publish_map(m.grid);
        }
        Self {
            cfg,
            stages,
            reporter,
            marks: Vec::new(),
            last: None,
        }
    }

    /// Runs one cycle: each stage takes what the stages before it handed on.
    pub fn step(&mut self, inputs: Inputs) -> Outputs {
        let now = inputs.now;
        let mut events = Vec::new();
        self.stages.owner.expire(now);
        let mut keep_blend = None;
        for command in inputs.commands.iter().cloned() {
            if let Command::Rider(session) = &command {
                keep_blend = Some(self.stages.arbiter.set_rider(session));
            }
            self.take(command, now, &mut events);
        }
        let (cfg, s) = (&self.cfg, &mut self.stages);
        let mode = s.arbiter.mode();
        let needs = Needs::of(mode, s.busy());
        let verdict = s.health.observe(&inputs, needs, &mut events);
        let latched = s.latch.check(now, &verdict, mode, &mut events);
        let body = cfg.perception.obstacles.self_body;
        let located = s.localiser.step(&inputs, body, &mut events);
        s.perception.update(&inputs, &s.localiser, &located);
        s.adopt(located.built.as_ref(), &self.marks, cfg);
        let intent = s.arbiter.decide(now, &verdict, latched, located.localised);
        let held = report::held(mode, &verdict, latched, located.localised);
        let planned = s.plan(now, &located, held.is_some(), intent, &mut events);
        // The plan leads the rider: shared mode, their stick alive, a path followed.
        let following = (s.planner.as_ref())
            .is_some_and(|p| matches!(p.phase(), Some(crate::stages::plan::Phase::Following(_))));
        let leads = matches!(intent, Intent::Track { user: Some(_), .. }) && following;
        if let Some(learned) = s.arbiter.led(now, leads) {
            keep_blend = Some(learned);
        }
        let people = s.perception.people_barriers(now);
        let around = Around {
            standing: s.perception.standing(),
            people: &people,
        };
        let solved = (s.controller).run(now, intent, located.pose, &planned, around, &mut events);
        let watch = Watch::of(&s.perception, &verdict, latched);
        let guarded = s.guard.check(now, solved.command, watch, &mut events);
        s.guarded(now, intent, guarded);
        self.last = Some(LastCycle {
            now,
            verdict,
            localised: located.localised,
        });
        let results = Results {
            inputs,
            latched,
            located,
            held,
            planned,
            solved,
            guarded,
            events,
        };
        Outputs {
            keep_blend,
            ..self.reporter.outputs(&self.stages, results)
        }
    }

    /// The drive command that answers `command`, arrived at `now` between two cycles, to be
    /// sent at once rather than at the next cycle: a rider's stick in manual mode (the same
    /// stages as a cycle, from its owner to the guard, on the last cycle's watchdogs and
    /// obstacles), or zero for an e-stop. None for anything else, in shared and autonomous
    /// mode (the MPC answers at its next solve), before the first cycle, or for a stick that
    /// is refused.
    ///
    /// Nothing changes: the caller hands `command` to the next cycle, which takes it as
    /// usual, so a recording of the cycles replays as it ran. The stick is rate-limited from
    /// the command in force over the time since the last cycle, so what the drive hears
    /// stays within one cycle's change of the command the next cycle sends.
    pub fn answer(&self, now: f64, command: &Command) -> Option<Twist2> {
        let last = self.last?;
        let (cfg, s) = (&self.cfg, &self.stages);
        let cmd = match command {
            Command::Estop(e) if e.engaged => return Some(Twist2::default()),
            Command::Joy(cmd) => cmd,
            _ => return None,
        };
        let mut owner = s.owner.clone();
        let joy = owner.admit(cmd, now, &cfg.drive, &mut Vec::new())?;
        let verdict = Verdict {
            joystick: Some(joy),
            rider_link_lost: false,
            ..last.verdict
        };
        let mut latch = s.latch.clone();
        latch.joystick(joy, &cfg.drive);
        let latched = latch.latched();
        let intent = s.arbiter.intent(&verdict, latched, last.localised, 0.0);
        let dt = (now - last.now).clamp(0.0, cfg.period_s);
        let proposed = s.controller.answer(intent, dt)?;
        let watch = Watch::of(&s.perception, &verdict, latched);
        let guarded = s.guard.clone().check(now, proposed, watch, &mut Vec::new());
        Some(guarded.command)
    }

    /// Routes one command to the stage that owns it.
    fn take(&mut self, command: Command, now: f64, events: &mut Vec<Event>) {
        let s = &mut self.stages;
        match command {
            Command::Joy(cmd) => {
                let Some(j) = s.owner.admit(&cmd, now, &self.cfg.drive, events) else {
                    return;
                };
                s.health.joystick_heard(j, now);
                s.arbiter.joystick(j, now);
                s.latch.joystick(j, &self.cfg.drive);
            }
            Command::Estop(e) => events.extend(s.latch.command(e.engaged, now)),
            Command::Mode(m) => {
                if s.arbiter.set_mode(m, s.planner.is_some(), now, events) {
                    s.controller.drop_held();
                    if m == Mode::Autonomous {
                        s.health.autonomous_from(now);
                    }
                }
            }
            Command::Goal(g) => match &mut s.planner {
                Some(p) => {
                    // Renewing or resuming a goal is the deliberate command that lets the
                    // plan drive again after an e-stop release; cancelling is not.
                    if !g.cancel {
                        s.latch.resume();
                    }
                    p.command(g, now, events);
                }
                None => events.push(EventKind::ModeRefused.at(now, "goals need a map")),
            },
            Command::InitialPose(p) => s.localiser.set_pose(now, p.pose, events),
            // Taken in `step`, before the others: its blend is an output.
            Command::Rider(_) => {}
            Command::Preferences(prefs) => match &mut s.planner {
                Some(p) => p.set_preferences(prefs),
                None => events.push(EventKind::ModeRefused.at(now, "preferences need a map")),
            },
        }
    }

    /// The chair's position on its map is not known: it is lost until the localisation's
    /// search of the whole map finds it, or a person sets it (`cmd/initial_pose`). False
    /// where that search cannot run (no map, no LiDAR odometry, or the search off).
    pub fn position_unknown(&mut self) -> bool {
        self.stages.localiser.position_unknown()
    }

    pub fn config(&self) -> &NodeConfig {
        &self.cfg
    }

    pub fn mode(&self) -> Mode {
        self.stages.arbiter.mode()
    }

    /// The pose estimate in `map`.
    pub fn pose(&self) -> Pose2 {
        self.stages.localiser.map_from_base()
    }

    /// The obstacle points the collision monitor watches, in `base_link`.
    pub fn watched_obstacles(&self) -> &[[f64; 2]] {
        self.stages.perception.points_in_base()
    }

    /// The perception stage (the remembered points and who saw each), for tools and tests.
    pub fn perception(&self) -> &crate::stages::perceive::Perception {
        &self.stages.perception
    }

    /// The localisation stage, for tools and tests.
    pub fn localiser(&self) -> &Localiser {
        &self.stages.localiser
    }

    /// The planner, when the node has a map.
    pub fn planner(&self) -> Option<&Planner> {
        self.stages.planner.as_ref()
    }

    /// The controller, for tools and fault-injection tests.
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.stages.controller
    }
}

/// One cycle against real or simulated hardware: read every sensor, step, drive.
pub fn cycle(node: &mut Node, hal: &mut impl Hal, commands: Vec<Command>) -> Outputs {
    let out = node.step(read_inputs(hal, commands));
    hal.send(out.command);
    out
}

/// [`cycle`], with loop closures solved off the cycle by `closures` (a mapping node with
/// `localise.keyframes.off_cycle`): the one ready handed in, the one found handed out.
pub fn cycle_solving(
    node: &mut Node,
    hal: &mut impl Hal,
    commands: Vec<Command>,
    closures: &mut Closures,
) -> Outputs {
    let mut inputs = read_inputs(hal, commands);
    closures.hand_in(&mut inputs);
    let out = node.step(inputs);
    hal.send(out.command);
    closures.take(&out);
    out
}

#[cfg(test)]
mod tests {
    use conav_protocol::{Estop, Twist2};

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
    fn a_stick_between_cycles_is_answered_at_once_as_the_cycles_go_and_changes_nothing() {
        let (mut a, mut b) = (node(), node());
        assert_eq!(a.answer(0.01, &fwd()), None, "no cycle yet");
        let mut t = 0.0;
        let mut going = Twist2::default();
        for _ in 0..50 {
            t += 0.02;
            going = a.step(at(t, vec![fwd()])).command;
            b.step(at(t, vec![fwd()]));
        }
        assert!(going.v > 0.5);
        // Released 5 ms after a cycle: the answer brakes by 5 ms of deceleration.
        let release = Command::joy(0.0, 0.0);
        let answer = a.answer(t + 0.005, &release).expect("answered");
        let brake = a.cfg.drive.max_decel_mps2;
        assert!(
            (going.v - answer.v - brake * 0.005).abs() < 1e-12,
            "{answer:?}"
        );
        // Late in the period it brakes by no more than a cycle's worth.
        let late = a.answer(t + 0.5, &release).unwrap();
        assert!((going.v - late.v - brake * a.cfg.period_s).abs() < 1e-12);
        // The next cycle takes the same command and does what it would have done.
        let next = a.step(at(t + 0.02, vec![release.clone()]));
        let other = b.step(at(t + 0.02, vec![release]));
        assert_eq!(
            crate::fingerprint::fingerprint(&next),
            crate::fingerprint::fingerprint(&other)
        );
        assert!(next.command.v < answer.v && next.command.v >= late.v - 1e-12);
    }

    #[test]
    fn between_cycles_an_estop_is_a_stop_and_a_strangers_stick_or_silent_wheels_drive_nothing() {
        let mut n = node();
        let stick = |source: &str, forward: f64| {
            Command::Joy(conav_protocol::JoyCommand {
                forward,
                turn: 0.0,
                source: Some(source.into()),
                release: false,
            })
        };
        for k in 1..=50 {
            n.step(at(0.02 * f64::from(k), vec![stick("tablet", 1.0)]));
        }
        let t = 1.0 + 0.004;
        assert!(n
            .answer(t, &stick("tablet", 1.0))
            .is_some_and(|c| c.v > 0.5));
        assert_eq!(n.answer(t, &stick("laptop", 0.5)), None, "held by another");
        let estop = Command::Estop(Estop { engaged: true });
        assert_eq!(n.answer(t, &estop), Some(Twist2::default()));
        assert_eq!(n.answer(t, &Command::Estop(Estop { engaged: false })), None);
        assert_eq!(n.answer(t, &Command::Mode(Mode::Manual)), None);
        // The encoders fall silent: the cycles stop the chair, and so does every answer.
        for k in 51..=80 {
            let inputs = Inputs {
                now: 0.02 * f64::from(k),
                commands: vec![stick("tablet", 1.0)],
                ..Inputs::default()
            };
            n.step(inputs);
        }
        assert_eq!(
            n.answer(1.6 + 0.004, &stick("tablet", 1.0)),
            Some(Twist2::default())
        );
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
