//! The ROS 2 messages the chair publishes and reads, written and read as CDR by hand from
//! their definitions (common_interfaces as of Jazzy; the layouts are unchanged since
//! Humble). Each type carries its RIHS01 hash, the one rmw_zenoh puts in its key
//! expressions; the tests check the hashes and the bytes against a stock implementation.

use super::cdr::{CdrReader, CdrWriter};
use crate::cloud::PointCloud;
use crate::grid::OccupancyGrid;
use crate::messages::{Mode, SafetyState, Scan, Status};
use crate::{DecodeError, Pose2, Twist2};

/// A ROS 2 message type: its name and the RIHS01 hash of its type description.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RosType {
    /// `pkg/msg/Name`.
    pub name: &'static str,
    /// `RIHS01_` and 64 hex digits.
    pub hash: &'static str,
}

impl RosType {
    /// The name as rmw_zenoh writes it in keys: `pkg::msg::dds_::Name_`.
    pub fn dds_name(&self) -> String {
        let mut parts = self.name.split('/');
        let (pkg, kind, name) = (
            parts.next().unwrap_or_default(),
            parts.next().unwrap_or_default(),
            parts.next().unwrap_or_default(),
        );
        format!("{pkg}::{kind}::dds_::{name}_")
    }
}

macro_rules! ros_types {
    ($($id:ident = $name:literal, $hash:literal;)*) => {
        $(pub const $id: RosType = RosType { name: $name, hash: $hash };)*
        /// Every type this module writes or reads.
        pub const ALL: &[RosType] = &[$($id),*];
    };
}

ros_types! {
    ODOMETRY = "nav_msgs/msg/Odometry",
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0";
    TF_MESSAGE = "tf2_msgs/msg/TFMessage",
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087";
    OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid",
        "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7";
    LASER_SCAN = "sensor_msgs/msg/LaserScan",
        "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828";
    POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2",
        "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5";
    PATH = "nav_msgs/msg/Path",
        "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b";
    POSE_STAMPED = "geometry_msgs/msg/PoseStamped",
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8";
    POSE_WITH_COVARIANCE_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped",
        "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e";
    TWIST = "geometry_msgs/msg/Twist",
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a";
    DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray",
        "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e";
    CLOCK = "rosgraph_msgs/msg/Clock",
        "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564";
}

/// The longest `frame_id` read from outside (bytes).
pub const MAX_FRAME_ID_BYTES: usize = 256;

/// `builtin_interfaces/Time` from seconds (negative and non-finite stamps give 0).
fn time(w: &mut CdrWriter, stamp_s: f64) {
    let s = if stamp_s.is_finite() {
        stamp_s.max(0.0)
    } else {
        0.0
    };
    let sec = s.floor().min(f64::from(i32::MAX));
    let nanosec = (((s - sec) * 1e9).round() as u32).min(999_999_999);
    w.i32(sec as i32).u32(nanosec);
}

fn header(w: &mut CdrWriter, stamp_s: f64, frame: &str) {
    time(w, stamp_s);
    w.string(frame);
}

/// A rotation about z as a quaternion (x, y, z, w).
pub fn yaw_quaternion(yaw: f64) -> [f64; 4] {
    let (s, c) = (0.5 * yaw).sin_cos();
    [0.0, 0.0, s, c]
}

/// The unit quaternion (x, y, z, w) of a roll–pitch–yaw rotation (Z·Y·X).
pub fn rpy_quaternion(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let (sr, cr) = (0.5 * roll).sin_cos();
    let (sp, cp) = (0.5 * pitch).sin_cos();
    let (sy, cy) = (0.5 * yaw).sin_cos();
    [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
}

fn pose(w: &mut CdrWriter, p: &Pose2) {
    w.f64(p.x).f64(p.y).f64(0.0);
    for q in yaw_quaternion(p.theta) {
        w.f64(q);
    }
}

/// A 6 × 6 covariance, all zero: the chair does not estimate it.
fn zero_covariance(w: &mut CdrWriter) {
    for _ in 0..36 {
        w.f64(0.0);
    }
}

/// `nav_msgs/Odometry`: the pose in `frame` (odom) of `child` (base_link), the twist in
/// `child`. The covariances are zero: the odometry does not estimate them.
pub fn odometry(stamp_s: f64, frame: &str, child: &str, p: &Pose2, t: &Twist2) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(720);
    header(&mut w, stamp_s, frame);
    w.string(child);
    pose(&mut w, p);
    zero_covariance(&mut w);
    w.f64(t.v).f64(0.0).f64(0.0).f64(0.0).f64(0.0).f64(t.w);
    zero_covariance(&mut w);
    w.finish()
}

