//! The chair's dynamics: a differential drive with command latency, motor lag,
//! speed and acceleration limits, wheel-radius error and optional slip.
//!
//! A command sent now is applied `command_latency_s` later (the lag the study's riders
//! felt). Each wheel's speed is closed-loop: a PID on the wheel's encoder speed sets the
//! motor effort, and the motor answers the effort through a first-order lag, an
//! acceleration limit and a rolling-resistance loss that the PID's integrator makes up.
//! The encoders see the wheels turn; the chair moves by what the ground takes of it.

use std::collections::VecDeque;

use crate::pid::{Pid, PidGains};
use conav_protocol::{Pose2, Twist2};
use conav_robot::ChairGeometry;

use crate::rng::Rng;

/// Below this wheel speed a zero command engages the parking brake (m/s).
const PARK_BELOW_MPS: f64 = 0.03;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChairModel {
    /// The nominal geometry (what the node is told).
    pub geometry: ChairGeometry,
    /// True wheel radius = nominal × (1 + error), left and right.
    pub wheel_radius_error: [f64; 2],
    /// Surface speed limit of each wheel (m/s).
    pub max_wheel_speed_mps: f64,
    /// Surface acceleration limit of each wheel (m/s²).
    pub max_wheel_accel_mps2: f64,
    /// Motor time constant (s).
    pub motor_lag_s: f64,
    /// From command sent to command applied (s).
    pub command_latency_s: f64,
    /// Standard deviation of the fraction of wheel travel lost to slip, per step.
    pub slip_std: f64,
    /// Fraction of the motor's effort lost to rolling resistance and the rider's weight.
    pub load_loss: f64,
    /// The motor board's wheel-speed loop.
    pub pid: PidGains,
    /// Height of chair and rider (m): obstacles lower than `clearance_m` or starting
    /// above this are not touched.
    pub height_m: f64,
    pub clearance_m: f64,
}

impl Default for ChairModel {
    fn default() -> Self {
        Self {
            geometry: ChairGeometry::default(),
            wheel_radius_error: [0.004, -0.003],
            max_wheel_speed_mps: 1.6,
            max_wheel_accel_mps2: 2.0,
            motor_lag_s: 0.10,
            command_latency_s: 0.15,
            slip_std: 0.0,
            load_loss: 0.08,
            pid: PidGains::default(),
            height_m: 1.35,
            clearance_m: 0.02,
        }
    }
}

/// The chair's true state.
#[derive(Debug, Clone)]
pub struct Chair {
    pub model: ChairModel,
    pub pose: Pose2,
    pub twist: Twist2,
    /// Wheel angular speeds (rad/s), left and right.
    wheel_rate: [f64; 2],
    /// Wheel angles turned since start (rad): what the encoders count.
    pub wheel_angle: [f64; 2],
    angle_before: [f64; 2],
    pending: VecDeque<(f64, Twist2)>,
    applied: Twist2,
    pid: [Pid; 2],
}

impl Chair {
    pub fn new(model: ChairModel, pose: Pose2) -> Self {
        Self {
            model,
            pose,
            twist: Twist2::default(),
            wheel_rate: [0.0; 2],
            wheel_angle: [0.0; 2],
            angle_before: [0.0; 2],
            pending: VecDeque::new(),
            applied: Twist2::default(),
            pid: [Pid::new(model.pid), Pid::new(model.pid)],
        }
    }

    /// Queues a command sent at `now`.
    pub fn command(&mut self, now: f64, cmd: Twist2) {
        self.pending
            .push_back((now + self.model.command_latency_s, cmd));
    }

    /// The command the motors are following now.
    pub fn applied(&self) -> Twist2 {
        self.applied
    }

