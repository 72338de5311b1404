//! conav-robot: the onboard process's core, as a library with no I/O of its own.
//!
//! [`node`] is one control cycle, pure and steppable with time passed in: a pipeline of
//! [`stages`] (health → localise → perceive → plan → arbitrate → solve → guard → report)
//! over the algorithms in [`perception`], [`planning`] and [`control`]. [`hal`] names the
//! hardware a main loop reads and drives; [`record`] records a run's inputs and replays
//! them bit for bit. No async, no Zenoh, no clock: the Zenoh edge is the `conav-bus` crate,
//! and the simulator (`conav-sim`) implements [`hal`].

pub mod chair;
pub mod config;
pub mod control;
pub mod cycle;
pub mod fingerprint;
pub mod geometry;
pub mod hal;
pub mod hashing;
pub mod node;
pub mod perception;
pub mod planning;
pub mod record;
pub mod slam;
pub mod stages;
pub mod teleop;
pub mod wheel_odometry;

pub use chair::{ChairGeometry, DriveLimits};
pub use config::NodeConfig;
pub use cycle::{read_inputs, Inputs, Outputs};
pub use node::{cycle, cycle_solving, Node};
pub use stages::plan::MapData;
