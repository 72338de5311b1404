//! A simulated study participant: a person driving a powered chair with a joystick.
//!
//! **What the person sees.** Each glance (5 Hz) casts 121 sight lines over ±100° of the
//! chair's heading, 8 m deep, against everything taller than 2 cm (a person looks down at a
//! whiteboard's foot too); what they saw in the last 3 s stays in mind, fixed to the
//! floor. They know where the end is (they were shown it, as the study's participants
//! were), but not the robot's map, its plan or its estimate, and no recorded path.
//!
//! **How they drive** (manual mode, and whenever they intervene): they look for the way
//! through what they see: of the directions in their field of view, those along which the
//! chair with their comfort clearance on each side fits for three look-aheads (or to the
//! end), the one
//! nearest the end's direction (a little favouring straight on); where none fits, the one
//! that goes farthest. They turn toward it (turn rate = steering gain × heading error,
//! turning on the spot beyond 1 rad), at their preferred speed, slowing when something is
//! nearer ahead than twice their comfort clearance and near the end. The stick value
//! reaches the chair after their reaction delay, with noise (white, per 50 ms) and a
//! tremor (a sinusoid) on both axes. A purely perceptual driver: in a building whose way
//! to the end leaves their sight (a maze, a dead end), it can be misled; the study's
//! corridor and the hall of docs/study.md keep the end's direction open.
//!
//! **Shared mode**: they give the goal, then hold the stick at rest unless they judge the
//! chair's motion wrong: nearer to something than their comfort clearance, heading more
//! than 60° away from the way they would take for 1.5 s (going round an obstacle the other
//! side), or slower than 40 % of their preference for 3 s far from the end. Then they drive as in
//! manual mode for at least 1.5 s. **Autonomous mode**: they give the goal and watch.
//!
//! **Per person** ([`Person::draw`]), from a seed: reaction 0.35 ± 0.08 s [0.15, 0.7],
//! steering gain 1.2 ± 0.25 /s [0.6, 2.0], noise 0.05 ± 0.02 [0, 0.15], tremor amplitude
//! |N(0.03, 0.02)| at U(4, 7) Hz, look-ahead 1.0 ± 0.2 m [0.5, 1.6], comfort clearance
//! 0.25 ± 0.07 m [0.1, 0.45], speed preference 0.55 ± 0.08 of full speed [0.35, 0.8],
//! learning U(0.05, 0.2): each trial already driven scales reaction and noise by
//! (1 − learning) and raises the speed preference by a tenth of that (experience).
//! (normal ± standard deviation, clipped to [min, max].)

use std::collections::VecDeque;

use conav_protocol::{Joystick, Pose2};
use conav_robot::geometry::wrap_angle;
use conav_robot::{ChairGeometry, DriveLimits};

use crate::geometry::World;
use crate::rng::Rng;

/// How a person drives; see the module's notes for the distributions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Person {
    pub reaction_s: f64,
    pub gain: f64,
    pub noise: f64,
    pub tremor: f64,
    pub tremor_hz: f64,
    pub lookahead_m: f64,
    pub comfort_m: f64,
    pub speed: f64,
    pub learning: f64,
}

fn clipped(rng: &mut Rng, mean: f64, sd: f64, lo: f64, hi: f64) -> f64 {
    (mean + rng.gauss(sd)).clamp(lo, hi)
}

impl Person {
    /// A participant drawn from the study's population.
    pub fn draw(rng: &mut Rng) -> Self {
        Self {
            reaction_s: clipped(rng, 0.35, 0.08, 0.15, 0.7),
            gain: clipped(rng, 1.2, 0.25, 0.6, 2.0),
            noise: clipped(rng, 0.05, 0.02, 0.0, 0.15),
            tremor: (0.03 + rng.gauss(0.02)).abs(),
            tremor_hz: 4.0 + 3.0 * rng.uniform(),
            lookahead_m: clipped(rng, 1.0, 0.2, 0.5, 1.6),
            comfort_m: clipped(rng, 0.25, 0.07, 0.1, 0.45),
            speed: clipped(rng, 0.55, 0.08, 0.35, 0.8),
            learning: 0.05 + 0.15 * rng.uniform(),
        }
    }

