//! Wheel-encoder + gyro odometry: the pose of `base_link` in the `odom` frame.
//!
//! Distance comes from the encoders; heading from the gyro's yaw rate when the IMU is
//! there (wheels slip and scrub in turns, a gyro does not), from the wheel difference
//! otherwise. The gyro's bias is learned while the wheels stand still.

use conav_protocol::{Pose2, Twist2};

use crate::chair::ChairGeometry;
use crate::geometry::wrap_angle;
use crate::hal::{EncoderReading, ImuSample};

#[derive(Debug, Clone)]
pub struct Odometry {
    geometry: ChairGeometry,
    pose: Pose2,
    twist: Twist2,
    last: Option<EncoderReading>,
    last_imu_stamp: Option<f64>,
    gyro_bias: f64,
    bias_samples: f64,
    bias_window: f64,
}

impl Odometry {
    /// `bias_window`: the gyro-bias estimate is the running mean of the stationary samples
    /// until it has this many; then it follows slow drift with gain 1 / `bias_window`.
    pub fn new(geometry: ChairGeometry, bias_window: f64) -> Self {
        Self {
            bias_window,
            geometry,
            pose: Pose2::default(),
            twist: Twist2::default(),
            last: None,
            last_imu_stamp: None,
            gyro_bias: 0.0,
            bias_samples: 0.0,
        }
    }

    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    pub fn twist(&self) -> Twist2 {
        self.twist
    }

    /// The current gyro-bias estimate (rad/s).
    pub fn gyro_bias(&self) -> f64 {
        self.gyro_bias
    }

    /// Folds in one encoder reading and the IMU samples taken since the previous one.
    pub fn update(&mut self, enc: EncoderReading, imu: &[ImuSample]) {
        let Some(prev) = self.last.replace(enc) else {
            self.last_imu_stamp = imu.last().map(|s| s.stamp);
            return;
        };
        let dt = enc.stamp - prev.stamp;
        if dt <= 0.0 {
            return;
        }
        let m = self.geometry.metres_per_tick();
        let dl = (enc.left_ticks - prev.left_ticks) as f64 * m;
        let dr = (enc.right_ticks - prev.right_ticks) as f64 * m;
        let ds = 0.5 * (dl + dr);
        let stationary = dl == 0.0 && dr == 0.0;

        let mut dtheta = (dr - dl) / self.geometry.track_m;
        if !imu.is_empty() {
            let mut integrated = 0.0;
            let mut covered = 0.0;
            for s in imu {
                let prev_stamp = self.last_imu_stamp.unwrap_or(s.stamp);
                let h = (s.stamp - prev_stamp).max(0.0);
                self.last_imu_stamp = Some(s.stamp);
                if stationary {
                    self.bias_samples = (self.bias_samples + 1.0).min(self.bias_window);
                    self.gyro_bias += (s.gyro[2] - self.gyro_bias) / self.bias_samples;
                }
                integrated += (s.gyro[2] - self.gyro_bias) * h;
                covered += h;
            }
            // Scale to the encoder interval so gaps between the two clocks do not drift.
            if covered > 0.0 {
                dtheta = if stationary {
                    0.0
                } else {
                    integrated * dt / covered
                };
            }
        }

        let mid = self.pose.theta + 0.5 * dtheta;
        self.pose.x += ds * mid.cos();
        self.pose.y += ds * mid.sin();
        self.pose.theta = wrap_angle(self.pose.theta + dtheta);
        self.twist = Twist2::new(ds / dt, dtheta / dt);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(t: f64, l: i64, r: i64) -> EncoderReading {
        EncoderReading {
            stamp: t,
            left_ticks: l,
            right_ticks: r,
        }
    }

    #[test]
    fn equal_ticks_drive_straight_by_the_wheel_circumference() {
        let g = ChairGeometry::default();
        let mut odo = Odometry::new(g, 2000.0);
        odo.update(reading(0.0, 0, 0), &[]);
        let rev = g.ticks_per_rev as i64;
        odo.update(reading(1.0, rev, rev), &[]);
        let circumference = std::f64::consts::TAU * g.wheel_radius_m;
        assert!((odo.pose().x - circumference).abs() < 1e-9);
        assert!(odo.pose().y.abs() < 1e-12);
        assert!((odo.twist().v - circumference).abs() < 1e-9);
    }

    #[test]
    fn gyro_sets_heading_and_its_bias_is_learned_at_rest() {
        let g = ChairGeometry::default();
        let mut odo = Odometry::new(g, 2000.0);
        let bias = 0.01;
        let imu = |t0: f64, rate: f64| -> Vec<ImuSample> {
            (1..=10)
                .map(|i| ImuSample {
                    stamp: t0 + 0.01 * f64::from(i),
                    gyro: [0.0, 0.0, rate + bias],
                    accel: [0.0, 0.0, 9.81],
                })
                .collect()
        };
        odo.update(reading(0.0, 0, 0), &[]);
        // Standing still for 20 s: heading must not drift, bias must be found.
        for k in 0..200 {
            let t = 0.1 * f64::from(k);
            odo.update(reading(t + 0.1, 0, 0), &imu(t, 0.0));
        }
        assert!(odo.pose().theta.abs() < 1e-12);
        assert!((odo.gyro_bias() - bias).abs() < 1e-4, "{}", odo.gyro_bias());
        // Turning in place at 0.5 rad/s for 1 s: the wheels say "in place", the gyro says how much.
        let spin = (0.5 * g.track_m / 2.0 * 0.1 / g.metres_per_tick()) as i64;
        let mut l = 0;
        for k in 0..10 {
            let t = 20.0 + 0.1 * f64::from(k);
            l -= spin;
            odo.update(reading(t + 0.1, l, -l), &imu(t, 0.5));
        }
        assert!(
            (odo.pose().theta - 0.5).abs() < 2e-3,
            "{}",
            odo.pose().theta
        );
    }
}