    /// Advances the motors by `dt` and returns the pose the chair would reach;
    /// [`Chair::commit`] or [`Chair::block`] then settles it.
    pub fn propose(&mut self, now: f64, dt: f64, rng: &mut Rng) -> Pose2 {
        while self.pending.front().is_some_and(|(t, _)| *t <= now + 1e-12) {
            if let Some((_, c)) = self.pending.pop_front() {
                self.applied = c;
            }
        }
        let m = &self.model;
        let g = &m.geometry;
        let half_track = 0.5 * g.track_m;
        let mut target = [
            self.applied.v - self.applied.w * half_track,
            self.applied.v + self.applied.w * half_track,
        ];
        let peak = target[0].abs().max(target[1].abs());
        if peak > m.max_wheel_speed_mps {
            let k = m.max_wheel_speed_mps / peak;
            target = [target[0] * k, target[1] * k];
        }
        let blend = 1.0 - (-dt / m.motor_lag_s.max(1e-6)).exp();
        let max_step = m.max_wheel_accel_mps2 * dt / g.wheel_radius_m;
        let mut ground = [0.0; 2];
        self.angle_before = self.wheel_angle;
        for i in 0..2 {
            // Wheel-speed loop (surface speeds, m/s) on the encoder's speed. Asked to stop and
            // nearly stopped, the motor board engages the parking brake and clears its loop.
            let measured = self.wheel_rate[i] * g.wheel_radius_m;
            if target[i] == 0.0 && measured.abs() < PARK_BELOW_MPS {
                self.pid[i].reset();
                self.wheel_rate[i] = 0.0;
                continue;
            }
            let effort = self.pid[i].update(target[i], measured, dt);
            let steady = effort * m.max_wheel_speed_mps * (1.0 - m.load_loss) / g.wheel_radius_m;
            let d = ((steady - self.wheel_rate[i]) * blend).clamp(-max_step, max_step);
            self.wheel_rate[i] += d;
            let turned = self.wheel_rate[i] * dt;
            self.wheel_angle[i] += turned;
            let radius = g.wheel_radius_m * (1.0 + m.wheel_radius_error[i]);
            ground[i] = turned * radius * (1.0 - rng.gauss(m.slip_std).abs());
        }
        let ds = 0.5 * (ground[0] + ground[1]);
        let dtheta = (ground[1] - ground[0]) / g.track_m;
        self.twist = Twist2::new(ds / dt, dtheta / dt);
        let mid = self.pose.theta + 0.5 * dtheta;
        Pose2::new(
            self.pose.x + ds * mid.cos(),
            self.pose.y + ds * mid.sin(),
            conav_robot::geometry::wrap_angle(self.pose.theta + dtheta),
        )
    }

    pub fn commit(&mut self, pose: Pose2) {
        self.pose = pose;
    }

    /// The proposed motion hit something: the chair stays and its wheels stall.
    pub fn block(&mut self) {
        self.wheel_rate = [0.0; 2];
        for pid in &mut self.pid {
            pid.reset();
        }
        self.wheel_angle = self.angle_before;
        self.twist = Twist2::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_delays_and_lag_smooths_the_response() {
        let model = ChairModel {
            wheel_radius_error: [0.0; 2],
            ..ChairModel::default()
        };
        let mut chair = Chair::new(model, Pose2::default());
        let mut rng = Rng::new(1);
        chair.command(0.0, Twist2::new(1.0, 0.0));
        let dt = 0.005;
        let mut t = 0.0;
        while t < model.command_latency_s - dt {
            let p = chair.propose(t, dt, &mut rng);
            chair.commit(p);
            t += dt;
        }
        assert_eq!(
            chair.pose.x, 0.0,
            "nothing moves before the latency has passed"
        );
        for _ in 0..400 {
            let p = chair.propose(t, dt, &mut rng);
            chair.commit(p);
            t += dt;
        }
        assert!((chair.twist.v - 1.0).abs() < 1e-3, "{}", chair.twist.v);
        assert!(chair.pose.y.abs() < 1e-9);
    }

    #[test]
    fn the_wheel_pid_makes_up_the_load_loss() {
        // Without the integrator the 8 % loss would leave the chair 8 % slow.
        let model = ChairModel {
            wheel_radius_error: [0.0; 2],
            command_latency_s: 0.0,
            ..ChairModel::default()
        };
        let mut chair = Chair::new(model, Pose2::default());
        let mut rng = Rng::new(1);
        chair.command(0.0, Twist2::new(0.8, 0.0));
        for k in 0..1000 {
            let p = chair.propose(f64::from(k) * 0.005, 0.005, &mut rng);
            chair.commit(p);
        }
        assert!((chair.twist.v - 0.8).abs() < 2e-3, "{}", chair.twist.v);
    }

    #[test]
    fn turning_in_place_keeps_the_position() {
        let model = ChairModel {
            wheel_radius_error: [0.0; 2],
            ..ChairModel::default()
        };
        let mut chair = Chair::new(model, Pose2::default());
        let mut rng = Rng::new(1);
        chair.command(0.0, Twist2::new(0.0, 1.0));
        for k in 0..1200 {
            let p = chair.propose(f64::from(k) * 0.005, 0.005, &mut rng);
            chair.commit(p);
        }
        assert!(chair.pose.x.abs() < 1e-9 && chair.pose.y.abs() < 1e-9);
        assert!(
            (chair.twist.w - 1.0).abs() < 1e-3,
            "the wheel PID reaches the rate: {}",
            chair.twist.w
        );
    }
}
