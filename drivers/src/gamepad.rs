//! A gamepad plugged into the chair's computer (an Xbox-type controller, read with `gilrs`
//! and its SDL mapping database, so any pad it knows has the same axes): its left stick is
//! one more joystick source, `gamepad`, under the node's one-owner rule and dead-man timing.
//!
//! The mapping is [`PadMapper`], driven by [`PadEvent`]s: gilrs's events on the chair, a
//! test's in CI (which has no `/dev/input`). The stick up is forward and to the right turns
//! right. Within the deadzone the stick is at rest. The pad sends while the stick is out of
//! the deadzone, and for a moment after it comes back, so the rest is heard. Then it falls
//! silent, and the node's lease lets another source take the stick. A disconnected pad is a
//! released stick: one message at rest, handing the stick over.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use conav_protocol::JoyCommand;

/// The source name the pad's messages carry.
pub const SOURCE: &str = "gamepad";
/// How long the pad keeps sending after its stick came back to rest (s).
const TRAILING_S: f64 = 0.2;

/// What a pad did, as the mapping needs it.
#[derive(Debug, Clone, PartialEq)]
pub enum PadEvent {
    Connected(String),
    Disconnected,
    /// The left stick's horizontal axis (−1 left … 1 right).
    LeftX(f64),
    /// The left stick's vertical axis (−1 down … 1 up).
    LeftY(f64),
}

/// The pad's stick, mapped to the node's joystick messages.
#[derive(Debug, Clone)]
pub struct PadMapper {
    deadzone: f64,
    x: f64,
    y: f64,
    connected: Option<String>,
    /// When the stick last was out of the deadzone.
    last_active_s: Option<f64>,
    /// A release is owed (the pad went away while it was sending).
    release: bool,
}

impl PadMapper {
    pub fn new(deadzone: f64) -> Self {
        Self {
            deadzone,
            x: 0.0,
            y: 0.0,
            connected: None,
            last_active_s: None,
            release: false,
        }
    }

    /// The pad in use, if one is connected.
    pub fn connected(&self) -> Option<&str> {
        self.connected.as_deref()
    }

    pub fn event(&mut self, event: PadEvent, now: f64) {
        let clean = |v: f64| {
            if v.is_finite() {
                v.clamp(-1.0, 1.0)
            } else {
                0.0
            }
        };
        match event {
            PadEvent::Connected(name) => self.connected = Some(name),
            PadEvent::Disconnected => {
                self.connected = None;
                self.release = self.last_active_s.is_some();
                self.last_active_s = None;
                self.x = 0.0;
                self.y = 0.0;
            }
            PadEvent::LeftX(v) => self.x = clean(v),
            PadEvent::LeftY(v) => self.y = clean(v),
        }
        if self.active() {
            self.last_active_s = Some(now);
        }
    }

    fn active(&self) -> bool {
        self.connected.is_some() && (self.x.abs() >= self.deadzone || self.y.abs() >= self.deadzone)
    }

    /// This cycle's message, if the pad has something to say at `now`.
    pub fn poll(&mut self, now: f64) -> Option<JoyCommand> {
        if self.release {
            self.release = false;
            return Some(JoyCommand {
                forward: 0.0,
                turn: 0.0,
                source: Some(SOURCE.into()),
                release: true,
            });
        }
        if self.active() {
            self.last_active_s = Some(now);
        }
        let shape = |v: f64| if v.abs() < self.deadzone { 0.0 } else { v };
        let recent = self.last_active_s.is_some_and(|t| now - t <= TRAILING_S);
        (self.connected.is_some() && recent).then(|| JoyCommand {
            forward: shape(self.y),
            turn: -shape(self.x),
            source: Some(SOURCE.into()),
            release: false,
        })
    }
}

