//! Manual driving: the rider's joystick to a body velocity, within the chair's limits.

use conav_protocol::{Joystick, Twist2};

use crate::chair::DriveLimits;

/// Maps deflections to velocities: deadzone, rescale, speed limits.
pub fn joystick_to_twist(joy: Joystick, cfg: &DriveLimits) -> Twist2 {
    let shape = |x: f64| {
        let x = x.clamp(-1.0, 1.0);
        if x.abs() < cfg.deadzone {
            0.0
        } else {
            x.signum() * (x.abs() - cfg.deadzone) / (1.0 - cfg.deadzone)
        }
    };
    let f = shape(joy.forward);
    let v = if f >= 0.0 {
        f * cfg.max_speed_mps
    } else {
        f * cfg.max_reverse_mps
    };
    Twist2::new(v, shape(joy.turn) * cfg.max_turn_rate_rps)
}

/// True when both axes are inside the deadzone.
pub fn is_neutral(joy: Joystick, cfg: &DriveLimits) -> bool {
    joy.forward.abs() < cfg.deadzone && joy.turn.abs() < cfg.deadzone
}

/// Limits how fast the commanded velocity may change from one cycle to the next.
#[derive(Debug, Clone, Copy, Default)]
pub struct RateLimiter {
    current: Twist2,
}

impl RateLimiter {
    pub fn current(&self) -> Twist2 {
        self.current
    }

    /// Moves toward `target` by at most one cycle's worth of acceleration.
    /// Slowing down (toward zero) may use the larger deceleration limit.
    pub fn step(&mut self, target: Twist2, cfg: &DriveLimits, dt: f64) -> Twist2 {
        let v = self.current.v;
        let slowing = target.v.abs() < v.abs() || target.v.signum() != v.signum();
        let dv_max = if slowing {
            cfg.max_decel_mps2
        } else {
            cfg.max_accel_mps2
        } * dt;
        let dw_max = cfg.max_turn_accel_rps2 * dt;
        self.current = Twist2::new(
            v + (target.v - v).clamp(-dv_max, dv_max),
            self.current.w + (target.w - self.current.w).clamp(-dw_max, dw_max),
        );
        self.current
    }

    /// Takes `cmd` as the command now in force (another controller produced it), so that
    /// the next limited step starts from it.
    pub fn set(&mut self, cmd: Twist2) -> Twist2 {
        self.current = cmd;
        cmd
    }

    /// Drops the command to zero at once (a stop: the chair's own controller brakes).
    pub fn halt(&mut self) -> Twist2 {
        self.current = Twist2::default();
        self.current
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NodeConfig;

    #[test]
    fn full_deflection_gives_the_limits_and_the_deadzone_gives_nothing() {
        let cfg = DriveLimits::default();
        let t = joystick_to_twist(
            Joystick {
                forward: 1.0,
                turn: 1.0,
            },
            &cfg,
        );
        assert_eq!(t, Twist2::new(cfg.max_speed_mps, cfg.max_turn_rate_rps));
        let t = joystick_to_twist(
            Joystick {
                forward: -1.0,
                turn: -1.0,
            },
            &cfg,
        );
        assert_eq!(t, Twist2::new(-cfg.max_reverse_mps, -cfg.max_turn_rate_rps));
        let t = joystick_to_twist(
            Joystick {
                forward: 0.04,
                turn: -0.04,
            },
            &cfg,
        );
        assert_eq!(t, Twist2::default());
    }

    #[test]
    fn acceleration_is_limited_and_braking_is_quicker() {
        let cfg = DriveLimits::default();
        let dt = NodeConfig::default().period_s;
        let mut rl = RateLimiter::default();
        let up = rl.step(Twist2::new(1.0, 0.0), &cfg, dt);
        assert!((up.v - cfg.max_accel_mps2 * dt).abs() < 1e-12);
        for _ in 0..200 {
            rl.step(Twist2::new(1.0, 0.0), &cfg, dt);
        }
        assert_eq!(rl.current().v, 1.0);
        let down = rl.step(Twist2::default(), &cfg, dt);
        assert!((1.0 - down.v - cfg.max_decel_mps2 * dt).abs() < 1e-12);
        assert_eq!(rl.halt(), Twist2::default());
    }
}
