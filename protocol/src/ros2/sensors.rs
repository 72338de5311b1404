//! Other robots' messages as a bag holds them: a planar laser's `sensor_msgs/LaserScan`, a
//! 3D LiDAR's `sensor_msgs/PointCloud2` (the velodyne, ouster and hesai drivers' fields),
//! `velodyne_msgs/VelodyneScan` (raw VLP-16 packets), `nav_msgs/Odometry` and
//! `tf2_msgs/TFMessage`. Read into the chair's own types; every failure names the field.

use super::cdr::CdrReader;
use super::msgs::{
    read_header, read_pose, Header, Transform, LASER_SCAN, ODOMETRY, POINT_CLOUD2, TF_MESSAGE,
};
use crate::{CloudPoint, DecodeError, Mount, PointCloud, Pose2};

/// A bag's message larger than this many points or bytes is refused rather than held.
pub const MAX_POINTS: usize = 4_000_000;
const MAX_BYTES: usize = 256 << 20;
const MAX_NAME_BYTES: usize = 256;

/// The type name `velodyne_msgs/msg/VelodyneScan` (not one the chair publishes).
pub const VELODYNE_SCAN: &str = "velodyne_msgs/msg/VelodyneScan";
/// A VLP-16 data packet's size (bytes).
pub const VELODYNE_PACKET_BYTES: usize = 1206;

fn bad(schema: &'static str, field: &str, problem: String) -> DecodeError {
    DecodeError::Binary {
        schema,
        field: field.into(),
        problem,
    }
}

/// `sensor_msgs/LaserScan` as sent.
#[derive(Debug, Clone, PartialEq)]
pub struct LaserScanMsg {
    pub header: Header,
    pub angle_min: f32,
    pub angle_max: f32,
    pub angle_increment: f32,
    pub time_increment: f32,
    pub scan_time: f32,
    pub range_min: f32,
    pub range_max: f32,
    pub ranges: Vec<f32>,
    pub intensities: Vec<f32>,
}

pub fn read_laser_scan(payload: &[u8]) -> Result<LaserScanMsg, DecodeError> {
    let schema = LASER_SCAN.name;
    let mut r = CdrReader::new(schema, payload)?;
    let header = read_header(&mut r)?;
    let mut f = |name: &str| r.f32(name);
    let (angle_min, angle_max, angle_increment) =
        (f("angle_min")?, f("angle_max")?, f("angle_increment")?);
    let (time_increment, scan_time) = (f("time_increment")?, f("scan_time")?);
    let (range_min, range_max) = (f("range_min")?, f("range_max")?);
    for (name, v) in [
        ("angle_min", angle_min),
        ("angle_increment", angle_increment),
        ("time_increment", time_increment),
        ("range_min", range_min),
        ("range_max", range_max),
    ] {
        if !v.is_finite() {
            return Err(bad(schema, name, format!("{v} is not finite")));
        }
    }
    let ranges = r.f32_seq("ranges", MAX_POINTS)?;
    let intensities = r.f32_seq("intensities", MAX_POINTS)?;
    if !intensities.is_empty() && intensities.len() != ranges.len() {
        return Err(bad(
            schema,
            "intensities",
            format!(
                "{} intensities for {} ranges",
                intensities.len(),
                ranges.len()
            ),
        ));
    }
    Ok(LaserScanMsg {
        header,
        angle_min,
        angle_max,
        angle_increment,
        time_increment,
        scan_time,
        range_min,
        range_max,
        ranges,
        intensities,
    })
}

impl LaserScanMsg {
    /// The returns as a one-ring cloud in the laser's frame, at `mount` on the chair: a
    /// range outside [range_min, range_max] (or not finite) is no return. Each beam fires
    /// `time_increment` after the one before (none: all at the stamp).
    pub fn to_cloud(&self, mount: Mount) -> PointCloud {
        let (a0, da) = (f64::from(self.angle_min), f64::from(self.angle_increment));
        let points = self
            .ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite() && (self.range_min..=self.range_max).contains(*r))
            .map(|(i, r)| {
                let (s, c) = (a0 + i as f64 * da).sin_cos();
                let r = f64::from(*r);
                CloudPoint {
                    x: (r * c) as f32,
                    y: (r * s) as f32,
                    z: 0.0,
                    t: i as f32 * self.time_increment,
                    ring: 0,
                    intensity: self
                        .intensities
                        .get(i)
                        .map_or(0, |v| v.clamp(0.0, 255.0) as u8),
                }
            })
            .collect();
        from_first_firing(self.header.stamp_s, mount, points)
    }
}

