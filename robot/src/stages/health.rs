//! Stage 1, health: the watchdogs on every input the chair's motion depends on.
//!
//! Each source (wheel encoders, LiDAR, the rider's joystick) has a timeout; a source that
//! falls silent raises one event when the silence starts and none while it lasts. The
//! verdict is what the later stages may rely on this cycle. What a silence means is decided
//! downstream: silent encoders stop every mode, a silent LiDAR stops shared and autonomous
//! driving, a silent joystick stops manual and shared driving, and a camera that delivered
//! frames and stopped caps the speed at what the LiDAR alone can watch over.

use conav_protocol::{Event, EventKind, Joystick, Mode, Severity};
use serde::{Deserialize, Serialize};

use crate::cycle::Inputs;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HealthConfig {
    /// Encoders silent this long → stop (s).
    pub encoder_timeout_s: f64,
    /// No LiDAR revolution this long → stop shared and autonomous driving (s).
    pub lidar_timeout_s: f64,
    /// No joystick message this long → stop manual and shared driving (s).
    pub joystick_timeout_s: f64,
    /// A rider's stream that was live and is silent this long in autonomous mode is a lost
    /// rider link: the chair stops until resumed (s). Longer than the joystick's timeout, so
    /// a busy tablet's brief stall does not cost the rider a Resume.
    pub rider_link_timeout_s: f64,
    /// A camera that delivered frames and is silent this long is lost (s) …
    pub camera_timeout_s: f64,
    /// … and the speed is capped at this until it is back (m/s): the LiDAR alone sees a
    /// whiteboard's feet only from 2.8 m and more, so the chair must be able to stop within
    /// what it remembers of them.
    pub camera_lost_speed_mps: f64,
    /// An IMU that delivered samples and is silent this long → stop, as for the encoders
    /// (s). A chair without an IMU (none ever heard) is not watched.
    #[serde(default = "default_imu_timeout_s")]
    pub imu_timeout_s: f64,
    /// The chair has a camera. Without one (a real chair whose camera this build cannot
    /// read) it drives on the LiDAR-only limits from the start: `camera_lost_speed_mps`.
    #[serde(default = "camera_fitted_default")]
    pub camera_fitted: bool,
}

fn camera_fitted_default() -> bool {
    true
}

fn default_imu_timeout_s() -> f64 {
    0.2
}

impl Default for HealthConfig {
    fn default() -> Self {
        Self {
            encoder_timeout_s: 0.2,
            lidar_timeout_s: 0.5,
            joystick_timeout_s: 0.5,
            rider_link_timeout_s: 1.5,
            camera_timeout_s: 0.5,
            camera_lost_speed_mps: 0.5,
            imu_timeout_s: default_imu_timeout_s(),
            camera_fitted: camera_fitted_default(),
        }
    }
}

/// What the watchdogs found this cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Verdict {
    pub encoders_ok: bool,
    pub lidar_ok: bool,
    /// The rider's latest joystick, while it is fresh.
    pub joystick: Option<Joystick>,
    /// The rider's stream has been silent `rider_link_timeout_s` as of this cycle
    /// (whatever the mode).
    pub rider_link_lost: bool,
    /// A speed cap in force: the camera was heard and is silent (m/s).
    pub speed_cap: Option<f64>,
}

/// One watched source: when it was last heard, and whether its silence was reported.
#[derive(Debug, Clone, Copy)]
struct Watch {
    last_s: Option<f64>,
    silent: bool,
}

impl Watch {
    /// `silent` starts true: nothing heard yet is no news.
    fn new(silent: bool) -> Self {
        Self {
            last_s: None,
            silent,
        }
    }

    /// Fresh at `now`? Returns (fresh, whether a silence starts now).
    fn check(&mut self, now: f64, timeout_s: f64) -> (bool, bool) {
        let fresh = self.last_s.is_some_and(|t| now - t <= timeout_s);
        let starts = !fresh && self.last_s.is_some() && !self.silent;
        self.silent = !fresh;
        (fresh, starts)
    }
}

