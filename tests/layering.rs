//! Ground truth stays in the simulator: the robot's crates cannot reach it. Read from
//! Cargo.lock, the robot's core (`conav-robot`), its Zenoh edge (`conav-bus`) and its device
//! drivers (`conav-drivers`) do not depend on the simulator (`conav-sim`), directly or
//! through anything else, so no code the robot runs can name the scenario's geometry or the
//! true pose.

use std::collections::{BTreeMap, BTreeSet};

/// Each locked package's name and the names of its dependencies.
fn lock_graph() -> BTreeMap<String, Vec<String>> {
    let lock = include_str!("../Cargo.lock");
    let mut graph = BTreeMap::new();
    for block in lock.split("[[package]]").skip(1) {
        let name = block
            .lines()
            .find_map(|l| l.strip_prefix("name = \""))
            .map(|n| n.trim_end_matches('"').to_owned())
            .unwrap_or_default();
        let deps = block
            .split_once("dependencies = [")
            .map(|(_, rest)| rest.split(']').next().unwrap_or(""))
            .unwrap_or("")
            .split(',')
            .filter_map(|d| d.trim().trim_matches('"').split(' ').next())
            .filter(|d| !d.is_empty())
            .map(str::to_owned)
            .collect();
        graph.insert(name, deps);
    }
    graph
}

fn reachable(graph: &BTreeMap<String, Vec<String>>, from: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![from.to_owned()];
    while let Some(p) = todo.pop() {
        for d in graph.get(&p).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

#[test]
fn the_robot_cannot_reach_the_simulator() {
    let graph = lock_graph();
    assert!(
        reachable(&graph, "conav").contains("conav-sim"),
        "the lock file was read: the command line uses the simulator"
    );
    for robot in [
        "conav-robot",
        "conav-bus",
        "conav-protocol",
        "conav-drivers",
    ] {
        assert!(graph.contains_key(robot), "{robot} is locked");
        let deps = reachable(&graph, robot);
        assert!(
            !deps.contains("conav-sim"),
            "{robot} reaches conav-sim: {deps:?}"
        );
    }
}
