//! Stage 7, solve: the command proposed to the guard, and the command in force.
//!
//! In manual mode it is the rider's stick, rate-limited within the drive's limits; a stop
//! drops it to zero at once. Tracking, it is the shared MPC's, solved once every
//! `mpc.dt_s` and held in between. Each solve tracks the reference the arbiter asked for
//! (the rider's rollout, the plan's s_global from the plan stage, or their blend by η),
//! avoids the nearest remembered obstacle points as barriers, and starts from where the
//! command already in flight will have taken the chair (the drive's latency). A failed
//! solve stops the chair and raises one `solver_fallback` per episode; the held command is
//! always the current plan's, never a stale one.

use conav_protocol::{Event, EventKind, LocalPlan, Pose2, SafetyState, SolverReport, Twist2};
use serde::{Deserialize, Serialize};

use crate::chair::DriveLimits;
use crate::control::mpc::{self, Mpc, MpcConfig, MpcReport, Obstacle};
use crate::control::reference::{blend, user_rollout};
use crate::geometry::wrap_angle;
use crate::stages::arbitrate::Intent;
use crate::stages::guard::Guarded;
use crate::stages::plan::{Horizon, Planned};
use crate::teleop::RateLimiter;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControlConfig {
    pub mpc: MpcConfig,
    /// Speed of the global reference (m/s).
    pub reference_speed_mps: f64,
    /// Obstacle points farther than this from the chair are not given to the MPC (m).
    pub obstacle_reach_m: f64,
    /// Points closer together than this count as one barrier (m).
    pub obstacle_spacing_m: f64,
    /// From command to motion (s): the drive's latency plus part of its motor lag.
    pub actuation_delay_s: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            mpc: MpcConfig {
                chair_radius_m: 0.5,
                margin_m: 0.04,
                v_max: 0.8,
                ..MpcConfig::default()
            },
            reference_speed_mps: 0.6,
            obstacle_reach_m: 3.0,
            obstacle_spacing_m: 0.2,
            actuation_delay_s: 0.2,
        }
    }
}

/// What the controller did this cycle.
#[derive(Debug, Clone, Default)]
pub struct Solved {
    /// The command proposed to the guard.
    pub command: Twist2,
    /// The horizon, when a solve ran this cycle and succeeded.
    pub local_plan: Option<LocalPlan>,
}

/// What one solve tracks: the rider's rollout, the plan's, and the blend between them.
/// What the MPC keeps clear of: the points that stand (in `map`), and the people, each
/// a disk of their body and personal space with their velocity.
#[derive(Debug, Clone, Copy, Default)]
pub struct Around<'a> {
    pub standing: &'a [[f64; 2]],
    pub people: &'a [Obstacle],
}

struct Sources {
    user: Option<Vec<Pose2>>,
    global: Option<Vec<Pose2>>,
    eta: f64,
}

pub struct Controller {
    cfg: ControlConfig,
    drive: DriveLimits,
    period_s: f64,
    /// The command in force: what the drive was last told.
    command: RateLimiter,
    mpc: Mpc,
    /// The last solve's command and when it was made, held until the next.
    held: Option<(f64, Twist2)>,
    report: Option<SolverReport>,
    /// η of the last solve.
    eta: f64,
    failing: bool,
}

impl Controller {
    /// A controller for a drive with `drive`'s limits, run every `period_s`.
    pub fn new(cfg: ControlConfig, drive: DriveLimits, period_s: f64) -> Self {
        Self {
            cfg,
            drive,
            period_s,
            command: RateLimiter::default(),
            mpc: Mpc::new(cfg.mpc),
            held: None,
            report: None,
            eta: 0.0,
            failing: false,
        }
    }

    /// The MPC, for tools and fault-injection tests.
    pub fn mpc_mut(&mut self) -> &mut Mpc {
        &mut self.mpc
    }

    /// Forgets the held command (a mode change): the next cycle solves afresh.
    pub fn drop_held(&mut self) {
        self.held = None;
    }

    /// Forgets the warm start (a new goal or path).
    pub fn reset(&mut self) {
        self.mpc.reset();
    }

    pub fn report(&self) -> Option<&SolverReport> {
        self.report.as_ref()
    }

    pub fn eta(&self) -> f64 {
        self.eta
    }

    /// The command in force: what the drive was last told.
    pub fn in_force(&self) -> Twist2 {
        self.command.current()
    }

    /// A solve is due at `now`: none is held, or the held one is `mpc.dt_s` old.
    fn due(&self, now: f64) -> bool {
        let dt = self.cfg.mpc.dt_s;
        self.held.is_none_or(|(t, _)| now - t >= dt - 1e-9)
    }

    /// What the plan stage is to sample s_global over, when `intent` tracks and a solve is
    /// due at `now`.
    pub fn wants(&self, now: f64, intent: Intent) -> Option<Horizon> {
        (intent.tracks() && self.due(now)).then_some(Horizon {
            steps: self.cfg.mpc.horizon,
            dt_s: self.cfg.mpc.dt_s,
            speed_mps: self.cfg.reference_speed_mps,
        })
    }

