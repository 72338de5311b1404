//! `conav robot --config chair.toml`: the process on the chair. Its devices on their own
//! wires (conav-drivers), the node's cycle on the wall clock, the Zenoh edge, the map from
//! the map store, and optionally the web UI.

use std::collections::VecDeque;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use conav_bus::runner::Runner;
use conav_bus::{open_session, Bus, SessionOptions};
use conav_drivers::config::Chair;
use conav_drivers::devices::{DeviceChange, Monitor};
use conav_drivers::rosserial::LinkNote;
use conav_drivers::ChairClock;
use conav_protocol::{CycleTiming, DeviceStatus, EventKind, Severity, Twist2};
use conav_robot::hal::Drive;
use conav_robot::Node;
use tracing::{info, warn};

use super::{positive, start_ui, HttpArgs};

#[derive(Args)]
pub struct RobotArgs {
    /// The chair's file: its devices, wheels, limits, map and Zenoh endpoints
    /// (config/conav-chair.toml is the CoNav Chair's, every field documented).
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Also serve the web UI (on --http).
    #[arg(long)]
    ui: bool,
    #[command(flatten)]
    http: HttpArgs,
    /// How long the devices are watched at start before each is reported (s).
    #[arg(long, default_value_t = 2.0, value_name = "SECS")]
    check: f64,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
    /// Drive to this destination autonomously once the chair has settled, print how long
    /// it took, and stop.
    #[arg(long, value_name = "DEST")]
    goal: Option<String>,
    #[command(flatten)]
    ros2: super::Ros2Args,
    /// Keep the riders' learned blends (`cmd/rider`, `blend.learn`) in this JSON file, read
    /// at start and written as they change; without it they last as long as the process.
    #[arg(long, value_name = "FILE.json")]
    riders: Option<PathBuf>,
}

/// The cycle's wall-clock time over the last minute.
struct Timing {
    period_s: f64,
    window: VecDeque<f64>,
    overruns: u64,
    summary: Option<CycleTiming>,
    since_summary: u32,
}

impl Timing {
    fn new(period_s: f64) -> Self {
        Self {
            period_s,
            window: VecDeque::new(),
            overruns: 0,
            summary: None,
            since_summary: 0,
        }
    }

    fn push(&mut self, seconds: f64) {
        if seconds > self.period_s {
            self.overruns += 1;
        }
        self.window.push_back(seconds);
        let keep = (60.0 / self.period_s) as usize;
        while self.window.len() > keep {
            self.window.pop_front();
        }
        self.since_summary += 1;
        if self.summary.is_none() || f64::from(self.since_summary) * self.period_s >= 1.0 {
            self.since_summary = 0;
            let mut v: Vec<f64> = self.window.iter().copied().collect();
            v.sort_by(f64::total_cmp);
            let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] * 1e3;
            self.summary = Some(CycleTiming {
                p50_ms: at(0.5),
                p99_ms: at(0.99),
                max_ms: at(1.0),
                overruns: self.overruns,
            });
        }
    }
}

/// One line per device, as printed at start.
fn device_line(r: &DeviceStatus) -> String {
    let unit = match r.name.as_str() {
        "lidar" => "revolutions/s",
        "imu" => "samples/s",
        _ => "messages/s",
    };
    if r.ok {
        format!(
            "conav robot: {:<5} {}: streaming, {:.1} {unit} ({})",
            r.name, r.source, r.rate_hz, r.detail
        )
    } else {
        format!(
            "conav robot: {:<5} {}: NOT READY: {}",
            r.name, r.source, r.detail
        )
    }
}

