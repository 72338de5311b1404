//! The chair's description (`chair.toml`): each device's source and mounting, the wheels,
//! the limits, the map and the Zenoh endpoints. `config/conav-chair.toml` is the CoNav
//! Chair's, every field documented with its default. A field that is wrong or unknown is
//! refused with its line and name.

use std::path::{Path, PathBuf};

use conav_protocol::{Mount, Pose2};
use conav_robot::NodeConfig;
use serde::Deserialize;
use toml::Spanned;

use crate::rosserial::BoardTopics;
use crate::velodyne::Model;
use crate::witmotion::ImuMount;

/// Why a chair file cannot be used: the file, the line, the field and what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {error}")]
    Read { path: String, error: std::io::Error },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}, line {line}: {field}: {message}")]
    Field {
        path: String,
        line: usize,
        field: String,
        message: String,
    },
}

/// Where a device's data comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// Not fitted.
    None,
    /// UDP on this local address (the LiDAR).
    Udp(std::net::IpAddr),
    /// A capture file (the LiDAR), at its recorded pace.
    Pcap(PathBuf),
    /// A serial port and its baud rate.
    Serial { path: String, baud: u32 },
}

impl Source {
    fn parse(text: &str) -> Result<Self, String> {
        let (kind, rest) = text.split_once(':').unwrap_or((text, ""));
        match kind {
            "none" if rest.is_empty() => Ok(Self::None),
            "udp" => rest.parse().map(Self::Udp).map_err(|_| {
                format!("{rest:?} is not an IP address (udp:0.0.0.0 listens on every interface)")
            }),
            "pcap" if !rest.is_empty() => Ok(Self::Pcap(rest.into())),
            "serial" => {
                let (path, baud) = rest.rsplit_once('@').ok_or_else(|| {
                    format!("{text:?} has no baud rate (serial:/dev/ttyUSB0@115200)")
                })?;
                let baud = baud
                    .parse()
                    .ok()
                    .filter(|b| *b > 0)
                    .ok_or_else(|| format!("{baud:?} is not a baud rate"))?;
                if !path.starts_with('/') {
                    return Err(format!("{path:?} is not a device path (/dev/…)"));
                }
                Ok(Self::Serial {
                    path: path.into(),
                    baud,
                })
            }
            _ => Err(format!(
                "{text:?} is none of udp:ADDR, pcap:FILE, serial:/dev/…@BAUD, none"
            )),
        }
    }

