//! The blend weight η(k) of shared control: how much the rider's joystick shapes the reference.
//!
//! η(k) = 1 − exp(−λ·k), where k counts the joystick samples above the deadzone within a
//! sliding window. No input: η = 0 and the plan leads; sustained input: η → 1 and the rider
//! leads; on release η decays back as old samples leave the window. (The paper prints
//! 1 − e^k, which is negative for k > 0; the decaying form is the one meant.)
//!
//! λ and the window can be learned for each rider ([`Learner`], `learn.on`): from how often
//! and how long they override the plan, within the bounds the settings give.

use std::collections::VecDeque;

use conav_protocol::{Joystick, RiderBlend};

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BlendConfig {
    /// λ: with 20 Hz joystick samples, λ = 0.15 gives η ≈ 0.78 after 0.5 s of input and
    /// η ≈ 0.95 once the 1 s window is full.
    pub lambda: f64,
    /// Length of the sliding window (s).
    pub window_s: f64,
    /// Deflections (the larger axis) at or below this do not count.
    pub deadzone: f64,
    /// Learning λ and the window for each rider (off: every rider gets the above).
    #[serde(default)]
    pub learn: LearnConfig,
}

impl Default for BlendConfig {
    fn default() -> Self {
        Self {
            lambda: 0.15,
            window_s: 1.0,
            deadzone: 0.1,
            learn: LearnConfig::default(),
        }
    }
}

impl BlendConfig {
    /// The blend a rider starts with: the fixed one.
    pub fn fixed(&self) -> RiderBlend {
        RiderBlend {
            lambda: self.lambda,
            window_s: self.window_s,
            overrides: 0,
        }
    }

    /// Refuses settings that would make η meaningless, by name.
    pub fn check(&self) -> Result<(), String> {
        let within = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(format!("blend.{name} must be in [{lo}, {hi}], got {v}"))
            }
        };
        within("lambda", self.lambda, 1e-6, 10.0)?;
        within("window_s", self.window_s, 1e-3, 60.0)?;
        within("deadzone", self.deadzone, 0.0, 0.99)?;
        let l = &self.learn;
        within("learn.lambda_min", l.lambda_min, 1e-6, 10.0)?;
        within("learn.lambda_max", l.lambda_max, l.lambda_min, 10.0)?;
        within("learn.window_min_s", l.window_min_s, 1e-3, 60.0)?;
        within("learn.window_max_s", l.window_max_s, l.window_min_s, 60.0)?;
        within("learn.step", l.step, 1e-3, 1.0)?;
        within("learn.reach_fast_s", l.reach_fast_s, 0.01, 10.0)?;
        within("learn.reach_slow_s", l.reach_slow_s, l.reach_fast_s, 10.0)?;
        within("learn.eta_reached", l.eta_reached, 0.01, 0.99)?;
        Ok(())
    }
}

/// How a rider's λ and window are learned (see [`Learner`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LearnConfig {
    pub on: bool,
    /// What λ and the window may become.
    pub lambda_min: f64,
    pub lambda_max: f64,
    pub window_min_s: f64,
    pub window_max_s: f64,
    /// How far one override moves the blend toward what it showed (0–1].
    pub step: f64,
    /// How soon held input should reach `eta_reached`: for a rider who overrides half the
    /// time the plan leads, or more (`reach_fast_s`), down to one who never does
    /// (`reach_slow_s`).
    pub reach_fast_s: f64,
    pub reach_slow_s: f64,
    pub eta_reached: f64,
}

impl Default for LearnConfig {
    fn default() -> Self {
        Self {
            on: false,
            lambda_min: 0.05,
            lambda_max: 0.6,
            window_min_s: 0.5,
            window_max_s: 2.5,
            step: 0.25,
            reach_fast_s: 0.25,
            reach_slow_s: 1.0,
            eta_reached: 0.8,
        }
    }
}

/// One override: the rider's deflected samples while the plan led, none more than
/// `window_max_s` after the one before.
#[derive(Debug, Clone, Copy)]
struct Override {
    first: f64,
    last: f64,
    samples: u32,
    /// The longest pause between two of its samples (s).
    pause_s: f64,
}

