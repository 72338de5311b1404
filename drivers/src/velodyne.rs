//! The Velodyne VLP-16 on its own wire format: data packets (UDP 2368), position packets
//! (UDP 8308), the sensor's clock, and revolutions assembled into the node's
//! [`PointCloud`].
//!
//! A data packet is 1206 bytes: 12 blocks of 100 bytes (the flag `0xFFEE`, the azimuth in
//! hundredths of a degree, then 32 returns of a 2 mm distance and a reflectivity byte: two
//! firing sequences of the 16 lasers), the time of the first firing in µs past the top of the
//! hour, the return mode (0x37 strongest, 0x38 last, 0x39 dual) and the product (0x22 for a
//! VLP-16). Everything here is from the VLP-16 user manual (rev. E): the firing timing
//! (2.304 µs per laser, 55.296 µs per sequence), the laser's vertical angles and the
//! vertical offsets of each laser from the sensor's origin.
//!
//! Points are in the sensor's own frame as the ROS velodyne driver gives them (x forward, y
//! left, z up; the azimuth turns clockwise seen from above, 0 = forward), and `ring` numbers
//! the beams as it does (0 = the lowest, −15°; 15 = the highest). Unlike that driver's
//! default calibration (VLP16db.yaml, offsets all zero) the manual's per-laser vertical
//! offsets are applied, so z may differ from it by up to 11.2 mm.

use std::collections::VecDeque;

use conav_protocol::{CloudPoint, Mount, PointCloud};

/// A data packet's UDP payload, in bytes.
pub const DATA_PACKET_BYTES: usize = 1206;
/// A position packet's UDP payload, in bytes.
pub const POSITION_PACKET_BYTES: usize = 512;
/// The sensor's default UDP ports.
pub const DATA_PORT: u16 = 2368;
pub const POSITION_PORT: u16 = 8308;

const BLOCKS: usize = 12;
const BLOCK_BYTES: usize = 100;
const BLOCK_FLAG: [u8; 2] = [0xFF, 0xEE];
pub use conav_protocol::vlp16::ring_of;
use conav_protocol::vlp16::{
    DISTANCE_UNIT_M, FIRING_S, LASERS, SEQUENCE_S, VERTICAL_DEG, VERTICAL_OFFSET_MM,
};

/// The product byte of a VLP-16 (and the Puck LITE, which shares its geometry).
pub const VLP16_PRODUCT: u8 = 0x22;

/// Which returns a packet carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReturnMode {
    Strongest,
    Last,
    Dual,
}

impl ReturnMode {
    fn from_byte(b: u8) -> Option<Self> {
        match b {
            0x37 => Some(Self::Strongest),
            0x38 => Some(Self::Last),
            0x39 => Some(Self::Dual),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Strongest => "strongest",
            Self::Last => "last",
            Self::Dual => "dual",
        }
    }
}

/// Which return a point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Return {
    Strongest,
    Last,
}

impl Return {
    pub fn name(self) -> &'static str {
        match self {
            Self::Strongest => "strongest",
            Self::Last => "last",
        }
    }
}

/// The name of a Velodyne product byte, for messages.
pub fn product_name(byte: u8) -> &'static str {
    match byte {
        0x21 => "HDL-32E",
        0x22 => "VLP-16",
        0x24 => "Puck Hi-Res",
        0x28 => "VLP-32C",
        0x31 => "Velarray",
        0xA1 => "VLS-128",
        _ => "an unknown product",
    }
}

