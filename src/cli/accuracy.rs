//! `conav accuracy`: how well the robot knows where it is. Drives the simulated chair
//! autonomously from `start` to `end`, flat out, and compares the node's pose estimate in
//! `map` with the simulator's ground truth (which only this scoring sees).

use anyhow::{bail, Result};
use clap::Args;
use conav_protocol::{ChairId, Command, GoalCommand, GoalState, Mode};
use conav_robot::NodeConfig;
use conav_sim::raster::{map_quality, rasterize};
use conav_sim::{resolve, Harness, SimConfig};

#[derive(Args)]
pub struct AccuracyArgs {
    /// Built-in scenario name or path of a scenario file.
    #[arg(long, default_value = "corridor", value_name = "NAME|FILE")]
    scenario: String,
    /// Seeds to run (repeatable).
    #[arg(long = "seed", default_values_t = [1u64, 2, 3])]
    seeds: Vec<u64>,
    /// Give up a run after this many simulated seconds.
    #[arg(long, default_value_t = 120.0, value_name = "SECS")]
    limit: f64,
    /// Print each run's warnings and critical events.
    #[arg(long)]
    verbose: bool,
    /// Drive on this map file (`conav map build`) instead of the scenario's survey.
    #[arg(long, value_name = "FILE.db")]
    map: Option<std::path::PathBuf>,
    /// Instead of the drives: N chairs placed at random on the map (the first seed's
    /// draw), each finding itself by the search of the whole map from one revolution.
    #[arg(long, value_name = "N")]
    anywhere: Option<usize>,
    /// A setting of the robot's (`localise.lio.max_points_per_voxel=40`) or, under `sim.`,
    /// of the simulator's (`sim.lidar.noise_std_m=0.01`), as a study arm takes them
    /// (repeatable). The surveyed map stays the default survey's.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    settings: Vec<String>,
}

/// One run's figures.
struct Figures {
    reached: bool,
    distance_m: f64,
    ate_rmse_m: f64,
    end_error_m: f64,
    collisions: usize,
    /// The built grid's occupied cells against the scenario's solids: precision, recall.
    map: Option<(f64, f64)>,
    /// The estimate's mean offset from the truth along the chair's heading and to its left.
    offset_m: (f64, f64),
}

/// What every run of one `conav accuracy` shares.
struct Drives<'a> {
    scenario: &'a conav_sim::Scenario,
    limit_s: f64,
    verbose: bool,
    map: Option<&'a conav_robot::MapData>,
    node: NodeConfig,
    sim: SimConfig,
}

