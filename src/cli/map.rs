//! `conav map build | survey | info | import | export`: build a map file by a mapping drive
//! in the simulator, say what a map file holds, and bring ROS maps in and out.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use conav_mapstore::{load, save, StoredMap};
use conav_protocol::grid::{FREE, OCCUPIED, UNKNOWN};
use conav_protocol::Place;
use conav_robot::NodeConfig;
use conav_sim::floor_plan::WALL_FROM;
use conav_sim::mapping::{build_map_with, cache_dir, surveyed_with, BuiltMap, Progress, Survey};
use conav_sim::Scenario;

use super::world::{read_places, WorldArgs};

#[derive(Args)]
pub struct MapArgs {
    #[command(subcommand)]
    command: MapCommand,
}

#[derive(Subcommand)]
enum MapCommand {
    /// Drive the simulated chair through the scenario's destinations, flat out, while the
    /// robot builds its occupancy grid from its own scans; save it with the destinations.
    /// With --from, map a ROS 2 bag instead: its scans and odometry through the same
    /// pipeline.
    Build(BuildArgs),
    /// Survey a scenario into the cache that `conav sim` drives on (it does so on first use
    /// otherwise), and say where the map is kept.
    Survey {
        #[command(flatten)]
        world: WorldArgs,
    },
    /// Describe a map file.
    Info {
        #[arg(value_name = "FILE")]
        file: PathBuf,
    },
    /// Make a map file of a ROS map (map_server YAML with its PGM or PNG image).
    Import {
        #[arg(value_name = "MAP.yaml")]
        yaml: PathBuf,
        /// Where to write the map (SQLite).
        #[arg(long, value_name = "FILE.db")]
        out: PathBuf,
        /// Named places on it: a TOML file of `[[destination]]` tables (name, pose).
        #[arg(long, value_name = "FILE.toml")]
        destinations: Option<PathBuf>,
    },
    /// Write a map file's grid as a ROS map (DIR/NAME.yaml with NAME.pgm, or NAME.png
    /// where the grid holds probabilities), for map_server, RViz2 and Nav2.
    Export {
        #[arg(value_name = "FILE.db")]
        file: PathBuf,
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        #[arg(long, default_value = "map")]
        name: String,
    },
}

#[derive(Args)]
struct BuildArgs {
    #[command(flatten)]
    world: WorldArgs,
    /// The destinations to drive to, in order (repeatable; default: the scenario's, but
    /// `start`, in file order).
    #[arg(long = "via", value_name = "DESTINATION")]
    route: Vec<String>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Give up a leg after this many simulated seconds.
    #[arg(long, default_value_t = 180.0, value_name = "SECS")]
    leg_limit: f64,
    /// Where to write the map (SQLite).
    #[arg(long, value_name = "FILE.db")]
    out: PathBuf,
    /// Build without loop closure (keyframes and the grid on the odometry alone), to
    /// compare.
    #[arg(long)]
    no_loop_closure: bool,
    /// A ROS 2 bag (MCAP) to map instead of a drive in the simulator: its scans (one
    /// sensor_msgs/LaserScan, sensor_msgs/PointCloud2 or velodyne_msgs/VelodyneScan topic)
    /// and its odometry (one nav_msgs/Odometry topic).
    #[arg(
        long,
        value_name = "FILE.mcap",
        conflicts_with_all = ["scenario", "world", "route", "seed", "leg_limit"]
    )]
    from: Option<PathBuf>,
    /// With --from: the scan or cloud topic, where the bag holds more than one.
    #[arg(long, value_name = "TOPIC", requires = "from")]
    scan: Option<String>,
    /// With --from: the odometry topic, where the bag holds more than one.
    #[arg(long, value_name = "TOPIC", requires = "from")]
    odom: Option<String>,
    /// With --from: the chair's description (`conav robot`'s), for the node's settings and
    /// the LiDAR's mounting where the bag's /tf_static does not give it.
    #[arg(long, value_name = "chair.toml", requires = "from")]
    config: Option<PathBuf>,
}

