//! Stage 8, report: what the cycle tells the world (odometry, status, the scan for user
//! interfaces, the map when it changed, plans, events).

use conav_protocol::{
    Event, GlobalPlan, LocalPlan, OccupancyGrid, Odometry, Pose2, Scan, Status, Twist2,
};

use crate::config::NodeConfig;
use crate::cycle::{Inputs, Outputs};
use crate::perception::scan::project;

/// What the camera alone sees, in `base_link`, for the scan's user interfaces.
#[derive(Debug, Clone, Default)]
pub struct BelowLidar {
    /// Obstacles only the camera saw.
    pub camera: Vec<[f64; 2]>,
    /// Drop-off points.
    pub drops: Vec<[f64; 2]>,
}

#[allow(clippy::too_many_arguments)]
pub fn outputs(
    cfg: &NodeConfig,
    inputs: Inputs,
    command: Twist2,
    odom_from_base: Pose2,
    twist: Twist2,
    status: Status,
    events: Vec<Event>,
    map: Option<OccupancyGrid>,
    global_plan: Option<GlobalPlan>,
    local_plan: Option<LocalPlan>,
    below_lidar: BelowLidar,
) -> Outputs {
    Outputs {
        command,
        odom: Odometry {
            stamp: inputs.now,
            frame: "odom".into(),
            child_frame: "base_link".into(),
            pose: odom_from_base,
            twist,
        },
        status,
        events,
        scan: inputs.cloud.as_ref().map(|c| Scan {
            camera: below_lidar.camera,
            drops: below_lidar.drops,
            ..project(c, &cfg.scan)
        }),
        cloud: inputs.cloud,
        depth: inputs.depth,
        map,
        global_plan,
        local_plan,
        pose: None,
    }
}
