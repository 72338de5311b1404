//! The simulated chair and its node, stepped together: the deterministic loop that the
//! CLI runs in real time, and that tests and the study run as fast as the CPU allows.

use conav_protocol::{ChairId, Command, Odometry};
use conav_robot::{cycle, Node, NodeConfig, Outputs};

use crate::scenario::Scenario;
use crate::sim::{Sim, SimConfig};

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

    /// The node period is rounded to a whole number of physics steps.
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
        Self {
            sim: Sim::new(scenario, sim, seed),
            node: Node::new(chair, node_cfg),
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