/// Why a packet was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    #[error("a data packet is {DATA_PACKET_BYTES} bytes; this one is {0}")]
    Length(usize),
    #[error("block {block} does not start with the flag 0xFFEE (found {found:#06x})")]
    BlockFlag { block: usize, found: u16 },
    #[error("block {block}'s azimuth {azimuth} is beyond 359.99° (35999)")]
    Azimuth { block: usize, azimuth: u16 },
    #[error("the return-mode byte {0:#04x} is none of 0x37 (strongest), 0x38 (last), 0x39 (dual)")]
    ReturnMode(u8),
    #[error(
        "the product byte {byte:#04x} ({}) is not a VLP-16 (0x22); if this is a VLP-16 whose \
         firmware reports another byte, name the model in the chair's config",
        product_name(*byte)
    )]
    Product { byte: u8 },
    #[error("a position packet is {POSITION_PACKET_BYTES} bytes; this one is {0}")]
    PositionLength(usize),
}

/// One decoded return, in the sensor's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub intensity: u8,
    pub ring: u8,
    /// Time of its firing after the packet's first firing (s).
    pub dt: f64,
    /// Its azimuth (hundredths of a degree, 0..36000), the firing's interpolated one.
    pub azimuth: u16,
    pub return_kind: Return,
}

/// A data packet, checked.
#[derive(Debug, Clone, Copy)]
pub struct DataPacket<'a> {
    bytes: &'a [u8],
    pub mode: ReturnMode,
    pub product: u8,
    /// The first firing's time, µs past the top of the hour (sensor clock).
    pub stamp_us: u32,
}

/// Which product bytes a decoder takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    /// Only packets that say they are a VLP-16.
    Vlp16,
    /// The chair's config says the sensor is a VLP-16, whatever byte its firmware reports.
    Vlp16AnyProduct,
}

impl<'a> DataPacket<'a> {
    /// Checks `bytes` as a VLP-16 data packet.
    pub fn parse(bytes: &'a [u8], model: Model) -> Result<Self, PacketError> {
        if bytes.len() != DATA_PACKET_BYTES {
            return Err(PacketError::Length(bytes.len()));
        }
        for block in 0..BLOCKS {
            let b = &bytes[block * BLOCK_BYTES..];
            if b[..2] != BLOCK_FLAG {
                return Err(PacketError::BlockFlag {
                    block,
                    found: u16::from_be_bytes([b[0], b[1]]),
                });
            }
            let azimuth = u16::from_le_bytes([b[2], b[3]]);
            if azimuth >= 36000 {
                return Err(PacketError::Azimuth { block, azimuth });
            }
        }
        let tail = &bytes[BLOCKS * BLOCK_BYTES..];
        let stamp_us = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
        let mode = ReturnMode::from_byte(tail[4]).ok_or(PacketError::ReturnMode(tail[4]))?;
        let product = tail[5];
        if product != VLP16_PRODUCT && model == Model::Vlp16 {
            return Err(PacketError::Product { byte: product });
        }
        Ok(Self {
            bytes,
            mode,
            product,
            stamp_us,
        })
    }

    fn azimuth(&self, block: usize) -> u16 {
        let b = &self.bytes[block * BLOCK_BYTES..];
        u16::from_le_bytes([b[2], b[3]])
    }

    /// The raw (distance units, reflectivity) of one return.
    fn raw(&self, block: usize, sequence: usize, laser: usize) -> (u16, u8) {
        let i = block * BLOCK_BYTES + 4 + (sequence * LASERS + laser) * 3;
        (
            u16::from_le_bytes([self.bytes[i], self.bytes[i + 1]]),
            self.bytes[i + 2],
        )
    }

    /// The azimuth of each block's first firing, in the packet's order, and the azimuth a
    /// firing turns through per second-sequence (hundredths of a degree, per block).
    /// In dual-return mode a block pair shares one firing.
    fn firings(&self) -> ([u16; BLOCKS], [f64; BLOCKS]) {
        let step = if self.mode == ReturnMode::Dual { 2 } else { 1 };
        let az: [u16; BLOCKS] = std::array::from_fn(|block| self.azimuth(block));
        let mut span = [0f64; BLOCKS];
        // The azimuth turned from one firing to the next; the last firing takes the one
        // before it (the sensor turns evenly over a packet's 1.3 ms).
        let mut last = 0.0;
        let mut block = 0;
        while block < BLOCKS {
            let next = block + step;
            let d = if next < BLOCKS {
                f64::from((u32::from(az[next]) + 36000 - u32::from(az[block])) % 36000)
            } else {
                last
            };
            last = d;
            for s in span.iter_mut().skip(block).take(step) {
                *s = d;
            }
            block = next;
        }
        (az, span)
    }

