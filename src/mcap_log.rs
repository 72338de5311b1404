//! MCAP recordings: Zenoh samples (one channel per key) and a run's cycle frames.
//!
//! A channel's metadata says what it holds: `conav.source` = `zenoh` for a key's samples
//! as they were published (`zenoh.encoding` keeps their encoding), `foxglove` for a view
//! made for Foxglove Studio (`conav.view_of` names the key), `cycle` for the node's inputs
//! that `conav replay --verify` steps through. JSON messages carry their JSON Schema;
//! the binary grid and cloud carry their schema's name (`conav.grid.v1`,
//! `conav.cloud.v1`, docs/protocol.md) as the message encoding; asked for, each cloud is
//! also written as a `foxglove.PointCloud` (JSON) on `<key>/foxglove`, for Foxglove's 3D
//! panel (its base64 text adds a third more than the cloud itself).
//!
//! Chunks are closed at least every [`FLUSH_EVERY`], so a recorder killed outright leaves
//! a file that [`read`] takes up to its last whole chunk.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};
use base64::Engine as _;
use conav_protocol::cloud::{CLOUD_HEADER_BYTES, CLOUD_POINT_BYTES};
use conav_protocol::{json_schema_for, parse_key, Topic};
use conav_robot::record::{self, Assembler, Frame, Recording};
use serde_json::json;

/// The longest a sample waits in an open chunk.
pub const FLUSH_EVERY: Duration = Duration::from_secs(1);
pub const SOURCE: &str = "conav.source";
pub const ENCODING: &str = "zenoh.encoding";
/// On the cycle channels: the version of their frames' format (`conav_robot::record`).
pub const CYCLE_VERSION: &str = "conav.cycle_version";
const VIEW_OF: &str = "conav.view_of";

/// The channel of each cycle frame tag.
const CYCLE_TOPICS: [(u8, &str); 6] = [
    (b'H', "cycle/header"),
    (b'M', "cycle/map"),
    (b'I', "cycle/inputs"),
    (b'C', "cycle/cloud"),
    (b'D', "cycle/depth"),
    (b'O', "cycle/outputs"),
];

/// Nanoseconds since the Unix epoch, now.
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// An MCAP file being written.
pub struct McapLog {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<(String, &'static str), u16>,
    foxglove_clouds: bool,
    sequence: u32,
    messages: u64,
    flushed: Instant,
}

impl McapLog {
    /// A new file at `path`; `foxglove_clouds` adds the Foxglove view of each cloud.
    pub fn create(path: &Path, foxglove_clouds: bool) -> Result<Self> {
        Self::with_profile(path, "conav", foxglove_clouds)
    }

    /// A new ROS 2 bag at `path` (MCAP's `ros2` profile, as rosbag2 writes one): its
    /// messages are CDR on channels named as their topics, each with its type's `ros2msg`
    /// schema ([`McapLog::ros2_message`]).
    pub fn create_ros2(path: &Path) -> Result<Self> {
        Self::with_profile(path, "ros2", false)
    }

    fn with_profile(path: &Path, profile: &str, foxglove_clouds: bool) -> Result<Self> {
        let shown = path.display();
        let file =
            File::create(path).with_context(|| format!("{shown}: cannot create the file"))?;
        let writer = mcap::WriteOptions::new()
            .profile(profile)
            .create(BufWriter::new(file))
            .with_context(|| format!("{shown}: cannot start an MCAP file"))?;
        Ok(Self {
            path: path.to_owned(),
            writer,
            channels: HashMap::new(),
            foxglove_clouds,
            sequence: 0,
            messages: 0,
            flushed: Instant::now(),
        })
    }

    /// A Zenoh sample received at `log_ns`; its publication time is its timestamp, when the
    /// publisher stamped it.
    pub fn zenoh_sample(&mut self, s: &zenoh::sample::Sample, log_ns: u64) -> Result<()> {
        let published = s.timestamp().map(|t| t.get_time().as_nanos());
        let bytes = s.payload().to_bytes();
        self.sample(
            s.key_expr().as_str(),
            &s.encoding().to_string(),
            &bytes,
            (log_ns, published),
        )
    }