/// One `geometry_msgs/TransformStamped`.
#[derive(Debug, Clone, PartialEq)]
pub struct Transform {
    pub stamp_s: f64,
    pub parent: String,
    pub child: String,
    pub translation: [f64; 3],
    /// x, y, z, w.
    pub rotation: [f64; 4],
}

impl Transform {
    /// A planar transform: `pose` of `child` in `parent`.
    pub fn planar(stamp_s: f64, parent: &str, child: &str, p: &Pose2) -> Self {
        Self {
            stamp_s,
            parent: parent.into(),
            child: child.into(),
            translation: [p.x, p.y, 0.0],
            rotation: yaw_quaternion(p.theta),
        }
    }
}

/// `tf2_msgs/TFMessage`.
pub fn tf_message(transforms: &[Transform]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(96 * transforms.len() + 8);
    w.count(transforms.len());
    for t in transforms {
        header(&mut w, t.stamp_s, &t.parent);
        w.string(&t.child);
        for v in t.translation.iter().chain(&t.rotation) {
            w.f64(*v);
        }
    }
    w.finish()
}

/// `nav_msgs/OccupancyGrid` in `frame`: free 0, occupied 100, unknown -1 (the grid's 255),
/// rows from the origin's cell, as the grid stores them.
pub fn occupancy_grid(grid: &OccupancyGrid, frame: &str) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(grid.cells.len() + 128);
    header(&mut w, grid.stamp, frame);
    time(&mut w, grid.stamp);
    w.f32(grid.resolution_m).u32(grid.width).u32(grid.height);
    let [x, y, yaw] = grid.origin.map(f64::from);
    pose(&mut w, &Pose2::new(x, y, yaw));
    // The grid's values are 0..=100 and 255, which is -1 as an int8.
    w.bytes(&grid.cells);
    w.finish()
}

/// `sensor_msgs/LaserScan`: a bin with no return is +inf (REP 117). The scan is the robot's
/// projection of a whole revolution, its bins not in firing order: time_increment is 0 (no
/// per-beam timing), and `scan_time_s` the revolution's. With every beam at one time, the
/// stamp is the revolution's middle (`scan.stamp` is its start): no beam is then more than
/// half a revolution from it, which halves the smear a reader that places the whole scan
/// by the chair's pose at the stamp sees while the chair turns.
pub fn laser_scan(scan: &Scan, scan_time_s: f32) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(4 * scan.ranges.len() + 96);
    header(
        &mut w,
        scan.stamp + 0.5 * f64::from(scan_time_s),
        &scan.frame,
    );
    let n = scan.ranges.len().max(1) as f64;
    w.f32(scan.angle_min as f32)
        .f32((scan.angle_min + (n - 1.0) * scan.angle_increment) as f32)
        .f32(scan.angle_increment as f32)
        .f32(0.0)
        .f32(scan_time_s)
        .f32(scan.range_min as f32)
        .f32(scan.range_max as f32);
    let ranges: Vec<f32> = scan
        .ranges
        .iter()
        .map(|r| r.map_or(f32::INFINITY, |r| r as f32))
        .collect();
    w.f32s(&ranges).f32s(&[]);
    w.finish()
}

/// `sensor_msgs/PointField` datatypes.
const FLOAT32: u8 = 7;
const UINT16: u8 = 4;

/// The fields of a cloud as the velodyne driver names them: x, y, z, intensity (float32),
/// ring (uint16), time (float32, after the cloud's stamp), packed in 22 bytes.
pub const CLOUD_FIELDS: [(&str, u32, u8); 6] = [
    ("x", 0, FLOAT32),
    ("y", 4, FLOAT32),
    ("z", 8, FLOAT32),
    ("intensity", 12, FLOAT32),
    ("ring", 16, UINT16),
    ("time", 18, FLOAT32),
];
const CLOUD_POINT_STEP: u32 = 22;

