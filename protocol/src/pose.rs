//! The planar pose and velocity every message is made of. A leaf beside the messages, so the
//! events and the key expressions can name a pose without importing the messages.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::json::finite;
use crate::DecodeError;

/// A planar pose: position in metres, heading in radians (counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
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

    pub(crate) fn validate(&self, field: &str) -> Result<(), DecodeError> {
        finite(&format!("{field}.x"), self.x)?;
        finite(&format!("{field}.y"), self.y)?;
        finite(&format!("{field}.theta"), self.theta)
    }
}

/// A planar velocity in the body frame: forward speed (m/s), yaw rate (rad/s, > 0 turns left).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Twist2 {
    pub v: f64,
    pub w: f64,
}

impl Twist2 {
    pub fn new(v: f64, w: f64) -> Self {
        Self { v, w }
    }

    pub(crate) fn validate(&self, field: &str) -> Result<(), DecodeError> {
        finite(&format!("{field}.v"), self.v)?;
        finite(&format!("{field}.w"), self.w)
    }
}