    /// As written in the file.
    pub fn describe(&self) -> String {
        match self {
            Self::None => "none".into(),
            Self::Udp(ip) => format!("udp:{ip}"),
            Self::Pcap(p) => format!("pcap:{}", p.display()),
            Self::Serial { path, baud } => format!("serial:{path}@{baud}"),
        }
    }
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountFile {
    #[serde(default)]
    pub x: f32,
    #[serde(default)]
    pub y: f32,
    #[serde(default)]
    pub z: f32,
    #[serde(default)]
    pub roll: f32,
    #[serde(default)]
    pub pitch: f32,
    #[serde(default)]
    pub yaw: f32,
}

impl From<MountFile> for Mount {
    fn from(m: MountFile) -> Self {
        Mount {
            x: m.x,
            y: m.y,
            z: m.z,
            roll: m.roll,
            pitch: m.pitch,
            yaw: m.yaw,
        }
    }
}

fn default_lidar_mount() -> MountFile {
    MountFile {
        x: 0.25,
        y: -0.36,
        z: 0.85,
        roll: 0.0,
        pitch: 0.0,
        yaw: 0.0,
    }
}

fn zero_mount() -> MountFile {
    MountFile {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        roll: 0.0,
        pitch: 0.0,
        yaw: 0.0,
    }
}

fn s(v: &str) -> Spanned<String> {
    Spanned::new(0..0, v.to_owned())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChairSection {
    #[serde(default = "default_id")]
    pub id: Spanned<String>,
    /// The control cycle's rate (Hz).
    #[serde(default = "default_rate")]
    pub rate_hz: Spanned<f64>,
}

fn default_id() -> Spanned<String> {
    s("chair1")
}
fn default_rate() -> Spanned<f64> {
    Spanned::new(0..0, 50.0)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LidarSection {
    #[serde(default = "default_lidar_source")]
    pub source: Spanned<String>,
    /// `vlp16`, or `vlp16-any-product` for firmware that reports another product byte.
    #[serde(default = "default_model")]
    pub model: Spanned<String>,
    #[serde(default = "default_data_port")]
    pub data_port: u16,
    #[serde(default = "default_position_port")]
    pub position_port: u16,
    #[serde(default)]
    pub cut_azimuth_deg: f64,
    #[serde(default = "default_lidar_mount")]
    pub mount: MountFile,
    /// No revolution this long: the chair stops (s).
    #[serde(default = "default_lidar_timeout")]
    pub timeout_s: Spanned<f64>,
}

fn default_lidar_source() -> Spanned<String> {
    s("udp:0.0.0.0")
}
fn default_model() -> Spanned<String> {
    s("vlp16")
}
fn default_data_port() -> u16 {
    crate::velodyne::DATA_PORT
}
fn default_position_port() -> u16 {
    crate::velodyne::POSITION_PORT
}
fn default_lidar_timeout() -> Spanned<f64> {
    Spanned::new(0..0, 0.3)
}

impl Default for LidarSection {
    fn default() -> Self {
        Self {
            source: default_lidar_source(),
            model: default_model(),
            data_port: default_data_port(),
            position_port: default_position_port(),
            cut_azimuth_deg: 0.0,
            mount: default_lidar_mount(),
            timeout_s: default_lidar_timeout(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSection {
    #[serde(default = "default_imu_source")]
    pub source: Spanned<String>,
    /// `base_link` from the IMU's axes (only roll, pitch and yaw are used).
    #[serde(default = "zero_mount")]
    pub mount: MountFile,
    /// Written to the sensor at start only when given (Hz: 0.2 … 200).
    #[serde(default)]
    pub set_rate_hz: Option<f64>,
    /// Written to the sensor at start only when given (it then speaks at that rate).
    #[serde(default)]
    pub set_baud: Option<u32>,
}

fn default_imu_source() -> Spanned<String> {
    s("serial:/dev/ttyUSB0@115200")
}

impl Default for ImuSection {
    fn default() -> Self {
        Self {
            source: default_imu_source(),
            mount: zero_mount(),
            set_rate_hz: None,
            set_baud: None,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoardSection {
    #[serde(default = "default_board_source")]
    pub source: Spanned<String>,
    #[serde(default = "default_cmd")]
    pub command_topic: String,
    #[serde(default = "default_left")]
    pub left_ticks_topic: String,
    #[serde(default = "default_right")]
    pub right_ticks_topic: String,
    /// No message from the board this long: it is lost, the chair stops (s).
    #[serde(default = "default_board_timeout")]
    pub timeout_s: Spanned<f64>,
}

fn default_board_source() -> Spanned<String> {
    s("serial:/dev/ttyACM0@57600")
}
fn default_cmd() -> String {
    BoardTopics::default().command
}
fn default_left() -> String {
    BoardTopics::default().left_ticks
}
fn default_right() -> String {
    BoardTopics::default().right_ticks
}
fn default_board_timeout() -> Spanned<f64> {
    Spanned::new(0..0, 0.2)
}

impl Default for BoardSection {
    fn default() -> Self {
        Self {
            source: default_board_source(),
            command_topic: default_cmd(),
            left_ticks_topic: default_left(),
            right_ticks_topic: default_right(),
            timeout_s: default_board_timeout(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// Only `none`: the ZED needs its vendor's SDK.
    #[serde(default = "none")]
    pub source: Spanned<String>,
}

fn none() -> Spanned<String> {
    s("none")
}

impl Default for CameraSection {
    fn default() -> Self {
        Self { source: none() }
    }
}

/// Optional overrides of the node's drive geometry and limits; what is absent keeps the
/// CoNav Chair's value (`conav_robot::NodeConfig::default()`).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelsSection {
    pub radius_m: Option<f64>,
    pub track_m: Option<f64>,
    pub ticks_per_rev: Option<f64>,
    pub length_m: Option<f64>,
    pub width_m: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsSection {
    pub max_speed_mps: Option<f64>,
    pub max_reverse_mps: Option<f64>,
    pub max_turn_rate_rps: Option<f64>,
    pub max_accel_mps2: Option<f64>,
    pub max_decel_mps2: Option<f64>,
    pub max_turn_accel_rps2: Option<f64>,
    pub deadzone: Option<f64>,
    /// From a command sent to the chair moving (s): the drive's latency.
    pub drive_latency_s: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSection {
    /// The map file (`conav map build` or `conav map survey`); absent: the chair maps as it
    /// drives.
    pub file: Option<PathBuf>,
    /// Where the chair stands at start, in the map (x m, y m, yaw rad); absent: not known,
    /// and searched for on the whole map. A person can set it later from the UI.
    #[serde(default)]
    pub initial_pose: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GamepadSection {
    /// Read a gamepad plugged into the chair's computer (`gilrs`).
    #[serde(default)]
    pub enabled: bool,
    /// Stick deflections below this are at rest.
    #[serde(default = "default_pad_deadzone")]
    pub deadzone: Spanned<f64>,
}

fn default_pad_deadzone() -> Spanned<f64> {
    Spanned::new(0..0, 0.1)
}

impl Default for GamepadSection {
    fn default() -> Self {
        Self {
            enabled: false,
            deadzone: default_pad_deadzone(),
        }
    }
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohSection {
    #[serde(default)]
    pub listen: Vec<String>,
    #[serde(default)]
    pub connect: Vec<String>,
    /// A standard Zenoh JSON5 configuration file (a router, TLS, credentials' user).
    pub config: Option<PathBuf>,
}

/// The whole file, as read.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChairFile {
    #[serde(default = "default_chair")]
    pub chair: ChairSection,
    #[serde(default)]
    pub lidar: LidarSection,
    #[serde(default)]
    pub imu: ImuSection,
    #[serde(default)]
    pub board: BoardSection,
    #[serde(default)]
    pub camera: CameraSection,
    #[serde(default)]
    pub gamepad: GamepadSection,
    #[serde(default)]
    pub wheels: WheelsSection,
    #[serde(default)]
    pub limits: LimitsSection,
    #[serde(default)]
    pub map: MapSection,
    #[serde(default)]
    pub zenoh: ZenohSection,
}

fn default_chair() -> ChairSection {
    ChairSection {
        id: default_id(),
        rate_hz: default_rate(),
    }
}

impl Default for ChairSection {
    fn default() -> Self {
        default_chair()
    }
}

/// The chair, checked: what `conav robot` builds its process from.
#[derive(Debug, Clone)]
pub struct Chair {
    pub path: PathBuf,
    pub id: conav_protocol::ChairId,
    pub node: NodeConfig,
    pub lidar: Source,
    pub lidar_setup: crate::LidarSetup,
    pub imu: Source,
    pub imu_mount: ImuMount,
    pub imu_writes: Vec<[u8; 5]>,
    pub board: Source,
    pub board_topics: BoardTopics,
    pub board_timeout_s: f64,
    /// The gamepad's deadzone, when one is read.
    pub gamepad: Option<f64>,
    pub map: Option<PathBuf>,
    /// Where the chair stands at start on its map; None: not known (searched for).
    pub initial_pose: Option<Pose2>,
    pub zenoh: ZenohSection,
}

impl Chair {
    /// Reads and checks `path`. Relative paths in it are relative to its folder.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            path: path.display().to_string(),
            error,
        })?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let shown = path.display().to_string();
        let file: ChairFile = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: shown.clone(),
            message: e.to_string().trim_end().replace('\n', " "),
        })?;
        let line = |span: std::ops::Range<usize>| {
            text[..span.start.min(text.len())].lines().count().max(1)
        };
        let field =
            |name: &str, span: std::ops::Range<usize>, message: String| ConfigError::Field {
                path: shown.clone(),
                line: line(span),
                field: name.to_owned(),
                message,
            };
        let source = |name: &str, v: &Spanned<String>| {
            Source::parse(v.get_ref()).map_err(|m| field(name, v.span(), m))
        };
        let positive = |name: &str, v: &Spanned<f64>| {
            let x = *v.get_ref();
            if x.is_finite() && x > 0.0 {
                Ok(x)
            } else {
                Err(field(
                    name,
                    v.span(),
                    format!("must be a positive number, got {x}"),
                ))
            }
        };
        let here = path.parent().unwrap_or(Path::new("."));
        let relative = |p: &PathBuf| {
            if p.is_absolute() {
                p.clone()
            } else {
                here.join(p)
            }
        };

        let id = conav_protocol::ChairId::new(file.chair.id.get_ref())
            .map_err(|e| field("chair.id", file.chair.id.span(), e.to_string()))?;
        let rate = positive("chair.rate_hz", &file.chair.rate_hz)?;

        let lidar = match source("lidar.source", &file.lidar.source)? {
            Source::Pcap(p) => Source::Pcap(relative(&p)),
            Source::Serial { .. } => {
                return Err(field(
                    "lidar.source",
                    file.lidar.source.span(),
                    "the VLP-16 speaks UDP: udp:ADDR, pcap:FILE or none".into(),
                ))
            }
            s => s,
        };
        let model = match file.lidar.model.get_ref().as_str() {
            "vlp16" => Model::Vlp16,
            "vlp16-any-product" => Model::Vlp16AnyProduct,
            other => {
                return Err(field(
                    "lidar.model",
                    file.lidar.model.span(),
                    format!("{other:?} is neither vlp16 nor vlp16-any-product"),
                ))
            }
        };
        let lidar_timeout = positive("lidar.timeout_s", &file.lidar.timeout_s)?;
        let serial_only = |name: &str, v: &Spanned<String>| match source(name, v)? {
            s @ (Source::Serial { .. } | Source::None) => Ok(s),
            _ => Err(field(
                name,
                v.span(),
                "expected serial:/dev/…@BAUD or none".into(),
            )),
        };
        let imu = serial_only("imu.source", &file.imu.source)?;
        let imu_writes = crate::witmotion::config_writes(file.imu.set_rate_hz, file.imu.set_baud)
            .map_err(|e| ConfigError::Parse {
            path: shown.clone(),
            message: format!("[imu]: {e}"),
        })?;
        let board = serial_only("board.source", &file.board.source)?;
        let board_timeout = positive("board.timeout_s", &file.board.timeout_s)?;
        if file.camera.source.get_ref() != "none" {
            return Err(field(
                "camera.source",
                file.camera.source.span(),
                "only \"none\": the ZED camera needs its vendor's SDK, which this build does not \
                 have; the chair drives on the LiDAR-only limits"
                    .into(),
            ));
        }

        let pad_deadzone = *file.gamepad.deadzone.get_ref();
        if !(0.0..1.0).contains(&pad_deadzone) {
            return Err(field(
                "gamepad.deadzone",
                file.gamepad.deadzone.span(),
                format!("must be in [0, 1), got {pad_deadzone}"),
            ));
        }
        let mut node = NodeConfig {
            period_s: 1.0 / rate,
            ..NodeConfig::default()
        };
        node.health.lidar_timeout_s = lidar_timeout;
        // No camera this build can read: the LiDAR-only limits from the start.
        node.health.camera_fitted = false;
        node.health.encoder_timeout_s = board_timeout;
        let w = &file.wheels;
        let g = &mut node.geometry;
        for (slot, v) in [
            (&mut g.wheel_radius_m, w.radius_m),
            (&mut g.track_m, w.track_m),
            (&mut g.ticks_per_rev, w.ticks_per_rev),
            (&mut g.length_m, w.length_m),
            (&mut g.width_m, w.width_m),
        ] {
            if let Some(v) = v {
                *slot = v;
            }
        }
        let l = &file.limits;
        let d = &mut node.drive;
        for (slot, v) in [
            (&mut d.max_speed_mps, l.max_speed_mps),
            (&mut d.max_reverse_mps, l.max_reverse_mps),
            (&mut d.max_turn_rate_rps, l.max_turn_rate_rps),
            (&mut d.max_accel_mps2, l.max_accel_mps2),
            (&mut d.max_decel_mps2, l.max_decel_mps2),
            (&mut d.max_turn_accel_rps2, l.max_turn_accel_rps2),
            (&mut d.deadzone, l.deadzone),
            (&mut node.control.actuation_delay_s, l.drive_latency_s),
        ] {
            if let Some(v) = v {
                *slot = v;
            }
        }
        node.validate().map_err(|m| ConfigError::Parse {
            path: shown.clone(),
            message: format!("[wheels] or [limits]: {m}"),
        })?;
        let initial_pose = file
            .map
            .initial_pose
            .map(|[x, y, theta]| Pose2 { x, y, theta });
        if !initial_pose.is_none_or(|p| [p.x, p.y, p.theta].iter().all(|v| v.is_finite())) {
            return Err(ConfigError::Parse {
                path: shown,
                message: "[map] initial_pose: every value must be a number".into(),
            });
        }
        Ok(Self {
            path: path.to_owned(),
            id,
            node,
            lidar,
            lidar_setup: crate::LidarSetup {
                model,
                cut_azimuth_deg: file.lidar.cut_azimuth_deg,
                mount: file.lidar.mount.into(),
                data_port: file.lidar.data_port,
                position_port: file.lidar.position_port,
            },
            imu,
            imu_mount: ImuMount {
                roll: f64::from(file.imu.mount.roll),
                pitch: f64::from(file.imu.mount.pitch),
                yaw: f64::from(file.imu.mount.yaw),
            },
            imu_writes,
            board,
            board_topics: BoardTopics {
                command: file.board.command_topic,
                left_ticks: file.board.left_ticks_topic,
                right_ticks: file.board.right_ticks_topic,
            },
            board_timeout_s: board_timeout,
            gamepad: file.gamepad.enabled.then_some(pad_deadzone),
            map: file.map.file.as_ref().map(relative),
            initial_pose,
            zenoh: file.zenoh,
        })
    }

    /// Starts every device the file names (each on its own thread).
    pub fn start_devices(&self, clock: crate::ChairClock) -> crate::devices::ChairHal {
        use crate::devices::{BoardProtocol, ImuProtocol, LidarDevice, LidarSource};
        let lidar = match &self.lidar {
            Source::Udp(ip) => Some(LidarSource::Udp(*ip)),
            Source::Pcap(p) => Some(LidarSource::Pcap {
                path: p.clone(),
                recorded_pace: true,
            }),
            _ => None,
        }
        .map(|s| LidarDevice::start(s, self.lidar_setup, clock));
        let imu = match &self.imu {
            Source::Serial { path, baud } => Some(crate::serial::SerialDevice::start(
                path,
                *baud,
                ImuProtocol::new(self.imu_mount, self.imu_writes.clone()),
                clock,
            )),
            _ => None,
        };
        let board = match &self.board {
            Source::Serial { path, baud } => Some(crate::serial::SerialDevice::start(
                path,
                *baud,
                BoardProtocol::new(self.board_topics.clone(), self.board_timeout_s),
                clock,
            )),
            _ => None,
        };
        crate::devices::ChairHal {
            clock,
            lidar,
            imu,
            board,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Chair, ConfigError> {
        Chair::parse(text, Path::new("/etc/conav/chair.toml"))
    }

    #[test]
    fn an_empty_file_is_the_conav_chair() {
        let c = parse("").unwrap();
        assert_eq!(c.id.to_string(), "chair1");
        assert_eq!(c.lidar, Source::Udp([0, 0, 0, 0].into()));
        assert_eq!(
            c.board,
            Source::Serial {
                path: "/dev/ttyACM0".into(),
                baud: 57_600
            }
        );
        assert_eq!(c.node.health.lidar_timeout_s, 0.3);
        assert!(!c.node.health.camera_fitted, "the LiDAR-only limits");
        assert!(c.map.is_none());
    }

    #[test]
    fn an_unknown_field_is_refused_with_its_line_and_name() {
        let e = parse("[chair]\nid = \"c2\"\n\n[lidar]\nsorce = \"none\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 5") && e.contains("sorce"), "{e}");
    }

    #[test]
    fn a_wrong_source_names_its_field_and_line() {
        let e = parse("[imu]\nsource = \"serial:/dev/ttyUSB0\"\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 2: imu.source") && e.contains("baud"),
            "{e}"
        );
        let e = parse("[lidar]\nsource = \"udp:nowhere\"\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("lidar.source") && e.contains("IP address"),
            "{e}"
        );
        let e = parse("[camera]\nsource = \"zed\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("SDK"), "{e}");
        let e = parse("[lidar]\ntimeout_s = -1\n").unwrap_err().to_string();
        assert!(e.contains("lidar.timeout_s"), "{e}");
    }

    #[test]
    fn overrides_reach_the_node_and_paths_are_the_files_folders() {
        let c = parse(
            "[wheels]\nradius_m = 0.2\n[limits]\nmax_speed_mps = 0.6\ndrive_latency_s = 0.1\n\
             [map]\nfile = \"maps/floor1.db\"\ninitial_pose = [1.0, 2.0, 0.5]\n\
             [lidar]\nsource = \"pcap:capture.pcap\"\n",
        )
        .unwrap();
        assert_eq!(c.node.geometry.wheel_radius_m, 0.2);
        assert_eq!(c.node.drive.max_speed_mps, 0.6);
        assert_eq!(c.node.control.actuation_delay_s, 0.1);
        assert_eq!(c.map.unwrap(), Path::new("/etc/conav/maps/floor1.db"));
        assert_eq!(c.lidar, Source::Pcap("/etc/conav/capture.pcap".into()));
        assert_eq!(
            c.initial_pose,
            Some(Pose2 {
                x: 1.0,
                y: 2.0,
                theta: 0.5
            })
        );
    }

    #[test]
    fn the_shipped_file_reads() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/conav-chair.toml");
        let c = Chair::load(&path).unwrap();
        assert_eq!(c.id.to_string(), "chair1");
    }
}
