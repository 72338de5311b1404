//! The Witmotion IMU (WT901 family) on its serial wire format.
//!
//! The sensor sends 11-byte frames: `0x55`, a type (0x50 time, 0x51 acceleration, 0x52
//! angular rate, 0x53 angles, 0x54 magnetic field, 0x59 quaternion, …), four little-endian
//! `i16`, and a checksum (the low byte of the sum of the first ten). Per the vendor's
//! protocol, acceleration is ±16 g and angular rate ±2000 °/s full scale over ±32768.
//! Each period it sends its frames in a burst; a sample for the node is made at each
//! angular-rate frame, with the latest acceleration, rotated into `base_link` by the IMU's
//! mounting. A bad checksum, a short frame or bytes between frames are skipped and counted,
//! never fatal.
//!
//! Configuration writes are `0xFF 0xAA register low high`: unlock (register 0x69, 0xB588),
//! the output rate (0x03), the baud rate (0x04), save (0x00, 0). They are made only when the
//! chair's config asks for them.

use conav_robot::hal::ImuSample;

const HEADER: u8 = 0x55;
const FRAME: usize = 11;
/// Standard gravity (m/s²), the vendor's g.
const G: f64 = 9.80665;

/// What the parser has seen.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct WitStats {
    pub frames: u64,
    pub bad_checksums: u64,
    /// Bytes dropped while looking for a frame's start.
    pub skipped_bytes: u64,
    /// Frames of a type this driver does not use (magnetic field, pressure, …).
    pub other_frames: u64,
    pub samples: u64,
}

/// The IMU's mounting on the chair: `base_link` from the IMU's axes (roll, pitch, yaw, rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuMount {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

impl ImuMount {
    /// The rotation matrix Rz(yaw)·Ry(pitch)·Rx(roll).
    fn matrix(&self) -> [[f64; 3]; 3] {
        let (sr, cr) = self.roll.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        let (sy, cy) = self.yaw.sin_cos();
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    }
}

fn rotate(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
}

/// The stream parser: bytes in (as the serial port gives them, in any pieces), samples out.
#[derive(Debug, Clone)]
pub struct WitParser {
    rotation: [[f64; 3]; 3],
    pending: Vec<u8>,
    accel: Option<[f64; 3]>,
    /// The latest orientation the sensor reported (roll, pitch, yaw, rad), its own frame.
    pub angles: Option<[f64; 3]>,
    pub stats: WitStats,
}

impl WitParser {
    pub fn new(mount: ImuMount) -> Self {
        Self {
            rotation: mount.matrix(),
            pending: Vec::with_capacity(64),
            accel: None,
            angles: None,
            stats: WitStats::default(),
        }
    }

    /// Takes bytes that arrived at `now` (the chair's clock); appends the samples they
    /// complete to `out`.
    pub fn feed(&mut self, bytes: &[u8], now: f64, out: &mut Vec<ImuSample>) {
        self.pending.extend_from_slice(bytes);
        let mut at = 0;
        while at < self.pending.len() {
            if self.pending[at] != HEADER {
                self.stats.skipped_bytes += 1;
                at += 1;
                continue;
            }
            let Some(frame) = self.pending.get(at..at + FRAME) else {
                break;
            };
            let sum = frame[..10].iter().fold(0u8, |s, b| s.wrapping_add(*b));
            if sum != frame[10] {
                // Not a frame after all (or a corrupted one): look again one byte on.
                self.stats.bad_checksums += 1;
                self.stats.skipped_bytes += 1;
                at += 1;
                continue;
            }
            let frame: [u8; FRAME] = frame.try_into().unwrap_or([0; FRAME]);
            self.frame(&frame, now, out);
            at += FRAME;
        }
        self.pending.drain(..at);
    }

    fn frame(&mut self, frame: &[u8; FRAME], now: f64, out: &mut Vec<ImuSample>) {
        self.stats.frames += 1;
        let v = |i: usize| {
            f64::from(i16::from_le_bytes([frame[2 + 2 * i], frame[3 + 2 * i]])) / 32768.0
        };
        match frame[1] {
            0x51 => self.accel = Some([v(0) * 16.0 * G, v(1) * 16.0 * G, v(2) * 16.0 * G]),
            0x52 => {
                let rate = |i| (v(i) * 2000.0).to_radians();
                let gyro = rotate(&self.rotation, [rate(0), rate(1), rate(2)]);
                // Until the first acceleration frame, the sample waits.
                if let Some(accel) = self.accel {
                    out.push(ImuSample {
                        stamp: now,
                        gyro,
                        accel: rotate(&self.rotation, accel),
                    });
                    self.stats.samples += 1;
                }
            }
            0x53 => self.angles = Some([0, 1, 2].map(|i| (v(i) * 180.0).to_radians())),
            _ => self.stats.other_frames += 1,
        }
    }
}

