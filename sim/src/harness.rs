//! The simulated chair and its node, stepped together: the deterministic loop that the
//! CLI runs in real time, and that tests and the study run as fast as the CPU allows.

use conav_protocol::{ChairId, Command, Odometry};
use conav_robot::navigation::MapData;
use conav_robot::{cycle, Node, NodeConfig, Outputs};

use crate::raster::rasterize;
use crate::scenario::Scenario;
use crate::sim::{Sim, SimConfig};

/// Cell size of the map handed to the node (m).
pub const MAP_RESOLUTION_M: f64 = 0.05;

pub struct Harness {
    pub sim: Sim,
    pub node: Node,
    substeps: u32,
}

impl Harness {
    /// The corridor chair with default settings.
    pub fn new(scenario: &Scenario, chair: ChairId, seed: u64) -> Self {
        Self::with_config(
            scenario,
            chair,
            seed,
            SimConfig::default(),
            NodeConfig::default(),
        )
    }

    /// The node period is rounded to a whole number of physics steps. The node gets the
    /// scenario as its map (rasterised at 5 cm, with the named destinations) and the
    /// chair's start as its initial pose, as an operator would set it; from then on it
    /// knows only what its sensors tell it.
    pub fn with_config(
        scenario: &Scenario,
        chair: ChairId,
        seed: u64,
        sim: SimConfig,
        node: NodeConfig,
    ) -> Self {
        let substeps = (node.period_s / sim.step_s).round().max(1.0) as u32;
        let node_cfg = NodeConfig {
            period_s: f64::from(substeps) * sim.step_s,
            ..node
        };
        let map = MapData {
            grid: rasterize(
                &scenario.world,
                MAP_RESOLUTION_M,
                sim.chair.clearance_m,
                sim.chair.height_m,
                0.5,
            ),
            destinations: scenario.destinations.clone(),
        };
        Self {
            sim: Sim::new(scenario, sim, seed),
            node: Node::with_map(chair, node_cfg, map, scenario.start),
            substeps,
        }
    }

    /// The node's cycle period (s).
    pub fn period_s(&self) -> f64 {
        self.node.config().period_s
    }

    /// One node cycle on what the sensors have now, then the world moves one period on.
    /// The simulator's events (collisions) join the cycle's events.
    pub fn step(&mut self, commands: Vec<Command>) -> Outputs {
        let mut out = cycle(&mut self.node, &mut self.sim, commands);
        for _ in 0..self.substeps {
            self.sim.step();
        }
        out.events.extend(self.sim.take_events());
        out
    }

    pub fn truth(&self) -> Odometry {
        self.sim.truth()
    }
}

#[cfg(test)]
mod tests {
    use conav_protocol::Joystick;

    use super::*;
    use crate::geometry::Outline;
    use crate::scenario::resolve;

    fn script(k: u32) -> Vec<Command> {
        // Forward, a left bend, then silence (the watchdog stops the chair).
        let turn = if (100..160).contains(&k) { 0.5 } else { 0.0 };
        if k < 250 {
            vec![Command::Joy(Joystick { forward: 0.8, turn })]
        } else {
            vec![]
        }
    }

