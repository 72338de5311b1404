//! rosserial's serial protocol, as a board flashed for ROS (rosserial_arduino's `ros_lib`)
//! speaks it, from both ends: [`HostLink`] is the chair's computer (what rosserial_python's
//! `serial_node` does), [`BoardLink`] the board (for the simulated board and the tests).
//!
//! A frame is `0xFF`, the protocol version `0xFE` (ROS Hydro and later), the message's length
//! (u16 little-endian), the length's checksum (255 − (low + high) mod 256), the topic id (u16
//! little-endian), the message in ROS 1 serialization, and the checksum of the topic id and the
//! message (255 − (sum of their bytes) mod 256). Topic 0 is negotiation: the host sends an
//! empty message on it to ask for the board's topics, and the board answers with one
//! `rosserial_msgs/TopicInfo` per publisher (on topic 0) and per subscriber (on topic 1);
//! topic 10 is time (the board asks, the host answers with `std_msgs/Time`); topic 7 is the
//! board's log. Every other id is one of the topics the board announced.
//!
//! The CoNav motor board subscribes to `geometry_msgs/Twist` (default `/cmd_vel`) and drives
//! its digital potentiometers onto the R-Net input; it publishes each wheel's cumulative
//! encoder count as `std_msgs/Int32` (or `Int16`, which wraps sooner) on `/lwheel` and
//! `/rwheel`, the topics of ROS's `differential_drive` package. All three names are the
//! chair's config's.

use conav_protocol::Twist2;
use conav_robot::hal::EncoderReading;

pub const SYNC: u8 = 0xFF;
/// The protocol version byte of ROS Hydro and later.
pub const VERSION: u8 = 0xFE;
/// The protocol version byte of ROS Groovy's rosserial, which this link does not speak.
pub const VERSION_GROOVY: u8 = 0xFF;
/// The largest message accepted (ros_lib's buffers are 512 bytes by default).
pub const MAX_MESSAGE: usize = 4096;

/// rosserial's reserved topic ids.
pub mod id {
    pub const PUBLISHER: u16 = 0;
    pub const SUBSCRIBER: u16 = 1;
    pub const SERVICE_SERVER: u16 = 2;
    pub const SERVICE_CLIENT: u16 = 4;
    pub const PARAMETER_REQUEST: u16 = 6;
    pub const LOG: u16 = 7;
    pub const TIME: u16 = 10;
    pub const TX_STOP: u16 = 11;
}

/// The message types and their MD5 sums, as `ros_lib` declares them.
pub mod types {
    pub const TWIST: (&str, &str) = ("geometry_msgs/Twist", "9f195f881246fdfa2798d1d3eebca84a");
    pub const INT32: (&str, &str) = ("std_msgs/Int32", "da5909fbe378aeaf85e547e830cc1bb7");
    pub const INT16: (&str, &str) = ("std_msgs/Int16", "8524586e34fbd7cb1c08c5f5f1ca0e57");
}

/// One frame: a topic id and its serialized message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    pub topic: u16,
    pub body: Vec<u8>,
}

/// The bytes of a frame on the wire.
pub fn encode(topic: u16, body: &[u8]) -> Vec<u8> {
    let len = body.len() as u16;
    let [l0, l1] = len.to_le_bytes();
    let [t0, t1] = topic.to_le_bytes();
    let mut out = Vec::with_capacity(body.len() + 8);
    out.extend_from_slice(&[SYNC, VERSION, l0, l1, checksum(&[l0, l1]), t0, t1]);
    out.extend_from_slice(body);
    out.push(checksum(&[&[t0, t1][..], body].concat()));
    out
}

/// 255 − (the sum of `bytes`) mod 256.
fn checksum(bytes: &[u8]) -> u8 {
    255 - bytes.iter().fold(0u8, |s, b| s.wrapping_add(*b))
}

/// What the decoder has skipped, each counted, never fatal.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LinkStats {
    pub frames: u64,
    pub bad_length_checksums: u64,
    pub bad_checksums: u64,
    /// Frames with Groovy's protocol version byte.
    pub wrong_version: u64,
    pub too_long: u64,
    /// Bytes dropped while looking for a frame's start.
    pub skipped_bytes: u64,
}

/// The stream decoder: bytes in (as the port gives them, in any pieces), frames out. A bad
/// frame is skipped one byte at a time until the next sync byte fits.
#[derive(Debug, Clone, Default)]
pub struct Decoder {
    pending: Vec<u8>,
    pub stats: LinkStats,
}