/// One frame of `kind` with the values `v`, its checksum made: what the sensor sends.
pub fn frame(kind: u8, v: [i16; 4]) -> [u8; FRAME] {
    let mut f = [0u8; FRAME];
    f[0] = HEADER;
    f[1] = kind;
    for (i, x) in v.iter().enumerate() {
        f[2 + 2 * i..4 + 2 * i].copy_from_slice(&x.to_le_bytes());
    }
    f[10] = f[..10].iter().fold(0u8, |s, b| s.wrapping_add(*b));
    f
}

/// The frames a WT901 sends for one sample in its own axes (acceleration, then angular
/// rate), scaled and saturated as the sensor does: what a simulated IMU writes.
pub fn sample_frames(sample: &ImuSample) -> [u8; 2 * FRAME] {
    let scale = |v: f64, full: f64| (v / full * 32768.0).round().clamp(-32768.0, 32767.0) as i16;
    let a = sample.accel.map(|v| scale(v, 16.0 * G));
    let w = sample.gyro.map(|v| scale(v.to_degrees(), 2000.0));
    let mut out = [0u8; 2 * FRAME];
    out[..FRAME].copy_from_slice(&frame(0x51, [a[0], a[1], a[2], 0]));
    out[FRAME..].copy_from_slice(&frame(0x52, [w[0], w[1], w[2], 0]));
    out
}

/// Why a configuration write cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WitConfigError {
    #[error("the IMU's output rate {0} Hz is none of 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100, 200")]
    Rate(f64),
    #[error("the IMU's baud rate {0} is none of 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600")]
    Baud(u32),
}

