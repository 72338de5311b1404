//! The JSON messages: state the robot publishes and commands it accepts.
//!
//! Units are SI (m, s, rad, m/s, rad/s); frames follow REP-103/105 (x forward, y left,
//! z up; angles counter-clockwise; `map` → `odom` → `base_link`). docs/protocol.md has
//! an example of each.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::json::{finite, in_range, JsonMessage};
use crate::pose::{Pose2, Twist2};
use crate::DecodeError;

fn default_odom_frame() -> String {
    "odom".into()
}

fn default_base_frame() -> String {
    "base_link".into()
}

/// `state/odom` (frame `odom`) and `sim/truth` (frame `map`): where the chair is and how it moves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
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

/// A joystick's deflection, both axes in [−1, 1].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Joystick {
    /// Forward deflection: 1 = full speed ahead, −1 = full reverse.
    pub forward: f64,
    /// Turn deflection: > 0 turns counter-clockwise (left), REP-103.
    pub turn: f64,
}

/// Where a pose estimate came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// Wheel + gyro odometry placed by the initial pose: drifts with distance.
    Odometry,
    /// A LiDAR revolution registered against the local map, fused with the odometry.
    LidarOdometry,
    /// That, and matched against the chair's map: bounded to it (localisation).
    Map,
    /// The LiDAR matched too little; the odometry carried the pose this revolution.
    OdometryFallback,
}

/// `state/pose`: the chair's pose in `map`, and how well it is known.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PoseEstimate {
    pub stamp: f64,
    pub frame: String,
    /// `base_link` in `map`.
    pub pose: Pose2,
    pub source: PoseSource,
    /// Scan points paired with the map (0 without the LiDAR odometry).
    #[serde(default)]
    pub matches: u32,
    /// Directions the scan saw poorly and the wheels carried (a bare corridor's axis: 1).
    #[serde(default)]
    pub degenerate: u32,
    /// On a given map: the share of this revolution's returns that lie on the map's walls
    /// (0–1), the localisation's quality figure. Absent without a map to check against.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_fit: Option<f64>,
    /// The localisation does not know where the chair is: shared and autonomous driving
    /// stop until it recovers or a person sets the pose (`cmd/initial_pose`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub lost: bool,
    /// What the SLAM stage is doing: building the map as it goes, localising on a given
    /// one, or (without a map) odometry alone.
    #[serde(default)]
    pub slam: SlamMode,
}

/// The SLAM stage's mode, on `state/pose`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SlamMode {
    /// Building the map while localising in it.
    Mapping,
    /// On a fixed map (a survey or a map file), checked against it every revolution.
    Localisation,
    /// No map: odometry placed by the initial pose.
    #[default]
    Odometry,
}

impl JsonMessage for PoseEstimate {
    const SCHEMA: &'static str = "conav.pose";
    const VERSION_REQUIRED: bool = true;
    fn validate(&self) -> Result<(), DecodeError> {
        finite("stamp", self.stamp)?;
        self.pose.validate("pose")
    }
}

/// `cmd/joy`: one sample of an input device's stick, and who sends it.
///
/// One source owns the stick at a time: the first to stream, until it sends `release` or
/// falls silent (see docs/protocol.md). The UI bridge names each browser itself.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JoyCommand {
    pub forward: f64,
    pub turn: f64,
    /// The input device (1–64 of `[A-Za-z0-9_-]`); absent: `unnamed`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// The owner hands the stick over (the deflection is ignored).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub release: bool,
}

/// The source of a `cmd/joy` that names none.
pub const UNNAMED_SOURCE: &str = "unnamed";

impl JoyCommand {
    pub fn stick(&self) -> Joystick {
        Joystick {
            forward: self.forward,
            turn: self.turn,
        }
    }

    pub fn source(&self) -> &str {
        self.source.as_deref().unwrap_or(UNNAMED_SOURCE)
    }
}

impl From<Joystick> for JoyCommand {
    fn from(j: Joystick) -> Self {
        Self {
            forward: j.forward,
            turn: j.turn,
            ..Self::default()
        }
    }
}