/// A cloud whose points' times are made to count from its first firing (a driver may
/// stamp the last and give earlier points negative times).
fn from_first_firing(stamp_s: f64, mount: Mount, mut points: Vec<CloudPoint>) -> PointCloud {
    let first = points.iter().map(|p| p.t).fold(f32::INFINITY, f32::min);
    let first = if first.is_finite() { first } else { 0.0 };
    let mut last: f32 = 0.0;
    for p in &mut points {
        p.t -= first;
        last = last.max(p.t);
    }
    PointCloud {
        stamp: stamp_s + f64::from(first),
        scan_duration_s: last,
        base_from_lidar: mount,
        points,
    }
}

/// `sensor_msgs/PointField` datatypes.
const INT8: u8 = 1;
const UINT8: u8 = 2;
const INT16: u8 = 3;
const UINT16: u8 = 4;
const INT32: u8 = 5;
const UINT32: u8 = 6;
const FLOAT32: u8 = 7;
const FLOAT64: u8 = 8;

fn datatype_size(datatype: u8) -> Option<usize> {
    match datatype {
        INT8 | UINT8 => Some(1),
        INT16 | UINT16 => Some(2),
        INT32 | UINT32 | FLOAT32 => Some(4),
        FLOAT64 => Some(8),
        _ => None,
    }
}

/// `sensor_msgs/PointField`.
#[derive(Debug, Clone, PartialEq)]
pub struct PointField {
    pub name: String,
    pub offset: u32,
    pub datatype: u8,
    pub count: u32,
}

/// `sensor_msgs/PointCloud2` as sent, its data borrowed from the message.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud2Msg<'a> {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub fields: Vec<PointField>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    pub data: &'a [u8],
}

pub fn read_point_cloud2(payload: &[u8]) -> Result<PointCloud2Msg<'_>, DecodeError> {
    let schema = POINT_CLOUD2.name;
    let mut r = CdrReader::new(schema, payload)?;
    let header = read_header(&mut r)?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    let n = r.count("fields", 64)?;
    let mut fields = Vec::with_capacity(n);
    for i in 0..n {
        fields.push(PointField {
            name: r.string(&format!("fields[{i}].name"), MAX_NAME_BYTES)?,
            offset: r.u32(&format!("fields[{i}].offset"))?,
            datatype: r.u8(&format!("fields[{i}].datatype"))?,
            count: r.u32(&format!("fields[{i}].count"))?,
        });
    }
    let is_bigendian = r.u8("is_bigendian")? != 0;
    let point_step = r.u32("point_step")?;
    let row_step = r.u32("row_step")?;
    let data = r.byte_seq("data", MAX_BYTES)?;
    r.u8("is_dense")?;
    Ok(PointCloud2Msg {
        header,
        height,
        width,
        fields,
        is_bigendian,
        point_step,
        row_step,
        data,
    })
}

/// Where one field sits in a point, and how to read it as a number.
#[derive(Debug, Clone, Copy)]
struct Slot {
    offset: usize,
    datatype: u8,
}

impl Slot {
    fn read(self, point: &[u8]) -> f64 {
        let at = |n: usize| point.get(self.offset..self.offset + n);
        let v = match self.datatype {
            INT8 => at(1).map(|b| f64::from(b[0] as i8)),
            UINT8 => at(1).map(|b| f64::from(b[0])),
            INT16 => at(2).map(|b| f64::from(i16::from_le_bytes([b[0], b[1]]))),
            UINT16 => at(2).map(|b| f64::from(u16::from_le_bytes([b[0], b[1]]))),
            INT32 => at(4).map(|b| f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]]))),
            UINT32 => at(4).map(|b| f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))),
            FLOAT32 => at(4).map(|b| f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))),
            FLOAT64 => at(8).map(|b| f64::from_le_bytes(b.try_into().unwrap_or([0; 8]))),
            _ => None,
        };
        v.unwrap_or(f64::NAN)
    }
}