#[derive(Debug, Clone)]
pub struct Health {
    cfg: HealthConfig,
    encoders: Watch,
    lidar: Watch,
    joystick: Watch,
    /// The same stream, watched with the rider link's longer timeout.
    rider_link: Watch,
    camera: Watch,
    imu: Watch,
    last_joystick: Joystick,
}

impl Health {
    pub fn new(cfg: HealthConfig) -> Self {
        Self {
            cfg,
            encoders: Watch::new(false),
            lidar: Watch::new(false),
            // The chair starts braked with no joystick heard: that is no news.
            joystick: Watch::new(true),
            rider_link: Watch::new(true),
            camera: Watch::new(false),
            imu: Watch::new(false),
            last_joystick: Joystick::default(),
        }
    }

    /// A camera frame arrived at `now`; an event if it ends a silence.
    pub fn camera_heard(&mut self, now: f64, events: &mut Vec<Event>) {
        if self.camera.silent && self.camera.last_s.is_some() {
            events.push(
                EventKind::SensorTimeout
                    .at(now, "camera delivering again: speed limit lifted")
                    .with_severity(Severity::Info),
            );
        }
        self.camera.last_s = Some(now);
        self.camera.silent = false;
    }

    /// IMU samples arrived at `now`; an event if they end a silence.
    pub fn imu_heard(&mut self, now: f64, events: &mut Vec<Event>) {
        if self.imu.silent && self.imu.last_s.is_some() {
            events.push(
                EventKind::SensorTimeout
                    .at(now, "IMU delivering again")
                    .with_severity(Severity::Info),
            );
        }
        self.imu.last_s = Some(now);
        self.imu.silent = false;
    }

    /// A joystick sample arrived at `now`.
    pub fn joystick_heard(&mut self, joy: Joystick, now: f64) {
        self.joystick.last_s = Some(now);
        self.rider_link.last_s = Some(now);
        self.last_joystick = joy;
    }

    /// Autonomous mode begins at `now`: a rider stream that is not live now was not the
    /// rider's link in this mode, so its silence is no loss (only one heard from here on is).
    pub fn autonomous_from(&mut self, now: f64) {
        let live = self
            .joystick
            .last_s
            .is_some_and(|t| now - t <= self.cfg.joystick_timeout_s);
        if !live {
            self.rider_link = Watch::new(true);
        }
    }

    /// True while the joystick watchdog holds the chair.
    pub fn joystick_timed_out(&self) -> bool {
        self.joystick.silent
    }

    /// Stage 1: this cycle's verdict on what `inputs` brought, watching what `needs` says.
    pub fn observe(&mut self, inputs: &Inputs, needs: Needs, events: &mut Vec<Event>) -> Verdict {
        let now = inputs.now;
        if inputs.depth.is_some() {
            self.camera_heard(now, events);
        }
        if !inputs.imu.is_empty() {
            self.imu_heard(now, events);
        }
        let (encoders, lidar) = (inputs.encoders.is_some(), inputs.cloud.is_some());
        self.check(now, encoders, lidar, needs, events)
    }

