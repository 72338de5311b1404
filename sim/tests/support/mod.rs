//! What the scenario tests share: scripted commands and a run loop.
#![allow(dead_code)]

use conav_protocol::{
    ChairId, Command, Estop, Event, EventKind, GoalCommand, GoalState, JoyCommand, Joystick, Mode,
    Pose2,
};
use conav_robot::planning::floors;
use conav_robot::stages::plan::MapData;
use conav_robot::Outputs;
use conav_sim::floor_plan::{self, FloorPlan};
use conav_sim::scenario::Scenario;
use conav_sim::Harness;

/// Commands at given simulated times, and joystick streams at 20 Hz, as a rider or the UI
/// would send them.
#[derive(Debug, Clone, Default)]
pub struct Script {
    once: Vec<(f64, Command)>,
    /// From, to, deflection, source: the stick held, sampled at 20 Hz.
    streams: Vec<(f64, f64, Joystick, Option<String>)>,
}

/// The joystick's sample period when streaming (s).
pub const JOY_PERIOD_S: f64 = 0.05;

impl Script {
    pub fn new() -> Self {
        Self::default()
    }

    /// `command` once, in the cycle that covers `t`.
    pub fn at(mut self, t: f64, command: Command) -> Self {
        self.once.push((t, command));
        self
    }

    /// The stick held at (forward, turn) from `from` to `to`, sent at 20 Hz.
    pub fn joy(mut self, from: f64, to: f64, forward: f64, turn: f64) -> Self {
        self.streams
            .push((from, to, Joystick { forward, turn }, None));
        self
    }

    /// The same from a named input source.
    pub fn joy_from(mut self, source: &str, from: f64, to: f64, forward: f64, turn: f64) -> Self {
        let stick = Joystick { forward, turn };
        self.streams
            .push((from, to, stick, Some(source.to_owned())));
        self
    }

    /// The commands due in the cycle [t, t + period).
    pub fn due(&self, t: f64, period: f64) -> Vec<Command> {
        let within = |s: f64| s >= t - 1e-9 && s < t + period - 1e-9;
        let mut out: Vec<Command> = self
            .once
            .iter()
            .filter(|(s, _)| within(*s))
            .map(|(_, c)| c.clone())
            .collect();
        for (from, to, joy, source) in &self.streams {
            // The first 20 Hz tick at or after t.
            let k = ((t - from) / JOY_PERIOD_S).ceil().max(0.0);
            let tick = from + k * JOY_PERIOD_S;
            if tick < *to - 1e-9 && within(tick) {
                out.push(Command::Joy(JoyCommand {
                    source: source.clone(),
                    ..(*joy).into()
                }));
            }
        }
        out
    }
}

pub fn goto(destination: &str) -> Command {
    Command::Goal(GoalCommand {
        destination: Some(destination.into()),
        ..GoalCommand::default()
    })
}

pub fn estop(engaged: bool) -> Command {
    Command::Estop(Estop { engaged })
}

/// Resume the goal (after an e-stop release or a hold).
pub fn resume() -> Command {
    Command::Goal(GoalCommand {
        resume: true,
        ..GoalCommand::default()
    })
}

pub fn mode(m: Mode) -> Command {
    Command::Mode(m)
}

pub fn chair(name: &str) -> ChairId {
    ChairId::new(name).expect("a valid chair id")
}

/// What a run saw.
#[derive(Debug, Default)]
pub struct Run {
    pub events: Vec<Event>,
    /// (time, true pose) per cycle.
    pub trail: Vec<(f64, Pose2)>,
    /// When `done` said so, if it did.
    pub done_at: Option<f64>,
    /// The first global plan published, and how many were.
    pub plan: Vec<[f64; 2]>,
    pub plans: usize,
    /// Every global plan published, with its time.
    pub paths: Vec<(f64, Vec<[f64; 2]>)>,
    /// The largest η the status showed, with its time.
    pub etas: Vec<(f64, f64)>,
}

impl Run {
    pub fn kinds(&self) -> Vec<EventKind> {
        self.events.iter().map(|e| e.kind).collect()
    }

    pub fn count(&self, kind: EventKind) -> usize {
        self.events.iter().filter(|e| e.kind == kind).count()
    }

    /// The events of `kind`, in order.
    pub fn events_of(&self, kind: EventKind) -> Vec<&Event> {
        self.events.iter().filter(|e| e.kind == kind).collect()
    }

