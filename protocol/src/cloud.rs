//! `sensor/cloud`: the binary point-cloud layout `conav.cloud.v1` (little-endian).
//!
//! ```text
//! header, 48 bytes
//!   0  [u8; 4]  magic "CNCL"
//!   4  u16      version = 1
//!   6  u16      point stride in bytes = 20
//!   8  f64      stamp: time of the first firing (s)
//!  16  u32      point count N
//!  20  f32      scan duration (s): time from the first to the last firing
//!  24  f32 × 6  base_from_lidar: x, y, z (m), roll, pitch, yaw (rad)
//! points, N × 20 bytes, in the LiDAR's own frame (x forward, y left, z up)
//!   0  f32 x, 4  f32 y, 8  f32 z (m)
//!  12  f32 t: firing time after `stamp` (s)
//!  16  u8  ring: laser index from the lowest beam up (VLP-16: 0 = −15°, 15 = +15°)
//!  17  u8  intensity (0–255)
//!  18  u16 reserved, zero
//! ```
//! The message is exactly 48 + 20·N bytes; anything else is rejected.

use crate::DecodeError;

pub const CLOUD_MAGIC: [u8; 4] = *b"CNCL";
pub const CLOUD_VERSION: u16 = 1;
pub const CLOUD_HEADER_BYTES: usize = 48;
pub const CLOUD_POINT_BYTES: usize = 20;
/// The Zenoh encoding of a cloud.
pub const CLOUD_ENCODING: &str = "application/octet-stream;conav.cloud.v1";

/// A rigid mounting pose of a sensor on the chair: translation (m) and roll, pitch, yaw (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Mount {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub roll: f32,
    pub pitch: f32,
    pub yaw: f32,
}

/// One LiDAR return.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct CloudPoint {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    /// Firing time after the cloud's stamp (s).
    pub t: f32,
    pub ring: u8,
    pub intensity: u8,
}

/// One full LiDAR revolution.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct PointCloud {
    pub stamp: f64,
    pub scan_duration_s: f32,
    pub base_from_lidar: Mount,
    pub points: Vec<CloudPoint>,
}

/// Writes `cloud` in the `conav.cloud.v1` layout.
pub fn encode_cloud(cloud: &PointCloud) -> Vec<u8> {
    let mut out = Vec::with_capacity(CLOUD_HEADER_BYTES + CLOUD_POINT_BYTES * cloud.points.len());
    out.extend_from_slice(&CLOUD_MAGIC);
    out.extend_from_slice(&CLOUD_VERSION.to_le_bytes());
    out.extend_from_slice(&(CLOUD_POINT_BYTES as u16).to_le_bytes());
    out.extend_from_slice(&cloud.stamp.to_le_bytes());
    out.extend_from_slice(&(cloud.points.len() as u32).to_le_bytes());
    out.extend_from_slice(&cloud.scan_duration_s.to_le_bytes());
    let m = &cloud.base_from_lidar;
    for v in [m.x, m.y, m.z, m.roll, m.pitch, m.yaw] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for p in &cloud.points {
        for v in [p.x, p.y, p.z, p.t] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&[p.ring, p.intensity, 0, 0]);
    }
    out
}

/// Little-endian reads at fixed offsets of a slice whose length was checked first.
pub(crate) struct Reader<'a>(pub(crate) &'a [u8]);

impl Reader<'_> {
    pub(crate) fn bytes<const N: usize>(&self, at: usize) -> [u8; N] {
        let mut b = [0u8; N];
        if let Some(s) = self.0.get(at..at + N) {
            b.copy_from_slice(s);
        }
        b
    }
    pub(crate) fn u16(&self, at: usize) -> u16 {
        u16::from_le_bytes(self.bytes(at))
    }
    pub(crate) fn u32(&self, at: usize) -> u32 {
        u32::from_le_bytes(self.bytes(at))
    }
    pub(crate) fn f32(&self, at: usize) -> f32 {
        f32::from_le_bytes(self.bytes(at))
    }
    pub(crate) fn f64(&self, at: usize) -> f64 {
        f64::from_le_bytes(self.bytes(at))
    }
}

