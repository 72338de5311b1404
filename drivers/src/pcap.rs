//! UDP datagrams from a capture file: classic libpcap (µs or ns timestamps, either byte
//! order) and pcapng (section, interface and enhanced/simple packet blocks), over Ethernet
//! (with 802.1Q tags), Linux cooked captures (SLL, SLL2) or raw IP; IPv4 and IPv6.
//! Only what a LiDAR capture needs: every other frame is skipped and counted, and a file
//! that ends mid-record is an error naming where.

use std::io::Read;

/// One UDP datagram and when it was captured.
#[derive(Debug, Clone, PartialEq)]
pub struct Datagram {
    /// Capture time, seconds since the Unix epoch.
    pub time: f64,
    pub src_port: u16,
    pub dst_port: u16,
    pub payload: Vec<u8>,
}

#[derive(Debug, thiserror::Error)]
pub enum PcapError {
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("{path}: not a capture file (its first bytes {magic:08x} are neither libpcap's nor pcapng's)")]
    Magic { path: String, magic: u32 },
    #[error("{path}: the file ends inside a record at byte {offset}")]
    Truncated { path: String, offset: u64 },
    #[error("{path}: a record at byte {offset} says it is {length} bytes, beyond this reader's {MAX_RECORD} byte limit")]
    TooLong {
        path: String,
        offset: u64,
        length: u64,
    },
    #[error(
        "{path}: link type {link} is not one this reader knows (Ethernet, Linux cooked, raw IP)"
    )]
    LinkType { path: String, link: u32 },
    #[error("{path}: a pcapng block at byte {offset} is malformed: {what}")]
    Block {
        path: String,
        offset: u64,
        what: &'static str,
    },
}

/// The longest record taken (a jumbo frame is 9 kB; pcapng blocks have options too).
const MAX_RECORD: u64 = 1 << 20;

enum Format {
    /// Classic: big-endian?, nanosecond timestamps?, link type.
    Classic { big: bool, nanos: bool, link: u32 },
    /// pcapng: big-endian?, each interface's (link type, seconds per tick).
    Ng {
        big: bool,
        interfaces: Vec<(u32, f64)>,
    },
}

/// Reads the datagrams of a capture file, one at a time.
pub struct Reader<R> {
    input: R,
    path: String,
    offset: u64,
    format: Format,
    /// Frames that were not UDP over IP (or were fragments), skipped.
    pub skipped: u64,
}

impl Reader<std::io::BufReader<std::fs::File>> {
    pub fn open(path: &std::path::Path) -> Result<Self, PcapError> {
        let shown = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|error| PcapError::Io {
            path: shown.clone(),
            error,
        })?;
        Self::new(std::io::BufReader::with_capacity(1 << 16, file), shown)
    }
}

impl<R: Read> Reader<R> {
    /// Reads the file's header from `input`; `path` names it in errors.
    pub fn new(input: R, path: String) -> Result<Self, PcapError> {
        let mut reader = Self {
            input,
            path,
            offset: 0,
            format: Format::Ng {
                big: false,
                interfaces: Vec::new(),
            },
            skipped: 0,
        };
        let mut magic = [0u8; 4];
        if !reader.fill(&mut magic)? {
            return Err(reader.truncated());
        }
        let le = u32::from_le_bytes(magic);
        let classic = match le {
            0xa1b2_c3d4 => Some((false, false)),
            0xa1b2_3c4d => Some((false, true)),
            0xd4c3_b2a1 => Some((true, false)),
            0x4d3c_b2a1 => Some((true, true)),
            _ => None,
        };
        if let Some((big, nanos)) = classic {
            let mut rest = [0u8; 20];
            if !reader.fill(&mut rest)? {
                return Err(reader.truncated());
            }
            let link = u32_at(&rest, 16, big) & 0x0fff_ffff;
            check_link(&reader.path, link)?;
            reader.format = Format::Classic { big, nanos, link };
            return Ok(reader);
        }
        if le != 0x0a0d_0d0a {
            return Err(PcapError::Magic {
                path: reader.path,
                magic: u32::from_be_bytes(magic),
            });
        }
        // The section header: its length, then the byte-order magic tells the order.
        let mut head = [0u8; 8];
        if !reader.fill(&mut head)? {
            return Err(reader.truncated());
        }
        let big = byte_order(&head[4..8]).ok_or_else(|| reader.block(0, BYTE_ORDER))?;
        let length = u64::from(u32_at(&head, 0, big));
        reader.skip_block_rest(0, length, 12)?;
        reader.format = Format::Ng {
            big,
            interfaces: Vec::new(),
        };
        Ok(reader)
    }

