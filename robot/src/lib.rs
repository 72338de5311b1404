//! conav-robot: the onboard process as a library.
//!
//! [`hal`] is the hardware it reads and drives; [`node`] is one control cycle, pure and
//! steppable; [`bus`] is the Zenoh edge that feeds commands in and publishes what the
//! node produces. Everything between (odometry, driving, safety, perception) is plain
//! code that tests can call directly.

pub mod bus;
pub mod config;
pub mod control;
pub mod hal;
pub mod navigation;
pub mod node;
pub mod odometry;
pub mod perception;
pub mod planning;
pub mod safety;
pub mod teleop;

pub use config::{ChairGeometry, NodeConfig};
pub use node::{cycle, Inputs, Node, Outputs};
