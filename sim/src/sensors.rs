//! The IMU and the wheel encoders, as the node would read them off the chair.

use conav_protocol::Twist2;
use conav_robot::hal::{EncoderReading, ImuSample};

use crate::rng::Rng;

/// Standard gravity (m/s²).
pub const GRAVITY: f64 = 9.806_65;

/// Witmotion-class MEMS IMU.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImuModel {
    pub rate_hz: f64,
    pub gyro_noise_std: f64,
    /// Turn-on bias spread (rad/s): each run draws a constant bias per axis.
    pub gyro_bias_std: f64,
    pub accel_noise_std: f64,
    pub accel_bias_std: f64,
}

impl Default for ImuModel {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            gyro_noise_std: 0.003,
            gyro_bias_std: 0.004,
            accel_noise_std: 0.05,
            accel_bias_std: 0.03,
        }
    }
}

#[derive(Debug, Clone)]
pub struct ImuState {
    pub model: ImuModel,
    gyro_bias: [f64; 3],
    accel_bias: [f64; 3],
    next_s: f64,
    last_v: f64,
    last_s: f64,
    samples: Vec<ImuSample>,
}

impl ImuState {
    pub fn new(model: ImuModel, rng: &mut Rng) -> Self {
        let mut draw = |std: f64| [rng.gauss(std), rng.gauss(std), rng.gauss(std)];
        Self {
            model,
            gyro_bias: draw(model.gyro_bias_std),
            accel_bias: draw(model.accel_bias_std),
            next_s: 0.0,
            last_v: 0.0,
            last_s: 0.0,
            samples: Vec::new(),
        }
    }

    /// Samples, if one is due by `now`, the chair's true motion.
    pub fn update(&mut self, now: f64, twist: Twist2, rng: &mut Rng) {
        if now + 1e-9 < self.next_s {
            return;
        }
        let m = self.model;
        let dt = (now - self.last_s).max(1e-6);
        let forward_accel = if self.samples.is_empty() && self.last_s == 0.0 {
            0.0
        } else {
            (twist.v - self.last_v) / dt
        };
        let accel = [forward_accel, twist.v * twist.w, GRAVITY];
        let gyro = [0.0, 0.0, twist.w];
        let mut s = ImuSample {
            stamp: now,
            ..ImuSample::default()
        };
        for i in 0..3 {
            s.gyro[i] = gyro[i] + self.gyro_bias[i] + rng.gauss(m.gyro_noise_std);
            s.accel[i] = accel[i] + self.accel_bias[i] + rng.gauss(m.accel_noise_std);
        }
        self.samples.push(s);
        self.last_v = twist.v;
        self.last_s = now;
        self.next_s += 1.0 / m.rate_hz;
    }

    pub fn take(&mut self, out: &mut Vec<ImuSample>) {
        out.append(&mut self.samples);
    }
}

/// Optical wheel encoders.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EncoderModel {
    pub ticks_per_rev: f64,
    /// Counting error as a fraction of the wheel's rotation between two reads (standard
    /// deviation): it accumulates, as scrub and missed edges do, and is zero at rest.
    pub count_noise: f64,
}

impl Default for EncoderModel {
    fn default() -> Self {
        Self {
            ticks_per_rev: 4096.0,
            count_noise: 0.01,
        }
    }
}

/// What the encoders have counted so far.
#[derive(Debug, Clone, Default)]
pub struct EncoderState {
    counted: [f64; 2],
    last_angle: [f64; 2],
}

impl EncoderState {
    /// The counts for wheels turned `angle` (rad) since start.
    pub fn read(
        &mut self,
        model: &EncoderModel,
        now: f64,
        angle: [f64; 2],
        rng: &mut Rng,
    ) -> EncoderReading {
        let mut ticks = [0i64; 2];
        for i in 0..2 {
            let turned = angle[i] - self.last_angle[i];
            self.last_angle[i] = angle[i];
            self.counted[i] += turned * (1.0 + rng.gauss(model.count_noise));
            ticks[i] =
                (self.counted[i] * model.ticks_per_rev / std::f64::consts::TAU).floor() as i64;
        }
        EncoderReading {
            stamp: now,
            left_ticks: ticks[0],
            right_ticks: ticks[1],
        }
    }
}
