//! Stage 5, arbitrate: who drives this cycle.
//!
//! The mode decides: manual, the rider's joystick within the drive limits; shared, the MPC
//! on the blend ŝ = η·s_user + (1 − η)·s_global with η from the rider's recent input;
//! autonomous, the MPC on the plan alone (η ≡ 0). Whatever the mode, no fresh encoders or
//! an engaged e-stop means stop; the LiDAR must be alive for the MPC to drive, and after an
//! e-stop release the MPC waits for the rider to renew or resume the goal.

use conav_protocol::{Event, EventKind, Joystick, Mode, Twist2};

use crate::chair::DriveLimits;
use crate::control::blend::{Blend, BlendConfig};
use crate::stages::guard::EstopLatch;
use crate::stages::health::{Needs, Verdict};
use crate::teleop::joystick_to_twist;

/// What this cycle's driving should be, before the solver and the guard.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Intent {
    /// Hold the chair.
    Stop,
    /// The rider's joystick as a velocity (rate-limited on the way out).
    Manual(Twist2),
    /// The MPC on the reference: the rider's command in shared mode, blended by `eta`.
    Track { user: Option<Twist2>, eta: f64 },
}

#[derive(Debug, Clone)]
pub struct Arbiter {
    mode: Mode,
    drive: DriveLimits,
    blend: Blend,
    /// ∫η dt and ∫dt over the time spent in shared mode.
    shared_eta_s: f64,
    shared_s: f64,
}

impl Arbiter {
    pub fn new(drive: DriveLimits, blend: BlendConfig) -> Self {
        Self {
            mode: Mode::Manual,
            drive,
            blend: Blend::new(blend),
            shared_eta_s: 0.0,
            shared_s: 0.0,
        }
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Which inputs the mode depends on.
    pub fn needs(&self) -> Needs {
        Needs {
            lidar: self.mode != Mode::Manual,
            joystick: self.mode != Mode::Autonomous,
        }
    }

    /// Takes `cmd/mode`; shared and autonomous driving need a map. True when it changed.
    pub fn set_mode(
        &mut self,
        mode: Mode,
        has_map: bool,
        now: f64,
        events: &mut Vec<Event>,
    ) -> bool {
        if mode != Mode::Manual && !has_map {
            events.push(EventKind::ModeRefused.at(
                now,
                format!("{mode:?} driving needs a map; staying in manual").to_lowercase(),
            ));
            return false;
        }
        let changed = mode != self.mode;
        if changed {
            self.mode = mode;
            self.blend.clear();
        }
        changed
    }

    /// A joystick sample, for η.
    pub fn joystick(&mut self, joy: Joystick, now: f64) {
        self.blend.record(joy, now);
    }

    pub fn decide(&mut self, now: f64, health: &Verdict, latch: &EstopLatch) -> Intent {
        // The rider's stick may drive only while fresh, with no e-stop and after neutral.
        let rider = health
            .joystick
            .filter(|_| !latch.engaged() && !latch.awaiting_neutral());
        if !health.encoders_ok || latch.engaged() {
            return Intent::Stop;
        }
        match (self.mode, rider) {
            (Mode::Manual, Some(j)) => Intent::Manual(joystick_to_twist(j, &self.drive)),
            (Mode::Manual | Mode::Shared, None) => Intent::Stop,
            _ if !health.lidar_ok || !health.localised || latch.awaiting_resume() => Intent::Stop,
            (Mode::Shared, Some(j)) => Intent::Track {
                user: Some(joystick_to_twist(j, &self.drive)),
                eta: self.blend.eta(now),
            },
            (Mode::Autonomous, _) => Intent::Track {
                user: None,
                eta: 0.0,
            },
        }
    }

    /// Accounts one cycle of `period_s` driven at blend `eta`, for the rider's share.
    pub fn account(&mut self, eta: f64, period_s: f64) {
        if self.mode == Mode::Shared {
            self.shared_eta_s += eta * period_s;
            self.shared_s += period_s;
        }
    }

    /// η averaged over the time spent in shared mode (0 before any).
    pub fn rider_share(&self) -> f64 {
        if self.shared_s > 0.0 {
            self.shared_eta_s / self.shared_s
        } else {
            0.0
        }
    }
}