    /// The same person after `trials` trials.
    pub fn with_experience(self, trials: u32) -> Self {
        let f = (1.0 - self.learning).powi(trials as i32);
        Self {
            reaction_s: self.reaction_s * f,
            noise: self.noise * f,
            speed: (self.speed * (1.0 + 0.1 * (1.0 - f))).min(0.9),
            ..self
        }
    }
}

/// What the person does with the stick in a mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Drives all the way.
    Drive,
    /// Intervenes when the chair's motion seems wrong.
    Supervise,
    /// Watches.
    Watch,
}

const GLANCE_S: f64 = 0.2;
const DECIDE_S: f64 = 0.1;
const RAYS: usize = 121;
const FOV_RAD: f64 = 100.0 * std::f64::consts::PI / 180.0;
const SIGHT_M: f64 = 8.0;
/// The least room a person leaves on each side when squeezing by (m): what a careful
/// rider keeps from a whiteboard's foot.
const SQUEEZE_M: f64 = 0.12;
/// How long what was seen stays in mind (s).
const MEMORY_S: f64 = 3.0;

/// A participant in one trial.
pub struct Participant {
    person: Person,
    role: Role,
    geometry: ChairGeometry,
    limits: DriveLimits,
    goal: Pose2,
    rng: Rng,
    next_glance: f64,
    /// What the glances of the last few seconds hit, on the floor: (when, point).
    seen: VecDeque<(f64, [f64; 2])>,
    /// Decisions waiting for the reaction delay: (when made, stick).
    pending: VecDeque<(f64, Joystick)>,
    /// The decision the hand carries out now (the last one a reaction time old).
    held: Joystick,
    last_pose: Option<(f64, Pose2)>,
    speed_mps: f64,
    /// The way the person would take, relative to the chair's heading (rad).
    way_rad: f64,
    wrong_way_since: Option<f64>,
    slow_since: Option<f64>,
    /// Since when the chair has not moved under a pushed stick.
    stuck_since: Option<f64>,
    next_decision: f64,
    decision: Joystick,
    /// Backing away from being stuck, until then, turning this way (+1 left).
    backing: Option<(f64, f64)>,
    intervening_until: f64,
    /// Whether the stick is in the person's hand (beyond rest) this moment.
    pub intervening: bool,
}

impl Participant {
    pub fn new(
        person: Person,
        role: Role,
        geometry: ChairGeometry,
        limits: DriveLimits,
        goal: Pose2,
        seed: u64,
    ) -> Self {
        Self {
            person,
            role,
            geometry,
            limits,
            goal,
            rng: Rng::new(seed),
            next_glance: 0.0,
            seen: VecDeque::new(),
            pending: VecDeque::new(),
            held: Joystick::default(),
            last_pose: None,
            speed_mps: 0.0,
            way_rad: 0.0,
            wrong_way_since: None,
            slow_since: None,
            stuck_since: None,
            next_decision: 0.0,
            decision: Joystick::default(),
            backing: None,
            intervening_until: f64::NEG_INFINITY,
            intervening: false,
        }
    }

    /// The stick at time `t` with the chair truly at `pose`, in `world` (what the person
    /// sees): call at the stick's rate (20 Hz).
    pub fn stick(&mut self, t: f64, pose: Pose2, world: &World) -> Joystick {
        if let Some((t0, p0)) = self.last_pose {
            let dt = t - t0;
            if dt > 0.0 {
                self.speed_mps = (pose.x - p0.x).hypot(pose.y - p0.y) / dt;
            }
        }
        self.last_pose = Some((t, pose));
        if t >= self.next_glance {
            self.glance(t, pose, world);
            self.next_glance = t + GLANCE_S;
        }
        let own = self
            .unstick(t, pose)
            .unwrap_or_else(|| self.decide(t, pose));
        let hands_on = match self.role {
            Role::Drive => true,
            Role::Watch => false,
            Role::Supervise => {
                if self.judges_wrong(t, pose) {
                    self.intervening_until = t + 1.5;
                }
                t < self.intervening_until
            }
        };
        self.intervening = hands_on;
        let decided = if hands_on { own } else { Joystick::default() };
        self.pending.push_back((t, decided));
        // What reaches the stick now is what was decided a reaction time ago.
        while let Some(&(made, joy)) = self.pending.front() {
            if made + self.person.reaction_s <= t + 1e-9 {
                self.held = joy;
                self.pending.pop_front();
            } else {
                break;
            }
        }
        let out = self.held;
        if out == Joystick::default() {
            return out;
        }
        let tremor = self.person.tremor * (std::f64::consts::TAU * self.person.tremor_hz * t).sin();
        let noise = self.person.noise;
        Joystick {
            forward: (out.forward + tremor + self.rng.gauss(noise)).clamp(-1.0, 1.0),
            turn: (out.turn + tremor + self.rng.gauss(noise)).clamp(-1.0, 1.0),
        }
    }

