//! The usability study, rerun in simulation: simulated participants ([`participant`])
//! drive the real robot node in each mode through the commands the UI sends, and each
//! trial is scored by the study's measures ([`measures`]); [`summary`] makes the table.
//!
//! A trial: the chair at the scenario's start, the participant's goal its `end`
//! destination. In shared and autonomous mode the participant first sends `cmd/mode` and
//! `cmd/goal` (as the tablet does); in every mode the stick streams `cmd/joy` at 20 Hz (as
//! the UI does), at rest when the participant's hand is off it. The trial ends when the
//! chair is within [`REACH_M`] of the end, or after [`TIME_LIMIT_S`] (not reached). The
//! node runs flat out, in process, with whatever `conav sim` runs: no mode is special-cased.

pub mod arms;
pub mod measures;
pub mod participant;
pub mod stats;
pub mod summary;

use std::sync::atomic::{AtomicUsize, Ordering};

use conav_protocol::{
    ChairId, Command, GoalCommand, JoyCommand, Mode, Pose2, RiderBlend, RiderSession,
};
use conav_robot::NodeConfig;

use crate::geometry::{Rect, World};
use crate::harness::{Harness, MapSource};
use crate::rng::Rng;
use crate::scenario::Scenario;
use crate::sim::SimConfig;
use measures::{measure, Measures, Sample};
use participant::{Participant, Person, Role};

/// A trial is reached when the chair's centre is this near the end (m).
pub const REACH_M: f64 = 0.5;
/// A trial that has not reached the end by then is given up (simulated s).
pub const TIME_LIMIT_S: f64 = 240.0;
const STICK_PERIOD_S: f64 = 0.05;
const CLEARANCE_PERIOD_S: f64 = 0.2;

/// The modes the study compares, in the paper's order.
pub const MODES: [Mode; 3] = [Mode::Manual, Mode::Autonomous, Mode::Shared];

/// The name of a mode, as in tables and files.
pub fn mode_name(m: Mode) -> &'static str {
    match m {
        Mode::Manual => "manual",
        Mode::Shared => "shared",
        Mode::Autonomous => "autonomous",
    }
}

/// One configuration of the stack (an arm of the study).
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    pub name: String,
    pub node: NodeConfig,
    pub sim: SimConfig,
}

/// Which trial: participant, mode, repetition, arm; and its seed.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialId {
    pub participant: u32,
    pub mode: Mode,
    pub rep: u32,
    pub arm: usize,
    /// Trials this participant drove before this one (their experience).
    pub order: u32,
}

/// A trial's result: its measures and the trajectory they came from.
#[derive(Debug, Clone)]
pub struct Trial {
    pub id: TrialId,
    pub measures: Measures,
    pub samples: Vec<Sample>,
    /// The participant's blend as the trial left it, where the arm learns it
    /// (`blend.learn.on`): what their next trial starts from.
    pub blend: Option<RiderBlend>,
}

/// The rider id a participant rides as, where the arm learns their blend.
pub fn rider_of(participant: u32) -> String {
    format!("participant-{participant}")
}

/// A study plan: who drives what, in which order.
#[derive(Debug, Clone)]
pub struct Plan {
    pub participants: u32,
    pub reps: u32,
    pub modes: Vec<Mode>,
    pub arms: Vec<Arm>,
    pub seed: u64,
}

impl Plan {
    /// Every trial. Each participant drives the modes in an order rotated by their index
    /// (counterbalanced), each mode's repetitions in a row; the experience counts within an
    /// arm (each arm is a fresh session of the same people).
    pub fn trials(&self) -> Vec<TrialId> {
        let mut out = Vec::new();
        for arm in 0..self.arms.len() {
            for p in 0..self.participants {
                let n = self.modes.len();
                let mut order = 0;
                for k in 0..n {
                    let mode = self.modes[(k + p as usize) % n];
                    for rep in 0..self.reps {
                        out.push(TrialId {
                            participant: p,
                            mode,
                            rep,
                            arm,
                            order,
                        });
                        order += 1;
                    }
                }
            }
        }
        out
    }