    /// The next UDP datagram, `None` at the end of the file.
    pub fn next_datagram(&mut self) -> Result<Option<Datagram>, PcapError> {
        loop {
            let Some((time, link, frame)) = self.next_frame()? else {
                return Ok(None);
            };
            match udp(link, &frame) {
                Some((src_port, dst_port, payload)) => {
                    return Ok(Some(Datagram {
                        time,
                        src_port,
                        dst_port,
                        payload: payload.to_vec(),
                    }))
                }
                None => self.skipped += 1,
            }
        }
    }

    /// The next captured frame: its time, link type and bytes.
    fn next_frame(&mut self) -> Result<Option<(f64, u32, Vec<u8>)>, PcapError> {
        let Format::Classic { big, nanos, link } = self.format else {
            return self.next_ng_frame();
        };
        let start = self.offset;
        let mut head = [0u8; 16];
        if !self.fill(&mut head)? {
            return Ok(None);
        }
        let secs = f64::from(u32_at(&head, 0, big));
        let frac = f64::from(u32_at(&head, 4, big)) * if nanos { 1e-9 } else { 1e-6 };
        let length = u64::from(u32_at(&head, 8, big));
        if length > MAX_RECORD {
            return Err(self.too_long(start, length));
        }
        let mut frame = vec![0u8; length as usize];
        if !self.fill(&mut frame)? {
            return Err(self.truncated());
        }
        Ok(Some((secs + frac, link, frame)))
    }

    fn next_ng_frame(&mut self) -> Result<Option<(f64, u32, Vec<u8>)>, PcapError> {
        loop {
            let big = match &self.format {
                Format::Ng { big, .. } => *big,
                Format::Classic { .. } => return Ok(None),
            };
            let start = self.offset;
            let mut head = [0u8; 8];
            if !self.fill(&mut head)? {
                return Ok(None);
            }
            let kind = u32_at(&head, 0, big);
            let length = u64::from(u32_at(&head, 4, big));
            if length < 12 || !length.is_multiple_of(4) {
                return Err(self.block(start, "its length is under 12 or not a multiple of 4"));
            }
            if length > MAX_RECORD {
                return Err(self.too_long(start, length));
            }
            let mut body = vec![0u8; (length - 8) as usize];
            if !self.fill(&mut body)? {
                return Err(self.truncated());
            }
            // The body without the trailing copy of the length.
            let body = &body[..body.len() - 4];
            match kind {
                // A new section: its byte order may differ.
                0x0a0d_0d0a => {
                    let big = body
                        .get(..4)
                        .and_then(byte_order)
                        .ok_or_else(|| self.block(start, BYTE_ORDER))?;
                    self.format = Format::Ng {
                        big,
                        interfaces: Vec::new(),
                    };
                }
                // An interface: its link type, and its timestamp resolution option.
                1 => {
                    if body.len() < 8 {
                        return Err(self.block(start, "an interface block shorter than its fields"));
                    }
                    let link = u32::from(u16_at(body, 0, big));
                    check_link(&self.path, link)?;
                    let tick = resolution(&body[8..], big);
                    if let Format::Ng { interfaces, .. } = &mut self.format {
                        interfaces.push((link, tick));
                    }
                }
                // An enhanced packet: interface, timestamp, captured length, data.
                6 => {
                    if body.len() < 20 {
                        return Err(self.block(start, "a packet block shorter than its fields"));
                    }
                    let iface = u32_at(body, 0, big) as usize;
                    let ticks =
                        (u64::from(u32_at(body, 4, big)) << 32) | u64::from(u32_at(body, 8, big));
                    let captured = u32_at(body, 12, big) as usize;
                    let Some(data) = body.get(20..20usize.saturating_add(captured)) else {
                        return Err(self.block(start, "its captured length runs past the block"));
                    };
                    let Some((link, tick)) = self.interface(iface) else {
                        return Err(
                            self.block(start, "a packet of an interface not described before it")
                        );
                    };
                    return Ok(Some((ticks as f64 * tick, link, data.to_vec())));
                }
                // A simple packet: no timestamp, the first interface.
                3 => {
                    let Some((link, _)) = self.interface(0) else {
                        return Err(self.block(start, "a packet before any interface is described"));
                    };
                    let data = body.get(4..).unwrap_or_default();
                    return Ok(Some((f64::NAN, link, data.to_vec())));
                }
                // Statistics, name resolution, custom blocks: nothing for a LiDAR.
                _ => {}
            }
        }
    }

