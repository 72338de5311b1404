//! conav-protocol: the one protocol every CoNav part speaks.
//!
//! Key expressions ([`keys`]), JSON messages ([`messages`], coded by [`json`]) and the
//! binary cloud and depth layouts ([`cloud`], [`depth`]). Pure data and codecs: no I/O, no async, and no decoder
//! panics on any input; each failure is a [`DecodeError`] that names the field at fault.
//! docs/protocol.md is the reader's version of this crate.

pub mod cloud;
pub mod depth;
pub mod error;
pub mod events;
pub mod grid;
pub mod json;
pub mod keys;
pub mod messages;
pub mod pose;
pub mod ros2;
pub mod vlp16;

pub use cloud::{decode_cloud, encode_cloud, CloudPoint, Mount, PointCloud};
pub use depth::{decode_depth, encode_depth, DepthImage, Intrinsics};
pub use error::DecodeError;
pub use events::{Event, EventKind, Severity};
pub use grid::{decode_grid, encode_grid, OccupancyGrid};
pub use json::{bounded, decode, encode, JsonMessage};
pub use keys::{key, parse_key, ChairId, Direction, KeyError, Topic};
pub use messages::{
    rider_id_ok, BlendStatus, CycleTiming, DeviceStatus, Estop, GlobalPlan, GoalCommand, GoalState,
    GoalStatus, InitialPose, JoyCommand, Joystick, LocalPlan, Mode, ModeCommand, Odometry, Place,
    PoseEstimate, PoseSource, Preferences, RiderBlend, RiderCommand, RiderSession, SafetyState,
    Scan, SlamMode, SolverReport, Status, TrackedObject, Tracks, Zone, UNNAMED_SOURCE,
};
pub use pose::{Pose2, Twist2};

/// A command payload larger than this is refused before it is parsed (bytes).
pub const MAX_COMMAND_BYTES: usize = 64 * 1024;
/// What is echoed of a refused input (in events, logs, error frames) is cut at this (bytes).
pub const MAX_ECHO_BYTES: usize = 200;

impl Command {
    /// A `cmd/joy` with this deflection from an unnamed source.
    pub fn joy(forward: f64, turn: f64) -> Self {
        Command::Joy(Joystick { forward, turn }.into())
    }
}

/// A command the robot acts on, decoded from a `cmd/*` sample. (Serialised, for cycle
/// recordings, as `{"joy": {...}}`, `{"mode": "shared"}`, …)
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Command {
    Joy(JoyCommand),
    Estop(Estop),
    Mode(Mode),
    Goal(GoalCommand),
    Preferences(Preferences),
    InitialPose(InitialPose),
    Rider(RiderSession),
}

/// Decodes the payload of a command key (at most [`MAX_COMMAND_BYTES`]).
pub fn decode_command(topic: &Topic, payload: &[u8]) -> Result<Command, DecodeError> {
    if payload.len() > MAX_COMMAND_BYTES {
        return Err(DecodeError::TooLarge {
            bytes: payload.len(),
            max: MAX_COMMAND_BYTES,
        });
    }
    match topic {
        Topic::Joy => decode::<JoyCommand>(payload).map(Command::Joy),
        Topic::Estop => decode::<Estop>(payload).map(Command::Estop),
        Topic::Mode => decode::<ModeCommand>(payload).map(|m| Command::Mode(m.mode)),
        Topic::Goal => decode::<GoalCommand>(payload).map(Command::Goal),
        Topic::Preferences => decode::<Preferences>(payload).map(Command::Preferences),
        Topic::InitialPose => decode::<InitialPose>(payload).map(Command::InitialPose),
        Topic::Rider => decode::<RiderCommand>(payload).map(|r| {
            Command::Rider(RiderSession {
                rider: r.rider,
                reset: r.reset,
                kept: None,
            })
        }),
        other => Err(DecodeError::Unsupported(other.suffix())),
    }
}

/// The Zenoh encoding the robot uses for `topic`, where it publishes one.
pub fn encoding_for(topic: &Topic) -> Option<String> {
    Some(match topic {
        Topic::Odom | Topic::Truth => Odometry::encoding(),
        Topic::Pose => PoseEstimate::encoding(),
        Topic::Status => Status::encoding(),
        Topic::Tracks => Tracks::encoding(),
        Topic::Scan => Scan::encoding(),
        Topic::Cloud => cloud::CLOUD_ENCODING.into(),
        Topic::Depth => depth::DEPTH_ENCODING.into(),
        Topic::Event(_) => Event::encoding(),
        Topic::Joy => JoyCommand::encoding(),
        Topic::Estop => Estop::encoding(),
        Topic::Mode => ModeCommand::encoding(),
        Topic::Goal => GoalCommand::encoding(),
        Topic::Preferences => Preferences::encoding(),
        Topic::InitialPose => InitialPose::encoding(),
        Topic::Rider => RiderCommand::encoding(),
        Topic::PlanGlobal => GlobalPlan::encoding(),
        Topic::PlanLocal => LocalPlan::encoding(),
        Topic::Grid => grid::GRID_ENCODING.into(),
        Topic::Alive => return None,
    })
}