/// Learns a rider's λ and window online.
///
/// An override ends when the rider's stick has been at rest (within the deadzone) for
/// `window_max_s`, or when the plan stops leading. It shows three things: how long it
/// lasted (first to last sample, plus a sample's spacing), the rider's longest pause in it
/// (a weak hand's pulses), and the rate their deflected samples came at (a stick streams
/// 20 Hz, a switch or a voice far fewer). With the plan-led time since the override before
/// it, it gives the share of the time this rider overrode. Then:
/// - λ: held input reaches `eta_reached` after the reach time at their rate, λ =
///   −ln(1 − η)/(rate·reach), the reach from `reach_slow_s` (they never override) to
///   `reach_fast_s` (they override half the time or more): a rider the plan serves is
///   nudged by a touch, one it does not is given the chair soon.
/// - the window: long enough to bridge their longest pause and two samples (η must not
///   fall between their pushes), and from `window_min_s` (never) to `window_max_s`
///   (half the time) as their share grows: the plan takes back sooner from a rider who
///   corrects now and then.
///
/// Each override moves λ and the window `step` of the way to what it showed, within the
/// bounds.
#[derive(Debug, Clone)]
pub struct Learner {
    cfg: LearnConfig,
    blend: RiderBlend,
    open: Option<Override>,
    /// The plan-led time since the last override ended (s).
    calm_s: f64,
    last_tick: Option<f64>,
}

impl Learner {
    pub fn new(cfg: LearnConfig, blend: RiderBlend) -> Self {
        Self {
            cfg,
            blend,
            open: None,
            calm_s: 0.0,
            last_tick: None,
        }
    }

    pub fn blend(&self) -> RiderBlend {
        self.blend
    }

    /// A deflected sample at `now`, while the plan leads.
    pub fn sample(&mut self, now: f64) {
        match &mut self.open {
            Some(o) => {
                o.pause_s = o.pause_s.max(now - o.last);
                o.last = now;
                o.samples += 1;
            }
            None => {
                self.open = Some(Override {
                    first: now,
                    last: now,
                    samples: 1,
                    pause_s: 0.0,
                });
            }
        }
    }

    /// Once a cycle: whether the plan leads (shared mode, a path followed). True when an
    /// override ended and the blend was learned from it.
    pub fn tick(&mut self, now: f64, leads: bool) -> bool {
        let dt = self.last_tick.map_or(0.0, |t| (now - t).max(0.0));
        self.last_tick = Some(now);
        let Some(o) = self.open else {
            if leads {
                self.calm_s += dt;
            }
            return false;
        };
        if leads && now - o.last <= self.cfg.window_max_s {
            return false;
        }
        self.open = None;
        self.learn(o);
        self.calm_s = if leads { now - o.last } else { 0.0 };
        true
    }

