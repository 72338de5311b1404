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
        // The drive is commanded directly, past the node and its collision monitor (which
        // would stop the chair short of the post), to test the simulator's contacts.
        use conav_robot::hal::Drive;
        let corridor = resolve("corridor").unwrap();
        let mut sim = Sim::new(&corridor, SimConfig::default(), 5);
        sim.add_obstacle(
            "post",
            Outline::Circle {
                center: [1.5, 0.0],
                radius: 0.2,
            },
            [0.0, 1.0],
        );
        let mut events = Vec::new();
        for _ in 0..1200 {
            sim.send(conav_protocol::Twist2::new(0.5, 0.0));
            sim.step();
            events.extend(sim.take_events());
        }
        assert_eq!(events.len(), 1, "{events:?}");
        assert!(events[0].message.contains("post"));
        let x = sim.pose().x;
        assert!(x < 1.5 - 0.2 - 0.435 + 0.01 && x > 0.8, "{x}");
        assert_eq!(sim.collisions(), 1);
    }

    #[test]
    fn the_collision_monitor_stops_a_manual_rider_short_of_the_post() {
        let corridor = resolve("corridor").unwrap();
        let mut h = Harness::new(&corridor, ChairId::new("t").unwrap(), 5);
        h.sim.add_obstacle(
            "post",
            Outline::Circle {
                center: [2.5, 0.0],
                radius: 0.2,
            },
            [0.0, 1.0],
        );
        let mut events = Vec::new();
        for _ in 0..400 {
            let out = h.step(vec![Command::Joy(Joystick {
                forward: 0.5,
                turn: 0.0,
            })]);
            events.extend(out.events);
        }
        assert!(events.iter().all(|e| e.kind != "collision"), "{events:?}");
        assert!(events.iter().any(|e| e.kind == "safety_stop"));
        let gap = 2.5 - 0.2 - 0.435 - h.truth().pose.x;
        assert!(gap > 0.0 && gap < 0.3, "stopped {gap:.2} m short");
    }
}

#[cfg(test)]
mod navigation_tests {
    use conav_protocol::{Event, GoalCommand, GoalState, Joystick, Mode, Pose2};

    use super::*;
    use crate::geometry::Outline;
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

    fn joy(forward: f64, turn: f64) -> Command {
        Command::Joy(Joystick { forward, turn })
    }

    fn collisions(events: &[Event]) -> Vec<&Event> {
        events.iter().filter(|e| e.kind == "collision").collect()
    }

    /// Signed distance of `p` from the polyline (> 0: left of the direction of travel).
    fn offset_from(path: &[[f64; 2]], p: Pose2) -> f64 {
        let mut best = (f64::INFINITY, 0.0);
        for w in path.windows(2) {
            let (a, b) = (w[0], w[1]);
            let d = [b[0] - a[0], b[1] - a[1]];
            let len2 = d[0] * d[0] + d[1] * d[1];
            let t = (((p.x - a[0]) * d[0] + (p.y - a[1]) * d[1]) / len2).clamp(0.0, 1.0);
            let q = [a[0] + t * d[0], a[1] + t * d[1]];
            let dist = (p.x - q[0]).hypot(p.y - q[1]);
            if dist < best.0 {
                let side = d[0] * (p.y - a[1]) - d[1] * (p.x - a[0]);
                best = (dist, dist * side.signum());
            }
        }
        best.1
    }

