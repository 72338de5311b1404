//! Key expressions: every key CoNav speaks on lives under `conav/<chair>/…`.
//!
//! Callers never paste strings together: they build a [`Topic`] and ask for its key with
//! [`key`], or turn a received key back into a chair and a topic with [`parse_key`]. The
//! table in [`Topic::suffix`] is the single place where the key layout is written down
//! (docs/protocol.md mirrors it).

use std::fmt;

use thiserror::Error;

use crate::events::EventKind;

/// The first chunk of every key.
pub const ROOT: &str = "conav";

/// A key chunk that names something (a chair, an event kind): 1–64 characters of
/// `[A-Za-z0-9_-]`, so it can never contain Zenoh's `/`, `*`, `$`, `?` or `#`.
fn check_chunk(what: &'static str, s: &str) -> Result<(), KeyError> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
    if s.is_empty() || s.len() > 64 || !s.chars().all(ok_char) {
        return Err(KeyError::BadChunk {
            what,
            value: s.to_owned(),
        });
    }
    Ok(())
}

/// The identifier of one chair on a Zenoh network, e.g. `chair1`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ChairId(String);

impl ChairId {
    /// Checks that `id` is usable as a key chunk.
    pub fn new(id: &str) -> Result<Self, KeyError> {
        check_chunk("chair id", id)?;
        Ok(Self(id.to_owned()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for ChairId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for ChairId {
    type Err = KeyError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

/// What a key is about, below `conav/<chair>/`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Topic {
    /// `state/odom`: the node's odometry estimate (odom → base_link), 50 Hz.
    Odom,
    /// `state/pose`: the chair's pose in `map` and how it was found, 10 Hz.
    Pose,
    /// `state/status`: mode, safety state, watchdogs, 5 Hz.
    Status,
    /// `state/tracks`: people and other things that move, tracked, 10 Hz.
    Tracks,
    /// `sensor/scan`: a 2D projection of the LiDAR cloud for user interfaces, 10 Hz.
    Scan,
    /// `sensor/cloud`: the LiDAR cloud, binary, 10 Hz.
    Cloud,
    /// `sensor/depth`: the RGB-D camera's depth image, binary, 5 Hz for clients.
    Depth,
    /// `map/grid`: the occupancy grid.
    Grid,
    /// `plan/global`: the global path.
    PlanGlobal,
    /// `plan/local`: the MPC's prediction and references.
    PlanLocal,
    /// `cmd/goal`: where to go.
    Goal,
    /// `cmd/joy`: the rider's joystick.
    Joy,
    /// `cmd/mode`: manual, shared or autonomous.
    Mode,
    /// `cmd/estop`: engage or release the emergency stop.
    Estop,
    /// `cmd/preferences`: the rider's path preferences.
    Preferences,
    /// `cmd/initial_pose`: where the chair is in `map`, set by a person.
    InitialPose,
    /// `cmd/rider`: who rides now (their learned blend), set by a caregiver.
    Rider,
    /// `event/<kind>`: something happened (a collision, a watchdog stop, …).
    Event(EventKind),
    /// `alive`: the liveliness token of a running chair.
    Alive,
    /// `sim/truth`: the simulator's ground-truth pose (map → base_link). Simulator only.
    Truth,
}

impl Topic {
    /// Every topic that is not parameterised, in documentation order.
    pub const FIXED: [Topic; 19] = [
        Topic::Odom,
        Topic::Pose,
        Topic::Status,
        Topic::Tracks,
        Topic::Scan,
        Topic::Cloud,
        Topic::Depth,
        Topic::Grid,
        Topic::PlanGlobal,
        Topic::PlanLocal,
        Topic::Goal,
        Topic::Joy,
        Topic::Mode,
        Topic::Estop,
        Topic::Preferences,
        Topic::InitialPose,
        Topic::Rider,
        Topic::Alive,
        Topic::Truth,
    ];

    /// The event topic of a kind named on the wire (e.g. `collision`).
    pub fn event(kind: &str) -> Result<Self, KeyError> {
        check_chunk("event kind", kind)?;
        EventKind::parse(kind)
            .map(Topic::Event)
            .ok_or_else(|| KeyError::UnknownEvent(kind.to_owned()))
    }

    /// The part of the key after `conav/<chair>/`.
    pub fn suffix(&self) -> String {
        match self {
            Topic::Odom => "state/odom".into(),
            Topic::Pose => "state/pose".into(),
            Topic::Status => "state/status".into(),
            Topic::Tracks => "state/tracks".into(),
            Topic::Scan => "sensor/scan".into(),
            Topic::Cloud => "sensor/cloud".into(),
            Topic::Depth => "sensor/depth".into(),
            Topic::Grid => "map/grid".into(),
            Topic::PlanGlobal => "plan/global".into(),
            Topic::PlanLocal => "plan/local".into(),
            Topic::Goal => "cmd/goal".into(),
            Topic::Joy => "cmd/joy".into(),
            Topic::Mode => "cmd/mode".into(),
            Topic::Estop => "cmd/estop".into(),
            Topic::Preferences => "cmd/preferences".into(),
            Topic::InitialPose => "cmd/initial_pose".into(),
            Topic::Rider => "cmd/rider".into(),
            Topic::Event(kind) => format!("event/{}", kind.as_str()),
            Topic::Alive => "alive".into(),
            Topic::Truth => "sim/truth".into(),
        }
    }

    /// Who writes the key and who reads it.
    pub fn direction(&self) -> Direction {
        match self {
            Topic::Goal
            | Topic::Joy
            | Topic::Mode
            | Topic::Estop
            | Topic::Preferences
            | Topic::InitialPose
            | Topic::Rider => Direction::Command,
            Topic::Odom
            | Topic::Pose
            | Topic::Status
            | Topic::Tracks
            | Topic::Scan
            | Topic::Cloud
            | Topic::Depth
            | Topic::Grid
            | Topic::PlanGlobal
            | Topic::PlanLocal
            | Topic::Event(_)
            | Topic::Alive => Direction::State,
            Topic::Truth => Direction::Simulator,
        }
    }

    /// True for the keys a client writes to and the robot reads (`cmd/*`).
    pub fn is_command(&self) -> bool {
        self.direction() == Direction::Command
    }
}

/// Which way a key's samples flow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// `cmd/*`: written by clients (the UI bridge, a developer), read by the robot.
    Command,
    /// Written by the robot, read by everyone.
    State,
    /// Written by the simulator only: ground truth for scoring and display.
    Simulator,
}

/// The full key of `topic` on `chair`: `conav/<chair>/<suffix>`.
pub fn key(chair: &ChairId, topic: &Topic) -> String {
    format!("{ROOT}/{chair}/{}", topic.suffix())
}

/// Everything one chair publishes or reads: `conav/<chair>/**`.
pub fn chair_wildcard(chair: &ChairId) -> String {
    format!("{ROOT}/{chair}/**")
}

/// Everything under one chair's `cmd/`: what the robot subscribes to (`cmd/**`, so that a
/// nested key like `cmd/estop/extra` is answered with a refusal rather than ignored).
pub fn command_wildcard(chair: &ChairId) -> String {
    format!("{ROOT}/{chair}/cmd/**")
}

/// Liveliness tokens of every chair: `conav/*/alive`.
pub fn alive_wildcard() -> String {
    format!("{ROOT}/*/alive")
}

/// Splits a concrete key into its chair and topic.
pub fn parse_key(key: &str) -> Result<(ChairId, Topic), KeyError> {
    let unknown = || KeyError::Unknown(key.to_owned());
    let rest = key
        .strip_prefix(ROOT)
        .and_then(|r| r.strip_prefix('/'))
        .ok_or_else(unknown)?;
    let (chair, suffix) = rest.split_once('/').ok_or_else(unknown)?;
    let chair = ChairId::new(chair)?;
    if let Some(kind) = suffix.strip_prefix("event/") {
        return Ok((chair, Topic::event(kind)?));
    }
    Topic::FIXED
        .iter()
        .find(|t| t.suffix() == suffix)
        .map(|t| (chair.clone(), t.clone()))
        .ok_or_else(unknown)
}

/// A key or key chunk that CoNav cannot use.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum KeyError {
    #[error("invalid {what} {value:?}: use 1-64 characters of A-Z, a-z, 0-9, '_' or '-'")]
    BadChunk { what: &'static str, value: String },
    #[error("{0:?} is not a CoNav key (expected conav/<chair>/<topic>, see docs/protocol.md)")]
    Unknown(String),
    #[error("{0:?} is not a CoNav event kind (see docs/protocol.md)")]
    UnknownEvent(String),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_the_documented_layout() {
        let chair = ChairId::new("chair1").unwrap();
        assert_eq!(key(&chair, &Topic::Odom), "conav/chair1/state/odom");
        assert_eq!(key(&chair, &Topic::Alive), "conav/chair1/alive");
        assert_eq!(key(&chair, &Topic::Truth), "conav/chair1/sim/truth");
        let collision = Topic::event("collision").unwrap();
        assert_eq!(key(&chair, &collision), "conav/chair1/event/collision");
    }

    #[test]
    fn every_key_parses_back() {
        let chair = ChairId::new("c-2_x").unwrap();
        let mut topics = Topic::FIXED.to_vec();
        topics.push(Topic::event("safety_stop").unwrap());
        for topic in topics {
            let k = key(&chair, &topic);
            assert_eq!(parse_key(&k).unwrap(), (chair.clone(), topic), "{k}");
        }
    }

    #[test]
    fn every_command_key_is_a_command_and_no_other() {
        for topic in Topic::FIXED {
            assert_eq!(
                topic.is_command(),
                topic.suffix().starts_with("cmd/"),
                "{}",
                topic.suffix()
            );
        }
        assert!(Topic::Preferences.is_command());
        assert_eq!(Topic::Truth.direction(), Direction::Simulator);
    }

    #[test]
    fn wildcards_and_junk_are_rejected() {
        for bad in ["", "a/b", "*", "**", "a$b", "chair 1", &"x".repeat(65)] {
            assert!(ChairId::new(bad).is_err(), "{bad:?}");
        }
        for bad in [
            "conav",
            "conav/chair1",
            "conav/chair1/state/nope",
            "other/chair1/state/odom",
            "conav/*/state/odom",
            "conav/chair1/event/",
            "conav/chair1/event/a/b",
            "conav/chair1/event/stuck",
        ] {
            assert!(parse_key(bad).is_err(), "{bad:?}");
        }
    }
}