pub async fn run(args: RobotArgs) -> Result<()> {
    let check_s = positive("--check", args.check)?;
    let duration_s = args
        .duration
        .map(|d| positive("--duration", d))
        .transpose()?;
    let chair = Chair::load(&args.config)?;
    let mut node = match &chair.map {
        Some(path) => {
            let stored = conav_mapstore::load(path)
                .with_context(|| format!("{}: [map] file", chair.path.display()))?;
            info!(map = %path.display(), source = %stored.source, "driving on a map file");
            let mut node = Node::with_map(
                chair.id.clone(),
                chair.node,
                conav_robot::MapData {
                    grid: stored.grid,
                    destinations: stored.destinations,
                },
                chair.initial_pose.unwrap_or_default(),
            );
            if chair.initial_pose.is_none() {
                if !node.position_unknown() {
                    anyhow::bail!(
                        "{}: [map] has no initial_pose, and this node cannot search its map for the chair (its LiDAR odometry or its whole-map search is off): give initial_pose = [x, y, yaw]",
                        chair.path.display()
                    );
                }
                info!("no [map] initial_pose: the chair searches its whole map for where it is");
            }
            node
        }
        None => {
            info!("no map file: the chair maps as it drives");
            // Its loop closures are solved on a worker thread, not in the cycle.
            let mut cfg = chair.node;
            cfg.localise.keyframes.off_cycle = true;
            Node::mapping(
                chair.id.clone(),
                cfg,
                Vec::new(),
                chair.initial_pose.unwrap_or_default(),
            )
        }
    };
    let mut closures =
        conav_robot::slam::closures::Closures::worker().context("the loop closures' thread")?;
    let clock = ChairClock::start();
    let mut hal = chair.start_devices(clock);
    let gamepad = chair
        .gamepad
        .map(|deadzone| conav_drivers::gamepad::Gamepad::start(deadzone, clock));
    let sources = [&chair.lidar, &chair.imu, &chair.board].map(|s| s.describe());
    let mut monitor = Monitor::new(
        chair.node.health.lidar_timeout_s,
        chair.node.health.imu_timeout_s,
        sources,
    );

    let listen = chair.zenoh.listen.clone();
    let session = open_session(&SessionOptions {
        mode: "peer",
        listen,
        connect: chair.zenoh.connect.clone(),
        scout: false,
        config_file: chair.zenoh.config.clone(),
    })
    .await?;
    let locators = conav_bus::locators(&session).await;
    let ui = if args.ui {
        Some(start_ui(session.clone(), &args.http).await?)
    } else {
        None
    };
    let mut bus = Bus::open(session, chair.id.clone()).await?;
    if let Some(opts) = args.ros2.options(chair.node.drive, false) {
        bus.join_ros2(opts).await?;
    }
    println!(
        "conav robot: chair {} from {}, listening on {}",
        chair.id,
        chair.path.display(),
        locators.join(" ")
    );

    // The devices at start: one line each, found and streaming or what to do.
    let mut changes = Vec::new();
    monitor.report(&hal, clock.now_s(), f64::INFINITY, &mut changes);
    tokio::time::sleep(std::time::Duration::from_secs_f64(check_s)).await;
    for r in monitor.report(&hal, clock.now_s(), 0.0, &mut changes) {
        println!("{}", device_line(&r));
    }
    if let Some(pad) = &gamepad {
        match (&pad.problem, pad.connected()) {
            (Some(p), _) => println!("conav robot: gamepad: NOT READY: {p}"),
            (None, Some(name)) => println!("conav robot: gamepad: {name} connected"),
            (None, None) => {
                println!("conav robot: gamepad: none connected (one can be plugged in at any time)")
            }
        }
    }
    if let Some(ui) = &ui {
        super::print_urls(ui, &args.http)?;
    }

    let period = chair.node.period_s;
    let mut timing = Timing::new(period);
    let mut runner = Runner::new(period, 1.0).with_riders(super::riders(args.riders.as_deref())?);
    let shutdown = super::wait_for_shutdown();
    tokio::pin!(shutdown);
    let start = clock.now_s();
    let mut handover: Vec<f64> = Vec::new();
    let mut early_answers: u64 = 0;
    let mut goal = args.goal.as_deref().map(super::GoalRun::new);
    loop {
        let now = clock.now_s();
        if duration_s.is_some_and(|d| now - start >= d) {
            break;
        }
        let began = std::time::Instant::now();
        let reports = monitor.report(&hal, now, 0.0, &mut changes);
        let notes = hal.take_board_notes();
        let refusals = hal
            .lidar
            .as_mut()
            .map(|l| l.take_refusals())
            .unwrap_or_default();
        if let Some(l) = hal.lidar.as_mut() {
            handover.extend(l.take_handover_s());
        }
        let cycle_timing = timing.summary;
        let pad = gamepad.as_ref().and_then(|p| p.poll(now));
        let asked = goal.as_mut().map(|g| g.commands(now)).unwrap_or_default();
        let out = runner
            .tick(&mut bus, now, |mut commands| {
                commands.extend(pad.map(conav_protocol::Command::Joy));
                commands.extend(asked);
                let mut out =
                    conav_robot::cycle_solving(&mut node, &mut hal, commands, &mut closures);
                out.events
                    .extend(device_events(now, &changes, &notes, &refusals));
                out.status.devices = reports;
                out.status.cycle = cycle_timing;
                out
            })
            .await?;
        for c in changes.drain(..) {
            if c.ok {
                info!("{}", c.text);
            } else {
                warn!("{}", c.text);
            }
        }
        timing.push(began.elapsed().as_secs_f64());
        if goal.as_mut().is_some_and(|g| g.done(&out, now)) {
            break;
        }
        // Until the next cycle, a rider's stick (or an e-stop) is answered as it arrives.
        // The board's link carries about 100 drive commands a second at 57,600 baud, and the
        // cycle sends 50: one answer at most between two cycles (an e-stop always), and none
        // that repeats what the drive was last told.
        let mut told = out.command;
        let mut answered = false;
        let answer = |at: f64, command: &conav_protocol::Command| {
            let Some(twist) = node.answer(at, command) else {
                return;
            };
            let estop = matches!(command, conav_protocol::Command::Estop(_));
            if twist != told && (!answered || estop) {
                hal.send(twist);
                told = twist;
                answered = true;
                early_answers += 1;
            }
        };
        tokio::select! {
            waited = runner.wait(&bus, || clock.now_s(), answer) => waited?,
            _ = &mut shutdown => break,
        }
    }
    // The last word to the drive is a stop, given time to reach the wire.
    hal.send(Twist2::default());
    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    if let Some(g) = &goal {
        println!("{}", g.report("conav robot"));
    }
    handover.sort_by(f64::total_cmp);
    let summary = timing.summary.unwrap_or(CycleTiming {
        p50_ms: 0.0,
        p99_ms: 0.0,
        max_ms: 0.0,
        overruns: 0,
    });
    let q = |v: &[f64], q: f64| {
        v.get(((v.len().max(1) - 1) as f64 * q).round() as usize)
            .map_or(f64::NAN, |x| x * 1e3)
    };
    println!(
        "conav robot: stopped after {:.1} s; cycle p50 {:.2} ms, p99 {:.2} ms, {} overrun(s); \
         {early_answers} command(s) answered between cycles; \
         LiDAR packet to node p50 {:.2} ms, p99 {:.2} ms over {} revolutions",
        clock.now_s() - start,
        summary.p50_ms,
        summary.p99_ms,
        summary.overruns,
        q(&handover, 0.5),
        q(&handover, 0.99),
        handover.len()
    );
    Ok(())
}