    /// The person behind participant `p`: the same in every arm.
    pub fn person(&self, p: u32) -> Person {
        let mut rng = Rng::new(
            self.seed ^ 0x005E_ED0F_9E09_1E00 ^ u64::from(p).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        Person::draw(&mut rng)
    }

    fn trial_seed(&self, id: &TrialId) -> u64 {
        let mode = MODES.iter().position(|m| *m == id.mode).unwrap_or(0) as u64;
        let mut rng = Rng::new(
            self.seed
                ^ (u64::from(id.participant) << 40)
                ^ (mode << 32)
                ^ (u64::from(id.rep) << 16)
                ^ id.arm as u64,
        );
        rng.next_u64()
    }
}

/// Runs one trial; `kept` is the participant's blend from their trial before, where the
/// arm learns it.
pub fn run_trial(
    scenario: &Scenario,
    plan: &Plan,
    id: &TrialId,
    kept: Option<RiderBlend>,
) -> Trial {
    let arm = &plan.arms[id.arm];
    let seed = plan.trial_seed(id);
    let chair = ChairId::new("study").unwrap_or_else(|_| unreachable!("a valid id"));
    let mut harness = Harness::build(
        scenario,
        chair,
        seed,
        arm.sim,
        arm.node,
        MapSource::Given(crate::mapping::surveyed(scenario)),
    );
    let goal = scenario
        .destination("end")
        .or_else(|| scenario.destinations.last().map(|d| d.pose))
        .unwrap_or(scenario.start);
    let role = match id.mode {
        Mode::Manual => Role::Drive,
        Mode::Shared => Role::Supervise,
        Mode::Autonomous => Role::Watch,
    };
    let person = plan.person(id.participant).with_experience(id.order);
    let mut who = Participant::new(
        person,
        role,
        arm.node.geometry,
        arm.node.drive,
        goal,
        seed ^ 0xA5A5,
    );
    let learns = arm.node.blend.learn.on;
    let mut blend = None;
    let mut commands = Vec::new();
    if learns {
        commands.push(Command::Rider(RiderSession {
            rider: rider_of(id.participant),
            reset: false,
            kept,
        }));
    }
    commands.push(Command::Mode(id.mode));
    if id.mode != Mode::Manual {
        commands.push(Command::Goal(GoalCommand {
            pose: Some(goal),
            ..GoalCommand::default()
        }));
    }
    let geometry = arm.node.geometry;
    let mut samples = Vec::new();
    let mut stick = conav_protocol::Joystick::default();
    let (mut next_stick, mut next_clearance) = (0.0, 0.0);
    let mut clearance = None;
    let mut reached = false;
    loop {
        let truth = harness.truth();
        let t = truth.stamp;
        let pose = truth.pose;
        if (pose.x - goal.x).hypot(pose.y - goal.y) < REACH_M {
            reached = true;
        }
        if t >= next_clearance {
            clearance = Some(footprint_clearance(
                harness.sim.world(),
                pose,
                geometry.length_m,
                geometry.width_m,
            ));
            next_clearance = t + CLEARANCE_PERIOD_S;
        }
        if t + 1e-9 >= next_stick {
            stick = who.stick(t, pose, harness.sim.world());
            commands.push(Command::Joy(JoyCommand::from(stick)));
            next_stick += STICK_PERIOD_S;
        }
        let out = harness.step(std::mem::take(&mut commands));
        if let Some((_, b)) = out.keep_blend {
            blend = Some(b);
        }
        let contact = out
            .events
            .iter()
            .any(|e| e.kind == conav_protocol::EventKind::Collision);
        samples.push(Sample {
            t,
            x: pose.x,
            y: pose.y,
            theta: pose.theta,
            forward: stick.forward,
            turn: stick.turn,
            contact,
            clearance_m: clearance,
        });
        if reached || t >= TIME_LIMIT_S {
            break;
        }
    }
    let measures = measure(&samples, arm.node.drive.deadzone, reached);
    Trial {
        id: id.clone(),
        measures,
        samples,
        blend: blend.or(kept).filter(|_| learns),
    }
}

/// The distance from the chair's footprint at `pose` to the nearest solid it could touch
/// (to 1 cm, up to 1 m).
pub fn footprint_clearance(world: &World, pose: Pose2, length: f64, width: f64) -> f64 {
    let rect = Rect::new([pose.x, pose.y], pose.theta, 0.5 * length, 0.5 * width);
    let touches = |margin: f64| {
        let grown = rect.grown(margin);
        world
            .solids
            .iter()
            .filter(|s| s.z_max > 0.02 && s.z_min < 1.5)
            .any(|s| s.overlaps(&grown))
    };
    if touches(0.0) {
        return 0.0;
    }
    if !touches(1.0) {
        return 1.0;
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    while hi - lo > 0.01 {
        let mid = 0.5 * (lo + hi);
        if touches(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    lo
}

/// Runs every trial of `plan` on `jobs` threads, a participant's trials in an arm in order
/// on one; each trial is deterministic for its seed (and the blend its participant's trial
/// before left), so the results are the same whatever `jobs` is. `done` is called after each trial.
pub fn run_all(
    scenario: &Scenario,
    plan: &Plan,
    jobs: usize,
    done: &(dyn Fn(usize, usize) + Sync),
) -> Vec<Trial> {
    let ids = plan.trials();
    // A participant's trials in an arm are one session, driven in order: where the arm
    // learns their blend, each trial starts from what the one before left.
    let mut sessions: Vec<Vec<usize>> = Vec::new();
    for (k, id) in ids.iter().enumerate() {
        match sessions.last_mut() {
            Some(s) if ids[s[0]].arm == id.arm && ids[s[0]].participant == id.participant => {
                s.push(k);
            }
            _ => sessions.push(vec![k]),
        }
    }
    // The survey map is made once, before the threads share it.
    let _ = crate::mapping::surveyed(scenario);
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let results = std::sync::Mutex::new(vec![None::<Trial>; ids.len()]);
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1) {
            s.spawn(|| loop {
                let n = next.fetch_add(1, Ordering::Relaxed);
                let Some(session) = sessions.get(n) else {
                    break;
                };
                let mut kept = None;
                for &k in session {
                    let trial = run_trial(scenario, plan, &ids[k], kept);
                    kept = trial.blend;
                    if let Ok(mut r) = results.lock() {
                        r[k] = Some(trial);
                    }
                    done(finished.fetch_add(1, Ordering::Relaxed) + 1, ids.len());
                }
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .into_iter()
        .flatten()
        .collect()
}