    /// This cycle's verdict. `lidar_needed`: a silent LiDAR matters in this mode (the event
    /// is raised only then); `joystick_needed`: likewise for the joystick.
    pub fn check(
        &mut self,
        now: f64,
        encoders_heard: bool,
        lidar_heard: bool,
        needs: Needs,
        events: &mut Vec<Event>,
    ) -> Verdict {
        if encoders_heard {
            self.encoders.last_s = Some(now);
        }
        if lidar_heard {
            self.lidar.last_s = Some(now);
        }
        let cfg = self.cfg;
        let (encoders_ok, encoders_lost) = self.encoders.check(now, cfg.encoder_timeout_s);
        if encoders_lost {
            events.push(EventKind::SensorTimeout.at(
                now,
                format!(
                    "wheel encoders silent for {} s: stopping",
                    cfg.encoder_timeout_s
                ),
            ));
        }
        let imu_known = self.imu.last_s.is_some();
        let (imu_fresh, imu_lost) = self.imu.check(now, cfg.imu_timeout_s);
        if imu_lost {
            events.push(EventKind::SensorTimeout.at(
                now,
                format!("IMU silent for {} s: stopping", cfg.imu_timeout_s),
            ));
        }
        let encoders_ok = encoders_ok && (imu_fresh || !imu_known);
        let lidar_ok = if needs.lidar {
            let (ok, lost) = self.lidar.check(now, cfg.lidar_timeout_s);
            if lost {
                events.push(EventKind::SensorTimeout.at(
                    now,
                    format!("LiDAR silent for {} s: stopping", cfg.lidar_timeout_s),
                ));
            }
            ok
        } else {
            // Not watched in this mode: a later silence counts from when it matters.
            self.lidar.silent = false;
            self.lidar
                .last_s
                .is_some_and(|t| now - t <= cfg.lidar_timeout_s)
        };
        let (joystick_fresh, joystick_lost) = self.joystick.check(now, cfg.joystick_timeout_s);
        let (_, rider_link_lost) = self.rider_link.check(now, cfg.rider_link_timeout_s);
        if joystick_lost && needs.joystick {
            events.push(EventKind::JoystickTimeout.at(
                now,
                format!(
                    "no joystick message for {} s: stopping",
                    cfg.joystick_timeout_s
                ),
            ));
        }
        let (camera_fresh, camera_lost) = self.camera.check(now, cfg.camera_timeout_s);
        if camera_lost {
            events.push(
                EventKind::SensorTimeout
                    .at(
                        now,
                        format!(
                            "camera silent for {} s: low obstacles and drop-offs near the chair \
                             are not seen; speed limited to {} m/s (LiDAR only)",
                            cfg.camera_timeout_s, cfg.camera_lost_speed_mps
                        ),
                    )
                    .with_severity(Severity::Warning),
            );
        }
        let camera_known = self.camera.last_s.is_some();
        Verdict {
            encoders_ok,
            lidar_ok,
            joystick: joystick_fresh.then_some(self.last_joystick),
            rider_link_lost,
            speed_cap: ((camera_known && !camera_fresh) || !cfg.camera_fitted)
                .then_some(cfg.camera_lost_speed_mps),
        }
    }
}

/// Which sources the current mode depends on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Needs {
    pub lidar: bool,
    pub joystick: bool,
}

