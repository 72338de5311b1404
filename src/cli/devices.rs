//! `conav sim --devices DIR`: the simulated chair speaks the real chair's wires instead of
//! handing a node its data in-process. VLP-16 data and position packets go over UDP on
//! loopback at the sensor's timing, Witmotion frames onto a pseudo-terminal, and a
//! simulated motor board speaks rosserial on another (it takes the Twist onto the
//! simulated R-Net input, returns the encoders' counts, and stops the chair by itself when
//! commands stop coming, as a real board must). `DIR/chair.toml` points at them; then
//! `conav robot --config DIR/chair.toml` is the production process driving the simulated
//! building. The simulator keeps its ground truth: `sim/truth` and its own collision events
//! go out under the chair's id, as with `conav sim`.

use std::io::{Read, Write};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use conav_drivers::rosserial::{BoardInput, BoardLink, BoardTopics, Count};
use conav_drivers::velodyne::{encode_position_packet, stamp_us, PacketWriter};
use conav_drivers::witmotion::sample_frames;
use conav_protocol::{encode, key, ChairId, Event, JsonMessage, Odometry, Topic, Twist2};
use conav_robot::hal::{Drive, Encoders, Imu, ImuSample};
use conav_sim::lidar::RawColumn;
use conav_sim::{Scenario, Sim, SimConfig};
use serialport::SerialPort;
use tokio::time::{sleep_until, Duration, Instant};
use tracing::info;
use zenoh::bytes::Encoding;

/// What the simulated devices are asked to do besides working: faults for the tests.
#[derive(Debug, Clone, Copy, Default)]
pub struct Faults {
    /// The LiDAR stops sending from this simulated second.
    pub lidar_stops_at: Option<f64>,
    /// The motor board goes silent (and stops the chair) from this simulated second.
    pub board_stops_at: Option<f64>,
}

/// The simulated board stops the chair when no command came for this long (s).
const BOARD_WATCHDOG_S: f64 = 0.25;
/// The board publishes its counts at this rate (Hz).
const BOARD_COUNTS_HZ: f64 = 50.0;

/// Sends the simulated LiDAR's columns as VLP-16 packets.
struct Packets {
    socket: UdpSocket,
    data: std::net::SocketAddr,
    position: std::net::SocketAddr,
    writer: PacketWriter,
    next_position_s: f64,
    sent: u64,
}

impl Packets {
    fn push(&mut self, column: &RawColumn) {
        if let Some(packet) =
            self.writer
                .push(column.revolution_start_s, column.column, &column.returns)
        {
            // Nobody listening yet is no error: a real sensor sends all the same.
            let _ = self.socket.send_to(&packet, self.data);
            self.sent += 1;
        }
    }

    fn position(&mut self, now: f64) {
        if now >= self.next_position_s {
            let _ = self
                .socket
                .send_to(&encode_position_packet(stamp_us(now)), self.position);
            self.next_position_s = now + 1.0;
        }
    }
}

/// A free UDP port on loopback (the chair binds it a moment later).
fn free_udp_port() -> Result<u16> {
    let s = UdpSocket::bind("127.0.0.1:0").context("cannot bind a UDP port on loopback")?;
    Ok(s.local_addr()?.port())
}

/// A pseudo-terminal whose other end is linked at `link`: the device's end.
fn pty_at(link: &Path) -> Result<serialport::TTYPort> {
    let (mut port, path) = conav_drivers::serial::pty_pair().map_err(anyhow::Error::msg)?;
    let _ = std::fs::remove_file(link);
    std::os::unix::fs::symlink(&path, link)
        .with_context(|| format!("cannot link {} to {path}", link.display()))?;
    // Never wait on a chair that is not reading: a real device sends all the same.
    port.set_timeout(Duration::ZERO)
        .map_err(|e| anyhow::anyhow!("cannot set the pseudo-terminal's timeout: {e}"))?;
    Ok(port)
}

