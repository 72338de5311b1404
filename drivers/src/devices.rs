//! The chair's devices, each on its own thread, behind the robot's HAL: the VLP-16 (a UDP
//! socket or a capture file), the Witmotion IMU and the motor board (serial ports). The main
//! loop takes what they delivered once per cycle and never waits on a device.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use conav_protocol::{DepthImage, DeviceStatus, PointCloud, Twist2};
use conav_robot::hal::{Camera, Clock, Drive, EncoderReading, Encoders, Imu, ImuSample, Lidar};

use crate::rosserial::{BoardTopics, HostLink, LinkNote};
use crate::serial::{PortState, Protocol, SerialDevice};
use crate::witmotion::{ImuMount, WitParser, WitStats};
use crate::{ChairClock, LidarSetup, Vlp16, Vlp16Stats};

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Where the LiDAR's packets come from.
#[derive(Debug, Clone, PartialEq)]
pub enum LidarSource {
    /// The sensor's ports on this address (the data port's and the position port's
    /// numbers are the setup's).
    Udp(std::net::IpAddr),
    /// A capture file, at its recorded pace or as fast as it reads.
    Pcap { path: PathBuf, recorded_pace: bool },
}

/// What the LiDAR's thread shares with the main loop.
#[derive(Default)]
struct LidarShared {
    /// Whole revolutions, each with its last packet's arrival (chair clock).
    clouds: VecDeque<(PointCloud, f64)>,
    stats: Vlp16Stats,
    /// Arrival of the latest data packet and of the latest revolution (chair clock).
    last_packet: Option<f64>,
    /// A revolution's last packet read → the revolution handed to the node (s).
    handover_s: VecDeque<f64>,
    /// The source's problem, if it has one (cannot bind, the file is bad), or its end.
    problem: Option<String>,
    /// The refusals to report: the first of each kind.
    refusals: Vec<String>,
    /// The kinds of refusal reported so far.
    refused_kinds: Vec<std::mem::Discriminant<crate::velodyne::PacketError>>,
}

