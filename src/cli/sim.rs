//! `conav sim`: the simulated chair in a scenario, its node on an embedded Zenoh peer.

use anyhow::{Context, Result};
use clap::Args;
use conav_bus::runner::Runner;
use conav_bus::{open_session, zenoh_error, Bus, SessionOptions};
use conav_protocol::{encode, key, ChairId, JsonMessage, Odometry, Topic};
use conav_robot::record::RecordWriter;
use conav_sim::harness::MapSource;
use conav_sim::{resolve, Harness};
use tokio::time::sleep_until;
use tracing::info;
use zenoh::bytes::Encoding;

use super::{positive, start_ui, HttpArgs, DEFAULT_ENDPOINT};

#[derive(Args)]
pub struct SimArgs {
    /// Built-in scenario name or path of a scenario file.
    #[arg(long, default_value = "corridor", value_name = "NAME|FILE")]
    scenario: String,
    /// The chair's id: its keys live under conav/<ID>/.
    #[arg(long, default_value = "chair1", value_name = "ID")]
    chair: String,
    /// Zenoh endpoint to listen on (repeatable; tcp/127.0.0.1:0 picks a free port).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Zenoh endpoint (a router or another peer) to connect to (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Enable multicast scouting (off: only named endpoints are reached).
    #[arg(long)]
    scout: bool,
    /// A standard Zenoh JSON5 configuration file to start from (a router to join as a
    /// client, TLS, …); --listen and --connect apply on top. Credentials come from
    /// CONAV_ZENOH_USER and CONAV_ZENOH_PASSWORD (or CONAV_ZENOH_PASSWORD_FILE).
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<std::path::PathBuf>,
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
    /// Record every cycle's inputs (and its outputs' fingerprint) to FILE, for `conav replay`.
    #[arg(long, value_name = "FILE")]
    record: Option<std::path::PathBuf>,
}

pub async fn run(args: SimArgs) -> Result<()> {
    let speed = positive("--speed", args.speed)?;
    let duration_s = args
        .duration
        .map(|d| positive("--duration", d))
        .transpose()?;
    let chair = ChairId::new(&args.chair).context("--chair")?;
    let scenario = resolve(&args.scenario)?;
    let listen = if args.listen.is_empty() && args.zenoh_config.is_none() {
        vec![DEFAULT_ENDPOINT.to_owned()]
    } else {
        args.listen
    };
    let opts = SessionOptions {
        mode: "peer",
        listen,
        connect: args.connect,
        scout: args.scout,
        config_file: args.zenoh_config,
    };
    let session = open_session(&opts).await?;
    let locators = conav_bus::locators(&session).await;
    let ui = if args.headless {
        None
    } else {
        Some(start_ui(session.clone(), &args.http).await?)
    };
    // Ground truth is the simulator's, published beside the robot's keys, never through them.
    let truth_key = key(&chair, &Topic::Truth);
    let truth_publisher = session
        .declare_publisher(truth_key.clone())
        .encoding(Encoding::from(Odometry::encoding()))
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .await
        .map_err(|e| anyhow::anyhow!("cannot declare {truth_key}: {}", zenoh_error(&e)))?;
    let mut bus = Bus::open(session, chair.clone()).await?;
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
            let (map, path) = super::map::surveyed(&scenario);
            info!(map = %path.display(), "driving on the surveyed map");
            MapSource::Given(map)
        }
    };
    let mut harness = Harness::build(
        &scenario,
        chair.clone(),
        args.seed,
        conav_sim::SimConfig::default(),
        conav_robot::NodeConfig::default(),
        source,
    );
    let mut recorder = match &args.record {
        Some(path) => {
            harness = harness.recording();
            let file = std::fs::File::create(path)
                .with_context(|| format!("--record {}: cannot create the file", path.display()))?;
            let (header, map) = harness.header();
            let grid = map.map(|m| &m.grid);
            let writer = RecordWriter::new(std::io::BufWriter::new(file), header, grid)
                .with_context(|| format!("--record {}", path.display()))?;
            Some((path.clone(), writer))
        }
        None => None,
    };
    let period = harness.period_s();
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
        super::print_urls(ui);
    }

    let mut runner = Runner::new(period, speed);
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    loop {
        let now = harness.sim.time_s();
        if duration_s.is_some_and(|d| now >= d - 1e-9) {
            break;
        }
        runner
            .tick(&mut bus, now, |commands| harness.step(commands))
            .await?;
        if let Some((path, writer)) = &mut recorder {
            for (inputs, outputs) in harness.drain_recorded() {
                writer
                    .write(&inputs, Some(outputs))
                    .with_context(|| format!("--record {}", path.display()))?;
            }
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
    if let Some((path, writer)) = recorder {
        writer
            .finish()
            .with_context(|| format!("--record {}", path.display()))?;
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