    /// One sample, as it was published, at (log time, publication time if known).
    pub fn sample(
        &mut self,
        key: &str,
        encoding: &str,
        payload: &[u8],
        at: (u64, Option<u64>),
    ) -> Result<()> {
        let topic = parse_key(key).ok().map(|(_, t)| t);
        let id = match self.channels.get(&(key.to_owned(), "zenoh")) {
            Some(id) => *id,
            None => {
                let json = encoding.starts_with("application/json");
                let (schema, message_encoding) = match (&topic, json) {
                    (Some(t), true) => match json_schema_for(t) {
                        Some((name, schema)) => {
                            let id = self.schema(&name, &schema)?;
                            (id, "json".to_owned())
                        }
                        None => (0, "json".to_owned()),
                    },
                    (_, true) => (0, "json".to_owned()),
                    // conav.cloud.v1, conav.grid.v1: the schema's name after the media type.
                    _ => (
                        0,
                        encoding.rsplit(';').next().unwrap_or(encoding).to_owned(),
                    ),
                };
                let meta = BTreeMap::from([
                    (SOURCE.to_owned(), "zenoh".to_owned()),
                    (ENCODING.to_owned(), encoding.to_owned()),
                ]);
                self.channel(key, "zenoh", schema, &message_encoding, &meta)?
            }
        };
        self.write(id, payload, at)?;
        if self.foxglove_clouds && topic == Some(Topic::Cloud) {
            if let Some(view) = foxglove_cloud(payload) {
                let id = self.foxglove_channel(key)?;
                self.write(id, &view, at)?;
            }
        }
        self.maybe_flush()
    }

    /// A run's cycle frames (`conav_robot::record`), at `log_ns`.
    pub fn frames(&mut self, frames: &[Frame], log_ns: u64) -> Result<()> {
        for (tag, payload) in frames {
            let topic = CYCLE_TOPICS
                .iter()
                .find(|(t, _)| t == tag)
                .map(|(_, name)| *name)
                .with_context(|| format!("a cycle frame with the unknown tag {tag}"))?;
            let id = match self.channels.get(&(topic.to_owned(), "cycle")) {
                Some(id) => *id,
                None => {
                    let encoding = if matches!(tag, b'H' | b'I') {
                        "json"
                    } else {
                        "conav.cycle"
                    };
                    let meta = BTreeMap::from([
                        (SOURCE.to_owned(), "cycle".to_owned()),
                        (CYCLE_VERSION.to_owned(), record::VERSION.to_string()),
                    ]);
                    self.channel(topic, "cycle", 0, encoding, &meta)?
                }
            };
            self.write(id, payload, (log_ns, None))?;
        }
        self.maybe_flush()
    }

    /// One CDR message of `topic` at (log time, publication time if known).
    pub fn ros2_message(
        &mut self,
        topic: &conav_protocol::ros2::RosTopic,
        cdr: &[u8],
        at: (u64, Option<u64>),
    ) -> Result<()> {
        let id = match self.channels.get(&(topic.name.clone(), "ros2")) {
            Some(id) => *id,
            None => {
                let text = conav_protocol::ros2::defs::schema_text(&topic.ty)
                    .with_context(|| format!("no message definition for {}", topic.ty.name))?;
                let schema = self
                    .writer
                    .add_schema(topic.ty.name, "ros2msg", text.as_bytes())
                    .with_context(|| {
                        format!(
                            "{}: cannot add the schema {}",
                            self.path.display(),
                            topic.ty.name
                        )
                    })?;
                self.channel(&topic.name, "ros2", schema, "cdr", &BTreeMap::new())?
            }
        };
        self.write(id, cdr, at)?;
        self.maybe_flush()
    }

    /// Closes the open chunk if it has waited [`FLUSH_EVERY`].
    pub fn maybe_flush(&mut self) -> Result<()> {
        if self.flushed.elapsed() >= FLUSH_EVERY {
            self.flushed = Instant::now();
            self.writer
                .flush()
                .with_context(|| format!("{}: cannot write", self.path.display()))?;
        }
        Ok(())
    }

    /// Writes the summary and the index; the messages written.
    pub fn finish(mut self) -> Result<u64> {
        self.writer
            .finish()
            .with_context(|| format!("{}: cannot finish the MCAP file", self.path.display()))?;
        Ok(self.messages)
    }