    /// Appends the packet's returns (distance 0 = no return is skipped). In dual mode a
    /// strongest return equal to the last one (the sensor repeats it) is given once.
    pub fn points(&self, out: &mut Vec<Point>) {
        let (az, span) = self.firings();
        let dual = self.mode == ReturnMode::Dual;
        for block in 0..BLOCKS {
            let firing = if dual { block / 2 } else { block };
            let kind = match self.mode {
                ReturnMode::Strongest => Return::Strongest,
                ReturnMode::Last => Return::Last,
                // Even blocks hold the last return, odd ones the strongest (or the second
                // strongest where the strongest is the last).
                ReturnMode::Dual if block.is_multiple_of(2) => Return::Last,
                ReturnMode::Dual => Return::Strongest,
            };
            for sequence in 0..2 {
                for laser in 0..LASERS {
                    let (raw, reflectivity) = self.raw(block, sequence, laser);
                    if raw == 0 {
                        continue;
                    }
                    if dual
                        && block % 2 == 1
                        && self.raw(block - 1, sequence, laser) == (raw, reflectivity)
                    {
                        continue;
                    }
                    let within = sequence as f64 * SEQUENCE_S + laser as f64 * FIRING_S;
                    let dt = firing as f64 * 2.0 * SEQUENCE_S + within;
                    let azimuth = f64::from(az[block]) + span[block] * within / (2.0 * SEQUENCE_S);
                    let azimuth = (azimuth.round() as u32 % 36000) as u16;
                    out.push(point(raw, reflectivity, laser, azimuth, dt, kind));
                }
            }
        }
    }
}

/// Each laser's (sin, cos) of its vertical angle and its vertical offset (m).
static LASER: std::sync::LazyLock<[(f64, f64, f64); LASERS]> = std::sync::LazyLock::new(|| {
    std::array::from_fn(|l| {
        let (s, c) = VERTICAL_DEG[l].to_radians().sin_cos();
        (s, c, VERTICAL_OFFSET_MM[l] * 1e-3)
    })
});

/// (sin, cos) of every azimuth in hundredths of a degree, as the ROS driver tabulates them
/// (an azimuth is rounded to 0.01° before it is used, so the table is exact).
static AZIMUTH: std::sync::LazyLock<Vec<[f32; 2]>> = std::sync::LazyLock::new(|| {
    (0..36000)
        .map(|a| {
            let (s, c) = (f64::from(a) * 0.01).to_radians().sin_cos();
            [s as f32, c as f32]
        })
        .collect()
});

/// One return in Cartesian coordinates (the manual's model, in the ROS driver's frame).
fn point(raw: u16, reflectivity: u8, laser: usize, azimuth: u16, dt: f64, kind: Return) -> Point {
    let distance = f64::from(raw) * DISTANCE_UNIT_M;
    let (sin_w, cos_w, offset) = LASER[laser];
    let [sin_a, cos_a] = AZIMUTH[usize::from(azimuth) % 36000];
    let xy = (distance * cos_w - offset * sin_w) as f32;
    Point {
        x: xy * cos_a,
        y: -xy * sin_a,
        z: (distance * sin_w + offset * cos_w) as f32,
        intensity: reflectivity,
        ring: ring_of(laser),
        dt,
        azimuth,
        return_kind: kind,
    }
}

/// One firing sequence as the sensor measured it, for writing a packet: its azimuth
/// (0.01°, clockwise from forward) and each laser's return (distance in 2 mm units, 0 = none;
/// reflectivity), by laser index.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sequence {
    pub azimuth: u16,
    pub returns: [(u16, u8); LASERS],
}