pub fn run(args: &MapArgs) -> Result<()> {
    match &args.command {
        MapCommand::Build(b) => build(b),
        MapCommand::Info { file } => info(file),
        MapCommand::Import {
            yaml,
            out,
            destinations,
        } => import(yaml, out, destinations.as_deref()),
        MapCommand::Export { file, out, name } => export(file, out, name),
        MapCommand::Survey { world } => {
            let scenario = world.scenario()?;
            let survey = surveyed(&scenario);
            if !survey.missing.is_empty() {
                bail!(
                    "the survey of {} did not reach {} destination(s), so its map at {} lacks what lies beyond:\n  {}",
                    scenario.name,
                    survey.missing.len(),
                    survey.path.display(),
                    survey.missing.join("\n  ")
                );
            }
            println!(
                "conav map survey: {} kept at {}",
                scenario.name,
                survey.path.display()
            );
            Ok(())
        }
    }
}

fn build(args: &BuildArgs) -> Result<()> {
    if let Some(bag) = &args.from {
        return super::bag_map::build_from_bag(&super::bag_map::FromBag {
            bag,
            scan: args.scan.as_deref(),
            odom: args.odom.as_deref(),
            config: args.config.as_deref(),
            close_loops: !args.no_loop_closure,
            out: &args.out,
        });
    }
    if !(args.leg_limit.is_finite() && args.leg_limit > 0.0) {
        bail!(
            "--leg-limit must be a positive number of seconds, got {}",
            args.leg_limit
        );
    }
    let scenario = args.world.scenario()?;
    for name in &args.route {
        if scenario.destination(name).is_none() {
            let known: Vec<&str> = scenario
                .destinations
                .iter()
                .map(|d| d.name.as_str())
                .collect();
            bail!(
                "--via {name}: no such destination in {} (known: {})",
                scenario.name,
                known.join(", ")
            );
        }
    }
    let started = std::time::Instant::now();
    let mut cfg = NodeConfig::default();
    cfg.localise.keyframes.close_loops = !args.no_loop_closure;
    let built = drive_with_progress(
        "conav map build",
        &scenario,
        (args.seed, cfg),
        &args.route,
        args.leg_limit,
    )?;
    let stored = built.stored(format!(
        "conav map build on {} ({}), seed {}{}",
        scenario.name,
        scenario.source,
        args.seed,
        if args.no_loop_closure {
            ", no loop closure"
        } else {
            ""
        }
    ));
    save(&args.out, &stored)?;
    let (occupied, free, _) = counts(&stored);
    println!(
        "conav map build: {} written: {:.1} m driven in {:.0} s simulated ({:.1} s here), {} of {} destinations reached, {} collision(s); {} keyframes, {} loop closure(s), the pose {:.3} m from the truth at the end; {} × {} cells at {} m, {occupied} occupied, {free} free",
        args.out.display(),
        built.distance_m,
        built.time_s,
        started.elapsed().as_secs_f64(),
        built.reached,
        if args.route.is_empty() { stored.destinations.len().saturating_sub(1) } else { args.route.len() },
        built.collisions,
        built.keyframes.len(),
        built.loop_closures,
        built.end_error_m,
        stored.grid.width,
        stored.grid.height,
        stored.grid.resolution_m
    );
    if !built.missed.is_empty() {
        bail!(
            "{} is incomplete: {} destination(s) not reached:\n  {}",
            args.out.display(),
            built.missed.len(),
            built.missed.join("\n  ")
        );
    }
    Ok(())
}

/// A mapping drive with a progress line on stderr: one that rewrites itself on a terminal,
/// a line every 30 s of simulated time elsewhere.
fn drive_with_progress(
    label: &str,
    scenario: &Scenario,
    (seed, cfg): (u64, NodeConfig),
    route: &[String],
    leg_limit: f64,
) -> Result<BuiltMap> {
    let terminal = std::io::stderr().is_terminal();
    let built = build_map_with(scenario, seed, route, leg_limit, cfg, |p| {
        progress_line(label, terminal, p);
    })
    .context("the mapping drive built no grid")?;
    if terminal {
        eprintln!();
    }
    Ok(built)
}

fn progress_line(label: &str, terminal: bool, p: Progress) {
    let line = format!(
        "{label}: leg {}/{}, {:.0} s simulated, {:.1} m driven",
        p.leg + 1,
        p.legs,
        p.time_s,
        p.distance_m
    );
    if terminal {
        eprint!("\r{line}   ");
        let _ = std::io::stderr().flush();
    } else if (p.time_s % 30.0) < 5.0 {
        eprintln!("{line}");
    }
}