impl Needs {
    /// What `mode` depends on: the LiDAR unless manual; the rider's stick unless
    /// autonomous, and only while its silence stops something (`busy`: the chair moving or
    /// a goal under way). A resting rider's stalled tablet at a standstill raises nothing.
    pub fn of(mode: Mode, busy: bool) -> Self {
        Self {
            lidar: mode != Mode::Manual,
            joystick: mode != Mode::Autonomous && busy,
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
    const ALL: Needs = Needs {
        lidar: true,
        joystick: true,
    };

    #[test]
    fn an_imu_that_was_heard_and_falls_silent_stops_the_chair_until_it_is_back() {
        let mut h = Health::new(HealthConfig::default());
        let mut events = Vec::new();
        assert!(
            h.check(1.0, true, true, ALL, &mut events).encoders_ok,
            "never heard: not watched"
        );
        h.imu_heard(1.0, &mut events);
        assert!(h.check(1.1, true, true, ALL, &mut events).encoders_ok);
        assert!(!h.check(1.3, true, true, ALL, &mut events).encoders_ok);
        assert!(!h.check(1.4, true, true, ALL, &mut events).encoders_ok);
        assert_eq!(events.len(), 1);
        assert!(events[0].message.contains("IMU silent"), "{:?}", events[0]);
        h.imu_heard(1.5, &mut events);
        assert!(h.check(1.5, true, true, ALL, &mut events).encoders_ok);
        assert_eq!(events.len(), 2, "and one when it is back");
    }

    #[test]
    fn a_chair_without_a_camera_drives_on_the_lidar_only_limit_from_the_start() {
        let cfg = HealthConfig {
            camera_fitted: false,
            ..HealthConfig::default()
        };
        let mut h = Health::new(cfg);
        let v = h.check(0.0, true, true, ALL, &mut Vec::new());
        assert_eq!(v.speed_cap, Some(cfg.camera_lost_speed_mps));
        let mut h = Health::new(HealthConfig::default());
        assert_eq!(
            h.check(0.0, true, true, ALL, &mut Vec::new()).speed_cap,
            None
        );
    }

    #[test]
    fn joystick_silence_stops_once_with_one_event() {
        let mut h = Health::new(HealthConfig::default());
        let mut events = Vec::new();
        h.joystick_heard(FWD, 0.0);
        assert_eq!(
            h.check(0.4, true, true, ALL, &mut events).joystick,
            Some(FWD)
        );
        assert_eq!(h.check(0.6, true, true, ALL, &mut events).joystick, None);
        assert_eq!(events.len(), 1);
        assert_eq!(events[0].kind, EventKind::JoystickTimeout);
        h.check(0.7, true, true, ALL, &mut events);
        assert_eq!(events.len(), 1, "one event per silence, not per cycle");
        h.joystick_heard(FWD, 0.8);
        assert_eq!(
            h.check(0.8, true, true, ALL, &mut events).joystick,
            Some(FWD)
        );
    }

    #[test]
    fn the_rider_link_is_lost_after_its_own_timeout_and_only_if_live_into_autonomous() {
        let mut h = Health::new(HealthConfig::default());
        let mut ev = Vec::new();
        let lost_at = |h: &mut Health, ev: &mut Vec<Event>, from: f64| {
            (0..100)
                .map(|k| from + 0.02 * f64::from(k))
                .find(|t| h.check(*t, true, true, ALL, ev).rider_link_lost)
        };
        // Live when autonomous mode begins, then silent: lost 1.5 s after the last sample.
        h.joystick_heard(Joystick::default(), 1.0);
        h.autonomous_from(1.2);
        let t = lost_at(&mut h, &mut ev, 1.2).expect("lost");
        assert!((2.5..2.56).contains(&t), "{t}");
        // Silent before autonomous mode began: no rider link to lose.
        let mut h = Health::new(HealthConfig::default());
        h.joystick_heard(Joystick::default(), 1.0);
        h.autonomous_from(2.0);
        assert_eq!(lost_at(&mut h, &mut ev, 2.0), None);
        // Heard again in autonomous mode: that stream's silence counts.
        h.joystick_heard(Joystick::default(), 4.0);
        assert!(lost_at(&mut h, &mut ev, 4.0).is_some());
    }

    #[test]
    fn a_silent_lidar_is_reported_only_where_it_matters() {
        let mut h = Health::new(HealthConfig::default());
        let mut events = Vec::new();
        let manual = Needs {
            lidar: false,
            joystick: true,
        };
        h.check(0.0, true, true, manual, &mut events);
        assert!(!h.check(1.0, true, false, manual, &mut events).lidar_ok);
        assert!(events.is_empty(), "{events:?}");
        assert!(!h.check(1.02, true, false, ALL, &mut events).lidar_ok);
        assert_eq!(events.len(), 1);
        assert!(events[0].message.contains("LiDAR"));
    }

    #[test]
    fn silent_encoders_raise_one_critical_event() {
        let mut h = Health::new(HealthConfig::default());
        let mut events = Vec::new();
        assert!(h.check(0.0, true, true, ALL, &mut events).encoders_ok);
        for k in 1..20 {
            h.check(0.05 * f64::from(k), false, true, ALL, &mut events);
        }
        assert_eq!(events.len(), 1);
        assert_eq!(events[0].kind, EventKind::SensorTimeout);
    }
}
