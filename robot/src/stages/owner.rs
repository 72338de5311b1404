//! Who holds the joystick: one input source at a time.
//!
//! The first source to send `cmd/joy` owns the stick and renews its lease by streaming.
//! Another source's samples are refused (a `command_rejected` event naming both, at most
//! once a second per source), so two publishers can never fight over the chair. The
//! owner hands over by sending `release`, or by falling silent: for `lease_s` with the stick
//! last at neutral, or for `abandon_s` whatever it last said (its silence has long stopped
//! the chair by then).

use std::collections::BTreeMap;

use conav_protocol::{Event, EventKind, JoyCommand, Joystick};
use serde::{Deserialize, Serialize};

use crate::chair::DriveLimits;
use crate::teleop::is_neutral;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OwnerConfig {
    /// An owner silent this long with the stick last at neutral lets go (s).
    pub lease_s: f64,
    /// An owner silent this long lets go whatever its stick last said (s).
    pub abandon_s: f64,
    /// A refused source is told again at most this often (s).
    pub refusal_interval_s: f64,
}

impl Default for OwnerConfig {
    fn default() -> Self {
        Self {
            lease_s: 0.5,
            abandon_s: 5.0,
            refusal_interval_s: 1.0,
        }
    }
}

#[derive(Debug, Clone)]
struct Holder {
    source: String,
    last_s: f64,
    neutral: bool,
}

/// Refused sources remembered for the refusal interval; more than this are forgotten.
const MAX_REFUSED: usize = 16;

#[derive(Debug, Clone)]
pub struct JoystickOwner {
    cfg: OwnerConfig,
    holder: Option<Holder>,
    refused: BTreeMap<String, f64>,
}

impl JoystickOwner {
    pub fn new(cfg: OwnerConfig) -> Self {
        Self {
            cfg,
            holder: None,
            refused: BTreeMap::new(),
        }
    }

    /// Lets go of a lapsed lease.
    pub fn expire(&mut self, now: f64) {
        let cfg = self.cfg;
        if let Some(h) = &self.holder {
            let silent = now - h.last_s;
            if (h.neutral && silent >= cfg.lease_s) || silent >= cfg.abandon_s {
                self.holder = None;
            }
        }
    }

    /// The source that holds the stick.
    pub fn holder(&self) -> Option<&str> {
        self.holder.as_ref().map(|h| h.source.as_str())
    }

    /// One `cmd/joy`: the stick to act on, or None (refused, or a release).
    pub fn admit(
        &mut self,
        cmd: &JoyCommand,
        now: f64,
        drive: &DriveLimits,
        events: &mut Vec<Event>,
    ) -> Option<Joystick> {
        self.expire(now);
        let source = cmd.source();
        match &mut self.holder {
            Some(h) if h.source == source => {
                if cmd.release {
                    self.holder = None;
                    return None;
                }
                h.last_s = now;
                h.neutral = is_neutral(cmd.stick(), drive);
                Some(cmd.stick())
            }
            Some(h) => {
                let owner = h.source.clone();
                self.refuse(source, &owner, now, events);
                None
            }
            None if cmd.release => None,
            None => {
                self.refused.remove(source);
                self.holder = Some(Holder {
                    source: source.to_owned(),
                    last_s: now,
                    neutral: is_neutral(cmd.stick(), drive),
                });
                Some(cmd.stick())
            }
        }
    }

    fn refuse(&mut self, source: &str, owner: &str, now: f64, events: &mut Vec<Event>) {
        let interval = self.cfg.refusal_interval_s;
        if self.refused.get(source).is_some_and(|t| now - t < interval) {
            return;
        }
        self.refused.retain(|_, t| now - *t < interval);
        if self.refused.len() >= MAX_REFUSED {
            return;
        }
        self.refused.insert(source.to_owned(), now);
        events.push(EventKind::CommandRejected.at(
            now,
            format!("cmd/joy from {source} refused: the joystick is held by {owner}"),
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joy(source: &str, forward: f64) -> JoyCommand {
        JoyCommand {
            forward,
            turn: 0.0,
            source: Some(source.into()),
            release: false,
        }
    }

    #[test]
    fn a_second_source_is_refused_once_a_second_and_the_first_keeps_the_stick() {
        let mut o = JoystickOwner::new(OwnerConfig::default());
        let drive = DriveLimits::default();
        let mut events = Vec::new();
        let mut t = 0.0;
        for _ in 0..40 {
            assert!(o
                .admit(&joy("tablet", 0.6), t, &drive, &mut events)
                .is_some());
            assert!(o
                .admit(&joy("laptop", 0.0), t, &drive, &mut events)
                .is_none());
            t += 0.05;
        }
        assert_eq!(o.holder(), Some("tablet"));
        assert_eq!(events.len(), 2, "one refusal a second: {events:?}");
        assert!(events[0].message.contains("laptop") && events[0].message.contains("tablet"));
    }

    #[test]
    fn hand_over_is_a_release_or_a_lapse_at_neutral() {
        let mut o = JoystickOwner::new(OwnerConfig::default());
        let drive = DriveLimits::default();
        let mut ev = Vec::new();
        o.admit(&joy("a", 0.6), 0.0, &drive, &mut ev);
        // Silent with the stick deflected: still held after 1 s (the watchdog has stopped
        // the chair), given up after 5 s.
        assert!(o.admit(&joy("b", 0.0), 1.0, &drive, &mut ev).is_none());
        assert!(o.admit(&joy("b", 0.0), 5.1, &drive, &mut ev).is_some());
        // Silent at neutral: gone after 0.5 s.
        o.admit(&joy("b", 0.0), 6.0, &drive, &mut ev);
        assert!(o.admit(&joy("a", 0.3), 6.3, &drive, &mut ev).is_none());
        assert!(o.admit(&joy("a", 0.3), 6.6, &drive, &mut ev).is_some());
        // An explicit release.
        let mut release = joy("a", 0.9);
        release.release = true;
        assert!(o.admit(&release, 6.7, &drive, &mut ev).is_none());
        assert_eq!(o.holder(), None);
        assert!(o.admit(&joy("b", 0.2), 6.72, &drive, &mut ev).is_some());
    }
}
