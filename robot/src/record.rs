//! Record a run's cycle inputs and replay them: the replay reproduces every output.
//!
//! A [`Recording`] is what it takes to rebuild the node (chair, config, map, initial pose)
//! and every [`Inputs`] it was given. Stepping a fresh node through them gives the same
//! [`Outputs`], bit for bit: the node reads no clock, draws no random numbers and solves
//! on an iteration budget. [`fingerprint`] summarises one cycle's outputs so long runs can
//! be compared without keeping them. (A run under a wall-clock `Budget::Deadline`, as on a
//! real chair, replays exactly as long as no solve ran out of time; the replay says where
//! it first differs.)
//!
//! The file form (`.cycles`): the magic `CONAVCYC`, a u16 version (3), then frames of a
//! one-byte tag, a u32 little-endian length and the payload: `H` the header (JSON), `M`
//! the map (`conav.grid.v1`, optional), then per cycle `I` its inputs (JSON, without the
//! cloud and the depth), when a revolution completed `C` its cloud (`conav.cloud.v1`), when
//! a camera frame arrived `D` its depth image (`conav.depth.v1`), and `O` the
//! fingerprint of the outputs the node made (u64 little-endian; optional, but then for
//! every cycle), so a replay can be checked against the run. A reader refuses anything else
//! with an error naming the frame and the offset.

use std::io::{self, Read, Write};

use conav_protocol::{
    decode_cloud, decode_depth, decode_grid, encode_cloud, encode_depth, encode_grid, ChairId,
    OccupancyGrid, Place, Pose2,
};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::config::NodeConfig;
use crate::cycle::{Inputs, Outputs};
use crate::node::Node;
use crate::stages::plan::MapData;

const MAGIC: &[u8; 8] = b"CONAVCYC";
/// 2: the outputs' fingerprint is `crate::fingerprint`'s (1 hashed their `Debug` text with
/// std's hasher, which may change between Rust releases). 3: the header's destinations are
/// places (`{"name", "pose"}`), and the status the outputs hold is `conav.status.v2`, so a
/// version 2 file's fingerprints are of outputs this build no longer makes.
pub const VERSION: u16 = 3;
/// No frame is larger than this (a cloud of 3 million points).
const MAX_FRAME_BYTES: u32 = 64 << 20;

/// What rebuilds the node a run started with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub chair: String,
    pub config: NodeConfig,
    /// Where the chair started in the map (None: not known, and searched for on the map
    /// recorded; or no map; with no map recorded, a node that builds its map as it goes).
    pub initial_pose: Option<Pose2>,
    pub destinations: Vec<Place>,
    /// Where the run came from, for people: scenario, seed, command line.
    pub source: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub header: Header,
    pub map: Option<OccupancyGrid>,
    pub cycles: Vec<Inputs>,
    /// The fingerprint of each cycle's outputs in the recorded run (empty: not recorded).
    pub outputs: Vec<u64>,
}

/// Where a replay first parted from the recorded run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Divergence {
    pub cycle: usize,
    pub stamp: f64,
}

#[derive(Debug, Error)]
pub enum RecordError {
    #[error("cannot read or write the recording: {0}")]
    Io(#[from] io::Error),
    #[error("not a CoNav cycle recording at byte {offset}: {problem}")]
    Format { offset: u64, problem: String },
    #[error("frame {frame} ({tag}) at {at}: {problem}")]
    Frame {
        frame: usize,
        tag: char,
        /// Where in the file: `byte 1234`, or the message of a container format.
        at: String,
        problem: String,
    },
    #[error("the recording names chair {0:?}, which is not a valid chair id")]
    Chair(String),
    #[error("the recording's settings cannot run a node: {0}")]
    Config(String),
}

impl Recording {
    /// A recording of a node built with these arguments, with no cycles yet.
    pub fn new(header: Header, map: Option<OccupancyGrid>) -> Self {
        Self {
            header,
            map,
            cycles: Vec::new(),
            outputs: Vec::new(),
        }
    }

