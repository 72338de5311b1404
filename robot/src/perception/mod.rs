//! Perception: what the node makes of its sensors' raw data.

pub mod carve;
pub mod depth;
pub mod obstacles;
pub mod scan;
pub mod tracks;
pub mod transform;