    pub fn collisions(&self) -> Vec<&Event> {
        self.events_of(EventKind::Collision)
    }

    /// The path in force at time `t`: the last published at or before it.
    pub fn path_at(&self, t: f64) -> &[[f64; 2]] {
        let i = self.paths.partition_point(|(s, _)| *s <= t);
        self.paths
            .get(i.saturating_sub(1))
            .map_or(&self.plan[..], |(_, p)| &p[..])
    }

    /// The true pose at time `t` (the last cycle before it).
    pub fn at(&self, t: f64) -> Pose2 {
        let i = self.trail.partition_point(|(s, _)| *s <= t);
        self.trail[i.saturating_sub(1).min(self.trail.len() - 1)].1
    }
}

/// Steps `h` under `script` until `done` or `limit_s` of simulated time.
pub fn run(
    h: &mut Harness,
    script: &Script,
    limit_s: f64,
    mut done: impl FnMut(&Outputs) -> bool,
) -> Run {
    let mut r = Run::default();
    let period = h.period_s();
    while h.sim.time_s() < limit_s - 1e-9 {
        let t = h.sim.time_s();
        let out = h.step(script.due(t, period));
        r.events.extend(out.events.iter().cloned());
        r.trail.push((t, h.truth().pose));
        r.etas.push((t, out.status.eta));
        if let Some(p) = &out.global_plan {
            if r.plans == 0 {
                r.plan.clone_from(&p.points);
            }
            r.plans += 1;
            r.paths.push((t, p.points.clone()));
        }
        if done(&out) {
            r.done_at = Some(t);
            break;
        }
    }
    r
}

/// True once the goal is reached.
pub fn reached(out: &Outputs) -> bool {
    out.status
        .goal
        .as_ref()
        .is_some_and(|g| g.state == GoalState::Reached)
}

/// Signed distance of `p` from the polyline (> 0: left of the direction of travel).
pub fn offset_from(path: &[[f64; 2]], p: Pose2) -> f64 {
    let mut best = (f64::INFINITY, 0.0);
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let len2 = d[0] * d[0] + d[1] * d[1];
        let t = (((p.x - a[0]) * d[0] + (p.y - a[1]) * d[1]) / len2).clamp(0.0, 1.0);
        let q = [a[0] + t * d[0], a[1] + t * d[1]];
        let dist = (p.x - q[0]).hypot(p.y - q[1]);
        if dist < best.0 {
            let side = d[0] * (p.y - a[1]) - d[1] * (p.x - a[0]);
            best = (dist, dist * side.signum());
        }
    }
    best.1
}

/// The largest true speed between `from` and `to`.
pub fn top_speed(speeds: &[(f64, f64)], from: f64, to: f64) -> f64 {
    speeds
        .iter()
        .filter(|(t, _)| (from..to).contains(t))
        .map(|(_, v)| v.abs())
        .fold(0.0, f64::max)
}

/// Runs `script` to `until_s`, recording the true speed each cycle.
pub fn speeds(h: &mut Harness, script: &Script, until_s: f64) -> (Run, Vec<(f64, f64)>) {
    let mut all = Run::default();
    let mut v = Vec::new();
    while h.sim.time_s() < until_s - 1e-9 {
        let r = run(h, script, h.sim.time_s() + 0.02, |_| false);
        v.push((h.sim.time_s(), h.truth().twist.v));
        all.events.extend(r.events);
    }
    (all, v)
}

/// A bare hall of `length` × `width` m inside its walls, at 5 cm, named `name`: the world
/// made from its plan, and the plan as the robot's map, with `start` 1.5 m and `end` 2 m
/// from its ends, midway across.
pub fn hall(name: &str, length: f64, width: f64) -> (Scenario, MapData) {
    let place = |name: &str, x: f64| conav_protocol::Place {
        name: name.into(),
        pose: Pose2::new(x, width / 2.0, 0.0),
    };
    let places = vec![place("start", 1.5), place("end", length - 2.0)];
    let grid = floors::hall(length, width);
    let plan = FloorPlan {
        name: name.into(),
        source: format!("the tests' hall ({name})"),
        wall_height_m: 2.0,
        start: None,
        places: places.clone(),
    };
    let scenario = floor_plan::scenario(&grid, plan).expect("the hall");
    (
        scenario,
        MapData {
            grid,
            destinations: places,
        },
    )
}