impl Decoder {
    pub fn feed(&mut self, bytes: &[u8], out: &mut Vec<Frame>) {
        self.pending.extend_from_slice(bytes);
        let mut at = 0;
        loop {
            match self.next(at) {
                Step::Frame(frame, next) => {
                    self.stats.frames += 1;
                    out.push(frame);
                    at = next;
                }
                Step::Skip => {
                    self.stats.skipped_bytes += 1;
                    at += 1;
                }
                Step::Wait => break,
            }
        }
        self.pending.drain(..at);
    }

    /// Forgets a partial frame (the port was lost).
    pub fn reset(&mut self) {
        self.pending.clear();
    }

    fn next(&mut self, at: usize) -> Step {
        let p = &self.pending[at..];
        let Some(&first) = p.first() else {
            return Step::Wait;
        };
        if first != SYNC {
            return Step::Skip;
        }
        let Some(&version) = p.get(1) else {
            return Step::Wait;
        };
        if version != VERSION {
            if version == VERSION_GROOVY && p.get(2).is_some_and(|&b| b != SYNC) {
                self.stats.wrong_version += 1;
            }
            return Step::Skip;
        }
        let Some(header) = p.get(..7) else {
            return Step::Wait;
        };
        if checksum(&header[2..4]) != header[4] {
            self.stats.bad_length_checksums += 1;
            return Step::Skip;
        }
        let len = usize::from(u16::from_le_bytes([header[2], header[3]]));
        if len > MAX_MESSAGE {
            self.stats.too_long += 1;
            return Step::Skip;
        }
        let Some(whole) = p.get(..8 + len) else {
            return Step::Wait;
        };
        if checksum(&whole[5..7 + len]) != whole[7 + len] {
            self.stats.bad_checksums += 1;
            return Step::Skip;
        }
        Step::Frame(
            Frame {
                topic: u16::from_le_bytes([whole[5], whole[6]]),
                body: whole[7..7 + len].to_vec(),
            },
            at + 8 + len,
        )
    }
}

enum Step {
    Frame(Frame, usize),
    Skip,
    Wait,
}

/// A message that does not read as its type.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("a {kind} message of {len} bytes is cut short or malformed")]
pub struct MessageError {
    pub kind: &'static str,
    pub len: usize,
}

/// Reads ROS 1 serialization.
struct Reader<'a> {
    bytes: &'a [u8],
    kind: &'static str,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8], kind: &'static str) -> Self {
        Self { bytes, kind }
    }

    fn error(&self) -> MessageError {
        MessageError {
            kind: self.kind,
            len: self.bytes.len(),
        }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], MessageError> {
        let (head, rest) = self.bytes.split_at_checked(N).ok_or_else(|| self.error())?;
        self.bytes = rest;
        head.try_into().map_err(|_| self.error())
    }

    fn string(&mut self) -> Result<String, MessageError> {
        let len = u32::from_le_bytes(self.take()?) as usize;
        let (head, rest) = self
            .bytes
            .split_at_checked(len)
            .ok_or_else(|| self.error())?;
        self.bytes = rest;
        Ok(String::from_utf8_lossy(head).into_owned())
    }

    fn f64(&mut self) -> Result<f64, MessageError> {
        Ok(f64::from_le_bytes(self.take()?))
    }
}

fn put_string(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// `rosserial_msgs/TopicInfo`: how a board announces a topic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    pub topic_id: u16,
    pub topic_name: String,
    pub message_type: String,
    pub md5sum: String,
    pub buffer_size: i32,
}

impl TopicInfo {
    pub fn new(topic_id: u16, name: &str, (message_type, md5sum): (&str, &str)) -> Self {
        Self {
            topic_id,
            topic_name: name.to_owned(),
            message_type: message_type.to_owned(),
            md5sum: md5sum.to_owned(),
            buffer_size: 512,
        }
    }

    pub fn parse(bytes: &[u8]) -> Result<Self, MessageError> {
        let mut r = Reader::new(bytes, "rosserial_msgs/TopicInfo");
        Ok(Self {
            topic_id: u16::from_le_bytes(r.take()?),
            topic_name: r.string()?,
            message_type: r.string()?,
            md5sum: r.string()?,
            buffer_size: i32::from_le_bytes(r.take()?),
        })
    }