    #[test]
    fn shared_a_push_left_bends_the_path_then_the_plan_takes_over() {
        let mut h = corridor(12);
        let mut plan: Vec<[f64; 2]> = Vec::new();
        let mut trail = Vec::new();
        let mut events = Vec::new();
        let mut reached_at = None;
        let mut eta_during_push: f64 = 0.0;
        while h.sim.time_s() < 120.0 && reached_at.is_none() {
            let t = h.sim.time_s();
            // The rider holds the stick (20 Hz), pushes it forward-left from 4 s to 6 s.
            let mut cmds = Vec::new();
            if (2.0..2.02).contains(&t) {
                cmds.push(Command::Mode(Mode::Shared));
                cmds.push(goto("end"));
            }
            if ((t * 1000.0).round() as i64) % 50 == 0 {
                cmds.push(if (4.0..6.0).contains(&t) {
                    joy(0.8, 0.8)
                } else {
                    joy(0.0, 0.0)
                });
            }
            let out = h.step(cmds);
            if let Some(p) = &out.global_plan {
                if plan.is_empty() {
                    plan.clone_from(&p.points);
                }
            }
            if (4.0..6.5).contains(&t) {
                eta_during_push = eta_during_push.max(out.status.eta);
            }
            events.extend(out.events.iter().cloned());
            trail.push((t, h.truth().pose));
            if out
                .status
                .goal
                .as_ref()
                .is_some_and(|g| g.state == GoalState::Reached)
            {
                reached_at = Some(t);
            }
        }
        assert!(collisions(&events).is_empty(), "{:?}", collisions(&events));
        assert!(!plan.is_empty());
        let max_left = trail
            .iter()
            .filter(|(t, _)| (4.0..8.0).contains(t))
            .map(|(_, p)| offset_from(&plan, *p))
            .fold(f64::MIN, f64::max);
        let before = trail
            .iter()
            .filter(|(t, _)| (3.0..4.0).contains(t))
            .map(|(_, p)| offset_from(&plan, *p).abs())
            .fold(0.0, f64::max);
        assert!(
            eta_during_push > 0.8,
            "the rider took the lead: η = {eta_during_push}"
        );
        assert!(
            max_left > 0.25 && max_left > before + 0.2,
            "deviated left by {max_left:.2} m (before: {before:.2} m)"
        );
        // Back on the plan: a few seconds after the push the chair follows it again.
        let later = trail
            .iter()
            .filter(|(t, _)| (12.0..14.0).contains(t))
            .map(|(_, p)| offset_from(&plan, *p).abs())
            .fold(0.0, f64::max);
        assert!(later < 0.2, "returned to the plan: {later:.2} m off");
        assert!(reached_at.is_some(), "and reached the end");
    }

    #[test]
    fn manual_follows_the_joystick() {
        let mut h = corridor(13);
        let (events, trail, _) = run(
            &mut h,
            6.0,
            |t| {
                if t < 3.0 {
                    vec![joy(0.5, 0.0)]
                } else {
                    vec![joy(0.0, 0.6)]
                }
            },
            |_| false,
        );
        assert!(collisions(&events).is_empty());
        let at = |s: f64| trail[((s / 0.02) as usize).min(trail.len() - 1)];
        assert!(
            at(3.0).x > 0.8 && at(3.0).y.abs() < 0.05,
            "drove straight ahead: {:?}",
            at(3.0)
        );
        assert!(
            at(6.0).theta > at(3.0).theta + 1.0,
            "turned left on the spot: {:?}",
            at(6.0)
        );
        assert!(
            (at(6.0).x - at(3.0).x).abs() < 0.3,
            "stopped, then turned in place"
        );
    }

    /// Drives autonomously to `end` (goal sent at 2 s) for up to `limit_s`; once `due` says
    /// so, a pedestrian steps onto the path `ahead_m` in front of the chair. Returns the
    /// events and whether the goal was reached.
    fn run_with_pedestrian(
        h: &mut Harness,
        limit_s: f64,
        ahead_m: f64,
        due: impl Fn(&Harness) -> bool,
    ) -> (Vec<Event>, bool) {
        let mut events = Vec::new();
        let mut placed = false;
        let mut reached = false;
        while h.sim.time_s() < limit_s && !reached {
            let t = h.sim.time_s();
            let cmds = if (2.0..2.02).contains(&t) {
                vec![Command::Mode(Mode::Autonomous), goto("end")]
            } else {
                vec![]
            };
            let out = h.step(cmds);
            events.extend(out.events.iter().cloned());
            reached = out
                .status
                .goal
                .as_ref()
                .is_some_and(|g| g.state == GoalState::Reached);
            if !placed && due(h) {
                let p = h.truth().pose;
                let at = [p.x + ahead_m * p.theta.cos(), p.y + ahead_m * p.theta.sin()];
                h.sim.add_obstacle(
                    "pedestrian",
                    Outline::Circle {
                        center: at,
                        radius: 0.25,
                    },
                    [0.0, 1.75],
                );
                placed = true;
            }
        }
        assert!(placed, "the pedestrian stepped in");
        (events, reached)
    }