    fn interface(&self, i: usize) -> Option<(u32, f64)> {
        match &self.format {
            Format::Ng { interfaces, .. } => interfaces.get(i).copied(),
            Format::Classic { .. } => None,
        }
    }

    /// Reads exactly `buf.len()` bytes; false at a clean end of file before the first.
    fn fill(&mut self, buf: &mut [u8]) -> Result<bool, PcapError> {
        let mut got = 0;
        while got < buf.len() {
            match self.input.read(&mut buf[got..]) {
                Ok(0) if got == 0 => return Ok(false),
                Ok(0) => return Err(self.truncated()),
                Ok(n) => {
                    got += n;
                    self.offset += n as u64;
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(error) => {
                    return Err(PcapError::Io {
                        path: self.path.clone(),
                        error,
                    })
                }
            }
        }
        Ok(true)
    }

    fn skip_block_rest(&mut self, start: u64, length: u64, read: u64) -> Result<(), PcapError> {
        if length < read + 4 || !length.is_multiple_of(4) {
            return Err(self.block(start, "its length is too short or not a multiple of 4"));
        }
        if length > MAX_RECORD {
            return Err(self.too_long(start, length));
        }
        let mut rest = vec![0u8; (length - read) as usize];
        if !self.fill(&mut rest)? {
            return Err(self.truncated());
        }
        Ok(())
    }

    fn truncated(&self) -> PcapError {
        PcapError::Truncated {
            path: self.path.clone(),
            offset: self.offset,
        }
    }

    fn too_long(&self, offset: u64, length: u64) -> PcapError {
        PcapError::TooLong {
            path: self.path.clone(),
            offset,
            length,
        }
    }

    fn block(&self, offset: u64, what: &'static str) -> PcapError {
        PcapError::Block {
            path: self.path.clone(),
            offset,
            what,
        }
    }
}

const BYTE_ORDER: &str = "the section header's byte-order magic is neither 1a2b3c4d nor 4d3c2b1a";

/// Big-endian (true) or little (false), from a section header's byte-order magic.
fn byte_order(magic: &[u8]) -> Option<bool> {
    match u32::from_le_bytes(magic.try_into().ok()?) {
        0x1a2b_3c4d => Some(false),
        0x4d3c_2b1a => Some(true),
        _ => None,
    }
}

/// Seconds per timestamp tick, from an interface's options (`if_tsresol`, code 9;
/// microseconds without it).
fn resolution(mut opts: &[u8], big: bool) -> f64 {
    while opts.len() >= 4 {
        let code = u16_at(opts, 0, big);
        let len = usize::from(u16_at(opts, 2, big));
        let padded = (len + 3) & !3;
        if code == 0 || opts.len() < 4 + padded {
            break;
        }
        if code == 9 && len == 1 {
            let r = opts[4];
            return if r & 0x80 == 0 {
                10f64.powi(-i32::from(r))
            } else {
                2f64.powi(-i32::from(r & 0x7f))
            };
        }
        opts = &opts[4 + padded..];
    }
    1e-6
}

fn check_link(path: &str, link: u32) -> Result<(), PcapError> {
    match link {
        1 | 101 | 113 | 228 | 229 | 276 => Ok(()),
        _ => Err(PcapError::LinkType {
            path: path.to_owned(),
            link,
        }),
    }
}

fn u16_at(b: &[u8], i: usize, big: bool) -> u16 {
    let v = [b[i], b[i + 1]];
    if big {
        u16::from_be_bytes(v)
    } else {
        u16::from_le_bytes(v)
    }
}

fn u32_at(b: &[u8], i: usize, big: bool) -> u32 {
    let v = [b[i], b[i + 1], b[i + 2], b[i + 3]];
    if big {
        u32::from_be_bytes(v)
    } else {
        u32::from_le_bytes(v)
    }
}

fn be16(b: &[u8], i: usize) -> Option<u16> {
    Some(u16::from_be_bytes([*b.get(i)?, *b.get(i + 1)?]))
}

/// The UDP ports and payload of a frame, if it is an unfragmented UDP datagram over IP.
fn udp(link: u32, frame: &[u8]) -> Option<(u16, u16, &[u8])> {
    let (ethertype, ip) = match link {
        // Ethernet, with any 802.1Q / 802.1ad tags.
        1 => {
            let mut at = 12;
            let mut ethertype = be16(frame, at)?;
            while ethertype == 0x8100 || ethertype == 0x88a8 {
                at += 4;
                ethertype = be16(frame, at)?;
            }
            (ethertype, frame.get(at + 2..)?)
        }
        // Linux cooked capture v1 (a 16-byte header) and v2 (20 bytes).
        113 => (be16(frame, 14)?, frame.get(16..)?),
        276 => (be16(frame, 0)?, frame.get(20..)?),
        // Raw IP: the version nibble says which.
        _ => (
            if frame.first()? >> 4 == 6 {
                0x86dd
            } else {
                0x0800
            },
            frame,
        ),
    };
    let datagram = match ethertype {
        0x0800 => {
            let ihl = usize::from(ip.first()? & 0x0f) * 4;
            let fragment = be16(ip, 6)? & 0x3fff;
            // More fragments to come, or not the first: not a whole datagram.
            if ip.first()? >> 4 != 4 || *ip.get(9)? != 17 || fragment != 0 || ihl < 20 {
                return None;
            }
            let total = usize::from(be16(ip, 2)?);
            ip.get(ihl..total.min(ip.len()))?
        }
        0x86dd => {
            if *ip.get(6)? != 17 {
                return None;
            }
            let payload = usize::from(be16(ip, 4)?);
            ip.get(40..(40 + payload).min(ip.len()))?
        }
        _ => return None,
    };
    let length = usize::from(be16(datagram, 4)?);
    if length < 8 {
        return None;
    }
    Some((
        be16(datagram, 0)?,
        be16(datagram, 2)?,
        datagram.get(8..length.min(datagram.len()))?,
    ))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// An Ethernet/IPv4/UDP frame to `port` carrying `payload`.
    pub(crate) fn frame(port: u16, payload: &[u8]) -> Vec<u8> {
        let mut f = vec![0u8; 12];
        f.extend_from_slice(&0x0800u16.to_be_bytes());
        let total = (20 + 8 + payload.len()) as u16;
        f.extend_from_slice(&[0x45, 0]);
        f.extend_from_slice(&total.to_be_bytes());
        f.extend_from_slice(&[
            0, 0, 0x40, 0, 64, 17, 0, 0, 192, 168, 1, 201, 255, 255, 255, 255,
        ]);
        f.extend_from_slice(&2368u16.to_be_bytes());
        f.extend_from_slice(&port.to_be_bytes());
        f.extend_from_slice(&((8 + payload.len()) as u16).to_be_bytes());
        f.extend_from_slice(&[0, 0]);
        f.extend_from_slice(payload);
        f
    }

    /// A classic little-endian µs capture of `frames`.
    pub(crate) fn classic(frames: &[(f64, Vec<u8>)]) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(&0xa1b2_c3d4u32.to_le_bytes());
        out.extend_from_slice(&2u16.to_le_bytes());
        out.extend_from_slice(&4u16.to_le_bytes());
        for v in [0u32, 0, 65535, 1] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for (t, f) in frames {
            let us = (t.fract() * 1e6).round() as u32;
            for v in [t.floor() as u32, us, f.len() as u32, f.len() as u32] {
                out.extend_from_slice(&v.to_le_bytes());
            }
            out.extend_from_slice(f);
        }
        out
    }