    /// The true and the estimated trajectory of a scripted run.
    fn run(seed: u64) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
        let corridor = resolve("corridor").unwrap();
        let mut h = Harness::new(&corridor, ChairId::new("t").unwrap(), seed);
        (0..400)
            .map(|k| {
                let odom = h.step(script(k)).odom.pose;
                let truth = h.truth().pose;
                (
                    [truth.x, truth.y, truth.theta],
                    [odom.x, odom.y, odom.theta],
                )
            })
            .unzip()
    }

    #[test]
    fn same_seed_same_trajectory() {
        let (truth, odom) = run(42);
        let (truth_again, odom_again) = run(42);
        assert_eq!(truth, truth_again);
        assert_eq!(odom, odom_again);
        assert!(
            truth.last().unwrap()[0] > 2.0,
            "the chair drove: {:?}",
            truth.last()
        );
        // Manual driving is open loop, so only the estimate sees the sensor noise.
        assert_ne!(odom, run(43).1, "the seed reaches the sensors");
    }

    #[test]
    fn odometry_tracks_truth_without_seeing_it() {
        let corridor = resolve("corridor").unwrap();
        let mut h = Harness::new(&corridor, ChairId::new("t").unwrap(), 1);
        let mut out = None;
        for k in 0..300 {
            out = Some(h.step(script(k)));
        }
        let odom = out.unwrap().odom.pose;
        let truth = h.truth().pose;
        // The chair starts at the map origin, so odom and map agree up to drift.
        let err = (odom.x - truth.x).hypot(odom.y - truth.y);
        assert!(err < 0.1 && truth.x > 2.0, "odom {odom:?} truth {truth:?}");
    }

    #[test]
    fn driving_into_a_post_is_one_collision_and_the_chair_stops_at_it() {
        let corridor = resolve("corridor").unwrap();
        let mut h = Harness::new(&corridor, ChairId::new("t").unwrap(), 5);
        h.sim.add_obstacle(
            "post",
            Outline::Circle {
                center: [1.5, 0.0],
                radius: 0.2,
            },
            [0.0, 1.0],
        );
        let mut events = Vec::new();
        for _ in 0..300 {
            let out = h.step(vec![Command::Joy(Joystick {
                forward: 0.5,
                turn: 0.0,
            })]);
            events.extend(out.events.into_iter().filter(|e| e.kind == "collision"));
        }
        assert_eq!(events.len(), 1, "{events:?}");
        assert!(events[0].message.contains("post"));
        let x = h.truth().pose.x;
        assert!(x < 1.5 - 0.2 - 0.435 + 0.01 && x > 0.8, "{x}");
        assert_eq!(h.sim.collisions(), 1);
    }
}

#[cfg(test)]
mod navigation_tests {
    use conav_protocol::{Event, GoalCommand, GoalState, Mode, Pose2};

    use super::*;
    use crate::scenario::resolve;

    fn corridor(seed: u64) -> Harness {
        Harness::new(
            &resolve("corridor").unwrap(),
            ChairId::new("nav").unwrap(),
            seed,
        )
    }

    fn goto(destination: &str) -> Command {
        Command::Goal(GoalCommand {
            destination: Some(destination.into()),
            ..GoalCommand::default()
        })
    }

    /// Runs until `done` or `limit_s` of simulated time; returns the events and the trail.
    fn run(
        h: &mut Harness,
        limit_s: f64,
        mut script: impl FnMut(f64) -> Vec<Command>,
        mut done: impl FnMut(&Outputs) -> bool,
    ) -> (Vec<Event>, Vec<Pose2>, bool) {
        let mut events = Vec::new();
        let mut trail = Vec::new();
        while h.sim.time_s() < limit_s {
            let t = h.sim.time_s();
            let out = h.step(script(t));
            events.extend(out.events.iter().cloned());
            trail.push(h.truth().pose);
            if done(&out) {
                return (events, trail, true);
            }
        }
        (events, trail, false)
    }

    #[test]
    fn autonomous_from_start_to_end_without_a_collision() {
        let mut h = corridor(11);
        // Two seconds at rest first: the gyro's bias is learned while the wheels stand still.
        let (events, trail, reached) = run(
            &mut h,
            120.0,
            |t| match t {
                t if (2.0..2.02).contains(&t) => vec![Command::Mode(Mode::Autonomous), goto("end")],
                _ => vec![],
            },
            |o| {
                o.status
                    .goal
                    .as_ref()
                    .is_some_and(|g| g.state == GoalState::Reached)
            },
        );
        let collisions: Vec<_> = events.iter().filter(|e| e.kind == "collision").collect();
        let end = trail.last().unwrap();
        eprintln!(
            "reached {reached} at {:.1} s, truth ({:.2}, {:.2}), {} events",
            h.sim.time_s(),
            end.x,
            end.y,
            events.len()
        );
        for e in events.iter().filter(|e| e.kind != "collision").take(20) {
            eprintln!("  {:.1} {} {}", e.stamp, e.kind, e.message);
        }
        assert!(collisions.is_empty(), "{collisions:?}");
        assert!(reached, "the goal was reached within 120 s");
        assert!(
            (end.x - 25.0).abs() < 0.5 && end.y.abs() < 0.5,
            "the chair is at the end: {end:?}"
        );
    }
}