    /// Adds one cycle: its inputs and the fingerprint of the outputs the node made.
    pub fn push(&mut self, mut inputs: Inputs, outputs: u64) {
        // A closure's result is not recorded (a replay solves it again): not kept either.
        inputs.solved_loop = None;
        self.cycles.push(inputs);
        self.outputs.push(outputs);
    }

    /// Replays and compares with the recorded outputs: the first cycle that differs, if any.
    /// Without recorded outputs there is nothing to compare: Ok(None).
    pub fn verify(&self) -> Result<Option<Divergence>, RecordError> {
        if self.outputs.is_empty() {
            return Ok(None);
        }
        let replayed = self.replay()?;
        Ok(replayed
            .iter()
            .zip(&self.outputs)
            .position(|(a, b)| a != b)
            .map(|cycle| Divergence {
                cycle,
                stamp: self.cycles.get(cycle).map_or(f64::NAN, |c| c.now),
            }))
    }

    /// A fresh node, as the recorded one was built.
    pub fn node(&self) -> Result<Node, RecordError> {
        let chair = ChairId::new(&self.header.chair)
            .map_err(|_| RecordError::Chair(self.header.chair.clone()))?;
        self.header.config.validate().map_err(RecordError::Config)?;
        Ok(match (&self.map, self.header.initial_pose) {
            (Some(grid), Some(pose)) => Node::with_map(
                chair,
                self.header.config,
                MapData {
                    grid: grid.clone(),
                    destinations: self.header.destinations.clone(),
                },
                pose,
            ),
            (Some(grid), None) => {
                let mut node = Node::with_map(
                    chair,
                    self.header.config,
                    MapData {
                        grid: grid.clone(),
                        destinations: self.header.destinations.clone(),
                    },
                    Pose2::default(),
                );
                node.position_unknown();
                node
            }
            (None, Some(pose)) => Node::mapping(
                chair,
                self.header.config,
                self.header.destinations.clone(),
                pose,
            ),
            _ => Node::new(chair, self.header.config),
        })
    }

    /// Steps a fresh node through every recorded cycle; the fingerprint of each output.
    pub fn replay(&self) -> Result<Vec<u64>, RecordError> {
        let mut node = self.node()?;
        Ok(self
            .cycles
            .iter()
            .map(|inputs| fingerprint(&node.step(inputs.clone())))
            .collect())
    }

    pub fn write_to(&self, w: impl Write) -> Result<(), RecordError> {
        let mut writer = RecordWriter::new(w, &self.header, self.map.as_ref())?;
        for (k, inputs) in self.cycles.iter().enumerate() {
            writer.write(inputs, self.outputs.get(k).copied())?;
        }
        writer.finish()
    }