impl JsonMessage for JoyCommand {
    const SCHEMA: &'static str = "conav.joy";
    const VERSION_REQUIRED: bool = false;
    fn validate(&self) -> Result<(), DecodeError> {
        in_range("forward", self.forward, -1.0, 1.0)?;
        in_range("turn", self.turn, -1.0, 1.0)?;
        match &self.source {
            Some(s) if crate::keys::ChairId::new(s).is_err() => Err(DecodeError::Field {
                field: "source".into(),
                problem: "use 1-64 characters of A-Z, a-z, 0-9, '_' or '-'".into(),
            }),
            _ => Ok(()),
        }
    }
}

/// `cmd/estop`: engage (latch) or release the emergency stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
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
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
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
    /// True after an e-stop release until the rider renews the goal or resumes it: no
    /// plan-driven motion (shared, autonomous) before.
    #[serde(default)]
    pub awaiting_resume: bool,
    /// The input source that holds the joystick (see `cmd/joy`), if one does.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joystick_owner: Option<String>,
    /// The velocity command sent to the drive this cycle.
    pub command: Twist2,
    /// Node cycles since start.
    pub cycles: u64,
    /// The pose estimate in `map` (the odometry placed by the initial pose).
    #[serde(default)]
    pub pose: Pose2,
    /// The blend weight η of shared control (0 outside shared mode).
    #[serde(default)]
    pub eta: f64,
    /// The rider's share of the driving: η averaged over the time spent in shared mode
    /// since the node started (0 = the plan drove, 1 = the rider did; 0 before any).
    #[serde(default)]
    pub rider_share: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<GoalStatus>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverReport>,
    #[serde(default)]
    pub safety: SafetyState,
    /// Why the chair is held still when it would otherwise move, in plain words (e.g.
    /// "waiting for the rider's joystick"); absent while nothing holds it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waiting: Option<String>,
    /// The map's named destinations where they are on it: for goal pickers and for drawing
    /// them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub places: Vec<Place>,
    /// The chair's footprint, length and width (m), centred on `pose`, for drawing it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub footprint_m: Option<[f64; 2]>,
    /// The distance from the footprint to the nearest obstacle the chair perceives (m);
    /// absent when it perceives none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clearance_m: Option<f64>,
    /// A real chair's devices, as its process sees them (absent in the simulator, whose
    /// sensors are in-process).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub devices: Vec<DeviceStatus>,
    /// A real chair's control cycle on the wall clock over the last minute: a chair that
    /// falls behind shows here.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycle: Option<CycleTiming>,
    /// Whose blend shared control runs with, once a rider is named (`cmd/rider`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blend: Option<BlendStatus>,
}

/// One device of a real chair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct DeviceStatus {
    /// `lidar`, `imu`, `board`.
    pub name: String,
    /// Where its data comes from, as the chair's file says (`udp:0.0.0.0`, `serial:/dev/…`).
    pub source: String,
    /// Delivering now.
    pub ok: bool,
    /// What it delivers per second over the last second (revolutions, samples, count
    /// messages).
    pub rate_hz: f64,
    /// In plain words: what is wrong, or what it has counted (lost, refused, skipped).
    pub detail: String,
}

/// The control cycle's wall-clock time (ms).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CycleTiming {
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    /// Cycles that took longer than the period.
    pub overruns: u64,
}

/// A named destination and its pose in `map`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Place {
    pub name: String,
    pub pose: Pose2,
}

impl JsonMessage for Status {
    const SCHEMA: &'static str = "conav.status";
    /// 2: `destinations` (the names alone) dropped; `places` has them with their poses.
    const VERSION: u32 = 2;
    const VERSION_REQUIRED: bool = true;
    fn validate(&self) -> Result<(), DecodeError> {
        finite("stamp", self.stamp)?;
        self.command.validate("command")
    }
}

/// The most beams a scan may carry (a 0.1° full circle).
pub const SCAN_MAX_BEAMS: usize = 3600;
/// The most camera or drop-off points a scan may carry.
pub const SCAN_MAX_POINTS: usize = 8192;

