//! `sensor/depth`: the binary depth-image layout `conav.depth.v1` (little-endian).
//!
//! ```text
//! header, 64 bytes
//!   0  [u8; 4]  magic "CNDP"
//!   4  u16      version = 1
//!   6  u16      bytes per pixel = 2
//!   8  f64      stamp: the exposure time on the robot's clock (s)
//!  16  u32      width W (pixels)
//!  20  u32      height H (pixels)
//!  24  f32 × 4  intrinsics: fx, fy, cx, cy (pixels; pinhole, no distortion)
//!  40  f32 × 6  base_from_camera: x, y, z (m), roll, pitch, yaw (rad)
//! pixels, W × H × 2 bytes, row by row from the top left
//!   u16 depth in millimetres along the optical axis (z), 0 = no depth
//! ```
//! The message is exactly 64 + 2·W·H bytes; anything else is rejected.
//!
//! Frames: `base_from_camera` places the camera's body frame (x forward, y left, z up, as
//! ROS's `camera_link`; positive pitch looks down). Pixels are in its optical frame
//! (x right, y down, z forward): a pixel (u, v) of depth d is the point
//! ((u − cx)·d/fx, (v − cy)·d/fy, d), i.e. (d, −(u − cx)·d/fx, −(v − cy)·d/fy) in the body
//! frame.

use crate::cloud::{finite32, Mount, Reader};
use crate::DecodeError;

pub const DEPTH_MAGIC: [u8; 4] = *b"CNDP";
pub const DEPTH_VERSION: u16 = 1;
pub const DEPTH_HEADER_BYTES: usize = 64;
/// The Zenoh encoding of a depth image.
pub const DEPTH_ENCODING: &str = "application/octet-stream;conav.depth.v1";
/// The largest image accepted on either side (pixels).
pub const DEPTH_MAX_SIDE: u32 = 4096;

/// Pinhole intrinsics (pixels).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

/// One depth frame of an RGB-D camera.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct DepthImage {
    pub stamp: f64,
    pub width: u32,
    pub height: u32,
    pub intrinsics: Intrinsics,
    pub base_from_camera: Mount,
    /// Depth along the optical axis (mm), row-major; 0 where the camera has none.
    pub depth_mm: Vec<u16>,
}

impl DepthImage {
    /// The depth at pixel (u, v) in metres, if the camera has one there.
    pub fn depth_m(&self, u: u32, v: u32) -> Option<f64> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let d = *self.depth_mm.get((v * self.width + u) as usize)?;
        (d > 0).then(|| f64::from(d) * 1e-3)
    }
}

/// Writes `image` in the `conav.depth.v1` layout.
pub fn encode_depth(image: &DepthImage) -> Vec<u8> {
    let mut out = Vec::with_capacity(DEPTH_HEADER_BYTES + 2 * image.depth_mm.len());
    out.extend_from_slice(&DEPTH_MAGIC);
    out.extend_from_slice(&DEPTH_VERSION.to_le_bytes());
    out.extend_from_slice(&2u16.to_le_bytes());
    out.extend_from_slice(&image.stamp.to_le_bytes());
    out.extend_from_slice(&image.width.to_le_bytes());
    out.extend_from_slice(&image.height.to_le_bytes());
    let k = &image.intrinsics;
    let m = &image.base_from_camera;
    for v in [
        k.fx, k.fy, k.cx, k.cy, m.x, m.y, m.z, m.roll, m.pitch, m.yaw,
    ] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for d in &image.depth_mm {
        out.extend_from_slice(&d.to_le_bytes());
    }
    out
}

fn bad(field: impl Into<String>, problem: impl Into<String>) -> DecodeError {
    DecodeError::Binary {
        schema: "conav.depth.v1",
        field: field.into(),
        problem: problem.into(),
    }
}

