//! conav-sim: the CoNav chair and the study's building, simulated.
//!
//! [`scenario`] reads a building from TOML, and [`floor_plan`] makes one of an occupancy
//! grid (a ROS map); [`geometry`] casts rays and tests footprints, [`solid_grid`] walks a
//! ray through the solids by cell;
//! [`chair`] is the drive's dynamics; [`lidar`] and [`sensors`] are the sensor models;
//! [`sim`] steps them all and implements the robot's hardware traits; [`harness`] runs
//! the robot's node against it. Deterministic for a seed.

pub mod camera;
pub mod chair;
pub mod contacts;
pub mod floor_plan;
pub mod geometry;
pub mod harness;
pub mod lidar;
pub mod mapping;
pub mod operator;
pub mod pid;
pub mod raster;
pub mod rng;
pub mod scenario;
pub mod sensors;
pub mod sim;
pub mod solid_grid;
pub mod study;
pub mod walkers;

pub use harness::{Harness, MapSource};
pub use scenario::{resolve, Scenario};
pub use sim::{Sim, SimConfig};
