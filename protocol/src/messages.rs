//! The JSON messages: state the robot publishes and commands it accepts.
//!
//! Units are SI (m, s, rad, m/s, rad/s); frames follow REP-103/105 (x forward, y left,
//! z up; angles counter-clockwise; `map` → `odom` → `base_link`). docs/protocol.md has
//! an example of each.

use serde::{Deserialize, Serialize};

use crate::json::{finite, in_range, JsonMessage};
use crate::DecodeError;

/// A planar pose: position in metres, heading in radians (counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Pose2 {
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    fn validate(&self, field: &str) -> Result<(), DecodeError> {
        finite(&format!("{field}.x"), self.x)?;
        finite(&format!("{field}.y"), self.y)?;
        finite(&format!("{field}.theta"), self.theta)
    }
}

/// A planar velocity in the body frame: forward speed (m/s), yaw rate (rad/s, > 0 turns left).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Twist2 {
    pub v: f64,
    pub w: f64,
}

impl Twist2 {
    pub fn new(v: f64, w: f64) -> Self {
        Self { v, w }
    }

    fn validate(&self, field: &str) -> Result<(), DecodeError> {
        finite(&format!("{field}.v"), self.v)?;
        finite(&format!("{field}.w"), self.w)
    }
}

fn default_odom_frame() -> String {
    "odom".into()
}

fn default_base_frame() -> String {
    "base_link".into()
}

/// `state/odom` (frame `odom`) and `sim/truth` (frame `map`): where the chair is and how it moves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Time of the estimate, seconds on the robot's clock (simulated time in the simulator).
    pub stamp: f64,
    /// The frame `pose` is expressed in.
    #[serde(default = "default_odom_frame")]
    pub frame: String,
    /// The frame that moves: always `base_link`.
    #[serde(default = "default_base_frame")]
    pub child_frame: String,
    pub pose: Pose2,
    /// Velocity of `base_link` in its own frame.
    pub twist: Twist2,
}

impl JsonMessage for Odometry {
    const SCHEMA: &'static str = "conav.odom";
    const VERSION_REQUIRED: bool = true;
    fn validate(&self) -> Result<(), DecodeError> {
        finite("stamp", self.stamp)?;
        self.pose.validate("pose")?;
        self.twist.validate("twist")
    }
}

/// `cmd/joy`: the rider's joystick, both axes in [−1, 1].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joystick {
    /// Forward deflection: 1 = full speed ahead, −1 = full reverse.
    pub forward: f64,
    /// Turn deflection: > 0 turns counter-clockwise (left), REP-103.
    pub turn: f64,
}

impl JsonMessage for Joystick {
    const SCHEMA: &'static str = "conav.joy";
    const VERSION_REQUIRED: bool = false;
    fn validate(&self) -> Result<(), DecodeError> {
        in_range("forward", self.forward, -1.0, 1.0)?;
        in_range("turn", self.turn, -1.0, 1.0)
    }
}

/// `cmd/estop`: engage (latch) or release the emergency stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Estop {
    pub engaged: bool,
}

impl JsonMessage for Estop {
    const SCHEMA: &'static str = "conav.estop";
    const VERSION_REQUIRED: bool = false;
    fn validate(&self) -> Result<(), DecodeError> {
        Ok(())
    }
}

/// Who decides where the chair goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The joystick drives, with speed and acceleration limits only.
    #[default]
    Manual,
    /// The joystick and the plan are blended.
    Shared,
    /// The plan drives; the joystick is ignored.
    Autonomous,
}

/// `state/status`: the node's state at a glance, 5 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Status {
    pub stamp: f64,
    pub chair: String,
    pub mode: Mode,
    /// The e-stop latch: while true the chair is held stopped.
    pub estop: bool,
    /// True while no joystick message arrived within the watchdog period.
    pub joystick_timeout: bool,
    /// True after an e-stop release until the joystick has been seen at neutral.
    pub awaiting_neutral: bool,
    /// The velocity command sent to the drive this cycle.
    pub command: Twist2,
    /// Node cycles since start.
    pub cycles: u64,
}

impl JsonMessage for Status {
    const SCHEMA: &'static str = "conav.status";
    const VERSION_REQUIRED: bool = true;
    fn validate(&self) -> Result<(), DecodeError> {
        finite("stamp", self.stamp)?;
        self.command.validate("command")
    }
}

/// How much an event matters to the people watching.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    Info,
    Warning,
    Critical,
}

/// `event/<kind>`: something happened that a person should know about.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub stamp: f64,
    /// The same as the key's last chunk, e.g. `collision`.
    pub kind: String,
    pub severity: Severity,
    /// In plain words.
    pub message: String,
    /// Where it happened, when known (frame named by the event; `map` for the simulator's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<Pose2>,
}

impl JsonMessage for Event {
    const SCHEMA: &'static str = "conav.event";
    const VERSION_REQUIRED: bool = true;
    fn validate(&self) -> Result<(), DecodeError> {
        finite("stamp", self.stamp)?;
        match &self.pose {
            Some(p) => p.validate("pose"),
            None => Ok(()),
        }
    }
}

/// The most beams a scan may carry (a 0.1° full circle).
pub const SCAN_MAX_BEAMS: usize = 3600;

/// `sensor/scan`: a planar projection of the LiDAR cloud, for user interfaces.
///
/// Beam `i` points at `angle_min + i·angle_increment` in `frame`; `null` means no return.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scan {
    pub stamp: f64,
    #[serde(default = "default_base_frame")]
    pub frame: String,
    pub angle_min: f64,
    pub angle_increment: f64,
    pub range_min: f64,
    pub range_max: f64,
    pub ranges: Vec<Option<f64>>,
}

impl JsonMessage for Scan {
    const SCHEMA: &'static str = "conav.scan";
    const VERSION_REQUIRED: bool = true;
    fn validate(&self) -> Result<(), DecodeError> {
        finite("stamp", self.stamp)?;
        finite("angle_min", self.angle_min)?;
        in_range("angle_increment", self.angle_increment, 1e-6, 1.0)?;
        in_range("range_min", self.range_min, 0.0, 1e4)?;
        in_range("range_max", self.range_max, self.range_min, 1e4)?;
        if self.ranges.len() > SCAN_MAX_BEAMS {
            return Err(DecodeError::Field {
                field: "ranges".into(),
                problem: format!("{} beams, at most {SCAN_MAX_BEAMS}", self.ranges.len()),
            });
        }
        for (i, r) in self.ranges.iter().enumerate() {
            if let Some(r) = r {
                in_range(&format!("ranges[{i}]"), *r, 0.0, 1e4)?;
            }
        }
        Ok(())
    }
}
