//! The adaptive correspondence threshold (KISS-ICP's): how far the registration may move a
//! point from where the prediction put it, learned from how wrong the prediction was.
//!
//! Each scan, the correction the registration applied to the predicted pose is turned into
//! the largest displacement it gives a point at `max_range_m`; the threshold is three times
//! the RMS of those displacements over the run (steps shorter than `min_motion_m` do not
//! count: standing still teaches nothing).

use nalgebra::Isometry3;

#[derive(Debug, Clone)]
pub struct AdaptiveThreshold {
    initial_m: f64,
    min_motion_m: f64,
    max_range_m: f64,
    sum_sq: f64,
    samples: u64,
}

impl AdaptiveThreshold {
    pub fn new(initial_m: f64, min_motion_m: f64, max_range_m: f64) -> Self {
        Self {
            initial_m,
            min_motion_m,
            max_range_m,
            sum_sq: 0.0,
            samples: 0,
        }
    }

    /// Folds in one scan: `correction` = predicted⁻¹ · registered, over a step `moved_m`.
    pub fn update(&mut self, correction: &Isometry3<f64>, moved_m: f64) {
        if moved_m < self.min_motion_m {
            return;
        }
        let angle = correction.rotation.angle();
        let rot = 2.0 * self.max_range_m * (0.5 * angle).sin();
        let deviation = rot + correction.translation.vector.norm();
        self.sum_sq += deviation * deviation;
        self.samples += 1;
    }

    pub fn threshold_m(&self) -> f64 {
        if self.samples == 0 {
            self.initial_m
        } else {
            3.0 * (self.sum_sq / self.samples as f64).sqrt()
        }
    }
}