/// `sensor/scan`: a planar projection of the LiDAR cloud, for user interfaces.
///
/// Beam `i` points at `angle_min + i·angle_increment` in `frame`; `null` means no return.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Scan {
    pub stamp: f64,
    #[serde(default = "default_base_frame")]
    pub frame: String,
    pub angle_min: f64,
    pub angle_increment: f64,
    pub range_min: f64,
    pub range_max: f64,
    pub ranges: Vec<Option<f64>>,
    /// Remembered obstacles only the RGB-D camera saw (below the LiDAR), as (x, y) in
    /// `frame` (m).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub camera: Vec<[f64; 2]>,
    /// Where the camera saw the floor end (drop-offs: no-go), as (x, y) in `frame` (m).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub drops: Vec<[f64; 2]>,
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
        for (name, points) in [("camera", &self.camera), ("drops", &self.drops)] {
            if points.len() > SCAN_MAX_POINTS {
                return Err(DecodeError::Field {
                    field: name.into(),
                    problem: format!("{} points, at most {SCAN_MAX_POINTS}", points.len()),
                });
            }
            for (i, p) in points.iter().enumerate() {
                finite(&format!("{name}[{i}][0]"), p[0])?;
                finite(&format!("{name}[{i}][1]"), p[1])?;
            }
        }
        Ok(())
    }
}

/// A rectangle on the floor of the `map` frame (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Zone {
    pub min: [f64; 2],
    pub max: [f64; 2],
}

impl Zone {
    pub fn contains(&self, x: f64, y: f64) -> bool {
        (self.min[0]..=self.max[0]).contains(&x) && (self.min[1]..=self.max[1]).contains(&y)
    }
}

/// The most no-go zones and via points a preference message may carry.
pub const MAX_ZONES: usize = 32;
pub const MAX_VIA: usize = 16;

fn default_wall_distance() -> f64 {
    0.8
}

fn default_wall_weight() -> f64 {
    1.0
}

/// `cmd/preferences`: how the rider likes to be driven; the global planner's cost layer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Preferences {
    /// Preferred clearance from walls and obstacles (m); closer costs more.
    #[serde(default = "default_wall_distance")]
    pub wall_distance_m: f64,
    /// How much the clearance preference weighs against path length (0 = ignore it).
    #[serde(default = "default_wall_weight")]
    pub wall_weight: f64,
    /// Areas never to enter.
    #[serde(default)]
    pub no_go: Vec<Zone>,
    /// Points to pass through, in order, on the way to the goal (m, `map`).
    #[serde(default)]
    pub via: Vec<[f64; 2]>,
}

impl Default for Preferences {
    fn default() -> Self {
        Self {
            wall_distance_m: default_wall_distance(),
            wall_weight: default_wall_weight(),
            no_go: Vec::new(),
            via: Vec::new(),
        }
    }
}

impl JsonMessage for Preferences {
    const SCHEMA: &'static str = "conav.preferences";
    const VERSION_REQUIRED: bool = false;
    fn validate(&self) -> Result<(), DecodeError> {
        in_range("wall_distance_m", self.wall_distance_m, 0.0, 5.0)?;
        in_range("wall_weight", self.wall_weight, 0.0, 100.0)?;
        if self.no_go.len() > MAX_ZONES {
            return Err(DecodeError::Field {
                field: "no_go".into(),
                problem: format!("at most {MAX_ZONES} zones"),
            });
        }
        if self.via.len() > MAX_VIA {
            return Err(DecodeError::Field {
                field: "via".into(),
                problem: format!("at most {MAX_VIA} points"),
            });
        }
        for (i, z) in self.no_go.iter().enumerate() {
            for (k, v) in z.min.iter().chain(&z.max).enumerate() {
                finite(
                    &format!("no_go[{i}].{}", if k < 2 { "min" } else { "max" }),
                    *v,
                )?;
            }
            if z.min[0] > z.max[0] || z.min[1] > z.max[1] {
                return Err(DecodeError::Field {
                    field: format!("no_go[{i}]"),
                    problem: "min must not exceed max".into(),
                });
            }
        }
        for (i, p) in self.via.iter().enumerate() {
            finite(&format!("via[{i}]"), p[0])?;
            finite(&format!("via[{i}]"), p[1])?;
        }
        Ok(())
    }
}

/// `cmd/goal`: where to go — a pose, a named destination, or cancel. Exactly one.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GoalCommand {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<Pose2>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub destination: Option<String>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub cancel: bool,
    /// Go on toward the current goal after an e-stop release (which holds the chair until
    /// the rider says so).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub resume: bool,
}

/// `cmd/initial_pose`: where the chair is in `map`, as a rider or caregiver sets it (on a
/// map, or from a known spot): the localisation starts again from there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InitialPose {
    pub pose: Pose2,
}

impl JsonMessage for InitialPose {
    const SCHEMA: &'static str = "conav.initial_pose";
    const VERSION_REQUIRED: bool = false;
    fn validate(&self) -> Result<(), DecodeError> {
        self.pose.validate("pose")
    }
}

