//! The chair itself as the node knows it: its drive geometry and the limits on every
//! command. A leaf: the stages that need these import nothing else of the configuration.

use serde::{Deserialize, Serialize};

/// The drive geometry of the chair as the node knows it (nominal, from the data sheet).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChairGeometry {
    /// Drive wheel radius (m): the Q6 Edge 2.0's 14-inch drive wheels.
    pub wheel_radius_m: f64,
    /// Distance between the drive wheels' contact points (m).
    pub track_m: f64,
    /// Encoder counts per wheel revolution (1024-line optical encoder, quadrature).
    pub ticks_per_rev: f64,
    /// Footprint length (m), centred on the drive axle (mid-wheel drive).
    pub length_m: f64,
    /// Footprint width (m).
    pub width_m: f64,
}

impl Default for ChairGeometry {
    fn default() -> Self {
        Self {
            wheel_radius_m: 0.178,
            track_m: 0.54,
            ticks_per_rev: 4096.0,
            length_m: 0.87,
            width_m: 0.64,
        }
    }
}

impl ChairGeometry {
    /// Metres of wheel travel per encoder tick.
    pub fn metres_per_tick(&self) -> f64 {
        std::f64::consts::TAU * self.wheel_radius_m / self.ticks_per_rev
    }
}

/// Manual driving: the joystick's mapping to velocity and the limits on every command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriveLimits {
    /// Top forward speed at full joystick (m/s); an indoor setting.
    pub max_speed_mps: f64,
    /// Top reverse speed at full joystick (m/s).
    pub max_reverse_mps: f64,
    /// Top turn rate at full joystick (rad/s).
    pub max_turn_rate_rps: f64,
    /// Speed-up limit while driving (m/s²).
    pub max_accel_mps2: f64,
    /// Slow-down limit while driving, when the rider eases the stick back (m/s²).
    pub max_decel_mps2: f64,
    /// Turn-rate change limit (rad/s²).
    pub max_turn_accel_rps2: f64,
    /// Joystick deflections below this are neutral.
    pub deadzone: f64,
}

impl Default for DriveLimits {
    fn default() -> Self {
        Self {
            max_speed_mps: 1.0,
            max_reverse_mps: 0.4,
            max_turn_rate_rps: 1.0,
            max_accel_mps2: 0.6,
            max_decel_mps2: 1.2,
            max_turn_accel_rps2: 2.5,
            deadzone: 0.05,
        }
    }
}
