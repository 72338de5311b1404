//! The blend weight η(k) of shared control: how much the rider's joystick shapes the reference.
//!
//! η(k) = 1 − exp(−λ·k), where k counts the joystick samples above the deadzone within a
//! sliding window. No input: η = 0 and the plan leads; sustained input: η → 1 and the rider
//! leads; on release η decays back as old samples leave the window. (The paper prints
//! 1 − e^k, which is negative for k > 0; the decaying form is the one meant.)

use std::collections::VecDeque;

use conav_protocol::Joystick;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BlendConfig {
    /// λ: with 20 Hz joystick samples, λ = 0.15 gives η ≈ 0.78 after 0.5 s of input and
    /// η ≈ 0.95 once the 1 s window is full.
    pub lambda: f64,
    /// Length of the sliding window (s).
    pub window_s: f64,
    /// Deflections (the larger axis) at or below this do not count.
    pub deadzone: f64,
}

impl Default for BlendConfig {
    fn default() -> Self {
        Self {
            lambda: 0.15,
            window_s: 1.0,
            deadzone: 0.1,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Blend {
    cfg: BlendConfig,
    active: VecDeque<f64>,
}

impl Blend {
    pub fn new(cfg: BlendConfig) -> Self {
        Self {
            cfg,
            active: VecDeque::new(),
        }
    }

    /// Records one joystick sample received at `now`.
    pub fn record(&mut self, joy: Joystick, now: f64) {
        if joy.forward.abs().max(joy.turn.abs()) > self.cfg.deadzone {
            self.active.push_back(now);
        }
    }

    /// k: deflected samples within the window ending at `now`.
    pub fn count(&mut self, now: f64) -> usize {
        while self
            .active
            .front()
            .is_some_and(|t| now - t > self.cfg.window_s)
        {
            self.active.pop_front();
        }
        self.active.len()
    }

    /// η at `now`, in [0, 1).
    pub fn eta(&mut self, now: f64) -> f64 {
        let k = self.count(now) as f64;
        1.0 - (-self.cfg.lambda * k).exp()
    }

    pub fn clear(&mut self) {
        self.active.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_without_input_rises_with_input_and_decays_after_release() {
        let mut b = Blend::new(BlendConfig::default());
        let push = Joystick {
            forward: 0.0,
            turn: 0.8,
        };
        let rest = Joystick::default();
        for i in 0..20 {
            b.record(rest, 0.05 * f64::from(i));
        }
        assert_eq!(b.eta(1.0), 0.0);
        let mut last = 0.0;
        for i in 0..20 {
            let t = 1.0 + 0.05 * f64::from(i);
            b.record(push, t);
            let eta = b.eta(t);
            assert!(eta > last, "η rises with sustained input");
            last = eta;
        }
        assert!(last > 0.9 && last < 1.0, "{last}");
        let mut t = 2.0;
        for _ in 0..30 {
            t += 0.05;
            b.record(rest, t);
            let eta = b.eta(t);
            assert!(eta <= last);
            last = eta;
        }
        assert_eq!(last, 0.0, "decays to zero once the window has passed");
    }
}