/// The map the robot surveyed of `scenario`, surveyed now (with a progress line) when it
/// has none kept.
pub fn surveyed(scenario: &Scenario) -> Survey {
    let terminal = std::io::stderr().is_terminal();
    let mut announced = false;
    let survey = surveyed_with(scenario, |p| {
        if !announced {
            announced = true;
            eprintln!(
                "conav: the robot has no map of {} yet; surveying it once (kept in {})",
                scenario.name,
                cache_dir().display()
            );
        }
        progress_line("conav: survey", terminal, p);
    });
    if announced && terminal {
        eprintln!();
    }
    survey
}

/// The same for a process that drives on the map anyway: what the survey did not reach is
/// said on stderr, once per start.
pub fn surveyed_warning(scenario: &Scenario) -> Survey {
    let survey = surveyed(scenario);
    for line in &survey.missing {
        eprintln!(
            "conav: warning: the map of {} ({}) is incomplete: {line}",
            scenario.name,
            survey.path.display()
        );
    }
    survey
}

fn counts(map: &StoredMap) -> (usize, usize, usize) {
    let c = |v: u8| map.grid.cells.iter().filter(|x| **x == v).count();
    (c(OCCUPIED), c(FREE), c(UNKNOWN))
}

fn info(file: &std::path::Path) -> Result<()> {
    let map = load(file)?;
    let (occupied, free, unknown) = counts(&map);
    let g = &map.grid;
    println!("{}: {}", file.display(), map.source);
    println!(
        "  grid {} × {} cells at {} m ({:.1} m × {:.1} m from ({:.2}, {:.2})): {occupied} occupied, {free} free, {unknown} unknown",
        g.width,
        g.height,
        g.resolution_m,
        g.width as f32 * g.resolution_m,
        g.height as f32 * g.resolution_m,
        g.origin[0],
        g.origin[1]
    );
    let loops = map.edges.iter().filter(|e| e.is_loop).count();
    let points: usize = map.keyframes.iter().map(|k| k.cloud.len()).sum();
    println!(
        "  {} keyframes ({points} points, {:.1} m of path), pose graph of {} edges with {loops} loop closure(s)",
        map.keyframes.len(),
        map.keyframes.last().map_or(0.0, |k| k.travelled_m),
        map.edges.len()
    );
    for Place { name, pose: p } in &map.destinations {
        println!(
            "  destination {name}: ({:.2}, {:.2}, {:.2} rad)",
            p.x, p.y, p.theta
        );
    }
    for line in &map.missing {
        println!("  incomplete: {line}");
    }
    Ok(())
}

fn import(yaml: &Path, out: &Path, destinations: Option<&Path>) -> Result<()> {
    let (grid, meta) = conav_mapstore::ros::read(yaml)?;
    let destinations = match destinations {
        Some(path) => {
            let places = read_places(path)?;
            for p in &places {
                let cell = grid
                    .cell_of(p.pose.x, p.pose.y)
                    .and_then(|(x, y)| grid.get(x, y));
                if cell.is_none_or(|c| c >= WALL_FROM) {
                    bail!(
                        "--destinations {}: {:?} at ({:.2}, {:.2}) is not on the map's open floor",
                        path.display(),
                        p.name,
                        p.pose.x,
                        p.pose.y
                    );
                }
            }
            places
        }
        None => Vec::new(),
    };
    let stored = StoredMap {
        grid,
        destinations,
        source: format!(
            "imported from the ROS map {} ({} mode)",
            yaml.display(),
            meta.mode.name()
        ),
        keyframes: Vec::new(),
        edges: Vec::new(),
        missing: Vec::new(),
    };
    save(out, &stored)?;
    let (occupied, free, unknown) = counts(&stored);
    println!(
        "conav map import: {} written: {} × {} cells at {} m, {occupied} occupied, {free} free, {unknown} unknown, {} destination(s)",
        out.display(),
        stored.grid.width,
        stored.grid.height,
        stored.grid.resolution_m,
        stored.destinations.len()
    );
    Ok(())
}

fn export(file: &Path, out: &Path, name: &str) -> Result<()> {
    let map = load(file)?;
    let written = conav_mapstore::ros::write(&map.grid, out, name)?;
    println!(
        "conav map export: {} and {} written ({} mode)",
        written.yaml.display(),
        written.image.display(),
        written.mode.name()
    );
    Ok(())
}