    pub fn read_from(mut r: impl Read) -> Result<Self, RecordError> {
        let mut bytes = Vec::new();
        r.read_to_end(&mut bytes)?;
        parse(&bytes)
    }
}

/// One frame of a recording: its tag (`H`, `M`, `I`, `C`, `O`) and payload. The file form
/// lays them end to end; a container (MCAP) stores each as a message of its own.
pub type Frame = (u8, Vec<u8>);

/// The frames that open a recording: the header, then the map if there is one.
pub fn header_frames(
    header: &Header,
    map: Option<&OccupancyGrid>,
) -> Result<Vec<Frame>, RecordError> {
    let mut frames = vec![(b'H', to_json(header)?)];
    if let Some(map) = map {
        frames.push((b'M', encode_grid(map)));
    }
    Ok(frames)
}

/// One cycle's frames: its inputs, its cloud if a revolution completed, and the
/// fingerprint of its outputs when known.
pub fn cycle_frames(inputs: &Inputs, outputs: Option<u64>) -> Result<Vec<Frame>, RecordError> {
    let without_cloud = Inputs {
        cloud: None,
        depth: None,
        ..inputs.clone()
    };
    let mut frames = vec![(b'I', to_json(&without_cloud)?)];
    if let Some(cloud) = &inputs.cloud {
        frames.push((b'C', encode_cloud(cloud)));
    }
    if let Some(depth) = &inputs.depth {
        frames.push((b'D', encode_depth(depth)));
    }
    if let Some(print) = outputs {
        frames.push((b'O', print.to_le_bytes().to_vec()));
    }
    Ok(frames)
}

/// Builds a [`Recording`] frame by frame, checking that each belongs where it comes.
#[derive(Default)]
pub struct Assembler {
    header: Option<Header>,
    map: Option<OccupancyGrid>,
    cycles: Vec<Inputs>,
    outputs: Vec<u64>,
    frames: usize,
}

impl Assembler {
    /// Takes the next frame; `at` says where it was read, for the error.
    pub fn push(
        &mut self,
        tag: u8,
        payload: &[u8],
        at: &dyn Fn() -> String,
    ) -> Result<(), RecordError> {
        let frame = self.frames;
        let bad = |problem: String| RecordError::Frame {
            frame,
            tag: tag as char,
            at: at(),
            problem,
        };
        match (tag, &self.header) {
            (b'H', None) => {
                self.header = Some(
                    serde_json::from_slice::<Header>(payload).map_err(|e| bad(e.to_string()))?,
                )
            }
            (b'H', Some(_)) => return Err(bad("a second header".into())),
            (_, None) => return Err(bad("the header must come first".into())),
            (b'M', _) if self.map.is_none() && self.cycles.is_empty() => {
                self.map = Some(decode_grid(payload).map_err(|e| bad(e.to_string()))?)
            }
            (b'I', _) => self
                .cycles
                .push(serde_json::from_slice(payload).map_err(|e| bad(e.to_string()))?),
            (b'C', _) => {
                let cloud = decode_cloud(payload).map_err(|e| bad(e.to_string()))?;
                let open = self.outputs.len() < self.cycles.len();
                match self.cycles.last_mut() {
                    Some(last) if last.cloud.is_none() && open => last.cloud = Some(cloud),
                    _ => return Err(bad("a cloud without a cycle to belong to".into())),
                }
            }
            (b'D', _) => {
                let depth = decode_depth(payload).map_err(|e| bad(e.to_string()))?;
                let open = self.outputs.len() < self.cycles.len();
                match self.cycles.last_mut() {
                    Some(last) if last.depth.is_none() && open => last.depth = Some(depth),
                    _ => return Err(bad("a depth image without a cycle to belong to".into())),
                }
            }
            (b'O', _) if self.outputs.len() + 1 == self.cycles.len() => {
                let print: [u8; 8] = payload.try_into().map_err(|_| {
                    bad(format!("{} bytes where a fingerprint has 8", payload.len()))
                })?;
                self.outputs.push(u64::from_le_bytes(print));
            }
            _ => return Err(bad("a frame of this kind does not belong here".into())),
        }
        self.frames += 1;
        Ok(())
    }

    /// The recording, once every frame is in; `at` says where the input ended.
    pub fn finish(self, at: &str) -> Result<Recording, RecordError> {
        let format = |problem: String| RecordError::Format {
            offset: 0,
            problem: format!("{problem} (at {at})"),
        };
        let header = self.header.ok_or_else(|| format("no header".into()))?;
        if !self.outputs.is_empty() && self.outputs.len() != self.cycles.len() {
            return Err(format(format!(
                "{} cycles but {} output fingerprints",
                self.cycles.len(),
                self.outputs.len()
            )));
        }
        Ok(Recording {
            header,
            map: self.map,
            cycles: self.cycles,
            outputs: self.outputs,
        })
    }
}

/// Writes a recording cycle by cycle, as a run goes.
pub struct RecordWriter<W: Write> {
    out: W,
}

impl<W: Write> RecordWriter<W> {
    pub fn new(
        mut out: W,
        header: &Header,
        map: Option<&OccupancyGrid>,
    ) -> Result<Self, RecordError> {
        out.write_all(MAGIC)?;
        out.write_all(&VERSION.to_le_bytes())?;
        let mut w = Self { out };
        for (tag, payload) in header_frames(header, map)? {
            w.frame(tag, &payload)?;
        }
        Ok(w)
    }