/// Parses a `conav.depth.v1` message, checking its length and every value.
pub fn decode_depth(bytes: &[u8]) -> Result<DepthImage, DecodeError> {
    if bytes.len() < DEPTH_HEADER_BYTES {
        return Err(bad(
            "header",
            format!("{} bytes, need {DEPTH_HEADER_BYTES}", bytes.len()),
        ));
    }
    let r = Reader(bytes);
    if r.bytes::<4>(0) != DEPTH_MAGIC {
        return Err(bad("magic", "not \"CNDP\""));
    }
    let version = r.u16(4);
    if version != DEPTH_VERSION {
        return Err(bad(
            "version",
            format!("{version}, this build reads {DEPTH_VERSION}"),
        ));
    }
    if r.u16(6) != 2 {
        return Err(bad("pixel_bytes", format!("{}, expected 2", r.u16(6))));
    }
    let stamp = r.f64(8);
    if !stamp.is_finite() {
        return Err(bad("stamp", format!("must be finite, got {stamp}")));
    }
    let (width, height) = (r.u32(16), r.u32(20));
    for (name, side) in [("width", width), ("height", height)] {
        if side == 0 || side > DEPTH_MAX_SIDE {
            return Err(bad(name, format!("{side}, must be 1 to {DEPTH_MAX_SIDE}")));
        }
    }
    let pixels = width as usize * height as usize;
    if DEPTH_HEADER_BYTES + 2 * pixels != bytes.len() {
        return Err(bad(
            "pixels",
            format!(
                "{width} × {height} pixels do not match a message of {} bytes",
                bytes.len()
            ),
        ));
    }
    let names = [
        "intrinsics.fx",
        "intrinsics.fy",
        "intrinsics.cx",
        "intrinsics.cy",
        "base_from_camera.x",
        "base_from_camera.y",
        "base_from_camera.z",
        "base_from_camera.roll",
        "base_from_camera.pitch",
        "base_from_camera.yaw",
    ];
    let mut v = [0f32; 10];
    for (i, name) in names.iter().enumerate() {
        v[i] = finite32(name, r.f32(24 + 4 * i), bad)?;
    }
    if v[0] <= 0.0 || v[1] <= 0.0 {
        return Err(bad("intrinsics", "focal lengths must be positive"));
    }
    let depth_mm = bytes[DEPTH_HEADER_BYTES..]
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect();
    Ok(DepthImage {
        stamp,
        width,
        height,
        intrinsics: Intrinsics {
            fx: v[0],
            fy: v[1],
            cx: v[2],
            cy: v[3],
        },
        base_from_camera: Mount {
            x: v[4],
            y: v[5],
            z: v[6],
            roll: v[7],
            pitch: v[8],
            yaw: v[9],
        },
        depth_mm,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image() -> DepthImage {
        DepthImage {
            stamp: 12.5,
            width: 3,
            height: 2,
            intrinsics: Intrinsics {
                fx: 235.0,
                fy: 235.0,
                cx: 1.0,
                cy: 0.5,
            },
            base_from_camera: Mount {
                x: 0.3,
                y: -0.3,
                z: 0.75,
                pitch: 0.6,
                ..Mount::default()
            },
            depth_mm: vec![0, 1000, 65535, 2, 3, 4],
        }
    }

    #[test]
    fn round_trip_and_pixel_access() {
        let img = image();
        let bytes = encode_depth(&img);
        assert_eq!(bytes.len(), 64 + 12);
        assert_eq!(decode_depth(&bytes).unwrap(), img);
        assert_eq!(img.depth_m(0, 0), None, "0 is no depth");
        assert_eq!(img.depth_m(1, 0), Some(1.0));
        assert_eq!(img.depth_m(3, 0), None, "outside the image");
    }

    #[test]
    fn damaged_messages_name_what_is_wrong() {
        let bytes = encode_depth(&image());
        let err = |b: &[u8]| decode_depth(b).unwrap_err().to_string();
        assert!(err(&bytes[..10]).contains("header"));
        assert!(err(&bytes[..bytes.len() - 1]).contains("do not match"));
        let mut b = bytes.clone();
        b[0] = b'X';
        assert!(err(&b).contains("magic"));
        let mut b = bytes.clone();
        b[16..20].copy_from_slice(&0u32.to_le_bytes());
        assert!(err(&b).contains("width"));
        let mut b = bytes.clone();
        b[24..28].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(err(&b).contains("intrinsics.fx"));
        let mut b = bytes;
        b[20..24].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(err(&b).contains("height"), "no overflow on a huge size");
    }
}