    fn glance(&mut self, t: f64, pose: Pose2, world: &World) {
        while self
            .seen
            .front()
            .is_some_and(|(when, _)| t - when > MEMORY_S)
        {
            self.seen.pop_front();
        }
        let origin = [pose.x, pose.y];
        let mut spans = Vec::new();
        for k in 0..RAYS {
            let a = pose.theta - FOV_RAD + 2.0 * FOV_RAD * k as f64 / (RAYS - 1) as f64;
            let dir = [a.cos(), a.sin()];
            let mut d = SIGHT_M;
            for s in world
                .solids
                .iter()
                .filter(|s| s.z_max > 0.02 && s.z_min < 1.5)
            {
                spans.clear();
                s.ray_intervals(origin, dir, &mut spans);
                for &(t_in, _) in &spans {
                    if t_in >= 0.0 && t_in < d {
                        d = t_in;
                    }
                }
            }
            if d < SIGHT_M {
                self.seen
                    .push_back((t, [origin[0] + d * dir[0], origin[1] + d * dir[1]]));
            }
        }
    }

    /// How far the chair, with `half` on each side, goes along `a` (relative to the
    /// heading) before something seen is in the way, up to `reach`.
    fn free_along(&self, pose: Pose2, a: f64, half: f64, reach: f64) -> f64 {
        free_among(
            &self.relative(pose, f64::INFINITY),
            pose.theta + a,
            half,
            reach,
        )
    }

    /// What was seen, relative to the chair's centre, within `radius`.
    fn relative(&self, pose: Pose2, radius: f64) -> Vec<[f64; 2]> {
        self.seen
            .iter()
            .map(|(_, p)| [p[0] - pose.x, p[1] - pose.y])
            .filter(|d| d[0] * d[0] + d[1] * d[1] < radius * radius)
            .collect()
    }

    /// The person's own stick for where the chair is (before the reaction delay), decided
    /// anew ten times a second.
    fn decide(&mut self, t: f64, pose: Pose2) -> Joystick {
        if t < self.next_decision {
            return self.decision;
        }
        self.next_decision = t + DECIDE_S;
        self.decision = self.choose(pose);
        self.decision
    }

    fn choose(&mut self, pose: Pose2) -> Joystick {
        let to_goal = (self.goal.x - pose.x).hypot(self.goal.y - pose.y);
        if to_goal < 0.3 {
            return Joystick::default();
        }
        let goal_rel = wrap_angle((self.goal.y - pose.y).atan2(self.goal.x - pose.x) - pose.theta);
        let w = 0.5 * self.geometry.width_m;
        let reach = (3.0 * self.person.lookahead_m).min(to_goal + 0.3);
        // Of the directions where the chair fits with their comfort clearance, the nearest
        // the end's; where none does, with half of it over a shorter way, then squeezing
        // by; where nothing fits at all, the direction that goes farthest.
        let comfort = self.person.comfort_m;
        let tries = [
            (w + comfort, reach),
            (w + (0.5 * comfort).max(SQUEEZE_M), reach.min(2.0)),
            (w + SQUEEZE_M, reach.min(1.2)),
        ];
        let near = Around::of(&self.relative(pose, reach + w + comfort.max(SQUEEZE_M)));
        let mut chosen = None;
        let mut farthest = (0.0, f64::NEG_INFINITY);
        for (half, reach) in tries {
            let mut best: Option<(f64, f64)> = None;
            for k in 0..RAYS {
                let a = -FOV_RAD + 2.0 * FOV_RAD * k as f64 / (RAYS - 1) as f64;
                let free = near.free(pose.theta + a, half, reach);
                if free > farthest.1 {
                    farthest = (a, free);
                }
                if free >= reach - 1e-9 {
                    let score = wrap_angle(a - goal_rel).abs() + 0.2 * a.abs();
                    if best.is_none_or(|(_, s)| score < s) {
                        best = Some((a, score));
                    }
                }
            }
            if let Some((a, _)) = best {
                chosen = Some(a);
                break;
            }
        }
        let alpha = chosen.unwrap_or(farthest.0);
        self.way_rad = alpha;
        let max_w = self.limits.max_turn_rate_rps;
        let omega = (self.person.gain * alpha).clamp(-0.7 * max_w, 0.7 * max_w);
        let mut v = if alpha.abs() > 1.0 {
            0.0
        } else {
            self.person.speed * self.limits.max_speed_mps * (1.0 - 0.7 * alpha.abs())
        };
        let ahead = self.free_along(pose, 0.0, 0.5 * self.geometry.width_m, SIGHT_M);
        let comfort = self.person.comfort_m + 0.5 * self.geometry.length_m;
        v *= ((ahead - comfort) / (2.0 * comfort)).clamp(0.15, 1.0);
        v *= (to_goal / 1.5).clamp(0.3, 1.0);
        Joystick {
            forward: self.deflection(v / self.limits.max_speed_mps),
            turn: self.deflection(omega / max_w),
        }
    }