impl PointCloud2Msg<'_> {
    fn slot(&self, names: &[&str]) -> Result<Option<(Slot, &str)>, DecodeError> {
        let Some((i, f)) = self
            .fields
            .iter()
            .enumerate()
            .find(|(_, f)| names.contains(&f.name.as_str()))
        else {
            return Ok(None);
        };
        let size = datatype_size(f.datatype).ok_or_else(|| {
            bad(
                POINT_CLOUD2.name,
                &format!("fields[{i}].datatype"),
                format!("{} is no PointField datatype", f.datatype),
            )
        })?;
        if f.offset as usize + size > self.point_step as usize {
            return Err(bad(
                POINT_CLOUD2.name,
                &format!("fields[{i}].offset"),
                format!(
                    "{} ({}) at {} does not fit a point of {} bytes",
                    f.name, f.datatype, f.offset, self.point_step
                ),
            ));
        }
        let slot = Slot {
            offset: f.offset as usize,
            datatype: f.datatype,
        };
        Ok(Some((slot, f.name.as_str())))
    }

    /// The points (x, y, z required; intensity, ring and the firing time read where the
    /// driver gives them: `time` or `t` in seconds after the stamp, or `t` in nanoseconds
    /// as an unsigned integer (Ouster), or `timestamp` as absolute seconds (Hesai)), in the
    /// sensor's frame at `mount`. Points that are not finite are dropped.
    pub fn to_cloud(&self, mount: Mount) -> Result<PointCloud, DecodeError> {
        let schema = POINT_CLOUD2.name;
        if self.is_bigendian {
            return Err(bad(
                schema,
                "is_bigendian",
                "big-endian points are not read".into(),
            ));
        }
        let n = self.width as usize * self.height as usize;
        if n > MAX_POINTS {
            return Err(bad(
                schema,
                "width",
                format!("{n} points; at most {MAX_POINTS}"),
            ));
        }
        let (step, row) = (self.point_step as usize, self.row_step as usize);
        if step == 0 || step * self.width as usize > row {
            return Err(bad(
                schema,
                "row_step",
                format!(
                    "{row} bytes a row for {} points of {step} bytes",
                    self.width
                ),
            ));
        }
        if self.data.len() < row * self.height as usize {
            return Err(bad(
                schema,
                "data",
                format!(
                    "{} bytes for {} rows of {row}",
                    self.data.len(),
                    self.height
                ),
            ));
        }
        let need = |name: &str| {
            self.slot(&[name])?.map(|(s, _)| s).ok_or_else(|| {
                let names: Vec<&str> = self.fields.iter().map(|f| f.name.as_str()).collect();
                bad(
                    schema,
                    "fields",
                    format!("no `{name}` field (the fields are {})", names.join(", ")),
                )
            })
        };
        let (x, y, z) = (need("x")?, need("y")?, need("z")?);
        let intensity = self.slot(&["intensity", "reflectivity"])?.map(|(s, _)| s);
        let ring = self.slot(&["ring", "channel"])?.map(|(s, _)| s);
        let time = self.slot(&["time", "t", "timestamp", "offset_time"])?;
        let stamp = self.header.stamp_s;
        let seconds = |slot: Slot, name: &str, point: &[u8]| {
            let v = slot.read(point);
            match (name, slot.datatype) {
                ("timestamp", FLOAT64) => v - stamp,
                (_, FLOAT32 | FLOAT64) => v,
                _ => v * 1e-9,
            }
        };
        let mut points = Vec::with_capacity(n);
        for r in 0..self.height as usize {
            let row_bytes = &self.data[r * row..r * row + row];
            for c in 0..self.width as usize {
                let point = &row_bytes[c * step..c * step + step];
                let (px, py, pz) = (x.read(point), y.read(point), z.read(point));
                if !(px.is_finite() && py.is_finite() && pz.is_finite()) {
                    continue;
                }
                let t = time.map_or(0.0, |(s, name)| seconds(s, name, point));
                points.push(CloudPoint {
                    x: px as f32,
                    y: py as f32,
                    z: pz as f32,
                    t: if t.is_finite() { t as f32 } else { 0.0 },
                    ring: ring.map_or(0, |s| s.read(point).clamp(0.0, 255.0) as u8),
                    intensity: intensity.map_or(0, |s| s.read(point).clamp(0.0, 255.0) as u8),
                });
            }
        }
        Ok(from_first_firing(stamp, mount, points))
    }
}

/// `nav_msgs/Odometry`: its header, child frame and planar pose (the covariances and the
/// twist are read past).
pub fn read_odometry(payload: &[u8]) -> Result<(Header, String, Pose2), DecodeError> {
    let schema = ODOMETRY.name;
    let mut r = CdrReader::new(schema, payload)?;
    let header = read_header(&mut r)?;
    let child = r.string("child_frame_id", MAX_NAME_BYTES)?;
    let pose = read_pose(&mut r, schema, "pose.pose")?;
    r.skip_f64s("pose.covariance", 36)?;
    r.skip_f64s("twist.twist", 6)?;
    r.skip_f64s("twist.covariance", 36)?;
    Ok((header, child, pose))
}

