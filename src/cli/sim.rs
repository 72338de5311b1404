//! `conav sim`: the simulated chair in a scenario, its node on an embedded Zenoh peer.

use anyhow::{Context, Result};
use clap::Args;
use conav_bus::runner::Runner;
use conav_bus::{open_session, zenoh_error, Bus};
use conav_protocol::{encode, key, ChairId, JsonMessage, Odometry, Topic};
use conav_robot::record::{cycle_frames, header_frames, RecordWriter};
use conav_sim::harness::MapSource;
use conav_sim::Harness;
use tokio::time::sleep_until;
use tracing::info;
use zenoh::bytes::Encoding;

use crate::mcap_log::{now_ns, McapLog};

use super::world::WorldArgs;
use super::{positive, start_ui, HttpArgs, PeerArgs};

#[derive(Args)]
pub struct SimArgs {
    #[command(flatten)]
    world: WorldArgs,
    /// The chair's id: its keys live under conav/<ID>/.
    #[arg(long, default_value = "chair1", value_name = "ID")]
    chair: String,
    #[command(flatten)]
    zenoh: PeerArgs,
    #[command(flatten)]
    ros2: super::Ros2Args,
    /// Seed of every random draw in the simulation.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated seconds per wall-clock second.
    #[arg(long, default_value_t = 1.0, value_name = "FACTOR")]
    speed: f64,
    /// Stop after this many simulated seconds.
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
    /// Run without the web UI.
    #[arg(long)]
    headless: bool,
    /// Keep the riders' learned blends (`cmd/rider`, `blend.learn`) in this JSON file, read
    /// at start and written as they change; without it they last as long as the process.
    #[arg(long, value_name = "FILE.json")]
    riders: Option<std::path::PathBuf>,
    /// A setting of the robot's (`blend.learn.on=true`) or, under `sim.`, of the
    /// simulator's (`sim.chair.command_latency_s=0.3`), as a study arm takes them
    /// (repeatable; docs/configuration.md lists the robot's).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    settings: Vec<String>,
    #[command(flatten)]
    http: HttpArgs,
    /// Drive on a map file the robot built (`conav map build`). Without it (and without
    /// --mapping) the robot drives on the map its survey of the scenario built, surveyed
    /// on first use and kept (see `conav map build`).
    #[arg(long, value_name = "FILE.db", conflicts_with = "mapping")]
    map: Option<std::path::PathBuf>,
    /// Start with no map: the robot builds it as the chair drives, and goals plan through
    /// what it has seen so far.
    #[arg(long)]
    mapping: bool,
    /// Record every cycle's inputs (and its outputs' fingerprint) to FILE, for `conav
    /// replay --verify`. A FILE.mcap also holds every sample the chair published, for
    /// `conav replay` and Foxglove Studio; any other name is a cycle file.
    #[arg(long, value_name = "FILE")]
    record: Option<std::path::PathBuf>,
    /// Speak the real chair's wires instead of running a node: VLP-16 packets on loopback
    /// UDP, the IMU and the motor board on pseudo-terminals, and DIR/chair.toml for
    /// `conav robot --config DIR/chair.toml` to drive them.
    #[arg(long, value_name = "DIR")]
    devices: Option<std::path::PathBuf>,
    /// With --devices: the LiDAR stops sending at this simulated second (a fault to test).
    #[arg(long, value_name = "SECS", requires = "devices")]
    stop_lidar_at: Option<f64>,
    /// Drive to this destination autonomously once the chair has settled, print how long
    /// it took, and stop (without --devices).
    #[arg(long, value_name = "DEST", conflicts_with = "devices")]
    goal: Option<String>,
    /// With --devices: the motor board falls silent at this simulated second.
    #[arg(long, value_name = "SECS", requires = "devices")]
    stop_board_at: Option<f64>,
    /// The robot is not told where the chair starts: it searches its whole map for it, as
    /// a chair switched on without `[map] initial_pose` does.
    #[arg(long, conflicts_with_all = ["mapping", "devices"])]
    pose_unknown: bool,
}