    fn schema(&mut self, name: &str, schema: &serde_json::Value) -> Result<u16> {
        let data = serde_json::to_vec(schema)?;
        self.writer
            .add_schema(name, "jsonschema", &data)
            .with_context(|| format!("{}: cannot add the schema {name}", self.path.display()))
    }

    fn channel(
        &mut self,
        topic: &str,
        source: &'static str,
        schema: u16,
        encoding: &str,
        meta: &BTreeMap<String, String>,
    ) -> Result<u16> {
        let id = self
            .writer
            .add_channel(schema, topic, encoding, meta)
            .with_context(|| format!("{}: cannot add the channel {topic}", self.path.display()))?;
        self.channels.insert((topic.to_owned(), source), id);
        Ok(id)
    }

    fn foxglove_channel(&mut self, key: &str) -> Result<u16> {
        if let Some(id) = self.channels.get(&(key.to_owned(), "foxglove")) {
            return Ok(*id);
        }
        let schema = self.schema("foxglove.PointCloud", &foxglove_point_cloud_schema())?;
        let meta = BTreeMap::from([
            (SOURCE.to_owned(), "foxglove".to_owned()),
            (VIEW_OF.to_owned(), key.to_owned()),
        ]);
        let id = self
            .writer
            .add_channel(schema, &format!("{key}/foxglove"), "json", &meta)
            .with_context(|| format!("{}: cannot add a channel", self.path.display()))?;
        self.channels.insert((key.to_owned(), "foxglove"), id);
        Ok(id)
    }

    fn write(
        &mut self,
        channel_id: u16,
        data: &[u8],
        (log_ns, published): (u64, Option<u64>),
    ) -> Result<()> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_ns,
            publish_time: published.unwrap_or(log_ns),
        };
        self.writer
            .write_to_known_channel(&header, data)
            .with_context(|| format!("{}: cannot write", self.path.display()))?;
        self.messages += 1;
        Ok(())
    }
}

/// A `conav.cloud.v1` payload as a JSON `foxglove.PointCloud`: the points as they are (the
/// layout is described field by field), placed by the LiDAR's mounting pose in `base_link`.
/// None when the payload is not a valid cloud.
pub fn foxglove_cloud(payload: &[u8]) -> Option<Vec<u8>> {
    let cloud = conav_protocol::decode_cloud(payload).ok()?;
    let m = cloud.base_from_lidar;
    let (roll, pitch, yaw) = (f64::from(m.roll), f64::from(m.pitch), f64::from(m.yaw));
    let q = conav_protocol::ros2::msgs::rpy_quaternion(roll, pitch, yaw);
    let sec = cloud.stamp.floor();
    let float = 7; // foxglove.NumericType FLOAT32
    let uint8 = 1;
    let fields = [
        ("x", 0, float),
        ("y", 4, float),
        ("z", 8, float),
        ("t", 12, float),
        ("ring", 16, uint8),
        ("intensity", 17, uint8),
    ];
    let view = json!({
        "timestamp": {"sec": sec as u64, "nsec": ((cloud.stamp - sec) * 1e9) as u32},
        "frame_id": "base_link",
        "pose": {
            "position": {"x": m.x, "y": m.y, "z": m.z},
            "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
        },
        "point_stride": CLOUD_POINT_BYTES,
        "fields": fields.iter().map(|(name, offset, kind)| json!({"name": name, "offset": offset, "type": kind})).collect::<Vec<_>>(),
        "data": base64::engine::general_purpose::STANDARD.encode(payload.get(CLOUD_HEADER_BYTES..)?),
    });
    serde_json::to_vec(&view).ok()
}