    fn ng(frames: &[(f64, Vec<u8>)]) -> Vec<u8> {
        fn block(out: &mut Vec<u8>, kind: u32, body: &[u8]) {
            let padded = (body.len() + 3) & !3;
            let len = (12 + padded) as u32;
            out.extend_from_slice(&kind.to_le_bytes());
            out.extend_from_slice(&len.to_le_bytes());
            out.extend_from_slice(body);
            out.resize(out.len() + padded - body.len(), 0);
            out.extend_from_slice(&len.to_le_bytes());
        }
        let mut out = Vec::new();
        let mut shb = 0x1a2b_3c4du32.to_le_bytes().to_vec();
        shb.extend_from_slice(&[1, 0, 0, 0]);
        shb.extend_from_slice(&u64::MAX.to_le_bytes());
        block(&mut out, 0x0a0d_0d0a, &shb);
        // Ethernet, nanosecond ticks (if_tsresol = 9), then the end of options.
        let mut idb = vec![1, 0, 0, 0, 0, 0, 4, 0];
        idb.extend_from_slice(&[9, 0, 1, 0, 9, 0, 0, 0, 0, 0, 0, 0]);
        block(&mut out, 1, &idb);
        for (t, f) in frames {
            let ticks = (t * 1e9).round() as u64;
            let mut epb = Vec::new();
            for v in [
                0u32,
                (ticks >> 32) as u32,
                ticks as u32,
                f.len() as u32,
                f.len() as u32,
            ] {
                epb.extend_from_slice(&v.to_le_bytes());
            }
            epb.extend_from_slice(f);
            block(&mut out, 6, &epb);
        }
        out
    }