/// Where `--record` goes: a cycle file, or an MCAP file with the chair's samples beside.
enum Recorder {
    Cycles(
        std::path::PathBuf,
        RecordWriter<std::io::BufWriter<std::fs::File>>,
    ),
    Mcap(
        Box<McapLog>,
        zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    ),
}

pub async fn run(args: SimArgs) -> Result<()> {
    let speed = positive("--speed", args.speed)?;
    let duration_s = args
        .duration
        .map(|d| positive("--duration", d))
        .transpose()?;
    let chair = ChairId::new(&args.chair).context("--chair")?;
    let settings: Vec<&str> = args.settings.iter().map(String::as_str).collect();
    let configured = conav_sim::study::arms::arm("sim", &settings)
        .map_err(|e| anyhow::anyhow!("--set: {}", e.trim_start_matches("arm sim: ")))?;
    let scenario = args.world.scenario()?;
    if args.devices.is_some() {
        super::devices::check(
            speed,
            args.record.is_some(),
            args.mapping,
            args.map.is_some(),
        )?;
    }
    let session = open_session(&args.zenoh.options()).await?;
    let locators = conav_bus::locators(&session).await;
    let ui = if args.headless {
        None
    } else {
        Some(start_ui(session.clone(), &args.http).await?)
    };
    if let Some(dir) = &args.devices {
        let faults = super::devices::Faults {
            lidar_stops_at: args.stop_lidar_at,
            board_stops_at: args.stop_board_at,
        };
        let setup = super::devices::Setup {
            dir,
            scenario: &scenario,
            chair,
            seed: args.seed,
            duration_s,
            faults,
        };
        return super::devices::run(setup, session, &locators, ui.as_ref(), &args.http).await;
    }
    // Ground truth is the simulator's, published beside the robot's keys, never through them.
    let truth_key = key(&chair, &Topic::Truth);
    let truth_publisher = session
        .declare_publisher(truth_key.clone())
        .encoding(Encoding::from(Odometry::encoding()))
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .await
        .map_err(|e| anyhow::anyhow!("cannot declare {truth_key}: {}", zenoh_error(&e)))?;
    // Declared before the chair publishes, so a recording holds its first map.
    let samples = match &args.record {
        Some(path) if path.extension().is_some_and(|e| e == "mcap") => {
            let all = format!("conav/{chair}/**");
            Some(
                session
                    .declare_subscriber(all.clone())
                    .with(zenoh::handlers::FifoChannel::new(16_384))
                    .await
                    .map_err(|e| {
                        anyhow::anyhow!("cannot subscribe to {all}: {}", zenoh_error(&e))
                    })?,
            )
        }
        _ => None,
    };
    let mut bus = Bus::open(session, chair.clone()).await?;
    if let Some(opts) = args.ros2.options(configured.node.drive, true) {
        bus.join_ros2(opts).await?;
    }
    let source = match &args.map {
        Some(path) => {
            let stored = conav_mapstore::load(path)?;
            info!(map = %path.display(), source = %stored.source, "driving on a built map");
            MapSource::Given(conav_robot::MapData {
                grid: stored.grid,
                destinations: stored.destinations,
            })
        }
        None if args.mapping => {
            info!("mapping: the robot starts with no map");
            MapSource::Mapping
        }
        None => {
            let survey = super::map::surveyed_warning(&scenario);
            info!(map = %survey.path.display(), "driving on the surveyed map");
            MapSource::Given(survey.map)
        }
    };
    let mapping = matches!(source, MapSource::Mapping);
    let mut node_cfg = configured.node;
    // Mapping as it drives: its loop closures solved on a worker thread, not in the cycle.
    node_cfg.localise.keyframes.off_cycle |= mapping;
    let mut harness = Harness::build(
        &scenario,
        chair.clone(),
        args.seed,
        configured.sim,
        node_cfg,
        source,
    );
    if node_cfg.localise.keyframes.off_cycle {
        harness = harness.solving_closures(
            conav_robot::slam::closures::Closures::worker().context("the loop closures' thread")?,
        );
    }
    if args.pose_unknown {
        harness = harness.position_unknown();
        info!("the robot is not told where the chair starts: it searches its map");
    }
    let mut recorder = match (&args.record, samples) {
        (Some(path), Some(samples)) => {
            harness = harness.recording();
            let mut log = McapLog::create(path, false).context("--record")?;
            let (header, map) = harness.header();
            log.frames(&header_frames(header, map.map(|m| &m.grid))?, now_ns())?;
            Some(Recorder::Mcap(Box::new(log), samples))
        }
        (Some(path), None) => {
            harness = harness.recording();
            let file = std::fs::File::create(path)
                .with_context(|| format!("--record {}: cannot create the file", path.display()))?;
            let (header, map) = harness.header();
            let grid = map.map(|m| &m.grid);
            let writer = RecordWriter::new(std::io::BufWriter::new(file), header, grid)
                .with_context(|| format!("--record {}", path.display()))?;
            Some(Recorder::Cycles(path.clone(), writer))
        }
        (None, _) => None,
    };
    let period = harness.period_s();
    if let Some(renderer) = harness.sim.camera_renderer() {
        info!(%renderer, "the RGB-D camera renders its depth");
    }
    // One line on stdout that scripts (and the tests) read to find the chair.
    println!(
        "conav sim: chair {chair} in {} ({}), listening on {}",
        scenario.name,
        scenario.source,
        locators.join(" ")
    );
    info!(
        speed,
        seed = args.seed,
        headless = args.headless,
        "simulation running"
    );
    if let Some(ui) = &ui {
        super::print_urls(ui, &args.http)?;
    }

    let mut runner = Runner::new(period, speed).with_riders(super::riders(args.riders.as_deref())?);
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    let mut goal = args.goal.as_deref().map(super::GoalRun::new);
    loop {
        let now = harness.sim.time_s();
        if duration_s.is_some_and(|d| now >= d - 1e-9) {
            break;
        }
        let asked = goal.as_mut().map(|g| g.commands(now)).unwrap_or_default();
        let out = runner
            .tick(&mut bus, now, |mut commands| {
                commands.extend(asked);
                harness.step(commands)
            })
            .await?;
        if goal.as_mut().is_some_and(|g| g.done(&out, now)) {
            break;
        }
        match &mut recorder {
            Some(Recorder::Cycles(path, writer)) => {
                for (inputs, outputs) in harness.drain_recorded() {
                    writer
                        .write(&inputs, Some(outputs))
                        .with_context(|| format!("--record {}", path.display()))?;
                }
            }
            Some(Recorder::Mcap(log, samples)) => {
                let at = now_ns();
                for (inputs, outputs) in harness.drain_recorded() {
                    log.frames(&cycle_frames(&inputs, Some(outputs))?, at)?;
                }
                while let Ok(Some(s)) = samples.try_recv() {
                    log.zenoh_sample(&s, at)?;
                }
            }
            None => {}
        }
        truth_publisher
            .put(encode(&harness.truth()))
            .await
            .map_err(|e| anyhow::anyhow!("cannot publish on {truth_key}: {}", zenoh_error(&e)))?;
        tokio::select! {
            _ = sleep_until(runner.next_deadline()) => {}
            _ = &mut ctrl_c => break,
        }
    }
    match recorder {
        Some(Recorder::Cycles(path, writer)) => writer
            .finish()
            .with_context(|| format!("--record {}", path.display()))?,
        Some(Recorder::Mcap(mut log, samples)) => {
            let at = now_ns();
            while let Ok(Some(s)) = samples.try_recv() {
                log.zenoh_sample(&s, at)?;
            }
            log.finish().context("--record")?;
        }
        None => {}
    }
    if let Some(g) = &goal {
        println!("{}", g.report("conav sim"));
    }
    let truth = harness.truth();
    println!(
        "conav sim: stopped at {:.2} s simulated, chair at ({:.2}, {:.2}), {} collision(s), \
         {} command(s) refused",
        truth.stamp,
        truth.pose.x,
        truth.pose.y,
        harness.sim.collisions(),
        bus.refused_total()
    );
    Ok(())
}