/// `sensor_msgs/PointCloud2` of one revolution in the LiDAR's own `frame`.
pub fn point_cloud2(cloud: &PointCloud, frame: &str) -> Vec<u8> {
    let n = cloud.points.len();
    let mut w = CdrWriter::with_capacity(n * CLOUD_POINT_STEP as usize + 256);
    header(&mut w, cloud.stamp, frame);
    w.u32(1).u32(n as u32);
    w.count(CLOUD_FIELDS.len());
    for (name, offset, datatype) in CLOUD_FIELDS {
        w.string(name).u32(offset).u8(datatype).u32(1);
    }
    w.bool(false)
        .u32(CLOUD_POINT_STEP)
        .u32(CLOUD_POINT_STEP * n as u32);
    let mut data = Vec::with_capacity(n * CLOUD_POINT_STEP as usize);
    for p in &cloud.points {
        for v in [p.x, p.y, p.z, f32::from(p.intensity)] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&u16::from(p.ring).to_le_bytes());
        data.extend_from_slice(&p.t.to_le_bytes());
    }
    w.bytes(&data).bool(true);
    w.finish()
}

/// `nav_msgs/Path` in `frame`, every pose stamped with the path's stamp.
pub fn path(stamp_s: f64, frame: &str, poses: &[Pose2]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(72 * poses.len() + 64);
    header(&mut w, stamp_s, frame);
    w.count(poses.len());
    for p in poses {
        header(&mut w, stamp_s, frame);
        pose(&mut w, p);
    }
    w.finish()
}

/// `rosgraph_msgs/Clock`.
pub fn clock(stamp_s: f64) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(8);
    time(&mut w, stamp_s);
    w.finish()
}

/// `diagnostic_msgs/DiagnosticStatus` levels.
pub const DIAGNOSTIC_OK: u8 = 0;
pub const DIAGNOSTIC_WARN: u8 = 1;
pub const DIAGNOSTIC_ERROR: u8 = 2;

/// `diagnostic_msgs/DiagnosticArray` with one status, `<node>: chair`: its level (an
/// e-stop is an error, a stop or a joystick timeout a warning), what the chair waits for
/// as the message, and mode, e-stop, who drives, safety, goal as key–value pairs.
pub fn diagnostics(status: &Status, node: &str) -> Vec<u8> {
    let level = if status.estop {
        DIAGNOSTIC_ERROR
    } else if status.joystick_timeout || status.safety == SafetyState::Stop {
        DIAGNOSTIC_WARN
    } else {
        DIAGNOSTIC_OK
    };
    let mode = match status.mode {
        Mode::Manual => "manual",
        Mode::Shared => "shared",
        Mode::Autonomous => "autonomous",
    };
    let safety = match status.safety {
        SafetyState::Clear => "clear",
        SafetyState::Slow => "slow",
        SafetyState::Stop => "stop",
    };
    let goal = status.goal.as_ref().map_or_else(
        || "none".to_string(),
        |g| {
            let state = format!("{:?}", g.state).to_lowercase();
            match &g.destination {
                Some(d) => format!("{state}: {d}, {:.1} m to go", g.remaining_m),
                None => format!("{state}: {:.1} m to go", g.remaining_m),
            }
        },
    );
    let values = [
        ("mode", mode.to_string()),
        ("estop", status.estop.to_string()),
        (
            "joystick_owner",
            status.joystick_owner.clone().unwrap_or_default(),
        ),
        ("joystick_timeout", status.joystick_timeout.to_string()),
        ("safety", safety.to_string()),
        ("rider_share", format!("{:.2}", status.rider_share)),
        ("goal", goal),
    ];
    let mut w = CdrWriter::with_capacity(512);
    header(&mut w, status.stamp, "");
    w.count(1);
    w.u8(level)
        .string(&format!("{node}: chair"))
        .string(status.waiting.as_deref().unwrap_or("ok"))
        .string(&status.chair);
    w.count(values.len());
    for (k, v) in values {
        w.string(k).string(&v);
    }
    w.finish()
}

/// A header read from outside.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    pub stamp_s: f64,
    pub frame_id: String,
}

pub(super) fn read_header(r: &mut CdrReader<'_>) -> Result<Header, DecodeError> {
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id", MAX_FRAME_ID_BYTES)?;
    Ok(Header {
        stamp_s: f64::from(sec) + f64::from(nanosec) * 1e-9,
        frame_id,
    })
}