/// The JSON Schema of `foxglove.PointCloud` as Foxglove Studio reads it from JSON.
fn foxglove_point_cloud_schema() -> serde_json::Value {
    let xyz = |names: &[&str]| {
        let props: serde_json::Map<_, _> = names
            .iter()
            .map(|n| ((*n).to_owned(), json!({"type": "number"})))
            .collect();
        json!({"type": "object", "properties": props})
    };
    json!({
        "title": "foxglove.PointCloud",
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}},
            "frame_id": {"type": "string"},
            "pose": {"type": "object", "properties": {
                "position": xyz(&["x", "y", "z"]),
                "orientation": xyz(&["x", "y", "z", "w"])}},
            "point_stride": {"type": "integer", "minimum": 0},
            "fields": {"type": "array", "items": {"type": "object", "properties": {
                "name": {"type": "string"},
                "offset": {"type": "integer", "minimum": 0},
                "type": {"type": "integer"}}}},
            "data": {"type": "string", "contentEncoding": "base64"}
        }
    })
}

/// One message read back.
#[derive(Debug, Clone)]
pub struct Entry {
    pub topic: String,
    /// `zenoh`, `foxglove` or `cycle` (see the module's notes).
    pub source: String,
    /// The Zenoh encoding of a `zenoh` message.
    pub encoding: String,
    /// The frames' format version of a `cycle` message's channel, when it names one.
    pub cycle_version: Option<String>,
    pub log_ns: u64,
    pub data: Vec<u8>,
}

/// What a file holds, read from the start; `damage` says where reading stopped early (a
/// file cut short by a crash ends at its last whole chunk).
pub struct Readback {
    pub entries: Vec<Entry>,
    pub damage: Option<String>,
}

/// Reads every message, in file order, up to the end or the first damage.
pub fn read(path: &Path) -> Result<Readback> {
    let bytes =
        std::fs::read(path).with_context(|| format!("{}: cannot read the file", path.display()))?;
    let bytes =
        crate::mcap_chunks::uncompressed(bytes).with_context(|| format!("{}", path.display()))?;
    read_bytes(&bytes).with_context(|| format!("{}", path.display()))
}

pub fn read_bytes(bytes: &[u8]) -> Result<Readback> {
    if !bytes.starts_with(mcap::MAGIC) {
        anyhow::bail!("not an MCAP file: it does not start with the MCAP magic bytes");
    }
    let stream =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
            .context("not an MCAP file")?;
    let mut entries = Vec::new();
    let mut damage = None;
    for message in stream {
        match message {
            Ok(m) => {
                let meta = &m.channel.metadata;
                entries.push(Entry {
                    topic: m.channel.topic.clone(),
                    source: meta.get(SOURCE).cloned().unwrap_or_default(),
                    encoding: meta.get(ENCODING).cloned().unwrap_or_default(),
                    cycle_version: meta.get(CYCLE_VERSION).cloned(),
                    log_ns: m.log_time,
                    data: m.data.into_owned(),
                });
            }
            Err(e) => {
                damage = Some(format!("after {} message(s): {e}", entries.len()));
                break;
            }
        }
    }
    Ok(Readback { entries, damage })
}

