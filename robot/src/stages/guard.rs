//! Stage 7, guard: the last word on every command, independent of the MPC.
//!
//! The e-stop latch wins over everything and stays latched until released. A release
//! starts no motion (ISO 13850): the joystick must come back to neutral before the rider's
//! stick drives again, so a stuck or held stick cannot lurch the chair, and plan-driven
//! motion (shared, autonomous) waits for the rider to renew or resume the goal. Silent encoders stop the chair. Then a
//! collision monitor (stop and slow zones around the footprint) limits motion toward any
//! watched obstacle point, so the chair can always back away. A stop asks the drive for zero
//! at once; the chair's own controller brakes at its programmed deceleration, as the R-Net
//! does when the stick is released.

use conav_protocol::{Event, EventKind, Joystick, SafetyState, Severity, Twist2};
use serde::{Deserialize, Serialize};

use crate::config::{ChairGeometry, DriveLimits};
use crate::teleop::is_neutral;

/// Stop and slow-down zones around the footprint, like a collision monitor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ZoneConfig {
    /// An obstacle point within this distance of the footprint stops motion toward it (m).
    pub stop_margin_m: f64,
    /// Within this distance, speed toward it is capped at `slow_speed_mps` (m).
    pub slow_margin_m: f64,
    pub slow_speed_mps: f64,
}

impl Default for ZoneConfig {
    fn default() -> Self {
        Self {
            stop_margin_m: 0.04,
            slow_margin_m: 0.2,
            slow_speed_mps: 0.3,
        }
    }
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

    /// Holds plan-driven motion until a resume, as after an e-stop release (the rider's
    /// input link was lost in autonomous mode).
    pub fn hold(&mut self) {
        self.awaiting_resume = true;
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
}

/// Checks `cmd` against obstacle points in `base_link`; returns the command allowed and the
/// verdict. Only motion toward a point is limited, so the chair can always back away.
pub fn zones(
    points_in_base: &[[f64; 2]],
    geometry: &ChairGeometry,
    cfg: &ZoneConfig,
    cmd: Twist2,
) -> (Twist2, SafetyState) {
    let (half_length_m, half_width_m) = (0.5 * geometry.length_m, 0.5 * geometry.width_m);
    let within =
        |p: &[f64; 2], m: f64| p[0].abs() <= half_length_m + m && p[1].abs() <= half_width_m + m;
    let toward = |p: &[f64; 2]| (cmd.v > 0.0 && p[0] > 0.0) || (cmd.v < 0.0 && p[0] < 0.0);
    let mut out = cmd;
    let mut state = SafetyState::Clear;
    for p in points_in_base {
        if !toward(p) {
            continue;
        }
        if within(p, cfg.stop_margin_m) {
            out.v = 0.0;
            state = SafetyState::Stop;
            break;
        }
        if within(p, cfg.slow_margin_m) {
            out.v = out.v.clamp(-cfg.slow_speed_mps, cfg.slow_speed_mps);
            state = SafetyState::Slow;
        }
    }
    (out, state)
}

/// The distance from the footprint (a rectangle centred on `base_link`) to the nearest of
/// `points_in_base` (0 for a point inside it); None without points.
pub fn clearance(points_in_base: &[[f64; 2]], geometry: &ChairGeometry) -> Option<f64> {
    let (hl, hw) = (0.5 * geometry.length_m, 0.5 * geometry.width_m);
    points_in_base
        .iter()
        .map(|p| {
            let dx = (p[0].abs() - hl).max(0.0);
            let dy = (p[1].abs() - hw).max(0.0);
            dx.hypot(dy)
        })
        .reduce(f64::min)
}

/// The guard's state: the latch, and whether the stop zone was occupied last cycle.
#[derive(Debug, Clone, Default)]
pub struct Guard {
    pub latch: EstopLatch,
    stopping: bool,
}

impl Guard {
    /// The command the drive gets: zero under the e-stop or without encoders, else `cmd`
    /// limited by the zones. Raises `safety_stop` when the stop zone is entered.
    #[allow(clippy::too_many_arguments)]
    pub fn check(
        &mut self,
        now: f64,
        cmd: Twist2,
        encoders_ok: bool,
        points_in_base: &[[f64; 2]],
        geometry: &ChairGeometry,
        cfg: &ZoneConfig,
        events: &mut Vec<Event>,
    ) -> (Twist2, SafetyState) {
        let cmd = if self.latch.engaged() || !encoders_ok {
            Twist2::default()
        } else {
            cmd
        };
        let (out, safety) = zones(points_in_base, geometry, cfg, cmd);
        let stopping = safety == SafetyState::Stop;
        if stopping && !self.stopping {
            events.push(
                EventKind::SafetyStop
                    .at(now, "obstacle in the stop zone: motion toward it stopped"),
            );
        }
        self.stopping = stopping;
        (out, safety)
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
    fn stops_toward_near_points_slows_near_ones_and_lets_the_chair_back_away() {
        let cfg = ZoneConfig::default();
        let g = ChairGeometry::default();
        let fwd = Twist2::new(0.8, 0.0);
        let (cmd, s) = zones(&[[0.46, 0.0]], &g, &cfg, fwd);
        assert_eq!((cmd.v, s), (0.0, SafetyState::Stop));
        let (cmd, s) = zones(&[[0.6, 0.0]], &g, &cfg, fwd);
        assert_eq!((cmd.v, s), (0.3, SafetyState::Slow));
        let (cmd, s) = zones(&[[0.46, 0.0]], &g, &cfg, Twist2::new(-0.3, 0.0));
        assert_eq!((cmd.v, s), (-0.3, SafetyState::Clear));
        let (cmd, s) = zones(&[[2.0, 0.0]], &g, &cfg, fwd);
        assert_eq!((cmd, s), (fwd, SafetyState::Clear));
    }

    #[test]
    fn the_guard_stops_under_the_estop_whatever_it_is_given() {
        let mut g = Guard::default();
        let mut events = Vec::new();
        g.latch.command(true, 0.0);
        let (cmd, _) = g.check(
            0.0,
            Twist2::new(0.8, 0.5),
            true,
            &[],
            &ChairGeometry::default(),
            &ZoneConfig::default(),
            &mut events,
        );
        assert_eq!(cmd, Twist2::default());
    }
}