    /// The command `intent` asks for: the rider's stick rate-limited, a stop, or the MPC's
    /// on the plan's reference (solved when due, held in between).
    pub fn run(
        &mut self,
        now: f64,
        intent: Intent,
        map_from_base: Pose2,
        planned: &Planned,
        around: Around,
        events: &mut Vec<Event>,
    ) -> Solved {
        if planned.fresh {
            self.mpc.reset();
        }
        let mut local_plan = None;
        let command = match intent {
            Intent::Manual(target) => self.command.step(target, &self.drive, self.period_s),
            Intent::Stop => self.command.halt(),
            Intent::Track { user, eta } => {
                if self.due(now) {
                    let (n, dt) = (self.cfg.mpc.horizon, self.cfg.mpc.dt_s);
                    let sources = Sources {
                        user: user.map(|u| user_rollout(map_from_base, u, n, dt)),
                        global: planned.reference.clone(),
                        eta,
                    };
                    let (command, plan) = self.solve(now, map_from_base, sources, around, events);
                    local_plan = plan;
                    self.held = command.map(|c| (now, c));
                }
                match self.held {
                    Some((_, c)) => self.command.set(c),
                    None => self.command.halt(),
                }
            }
        };
        Solved {
            command,
            local_plan,
        }
    }

    /// The command `intent` asks for `dt_s` after this cycle, without solving and without
    /// changing anything: the rider's stick rate-limited from the command in force, or a
    /// stop. None while tracking: the MPC answers at its next solve.
    pub fn answer(&self, intent: Intent, dt_s: f64) -> Option<Twist2> {
        let mut command = self.command;
        match intent {
            Intent::Manual(target) => Some(command.step(target, &self.drive, dt_s)),
            Intent::Stop => Some(command.halt()),
            Intent::Track { .. } => None,
        }
    }

    /// The guard's verdict: when it changed the command, what it let through is the command
    /// in force.
    pub fn guarded(&mut self, guarded: Guarded) {
        if guarded.safety != SafetyState::Clear {
            self.command.set(guarded.command);
        }
    }

    fn solve(
        &mut self,
        now: f64,
        pose: Pose2,
        sources: Sources,
        around: Around,
        events: &mut Vec<Event>,
    ) -> (Option<Twist2>, Option<LocalPlan>) {
        let Sources { user, global, eta } = sources;
        let (reference, eta) = match (&user, &global) {
            (Some(u), Some(g)) => (blend(u, g, eta), eta),
            (Some(u), None) => (u.clone(), 1.0),
            (None, Some(g)) => (g.clone(), 0.0),
            (None, None) => {
                self.mpc.reset();
                self.eta = eta;
                self.report = None;
                return (None, None);
            }
        };
        self.eta = eta;
        let in_force = self.command.current();
        // Plan from where the chair will be once the command in flight has acted.
        let start = mpc::step(pose, in_force, self.cfg.actuation_delay_s);
        let start = Pose2::new(start.x, start.y, wrap_angle(start.theta));
        let barriers = self.barrier_points(start, around);
        match self.mpc.solve(start, in_force, &reference, &barriers) {
            Ok(sol) => {
                self.failing = false;
                let report = solver_report(&sol.report);
                self.report = Some(report.clone());
                let plan = LocalPlan {
                    stamp: now,
                    frame: "map".into(),
                    eta,
                    predicted: sol.states,
                    reference,
                    user: user.unwrap_or_default(),
                    global: global.unwrap_or_default(),
                    solver: report,
                };
                (Some(sol.command), Some(plan))
            }
            Err(f) => {
                if !std::mem::replace(&mut self.failing, true) {
                    events.push(EventKind::SolverFallback.at(
                        now,
                        format!(
                            "MPC solve failed ({} after {} iterations): braking",
                            f.report.status, f.report.iterations
                        ),
                    ));
                }
                self.report = Some(solver_report(&f.report));
                (None, None)
            }
        }
    }

    /// Obstacle points for the MPC: within reach, nearest first, at most one per spacing.
    fn barrier_points(&self, pose: Pose2, around: Around) -> Vec<Obstacle> {
        let reach = self.cfg.obstacle_reach_m;
        // People first, nearest first, each where they will be when the solve's first
        // step begins (after the actuation delay); a person walking toward the chair
        // counts from farther off, by what the horizon brings them nearer.
        let delay = self.cfg.actuation_delay_s;
        let horizon_s = self.cfg.mpc.horizon as f64 * self.cfg.mpc.dt_s;
        let mut people: Vec<(f64, Obstacle)> = (around.people.iter())
            .map(|o| {
                let at = [o.x + o.vx * delay, o.y + o.vy * delay];
                let speed = o.vx.hypot(o.vy);
                let d = (at[0] - pose.x).hypot(at[1] - pose.y) - o.radius;
                (d, Obstacle::moving(at, o.radius, [o.vx, o.vy]), speed)
            })
            .filter(|(d, _, speed)| *d <= reach + speed * horizon_s)
            .map(|(d, o, _)| (d, o))
            .collect();
        people.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut out: Vec<Obstacle> = people.into_iter().map(|(_, o)| o).collect();
        out.truncate(self.cfg.mpc.max_obstacles / 2);
        let mut near: Vec<(f64, [f64; 2])> = (around.standing)
            .iter()
            .map(|p| ((p[0] - pose.x).hypot(p[1] - pose.y), *p))
            .filter(|(d, _)| *d <= reach)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        let spacing2 = self.cfg.obstacle_spacing_m.powi(2);
        let first = out.len();
        for (_, p) in near {
            if out.len() >= self.cfg.mpc.max_obstacles {
                break;
            }
            if out[first..]
                .iter()
                .all(|o| (o.x - p[0]).powi(2) + (o.y - p[1]).powi(2) > spacing2)
            {
                out.push(Obstacle::point(p[0], p[1]));
            }
        }
        out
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
