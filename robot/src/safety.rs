//! The safety supervisor: the e-stop latch and the joystick watchdog.
//!
//! It decides whether the rider's joystick may drive this cycle. E-stop wins over
//! everything and stays latched until released; after a release the joystick must come
//! back to neutral before the chair moves again, so a stuck or held stick cannot lurch
//! it. A joystick that falls silent for `joystick_timeout_s` stops the chair: a stale
//! command is never repeated. A stop asks the drive for zero at once; the chair's own
//! controller brakes at its programmed deceleration, as the R-Net does when the stick
//! is released.

use conav_protocol::{Event, Joystick, SafetyState, Severity, Twist2};

use crate::config::NodeConfig;
use crate::teleop::is_neutral;

/// Event kinds the supervisor raises (`event/<kind>`).
pub const EVENT_ESTOP: &str = "estop";
pub const EVENT_JOYSTICK_TIMEOUT: &str = "joystick_timeout";

/// What the drive may do this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gate {
    /// Follow this joystick.
    Drive(Joystick),
    /// Command zero now (e-stop latched, no fresh joystick, or awaiting neutral).
    Stop,
}

#[derive(Debug, Clone)]
pub struct Supervisor {
    cfg: NodeConfig,
    estop: bool,
    awaiting_neutral: bool,
    last_joy: Option<(f64, Joystick)>,
    timed_out: bool,
}

pub(crate) fn event(stamp: f64, kind: &str, severity: Severity, message: String) -> Event {
    Event {
        stamp,
        kind: kind.into(),
        severity,
        message,
        pose: None,
    }
}

impl Supervisor {
    pub fn new(cfg: NodeConfig) -> Self {
        Self {
            cfg,
            estop: false,
            awaiting_neutral: false,
            last_joy: None,
            // Nothing has been heard yet: the chair starts braked, and that is no news.
            timed_out: true,
        }
    }

    pub fn estop_engaged(&self) -> bool {
        self.estop
    }

    pub fn awaiting_neutral(&self) -> bool {
        self.awaiting_neutral
    }

    pub fn joystick_timed_out(&self) -> bool {
        self.timed_out
    }

    pub fn on_estop(&mut self, engaged: bool, now: f64) -> Option<Event> {
        if engaged == self.estop {
            return None;
        }
        self.estop = engaged;
        Some(if engaged {
            event(
                now,
                EVENT_ESTOP,
                Severity::Critical,
                "emergency stop engaged: chair held stopped".into(),
            )
        } else {
            self.awaiting_neutral = true;
            event(
                now,
                EVENT_ESTOP,
                Severity::Warning,
                "emergency stop released: centre the joystick to drive again".into(),
            )
        })
    }

    pub fn on_joystick(&mut self, joy: Joystick, now: f64) {
        if self.awaiting_neutral && !self.estop && is_neutral(joy, &self.cfg) {
            self.awaiting_neutral = false;
        }
        self.last_joy = Some((now, joy));
    }

    /// Decides this cycle's gate; returns an event when the watchdog first fires.
    pub fn check(&mut self, now: f64) -> (Gate, Option<Event>) {
        let fresh = self
            .last_joy
            .filter(|(t, _)| now - t <= self.cfg.joystick_timeout_s)
            .map(|(_, j)| j);
        let mut ev = None;
        match fresh {
            None if !self.timed_out => {
                self.timed_out = true;
                ev = Some(event(
                    now,
                    EVENT_JOYSTICK_TIMEOUT,
                    Severity::Warning,
                    format!(
                        "no joystick message for {} s: stopping",
                        self.cfg.joystick_timeout_s
                    ),
                ));
            }
            Some(_) => self.timed_out = false,
            None => {}
        }
        let gate = match fresh {
            Some(j) if !self.estop && !self.awaiting_neutral => Gate::Drive(j),
            _ => Gate::Stop,
        };
        (gate, ev)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FWD: Joystick = Joystick {
        forward: 1.0,
        turn: 0.0,
    };
    const CENTRE: Joystick = Joystick {
        forward: 0.0,
        turn: 0.0,
    };

    #[test]
    fn silence_stops_once_with_one_event() {
        let mut s = Supervisor::new(NodeConfig::default());
        s.on_joystick(FWD, 0.0);
        assert_eq!(s.check(0.4).0, Gate::Drive(FWD));
        let (gate, ev) = s.check(0.6);
        assert_eq!(gate, Gate::Stop);
        assert_eq!(ev.unwrap().kind, EVENT_JOYSTICK_TIMEOUT);
        assert!(
            s.check(0.7).1.is_none(),
            "one event per timeout, not per cycle"
        );
        s.on_joystick(FWD, 0.8);
        assert_eq!(s.check(0.8).0, Gate::Drive(FWD));
    }

    #[test]
    fn estop_latches_and_release_waits_for_neutral() {
        let mut s = Supervisor::new(NodeConfig::default());
        assert!(s.on_estop(true, 0.0).is_some());
        assert!(s.on_estop(true, 0.1).is_none());
        s.on_joystick(FWD, 0.2);
        assert_eq!(s.check(0.2).0, Gate::Stop);
        assert!(s.on_estop(false, 0.3).is_some());
        s.on_joystick(FWD, 0.4);
        assert_eq!(
            s.check(0.4).0,
            Gate::Stop,
            "held stick must not lurch the chair"
        );
        s.on_joystick(CENTRE, 0.5);
        s.on_joystick(FWD, 0.6);
        assert_eq!(s.check(0.6).0, Gate::Drive(FWD));
    }
}

/// Event kind raised when the collision monitor stops the chair.
pub const EVENT_SAFETY_STOP: &str = "safety_stop";

/// Stop and slow-down zones around the footprint, like a collision monitor.
#[derive(Debug, Clone, Copy, PartialEq)]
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

/// Checks `cmd` against obstacle points in `base_link`; returns the command allowed and the
/// verdict. Only motion toward a point is limited, so the chair can always back away.
pub fn guard(
    points_base: &[[f64; 2]],
    half_length_m: f64,
    half_width_m: f64,
    cfg: &ZoneConfig,
    cmd: Twist2,
) -> (Twist2, SafetyState) {
    let within =
        |p: &[f64; 2], m: f64| p[0].abs() <= half_length_m + m && p[1].abs() <= half_width_m + m;
    let toward = |p: &[f64; 2]| (cmd.v > 0.0 && p[0] > 0.0) || (cmd.v < 0.0 && p[0] < 0.0);
    let mut out = cmd;
    let mut state = SafetyState::Clear;
    for p in points_base {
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

#[cfg(test)]
mod zone_tests {
    use super::*;

    #[test]
    fn stops_toward_near_points_slows_near_ones_and_lets_the_chair_back_away() {
        let cfg = ZoneConfig::default();
        let fwd = Twist2::new(0.8, 0.0);
        let (cmd, s) = guard(&[[0.46, 0.0]], 0.435, 0.32, &cfg, fwd);
        assert_eq!((cmd.v, s), (0.0, SafetyState::Stop));
        let (cmd, s) = guard(&[[0.6, 0.0]], 0.435, 0.32, &cfg, fwd);
        assert_eq!((cmd.v, s), (0.3, SafetyState::Slow));
        let (cmd, s) = guard(&[[0.46, 0.0]], 0.435, 0.32, &cfg, Twist2::new(-0.3, 0.0));
        assert_eq!((cmd.v, s), (-0.3, SafetyState::Clear));
        let (cmd, s) = guard(&[[2.0, 0.0]], 0.435, 0.32, &cfg, fwd);
        assert_eq!((cmd, s), (fwd, SafetyState::Clear));
    }
}