/// The pad on its thread: gilrs's events into a [`PadMapper`].
pub struct Gamepad {
    mapper: Arc<Mutex<PadMapper>>,
    /// Why no pad can be read (gilrs could not start), if so.
    pub problem: Option<String>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Gamepad {
    /// Without the `gamepad` feature (gilrs needs libudev to build), no pad is read and the
    /// problem says how to build one in.
    #[cfg(not(feature = "gamepad"))]
    pub fn start(deadzone: f64, _clock: crate::ChairClock) -> Self {
        Self {
            mapper: Arc::new(Mutex::new(PadMapper::new(deadzone))),
            problem: Some(
                "this build reads no gamepad: build conav with `--features gamepad` \
                 (gilrs; needs Debian's libudev-dev)"
                    .into(),
            ),
            stop: Arc::new(AtomicBool::new(false)),
            thread: None,
        }
    }

    #[cfg(feature = "gamepad")]
    pub fn start(deadzone: f64, clock: crate::ChairClock) -> Self {
        use std::time::Duration;
        let mapper = Arc::new(Mutex::new(PadMapper::new(deadzone)));
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel();
        let thread = {
            let (mapper, stop) = (mapper.clone(), stop.clone());
            std::thread::Builder::new()
                .name("gamepad".into())
                .spawn(move || {
                    let mut gilrs = match gilrs::Gilrs::new() {
                        Ok(g) => {
                            let _ = tx.send(None);
                            g
                        }
                        Err(e) => {
                            let _ = tx.send(Some(format!("cannot read gamepads: {e}")));
                            return;
                        }
                    };
                    for (_, pad) in gilrs.gamepads() {
                        lock(&mapper)
                            .event(PadEvent::Connected(pad.name().to_owned()), clock.now_s());
                    }
                    while !stop.load(Ordering::Relaxed) {
                        let Some(ev) = gilrs.next_event_blocking(Some(Duration::from_millis(50)))
                        else {
                            continue;
                        };
                        let event = match ev.event {
                            gilrs::EventType::Connected => {
                                PadEvent::Connected(gilrs.gamepad(ev.id).name().to_owned())
                            }
                            gilrs::EventType::Disconnected => PadEvent::Disconnected,
                            gilrs::EventType::AxisChanged(gilrs::Axis::LeftStickX, v, _) => {
                                PadEvent::LeftX(f64::from(v))
                            }
                            gilrs::EventType::AxisChanged(gilrs::Axis::LeftStickY, v, _) => {
                                PadEvent::LeftY(f64::from(v))
                            }
                            _ => continue,
                        };
                        lock(&mapper).event(event, clock.now_s());
                    }
                })
                .ok()
        };
        let problem = rx
            .recv_timeout(Duration::from_secs(2))
            .unwrap_or_else(|_| Some("the gamepad thread did not start".into()));
        Self {
            mapper,
            problem,
            stop,
            thread,
        }
    }

    /// This cycle's message from the pad, if any.
    pub fn poll(&self, now: f64) -> Option<JoyCommand> {
        lock(&self.mapper).poll(now)
    }

    /// The pad's name, if one is connected.
    pub fn connected(&self) -> Option<String> {
        lock(&self.mapper).connected().map(str::to_owned)
    }
}

impl Drop for Gamepad {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_left_stick_drives_and_the_rest_is_heard_then_silence() {
        let mut m = PadMapper::new(0.1);
        assert_eq!(m.poll(0.0), None, "no pad: nothing");
        m.event(PadEvent::Connected("Xbox Wireless Controller".into()), 0.0);
        assert_eq!(m.poll(0.0), None, "a pad at rest says nothing");
        m.event(PadEvent::LeftY(0.8), 0.1);
        m.event(PadEvent::LeftX(0.5), 0.1);
        let j = m.poll(0.12).unwrap();
        assert_eq!(
            (j.forward, j.turn),
            (0.8, -0.5),
            "up is forward, right turns right"
        );
        assert_eq!(j.source.as_deref(), Some(SOURCE));
        m.event(PadEvent::LeftY(0.05), 0.5);
        m.event(PadEvent::LeftX(-0.02), 0.5);
        let j = m.poll(0.52).unwrap();
        assert_eq!(
            (j.forward, j.turn),
            (0.0, 0.0),
            "within the deadzone: at rest"
        );
        assert_eq!(
            m.poll(0.9),
            None,
            "then it falls silent: the lease can lapse"
        );
    }

    #[test]
    fn a_pad_pulled_out_while_driving_is_a_released_stick() {
        let mut m = PadMapper::new(0.1);
        m.event(PadEvent::Connected("pad".into()), 0.0);
        m.event(PadEvent::LeftY(1.0), 0.0);
        assert!(m.poll(0.02).is_some_and(|j| j.forward == 1.0));
        m.event(PadEvent::Disconnected, 0.04);
        let j = m.poll(0.04).unwrap();
        assert!(j.release && j.forward == 0.0 && j.turn == 0.0);
        assert_eq!(m.poll(0.06), None);
        m.event(PadEvent::LeftY(f64::NAN), 0.1);
        assert_eq!(m.poll(0.1), None, "an event from no pad moves nothing");
    }
}