    /// One cycle's inputs, and the fingerprint of its outputs when known.
    pub fn write(&mut self, inputs: &Inputs, outputs: Option<u64>) -> Result<(), RecordError> {
        for (tag, payload) in cycle_frames(inputs, outputs)? {
            self.frame(tag, &payload)?;
        }
        Ok(())
    }

    pub fn finish(mut self) -> Result<(), RecordError> {
        Ok(self.out.flush()?)
    }

    fn frame(&mut self, tag: u8, payload: &[u8]) -> Result<(), RecordError> {
        let len = u32::try_from(payload.len())
            .ok()
            .filter(|n| *n <= MAX_FRAME_BYTES)
            .ok_or_else(|| RecordError::Format {
                offset: 0,
                problem: format!(
                    "a {} frame of {} bytes is too large",
                    tag as char,
                    payload.len()
                ),
            })?;
        self.out.write_all(&[tag])?;
        self.out.write_all(&len.to_le_bytes())?;
        Ok(self.out.write_all(payload)?)
    }
}

fn to_json(value: &impl Serialize) -> Result<Vec<u8>, RecordError> {
    serde_json::to_vec(value).map_err(|e| RecordError::Io(io::Error::other(e)))
}

/// Whether this build reads cycle frames of format `version`; why not, in words.
pub fn version_readable(version: u16) -> Result<(), String> {
    let why = match version.cmp(&VERSION) {
        std::cmp::Ordering::Equal => return Ok(()),
        std::cmp::Ordering::Less => {
            "an older build recorded it, and this one makes other outputs; record the run again"
        }
        std::cmp::Ordering::Greater => "a newer build recorded it",
    };
    Err(format!(
        "version {version} (this build reads {VERSION}): {why}"
    ))
}

fn parse(bytes: &[u8]) -> Result<Recording, RecordError> {
    let format = |offset: usize, problem: &str| RecordError::Format {
        offset: offset as u64,
        problem: problem.into(),
    };
    if bytes.get(..8) != Some(MAGIC.as_slice()) {
        return Err(format(0, "it does not start with CONAVCYC"));
    }
    let version = bytes
        .get(8..10)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
        .ok_or_else(|| format(8, "the version is missing"))?;
    version_readable(version).map_err(|problem| format(8, &problem))?;
    let mut at = 10usize;
    let mut frames = Assembler::default();
    while at < bytes.len() {
        let start = at;
        let Some(h) = bytes.get(at..at + 5) else {
            return Err(format(at, "a frame header is cut short"));
        };
        let (tag, len) = (h[0], u32::from_le_bytes([h[1], h[2], h[3], h[4]]));
        let here = || format!("byte {start}");
        let bad = |problem: String| RecordError::Frame {
            frame: frames.frames,
            tag: tag as char,
            at: here(),
            problem,
        };
        if len > MAX_FRAME_BYTES {
            return Err(bad(format!("{len} bytes is more than a frame may hold")));
        }
        at += 5;
        let payload = bytes
            .get(at..at + len as usize)
            .ok_or_else(|| bad(format!("{len} bytes announced, {} left", bytes.len() - at)))?;
        at += len as usize;
        frames.push(tag, payload, &here)?;
    }
    frames.finish(&format!("byte {at}"))
}

/// A hash of everything in one cycle's outputs, the same on every machine and toolchain
/// (`crate::fingerprint`): two agree exactly when the outputs are the same bit for bit
/// (NaN payloads aside).
pub fn fingerprint(outputs: &Outputs) -> u64 {
    crate::fingerprint::fingerprint(outputs)
}

#[cfg(test)]
mod tests {
    use conav_protocol::{CloudPoint, Command, PointCloud};

    use super::*;
    use crate::hal::EncoderReading;

