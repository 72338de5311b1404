//! A simulated operator who drives the chair by joystick along a route they can see.
//!
//! The person who takes a chair round a building once to map it steers by sight: here that
//! sight is the scenario itself (the simulator's ground truth), on which the operator plans
//! a path with the chair's footprint and a comfort margin and follows it by pure pursuit on
//! the chair's true pose. What reaches the robot is only the joystick, in manual mode, as
//! from any rider: the robot learns the building from its sensors alone.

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
}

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
        }
    }

    /// Plans the next leg, from where the chair truly is to `to`.
    pub fn head_for(&mut self, from: Pose2, to: Pose2) -> Result<(), PlanError> {
        self.path = plan(&self.costmap, [from.x, from.y], [to.x, to.y], &[])?;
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
        while self.next + 1 < self.path.len() && dist(self.path[self.next]) < self.cfg.lookahead_m {
            self.next += 1;
        }
        let target = self.path[self.next];
        let bearing = (target[1] - truth.y).atan2(target[0] - truth.x);
        let alpha = wrap_angle(bearing - truth.theta);
        let omega = (self.cfg.turn_gain * alpha).clamp(-0.6, 0.6);
        let v = if alpha.abs() > self.cfg.turn_on_spot_rad {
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