    pub fn serialize(&self) -> Vec<u8> {
        let mut out = self.topic_id.to_le_bytes().to_vec();
        put_string(&mut out, &self.topic_name);
        put_string(&mut out, &self.message_type);
        put_string(&mut out, &self.md5sum);
        out.extend_from_slice(&self.buffer_size.to_le_bytes());
        out
    }
}

/// `geometry_msgs/Twist` of a planar command: linear.x = v, angular.z = w, the rest 0.
pub fn twist(command: Twist2) -> Vec<u8> {
    [command.v, 0.0, 0.0, 0.0, 0.0, command.w]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect()
}

/// A `geometry_msgs/Twist`'s planar part (linear.x, angular.z).
pub fn parse_twist(bytes: &[u8]) -> Result<Twist2, MessageError> {
    let mut r = Reader::new(bytes, "geometry_msgs/Twist");
    let v: [f64; 6] = [r.f64()?, r.f64()?, r.f64()?, r.f64()?, r.f64()?, r.f64()?];
    Ok(Twist2 { v: v[0], w: v[5] })
}

/// `std_msgs/Time`: seconds and nanoseconds.
pub fn time(sec: u32, nsec: u32) -> Vec<u8> {
    [sec.to_le_bytes(), nsec.to_le_bytes()].concat()
}

/// `rosserial_msgs/Log`: a level (0 debug … 4 fatal) and the text.
pub fn parse_log(bytes: &[u8]) -> Result<(u8, String), MessageError> {
    let mut r = Reader::new(bytes, "rosserial_msgs/Log");
    let [level] = r.take()?;
    Ok((level, r.string()?))
}

/// The width of an encoder count on the wire, from the type the board announced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Count {
    I16,
    I32,
}

impl Count {
    fn of(message_type: &str) -> Option<Self> {
        match message_type {
            "std_msgs/Int16" => Some(Self::I16),
            "std_msgs/Int32" => Some(Self::I32),
            _ => None,
        }
    }

    fn parse(self, bytes: &[u8]) -> Result<i64, MessageError> {
        match self {
            Self::I16 => Reader::new(bytes, "std_msgs/Int16")
                .take()
                .map(|b| i64::from(i16::from_le_bytes(b))),
            Self::I32 => Reader::new(bytes, "std_msgs/Int32")
                .take()
                .map(|b| i64::from(i32::from_le_bytes(b))),
        }
    }

    /// The change from `last` to `now`, across the type's wrap.
    fn delta(self, last: i64, now: i64) -> i64 {
        match self {
            Self::I16 => i64::from((now as i16).wrapping_sub(last as i16)),
            Self::I32 => i64::from((now as i32).wrapping_sub(last as i32)),
        }
    }
}

/// The topics the chair expects of its motor board.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardTopics {
    /// The board subscribes to this `geometry_msgs/Twist`.
    pub command: String,
    /// The board publishes each wheel's cumulative count here (`std_msgs/Int32` or `Int16`).
    pub left_ticks: String,
    pub right_ticks: String,
}

impl Default for BoardTopics {
    fn default() -> Self {
        Self {
            command: "/cmd_vel".into(),
            left_ticks: "/lwheel".into(),
            right_ticks: "/rwheel".into(),
        }
    }
}

/// Something the link has to say, once, in words (the chair's process logs it and turns
/// the losses into events).
#[derive(Debug, Clone, PartialEq)]
pub enum LinkNote {
    /// The board announced every topic the chair needs.
    Ready(String),
    /// The board fell silent (or its port went): the chair must stop.
    Lost(String),
    /// A topic came with a type other than the chair expects, or a message did not read.
    Problem(String),
    /// A line of the board's own log (`rosserial_msgs/Log`), with its level.
    BoardLog(u8, String),
}

/// One wheel's count, unwrapped across the wire type's range and across a board's restart.
#[derive(Debug, Clone, Copy, Default)]
struct Wheel {
    /// The last raw value, since the last negotiation.
    raw: Option<i64>,
    /// Whether any value was ever heard: the first is taken as it is, the first after a
    /// restart continues the total.
    seen: bool,
    total: i64,
    stamp: f64,
}