/// The VLP-16 on its thread.
pub struct LidarDevice {
    pub source: LidarSource,
    clock: ChairClock,
    shared: Arc<Mutex<LidarShared>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl LidarDevice {
    /// Starts reading `source`. A source that cannot be opened is reported by
    /// [`LidarDevice::problem`], not here: the chair starts and stays stopped.
    pub fn start(source: LidarSource, setup: LidarSetup, clock: ChairClock) -> Self {
        let shared = Arc::new(Mutex::new(LidarShared::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (shared, stop, source) = (shared.clone(), stop.clone(), source.clone());
            std::thread::Builder::new()
                .name("vlp16".into())
                .spawn(move || {
                    let why = match &source {
                        LidarSource::Udp(ip) => run_udp(*ip, setup, &shared, &stop, clock),
                        LidarSource::Pcap {
                            path,
                            recorded_pace,
                        } => run_pcap(path, *recorded_pace, setup, &shared, &stop, clock),
                    };
                    if let Some(why) = why {
                        lock(&shared).problem = Some(why);
                    }
                })
                .ok()
        };
        Self {
            source,
            clock,
            shared,
            stop,
            thread,
        }
    }

    pub fn stats(&self) -> Vlp16Stats {
        lock(&self.shared).stats.clone()
    }

    /// The latest data packet's arrival (chair clock).
    pub fn last_packet(&self) -> Option<f64> {
        lock(&self.shared).last_packet
    }

    /// Why the source gives nothing, if it knows.
    pub fn problem(&self) -> Option<String> {
        lock(&self.shared).problem.clone()
    }

    /// The packets refused since the last call, each kind once, in words.
    pub fn take_refusals(&mut self) -> Vec<String> {
        std::mem::take(&mut lock(&self.shared).refusals)
    }

    /// Packet arrival → revolution handed to the node, for each revolution since the last
    /// call (s).
    pub fn take_handover_s(&mut self) -> Vec<f64> {
        lock(&self.shared).handover_s.drain(..).collect()
    }
}

impl Drop for LidarDevice {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Lidar for LidarDevice {
    fn take_cloud(&mut self) -> Option<PointCloud> {
        let mut g = lock(&self.shared);
        // Only the newest: a node that fell behind catches up rather than lagging further.
        let (cloud, arrival) = g.clouds.pop_back()?;
        g.clouds.clear();
        let latency = self.clock.now_s() - arrival;
        g.handover_s.push_back(latency);
        if g.handover_s.len() > 1000 {
            g.handover_s.pop_front();
        }
        Some(cloud)
    }
}

/// Hands the driver's whole revolutions to the main loop; keeps the counts.
fn deliver(driver: &mut Vlp16, shared: &Mutex<LidarShared>, arrival: f64) {
    let mut g = lock(shared);
    g.last_packet = Some(arrival);
    while let Some(cloud) = conav_robot::hal::Lidar::take_cloud(driver) {
        g.clouds.push_back((cloud, arrival));
        if g.clouds.len() > 4 {
            g.clouds.pop_front();
        }
    }
    if let Some(e) = driver.take_first_refusal() {
        let kind = std::mem::discriminant(&e);
        if !g.refused_kinds.contains(&kind) {
            g.refused_kinds.push(kind);
            g.refusals.push(e.to_string());
        }
    }
    g.stats = driver.stats.clone();
}

fn run_udp(
    ip: std::net::IpAddr,
    setup: LidarSetup,
    shared: &Mutex<LidarShared>,
    stop: &AtomicBool,
    clock: ChairClock,
) -> Option<String> {
    let mut source =
        match crate::udp::UdpSource::bind(ip, setup.data_port, Some(setup.position_port)) {
            Ok(s) => s,
            Err(e) => return Some(e.to_string()),
        };
    let mut driver = Vlp16::new(setup);
    while !stop.load(Ordering::Relaxed) {
        match source.poll(&mut driver, || clock.now_s()) {
            Ok(0) => std::thread::sleep(Duration::from_micros(500)),
            Ok(_) => deliver(&mut driver, shared, clock.now_s()),
            Err(e) => {
                lock(shared).problem = Some(e.to_string());
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
    None
}

fn run_pcap(
    path: &std::path::Path,
    recorded_pace: bool,
    setup: LidarSetup,
    shared: &Mutex<LidarShared>,
    stop: &AtomicBool,
    clock: ChairClock,
) -> Option<String> {
    let mut reader = match crate::pcap::Reader::open(path) {
        Ok(r) => r,
        Err(e) => return Some(e.to_string()),
    };
    let mut driver = Vlp16::new(setup);
    let start = clock.now_s();
    let mut first: Option<f64> = None;
    while !stop.load(Ordering::Relaxed) {
        let d = match reader.next_datagram() {
            Ok(Some(d)) => d,
            Ok(None) => {
                driver.finish();
                deliver(&mut driver, shared, clock.now_s());
                return Some(format!("{}: the capture ended", path.display()));
            }
            Err(e) => return Some(e.to_string()),
        };
        if recorded_pace {
            let t0 = *first.get_or_insert(d.time);
            let due = start + (d.time - t0);
            let wait = due - clock.now_s();
            if wait > 0.0 {
                std::thread::sleep(Duration::from_secs_f64(wait));
            }
        }
        let now = clock.now_s();
        let _ = driver.datagram(d.dst_port, &d.payload, now);
        deliver(&mut driver, shared, now);
    }
    None
}

/// The Witmotion IMU's protocol on its serial thread.
pub struct ImuProtocol {
    parser: WitParser,
    samples: Vec<ImuSample>,
    /// The configuration writes the chair's config asks for, made once per opening.
    writes: Vec<[u8; 5]>,
    pub last_sample: Option<f64>,
}

impl ImuProtocol {
    pub fn new(mount: ImuMount, writes: Vec<[u8; 5]>) -> Self {
        Self {
            parser: WitParser::new(mount),
            samples: Vec::new(),
            writes,
            last_sample: None,
        }
    }

    pub fn stats(&self) -> &WitStats {
        &self.parser.stats
    }
}

impl Protocol for ImuProtocol {
    fn received(&mut self, bytes: &[u8], now: f64) {
        let before = self.samples.len();
        self.parser.feed(bytes, now, &mut self.samples);
        if self.samples.len() > before {
            self.last_sample = Some(now);
        }
        // A main loop that stalls does not make the queue grow without bound.
        if self.samples.len() > 2000 {
            self.samples.drain(..1000);
        }
    }

    fn tick(&mut self, _now: f64, _out: &mut Vec<u8>) {}

    /// The port's state says why; the samples simply stop.
    fn port_lost(&mut self, _why: &str) {}

    fn port_opened(&mut self, out: &mut Vec<u8>) {
        for w in &self.writes {
            out.extend_from_slice(w);
        }
    }
}

/// The motor board's protocol (rosserial) on its serial thread.
pub struct BoardProtocol {
    pub link: HostLink,
    notes: Vec<LinkNote>,
}

impl BoardProtocol {
    pub fn new(topics: BoardTopics, timeout_s: f64) -> Self {
        Self {
            link: HostLink::new(topics, timeout_s),
            notes: Vec::new(),
        }
    }
}

impl Protocol for BoardProtocol {
    fn received(&mut self, bytes: &[u8], now: f64) {
        self.link.feed(bytes, now);
    }

    fn tick(&mut self, now: f64, out: &mut Vec<u8>) {
        self.link.tick(now);
        out.extend(self.link.take_outbox());
        self.notes.extend(self.link.take_notes());
    }

    fn port_lost(&mut self, why: &str) {
        self.link.port_lost(why);
        self.notes.extend(self.link.take_notes());
    }
}

/// The chair's hardware: each device present or `None`, and the chair's clock. The camera
/// is none (the ZED needs its vendor's SDK): the node drives on the LiDAR-only limits.
pub struct ChairHal {
    pub clock: ChairClock,
    pub lidar: Option<LidarDevice>,
    pub imu: Option<SerialDevice<ImuProtocol>>,
    pub board: Option<SerialDevice<BoardProtocol>>,
}

impl ChairHal {
    /// What the motor board's link had to say since the last call.
    pub fn take_board_notes(&mut self) -> Vec<LinkNote> {
        self.board
            .as_ref()
            .map(|b| std::mem::take(&mut b.lock().0.notes))
            .unwrap_or_default()
    }

    /// The board's port state and whether its link is up.
    pub fn board_state(&self) -> Option<(PortState, bool)> {
        self.board.as_ref().map(|b| {
            let g = b.lock();
            (g.1.clone(), g.0.link.ready())
        })
    }
}

impl Clock for ChairHal {
    fn now_s(&self) -> f64 {
        self.clock.now_s()
    }
}

impl Lidar for ChairHal {
    fn take_cloud(&mut self) -> Option<PointCloud> {
        self.lidar.as_mut().and_then(Lidar::take_cloud)
    }
}

impl Camera for ChairHal {
    fn take_depth(&mut self) -> Option<DepthImage> {
        None
    }
}

impl Imu for ChairHal {
    fn take_samples(&mut self, out: &mut Vec<ImuSample>) {
        if let Some(imu) = &self.imu {
            out.append(&mut imu.lock().0.samples);
        }
    }
}

impl Encoders for ChairHal {
    fn read(&mut self) -> Option<EncoderReading> {
        self.board.as_ref().and_then(|b| b.lock().0.link.reading())
    }
}

impl Drive for ChairHal {
    fn send(&mut self, command: Twist2) {
        if let Some(b) = &self.board {
            b.write_now(|p| {
                p.link.command(command);
                p.link.take_outbox()
            });
        }
    }
}

/// A change the people watching must hear of: a device lost or back.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceChange {
    pub name: &'static str,
    pub ok: bool,
    pub text: String,
}

/// Watches the devices: each one's rate and state, and its losses and returns, once each.
pub struct Monitor {
    lidar_timeout_s: f64,
    imu_timeout_s: f64,
    sources: [String; 3],
    last: Option<(f64, [u64; 3])>,
    rates: [f64; 3],
    ok: [Option<bool>; 3],
}

const NAMES: [&str; 3] = ["lidar", "imu", "board"];

impl Monitor {
    /// `sources` as the chair's file writes them (lidar, imu, board).
    pub fn new(lidar_timeout_s: f64, imu_timeout_s: f64, sources: [String; 3]) -> Self {
        Self {
            lidar_timeout_s,
            imu_timeout_s,
            sources,
            last: None,
            rates: [0.0; 3],
            ok: [None; 3],
        }
    }

    /// Each fitted device's state at `now` (its rate: revolutions, samples or count
    /// messages a second over the last half second or more); the changes since the last call into `changes`
    /// (a device's first state is a change only when it is not ok after `grace_s`).
    pub fn report(
        &mut self,
        hal: &ChairHal,
        now: f64,
        grace_s: f64,
        changes: &mut Vec<DeviceChange>,
    ) -> Vec<DeviceStatus> {
        let mut reports = Vec::new();
        let mut counts = [0u64; 3];
        let fresh = |t: Option<f64>, timeout: f64| t.is_some_and(|t| now - t <= timeout);
        if let Some(l) = &hal.lidar {
            let s = l.stats();
            counts[0] = s.revolutions;
            let ok = fresh(l.last_packet(), self.lidar_timeout_s);
            let detail = match (l.problem(), l.last_packet()) {
                (Some(p), _) if !ok => p,
                (_, None) => format!(
                    "nothing received on {}: is the sensor powered, and is this computer its \
                     host (the sensor's web page, Host IP)?",
                    self.sources[0]
                ),
                (_, Some(t)) if !ok => format!("no packets for {:.1} s", now - t),
                _ => format!(
                    "{} data packets, {} lost, {} refused",
                    s.data_packets, s.lost, s.refused
                ),
            };
            reports.push((0, ok, detail));
        }
        if let Some(imu) = &hal.imu {
            let g = imu.lock();
            let st = g.0.stats();
            counts[1] = st.samples;
            let ok = g.1.open && fresh(g.0.last_sample, self.imu_timeout_s);
            let detail = if let (false, Some(p)) = (g.1.open, &g.1.problem) {
                p.clone()
            } else if !ok {
                format!(
                    "{} is open but no IMU frames arrive: check the baud rate (the WT901 \
                     default is 9600; its configuration software shows it)",
                    imu.path
                )
            } else {
                format!(
                    "{} frames, {} bad checksums, {} bytes skipped",
                    st.frames, st.bad_checksums, st.skipped_bytes
                )
            };
            reports.push((1, ok, detail));
        }
        if let Some(b) = &hal.board {
            let g = b.lock();
            counts[2] = g.0.link.stats().frames;
            let ok = g.1.open && g.0.link.ready();
            let detail = if let (false, Some(p)) = (g.1.open, &g.1.problem) {
                p.clone()
            } else if !ok {
                format!(
                    "{} is open but the board has not announced its topics: is it flashed with \
                     the rosserial sketch, at this baud rate?",
                    b.path
                )
            } else {
                let st = g.0.link.stats();
                format!(
                    "{} messages, {} bad checksums, {} bytes skipped",
                    st.frames,
                    st.bad_checksums + st.bad_length_checksums,
                    st.skipped_bytes
                )
            };
            reports.push((2, ok, detail));
        }
        if let Some((t, before)) = self.last {
            let dt = now - t;
            if dt >= 0.5 {
                for i in 0..3 {
                    self.rates[i] = counts[i].saturating_sub(before[i]) as f64 / dt;
                }
                self.last = Some((now, counts));
            }
        } else {
            self.last = Some((now, counts));
        }
        reports
            .into_iter()
            .map(|(i, ok, detail)| {
                let was = self.ok[i];
                let settled = was.is_some() || ok || now >= grace_s;
                if settled && was != Some(ok) && (was.is_some() || !ok) {
                    let text = if ok {
                        format!("{} ({}) delivering again", NAMES[i], self.sources[i])
                    } else {
                        format!("{} ({}) lost: {detail}", NAMES[i], self.sources[i])
                    };
                    changes.push(DeviceChange {
                        name: NAMES[i],
                        ok,
                        text,
                    });
                }
                if settled {
                    self.ok[i] = Some(ok);
                }
                DeviceStatus {
                    name: NAMES[i].to_owned(),
                    source: self.sources[i].clone(),
                    ok,
                    rate_hz: self.rates[i],
                    detail,
                }
            })
            .collect()
    }
}
