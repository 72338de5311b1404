//! The simulated chair and its node, stepped together: the deterministic loop that the
//! CLI runs in real time, and that tests and the study run as fast as the CPU allows.

use conav_protocol::{ChairId, Command, Odometry};
use conav_robot::hal::Drive;
use conav_robot::record::{fingerprint, Header, Recording};
use conav_robot::slam::closures::Closures;
use conav_robot::{read_inputs, Inputs, MapData, Node, NodeConfig, Outputs};

use crate::scenario::Scenario;
use crate::sim::{Sim, SimConfig};

pub struct Harness {
    pub sim: Sim,
    pub node: Node,
    substeps: u32,
    /// Every cycle's inputs, and the fingerprint of the node's outputs, while recording.
    recording: Option<Recording>,
    header: Header,
    /// The map the node started with (None: it builds its own as it drives).
    map: Option<MapData>,
    /// Who solves the node's loop closures off the cycle, when it maps with
    /// `localise.keyframes.off_cycle`.
    closures: Option<Closures>,
    /// Each cycle's wall time in the node (s), while timed (for benches).
    timings: Option<Vec<f64>>,
}

/// How the node learns its building: never from the scenario itself. (The map a survey
/// drive of the scenario built, cached on disk, comes from [`crate::mapping::surveyed`]:
/// building a harness reads no file and drives no survey.)
#[derive(Debug, Clone)]
pub enum MapSource {
    /// A map the robot built earlier (a survey, `conav map build`, a map file).
    Given(MapData),
    /// None: the node builds its map as it drives, knowing only the named destinations.
    Mapping,
}

impl Harness {
    /// A harness whose node is given `map` (one it built: a survey, a map file).
    pub fn with_map(
        scenario: &Scenario,
        chair: ChairId,
        seed: u64,
        sim: SimConfig,
        node: NodeConfig,
        map: MapData,
    ) -> Self {
        Self::build(scenario, chair, seed, sim, node, MapSource::Given(map))
    }

    /// The node period is rounded to a whole number of physics steps. Whatever the source,
    /// the robot knows the scenario only through its sensors (and the map its sensors
    /// built): the scenario is the simulator's ground truth alone.
    pub fn build(
        scenario: &Scenario,
        chair: ChairId,
        seed: u64,
        sim: SimConfig,
        node: NodeConfig,
        source: MapSource,
    ) -> Self {
        let substeps = (node.period_s / sim.step_s).round().max(1.0) as u32;
        let node_cfg = NodeConfig {
            period_s: f64::from(substeps) * sim.step_s,
            ..node
        };
        let map = match source {
            MapSource::Given(map) => Some(map),
            MapSource::Mapping => None,
        };
        let robot = match &map {
            Some(m) => Node::with_map(chair.clone(), node_cfg, m.clone(), scenario.start),
            None => Node::mapping(
                chair.clone(),
                node_cfg,
                scenario.destinations.clone(),
                scenario.start,
            ),
        };
        let header = Header {
            chair: chair.to_string(),
            config: *robot.config(),
            initial_pose: Some(scenario.start),
            destinations: map
                .as_ref()
                .map_or(&scenario.destinations, |m| &m.destinations)
                .clone(),
            source: format!(
                "scenario {} ({}), seed {seed}",
                scenario.name, scenario.source
            ),
        };
        Self {
            sim: Sim::new(scenario, sim, seed),
            node: robot,
            substeps,
            recording: None,
            header,
            map,
            closures: None,
            timings: None,
        }
    }

    /// Times every cycle of the node from now on (its wall time, for benches).
    pub fn timed(mut self) -> Self {
        self.timings = Some(Vec::new());
        self
    }

    /// The cycles' wall times so far (s), when timed.
    pub fn take_timings(&mut self) -> Vec<f64> {
        self.timings.take().unwrap_or_default()
    }

    /// Loop closures found off the cycle (the node's `localise.keyframes.off_cycle`) are
    /// solved by `closures` and handed back to it.
    pub fn solving_closures(mut self, closures: Closures) -> Self {
        self.closures = Some(closures);
        self
    }

    /// The node is not told where the chair starts on its map: it searches the whole map
    /// for it (`Node::position_unknown`). Call before the first step. Panics where the
    /// node cannot search (no map, or the search off in its configuration).
    pub fn position_unknown(mut self) -> Self {
        assert!(
            self.node.position_unknown(),
            "the node has a map and its whole-map search on"
        );
        self.header.initial_pose = None;
        self
    }

    /// Records every cycle's inputs from now on; call before the first step, so that the
    /// recording can rebuild the node as it started.
    pub fn recording(mut self) -> Self {
        self.recording = Some(Recording::new(
            self.header.clone(),
            self.map.as_ref().map(|m| m.grid.clone()),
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
    pub fn header(&self) -> (&Header, Option<&MapData>) {
        (&self.header, self.map.as_ref())
    }

    /// The node's cycle period (s).
    pub fn period_s(&self) -> f64 {
        self.node.config().period_s
    }

    /// One node cycle on what the sensors have now, then the world moves one period on.
    /// The simulator's events (collisions) join the cycle's events.
    pub fn step(&mut self, commands: Vec<Command>) -> Outputs {
        let mut inputs = read_inputs(&mut self.sim, commands);
        if let Some(c) = &mut self.closures {
            c.hand_in(&mut inputs);
        }
        let started = self.timings.is_some().then(std::time::Instant::now);
        let mut out = match &mut self.recording {
            Some(rec) => {
                let kept = inputs.clone();
                let out = self.node.step(inputs);
                rec.push(kept, fingerprint(&out));
                out
            }
            None => self.node.step(inputs),
        };
        if let (Some(t), Some(at)) = (&mut self.timings, started) {
            t.push(at.elapsed().as_secs_f64());
        }
        if let Some(c) = &mut self.closures {
            c.take(&out);
        }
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