impl Wheel {
    fn update(&mut self, count: Count, raw: i64, now: f64) {
        match self.raw {
            Some(last) => self.total += count.delta(last, raw),
            None if !self.seen => self.total = raw,
            None => {}
        }
        self.seen = true;
        self.raw = Some(raw);
        self.stamp = now;
    }
}

/// The chair's end of the link: asks for the board's topics until it has them, answers its
/// time requests, sends the drive command, reads the wheel counts, and notices when the
/// board falls silent or restarts. No I/O: bytes in, bytes out.
#[derive(Debug)]
pub struct HostLink {
    topics: BoardTopics,
    timeout_s: f64,
    decoder: Decoder,
    command_id: Option<u16>,
    left: Option<(u16, Count)>,
    right: Option<(u16, Count)>,
    wheels: [Wheel; 2],
    last_heard: Option<f64>,
    last_request: Option<f64>,
    lost: bool,
    ready: bool,
    outbox: Vec<u8>,
    notes: Vec<LinkNote>,
    frames: Vec<Frame>,
}

/// How often the topics are asked for while the board has not announced them (s).
const REQUEST_PERIOD_S: f64 = 0.5;

impl HostLink {
    pub fn new(topics: BoardTopics, timeout_s: f64) -> Self {
        Self {
            topics,
            timeout_s,
            decoder: Decoder::default(),
            command_id: None,
            left: None,
            right: None,
            wheels: [Wheel::default(); 2],
            last_heard: None,
            last_request: None,
            lost: false,
            ready: false,
            outbox: Vec::new(),
            notes: Vec::new(),
            frames: Vec::new(),
        }
    }

    /// Whether the board announced every topic and is heard.
    pub fn ready(&self) -> bool {
        self.ready && !self.lost
    }

    pub fn stats(&self) -> &LinkStats {
        &self.decoder.stats
    }

    /// Takes the bytes that arrived at `now`.
    pub fn feed(&mut self, bytes: &[u8], now: f64) {
        let mut frames = std::mem::take(&mut self.frames);
        self.decoder.feed(bytes, &mut frames);
        for frame in frames.drain(..) {
            self.last_heard = Some(now);
            self.frame(frame, now);
        }
        self.frames = frames;
    }

    fn frame(&mut self, frame: Frame, now: f64) {
        match frame.topic {
            id::PUBLISHER | id::SUBSCRIBER => match TopicInfo::parse(&frame.body) {
                Ok(info) => self.announced(frame.topic, info),
                Err(e) => self.notes.push(LinkNote::Problem(e.to_string())),
            },
            id::TIME => {
                let since = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .unwrap_or_default();
                let body = time(since.as_secs() as u32, since.subsec_nanos());
                self.outbox.extend(encode(id::TIME, &body));
            }
            id::LOG => match parse_log(&frame.body) {
                Ok((level, text)) => self.notes.push(LinkNote::BoardLog(level, text)),
                Err(e) => self.notes.push(LinkNote::Problem(e.to_string())),
            },
            id::TX_STOP | id::PARAMETER_REQUEST | id::SERVICE_SERVER | id::SERVICE_CLIENT => {}
            topic => {
                let wheel = [self.left, self.right]
                    .iter()
                    .enumerate()
                    .find_map(|(i, w)| w.filter(|(id, _)| *id == topic).map(|(_, c)| (i, c)));
                match wheel {
                    Some((i, count)) => match count.parse(&frame.body) {
                        Ok(raw) => self.wheels[i].update(count, raw, now),
                        Err(e) => self.notes.push(LinkNote::Problem(e.to_string())),
                    },
                    // A topic the board never announced to this link: it restarted (its
                    // ids may have changed) or an earlier announcement was lost.
                    None => self.renegotiate(now),
                }
            }
        }
        self.check_ready();
        if self.lost && self.ready {
            self.lost = false;
            self.notes.push(LinkNote::Ready(self.describe()));
        }
    }

    fn announced(&mut self, role: u16, info: TopicInfo) {
        let name = info.topic_name.as_str();
        if role == id::SUBSCRIBER && name == self.topics.command {
            if info.message_type == types::TWIST.0 {
                self.command_id = Some(info.topic_id);
            } else {
                self.notes.push(LinkNote::Problem(format!(
                    "the board subscribes to {name} as {}; the chair sends {}",
                    info.message_type,
                    types::TWIST.0
                )));
            }
        } else if role == id::PUBLISHER
            && (name == self.topics.left_ticks || name == self.topics.right_ticks)
        {
            match Count::of(&info.message_type) {
                Some(count) => {
                    let slot = if name == self.topics.left_ticks {
                        &mut self.left
                    } else {
                        &mut self.right
                    };
                    *slot = Some((info.topic_id, count));
                }
                None => self.notes.push(LinkNote::Problem(format!(
                    "the board publishes {name} as {}; the chair reads std_msgs/Int32 or \
                     std_msgs/Int16",
                    info.message_type
                ))),
            }
        }
    }