impl Transform {
    /// As a sensor's mount (roll, pitch, yaw of R = Rz·Ry·Rx).
    pub fn mount(&self) -> Mount {
        let [x, y, z, w] = self.rotation;
        let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
        let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        let [tx, ty, tz] = self.translation;
        Mount {
            x: tx as f32,
            y: ty as f32,
            z: tz as f32,
            roll: roll as f32,
            pitch: pitch as f32,
            yaw: yaw as f32,
        }
    }
}

pub fn read_tf_message(payload: &[u8]) -> Result<Vec<Transform>, DecodeError> {
    let schema = TF_MESSAGE.name;
    let mut r = CdrReader::new(schema, payload)?;
    let n = r.count("transforms", 10_000)?;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let h = read_header(&mut r)?;
        let child = r.string(&format!("transforms[{i}].child_frame_id"), MAX_NAME_BYTES)?;
        let mut v = [0.0; 7];
        for (k, slot) in v.iter_mut().enumerate() {
            *slot = r.f64(&format!("transforms[{i}].transform[{k}]"))?;
        }
        let q = [v[3], v[4], v[5], v[6]];
        let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !(0.9..=1.1).contains(&norm) {
            return Err(bad(
                schema,
                &format!("transforms[{i}].transform.rotation"),
                format!("a quaternion of length {norm:.3}, not a rotation"),
            ));
        }
        out.push(Transform {
            stamp_s: h.stamp_s,
            parent: h.frame_id,
            child,
            translation: [v[0], v[1], v[2]],
            rotation: q.map(|c| c / norm),
        });
    }
    Ok(out)
}

/// Each packet's stamp (s) and bytes.
pub type VelodynePackets<'a> = Vec<(f64, &'a [u8])>;

/// `velodyne_msgs/VelodyneScan`: its header and each packet's stamp and 1,206 bytes, as
/// the sensor sent them over UDP.
pub fn read_velodyne_scan(payload: &[u8]) -> Result<(Header, VelodynePackets<'_>), DecodeError> {
    let mut r = CdrReader::new(VELODYNE_SCAN, payload)?;
    let header = read_header(&mut r)?;
    let n = r.count("packets", 100_000)?;
    let mut packets = Vec::with_capacity(n);
    for i in 0..n {
        let sec = r.i32(&format!("packets[{i}].stamp.sec"))?;
        let nanosec = r.u32(&format!("packets[{i}].stamp.nanosec"))?;
        let data = r.byte_array(&format!("packets[{i}].data"), VELODYNE_PACKET_BYTES)?;
        packets.push((f64::from(sec) + f64::from(nanosec) * 1e-9, data));
    }
    Ok((header, packets))
}

#[cfg(test)]
mod tests {
    use super::super::cdr::CdrWriter;
    use super::super::msgs;
    use super::*;
    use crate::{Scan, Twist2};

    #[test]
    fn the_chairs_own_scan_reads_back_as_a_one_ring_cloud() {
        let scan = Scan {
            stamp: 12.5,
            frame: "base_link".into(),
            angle_min: -std::f64::consts::FRAC_PI_2,
            angle_increment: std::f64::consts::FRAC_PI_2,
            range_min: 0.1,
            range_max: 30.0,
            ranges: vec![Some(2.0), None, Some(1.0)],
            camera: Vec::new(),
            drops: Vec::new(),
        };
        let m = read_laser_scan(&msgs::laser_scan(&scan, 0.1)).unwrap();
        assert_eq!(m.header.frame_id, "base_link");
        assert_eq!(m.ranges.len(), 3);
        assert!(m.ranges[1].is_infinite(), "no return is +inf");
        let c = m.to_cloud(Mount::default());
        assert_eq!(c.points.len(), 2);
        assert!((c.points[0].y + 2.0).abs() < 1e-6 && c.points[0].x.abs() < 1e-6);
        assert!((c.points[1].y - 1.0).abs() < 1e-6);
        // Stamped at the revolution's middle (it began at 12.5 s and took 0.1 s).
        assert!((c.stamp - 12.55).abs() < 1e-6, "{}", c.stamp);
    }

