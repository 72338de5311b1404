//! The node: one control cycle, inputs to outputs, time passed in.
//!
//! It knows nothing of Zenoh or of wall-clock time: the bus (or the simulator's harness,
//! or a test) hands it this cycle's sensor data and commands and takes back the drive
//! command, the state to publish, and the events. Same inputs, same outputs.

use conav_protocol::{
    ChairId, Command, Event, Mode, Odometry as OdomMsg, PointCloud, Pose2, Scan, Severity, Status,
    Twist2,
};

use crate::config::NodeConfig;
use crate::hal::{EncoderReading, Hal, ImuSample};
use crate::odometry::Odometry;
use crate::perception::scan::{project, ScanConfig};
use crate::safety::{event, Gate, Supervisor};
use crate::teleop::{joystick_to_twist, RateLimiter};

/// Event kind raised when the wheel encoders fall silent.
pub const EVENT_SENSOR_TIMEOUT: &str = "sensor_timeout";
/// Encoders silent this long → stop (s).
const ENCODER_TIMEOUT_S: f64 = 0.2;

/// What the node receives in one cycle.
#[derive(Debug, Default)]
pub struct Inputs {
    pub now: f64,
    pub encoders: Option<EncoderReading>,
    pub imu: Vec<ImuSample>,
    pub cloud: Option<PointCloud>,
    pub commands: Vec<Command>,
}

/// What the node produces in one cycle.
#[derive(Debug, Clone)]
pub struct Outputs {
    /// The command the drive must execute now.
    pub command: Twist2,
    pub odom: OdomMsg,
    pub status: Status,
    pub events: Vec<Event>,
    /// The cloud received this cycle, passed on for publishing.
    pub cloud: Option<PointCloud>,
    pub scan: Option<Scan>,
}

pub struct Node {
    cfg: NodeConfig,
    chair: ChairId,
    odometry: Odometry,
    supervisor: Supervisor,
    limiter: RateLimiter,
    scan_cfg: ScanConfig,
    last_encoder_s: Option<f64>,
    encoder_lost: bool,
    cycles: u64,
}

impl Node {
    pub fn new(chair: ChairId, cfg: NodeConfig) -> Self {
        Self {
            cfg,
            chair,
            odometry: Odometry::new(cfg.geometry),
            supervisor: Supervisor::new(cfg),
            limiter: RateLimiter::default(),
            scan_cfg: ScanConfig::default(),
            last_encoder_s: None,
            encoder_lost: false,
            cycles: 0,
        }
    }

    pub fn config(&self) -> &NodeConfig {
        &self.cfg
    }

    /// Runs one cycle.
    pub fn step(&mut self, inputs: Inputs) -> Outputs {
        let now = inputs.now;
        let mut events = Vec::new();
        for cmd in inputs.commands {
            match cmd {
                Command::Joy(j) => self.supervisor.on_joystick(j, now),
                Command::Estop(e) => events.extend(self.supervisor.on_estop(e.engaged, now)),
                _ => {}
            }
        }

        if let Some(enc) = inputs.encoders {
            self.odometry.update(enc, &inputs.imu);
            self.last_encoder_s = Some(now);
        }
        let encoders_fresh = self
            .last_encoder_s
            .is_some_and(|t| now - t <= ENCODER_TIMEOUT_S);
        if encoders_fresh == self.encoder_lost && self.last_encoder_s.is_some() {
            self.encoder_lost = !encoders_fresh;
            if self.encoder_lost {
                events.push(event(
                    now,
                    EVENT_SENSOR_TIMEOUT,
                    Severity::Critical,
                    format!("wheel encoders silent for {ENCODER_TIMEOUT_S} s: stopping"),
                ));
            }
        }

        let (gate, watchdog) = self.supervisor.check(now);
        events.extend(watchdog);
        let command = match gate {
            Gate::Drive(j) if encoders_fresh => self
                .limiter
                .step(joystick_to_twist(j, &self.cfg), &self.cfg),
            Gate::Drive(_) | Gate::Stop => self.limiter.halt(),
        };

        self.cycles += 1;
        let scan = inputs.cloud.as_ref().map(|c| project(c, &self.scan_cfg));
        Outputs {
            command,
            odom: OdomMsg {
                stamp: now,
                frame: "odom".into(),
                child_frame: "base_link".into(),
                pose: self.odometry.pose(),
                twist: self.odometry.twist(),
            },
            status: Status {
                stamp: now,
                chair: self.chair.to_string(),
                mode: Mode::Manual,
                estop: self.supervisor.estop_engaged(),
                joystick_timeout: self.supervisor.joystick_timed_out(),
                awaiting_neutral: self.supervisor.awaiting_neutral(),
                command,
                cycles: self.cycles,
                pose: Pose2::default(),
                eta: 0.0,
                goal: None,
                solver: None,
                safety: Default::default(),
            },
            events,
            cloud: inputs.cloud,
            scan,
        }
    }
}

