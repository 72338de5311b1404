//! ROS 2 without ROS: the chair's topics as ROS 2's Zenoh middleware (rmw_zenoh) puts
//! them on a Zenoh network. [`cdr`] writes and reads the CDR payloads, [`msgs`] the
//! messages the chair publishes and takes (with their RIHS01 type hashes), [`sensors`]
//! other robots' sensor messages read from a bag, [`graph`] the
//! key expressions, liveliness tokens and attachments. docs/ros2.md is the reader's
//! version.

pub mod cdr;
pub mod defs;
pub mod graph;
pub mod msgs;
pub mod sensors;
pub mod walk;

pub use graph::{Attachment, EndpointKind, Qos, RosNode, RosTopic};
pub use msgs::RosType;

use msgs::{
    CLOCK, DIAGNOSTIC_ARRAY, LASER_SCAN, OCCUPANCY_GRID, ODOMETRY, PATH, POINT_CLOUD2,
    POSE_STAMPED, POSE_WITH_COVARIANCE_STAMPED, TF_MESSAGE, TWIST,
};

/// The topics the chair publishes (under its namespace), their types and QoS; `clock` only
/// from the simulator.
pub const PUBLISHED: &[(&str, RosType, Qos)] = &[
    ("odom", ODOMETRY, Qos::reliable(10)),
    ("tf", TF_MESSAGE, Qos::reliable(100)),
    ("tf_static", TF_MESSAGE, Qos::latched()),
    ("map", OCCUPANCY_GRID, Qos::latched()),
    ("scan", LASER_SCAN, Qos::sensor(5)),
    ("velodyne_points", POINT_CLOUD2, Qos::sensor(5)),
    ("plan", PATH, Qos::reliable(1)),
    ("local_plan", PATH, Qos::reliable(1)),
    ("diagnostics", DIAGNOSTIC_ARRAY, Qos::reliable(10)),
    ("clock", CLOCK, Qos::sensor(1)),
];

/// The topics the chair takes as commands (reliable, keep last 10, as [`taken`] gives them).
pub const TAKEN: &[(&str, RosType)] = &[
    ("goal_pose", POSE_STAMPED),
    ("initialpose", POSE_WITH_COVARIANCE_STAMPED),
    ("cmd_vel", TWIST),
];

/// One of [`PUBLISHED`] under `namespace`.
pub fn published(namespace: &str, name: &str) -> Option<RosTopic> {
    PUBLISHED
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|(n, ty, qos)| RosTopic::new(namespace, n, *ty, *qos))
}

/// One of [`TAKEN`] under `namespace`.
pub fn taken(namespace: &str, name: &str) -> Option<RosTopic> {
    TAKEN
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(n, ty)| RosTopic::new(namespace, n, *ty, Qos::reliable(10)))
}