    #[test]
    fn an_obstacle_stepping_in_is_avoided_or_waited_for_never_hit() {
        let mut h = corridor(14);
        // At 14 s, a pedestrian steps onto the path 1.8 m ahead of the chair.
        let (events, reached) = run_with_pedestrian(&mut h, 120.0, 1.8, |h| h.sim.time_s() >= 14.0);
        assert!(collisions(&events).is_empty(), "{:?}", collisions(&events));
        let kinds: Vec<&str> = events.iter().map(|e| e.kind.as_str()).collect();
        if reached {
            assert!(
                kinds.contains(&"replanned"),
                "reached the end around it: {kinds:?}"
            );
        } else {
            // No way past: the chair waited, then gave the goal up, standing still.
            assert!(kinds.contains(&"goal_failed"), "{kinds:?}");
            assert!(
                h.truth().twist.v.abs() < 0.02,
                "stopped: {:?}",
                h.truth().twist
            );
        }
        eprintln!("pedestrian: reached {reached}, events {kinds:?}");
    }

    #[test]
    fn a_failing_solver_brakes_the_chair_and_says_so() {
        let mut h = corridor(15);
        let (_, _, _) = run(
            &mut h,
            7.0,
            |t| {
                if (2.0..2.02).contains(&t) {
                    vec![Command::Mode(Mode::Autonomous), goto("end")]
                } else {
                    vec![]
                }
            },
            |_| false,
        );
        assert!(
            h.truth().twist.v > 0.3,
            "driving before the fault: {:?}",
            h.truth().twist
        );
        h.node
            .navigator_mut()
            .unwrap()
            .mpc_mut()
            .set_time_budget(1e-9);
        let (events, _, _) = run(&mut h, 9.0, |_| vec![], |_| false);
        let fallbacks = events
            .iter()
            .filter(|e| e.kind == "solver_fallback")
            .count();
        assert!(fallbacks > 0, "solver_fallback raised");
        assert!(
            h.truth().twist.v.abs() < 0.02,
            "stopped: {:?}",
            h.truth().twist
        );
    }

    /// A 12 m × 6 m hall, room enough to go round someone.
    const HALL: &str = r#"
name = "hall"
[world]
ceiling_m = 3.0
[chair]
start = { x = 1.0, y = 3.0 }
[[destination]]
name = "start"
pose = { x = 1.0, y = 3.0 }
[[destination]]
name = "end"
pose = { x = 11.0, y = 3.0 }
[[obstacle]]
kind = "polygon"
name = "walls"
points = [[0.0, 0.0], [12.0, 0.0], [12.0, 6.0], [0.0, 6.0], [0.0, 5.9], [11.9, 5.9], [11.9, 0.1], [0.1, 0.1], [0.1, 5.9], [0.0, 5.9]]
z = [0.0, 3.0]
"#;

    #[test]
    fn in_the_open_a_pedestrian_on_the_path_is_planned_around() {
        let hall = crate::scenario::parse(HALL, "hall.toml").unwrap();
        let mut h = Harness::new(&hall, ChairId::new("hall").unwrap(), 16);
        // Someone steps onto the straight path 2.5 m ahead once the chair is under way.
        let (events, reached) = run_with_pedestrian(&mut h, 60.0, 2.5, |h| h.truth().pose.x >= 3.0);
        let kinds: Vec<&str> = events.iter().map(|e| e.kind.as_str()).collect();
        assert!(reached, "reached the end: {kinds:?}");
        assert!(collisions(&events).is_empty(), "{:?}", collisions(&events));
        assert!(
            kinds.contains(&"replanned"),
            "planned around the pedestrian: {kinds:?}"
        );
    }
}