fn bad(field: impl Into<String>, problem: impl Into<String>) -> DecodeError {
    DecodeError::Binary {
        schema: "conav.cloud.v1",
        field: field.into(),
        problem: problem.into(),
    }
}

/// `v` if finite, else the error `bad` makes for `field`.
pub(crate) fn finite32(
    field: &str,
    v: f32,
    bad: fn(String, String) -> DecodeError,
) -> Result<f32, DecodeError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(bad(field.to_owned(), format!("must be finite, got {v}")))
    }
}

/// Reads the header of a cloud without its points: (stamp, point count).
pub fn peek_cloud(bytes: &[u8]) -> Result<(f64, u32), DecodeError> {
    if bytes.len() < CLOUD_HEADER_BYTES {
        return Err(bad(
            "header",
            format!("{} bytes, need {CLOUD_HEADER_BYTES}", bytes.len()),
        ));
    }
    let r = Reader(bytes);
    if r.bytes::<4>(0) != CLOUD_MAGIC {
        return Err(bad("magic", "not \"CNCL\""));
    }
    let version = r.u16(4);
    if version != CLOUD_VERSION {
        return Err(bad(
            "version",
            format!("{version}, this build reads {CLOUD_VERSION}"),
        ));
    }
    let stride = usize::from(r.u16(6));
    if stride != CLOUD_POINT_BYTES {
        return Err(bad(
            "stride",
            format!("{stride}, expected {CLOUD_POINT_BYTES}"),
        ));
    }
    let n = r.u32(16);
    let expected = (n as usize)
        .checked_mul(CLOUD_POINT_BYTES)
        .and_then(|b| b.checked_add(CLOUD_HEADER_BYTES));
    if expected != Some(bytes.len()) {
        return Err(bad(
            "count",
            format!("{n} points do not match a message of {} bytes", bytes.len()),
        ));
    }
    let stamp = r.f64(8);
    if !stamp.is_finite() {
        return Err(bad("stamp", format!("must be finite, got {stamp}")));
    }
    Ok((stamp, n))
}

/// Parses a `conav.cloud.v1` message, checking its length and every value.
pub fn decode_cloud(bytes: &[u8]) -> Result<PointCloud, DecodeError> {
    let (stamp, n) = peek_cloud(bytes)?;
    let r = Reader(bytes);
    let scan_duration_s = finite32("scan_duration", r.f32(20), bad)?;
    let mount = ["x", "y", "z", "roll", "pitch", "yaw"]
        .iter()
        .enumerate()
        .map(|(i, name)| finite32(&format!("base_from_lidar.{name}"), r.f32(24 + 4 * i), bad))
        .collect::<Result<Vec<_>, _>>()?;
    let base_from_lidar = Mount {
        x: mount[0],
        y: mount[1],
        z: mount[2],
        roll: mount[3],
        pitch: mount[4],
        yaw: mount[5],
    };
    let mut points = Vec::with_capacity(n as usize);
    for i in 0..n as usize {
        let at = CLOUD_HEADER_BYTES + i * CLOUD_POINT_BYTES;
        let f =
            |k: usize, name: &str| finite32(&format!("points[{i}].{name}"), r.f32(at + 4 * k), bad);
        points.push(CloudPoint {
            x: f(0, "x")?,
            y: f(1, "y")?,
            z: f(2, "z")?,
            t: f(3, "t")?,
            ring: bytes.get(at + 16).copied().unwrap_or(0),
            intensity: bytes.get(at + 17).copied().unwrap_or(0),
        });
    }
    Ok(PointCloud {
        stamp,
        scan_duration_s,
        base_from_lidar,
        points,
    })
}