/// The writes that set the sensor up as asked (none when nothing is asked): unlock, the
/// output rate, the baud rate, save.
pub fn config_writes(
    rate_hz: Option<f64>,
    baud: Option<u32>,
) -> Result<Vec<[u8; 5]>, WitConfigError> {
    const RATES: [(f64, u8); 10] = [
        (0.2, 0x01),
        (0.5, 0x02),
        (1.0, 0x03),
        (2.0, 0x04),
        (5.0, 0x05),
        (10.0, 0x06),
        (20.0, 0x07),
        (50.0, 0x08),
        (100.0, 0x09),
        (200.0, 0x0B),
    ];
    const BAUDS: [(u32, u8); 9] = [
        (4800, 0x01),
        (9600, 0x02),
        (19200, 0x03),
        (38400, 0x04),
        (57600, 0x05),
        (115200, 0x06),
        (230400, 0x07),
        (460800, 0x08),
        (921600, 0x09),
    ];
    let write = |register: u8, value: u16| {
        let [lo, hi] = value.to_le_bytes();
        [0xFF, 0xAA, register, lo, hi]
    };
    let mut writes = Vec::new();
    if rate_hz.is_none() && baud.is_none() {
        return Ok(writes);
    }
    writes.push(write(0x69, 0xB588));
    if let Some(hz) = rate_hz {
        let code = RATES
            .iter()
            .find(|(r, _)| (r - hz).abs() < 1e-9)
            .ok_or(WitConfigError::Rate(hz))?
            .1;
        writes.push(write(0x03, u16::from(code)));
    }
    if let Some(b) = baud {
        let code = BAUDS
            .iter()
            .find(|(r, _)| *r == b)
            .ok_or(WitConfigError::Baud(b))?
            .1;
        writes.push(write(0x04, u16::from(code)));
    }
    writes.push(write(0x00, 0));
    Ok(writes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame of `kind` with values `v`, its checksum right.
    fn frame(kind: u8, v: [i16; 4]) -> Vec<u8> {
        super::frame(kind, v).to_vec()
    }

    #[test]
    fn a_sample_written_as_frames_reads_back_within_the_wire_resolution() {
        let s = ImuSample {
            stamp: 0.0,
            gyro: [0.01, -0.02, 0.7],
            accel: [0.3, -0.1, G],
        };
        let mut p = WitParser::new(ImuMount::default());
        let mut out = Vec::new();
        p.feed(&sample_frames(&s), 2.0, &mut out);
        assert_eq!(out.len(), 1);
        for i in 0..3 {
            assert!((out[0].accel[i] - s.accel[i]).abs() <= 16.0 * G / 65536.0 + 1e-12);
            assert!((out[0].gyro[i] - s.gyro[i]).abs() <= 2000f64.to_radians() / 65536.0 + 1e-12);
        }
    }

    #[test]
    fn frames_are_scaled_into_si_units() {
        let mut p = WitParser::new(ImuMount::default());
        let mut out = Vec::new();
        // 1 g on z; 90 °/s about z.
        let mut bytes = frame(0x51, [0, 0, 2048, 0]);
        bytes.extend(frame(0x52, [0, 0, (90.0 / 2000.0 * 32768.0) as i16, 0]));
        p.feed(&bytes, 1.5, &mut out);
        assert_eq!(out.len(), 1);
        assert!((out[0].accel[2] - G).abs() < 1e-9);
        assert!((out[0].gyro[2] - 90f64.to_radians()).abs() < 1e-3);
        assert_eq!(out[0].stamp, 1.5);
    }

    #[test]
    fn garbage_bad_checksums_and_split_frames_are_skipped_and_counted() {
        let mut p = WitParser::new(ImuMount::default());
        let mut out = Vec::new();
        let mut bytes = vec![0x00, 0x55, 0x13];
        let mut bad = frame(0x51, [1, 2, 3, 4]);
        bad[10] ^= 0xFF;
        bytes.extend(bad);
        bytes.extend(frame(0x51, [0, 0, 2048, 0]));
        bytes.extend(frame(0x54, [1, 2, 3, 4]));
        let gyro = frame(0x52, [100, 0, 0, 0]);
        bytes.extend(&gyro[..5]);
        p.feed(&bytes, 0.0, &mut out);
        assert!(out.is_empty(), "the angular-rate frame is not whole yet");
        p.feed(&gyro[5..], 0.01, &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(p.stats.frames, 3);
        assert_eq!(p.stats.other_frames, 1);
        assert!(p.stats.bad_checksums >= 1);
        assert!(p.stats.skipped_bytes >= 3 + 11);
    }

    #[test]
    fn the_mounting_turns_the_axes_into_base_link() {
        // The IMU turned 90° about z: its x is the chair's y.
        let mut p = WitParser::new(ImuMount {
            yaw: std::f64::consts::FRAC_PI_2,
            ..ImuMount::default()
        });
        let mut out = Vec::new();
        let mut bytes = frame(0x51, [2048, 0, 0, 0]);
        bytes.extend(frame(0x52, [0, 0, 0, 0]));
        p.feed(&bytes, 0.0, &mut out);
        assert!(
            out[0].accel[0].abs() < 1e-9 && (out[0].accel[1] - G).abs() < 1e-9,
            "{:?}",
            out[0]
        );
    }

    proptest::proptest! {
        /// Any bytes, in any pieces: counted or decoded, never a panic, and every sample
        /// finite.
        #[test]
        fn no_bytes_make_the_parser_panic(
            chunks in proptest::collection::vec(proptest::collection::vec(proptest::prelude::any::<u8>(), 0..40), 0..20),
        ) {
            let mut p = WitParser::new(ImuMount::default());
            let mut out = Vec::new();
            for (k, c) in chunks.iter().enumerate() {
                p.feed(c, k as f64, &mut out);
            }
            proptest::prop_assert!(out.iter().all(|s| s.gyro.iter().chain(&s.accel).all(|v| v.is_finite())));
            proptest::prop_assert!(p.pending.len() < FRAME);
        }
    }

    #[test]
    fn configuration_writes_only_when_asked() {
        assert!(config_writes(None, None).unwrap().is_empty());
        let w = config_writes(Some(200.0), Some(115200)).unwrap();
        assert_eq!(
            w,
            vec![
                [0xFF, 0xAA, 0x69, 0x88, 0xB5],
                [0xFF, 0xAA, 0x03, 0x0B, 0x00],
                [0xFF, 0xAA, 0x04, 0x06, 0x00],
                [0xFF, 0xAA, 0x00, 0x00, 0x00],
            ]
        );
        assert_eq!(
            config_writes(Some(125.0), None).unwrap_err(),
            WitConfigError::Rate(125.0)
        );
        assert!(config_writes(None, Some(1234))
            .unwrap_err()
            .to_string()
            .contains("115200"));
    }
}