    /// A chair that does not move under a pushed stick for 1.5 s (the robot's collision
    /// monitor holds it short of something): the person backs off for 1.5 s, turning
    /// toward the side with more room, then tries again.
    fn unstick(&mut self, t: f64, pose: Pose2) -> Option<Joystick> {
        if let Some((until, side)) = self.backing {
            if t < until {
                return Some(Joystick {
                    forward: -0.3,
                    turn: 0.5 * side,
                });
            }
            self.backing = None;
            self.stuck_since = None;
        }
        let pushing = self.held.forward > 0.2;
        self.stuck_since = if pushing && self.speed_mps < 0.02 {
            self.stuck_since.or(Some(t))
        } else {
            None
        };
        if self.stuck_since.is_some_and(|s| t - s > 1.5) {
            let w = 0.5 * self.geometry.width_m;
            let room = |sign: f64| self.free_along(pose, sign * 0.8, w, SIGHT_M);
            // Backing up with the stick turned one way swings the front the other way.
            let side = if room(1.0) >= room(-1.0) { -1.0 } else { 1.0 };
            self.backing = Some((t + 1.5, side));
            return Some(Joystick {
                forward: -0.3,
                turn: 0.5 * side,
            });
        }
        None
    }

    /// In shared mode: does the chair's motion look wrong to the person?
    fn judges_wrong(&mut self, t: f64, pose: Pose2) -> bool {
        let to_goal = (self.goal.x - pose.x).hypot(self.goal.y - pose.y);
        if to_goal < 1.0 {
            return false;
        }
        // What was seen, relative to the chair, once for the three looks.
        let seen = self.relative(pose, f64::INFINITY);
        let front = free_among(&seen, pose.theta, 0.5 * self.geometry.width_m, SIGHT_M)
            - 0.5 * self.geometry.length_m;
        let side = [-1.0f64, 1.0]
            .iter()
            .map(|sign| {
                free_among(
                    &seen,
                    pose.theta + sign * std::f64::consts::FRAC_PI_2,
                    0.5 * self.geometry.length_m,
                    SIGHT_M,
                )
            })
            .fold(SIGHT_M, f64::min)
            - 0.5 * self.geometry.width_m;
        let too_close = self.speed_mps > 0.05
            && (front < self.person.comfort_m || side < 0.5 * self.person.comfort_m);
        let wrong_way = self.speed_mps > 0.1 && self.way_rad.abs() > 60f64.to_radians();
        self.wrong_way_since = if wrong_way {
            self.wrong_way_since.or(Some(t))
        } else {
            None
        };
        let slow =
            self.speed_mps < 0.4 * self.person.speed * self.limits.max_speed_mps && to_goal > 2.0;
        self.slow_since = if slow {
            self.slow_since.or(Some(t))
        } else {
            None
        };
        too_close
            || self.wrong_way_since.is_some_and(|s| t - s > 1.5)
            || self.slow_since.is_some_and(|s| t - s > 3.0)
    }

    /// The deflection that gives `fraction` of full scale past the deadzone.
    fn deflection(&self, fraction: f64) -> f64 {
        if fraction.abs() < 1e-3 {
            return 0.0;
        }
        let dz = self.limits.deadzone;
        fraction.signum() * (dz + (1.0 - dz) * fraction.abs().min(1.0))
    }
}