/// The chair's file for the simulated devices.
fn chair_toml(
    chair: &ChairId,
    cfg: &SimConfig,
    ports: (u16, u16),
    dir: &Path,
    map: &Path,
    connect: &[String],
    scenario: &Scenario,
) -> String {
    let start = scenario.start;
    let m = cfg.lidar.mount;
    let quote = |s: &str| format!("{s:?}");
    format!(
        "# Written by `conav sim --devices` for the simulated chair in {name} ({source}):\n\
         # `conav robot --config {file}` drives it through the real wires.\n\
         [chair]\nid = {id}\n\n\
         [lidar]\nsource = \"udp:127.0.0.1\"\ndata_port = {data}\nposition_port = {pos}\n\
         mount = {{ x = {mx}, y = {my}, z = {mz}, roll = {mr}, pitch = {mp}, yaw = {mw} }}\n\n\
         [imu]\nsource = {imu}\n\n\
         [board]\nsource = {board}\n\n\
         [map]\nfile = {map}\ninitial_pose = [{x}, {y}, {th}]\n\n\
         [zenoh]\nlisten = [\"tcp/127.0.0.1:0\"]\nconnect = [{connect}]\n",
        name = scenario.name,
        source = scenario.source,
        file = dir.join("chair.toml").display(),
        id = quote(chair.as_str()),
        data = ports.0,
        pos = ports.1,
        mx = m.x,
        my = m.y,
        mz = m.z,
        mr = m.roll,
        mp = m.pitch,
        mw = m.yaw,
        imu = quote(&format!("serial:{}@115200", dir.join("imu").display())),
        board = quote(&format!("serial:{}@115200", dir.join("board").display())),
        map = quote(&map.display().to_string()),
        x = start.x,
        y = start.y,
        th = start.theta,
        connect = connect
            .iter()
            .map(|c| quote(c))
            .collect::<Vec<_>>()
            .join(", "),
    )
}

/// What the simulated hardware runs: the scenario, the chair, the folder of its devices.
pub struct Setup<'a> {
    pub dir: &'a Path,
    pub scenario: &'a Scenario,
    pub chair: ChairId,
    pub seed: u64,
    /// Stop after this many simulated seconds.
    pub duration_s: Option<f64>,
    pub faults: Faults,
}

