//! The stages of one control cycle, in the order the data flows. Each owns its state and
//! its settings; [`crate::node::Node::step`] composes them.
//!
//! 0. commands are routed to the stage that owns them; [`owner`] admits one joystick.
//! 1. [`health`]: watchdogs on the encoders, the LiDAR and the joystick.
//! 2. [`localise`]: the pose in `map`.
//! 3. [`perceive`]: obstacle points, remembered; what the map lacks; the local grid.
//! 4. [`plan`]: the goal lifecycle and the global path.
//! 5. [`arbitrate`]: manual, shared or autonomous; the blend weight η.
//! 6. [`solve`]: the shared MPC.
//! 7. [`guard`]: e-stop latch and collision monitor, always last.
//! 8. [`report`]: odometry, status, plans, events.

pub mod arbitrate;
pub mod guard;
pub mod health;
pub mod localise;
pub mod owner;
pub mod perceive;
pub mod plan;
pub mod report;
pub mod solve;
