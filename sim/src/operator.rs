//! A simulated operator who drives the chair by joystick along a route they can see.
//!
//! The person who takes a chair round a building once to map it steers by sight: here that
//! sight is the scenario itself (the simulator's ground truth), on which the operator plans
//! a path with the chair's footprint and a comfort margin and follows it by pure pursuit on
//! the chair's true pose; held by the chair's collision monitor, they back up and aim again.
//! What reaches the robot is only the joystick, in manual mode, as from any rider: the
//! robot learns the building from its sensors alone.

use conav_protocol::{Joystick, Pose2};
use conav_robot::geometry::wrap_angle;
use conav_robot::planning::{plan, Costmap, PlanError};
use conav_robot::{ChairGeometry, DriveLimits};

use crate::raster::rasterize;
use crate::scenario::Scenario;

/// Cell size of the operator's plan over the true solids (m).
const PLAN_RESOLUTION_M: f64 = 0.05;

/// How the operator drives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorConfig {
    /// Clearance kept from walls and furniture beyond the footprint (m).
    pub margin_m: f64,
    /// How far along the path the operator looks (m).
    pub lookahead_m: f64,
    /// Cruising speed (m/s): a careful mapping pace, slow enough for sharp scans.
    pub speed_mps: f64,
    /// Heading error beyond which the operator stops and turns on the spot (rad).
    pub turn_on_spot_rad: f64,
    /// Turn rate per radian of heading error (1/s).
    pub turn_gain: f64,
    /// A leg is done within this distance of its end (m).
    pub arrive_m: f64,
}

impl Default for OperatorConfig {
    fn default() -> Self {
        Self {
            margin_m: 0.08,
            lookahead_m: 0.5,
            speed_mps: 0.45,
            turn_on_spot_rad: 0.7,
            turn_gain: 1.2,
            arrive_m: 0.25,
        }
    }
}

/// The operator's view of the building: its costmap, for planning legs.
pub struct Operator {
    costmap: Costmap,
    cfg: OperatorConfig,
    limits: DriveLimits,
    path: Vec<[f64; 2]>,
    next: usize,
    /// Where the chair was at the last stick, the sticks since it last moved, and the
    /// sticks of backing up still to give.
    last: Option<Pose2>,
    still: usize,
    backing: usize,
    /// Backed up: turning on the spot until facing the path.
    aiming: bool,
}

/// `path` with points added so that none is more than `step` from the next.
fn densified(path: &[[f64; 2]], step: f64) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = path.first().copied().into_iter().collect();
    for w in path.windows(2) {
        let n = ((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) / step)
            .ceil()
            .max(1.0);
        for i in 1..=n as usize {
            let f = i as f64 / n;
            out.push([
                w[0][0] + f * (w[1][0] - w[0][0]),
                w[0][1] + f * (w[1][1] - w[0][1]),
            ]);
        }
    }
    out
}

/// The index of `path`'s point nearest `p`.
fn nearest(path: &[[f64; 2]], p: Pose2) -> usize {
    let d = |q: &[f64; 2]| (q[0] - p.x).hypot(q[1] - p.y);
    (0..path.len())
        .min_by(|&a, &b| d(&path[a]).total_cmp(&d(&path[b])))
        .unwrap_or(0)
}

/// At 20 Hz: held this many sticks (1.5 s), the operator backs up this many (1.5 s), then
/// turns until facing the path within `AIMED_RAD`.
const HELD_STICKS: usize = 30;
const BACK_STICKS: usize = 30;
const BACK_MPS: f64 = 0.2;
const AIMED_RAD: f64 = 0.05;

impl Operator {
    pub fn new(
        scenario: &Scenario,
        geometry: ChairGeometry,
        limits: DriveLimits,
        cfg: OperatorConfig,
    ) -> Self {
        let grid = rasterize(&scenario.world, PLAN_RESOLUTION_M, 0.02, 1.5, 0.5);
        Self {
            costmap: Costmap::new(&grid, geometry.length_m, geometry.width_m, cfg.margin_m),
            cfg,
            limits,
            path: Vec::new(),
            next: 0,
            last: None,
            still: 0,
            backing: 0,
            aiming: false,
        }
    }

