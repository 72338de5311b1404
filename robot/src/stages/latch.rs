//! Stage 2, latch: the emergency stop, ahead of everything that could drive.
//!
//! `cmd/estop` engages it, and it stays engaged until released. A release starts no motion
//! (ISO 13850): the joystick must come back to neutral before the rider's stick drives
//! again, so a stuck or held stick cannot lurch the chair, and plan-driven motion (shared,
//! autonomous) waits for the rider to renew or resume the goal. The same wait holds the
//! chair when the rider's device stops streaming in autonomous mode: the rider may no
//! longer reach its E-STOP. Arbitrate, the guard and the report read this cycle's
//! [`Latched`].

use conav_protocol::{Event, EventKind, Joystick, Mode, Severity};

use crate::chair::DriveLimits;
use crate::stages::health::Verdict;
use crate::teleop::is_neutral;

/// What the latch holds this cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Latched {
    /// The e-stop is engaged: nothing moves.
    pub engaged: bool,
    /// Released, and the rider's stick has not been at neutral since.
    pub awaiting_neutral: bool,
    /// Plan-driven motion waits for a renewed goal or a resume.
    pub awaiting_resume: bool,
}

/// The emergency stop: engaged until released, then waiting for the stick at neutral and
/// for a renewed goal or a resume.
#[derive(Debug, Clone, Default)]
pub struct EstopLatch {
    engaged: bool,
    awaiting_neutral: bool,
    awaiting_resume: bool,
}

impl EstopLatch {
    pub fn engaged(&self) -> bool {
        self.engaged
    }

    pub fn awaiting_neutral(&self) -> bool {
        self.awaiting_neutral
    }

    pub fn awaiting_resume(&self) -> bool {
        self.awaiting_resume
    }

    /// A renewed goal or a resume: plan-driven motion may start again (not while engaged).
    pub fn resume(&mut self) {
        if !self.engaged {
            self.awaiting_resume = false;
        }
    }

    /// Takes `cmd/estop`; an event when the latch changes.
    pub fn command(&mut self, engaged: bool, now: f64) -> Option<Event> {
        if engaged == self.engaged {
            return None;
        }
        self.engaged = engaged;
        Some(if engaged {
            EventKind::Estop.at(now, "emergency stop engaged: chair held stopped")
        } else {
            self.awaiting_neutral = true;
            self.awaiting_resume = true;
            EventKind::Estop
                .at(
                    now,
                    "emergency stop released: the chair stays stopped; centre the joystick, \
                     or resume the goal, to drive again",
                )
                .with_severity(Severity::Warning)
        })
    }

    /// A joystick sample: neutral after a release re-arms the stick.
    pub fn joystick(&mut self, joy: Joystick, drive: &DriveLimits) {
        if self.awaiting_neutral && !self.engaged && is_neutral(joy, drive) {
            self.awaiting_neutral = false;
        }
    }

    /// This cycle's latch, after `health`'s verdict: the rider's link lost in autonomous
    /// mode holds plan-driven motion until a resume, with one event.
    pub fn check(
        &mut self,
        now: f64,
        health: &Verdict,
        mode: Mode,
        events: &mut Vec<Event>,
    ) -> Latched {
        if health.rider_link_lost && mode == Mode::Autonomous {
            self.awaiting_resume = true;
            events.push(EventKind::JoystickTimeout.at(
                now,
                "the rider's input link was lost in autonomous mode: stopped; resume the goal to go on",
            ));
        }
        self.latched()
    }

    /// What the latch holds now.
    pub fn latched(&self) -> Latched {
        Latched {
            engaged: self.engaged,
            awaiting_neutral: self.awaiting_neutral,
            awaiting_resume: self.awaiting_resume,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FWD: Joystick = Joystick {
        forward: 1.0,
        turn: 0.0,
    };

    #[test]
    fn the_latch_holds_and_a_release_waits_for_neutral() {
        let drive = DriveLimits::default();
        let mut l = EstopLatch::default();
        assert!(l.command(true, 0.0).is_some());
        assert!(l.command(true, 0.1).is_none(), "one event per change");
        l.joystick(Joystick::default(), &drive);
        assert!(l.engaged() && !l.awaiting_neutral());
        let released = l.command(false, 0.3).unwrap();
        assert_eq!(released.severity, Severity::Warning);
        l.joystick(FWD, &drive);
        assert!(l.awaiting_neutral(), "a held stick must not re-arm");
        l.joystick(Joystick::default(), &drive);
        assert!(!l.awaiting_neutral());
        assert!(
            l.awaiting_resume(),
            "the stick at neutral does not resume a goal"
        );
        l.resume();
        assert!(!l.awaiting_resume());
        l.command(true, 0.5);
        l.resume();
        assert!(l.engaged(), "a resume does not release the e-stop");
    }

    #[test]
    fn a_rider_link_lost_in_autonomous_mode_waits_for_a_resume() {
        let mut l = EstopLatch::default();
        let lost = Verdict {
            rider_link_lost: true,
            ..Verdict::default()
        };
        let mut events = Vec::new();
        assert!(
            !l.check(0.0, &lost, Mode::Shared, &mut events)
                .awaiting_resume
        );
        assert!(
            events.is_empty(),
            "in shared mode the stick's own watchdog stops the chair"
        );
        assert!(
            l.check(0.1, &lost, Mode::Autonomous, &mut events)
                .awaiting_resume
        );
        assert_eq!(events[0].kind, EventKind::JoystickTimeout);
        l.resume();
        let fine = Verdict::default();
        assert_eq!(
            l.check(0.2, &fine, Mode::Autonomous, &mut events),
            Latched::default()
        );
    }
}