impl JsonMessage for GoalCommand {
    const SCHEMA: &'static str = "conav.goal";
    const VERSION_REQUIRED: bool = false;
    fn validate(&self) -> Result<(), DecodeError> {
        let given = usize::from(self.pose.is_some())
            + usize::from(self.destination.is_some())
            + usize::from(self.cancel)
            + usize::from(self.resume);
        if given != 1 {
            return Err(DecodeError::Field {
                field: "(message)".into(),
                problem:
                    "give exactly one of `pose`, `destination`, `cancel: true` or `resume: true`"
                        .into(),
            });
        }
        if let Some(p) = &self.pose {
            p.validate("pose")?;
        }
        if let Some(d) = &self.destination {
            if d.is_empty() || d.len() > 64 {
                return Err(DecodeError::Field {
                    field: "destination".into(),
                    problem: "1 to 64 characters".into(),
                });
            }
        }
        Ok(())
    }
}

/// `cmd/rider`: who rides now (a caregiver's choice), so that shared control blends with
/// the λ and window learned for them; `reset: true` also sets theirs back to the chair's
/// fixed blend. A rider id is 1 to 64 letters, digits, `-`, `_` or `.`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RiderCommand {
    pub rider: String,
    #[serde(default)]
    pub reset: bool,
}

/// True for a valid rider id.
pub fn rider_id_ok(id: &str) -> bool {
    (1..=64).contains(&id.len())
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
}

impl JsonMessage for RiderCommand {
    const SCHEMA: &'static str = "conav.rider";
    const VERSION_REQUIRED: bool = false;
    fn validate(&self) -> Result<(), DecodeError> {
        if !rider_id_ok(&self.rider) {
            return Err(DecodeError::Field {
                field: "rider".into(),
                problem: "1 to 64 letters, digits, '-', '_' or '.'".into(),
            });
        }
        Ok(())
    }
}

/// The blend a rider's shared control runs with, learned from how often and how long they
/// override the plan (see docs/shared-control.md): kept with the rider's profile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RiderBlend {
    /// λ of η = 1 − exp(−λ·k).
    pub lambda: f64,
    /// The window that k counts deflected samples over (s).
    pub window_s: f64,
    /// The overrides it was learned from (0: the chair's fixed blend).
    pub overrides: u32,
}

impl RiderBlend {
    /// Checks a stored or received blend: λ in (0, 10], the window in (0, 60] s.
    pub fn validate(&self, field: &str) -> Result<(), DecodeError> {
        in_range(&format!("{field}.lambda"), self.lambda, 1e-6, 10.0)?;
        in_range(&format!("{field}.window_s"), self.window_s, 1e-3, 60.0)
    }
}

/// A rider's session as the node takes it (`cmd/rider` with the blend the main loop kept
/// for them, if it kept one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RiderSession {
    pub rider: String,
    #[serde(default)]
    pub reset: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kept: Option<RiderBlend>,
}

/// `state/status`'s word on the blend: whose, and what it is now.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct BlendStatus {
    pub rider: String,
    /// Whether it learns (the chair's setting `blend.learn.on`).
    pub learning: bool,
    pub blend: RiderBlend,
}

/// `cmd/mode`: switch between manual, shared and autonomous driving.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ModeCommand {
    pub mode: Mode,
}

impl JsonMessage for ModeCommand {
    const SCHEMA: &'static str = "conav.mode";
    const VERSION_REQUIRED: bool = false;
    fn validate(&self) -> Result<(), DecodeError> {
        Ok(())
    }
}

/// The most tracks one `state/tracks` message may carry.
pub const MAX_TRACKS: usize = 500;

/// `state/tracks`: what the robot tracks that moves or may move, in `map`, once a LiDAR
/// revolution: confirmed tracks of things the static map does not explain, each with its
/// velocity; `person` once it has been seen to walk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Tracks {
    pub stamp: f64,
    pub frame: String,
    pub tracks: Vec<TrackedObject>,
}

/// One track.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrackedObject {
    /// Stable while the track lives; never reused.
    pub id: u64,
    /// Position (m) and velocity (m/s) in `frame`.
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    /// Position uncertainty (m, one σ, the larger axis).
    pub sigma_m: f64,
    /// It has walked: a person, kept at personal-space distance.
    pub person: bool,
    /// Its radius as the robot takes it (m).
    pub radius_m: f64,
}

