//! CoNav's drivers: the robot's HAL ([`conav_robot::hal`]) for real devices, on their own
//! wire formats (docs/drivers.md). An edge crate, like the Zenoh edge: the robot's core
//! stays pure, and every byte a device sends is checked here, never trusted, never a panic.
//!
//! - [`velodyne`]: the VLP-16's data and position packets, its clock, revolutions.
//! - [`pcap`]: UDP datagrams from a capture file (libpcap or pcapng).
//! - [`udp`]: the sensor's UDP ports, live.
//! - [`witmotion`]: the Witmotion IMU's serial frames, and its configuration writes.
//! - [`rosserial`]: the motor board's rosserial link, from the chair's end and the board's.
//! - [`serial`]: serial ports, and a thread per serial device that reopens a lost port.
//! - [`devices`]: each device on its thread, and [`devices::ChairHal`], the HAL they make.
//! - [`gamepad`]: a gamepad on the chair as a joystick source.
//! - [`config`]: the chair's file (`chair.toml`).
//! - [`Vlp16`]: the LiDAR driver: datagrams in (from a socket or a capture), the node's
//!   clouds out, with what was refused or lost counted.

pub mod config;
pub mod devices;
pub mod gamepad;
pub mod pcap;
pub mod rosserial;
pub mod serial;
pub mod udp;
pub mod velodyne;
pub mod witmotion;

/// The chair's clock: seconds since the process started, the same for every device's
/// thread (their arrival stamps) and for the main loop.
#[derive(Debug, Clone, Copy)]
pub struct ChairClock {
    start: std::time::Instant,
}

impl ChairClock {
    pub fn start() -> Self {
        Self {
            start: std::time::Instant::now(),
        }
    }

    pub fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}

use std::collections::VecDeque;

use conav_protocol::{Mount, PointCloud};
use velodyne::{
    Assembler, DataPacket, Model, PacketError, PositionPacket, Revolution, SensorClock,
};

/// How the LiDAR is set up on the chair.
#[derive(Debug, Clone, Copy)]
pub struct LidarSetup {
    pub model: Model,
    /// Where a revolution begins and ends (degrees clockwise from forward).
    pub cut_azimuth_deg: f64,
    /// The LiDAR's pose on the chair.
    pub mount: Mount,
    pub data_port: u16,
    pub position_port: u16,
}

impl Default for LidarSetup {
    fn default() -> Self {
        Self {
            model: Model::Vlp16,
            cut_azimuth_deg: 0.0,
            mount: Mount::default(),
            data_port: velodyne::DATA_PORT,
            position_port: velodyne::POSITION_PORT,
        }
    }
}

/// What the driver has seen.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Vlp16Stats {
    pub data_packets: u64,
    pub position_packets: u64,
    /// Packets refused (wrong length, flag, mode or product), each counted once.
    pub refused: u64,
    /// Data packets missing from the sequence, from the gaps in the sensor's own stamps.
    pub lost: u64,
    /// Datagrams on other ports.
    pub other: u64,
    pub revolutions: u64,
    /// The latest data packet's return mode and product byte.
    pub mode: Option<velodyne::ReturnMode>,
    pub product: Option<u8>,
    /// The latest position packet.
    pub position: Option<PositionPacket>,
}

/// The VLP-16 driver: datagrams in, the node's clouds out.
pub struct Vlp16 {
    setup: LidarSetup,
    clock: SensorClock,
    assembler: Assembler,
    /// The last data packet's sensor time, and the time its packet spans.
    last_stamp: Option<(f64, f64)>,
    pub stats: Vlp16Stats,
    /// The first refusal, which the caller reports once.
    first_refusal: Option<PacketError>,
    ready: VecDeque<Revolution>,
    scratch: Vec<Revolution>,
}

/// The time a data packet covers: 12 firings of 110.592 µs, or 6 in dual-return mode.
fn packet_span_s(mode: velodyne::ReturnMode) -> f64 {
    let firings = if mode == velodyne::ReturnMode::Dual {
        6.0
    } else {
        12.0
    };
    firings * 110.592e-6
}

impl Vlp16 {
    pub fn new(setup: LidarSetup) -> Self {
        Self {
            setup,
            clock: SensorClock::new(10.0),
            assembler: Assembler::new(setup.cut_azimuth_deg, setup.mount),
            last_stamp: None,
            stats: Vlp16Stats::default(),
            first_refusal: None,
            ready: VecDeque::new(),
            scratch: Vec::new(),
        }
    }

    /// Takes one UDP payload that arrived at `arrival` (the chair's clock) on `port`.
    /// A refused packet is counted, and its error returned (the caller reports the first).
    pub fn datagram(&mut self, port: u16, payload: &[u8], arrival: f64) -> Result<(), PacketError> {
        if port == self.setup.position_port {
            let refused = PositionPacket::parse(payload).map(|p| {
                self.stats.position_packets += 1;
                self.stats.position = Some(p);
            });
            return refused.inspect_err(|e| self.refuse(e));
        }
        if port != self.setup.data_port {
            self.stats.other += 1;
            return Ok(());
        }
        let packet = match DataPacket::parse(payload, self.setup.model) {
            Ok(p) => p,
            Err(e) => {
                self.refuse(&e);
                return Err(e);
            }
        };
        self.stats.data_packets += 1;
        self.stats.mode = Some(packet.mode);
        self.stats.product = Some(packet.product);
        let sensor = self.clock.unwrap(packet.stamp_us);
        let span = packet_span_s(packet.mode);
        if let Some((last, last_span)) = self.last_stamp {
            let gap = sensor - last;
            if gap > 1.5 * last_span {
                self.stats.lost += ((gap / last_span).round() as u64).saturating_sub(1);
            }
        }
        self.last_stamp = Some((sensor, span));
        let t0 = self.clock.to_chair(packet.stamp_us, arrival);
        let mut done = std::mem::take(&mut self.scratch);
        self.assembler.push(&packet, t0, &mut done);
        self.stats.revolutions += done.len() as u64;
        self.ready.extend(done.drain(..));
        self.scratch = done;
        Ok(())
    }

    fn refuse(&mut self, e: &PacketError) {
        self.stats.refused += 1;
        if self.first_refusal.is_none() {
            self.first_refusal = Some(e.clone());
        }
    }

    /// The first refusal, once: to be reported (as an event, a log line), not repeated.
    pub fn take_first_refusal(&mut self) -> Option<PacketError> {
        self.first_refusal.take()
    }

    /// The next revolution assembled, whole or partial (the stream's first and, after
    /// [`Vlp16::finish`], its last).
    pub fn take_revolution(&mut self) -> Option<Revolution> {
        self.ready.pop_front()
    }

    /// The end of the stream: the revolution in progress, partial, is handed over too.
    pub fn finish(&mut self) {
        if let Some(r) = self.assembler.flush() {
            self.ready.push_back(r);
        }
    }
}

impl conav_robot::hal::Lidar for Vlp16 {
    /// Whole revolutions only: a partial one would look like a wall that ends.
    fn take_cloud(&mut self) -> Option<PointCloud> {
        while let Some(r) = self.ready.pop_front() {
            if r.complete {
                return Some(r.cloud);
            }
        }
        None
    }
}
