//! Events: the `event/<kind>` message and its severity, and the vocabulary of every kind
//! CoNav raises, with its usual severity and the plain words a person reads for it.
//!
//! [`EventKind`] is the one list. The robot and the simulator raise events by variant, the UI
//! bridge serves the same table to the browser app (`/static/vocabulary.js`), and a test
//! keeps docs/protocol.md in step with it.

use std::fmt;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::json::{finite, JsonMessage};
use crate::pose::Pose2;
use crate::DecodeError;

/// How much an event matters to the people watching.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    Info,
    Warning,
    Critical,
}

/// `event/<kind>`: something happened that a person should know about.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Event {
    pub stamp: f64,
    /// The same as the key's last chunk, e.g. `collision`.
    pub kind: EventKind,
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

/// What an event is about; on the wire its snake_case name, the key's last chunk.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The e-stop was engaged (critical) or released (warning).
    Estop,
    /// No joystick message for the watchdog period: the chair stops.
    JoystickTimeout,
    /// A sensor (wheel encoders, LiDAR) fell silent: the chair stops.
    SensorTimeout,
    /// A `cmd/*` payload could not be read.
    CommandRejected,
    /// A mode or a goal could not be taken.
    ModeRefused,
    /// The goal was reached.
    GoalReached,
    /// The goal was given up or not accepted.
    GoalFailed,
    /// Something new blocked the path ahead and a new path was found.
    Replanned,
    /// A goal is under way but the chair has not come closer to it for a while.
    NoProgress,
    /// The MPC failed: the chair brakes.
    SolverFallback,
    /// The collision monitor stopped motion toward an obstacle.
    SafetyStop,
    /// The chair touched something (simulator: ground truth).
    Collision,
    /// The scans no longer fit the map: the chair does not know where it is, and shared
    /// and autonomous driving stop.
    LocalisationLost,
    /// The localisation found the chair again on the map, or a person set its pose.
    Relocalised,
}

impl EventKind {
    /// Every kind, in documentation order.
    pub const ALL: [EventKind; 14] = [
        EventKind::Estop,
        EventKind::JoystickTimeout,
        EventKind::SensorTimeout,
        EventKind::CommandRejected,
        EventKind::ModeRefused,
        EventKind::GoalReached,
        EventKind::GoalFailed,
        EventKind::Replanned,
        EventKind::NoProgress,
        EventKind::SolverFallback,
        EventKind::SafetyStop,
        EventKind::Collision,
        EventKind::LocalisationLost,
        EventKind::Relocalised,
    ];

    /// The wire name: the key's last chunk and the `kind` field.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Estop => "estop",
            EventKind::JoystickTimeout => "joystick_timeout",
            EventKind::SensorTimeout => "sensor_timeout",
            EventKind::CommandRejected => "command_rejected",
            EventKind::ModeRefused => "mode_refused",
            EventKind::GoalReached => "goal_reached",
            EventKind::GoalFailed => "goal_failed",
            EventKind::Replanned => "replanned",
            EventKind::NoProgress => "no_progress",
            EventKind::SolverFallback => "solver_fallback",
            EventKind::SafetyStop => "safety_stop",
            EventKind::Collision => "collision",
            EventKind::LocalisationLost => "localisation_lost",
            EventKind::Relocalised => "relocalised",
        }
    }

    /// The kind a wire name stands for.
    pub fn parse(name: &str) -> Option<EventKind> {
        EventKind::ALL.into_iter().find(|k| k.as_str() == name)
    }

    /// How much it usually matters (an e-stop release is the one exception: a warning).
    pub fn severity(self) -> Severity {
        match self {
            EventKind::GoalReached | EventKind::Replanned => Severity::Info,
            EventKind::Estop
            | EventKind::SensorTimeout
            | EventKind::SolverFallback
            | EventKind::Collision
            | EventKind::LocalisationLost => Severity::Critical,
            EventKind::JoystickTimeout
            | EventKind::CommandRejected
            | EventKind::ModeRefused
            | EventKind::GoalFailed
            | EventKind::NoProgress
            | EventKind::SafetyStop
            | EventKind::Relocalised => Severity::Warning,
        }
    }

    /// What a rider or caregiver reads first, before the event's own message.
    pub fn label(self) -> &'static str {
        match self {
            EventKind::Estop => "emergency stop",
            EventKind::JoystickTimeout => "joystick silent: stopped",
            EventKind::SensorTimeout => "a sensor went silent: stopped",
            EventKind::CommandRejected => "a command was refused",
            EventKind::ModeRefused => "not possible now",
            EventKind::GoalReached => "goal reached",
            EventKind::GoalFailed => "goal given up",
            EventKind::Replanned => "new path around an obstacle",
            EventKind::NoProgress => "not getting closer to the goal",
            EventKind::SolverFallback => "the controller failed: braking",
            EventKind::SafetyStop => "stopped: something is very close",
            EventKind::Collision => "the chair touched something",
            EventKind::LocalisationLost => "position lost: stopped",
            EventKind::Relocalised => "position found on the map",
        }
    }

    /// An event of this kind at its usual severity.
    pub fn at(self, stamp: f64, message: impl Into<String>) -> Event {
        Event {
            stamp,
            kind: self,
            severity: self.severity(),
            message: message.into(),
            pose: None,
        }
    }

    /// The browser app's table as an ES module: `export const EVENT_KINDS = {kind: {severity,
    /// label}}`. Generated from this enum, so the page can never lack a kind.
    pub fn browser_module() -> String {
        let rows: serde_json::Map<String, serde_json::Value> = EventKind::ALL
            .iter()
            .map(|k| {
                (
                    k.as_str().to_owned(),
                    serde_json::json!({"severity": k.severity(), "label": k.label()}),
                )
            })
            .collect();
        format!(
            "// Generated by the server from conav_protocol::EventKind; do not edit.\nexport const EVENT_KINDS = Object.freeze({});\n",
            serde_json::Value::Object(rows)
        )
    }
}

impl fmt::Display for EventKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Event {
    /// The same event, placed at `pose`.
    pub fn with_pose(mut self, pose: Pose2) -> Self {
        self.pose = Some(pose);
        self
    }

    /// The same event at another severity.
    pub fn with_severity(mut self, severity: Severity) -> Self {
        self.severity = severity;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_names_round_trip_through_serde_and_parse() {
        for k in EventKind::ALL {
            let json = serde_json::to_string(&k).unwrap();
            assert_eq!(json, format!("\"{}\"", k.as_str()));
            assert_eq!(EventKind::parse(k.as_str()), Some(k));
            assert!(
                crate::Topic::event(k.as_str()).is_ok(),
                "{k} is a key chunk"
            );
        }
        assert_eq!(EventKind::parse("stuck"), None);
    }

    #[test]
    fn the_docs_list_every_kind_and_no_other() {
        let doc = include_str!("../../docs/protocol.md");
        let table: Vec<&str> = doc
            .lines()
            .skip_while(|l| !l.starts_with("| kind | from | when |"))
            .skip(2)
            .take_while(|l| l.starts_with("| `"))
            .filter_map(|l| l.split('`').nth(1))
            .collect();
        let names: Vec<&str> = EventKind::ALL.iter().map(|k| k.as_str()).collect();
        assert_eq!(table, names, "docs/protocol.md's table of event kinds");
    }

    #[test]
    fn the_browser_module_carries_every_kind() {
        let module = EventKind::browser_module();
        for k in EventKind::ALL {
            assert!(module.contains(&format!("\"{}\":", k.as_str())), "{k}");
        }
    }
}