/// The schema name and JSON Schema of a topic's JSON messages (None: a binary topic, or
/// none at all).
pub fn json_schema_for(topic: &Topic) -> Option<(String, serde_json::Value)> {
    fn of<M: JsonMessage + schemars::JsonSchema>() -> Option<(String, serde_json::Value)> {
        Some((<M as JsonMessage>::schema_id(), json::json_schema::<M>()))
    }
    match topic {
        Topic::Odom | Topic::Truth => of::<Odometry>(),
        Topic::Pose => of::<PoseEstimate>(),
        Topic::Status => of::<Status>(),
        Topic::Tracks => of::<Tracks>(),
        Topic::Scan => of::<Scan>(),
        Topic::Event(_) => of::<Event>(),
        Topic::Joy => of::<JoyCommand>(),
        Topic::Estop => of::<Estop>(),
        Topic::Mode => of::<ModeCommand>(),
        Topic::Goal => of::<GoalCommand>(),
        Topic::Preferences => of::<Preferences>(),
        Topic::InitialPose => of::<InitialPose>(),
        Topic::Rider => of::<RiderCommand>(),
        Topic::PlanGlobal => of::<GlobalPlan>(),
        Topic::PlanLocal => of::<LocalPlan>(),
        Topic::Grid | Topic::Cloud | Topic::Depth | Topic::Alive => None,
    }
}

/// Checks a payload against the schema of its topic, the way the robot would read it.
///
/// Returns the payload as JSON for display: JSON messages as they are, binary ones as a
/// summary (schema, size, point count), never dumped.
pub fn describe(topic: &Topic, payload: &[u8]) -> Result<serde_json::Value, DecodeError> {
    use serde_json::{json, to_value, Value};
    fn show<M: JsonMessage>(payload: &[u8]) -> Result<Value, DecodeError> {
        let msg = decode::<M>(payload)?;
        let mut v = to_value(&msg).unwrap_or(Value::Null);
        if let Value::Object(map) = &mut v {
            map.insert("version".into(), Value::from(M::VERSION));
        }
        Ok(v)
    }
    match topic {
        Topic::Odom | Topic::Truth => show::<Odometry>(payload),
        Topic::Pose => show::<PoseEstimate>(payload),
        Topic::Status => show::<Status>(payload),
        Topic::Tracks => show::<Tracks>(payload),
        Topic::Scan => show::<Scan>(payload),
        Topic::Event(_) => show::<Event>(payload),
        Topic::Joy => show::<JoyCommand>(payload),
        Topic::Estop => show::<Estop>(payload),
        Topic::Mode => show::<ModeCommand>(payload),
        Topic::Goal => show::<GoalCommand>(payload),
        Topic::Preferences => show::<Preferences>(payload),
        Topic::InitialPose => show::<InitialPose>(payload),
        Topic::Rider => show::<RiderCommand>(payload),
        Topic::PlanGlobal => show::<GlobalPlan>(payload),
        Topic::PlanLocal => show::<LocalPlan>(payload),
        Topic::Grid => {
            let g = grid::decode_grid(payload)?;
            Ok(
                json!({"schema": "conav.grid.v1", "bytes": payload.len(), "stamp": g.stamp,
                "width": g.width, "height": g.height, "resolution": g.resolution_m, "origin": g.origin}),
            )
        }
        Topic::Cloud => {
            let (stamp, points) = cloud::peek_cloud(payload)?;
            Ok(
                json!({"schema": "conav.cloud.v1", "bytes": payload.len(), "stamp": stamp, "points": points}),
            )
        }
        Topic::Depth => {
            let d = depth::decode_depth(payload)?;
            let valid = d.depth_mm.iter().filter(|&&v| v > 0).count();
            Ok(
                json!({"schema": "conav.depth.v1", "bytes": payload.len(), "stamp": d.stamp,
                "width": d.width, "height": d.height, "valid_pixels": valid}),
            )
        }
        other => Err(DecodeError::Unsupported(other.suffix())),
    }
}

#[cfg(test)]
mod tests;