impl Readback {
    /// The node's run, from the `cycle` channels; None when the file holds none.
    pub fn recording(&self) -> Result<Option<Recording>> {
        let mut frames = Assembler::default();
        let mut any = false;
        for (k, e) in self
            .entries
            .iter()
            .enumerate()
            .filter(|(_, e)| e.source == "cycle")
        {
            let tag = CYCLE_TOPICS
                .iter()
                .find(|(_, name)| *name == e.topic)
                .map(|(t, _)| *t)
                .with_context(|| format!("message {k}: {} is not a cycle channel", e.topic))?;
            if !any {
                // Files from before the channels named their version hold version 2 or older.
                let version = e.cycle_version.as_deref().map_or(Ok(2), str::parse::<u16>);
                let version = version.map_err(|_| {
                    anyhow::anyhow!(
                        "message {k} ({}): its {CYCLE_VERSION} is not a number",
                        e.topic
                    )
                })?;
                record::version_readable(version)
                    .map_err(|why| anyhow::anyhow!("the cycle channels are of {why}"))?;
            }
            frames.push(tag, &e.data, &|| format!("message {k} ({})", e.topic))?;
            any = true;
        }
        if !any {
            return Ok(None);
        }
        Ok(Some(
            frames.finish(&format!("message {}", self.entries.len()))?,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use conav_protocol::{
        encode, encode_cloud, CloudPoint, JsonMessage, Odometry, PointCloud, Pose2, Twist2,
    };

    fn odom(k: u32) -> Vec<u8> {
        encode(&Odometry {
            stamp: f64::from(k) * 0.02,
            frame: "odom".into(),
            child_frame: "base_link".into(),
            pose: Pose2::new(f64::from(k), 0.0, 0.0),
            twist: Twist2 { v: 0.5, w: 0.0 },
        })
    }

    #[test]
    fn cycle_channels_of_another_version_are_refused_by_it() {
        let header = |version: Option<&str>| Readback {
            entries: vec![Entry {
                topic: "cycle/header".into(),
                source: "cycle".into(),
                encoding: String::new(),
                cycle_version: version.map(str::to_owned),
                log_ns: 0,
                data: b"{}".to_vec(),
            }],
            damage: None,
        };
        let old = header(None).recording().unwrap_err().to_string();
        assert!(old.contains("version 2 (this build reads 3)"), "{old}");
        let current = header(Some("3")).recording().unwrap_err().to_string();
        assert!(
            !current.contains("version"),
            "read as this build's: {current}"
        );
        let odd = header(Some("three")).recording().unwrap_err().to_string();
        assert!(odd.contains("is not a number"), "{odd}");
    }

    #[test]
    fn samples_come_back_in_order_and_a_cut_file_up_to_its_last_whole_chunk() {
        let dir = std::env::temp_dir().join(format!("conav-mcap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.mcap");
        let mut log = McapLog::create(&path, true).unwrap();
        let cloud = encode_cloud(&PointCloud {
            stamp: 3.25,
            points: vec![CloudPoint {
                x: 1.0,
                y: 2.0,
                z: 0.5,
                t: 0.01,
                ring: 4,
                intensity: 9,
            }],
            ..PointCloud::default()
        });
        for k in 0..200u32 {
            log.sample(
                "conav/c1/state/odom",
                &Odometry::encoding(),
                &odom(k),
                (1_000 + u64::from(k), None),
            )
            .unwrap();
            if k % 50 == 0 {
                log.sample(
                    "conav/c1/sensor/cloud",
                    conav_protocol::cloud::CLOUD_ENCODING,
                    &cloud,
                    (1_000 + u64::from(k), None),
                )
                .unwrap();
                // Close a chunk, as the clock would.
                log.flushed = Instant::now() - FLUSH_EVERY;
                log.maybe_flush().unwrap();
            }
        }
        assert_eq!(log.finish().unwrap(), 208);
        let back = read(&path).unwrap();
        assert!(back.damage.is_none());
        let odoms: Vec<_> = back
            .entries
            .iter()
            .filter(|e| e.topic.ends_with("odom"))
            .collect();
        assert_eq!(odoms.len(), 200);
        for (k, e) in odoms.iter().enumerate() {
            assert_eq!(e.data, odom(k as u32));
            assert_eq!(e.encoding, Odometry::encoding());
            assert_eq!(e.source, "zenoh");
        }
        let view = back
            .entries
            .iter()
            .find(|e| e.source == "foxglove")
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&view.data).unwrap();
        assert_eq!(v["point_stride"], 20);
        assert_eq!(v["timestamp"]["sec"], 3);
        assert!(back.recording().unwrap().is_none());

        // Cut in the middle of the last chunk: what came before it is all there.
        let bytes = std::fs::read(&path).unwrap();
        // (Within a chunk cut short, the records before the cut are read too.)
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let last = summary.chunk_indexes.last().unwrap();
        let at = (last.chunk_start_offset + last.chunk_length / 2) as usize;
        let cut = read_bytes(&bytes[..at]).unwrap();
        assert!(cut.damage.is_some());
        let n = cut
            .entries
            .iter()
            .filter(|e| e.topic.ends_with("odom"))
            .count();
        assert!((151..200).contains(&n), "{n} odometry messages survived");
        for (k, e) in cut
            .entries
            .iter()
            .filter(|e| e.topic.ends_with("odom"))
            .enumerate()
        {
            assert_eq!(e.data, odom(k as u32));
        }
        // Any cut, anywhere: messages or an error, never a panic.
        for n in (0..bytes.len()).step_by(97) {
            let _ = read_bytes(&bytes[..n]);
        }
        assert!(read_bytes(b"not an mcap file").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