/// A `geometry_msgs/Pose` as a planar pose: its yaw; a quaternion far from unit length
/// is refused.
pub(super) fn read_pose(
    r: &mut CdrReader<'_>,
    schema: &'static str,
    field: &str,
) -> Result<Pose2, DecodeError> {
    let f = |name: &str| format!("{field}.{name}");
    let x = r.f64(&f("position.x"))?;
    let y = r.f64(&f("position.y"))?;
    let _z = r.f64(&f("position.z"))?;
    let qx = r.f64(&f("orientation.x"))?;
    let qy = r.f64(&f("orientation.y"))?;
    let qz = r.f64(&f("orientation.z"))?;
    let qw = r.f64(&f("orientation.w"))?;
    let norm = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
    if !(0.9..=1.1).contains(&norm) {
        return Err(DecodeError::Binary {
            schema,
            field: f("orientation"),
            problem: format!("a quaternion of length {norm:.3}, not a rotation"),
        });
    }
    let theta = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
    Ok(Pose2::new(x, y, theta))
}

/// `geometry_msgs/PoseStamped` (RViz2's "2D Goal Pose").
pub fn read_pose_stamped(payload: &[u8]) -> Result<(Header, Pose2), DecodeError> {
    let mut r = CdrReader::new(POSE_STAMPED.name, payload)?;
    let h = read_header(&mut r)?;
    let p = read_pose(&mut r, POSE_STAMPED.name, "pose")?;
    Ok((h, p))
}

/// `geometry_msgs/PoseWithCovarianceStamped` (RViz2's "2D Pose Estimate"); the
/// covariance is read past.
pub fn read_pose_with_covariance_stamped(payload: &[u8]) -> Result<(Header, Pose2), DecodeError> {
    let schema = POSE_WITH_COVARIANCE_STAMPED.name;
    let mut r = CdrReader::new(schema, payload)?;
    let h = read_header(&mut r)?;
    let p = read_pose(&mut r, schema, "pose.pose")?;
    r.skip_f64s("pose.covariance", 36)?;
    Ok((h, p))
}

/// `geometry_msgs/Twist`: forward speed (linear.x) and turn rate (angular.z); the other
/// four are read and ignored (a wheelchair cannot move sideways).
pub fn read_twist(payload: &[u8]) -> Result<Twist2, DecodeError> {
    let mut r = CdrReader::new(TWIST.name, payload)?;
    let v = r.f64("linear.x")?;
    r.f64("linear.y")?;
    r.f64("linear.z")?;
    r.f64("angular.x")?;
    r.f64("angular.y")?;
    let w = r.f64("angular.z")?;
    Ok(Twist2::new(v, w))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dds_names_are_as_rmw_zenoh_writes_them() {
        assert_eq!(TWIST.dds_name(), "geometry_msgs::msg::dds_::Twist_");
        assert_eq!(TF_MESSAGE.dds_name(), "tf2_msgs::msg::dds_::TFMessage_");
        for t in ALL {
            assert!(t.hash.starts_with("RIHS01_") && t.hash.len() == 71, "{t:?}");
        }
    }

    #[test]
    fn a_pose_read_back_is_the_pose_written() {
        let p = Pose2::new(1.25, -3.5, 2.9);
        let mut w = CdrWriter::default();
        header(&mut w, 12.5, "map");
        pose(&mut w, &p);
        let (h, q) = read_pose_stamped(&w.finish()).unwrap();
        assert_eq!(h.frame_id, "map");
        assert!((h.stamp_s - 12.5).abs() < 1e-9);
        assert!((q.x - p.x).abs() < 1e-12 && (q.y - p.y).abs() < 1e-12);
        assert!((q.theta - p.theta).abs() < 1e-12);
    }

    #[test]
    fn a_twist_reads_forward_and_turn_and_a_bad_quaternion_is_refused() {
        let mut w = CdrWriter::default();
        for v in [0.5, 0.0, 0.0, 0.0, 0.0, -0.3] {
            w.f64(v);
        }
        assert_eq!(read_twist(&w.finish()).unwrap(), Twist2::new(0.5, -0.3));
        let mut w = CdrWriter::default();
        header(&mut w, 1.0, "map");
        for v in [1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0] {
            w.f64(v);
        }
        let e = read_pose_stamped(&w.finish()).unwrap_err();
        assert!(e.to_string().contains("pose.orientation"), "{e}");
    }

    #[test]
    fn stamps_split_into_seconds_and_nanoseconds() {
        let mut w = CdrWriter::default();
        time(&mut w, 3.25);
        let b = w.finish();
        assert_eq!(&b[4..8], &3i32.to_le_bytes());
        assert_eq!(&b[8..12], &250_000_000u32.to_le_bytes());
    }
}