    /// Plans the next leg, from where the chair truly is to `to`.
    pub fn head_for(&mut self, from: Pose2, to: Pose2) -> Result<(), PlanError> {
        self.path = plan(&self.costmap, [from.x, from.y], [to.x, to.y], &[])?;
        // A person looks along the way, not at its far corner: the path every 5 cm, so the
        // point they steer for is never past a turn.
        self.path = densified(&self.path, 0.05);
        self.next = 0;
        Ok(())
    }

    /// The stick's deflection for the chair at `truth`, or None once the leg is driven.
    pub fn stick(&mut self, truth: Pose2) -> Option<Joystick> {
        let end = *self.path.last()?;
        let dist = |p: [f64; 2]| (p[0] - truth.x).hypot(p[1] - truth.y);
        if dist(end) < self.cfg.arrive_m {
            self.path.clear();
            return None;
        }
        // Held where they are (by the chair's collision monitor, at a jamb they cut too
        // close), the operator backs up, turns on the spot to face the path, and drives on,
        // as a person does.
        if self.backing > 0 {
            self.backing -= 1;
            return Some(Joystick {
                forward: self.deflection(-BACK_MPS / self.limits.max_speed_mps),
                turn: 0.0,
            });
        }
        let moved = self.last.map_or(f64::INFINITY, |p| {
            (p.x - truth.x).hypot(p.y - truth.y) + 0.3 * wrap_angle(p.theta - truth.theta).abs()
        });
        self.last = Some(truth);
        self.still = if moved < 0.002 { self.still + 1 } else { 0 };
        if self.still >= HELD_STICKS {
            self.still = 0;
            self.backing = BACK_STICKS;
            self.aiming = true;
            // And looks at the path again from where the chair is.
            self.next = nearest(&self.path, truth);
        }
        while self.next + 1 < self.path.len() && dist(self.path[self.next]) < self.cfg.lookahead_m {
            self.next += 1;
        }
        let target = self.path[self.next];
        let bearing = (target[1] - truth.y).atan2(target[0] - truth.x);
        let alpha = wrap_angle(bearing - truth.theta);
        let omega = (self.cfg.turn_gain * alpha).clamp(-0.6, 0.6);
        self.aiming &= alpha.abs() > AIMED_RAD;
        let v = if self.aiming || alpha.abs() > self.cfg.turn_on_spot_rad {
            0.0
        } else {
            self.cfg.speed_mps * (1.0 - 0.6 * alpha.abs() / self.cfg.turn_on_spot_rad)
        };
        Some(Joystick {
            forward: self.deflection(v / self.limits.max_speed_mps),
            turn: self.deflection(omega / self.limits.max_turn_rate_rps),
        })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::resolve;
    use conav_robot::teleop::joystick_to_twist;

    #[test]
    fn the_stick_points_the_chair_down_the_planned_path() {
        let corridor = resolve("corridor").unwrap();
        let (geometry, limits) = (ChairGeometry::default(), DriveLimits::default());
        let mut op = Operator::new(&corridor, geometry, limits, OperatorConfig::default());
        let end = corridor.destination("end").unwrap();
        op.head_for(corridor.start, end).unwrap();
        let stick = op.stick(corridor.start).expect("a leg to drive");
        let twist = joystick_to_twist(stick, &limits);
        assert!(twist.v > 0.1, "drives forward: {twist:?}");
        // Facing the wrong way, the operator turns on the spot first.
        let back = Pose2::new(
            corridor.start.x,
            corridor.start.y,
            corridor.start.theta + 3.0,
        );
        let twist = joystick_to_twist(op.stick(back).unwrap(), &limits);
        assert!(twist.v.abs() < 1e-9 && twist.w.abs() > 0.3, "{twist:?}");
        // At the end, the leg is done.
        assert!(op.stick(end).is_none());
    }
}