/// A distance (m) in the wire's 2 mm units, rounded; beyond the field's range or not a
/// distance, no return.
pub fn distance_units(m: f64) -> u16 {
    let u = (m / DISTANCE_UNIT_M).round();
    if u.is_finite() && (1.0..=65535.0).contains(&u) {
        u as u16
    } else {
        0
    }
}

/// A strongest-return data packet of 24 sequences (two per block, the block's azimuth the
/// first one's) whose first firing is at `stamp_us` past the hour: what a VLP-16 sends.
pub fn encode_data_packet(sequences: &[Sequence; 2 * BLOCKS], stamp_us: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity(DATA_PACKET_BYTES);
    for block in sequences.chunks_exact(2) {
        out.extend_from_slice(&BLOCK_FLAG);
        out.extend_from_slice(&block[0].azimuth.to_le_bytes());
        for seq in block {
            for (d, r) in seq.returns {
                out.extend_from_slice(&d.to_le_bytes());
                out.push(r);
            }
        }
    }
    out.extend_from_slice(&stamp_us.to_le_bytes());
    out.extend_from_slice(&[0x37, VLP16_PRODUCT]);
    out
}

/// A position packet stamped `stamp_us`, with no GPS (PPS absent, no sentence).
pub fn encode_position_packet(stamp_us: u32) -> Vec<u8> {
    let mut out = vec![0u8; POSITION_PACKET_BYTES];
    out[198..202].copy_from_slice(&stamp_us.to_le_bytes());
    out
}

/// The sensor's stamp of a time (s): µs past the top of the hour.
pub fn stamp_us(t: f64) -> u32 {
    ((t * 1e6).floor() as u64 % 3_600_000_000) as u32
}

/// Packs a spinning sensor's columns into data packets as a VLP-16 sends them: a simulated
/// sensor's, a test's. A column is its index in the revolution (azimuth = index × 360° /
/// columns, clockwise from forward) and each laser's (distance m, reflectivity).
#[derive(Debug, Clone)]
pub struct PacketWriter {
    columns_per_rev: usize,
    column_s: f64,
    pending: Vec<Sequence>,
    first_t: f64,
}

impl PacketWriter {
    /// `column_s`: the time from one column to the next.
    pub fn new(columns_per_rev: usize, column_s: f64) -> Self {
        Self {
            columns_per_rev: columns_per_rev.max(1),
            column_s,
            pending: Vec::with_capacity(2 * BLOCKS),
            first_t: 0.0,
        }
    }

    /// Takes the next column of the revolution that began at `revolution_start_s`; a
    /// packet when 24 are in.
    pub fn push(
        &mut self,
        revolution_start_s: f64,
        column: usize,
        returns: &[(f32, u8); LASERS],
    ) -> Option<Vec<u8>> {
        if self.pending.is_empty() {
            self.first_t = revolution_start_s + column as f64 * self.column_s;
        }
        let azimuth = ((column * 36_000 / self.columns_per_rev) % 36_000) as u16;
        self.pending.push(Sequence {
            azimuth,
            returns: returns.map(|(d, r)| (distance_units(f64::from(d)), r)),
        });
        let whole = <[Sequence; 2 * BLOCKS]>::try_from(&self.pending[..]).ok()?;
        self.pending.clear();
        Some(encode_data_packet(&whole, stamp_us(self.first_t)))
    }
}

/// A position packet: the time, the PPS state and the GPS's NMEA sentence, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionPacket {
    pub stamp_us: u32,
    pub pps: Pps,
    pub nmea: Option<String>,
}

/// The PPS input's state, as the position packet reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pps {
    Absent,
    Synchronizing,
    Locked,
    Error,
    Unknown(u8),
}