/// One cycle against real or simulated hardware: read every sensor, step, drive.
pub fn cycle(node: &mut Node, hal: &mut impl Hal, commands: Vec<Command>) -> Outputs {
    let mut imu = Vec::new();
    hal.take_samples(&mut imu);
    let inputs = Inputs {
        now: hal.now_s(),
        encoders: hal.read(),
        imu,
        cloud: hal.take_cloud(),
        commands,
    };
    let out = node.step(inputs);
    hal.send(out.command);
    out
}

#[cfg(test)]
mod tests {
    use conav_protocol::{Estop, Joystick};

    use super::*;

    fn node() -> Node {
        Node::new(ChairId::new("test").unwrap(), NodeConfig::default())
    }

    fn at(now: f64, commands: Vec<Command>) -> Inputs {
        Inputs {
            now,
            encoders: Some(EncoderReading {
                stamp: now,
                left_ticks: 0,
                right_ticks: 0,
            }),
            commands,
            ..Inputs::default()
        }
    }

    const FWD: Command = Command::Joy(Joystick {
        forward: 1.0,
        turn: 0.0,
    });

    #[test]
    fn joystick_drives_then_silence_stops_after_the_timeout() {
        let mut n = node();
        let mut t = 0.0;
        let mut v = 0.0;
        for _ in 0..50 {
            t += 0.02;
            v = n.step(at(t, vec![FWD])).command.v;
        }
        assert!(v > 0.5, "accelerated to {v}");
        let last_message = t;
        let mut stopped_at = None;
        for _ in 0..100 {
            t += 0.02;
            let out = n.step(at(t, vec![]));
            if out.command.v == 0.0 && stopped_at.is_none() {
                stopped_at = Some(t);
                assert!(out.status.joystick_timeout);
            } else if stopped_at.is_some() {
                assert_eq!(out.command.v, 0.0, "no stale command after the stop");
            }
        }
        let waited = stopped_at.expect("stopped") - last_message;
        let timeout = NodeConfig::default().joystick_timeout_s;
        assert!(waited > timeout && waited <= timeout + 0.021, "{waited}");
    }

    #[test]
    fn estop_halts_at_once_and_ignores_the_joystick() {
        let mut n = node();
        for k in 1..=50 {
            n.step(at(0.02 * f64::from(k), vec![FWD]));
        }
        let out = n.step(at(1.02, vec![FWD, Command::Estop(Estop { engaged: true })]));
        assert_eq!(out.command, Twist2::default());
        assert!(out.status.estop);
        assert_eq!(out.events.len(), 1);
        for k in 0..20 {
            let out = n.step(at(1.04 + 0.02 * f64::from(k), vec![FWD]));
            assert_eq!(out.command, Twist2::default());
        }
    }

    #[test]
    fn silent_encoders_brake_the_chair() {
        let mut n = node();
        let mut v = 0.0;
        for k in 1..=50 {
            v = n.step(at(0.02 * f64::from(k), vec![FWD])).command.v;
        }
        let mut events = Vec::new();
        let mut last = v;
        for k in 51..=120 {
            let inputs = Inputs {
                now: 0.02 * f64::from(k),
                commands: vec![FWD],
                ..Inputs::default()
            };
            let out = n.step(inputs);
            events.extend(out.events);
            last = out.command.v;
        }
        assert_eq!(last, 0.0);
        assert_eq!(
            events
                .iter()
                .filter(|e| e.kind == EVENT_SENSOR_TIMEOUT)
                .count(),
            1
        );
    }
}