fn run(d: &Drives<'_>, seed: u64, (lidar, matching): (bool, bool)) -> Result<Figures> {
    let (scenario, limit_s, verbose, map) = (d.scenario, d.limit_s, d.verbose, d.map);
    let mut cfg = d.node;
    cfg.localise.lidar_odometry = lidar;
    cfg.localise.map_matching = matching;
    cfg.localise.build_grid = lidar;
    let chair = ChairId::new("eval")?;
    let simcfg = d.sim;
    let mut h = match map {
        Some(m) => Harness::with_map(scenario, chair, seed, simcfg, cfg, m.clone()),
        None => conav_sim::mapping::on_survey_with(scenario, chair, seed, simcfg, cfg),
    };
    let goal = Command::Goal(GoalCommand {
        destination: Some("end".into()),
        ..GoalCommand::default()
    });
    let (mut sq, mut n, mut distance_m) = (0.0, 0usize, 0.0);
    let mut last = h.truth().pose;
    let mut reached = false;
    let mut collisions = 0;
    // The estimate's offset from the truth in the chair's frame, summed: along its heading
    // and to its left. A steady lean shows here where the RMSE only grows.
    let (mut along, mut across) = (0.0, 0.0);
    while h.sim.time_s() < limit_s {
        let t = h.sim.time_s();
        // Two seconds at rest first: the gyro's bias is learned with the wheels still.
        let commands = if (2.0..2.0 + h.period_s() - 1e-9).contains(&t) {
            vec![Command::Mode(Mode::Autonomous), goal.clone()]
        } else {
            Vec::new()
        };
        // The truth at the instant the cycle's estimate is for (before the simulator steps
        // on to the next cycle: 20 ms, 1.4 cm at 0.7 m/s).
        let truth = h.truth().pose;
        let out = h.step(commands);
        if verbose {
            for e in out
                .events
                .iter()
                .filter(|e| e.severity != conav_protocol::Severity::Info)
            {
                println!("      {:6.2} s  {}: {}", e.stamp, e.kind, e.message);
            }
        }
        collisions += out
            .events
            .iter()
            .filter(|e| e.kind == conav_protocol::EventKind::Collision)
            .count();
        let est = out.status.pose;
        let (ex, ey) = (est.x - truth.x, est.y - truth.y);
        sq += ex * ex + ey * ey;
        along += ex * truth.theta.cos() + ey * truth.theta.sin();
        across += -ex * truth.theta.sin() + ey * truth.theta.cos();
        n += 1;
        distance_m += (truth.x - last.x).hypot(truth.y - last.y);
        last = truth;
        if out
            .status
            .goal
            .as_ref()
            .is_some_and(|g| g.state == GoalState::Reached)
        {
            reached = true;
            break;
        }
    }
    let est = h.node.pose();
    let truth = h.truth().pose;
    let model = d.sim.chair;
    let true_grid = rasterize(
        &scenario.world,
        0.05,
        model.clearance_m,
        model.height_m,
        0.5,
    );
    let map = h
        .node
        .localiser()
        .built_grid(h.sim.time_s())
        .map(|g| map_quality(&g, &true_grid));
    Ok(Figures {
        map,
        reached,
        distance_m,
        ate_rmse_m: (sq / n.max(1) as f64).sqrt(),
        offset_m: (along / n.max(1) as f64, across / n.max(1) as f64),
        end_error_m: (est.x - truth.x).hypot(est.y - truth.y),
        collisions,
    })
}

pub fn run_all(args: &AccuracyArgs) -> Result<()> {
    if !(args.limit.is_finite() && args.limit > 2.0) {
        bail!("--limit must be more than 2 s, got {}", args.limit);
    }
    let scenario = resolve(&args.scenario)?;
    let map = match &args.map {
        Some(path) => {
            let stored = conav_mapstore::load(path)?;
            Some(conav_robot::MapData {
                grid: stored.grid,
                destinations: stored.destinations,
            })
        }
        None => None,
    };
    let settings: Vec<&str> = args.settings.iter().map(String::as_str).collect();
    let configured = conav_sim::study::arms::arm("accuracy", &settings)
        .map_err(|e| anyhow::anyhow!("--set: {}", e.trim_start_matches("arm accuracy: ")))?;
    if let Some(starts) = args.anywhere {
        if !args.settings.is_empty() {
            bail!("--set applies to the drives; --anywhere searches with the default settings");
        }
        if starts == 0 {
            bail!("--anywhere must be at least 1");
        }
        let map = match map {
            Some(m) => m,
            None => super::map::surveyed_warning(&scenario).map,
        };
        return super::anywhere::run(&scenario, &map, starts, args.seeds[0]);
    }
    let drives = Drives {
        scenario: &scenario,
        limit_s: args.limit,
        verbose: args.verbose,
        map: map.as_ref(),
        node: configured.node,
        sim: configured.sim,
    };
    println!("seed  localisation        reached  distance  ATE RMSE  end error  drift    collisions  offset along / across  map precision / recall");
    for &seed in &args.seeds {
        for (mode, name) in [
            ((false, false), "wheels + gyro"),
            ((true, false), "LiDAR-inertial"),
            ((true, true), "LIO + map matching"),
        ] {
            let f = run(&drives, seed, mode)?;
            println!(
                "{seed:<5} {name:<19} {:<8} {:>6.2} m  {:>6.3} m  {:>7.3} m  {:>5.2} %  {:<10}  {:+.3} m / {:+.3} m     {}",
                if f.reached { "yes" } else { "no" },
                f.distance_m,
                f.ate_rmse_m,
                f.end_error_m,
                100.0 * f.end_error_m / f.distance_m.max(1e-9),
                f.collisions,
                f.offset_m.0,
                f.offset_m.1,
                f.map.map_or_else(
                    || "—".to_owned(),
                    |(p, r)| format!("{:.1} % / {:.1} %", 100.0 * p, 100.0 * r)
                )
            );
        }
    }
    Ok(())
}