impl PositionPacket {
    pub fn parse(bytes: &[u8]) -> Result<Self, PacketError> {
        if bytes.len() != POSITION_PACKET_BYTES {
            return Err(PacketError::PositionLength(bytes.len()));
        }
        let stamp_us = u32::from_le_bytes([bytes[198], bytes[199], bytes[200], bytes[201]]);
        let pps = match bytes[202] {
            0 => Pps::Absent,
            1 => Pps::Synchronizing,
            2 => Pps::Locked,
            3 => Pps::Error,
            b => Pps::Unknown(b),
        };
        let field = &bytes[206..334];
        let end = field.iter().position(|&b| b == 0).unwrap_or(field.len());
        let nmea = std::str::from_utf8(&field[..end])
            .ok()
            .map(|s| s.trim_end().to_owned())
            .filter(|s| s.starts_with('$'));
        Ok(Self {
            stamp_us,
            pps,
            nmea,
        })
    }
}

/// The sensor's clock (µs past the top of the hour) unwrapped across the hour and mapped
/// onto the chair's: the offset is the smallest arrival-minus-stamp seen over the last
/// `window_s` of arrivals (the packet that waited least in the network and the kernel), so
/// the de-skew keeps the sensor's own timing, and a time given out never goes backwards.
#[derive(Debug, Clone)]
pub struct SensorClock {
    window_s: f64,
    hours: i64,
    last_us: Option<u32>,
    /// (arrival, arrival − sensor time), increasing in the second: a sliding minimum.
    offsets: VecDeque<(f64, f64)>,
    last_out: f64,
}

impl SensorClock {
    pub fn new(window_s: f64) -> Self {
        Self {
            window_s,
            hours: 0,
            last_us: None,
            offsets: VecDeque::new(),
            last_out: f64::NEG_INFINITY,
        }
    }

    /// The sensor time (s since the first hour) of a stamp, unwrapped: a stamp more than
    /// half an hour before the last is in the next hour.
    pub fn unwrap(&mut self, stamp_us: u32) -> f64 {
        const HALF_HOUR_US: i64 = 1_800_000_000;
        let s = i64::from(stamp_us);
        match self.last_us.map(i64::from) {
            None => self.last_us = Some(stamp_us),
            Some(last) if last - s > HALF_HOUR_US => {
                self.hours += 1;
                self.last_us = Some(stamp_us);
            }
            // A late packet from before the turn of the hour.
            Some(last) if s - last > HALF_HOUR_US => {
                return (self.hours - 1) as f64 * 3600.0 + s as f64 * 1e-6;
            }
            Some(last) if s > last => self.last_us = Some(stamp_us),
            Some(_) => {}
        }
        self.hours as f64 * 3600.0 + s as f64 * 1e-6
    }

    /// The chair-clock time of a packet stamped `stamp_us` that arrived at `arrival`.
    pub fn to_chair(&mut self, stamp_us: u32, arrival: f64) -> f64 {
        let sensor = self.unwrap(stamp_us);
        let offset = arrival - sensor;
        while self.offsets.back().is_some_and(|&(_, o)| o >= offset) {
            self.offsets.pop_back();
        }
        self.offsets.push_back((arrival, offset));
        while self
            .offsets
            .front()
            .is_some_and(|&(t, _)| t < arrival - self.window_s)
            && self.offsets.len() > 1
        {
            self.offsets.pop_front();
        }
        let best = self.offsets.front().map_or(offset, |&(_, o)| o);
        let t = (sensor + best).max(self.last_out);
        self.last_out = t;
        t
    }
}

/// Assembles a stream of packets into revolutions, cut where the azimuth passes
/// `cut_azimuth` (hundredths of a degree).
#[derive(Debug)]
pub struct Assembler {
    cut: u16,
    mount: Mount,
    last_azimuth: Option<u16>,
    /// The chair-clock time of the current revolution's first point, its points (their
    /// times after it) and their return kinds.
    start: Option<f64>,
    points: Vec<CloudPoint>,
    returns: Vec<Return>,
    /// Whether the current revolution began at the cut (false for the stream's first).
    complete: bool,
    scratch: Vec<Point>,
}