    fn check_ready(&mut self) {
        let all = self.command_id.is_some() && self.left.is_some() && self.right.is_some();
        if all && !self.ready {
            self.ready = true;
            if !self.lost {
                self.notes.push(LinkNote::Ready(self.describe()));
            }
        }
    }

    fn describe(&self) -> String {
        format!(
            "the motor board takes {} and sends {} and {}",
            self.topics.command, self.topics.left_ticks, self.topics.right_ticks
        )
    }

    /// Forgets the board's topics and asks for them again; the wheels' totals carry on
    /// from where they were.
    fn renegotiate(&mut self, now: f64) {
        self.command_id = None;
        self.left = None;
        self.right = None;
        self.ready = false;
        for w in &mut self.wheels {
            w.raw = None;
        }
        if self
            .last_request
            .is_none_or(|t| now - t >= REQUEST_PERIOD_S)
        {
            self.request(now);
        }
    }

    fn request(&mut self, now: f64) {
        self.outbox.extend(encode(id::PUBLISHER, &[]));
        self.last_request = Some(now);
    }

    /// The passage of time: asks for the topics while they are missing, and notices a
    /// board silent for the timeout (a stop).
    pub fn tick(&mut self, now: f64) {
        let silent = self.last_heard.is_none_or(|t| now - t > self.timeout_s);
        if silent && self.ready && !self.lost {
            self.lost = true;
            self.notes.push(LinkNote::Lost(format!(
                "the motor board has been silent for {:.0} ms",
                self.timeout_s * 1e3
            )));
            self.renegotiate(now);
            return;
        }
        let due = self
            .last_request
            .is_none_or(|t| now - t >= REQUEST_PERIOD_S);
        if (!self.ready || silent) && due {
            self.request(now);
        }
    }

    /// The port was lost (unplugged, closed): the board is gone until it answers again.
    pub fn port_lost(&mut self, why: &str) {
        self.decoder.reset();
        if !self.lost && self.ready {
            self.notes.push(LinkNote::Lost(format!(
                "the motor board's port was lost: {why}"
            )));
        }
        self.lost = true;
        self.ready = false;
        self.command_id = None;
        self.left = None;
        self.right = None;
        for w in &mut self.wheels {
            w.raw = None;
        }
        self.last_request = None;
    }

    /// Queues the drive command, if the board is ready for it.
    pub fn command(&mut self, command: Twist2) {
        if let (Some(id), false) = (self.command_id, self.lost) {
            self.outbox.extend(encode(id, &twist(command)));
        }
    }

    /// The bytes to write to the board, taken.
    pub fn take_outbox(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.outbox)
    }

    pub fn take_notes(&mut self) -> Vec<LinkNote> {
        std::mem::take(&mut self.notes)
    }

    /// The wheels' counts, once both have been heard and while the board is.
    pub fn reading(&self) -> Option<EncoderReading> {
        let [l, r] = self.wheels;
        (self.ready() && l.raw.is_some() && r.raw.is_some()).then(|| EncoderReading {
            stamp: l.stamp.max(r.stamp),
            left_ticks: l.total,
            right_ticks: r.total,
        })
    }
}

/// What the board's end of the link received.
#[derive(Debug, Clone, PartialEq)]
pub enum BoardInput {
    /// A drive command on the board's command topic.
    Command(Twist2),
    /// The host answered a time request: the board is in sync.
    Time,
}

/// The board's end of the link, as `ros_lib`'s node handle behaves: it announces its topics
/// when asked, asks for the time, publishes its counts and takes commands. Topic ids 100
/// (the command's subscriber), 101 and 102 (the counts' publishers), as `ros_lib` numbers.
#[derive(Debug)]
pub struct BoardLink {
    topics: BoardTopics,
    count: Count,
    decoder: Decoder,
    /// Asked for its topics since it started.
    pub configured: bool,
    frames: Vec<Frame>,
}