    fn read_all(bytes: Vec<u8>) -> Result<Vec<Datagram>, PcapError> {
        let mut r = Reader::new(std::io::Cursor::new(bytes), "test".into())?;
        let mut out = Vec::new();
        while let Some(d) = r.next_datagram()? {
            out.push(d);
        }
        Ok(out)
    }

    #[test]
    fn classic_and_pcapng_give_the_same_datagrams() {
        let frames = vec![(1.5, frame(2368, b"hello")), (2.25, frame(8308, &[7; 40]))];
        for bytes in [classic(&frames), ng(&frames)] {
            let d = read_all(bytes).unwrap();
            assert_eq!(d.len(), 2);
            assert_eq!(
                (d[0].dst_port, d[0].payload.as_slice()),
                (2368, &b"hello"[..])
            );
            assert!((d[1].time - 2.25).abs() < 1e-6);
            assert_eq!(d[1].payload, vec![7; 40]);
        }
    }

    #[test]
    fn a_cut_file_and_a_stranger_are_errors_that_say_so() {
        let mut bytes = classic(&[(1.0, frame(2368, b"hello"))]);
        bytes.truncate(bytes.len() - 3);
        let e = read_all(bytes).unwrap_err();
        assert!(matches!(e, PcapError::Truncated { .. }), "{e}");
        let e = read_all(b"GIF89a..........................".to_vec()).unwrap_err();
        assert!(e.to_string().contains("not a capture file"), "{e}");
        // A frame that is not UDP is skipped and counted.
        let mut arp = frame(2368, b"x");
        arp[12..14].copy_from_slice(&0x0806u16.to_be_bytes());
        let mut r = Reader::new(std::io::Cursor::new(classic(&[(1.0, arp)])), "t".into()).unwrap();
        assert!(r.next_datagram().unwrap().is_none());
        assert_eq!(r.skipped, 1);
    }
}