/// One revolution: the node's cloud, and whether it is whole (the stream's first and
/// last are partial).
#[derive(Debug, Clone)]
pub struct Revolution {
    pub cloud: PointCloud,
    pub complete: bool,
    /// Each point's return kind, in the cloud's order.
    pub returns: Vec<Return>,
}

impl Assembler {
    pub fn new(cut_azimuth_deg: f64, mount: Mount) -> Self {
        let cut = ((cut_azimuth_deg.rem_euclid(360.0) * 100.0).round() as u32 % 36000) as u16;
        Self {
            cut,
            mount,
            last_azimuth: None,
            start: None,
            points: Vec::new(),
            returns: Vec::new(),
            complete: false,
            scratch: Vec::new(),
        }
    }

    /// Whether going from azimuth `a` to `b` (clockwise, the short way) passes the cut.
    fn crosses(&self, a: u16, b: u16) -> bool {
        let turn = (u32::from(b) + 36000 - u32::from(a)) % 36000;
        let to_cut = (u32::from(self.cut) + 36000 - u32::from(a)) % 36000;
        // Turning backwards (a late or repeated packet) is not a crossing.
        turn < 18000 && to_cut != 0 && to_cut <= turn
    }

    /// Adds a packet whose first firing is at chair time `t0`; every revolution it
    /// completes is appended to `done`.
    pub fn push(&mut self, packet: &DataPacket<'_>, t0: f64, done: &mut Vec<Revolution>) {
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.clear();
        packet.points(&mut scratch);
        for p in &scratch {
            if let Some(last) = self.last_azimuth {
                if self.crosses(last, p.azimuth) && !self.points.is_empty() {
                    done.push(self.finish());
                    self.complete = true;
                }
            }
            self.last_azimuth = Some(p.azimuth);
            let start = *self.start.get_or_insert(t0 + p.dt);
            self.points.push(CloudPoint {
                x: p.x,
                y: p.y,
                z: p.z,
                t: (t0 + p.dt - start) as f32,
                ring: p.ring,
                intensity: p.intensity,
            });
            self.returns.push(p.return_kind);
        }
        self.scratch = scratch;
    }

    /// The revolution in progress, partial, if it has points (at the end of a stream).
    pub fn flush(&mut self) -> Option<Revolution> {
        (!self.points.is_empty()).then(|| {
            let mut r = self.finish();
            r.complete = false;
            r
        })
    }