pub const BOARD_COMMAND_ID: u16 = 100;
pub const BOARD_LEFT_ID: u16 = 101;
pub const BOARD_RIGHT_ID: u16 = 102;

impl BoardLink {
    pub fn new(topics: BoardTopics, count: Count) -> Self {
        Self {
            topics,
            count,
            decoder: Decoder::default(),
            configured: false,
            frames: Vec::new(),
        }
    }

    pub fn stats(&self) -> &LinkStats {
        &self.decoder.stats
    }

    /// Takes bytes from the host; writes the answers to `out`; returns what it received.
    pub fn feed(&mut self, bytes: &[u8], out: &mut Vec<u8>) -> Vec<BoardInput> {
        let mut frames = std::mem::take(&mut self.frames);
        self.decoder.feed(bytes, &mut frames);
        let mut inputs = Vec::new();
        for frame in frames.drain(..) {
            match frame.topic {
                id::PUBLISHER => {
                    self.configured = true;
                    self.announce(out);
                    out.extend(encode(id::TIME, &time(0, 0)));
                }
                id::TIME => inputs.push(BoardInput::Time),
                BOARD_COMMAND_ID => {
                    if let Ok(t) = parse_twist(&frame.body) {
                        inputs.push(BoardInput::Command(t));
                    }
                }
                _ => {}
            }
        }
        self.frames = frames;
        inputs
    }

    fn announce(&self, out: &mut Vec<u8>) {
        let ty = match self.count {
            Count::I16 => types::INT16,
            Count::I32 => types::INT32,
        };
        for (id_, name) in [
            (BOARD_LEFT_ID, &self.topics.left_ticks),
            (BOARD_RIGHT_ID, &self.topics.right_ticks),
        ] {
            out.extend(encode(
                id::PUBLISHER,
                &TopicInfo::new(id_, name, ty).serialize(),
            ));
        }
        out.extend(encode(
            id::SUBSCRIBER,
            &TopicInfo::new(BOARD_COMMAND_ID, &self.topics.command, types::TWIST).serialize(),
        ));
    }

    /// The counts' frames (cumulative, wrapped to the wire type), if configured.
    pub fn counts(&self, left: i64, right: i64, out: &mut Vec<u8>) {
        if !self.configured {
            return;
        }
        let body = |v: i64| match self.count {
            Count::I16 => (v as i16).to_le_bytes().to_vec(),
            Count::I32 => (v as i32).to_le_bytes().to_vec(),
        };
        out.extend(encode(BOARD_LEFT_ID, &body(left)));
        out.extend(encode(BOARD_RIGHT_ID, &body(right)));
    }

    /// Back to the state after power-up (the board was reset).
    pub fn reset(&mut self) {
        self.configured = false;
        self.decoder.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_topic_request_is_rosserial_pythons_bytes() {
        assert_eq!(
            encode(id::PUBLISHER, &[]),
            [0xFF, 0xFE, 0x00, 0x00, 0xFF, 0x00, 0x00, 0xFF]
        );
    }

    #[test]
    fn frames_split_anywhere_and_garbage_between_them_decode() {
        let mut wire = vec![0x00, 0x13, 0xFF];
        wire.extend(encode(101, &7i32.to_le_bytes()));
        wire.extend([0xFF, 0xFE, 0x01]);
        wire.extend(encode(7, &[1, 2, 0, 0, 0, b'h', b'i']));
        for cut in 0..wire.len() {
            let mut d = Decoder::default();
            let mut out = Vec::new();
            d.feed(&wire[..cut], &mut out);
            d.feed(&wire[cut..], &mut out);
            assert_eq!(out.len(), 2, "cut at {cut}");
            assert_eq!(out[0].topic, 101);
            assert_eq!(out[1].body[5..], *b"hi");
        }
    }

    #[test]
    fn a_bad_checksum_is_counted_and_the_next_frame_still_reads() {
        let mut bad = encode(101, &7i32.to_le_bytes());
        let last = bad.len() - 1;
        bad[last] ^= 1;
        let mut bad_len = encode(102, &[1, 2, 3, 4]);
        bad_len[4] ^= 1;
        let mut wire = [bad, bad_len].concat();
        wire.extend(encode(102, &9i32.to_le_bytes()));
        let mut d = Decoder::default();
        let mut out = Vec::new();
        d.feed(&wire, &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].topic, 102);
        assert_eq!(d.stats.bad_checksums, 1);
        assert_eq!(d.stats.bad_length_checksums, 1);
    }

