//! The wheel-speed PID: drives each wheel's measured speed (from its encoder) to its target.
//!
//! On the chair it runs on the motor board; in the simulator it closes the loop between the
//! drive command and the simulated motors. Output is a normalised motor effort in [−1, 1],
//! with anti-windup (the integrator stops while the output saturates).

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PidGains {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// Feed-forward: effort per unit of target speed.
    pub kff: f64,
}

impl Default for PidGains {
    fn default() -> Self {
        // Effort per m/s of wheel surface speed, for a 1.6 m/s top speed at full effort.
        Self {
            kp: 1.2,
            ki: 4.0,
            kd: 0.0,
            kff: 1.0 / 1.6,
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Pid {
    gains: PidGains,
    integral: f64,
    last_error: Option<f64>,
}

impl Pid {
    pub fn new(gains: PidGains) -> Self {
        Self {
            gains,
            integral: 0.0,
            last_error: None,
        }
    }

    /// One update after `dt` seconds; returns the effort in [−1, 1].
    pub fn update(&mut self, target: f64, measured: f64, dt: f64) -> f64 {
        let g = self.gains;
        let error = target - measured;
        let derivative = match self.last_error {
            Some(e) if dt > 0.0 => (error - e) / dt,
            _ => 0.0,
        };
        self.last_error = Some(error);
        let unclamped =
            g.kff * target + g.kp * error + g.ki * (self.integral + error * dt) + g.kd * derivative;
        let out = unclamped.clamp(-1.0, 1.0);
        if out == unclamped {
            self.integral += error * dt;
        }
        out
    }

    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.last_error = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closes_the_loop_on_a_lagging_motor_without_steady_error() {
        // Motor: speed follows effort × 1.6 m/s through a 0.1 s lag, with a 10 % load loss.
        let mut pid = Pid::new(PidGains::default());
        let (dt, tau) = (0.005, 0.1);
        let mut speed = 0.0;
        for _ in 0..600 {
            let effort = pid.update(0.8, speed, dt);
            let steady = effort * 1.6 * 0.9;
            speed += (steady - speed) * dt / tau;
        }
        assert!((speed - 0.8).abs() < 0.01, "{speed}");
        let mut saturated = Pid::new(PidGains::default());
        for _ in 0..1000 {
            assert!(saturated.update(5.0, 0.0, dt) <= 1.0);
        }
        assert!(
            saturated.integral < 5.0 * dt * 10.0,
            "no wind-up while saturated"
        );
    }
}
