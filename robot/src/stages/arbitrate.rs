//! Stage 5, arbitrate: who drives this cycle.
//!
//! The mode decides: manual, the rider's joystick within the drive limits; shared, the MPC
//! on the blend ŝ = η·s_user + (1 − η)·s_global with η from the rider's recent input;
//! autonomous, the MPC on the plan alone (η ≡ 0). Whatever the mode, no fresh encoders or
//! an engaged e-stop means stop; the LiDAR must be alive for the MPC to drive, and after an
//! e-stop release the MPC waits for the rider to renew or resume the goal.

use conav_protocol::{
    BlendStatus, Event, EventKind, Joystick, Mode, RiderBlend, RiderSession, Twist2,
};

use crate::chair::DriveLimits;
use crate::control::blend::{Blend, BlendConfig, Learner};
use crate::stages::health::Verdict;
use crate::stages::latch::Latched;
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

impl Intent {
    /// The plan drives (shared or autonomous, through the MPC).
    pub fn tracks(&self) -> bool {
        matches!(self, Intent::Track { .. })
    }
}

#[derive(Debug, Clone)]
pub struct Arbiter {
    mode: Mode,
    drive: DriveLimits,
    blend: Blend,
    cfg: BlendConfig,
    /// Who rides (`cmd/rider`) and what their blend learns, once named.
    rider: Option<Rider>,
    /// The plan led at the last cycle (shared mode, a path followed).
    leads: bool,
}

#[derive(Debug, Clone)]
struct Rider {
    id: String,
    learner: Learner,
}

impl Arbiter {
    pub fn new(drive: DriveLimits, blend: BlendConfig) -> Self {
        Self {
            mode: Mode::Manual,
            drive,
            blend: Blend::new(blend),
            cfg: blend,
            rider: None,
            leads: false,
        }
    }

    /// Takes `cmd/rider`: who rides now, with the blend kept for them (or theirs reset to the
    /// fixed one). With learning off every rider blends with the fixed one. Returns the
    /// rider's blend to keep.
    pub fn set_rider(&mut self, session: &RiderSession) -> (String, RiderBlend) {
        let fixed = self.cfg.fixed();
        let l = &self.cfg.learn;
        // A kept blend from a file is checked where it is read; one from elsewhere (a
        // recording) that is not a number is not taken.
        let usable = |k: &RiderBlend| k.lambda.is_finite() && k.window_s.is_finite();
        let blend = match session.kept {
            Some(k) if !session.reset && usable(&k) => RiderBlend {
                lambda: k.lambda.clamp(l.lambda_min, l.lambda_max),
                window_s: k.window_s.clamp(l.window_min_s, l.window_max_s),
                overrides: k.overrides,
            },
            _ => fixed,
        };
        self.blend.tune(if l.on { blend } else { fixed });
        self.rider = Some(Rider {
            id: session.rider.clone(),
            learner: Learner::new(*l, blend),
        });
        (session.rider.clone(), blend)
    }

    /// Whose blend, for `state/status`.
    pub fn blend_status(&self) -> Option<BlendStatus> {
        self.rider.as_ref().map(|r| BlendStatus {
            rider: r.id.clone(),
            learning: self.cfg.learn.on,
            blend: r.learner.blend(),
        })
    }

    /// Once a cycle, after the plan: whether it led. The rider's blend when an override
    /// just taught it something (to keep with their profile).
    pub fn led(&mut self, now: f64, leads: bool) -> Option<(String, RiderBlend)> {
        self.leads = leads;
        let r = self.rider.as_mut().filter(|_| self.cfg.learn.on)?;
        if !r.learner.tick(now, leads) {
            return None;
        }
        let blend = r.learner.blend();
        self.blend.tune(blend);
        Some((r.id.clone(), blend))
    }

    pub fn mode(&self) -> Mode {
        self.mode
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
        if self.leads && self.blend.deflected(joy) {
            if let Some(r) = self.rider.as_mut().filter(|_| self.cfg.learn.on) {
                r.learner.sample(now);
            }
        }
    }

    /// Stage 5: who drives, from the watchdogs' verdict, the latch, and whether the chair
    /// knows where it is on its map.
    pub fn decide(
        &mut self,
        now: f64,
        health: &Verdict,
        latched: Latched,
        localised: bool,
    ) -> Intent {
        let eta = if self.mode == Mode::Shared {
            self.blend.eta(now)
        } else {
            0.0
        };
        self.intent(health, latched, localised, eta)
    }

    /// Who drives, as [`Arbiter::decide`] says, with the blend weight `eta` given: nothing
    /// changes (a command answered between cycles asks it too).
    pub fn intent(&self, health: &Verdict, latched: Latched, localised: bool, eta: f64) -> Intent {
        // The rider's stick may drive only while fresh, with no e-stop and after neutral.
        let rider = health
            .joystick
            .filter(|_| !latched.engaged && !latched.awaiting_neutral);
        if !health.encoders_ok || latched.engaged {
            return Intent::Stop;
        }
        match (self.mode, rider) {
            (Mode::Manual, Some(j)) => Intent::Manual(joystick_to_twist(j, &self.drive)),
            (Mode::Manual | Mode::Shared, None) => Intent::Stop,
            _ if !health.lidar_ok || !localised || latched.awaiting_resume => Intent::Stop,
            (Mode::Shared, Some(j)) => Intent::Track {
                user: Some(joystick_to_twist(j, &self.drive)),
                eta,
            },
            (Mode::Autonomous, _) => Intent::Track {
                user: None,
                eta: 0.0,
            },
        }
    }
}