/// Runs the simulated chair as hardware until its duration or a shutdown signal.
pub async fn run(
    setup: Setup<'_>,
    session: zenoh::Session,
    locators: &[String],
    ui: Option<&conav_ui::UiServer>,
    http: &super::HttpArgs,
) -> Result<()> {
    let Setup {
        dir,
        scenario,
        chair,
        seed,
        duration_s,
        faults,
    } = setup;
    std::fs::create_dir_all(dir).with_context(|| format!("--devices {}", dir.display()))?;
    let dir: PathBuf = dir
        .canonicalize()
        .with_context(|| format!("--devices {}", dir.display()))?;
    let mut cfg = SimConfig::default();
    // The packets carry what a VLP-16 measures: each laser at its own azimuth and offset.
    cfg.lidar.exact_firing = true;
    // The chair's camera needs its vendor's SDK: the real chair's process has none.
    cfg.camera.enabled = false;
    let mut sim = Sim::new(scenario, cfg, seed);
    sim.stream_lidar();
    let map_path = super::map::surveyed_warning(scenario).path;
    let ports = (free_udp_port()?, free_udp_port()?);
    let mut imu = pty_at(&dir.join("imu"))?;
    let mut board_port = pty_at(&dir.join("board"))?;
    let toml = chair_toml(&chair, &cfg, ports, &dir, &map_path, locators, scenario);
    let toml_path = dir.join("chair.toml");
    std::fs::write(&toml_path, toml).with_context(|| format!("writing {}", toml_path.display()))?;

    let socket = UdpSocket::bind("127.0.0.1:0").context("cannot bind the LiDAR's sending port")?;
    let mut packets = Packets {
        socket,
        data: ([127, 0, 0, 1], ports.0).into(),
        position: ([127, 0, 0, 1], ports.1).into(),
        writer: PacketWriter::new(cfg.lidar.columns, cfg.lidar.column_interval_s()),
        next_position_s: 0.0,
        sent: 0,
    };
    let mut board = BoardLink::new(BoardTopics::default(), Count::I32);
    let truth_key = key(&chair, &Topic::Truth);
    let truth_publisher = session
        .declare_publisher(truth_key.clone())
        .encoding(Encoding::from(Odometry::encoding()))
        .await
        .map_err(|e| {
            anyhow::anyhow!("cannot declare {truth_key}: {}", conav_bus::zenoh_error(&e))
        })?;
    println!(
        "conav sim: chair {chair} in {} ({}) as hardware: devices in {}, the chair's file {}, \
         listening on {}",
        scenario.name,
        scenario.source,
        dir.display(),
        toml_path.display(),
        locators.join(" ")
    );
    if let Some(ui) = ui {
        super::print_urls(ui, http)?;
    }
    info!(dir = %dir.display(), "simulated devices running");

    let step_s = cfg.step_s;
    let start = Instant::now();
    let mut steps: u64 = 0;
    let mut columns = Vec::new();
    let mut samples: Vec<ImuSample> = Vec::new();
    let mut buf = [0u8; 512];
    let mut out = Vec::new();
    let mut last_command_s = f64::NEG_INFINITY;
    let mut stopped_by_board = true;
    let mut next_counts_s = 0.0;
    let mut next_truth_s = 0.0;
    let shutdown = super::wait_for_shutdown();
    tokio::pin!(shutdown);
    loop {
        let now = sim.time_s();
        if duration_s.is_some_and(|d| now >= d - 1e-9) {
            break;
        }
        let board_alive = faults.board_stops_at.is_none_or(|t| now < t);
        // The board: commands in, its watchdog, counts out.
        if board_alive {
            loop {
                match board_port.read(&mut buf) {
                    Ok(n) if n > 0 => {
                        for input in board.feed(&buf[..n], &mut out) {
                            if let BoardInput::Command(t) = input {
                                sim.send(t);
                                last_command_s = now;
                                stopped_by_board = false;
                            }
                        }
                    }
                    _ => break,
                }
            }
        }
        if !stopped_by_board && (now - last_command_s > BOARD_WATCHDOG_S || !board_alive) {
            sim.send(Twist2::default());
            stopped_by_board = true;
        }
        if board_alive && now >= next_counts_s {
            next_counts_s += 1.0 / BOARD_COUNTS_HZ;
            if let Some(r) = sim.read() {
                board.counts(r.left_ticks, r.right_ticks, &mut out);
            }
        }
        if !out.is_empty() {
            let _ = board_port.write_all(&out);
            out.clear();
        }

        sim.step();

        sim.take_lidar_columns(&mut columns);
        if faults.lidar_stops_at.is_none_or(|t| now < t) {
            for c in &columns {
                packets.push(c);
            }
            packets.position(now);
        }
        columns.clear();
        sim.take_samples(&mut samples);
        for s in samples.drain(..) {
            let _ = imu.write_all(&sample_frames(&s));
        }
        let _ = conav_robot::hal::Lidar::take_cloud(&mut sim);
        for event in sim.take_events() {
            publish_event(&session, &chair, &event).await;
        }
        if now >= next_truth_s {
            next_truth_s += 0.02;
            let _ = truth_publisher.put(encode(&sim.truth())).await;
        }
        steps += 1;
        let due = start + Duration::from_secs_f64(steps as f64 * step_s);
        tokio::select! {
            _ = sleep_until(due) => {}
            _ = &mut shutdown => break,
        }
    }
    let truth = sim.truth();
    println!(
        "conav sim: stopped at {:.2} s simulated, chair at ({:.2}, {:.2}), {} collision(s), \
         {} LiDAR packets sent",
        truth.stamp,
        truth.pose.x,
        truth.pose.y,
        sim.collisions(),
        packets.sent
    );
    Ok(())
}

async fn publish_event(session: &zenoh::Session, chair: &ChairId, event: &Event) {
    let k = key(chair, &Topic::Event(event.kind));
    let _ = session
        .put(k, encode(event))
        .encoding(Encoding::from(Event::encoding()))
        .await;
}

/// Refuses what the devices cannot do.
pub fn check(speed: f64, record: bool, mapping: bool, map: bool) -> Result<()> {
    if (speed - 1.0).abs() > 1e-9 {
        bail!("--devices runs at the wall clock's pace (the chair's process does): drop --speed");
    }
    if record || mapping || map {
        bail!(
            "--devices: the chair's process has its map in DIR/chair.toml, and records with \
             `conav record`; drop --record, --mapping and --map"
        );
    }
    Ok(())
}