impl JsonMessage for Tracks {
    const SCHEMA: &'static str = "conav.tracks";
    const VERSION_REQUIRED: bool = true;
    fn validate(&self) -> Result<(), DecodeError> {
        finite("stamp", self.stamp)?;
        if self.tracks.len() > MAX_TRACKS {
            return Err(DecodeError::Field {
                field: "tracks".into(),
                problem: format!("{} tracks, at most {MAX_TRACKS}", self.tracks.len()),
            });
        }
        for (i, t) in self.tracks.iter().enumerate() {
            for (name, v) in [("x", t.x), ("y", t.y), ("vx", t.vx), ("vy", t.vy)] {
                finite(&format!("tracks[{i}].{name}"), v)?;
            }
            in_range(&format!("tracks[{i}].sigma_m"), t.sigma_m, 0.0, 1e4)?;
            in_range(&format!("tracks[{i}].radius_m"), t.radius_m, 0.0, 100.0)?;
        }
        Ok(())
    }
}

/// The most points a published path or horizon may carry.
pub const MAX_PATH_POINTS: usize = 20_000;

/// `plan/global`: the global path, in `map`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct GlobalPlan {
    pub stamp: f64,
    pub frame: String,
    pub goal: Pose2,
    pub length_m: f64,
    pub points: Vec<[f64; 2]>,
}

impl JsonMessage for GlobalPlan {
    const SCHEMA: &'static str = "conav.plan_global";
    const VERSION_REQUIRED: bool = true;
    fn validate(&self) -> Result<(), DecodeError> {
        finite("stamp", self.stamp)?;
        self.goal.validate("goal")?;
        if self.points.len() > MAX_PATH_POINTS {
            return Err(DecodeError::Field {
                field: "points".into(),
                problem: format!("at most {MAX_PATH_POINTS}"),
            });
        }
        for (i, p) in self.points.iter().enumerate() {
            finite(&format!("points[{i}]"), p[0])?;
            finite(&format!("points[{i}]"), p[1])?;
        }
        Ok(())
    }
}

/// What the MPC solver did this cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SolverReport {
    pub status: String,
    pub ok: bool,
    pub iterations: u32,
    pub solve_time_ms: f64,
    /// The largest barrier slack used (m); > 0 means a barrier had to give.
    pub slack_max: f64,
}

/// `plan/local`: the shared controller's horizon, in `map`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LocalPlan {
    pub stamp: f64,
    pub frame: String,
    /// The blend weight η: 0 = the plan leads, 1 = the rider leads.
    pub eta: f64,
    /// The MPC's predicted states.
    pub predicted: Vec<Pose2>,
    /// ŝ: the blended reference it tracked.
    pub reference: Vec<Pose2>,
    /// s_user: the rider's command rolled out.
    pub user: Vec<Pose2>,
    /// s_global: the global path sampled at the reference speed.
    pub global: Vec<Pose2>,
    pub solver: SolverReport,
}

impl JsonMessage for LocalPlan {
    const SCHEMA: &'static str = "conav.plan_local";
    const VERSION_REQUIRED: bool = true;
    fn validate(&self) -> Result<(), DecodeError> {
        finite("stamp", self.stamp)?;
        in_range("eta", self.eta, 0.0, 1.0)?;
        for (name, v) in [
            ("predicted", &self.predicted),
            ("reference", &self.reference),
            ("user", &self.user),
            ("global", &self.global),
        ] {
            if v.len() > MAX_PATH_POINTS {
                return Err(DecodeError::Field {
                    field: name.into(),
                    problem: format!("at most {MAX_PATH_POINTS}"),
                });
            }
            for (i, p) in v.iter().enumerate() {
                p.validate(&format!("{name}[{i}]"))?;
            }
        }
        Ok(())
    }
}

/// Where a goal stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum GoalState {
    Active,
    Reached,
    Failed,
    Cancelled,
}

/// The goal part of the status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct GoalStatus {
    pub state: GoalState,
    pub target: Pose2,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub destination: Option<String>,
    /// Path length still to go (m).
    pub remaining_m: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// The safety supervisor's verdict this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum SafetyState {
    #[default]
    Clear,
    /// Something is in the slow-down zone: speed is capped.
    Slow,
    /// Something is in the stop zone: motion toward it is stopped.
    Stop,
}