    fn finish(&mut self) -> Revolution {
        let start = self.start.take().unwrap_or_default();
        let mut points = std::mem::take(&mut self.points);
        // A packet that arrived out of order may hold points before the first one.
        let (first, last) = points
            .iter()
            .fold((0f32, 0f32), |(lo, hi), p| (lo.min(p.t), hi.max(p.t)));
        if first < 0.0 {
            for p in &mut points {
                p.t -= first;
            }
        }
        Revolution {
            cloud: PointCloud {
                stamp: start + f64::from(first),
                scan_duration_s: last - first,
                base_from_lidar: self.mount,
                points,
            },
            complete: self.complete,
            returns: std::mem::take(&mut self.returns),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A packet with every block at `azimuth + 20·block`, every return at `raw`.
    pub(crate) fn packet(azimuth: u16, raw: u16, mode: u8, product: u8, stamp_us: u32) -> Vec<u8> {
        let mut p = Vec::with_capacity(DATA_PACKET_BYTES);
        for block in 0..BLOCKS {
            let firing = if mode == 0x39 { block / 2 } else { block };
            p.extend_from_slice(&BLOCK_FLAG);
            let az = (u32::from(azimuth) + 40 * firing as u32) % 36000;
            p.extend_from_slice(&(az as u16).to_le_bytes());
            for i in 0..32 {
                p.extend_from_slice(&raw.to_le_bytes());
                p.push(i as u8);
            }
        }
        p.extend_from_slice(&stamp_us.to_le_bytes());
        p.push(mode);
        p.push(product);
        p
    }

    #[test]
    fn a_written_packet_reads_back_each_return_at_its_firings_azimuth() {
        let seqs: [Sequence; 24] = std::array::from_fn(|i| Sequence {
            azimuth: (35_600 + 20 * i as u32 % 36_000) as u16 % 36_000,
            returns: std::array::from_fn(|l| (1000 + l as u16, l as u8)),
        });
        let bytes = encode_data_packet(&seqs, 123);
        let p = DataPacket::parse(&bytes, Model::Vlp16).unwrap();
        assert_eq!((p.stamp_us, p.mode), (123, ReturnMode::Strongest));
        let mut pts = Vec::new();
        p.points(&mut pts);
        assert_eq!(pts.len(), 24 * 16);
        for (k, pt) in pts.iter().enumerate() {
            let (i, l) = (k / 16, k % 16);
            let az = 35_600.0 + 20.0 * i as f64 + 20.0 * l as f64 * FIRING_S / SEQUENCE_S;
            let off = (f64::from(pt.azimuth) - az).rem_euclid(36_000.0);
            assert!(
                off.min(36_000.0 - off) <= 0.5 + 1e-6,
                "{i} {l}: {} for {az}",
                pt.azimuth
            );
            assert_eq!(pt.ring, ring_of(l));
        }
        assert_eq!(distance_units(2.0), 1000);
        assert_eq!(distance_units(200.0), 0, "beyond the field: no return");
        let pos = PositionPacket::parse(&encode_position_packet(9)).unwrap();
        assert_eq!((pos.stamp_us, pos.pps, pos.nmea), (9, Pps::Absent, None));
    }

    #[test]
    fn a_return_lands_where_the_manual_puts_it() {
        // Laser 0 (−15°) at 10 m, straight ahead.
        let p = point(5000, 7, 0, 0, 0.0, Return::Strongest);
        let w = (-15f64).to_radians();
        assert!((f64::from(p.x) - (10.0 * w.cos() - 0.0112 * w.sin())).abs() < 1e-4);
        assert!(p.y.abs() < 1e-6);
        assert!((f64::from(p.z) - (10.0 * w.sin() + 0.0112 * w.cos())).abs() < 1e-4);
        assert_eq!(p.ring, 0);
        // 90° clockwise is the sensor's right: −y.
        let p = point(5000, 7, 1, 9000, 0.0, Return::Strongest);
        assert!(p.y < -9.9 && p.x.abs() < 1e-4, "{p:?}");
        assert_eq!(p.ring, 8);
        assert_eq!(ring_of(15), 15);
    }

    #[test]
    fn timing_and_interpolated_azimuth_follow_the_firing_sequence() {
        let bytes = packet(1000, 500, 0x37, 0x22, 42);
        let packet = DataPacket::parse(&bytes, Model::Vlp16).unwrap();
        let mut pts = Vec::new();
        packet.points(&mut pts);
        assert_eq!(pts.len(), 12 * 32);
        // Block 1, sequence 1, laser 15: 110.592 + 55.296 + 15 × 2.304 µs.
        let p = pts[32 + 16 + 15];
        assert!((p.dt - (110.592e-6 + 55.296e-6 + 15.0 * 2.304e-6)).abs() < 1e-12);
        // Its azimuth: 1040 + 40 × (55.296 + 34.56) / 110.592.
        assert_eq!(
            p.azimuth,
            (1040.0f64 + 40.0 * (55.296 + 34.56) / 110.592).round() as u16
        );
    }

    #[test]
    fn dual_returns_pair_their_blocks_and_give_a_repeated_return_once() {
        let mut bytes = packet(0, 500, 0x39, 0x22, 0);
        // Block 1 (strongest) differs from block 0 (last) for one return only.
        bytes[100 + 4] = 0x10;
        let packet = DataPacket::parse(&bytes, Model::Vlp16).unwrap();
        let mut pts = Vec::new();
        packet.points(&mut pts);
        assert_eq!(pts.len(), 6 * 32 + 1);
        assert_eq!(
            pts.iter()
                .filter(|p| p.return_kind == Return::Strongest)
                .count(),
            1
        );
        // The pair shares one firing's time.
        let strongest = pts
            .iter()
            .find(|p| p.return_kind == Return::Strongest)
            .unwrap();
        assert_eq!(strongest.dt, 0.0);
        // Last return mode: every point is a last return.
        let bytes = self::packet(0, 500, 0x38, 0x22, 0);
        let mut pts = Vec::new();
        DataPacket::parse(&bytes, Model::Vlp16)
            .unwrap()
            .points(&mut pts);
        assert!(pts.iter().all(|p| p.return_kind == Return::Last));
    }

    #[test]
    fn wrong_packets_are_refused_by_name() {
        let good = packet(0, 500, 0x37, 0x22, 0);
        assert_eq!(
            DataPacket::parse(&good[..1205], Model::Vlp16).unwrap_err(),
            PacketError::Length(1205)
        );
        let mut bad = good.clone();
        bad[300] = 0;
        assert!(matches!(
            DataPacket::parse(&bad, Model::Vlp16),
            Err(PacketError::BlockFlag { block: 3, .. })
        ));
        let mut bad = good.clone();
        bad[1204] = 0x40;
        assert_eq!(
            DataPacket::parse(&bad, Model::Vlp16).unwrap_err(),
            PacketError::ReturnMode(0x40)
        );
        let other = packet(0, 500, 0x37, 0x28, 0);
        let e = DataPacket::parse(&other, Model::Vlp16).unwrap_err();
        assert!(
            e.to_string().contains("VLP-32C") && e.to_string().contains("config"),
            "{e}"
        );
        assert!(DataPacket::parse(&other, Model::Vlp16AnyProduct).is_ok());
        let mut bad = good;
        bad[2..4].copy_from_slice(&36000u16.to_le_bytes());
        assert!(matches!(
            DataPacket::parse(&bad, Model::Vlp16),
            Err(PacketError::Azimuth { .. })
        ));
    }

    #[test]
    fn the_sensor_clock_unwraps_the_hour_and_never_goes_back() {
        let mut clock = SensorClock::new(10.0);
        let hour = 3_600_000_000u32;
        let a = clock.to_chair(hour - 1000, 100.0);
        let b = clock.to_chair(500, 100.0015);
        assert!((b - a - 1500e-6).abs() < 1e-6, "{a} {b}");
        // A packet delayed 50 ms changes nothing; the times stay the sensor's own.
        let c = clock.to_chair(1500, 100.0525);
        assert!((c - b - 1000e-6).abs() < 1e-6, "{b} {c}");
        // A late packet from before the hour never moves time backwards.
        let d = clock.to_chair(hour - 2000, 100.06);
        assert!(d >= c);
    }

    #[test]
    fn revolutions_are_cut_at_the_cut_azimuth_with_nothing_lost() {
        let mut asm = Assembler::new(0.0, Mount::default());
        let mut done = Vec::new();
        let mut total = 0;
        let mut az = 35000u32;
        for i in 0..100u32 {
            let bytes = packet(az as u16, 500, 0x37, 0x22, i * 1327);
            let packet = DataPacket::parse(&bytes, Model::Vlp16).unwrap();
            asm.push(&packet, f64::from(i) * 1.327e-3, &mut done);
            total += 384;
            az = (az + 480) % 36000;
        }
        let last = asm.flush().unwrap();
        assert!(!done[0].complete && done[1].complete && !last.complete);
        let kept: usize =
            done.iter().map(|r| r.cloud.points.len()).sum::<usize>() + last.cloud.points.len();
        assert_eq!(kept, total);
        // A whole revolution: 36000 / 480 packets' worth.
        assert_eq!(done[1].cloud.points.len(), 75 * 384);
    }
}
