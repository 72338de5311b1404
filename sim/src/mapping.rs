//! A mapping drive: the chair is driven through the scenario's destinations while the robot
//! builds its occupancy grid from its own scans (the LiDAR odometry and its projection).
//!
//! The drive stands in for the operator who takes the chair round a building once to map
//! it: it is navigated on the scenario's geometry (as a person steering by sight would be);
//! what it produces is only what the robot's sensors built, placed by the robot's own pose
//! estimate. The scenario's named destinations go with the map as the operator's marks.

use conav_protocol::{ChairId, Command, GoalCommand, GoalState, Mode, OccupancyGrid};
use conav_robot::NodeConfig;

use crate::harness::Harness;
use crate::scenario::Scenario;
use crate::sim::SimConfig;

/// How a mapping drive is going.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub time_s: f64,
    pub distance_m: f64,
    /// The destination being driven to (index in the route), and how many.
    pub leg: usize,
    pub legs: usize,
}

/// What a mapping drive built.
#[derive(Debug, Clone)]
pub struct BuiltMap {
    pub grid: OccupancyGrid,
    pub destinations: Vec<(String, conav_protocol::Pose2)>,
    pub distance_m: f64,
    pub time_s: f64,
    /// Destinations of the route reached (the rest were given up).
    pub reached: usize,
    pub collisions: usize,
}

/// Drives `route` (destination names; the scenario's, but `start`, in file order when
/// empty), at most `limit_s` of simulated time per leg, and returns the grid built.
pub fn build_map(
    scenario: &Scenario,
    seed: u64,
    route: &[String],
    limit_s: f64,
    mut progress: impl FnMut(Progress),
) -> Option<BuiltMap> {
    let route: Vec<String> = if route.is_empty() {
        scenario
            .destinations
            .iter()
            .map(|(n, _)| n.clone())
            .filter(|n| n != "start")
            .collect()
    } else {
        route.to_vec()
    };
    let mut cfg = NodeConfig::default();
    cfg.localise.lidar_odometry = true;
    cfg.localise.build_grid = true;
    // The drive is navigated on the scenario, but the robot must not localise in it: the
    // grid is placed by the robot's own odometry alone.
    cfg.localise.map_matching = false;
    let chair = ChairId::new("mapper").ok()?;
    let mut h = Harness::with_config(scenario, chair, seed, SimConfig::default(), cfg);
    let (mut distance_m, mut last) = (0.0, h.truth().pose);
    let (mut reached, mut collisions) = (0, 0);
    // Two seconds at rest: the gyro learns its bias.
    while h.sim.time_s() < 2.0 {
        h.step(Vec::new());
    }
    let mut next_report = 0.0;
    for (leg, name) in route.iter().enumerate() {
        let mut commands = vec![
            Command::Mode(Mode::Autonomous),
            Command::Goal(GoalCommand {
                destination: Some(name.clone()),
                ..GoalCommand::default()
            }),
        ];
        let leg_end = h.sim.time_s() + limit_s;
        while h.sim.time_s() < leg_end {
            let out = h.step(std::mem::take(&mut commands));
            collisions += out
                .events
                .iter()
                .filter(|e| e.kind == conav_protocol::EventKind::Collision)
                .count();
            let p = h.truth().pose;
            distance_m += (p.x - last.x).hypot(p.y - last.y);
            last = p;
            if h.sim.time_s() >= next_report {
                next_report += 5.0;
                progress(Progress {
                    time_s: h.sim.time_s(),
                    distance_m,
                    leg,
                    legs: route.len(),
                });
            }
            match out.status.goal.as_ref().map(|g| g.state) {
                Some(GoalState::Reached) => {
                    reached += 1;
                    break;
                }
                Some(GoalState::Failed) => break,
                _ => {}
            }
        }
    }
    let grid = h.node.localiser().built_grid(h.sim.time_s())?;
    Some(BuiltMap {
        grid,
        destinations: scenario.destinations.clone(),
        distance_m,
        time_s: h.sim.time_s(),
        reached,
        collisions,
    })
}