/// The devices' changes, the board's notes and the LiDAR's refusals as events.
fn device_events(
    now: f64,
    changes: &[DeviceChange],
    notes: &[LinkNote],
    refusals: &[String],
) -> Vec<conav_protocol::Event> {
    let mut events = Vec::new();
    for c in changes {
        let severity = if c.ok {
            Severity::Info
        } else {
            Severity::Critical
        };
        let text = if c.ok {
            c.text.clone()
        } else {
            format!("{}: the chair stops", c.text)
        };
        events.push(
            EventKind::SensorTimeout
                .at(now, text)
                .with_severity(severity),
        );
    }
    for n in notes {
        match n {
            // The board's loss and return are the monitor's changes too; its own words go
            // to the log.
            LinkNote::Lost(t) => warn!("{t}"),
            LinkNote::Ready(t) => info!("{t}"),
            LinkNote::Problem(t) => events.push(
                EventKind::SensorTimeout
                    .at(now, format!("motor board: {t}"))
                    .with_severity(Severity::Warning),
            ),
            LinkNote::BoardLog(level, t) => info!(level, "motor board says: {t}"),
        }
    }
    for r in refusals {
        events.push(
            EventKind::SensorTimeout
                .at(now, format!("LiDAR packet refused: {r}"))
                .with_severity(Severity::Warning),
        );
    }
    events
}
