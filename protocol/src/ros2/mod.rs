//! ROS 2 without ROS: the chair's topics as ROS 2's Zenoh middleware (rmw_zenoh) puts
//! them on a Zenoh network. [`cdr`] writes and reads the CDR payloads, [`msgs`] the
//! messages the chair publishes and takes (with their RIHS01 type hashes), [`graph`] the
//! key expressions, liveliness tokens and attachments. docs/ros2.md is the reader's
//! version.

pub mod cdr;
pub mod graph;
pub mod msgs;

pub use graph::{Attachment, EndpointKind, Qos, RosNode, RosTopic};
pub use msgs::RosType;