    fn learn(&mut self, o: Override) {
        let c = &self.cfg;
        let n = f64::from(o.samples);
        // One sample's spacing: the rate over the override, or 20 Hz for a lone sample.
        let spacing = if o.samples > 1 {
            ((o.last - o.first) / (n - 1.0)).max(0.005)
        } else {
            0.05
        };
        let held = o.last - o.first + spacing;
        let rate = n / held;
        let share = held / (held + self.calm_s);
        let a = (share / 0.5).clamp(0.0, 1.0);
        let reach = c.reach_slow_s + a * (c.reach_fast_s - c.reach_slow_s);
        let lambda =
            (-(1.0 - c.eta_reached).ln() / (rate * reach)).clamp(c.lambda_min, c.lambda_max);
        let window = (c.window_min_s + a * (c.window_max_s - c.window_min_s))
            .max(o.pause_s + 2.0 * spacing)
            .clamp(c.window_min_s, c.window_max_s);
        let b = &mut self.blend;
        b.lambda = (b.lambda + c.step * (lambda - b.lambda)).clamp(c.lambda_min, c.lambda_max);
        b.window_s =
            (b.window_s + c.step * (window - b.window_s)).clamp(c.window_min_s, c.window_max_s);
        b.overrides = b.overrides.saturating_add(1);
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
        if self.deflected(joy) {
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

    /// Blends with `blend`'s λ and window from now on.
    pub fn tune(&mut self, blend: RiderBlend) {
        self.cfg.lambda = blend.lambda;
        self.cfg.window_s = blend.window_s;
    }

    /// True for a sample the blend counts (above the deadzone).
    pub fn deflected(&self, joy: Joystick) -> bool {
        joy.forward.abs().max(joy.turn.abs()) > self.cfg.deadzone
    }

    pub fn clear(&mut self) {
        self.active.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rider who, in each `period_s` of plan-led driving, pushes the stick for `held_s`
    /// at `rate_hz`, `overrides` times over: what the learner makes of them.
    fn learned(overrides: u32, period_s: f64, held_s: f64, rate_hz: f64) -> RiderBlend {
        let cfg = LearnConfig {
            on: true,
            ..LearnConfig::default()
        };
        let mut l = Learner::new(cfg, BlendConfig::default().fixed());
        let (mut t, mut next_sample) = (0.0, 0.0);
        let end = f64::from(overrides) * period_s;
        while t < end + 5.0 {
            let phase = t % period_s;
            if t < end && phase >= period_s - held_s && t >= next_sample {
                l.sample(t);
                next_sample = t + 1.0 / rate_hz - 1e-9;
            }
            l.tick(t, true);
            t += 0.02;
        }
        assert_eq!(l.blend().overrides, overrides);
        l.blend()
    }

    #[test]
    fn a_rider_the_plan_does_not_serve_gets_the_chair_sooner_and_keeps_it_longer() {
        let fixed = BlendConfig::default().fixed();
        let cfg = LearnConfig::default();
        // Overrides for 4 s of every 7 s, at the stick's 20 Hz.
        let often = learned(12, 7.0, 4.0, 20.0);
        // A 0.4 s touch in every 20 s.
        let seldom = learned(12, 20.0, 0.4, 20.0);
        assert!(
            often.lambda > fixed.lambda && often.window_s > fixed.window_s,
            "{often:?}"
        );
        assert!(
            seldom.lambda < fixed.lambda && seldom.window_s < fixed.window_s,
            "{seldom:?}"
        );
        // Where it settles: held input reaches η = 0.8 in the fast reach (0.25 s), the
        // window at its longest; the seldom rider's within the slow reach and the shortest.
        let eta = |b: RiderBlend, secs: f64| 1.0 - (-b.lambda * 20.0 * secs).exp();
        assert!(
            (eta(often, cfg.reach_fast_s) - 0.8).abs() < 0.05,
            "{often:?}"
        );
        assert!((often.window_s - cfg.window_max_s).abs() < 0.1, "{often:?}");
        assert!(
            eta(seldom, cfg.reach_fast_s) < 0.5 && eta(seldom, 1.0) > 0.7,
            "{seldom:?}"
        );
        assert!(seldom.window_s < 0.7, "{seldom:?}");
    }

    #[test]
    fn a_switch_at_two_hertz_is_given_the_lambda_its_rate_needs_within_the_bounds() {
        // Two samples a second, for 3 s of every 6 s: the fixed λ would give η 0.26 after
        // a second of pressing; the learned one more, and the window bridges the pauses.
        let switch = learned(16, 6.0, 3.0, 2.0);
        let cfg = LearnConfig::default();
        assert!(
            switch.lambda > 0.45 && switch.lambda <= cfg.lambda_max,
            "{switch:?}"
        );
        assert!(switch.window_s >= 1.0, "{switch:?}");
        // Never past the bounds, however the rider drives.
        for b in [learned(30, 4.0, 1.0, 1.0), learned(30, 60.0, 0.05, 20.0)] {
            assert!(
                b.lambda >= cfg.lambda_min && b.lambda <= cfg.lambda_max,
                "{b:?}"
            );
            assert!(
                b.window_s >= cfg.window_min_s && b.window_s <= cfg.window_max_s,
                "{b:?}"
            );
        }
    }

    #[test]
    fn nothing_is_learned_while_the_plan_does_not_lead() {
        let cfg = LearnConfig {
            on: true,
            ..LearnConfig::default()
        };
        let mut l = Learner::new(cfg, BlendConfig::default().fixed());
        let mut t = 0.0;
        while t < 20.0 {
            l.tick(t, false);
            t += 0.02;
        }
        assert_eq!(l.blend(), BlendConfig::default().fixed());
        // An override the plan stops leading in (the goal reached) is learned from at once.
        l.sample(20.0);
        l.sample(20.05);
        assert!(!l.tick(20.06, true));
        assert!(l.tick(20.08, false));
        assert_eq!(l.blend().overrides, 1);
    }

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
