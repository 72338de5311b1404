//! The simulated chair and its node, stepped together: the deterministic loop that the
//! CLI runs in real time, and that tests and the study run as fast as the CPU allows.

use conav_protocol::{ChairId, Command, Odometry};
use conav_robot::hal::Drive;
use conav_robot::record::{fingerprint, Header, Recording};
use conav_robot::{read_inputs, Inputs, MapData, Node, NodeConfig, Outputs};

use crate::raster::rasterize;
use crate::scenario::Scenario;
use crate::sim::{Sim, SimConfig};

/// Cell size of the map handed to the node (m).
pub const MAP_RESOLUTION_M: f64 = 0.05;

pub struct Harness {
    pub sim: Sim,
    pub node: Node,
    substeps: u32,
    /// Every cycle's inputs, and the fingerprint of the node's outputs, while recording.
    recording: Option<Recording>,
    header: Header,
    map: MapData,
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
    /// knows only what its sensors tell it. [`Harness::with_map`] gives it a map it built
    /// instead.
    pub fn with_config(
        scenario: &Scenario,
        chair: ChairId,
        seed: u64,
        sim: SimConfig,
        node: NodeConfig,
    ) -> Self {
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
        Self::with_map(scenario, chair, seed, sim, node, map)
    }

    /// The same, with the node given `map` (one it built, loaded from a map file) instead
    /// of the scenario rasterised: then the robot knows the scenario only through its
    /// sensors, and the scenario is the simulator's ground truth alone.
    pub fn with_map(
        scenario: &Scenario,
        chair: ChairId,
        seed: u64,
        sim: SimConfig,
        node: NodeConfig,
        map: MapData,
    ) -> Self {
        let substeps = (node.period_s / sim.step_s).round().max(1.0) as u32;
        let node_cfg = NodeConfig {
            period_s: f64::from(substeps) * sim.step_s,
            ..node
        };
        let header = Header {
            chair: chair.to_string(),
            config: node_cfg,
            initial_pose: Some(scenario.start),
            destinations: map.destinations.clone(),
            source: format!(
                "scenario {} ({}), seed {seed}",
                scenario.name, scenario.source
            ),
        };
        Self {
            sim: Sim::new(scenario, sim, seed),
            node: Node::with_map(chair, node_cfg, map.clone(), scenario.start),
            substeps,
            recording: None,
            header,
            map,
        }
    }

    /// Records every cycle's inputs from now on; call before the first step, so that the
    /// recording can rebuild the node as it started.
    pub fn recording(mut self) -> Self {
        self.recording = Some(Recording::new(
            self.header.clone(),
            Some(self.map.grid.clone()),
        ));
        self
    }

    /// The recording so far, with the fingerprint of each cycle's outputs as the node made
    /// them (before the simulator's events joined): what a replay must reproduce. None
    /// unless [`Harness::recording`] was asked for.
    pub fn take_recording(&mut self) -> Option<Recording> {
        self.recording.take()
    }

    /// The cycles recorded since the last call, taken out of the recording (to write them
    /// to a file as the run goes).
    pub fn drain_recorded(&mut self) -> Vec<(Inputs, u64)> {
        self.recording.as_mut().map_or_else(Vec::new, |rec| {
            let prints = std::mem::take(&mut rec.outputs);
            std::mem::take(&mut rec.cycles)
                .into_iter()
                .zip(prints)
                .collect()
        })
    }

    /// What rebuilds this harness's node: for a recording written as the run goes.
    pub fn header(&self) -> (&Header, &MapData) {
        (&self.header, &self.map)
    }

    /// The node's cycle period (s).
    pub fn period_s(&self) -> f64 {
        self.node.config().period_s
    }

    /// One node cycle on what the sensors have now, then the world moves one period on.
    /// The simulator's events (collisions) join the cycle's events.
    pub fn step(&mut self, commands: Vec<Command>) -> Outputs {
        let inputs = read_inputs(&mut self.sim, commands);
        let mut out = match &mut self.recording {
            Some(rec) => {
                let kept = inputs.clone();
                let out = self.node.step(inputs);
                rec.push(kept, fingerprint(&out));
                out
            }
            None => self.node.step(inputs),
        };
        self.sim.send(out.command);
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