    #[test]
    fn the_chairs_own_cloud_and_odometry_read_back() {
        let cloud = PointCloud {
            stamp: 3.0,
            scan_duration_s: 0.1,
            base_from_lidar: Mount::default(),
            points: vec![
                CloudPoint {
                    x: 1.0,
                    y: 2.0,
                    z: 0.5,
                    t: 0.05,
                    ring: 7,
                    intensity: 40,
                },
                CloudPoint {
                    x: -1.0,
                    y: 0.0,
                    z: -0.5,
                    t: 0.0,
                    ring: 0,
                    intensity: 200,
                },
            ],
        };
        let payload = msgs::point_cloud2(&cloud, "velodyne");
        let m = read_point_cloud2(&payload).unwrap();
        assert_eq!((m.width, m.height, m.point_step), (2, 1, 22));
        let back = m.to_cloud(Mount::default()).unwrap();
        assert_eq!(back.points.len(), 2);
        assert_eq!(back.points[0].ring, 7);
        assert_eq!(back.points[1].intensity, 200);
        assert!((back.points[0].t - 0.05).abs() < 1e-6 && back.stamp == 3.0);
        let p = Pose2::new(1.0, -2.0, 0.7);
        let odom = msgs::odometry(4.0, "odom", "base_link", &p, &Twist2::new(0.3, 0.1));
        let (h, child, q) = read_odometry(&odom).unwrap();
        assert_eq!((h.frame_id.as_str(), child.as_str()), ("odom", "base_link"));
        assert!((q.x - 1.0).abs() < 1e-12 && (q.theta - 0.7).abs() < 1e-12);
        // Cut short, the error names the field.
        let err = read_odometry(&odom[..odom.len() - 20])
            .unwrap_err()
            .to_string();
        assert!(err.contains("twist.covariance"), "{err}");
    }

    #[test]
    fn a_cloud_whose_fields_do_not_fit_its_points_is_refused_by_field() {
        let cloud = PointCloud {
            stamp: 1.0,
            points: vec![CloudPoint::default(); 3],
            ..PointCloud::default()
        };
        let mut payload = msgs::point_cloud2(&cloud, "velodyne");
        // Find the point step (22) after the fields and make it 8: `z` (at 8) no longer fits.
        let m = read_point_cloud2(&payload).unwrap();
        assert_eq!(m.point_step, 22);
        let at = payload
            .windows(8)
            .rposition(|w| w == [22, 0, 0, 0, 66, 0, 0, 0])
            .expect("point_step, row_step");
        payload[at] = 8;
        let err = read_point_cloud2(&payload)
            .unwrap()
            .to_cloud(Mount::default())
            .unwrap_err()
            .to_string();
        assert!(err.contains("row_step") || err.contains("offset"), "{err}");
    }

    #[test]
    fn a_static_transform_becomes_a_mount_and_velodyne_packets_are_borrowed() {
        let q = msgs::rpy_quaternion(0.0, 0.1, 1.2);
        let t = Transform {
            stamp_s: 0.0,
            parent: "base_link".into(),
            child: "velodyne".into(),
            translation: [0.1, 0.0, 1.1],
            rotation: q,
        };
        let read = read_tf_message(&msgs::tf_message(&[t])).unwrap();
        let m = read[0].mount();
        assert_eq!(
            (read[0].parent.as_str(), read[0].child.as_str()),
            ("base_link", "velodyne")
        );
        assert!((m.pitch - 0.1).abs() < 1e-6 && (m.yaw - 1.2).abs() < 1e-6 && m.roll.abs() < 1e-6);
        assert!((m.z - 1.1).abs() < 1e-6);
        // A scan of two packets.
        let mut w = CdrWriter::default();
        w.i32(5).u32(0).string("velodyne").count(2);
        for k in 0..2u8 {
            w.i32(5).u32(1000 * u32::from(k));
            for _ in 0..VELODYNE_PACKET_BYTES {
                w.u8(k);
            }
        }
        let payload = w.finish();
        let (h, packets) = read_velodyne_scan(&payload).unwrap();
        assert_eq!(h.frame_id, "velodyne");
        assert_eq!(packets.len(), 2);
        assert!(packets[1].1.iter().all(|b| *b == 1) && packets[1].1.len() == 1206);
        let err = read_velodyne_scan(&payload[..payload.len() - 1])
            .unwrap_err()
            .to_string();
        assert!(err.contains("packets[1].data"), "{err}");
    }
}