    #[test]
    fn topic_info_and_twist_round_trip() {
        let info = TopicInfo::new(100, "/cmd_vel", types::TWIST);
        assert_eq!(TopicInfo::parse(&info.serialize()).unwrap(), info);
        let t = Twist2 { v: 0.5, w: -0.25 };
        assert_eq!(parse_twist(&twist(t)).unwrap(), t);
        assert!(parse_twist(&[0; 47]).is_err());
        assert!(TopicInfo::parse(&info.serialize()[..20]).is_err());
    }

    /// The host and a board, wired to each other in memory.
    fn pair() -> (HostLink, BoardLink) {
        (
            HostLink::new(BoardTopics::default(), 0.2),
            BoardLink::new(BoardTopics::default(), Count::I16),
        )
    }

    fn exchange(host: &mut HostLink, board: &mut BoardLink, now: f64) -> Vec<BoardInput> {
        host.tick(now);
        let mut back = Vec::new();
        let inputs = board.feed(&host.take_outbox(), &mut back);
        host.feed(&back, now);
        inputs
    }

    #[test]
    fn the_host_negotiates_then_commands_and_reads_counts_across_the_wrap() {
        let (mut host, mut board) = pair();
        exchange(&mut host, &mut board, 0.0);
        assert!(host.ready());
        assert!(matches!(host.take_notes()[..], [LinkNote::Ready(_)]));
        // The board's time request was answered.
        let inputs = exchange(&mut host, &mut board, 0.01);
        assert_eq!(inputs, vec![BoardInput::Time]);
        host.command(Twist2 { v: 0.3, w: 0.1 });
        let inputs = exchange(&mut host, &mut board, 0.02);
        assert_eq!(inputs, vec![BoardInput::Command(Twist2 { v: 0.3, w: 0.1 })]);
        // Int16 counts wrap at 32767: the totals do not.
        let mut wire = Vec::new();
        for (i, v) in [32_000i64, 32_700, 33_000, 40_000].iter().enumerate() {
            board.counts(*v, -v, &mut wire);
            host.feed(&wire, 0.03 + 0.01 * i as f64);
            wire.clear();
        }
        let r = host.reading().unwrap();
        // The first count is taken as it is; the totals then go on past the wrap.
        assert_eq!((r.left_ticks, r.right_ticks), (40_000, -40_000));
    }

    #[test]
    fn a_silent_board_is_lost_once_then_back_after_a_reset_with_counts_continuing() {
        let (mut host, mut board) = pair();
        exchange(&mut host, &mut board, 0.0);
        let mut wire = Vec::new();
        board.counts(100, 200, &mut wire);
        host.feed(&wire, 0.05);
        wire.clear();
        host.take_notes();
        host.tick(0.2);
        assert!(host.ready());
        host.tick(0.3);
        assert!(!host.ready());
        assert!(host.reading().is_none());
        assert!(matches!(&host.take_notes()[..], [LinkNote::Lost(t)] if t.contains("200 ms")));
        host.tick(0.4);
        assert!(host.take_notes().is_empty(), "the loss is said once");
        // The board restarts: it counts from 0 again and must be asked for its topics.
        board.reset();
        let _ = host.take_outbox();
        exchange(&mut host, &mut board, 0.9);
        assert!(host.ready());
        assert!(matches!(&host.take_notes()[..], [LinkNote::Ready(_)]));
        for (i, v) in [0i64, 10].iter().enumerate() {
            board.counts(*v, *v, &mut wire);
            host.feed(&wire, 1.0 + 0.01 * i as f64);
            wire.clear();
        }
        let r = host.reading().unwrap();
        assert_eq!((r.left_ticks, r.right_ticks), (110, 210));
    }

    #[test]
    fn a_topic_of_the_wrong_type_is_named() {
        let mut host = HostLink::new(BoardTopics::default(), 0.2);
        let info = TopicInfo::new(101, "/lwheel", ("std_msgs/Float32", "x"));
        host.feed(&encode(id::PUBLISHER, &info.serialize()), 0.0);
        let notes = host.take_notes();
        assert!(
            matches!(&notes[..], [LinkNote::Problem(t)] if t.contains("std_msgs/Float32")),
            "{notes:?}"
        );
    }
}