/// How far along `heading` a body `half` wide on each side goes before one of `points`
/// (relative to it) is in the way, up to `reach`.
fn free_among(points: &[[f64; 2]], heading: f64, half: f64, reach: f64) -> f64 {
    let (s, c) = heading.sin_cos();
    points
        .iter()
        .fold(reach, |free, d| in_the_way(d, [s, c], half, free))
}

/// `free`, or less where the point `d` (relative to the body) is in the way along the
/// heading whose (sin, cos) is `sc`.
#[inline]
fn in_the_way(d: &[f64; 2], [s, c]: [f64; 2], half: f64, free: f64) -> f64 {
    let along = c * d[0] + s * d[1];
    let across = -s * d[0] + c * d[1];
    if along > 0.0 && along < free && across.abs() < half {
        along
    } else {
        free
    }
}

/// Points around the chair, arranged for many [`free_among`] questions at once (a decision
/// asks 363): those within `CLOSE_M` of the centre, and the rest by bearing, so that a
/// question looks only at the bearings from which a point can be in its way. The answers
/// are `free_among`'s to the bit: the least distance along is the same whatever the order.
struct Around {
    close: Vec<[f64; 2]>,
    /// (bearing, point), by bearing in [−π, π].
    far: Vec<(f64, [f64; 2])>,
}

impl Around {
    const CLOSE_M: f64 = 1.5;

    fn of(points: &[[f64; 2]]) -> Self {
        let (mut close, mut far) = (Vec::new(), Vec::new());
        for d in points {
            if d[0] * d[0] + d[1] * d[1] < Self::CLOSE_M * Self::CLOSE_M {
                close.push(*d);
            } else {
                far.push((d[1].atan2(d[0]), *d));
            }
        }
        far.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self { close, far }
    }

    /// `free_among(points, heading, half, reach)`.
    fn free(&self, heading: f64, half: f64, reach: f64) -> f64 {
        use std::f64::consts::{PI, TAU};
        let sc = {
            let (s, c) = heading.sin_cos();
            [s, c]
        };
        let mut free = self
            .close
            .iter()
            .fold(reach, |free, d| in_the_way(d, sc, half, free));
        let mut look = |from: f64, to: f64| {
            let lo = self.far.partition_point(|(b, _)| *b < from);
            let hi = self.far.partition_point(|(b, _)| *b <= to);
            for (_, d) in &self.far[lo..hi.max(lo)] {
                free = in_the_way(d, sc, half, free);
            }
        };
        // A point r ≥ CLOSE_M out is ahead within `half` across only if its bearing is
        // within asin(half / r) of the heading; the margin is far above the rounding.
        if half >= Self::CLOSE_M {
            look(-PI, PI);
        } else {
            let spread = (half / Self::CLOSE_M).asin() + 1e-6;
            let h = wrap_angle(heading);
            let (from, to) = (h - spread, h + spread);
            if from < -PI {
                look(from + TAU, PI);
                look(-PI, to);
            } else if to > PI {
                look(from, PI);
                look(-PI, to - TAU);
            } else {
                look(from, to);
            }
        }
        free
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arranged_points_answer_as_the_plain_walk_does_to_the_bit() {
        let mut rng = Rng::new(7);
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.uniform();
        for _ in 0..40 {
            // A corridor's walls, a few loose points, some right beside the chair.
            let mut points: Vec<[f64; 2]> = (0..300)
                .map(|i| {
                    let x = -6.0 + 0.04 * i as f64;
                    [x, if i % 2 == 0 { 0.75 } else { -0.75 }]
                })
                .collect();
            for _ in 0..200 {
                points.push([u(-8.0, 8.0), u(-8.0, 8.0)]);
            }
            for _ in 0..20 {
                points.push([u(-1.6, 1.6), u(-1.6, 1.6)]);
            }
            let around = Around::of(&points);
            for _ in 0..200 {
                let heading = u(-12.0, 12.0);
                let half = u(0.05, 2.0);
                let reach = u(0.5, 9.0);
                assert_eq!(
                    around.free(heading, half, reach).to_bits(),
                    free_among(&points, heading, half, reach).to_bits(),
                    "heading {heading}, half {half}, reach {reach}"
                );
            }
        }
    }
}
