//! What one control cycle takes and gives: [`Inputs`] (this cycle's sensor data, commands
//! and time) and [`Outputs`] (the drive command, the state to publish, the events), and
//! reading the inputs from hardware. A leaf: the node, its stages and the recorder use
//! these types, and they use none of them.

use conav_protocol::{
    Command, DepthImage, Event, GlobalPlan, LocalPlan, OccupancyGrid, Odometry as OdomMsg,
    PointCloud, PoseEstimate, RiderBlend, Scan, Status, Tracks, Twist2,
};
use serde::{Deserialize, Serialize};

use crate::hal::{EncoderReading, Hal, ImuSample};
use crate::slam::lidar_odometry::{ClosureDone, ClosureWork, Handed};

/// What the node receives in one cycle.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Inputs {
    /// The robot's clock (s).
    pub now: f64,
    pub encoders: Option<EncoderReading>,
    pub imu: Vec<ImuSample>,
    /// A completed LiDAR revolution, if one completed.
    pub cloud: Option<PointCloud>,
    /// A depth frame of the RGB-D camera, if one arrived.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<DepthImage>,
    pub commands: Vec<Command>,
    /// The loop closure (by id) whose result the main loop hands in this cycle, to be
    /// adopted at the next revolution (`localise.keyframes.off_cycle`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adopt_loop: Option<u64>,
    /// Its result, as the main loop's worker made it; without it (a replay) the node
    /// solves it itself, to the same result.
    #[serde(skip)]
    pub solved_loop: Option<Handed<ClosureDone>>,
}

/// What the node produces in one cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outputs {
    /// The command the drive must execute now.
    pub command: Twist2,
    pub odom: OdomMsg,
    pub status: Status,
    pub events: Vec<Event>,
    /// The cloud received this cycle, passed on for publishing.
    pub cloud: Option<PointCloud>,
    /// The camera's depth frame received this cycle, passed on for publishing.
    pub depth: Option<DepthImage>,
    pub scan: Option<Scan>,
    /// The map, on the first cycle (and whenever it changes).
    pub map: Option<OccupancyGrid>,
    pub global_plan: Option<GlobalPlan>,
    pub local_plan: Option<LocalPlan>,
    /// The pose in `map` and how it was found, at each LiDAR revolution.
    pub pose: Option<PoseEstimate>,
    /// What moves, tracked, at each LiDAR revolution (with a map and the tracker on).
    pub tracks: Option<Tracks>,
    /// A rider's blend to keep with their profile, when it changed this cycle (they were
    /// named, theirs was reset, or an override taught it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keep_blend: Option<(String, RiderBlend)>,
    /// A loop closure to solve off the cycle, found this cycle: hand its id back in
    /// `Inputs::adopt_loop` with the result once a worker has it.
    #[serde(skip)]
    pub loop_work: Option<Handed<ClosureWork>>,
}

/// This cycle's inputs from real or simulated hardware: every sensor read once.
pub fn read_inputs(hal: &mut impl Hal, commands: Vec<Command>) -> Inputs {
    let mut imu = Vec::new();
    hal.take_samples(&mut imu);
    Inputs {
        now: hal.now_s(),
        encoders: hal.read(),
        imu,
        cloud: hal.take_cloud(),
        depth: hal.take_depth(),
        commands,
        ..Inputs::default()
    }
}