    fn sample() -> Recording {
        let mut rec = Recording::new(
            Header {
                chair: "rec".into(),
                config: NodeConfig::default(),
                initial_pose: Some(Pose2::new(1.0, 2.0, 0.5)),
                destinations: vec![Place {
                    name: "end".into(),
                    pose: Pose2::new(5.0, 2.0, 0.0),
                }],
                source: "test".into(),
            },
            Some(OccupancyGrid::new(0.05, 4, 3, [0.0, 0.0, 0.0])),
        );
        for k in 0..10 {
            let now = 0.02 * f64::from(k);
            rec.cycles.push(Inputs {
                now,
                encoders: Some(EncoderReading {
                    stamp: now,
                    left_ticks: 7 * i64::from(k),
                    right_ticks: 7 * i64::from(k) + 1,
                }),
                imu: Vec::new(),
                cloud: (k % 5 == 0).then(|| PointCloud {
                    stamp: now,
                    scan_duration_s: 0.1,
                    points: vec![CloudPoint {
                        x: 1.5,
                        y: -0.25,
                        z: 0.3,
                        t: 0.01,
                        ring: 3,
                        intensity: 40,
                    }],
                    ..PointCloud::default()
                }),
                depth: (k % 3 == 1).then(|| conav_protocol::DepthImage {
                    stamp: now,
                    width: 2,
                    height: 1,
                    intrinsics: conav_protocol::Intrinsics {
                        fx: 1.0,
                        fy: 1.0,
                        cx: 0.5,
                        cy: 0.0,
                    },
                    depth_mm: vec![1200, 0],
                    ..Default::default()
                }),
                commands: vec![Command::joy(0.1 * f64::from(k), -0.3)],
                adopt_loop: (k == 7).then_some(3),
                solved_loop: None,
            });
        }
        rec
    }

    #[test]
    fn the_file_form_round_trips_exactly() {
        let mut rec = sample();
        let mut bytes = Vec::new();
        rec.write_to(&mut bytes).unwrap();
        assert_eq!(Recording::read_from(bytes.as_slice()).unwrap(), rec);
        rec.outputs = rec.replay().unwrap();
        assert_eq!(rec.verify().unwrap(), None);
        let mut bytes = Vec::new();
        rec.write_to(&mut bytes).unwrap();
        let back = Recording::read_from(bytes.as_slice()).unwrap();
        assert_eq!(back, rec);
        // A recorded output that the replay does not reproduce is found, with its cycle.
        let mut tampered = back;
        tampered.outputs[7] ^= 1;
        let d = tampered.verify().unwrap().unwrap();
        assert_eq!((d.cycle, d.stamp), (7, 0.14));
    }

    #[test]
    fn broken_files_are_refused_with_the_place_named() {
        let mut bytes = Vec::new();
        sample().write_to(&mut bytes).unwrap();
        let err = Recording::read_from(&b"NOTCONAV"[..]).unwrap_err();
        assert!(err.to_string().contains("CONAVCYC"), "{err}");
        let cut = Recording::read_from(&bytes[..bytes.len() - 3]).unwrap_err();
        assert!(cut.to_string().contains("announced"), "{cut}");
        let mut junk = bytes.clone();
        junk[15] = b'{' ^ 0x55;
        let err = Recording::read_from(junk.as_slice()).unwrap_err();
        assert!(err.to_string().contains("frame 0 (H)"), "{err}");
        // Every truncation and a flipped byte anywhere: an error or a recording, never a panic.
        for n in 0..bytes.len() {
            let _ = Recording::read_from(&bytes[..n]);
            let mut flipped = bytes.clone();
            flipped[n] ^= 0xff;
            let _ = Recording::read_from(flipped.as_slice());
        }
    }

    #[test]
    fn a_file_of_another_version_is_refused_naming_its_version() {
        let mut bytes = Vec::new();
        sample().write_to(&mut bytes).unwrap();
        bytes[8..10].copy_from_slice(&2u16.to_le_bytes());
        let err = Recording::read_from(bytes.as_slice())
            .unwrap_err()
            .to_string();
        assert!(err.contains("version 2 (this build reads 3)"), "{err}");
        assert!(err.contains("record the run again"), "{err}");
    }
}
