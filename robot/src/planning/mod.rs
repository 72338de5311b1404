//! Planning: the footprint-aware costmap with the rider's preference layer, and the global
//! planner on it.

pub mod astar;
pub mod costmap;
pub mod floors;
pub mod landmarks;

pub use astar::{plan, PlanError};
pub use costmap::Costmap;
