//! OMG CDR, little-endian, as ROS 2 serialises its messages (`CDR_LE`: the 4-byte
//! encapsulation header `00 01 00 00`, then each primitive aligned to its own size counted
//! from the end of that header; strings as a `u32` length that counts a closing NUL;
//! sequences as a `u32` count, then the elements).

use crate::DecodeError;

/// The encapsulation header of a little-endian CDR payload.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Writes one message.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::with_capacity(64)
    }
}

impl CdrWriter {
    pub fn with_capacity(bytes: usize) -> Self {
        let mut buf = Vec::with_capacity(bytes + CDR_LE.len());
        buf.extend_from_slice(&CDR_LE);
        Self { buf }
    }

    fn align(&mut self, size: usize) {
        while !(self.buf.len() - CDR_LE.len()).is_multiple_of(size) {
            self.buf.push(0);
        }
    }

    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.u8(u8::from(v))
    }

    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// A sequence's element count; the caller writes the elements.
    pub fn count(&mut self, n: usize) -> &mut Self {
        self.u32(n as u32)
    }

    /// A `uint8[]` or `int8[]` sequence.
    pub fn bytes(&mut self, data: &[u8]) -> &mut Self {
        self.count(data.len());
        self.buf.extend_from_slice(data);
        self
    }

    pub fn f32s(&mut self, values: &[f32]) -> &mut Self {
        self.count(values.len());
        for v in values {
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
        self
    }

    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads one message of type `schema` (its ROS name, for errors); every failure names
/// the field.
#[derive(Debug)]
pub struct CdrReader<'a> {
    schema: &'static str,
    body: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header: little-endian plain CDR only (what rmw_zenoh and
    /// every ROS 2 distribution send).
    pub fn new(schema: &'static str, payload: &'a [u8]) -> Result<Self, DecodeError> {
        let Some((header, body)) = payload.split_first_chunk::<4>() else {
            return Err(Self::err(
                schema,
                "encapsulation",
                format!("{} bytes is shorter than the 4-byte header", payload.len()),
            ));
        };
        if header[..2] != CDR_LE[..2] {
            return Err(Self::err(
                schema,
                "encapsulation",
                format!(
                    "{:02x} {:02x} is not little-endian CDR (00 01)",
                    header[0], header[1]
                ),
            ));
        }
        Ok(Self {
            schema,
            body,
            pos: 0,
        })
    }

    fn err(schema: &'static str, field: &str, problem: String) -> DecodeError {
        DecodeError::Binary {
            schema,
            field: field.into(),
            problem,
        }
    }

    fn take<const N: usize>(&mut self, field: &str) -> Result<[u8; N], DecodeError> {
        let start = self.pos.next_multiple_of(N);
        let bytes = start
            .checked_add(N)
            .and_then(|end| self.body.get(start..end))
            .ok_or_else(|| {
                Self::err(
                    self.schema,
                    field,
                    format!("the message ends at byte {}", self.body.len() + 4),
                )
            })?;
        self.pos = start + N;
        Ok(bytes.try_into().expect("N bytes"))
    }

    pub fn u8(&mut self, field: &str) -> Result<u8, DecodeError> {
        Ok(self.take::<1>(field)?[0])
    }

    pub fn u16(&mut self, field: &str) -> Result<u16, DecodeError> {
        Ok(u16::from_le_bytes(self.take(field)?))
    }

    pub fn u32(&mut self, field: &str) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.take(field)?))
    }

    /// A `float32` as sent: a laser's ranges may be ±inf or NaN (REP 117).
    pub fn f32(&mut self, field: &str) -> Result<f32, DecodeError> {
        Ok(f32::from_le_bytes(self.take(field)?))
    }

    /// `count` elements of `size` bytes from `start` (of the body) do not fit the message.
    fn past_end(&self, field: &str, count: usize, size: usize, start: usize) -> DecodeError {
        Self::err(
            self.schema,
            field,
            format!(
                "{count} × {size} bytes at byte {} run past the message's end ({} bytes)",
                start + CDR_LE.len(),
                self.body.len() + CDR_LE.len()
            ),
        )
    }

    /// A sequence's length, checked against what is left of the message (`size` bytes an
    /// element at least) and against `max`.
    fn length(&mut self, field: &str, size: usize, max: usize) -> Result<usize, DecodeError> {
        let n = self.u32(field)? as usize;
        if n > max {
            return Err(Self::err(
                self.schema,
                field,
                format!("{n} elements; at most {max} allowed"),
            ));
        }
        let start = self.pos.next_multiple_of(size.max(1));
        if n.saturating_mul(size) > self.body.len().saturating_sub(start) {
            return Err(self.past_end(field, n, size, start));
        }
        Ok(n)
    }

    /// A `uint8[]` of at most `max` bytes, borrowed from the message.
    pub fn byte_seq(&mut self, field: &str, max: usize) -> Result<&'a [u8], DecodeError> {
        let n = self.length(field, 1, max)?;
        let body: &'a [u8] = self.body;
        let bytes = &body[self.pos..self.pos + n];
        self.pos += n;
        Ok(bytes)
    }

    /// A `uint8[N]` (fixed length: no count on the wire), borrowed from the message.
    pub fn byte_array(&mut self, field: &str, n: usize) -> Result<&'a [u8], DecodeError> {
        let start = self.pos;
        self.skip(field, 1, n)?;
        let body: &'a [u8] = self.body;
        Ok(&body[start..start + n])
    }

    /// A `float32[]` of at most `max` values.
    pub fn f32_seq(&mut self, field: &str, max: usize) -> Result<Vec<f32>, DecodeError> {
        let n = self.length(field, 4, max)?;
        (0..n).map(|_| self.f32(field)).collect()
    }

    /// A sequence's element count (of structures: no size check beyond `max`).
    pub fn count(&mut self, field: &str, max: usize) -> Result<usize, DecodeError> {
        self.length(field, 0, max)
    }

    pub fn i32(&mut self, field: &str) -> Result<i32, DecodeError> {
        Ok(i32::from_le_bytes(self.take(field)?))
    }

    /// A finite `float64`.
    pub fn f64(&mut self, field: &str) -> Result<f64, DecodeError> {
        let v = f64::from_le_bytes(self.take(field)?);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(Self::err(self.schema, field, format!("{v} is not finite")))
        }
    }

    /// A UTF-8 string of at most `max` bytes.
    pub fn string(&mut self, field: &str, max: usize) -> Result<String, DecodeError> {
        let n = self.u32(field)? as usize;
        if n == 0 || n - 1 > max {
            return Err(Self::err(
                self.schema,
                field,
                format!(
                    "a string of {n} bytes (with its NUL); at most {} allowed",
                    max + 1
                ),
            ));
        }
        let bytes = self.body.get(self.pos..self.pos + n).ok_or_else(|| {
            Self::err(
                self.schema,
                field,
                format!("the message ends inside the string ({n} bytes)"),
            )
        })?;
        self.pos += n;
        let (text, nul) = bytes.split_at(n - 1);
        if nul != [0] {
            return Err(Self::err(self.schema, field, "no closing NUL".into()));
        }
        String::from_utf8(text.to_vec())
            .map_err(|_| Self::err(self.schema, field, "not UTF-8".into()))
    }

    /// Where the next field starts, counted from the payload's first byte (the header's).
    pub fn offset(&self) -> usize {
        self.pos + CDR_LE.len()
    }

    /// The bytes after the current position.
    pub fn remaining(&self) -> usize {
        self.body.len().saturating_sub(self.pos)
    }

    /// Reads past `count` primitives of `size` bytes (aligned to their size).
    pub fn skip(&mut self, field: &str, size: usize, count: usize) -> Result<(), DecodeError> {
        let start = self.pos.next_multiple_of(size.max(1));
        let end = size
            .checked_mul(count)
            .and_then(|n| start.checked_add(n))
            .filter(|end| *end <= self.body.len())
            .ok_or_else(|| self.past_end(field, count, size, start))?;
        self.pos = end;
        Ok(())
    }

    /// Reads past `n` float64s (a covariance).
    pub fn skip_f64s(&mut self, field: &str, n: usize) -> Result<(), DecodeError> {
        for _ in 0..n {
            self.take::<8>(field)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_are_aligned_from_the_end_of_the_header() {
        let mut w = CdrWriter::default();
        w.u8(7).f64(1.5).string("ab").u16(3).f32(2.0);
        let b = w.finish();
        assert_eq!(&b[..4], &CDR_LE);
        assert_eq!(b[4], 7);
        assert_eq!(&b[5..12], &[0; 7], "padding to 8");
        assert_eq!(&b[12..20], &1.5f64.to_le_bytes());
        assert_eq!(&b[20..24], &3u32.to_le_bytes(), "length with the NUL");
        assert_eq!(&b[24..27], b"ab\0");
        assert_eq!(b[27], 0, "padding to 2");
        assert_eq!(&b[28..30], &3u16.to_le_bytes());
        assert_eq!(&b[30..32], &[0, 0]);
        assert_eq!(&b[32..36], &2.0f32.to_le_bytes());

        let mut r = CdrReader::new("test", &b).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.f64("b").unwrap(), 1.5);
        assert_eq!(r.string("c", 10).unwrap(), "ab");
    }

    #[test]
    fn a_short_or_foreign_payload_is_refused_naming_the_field() {
        let e = CdrReader::new("geometry_msgs/msg/Twist", &[0, 1]).unwrap_err();
        assert!(e.to_string().contains("encapsulation"), "{e}");
        let e = CdrReader::new("geometry_msgs/msg/Twist", &[0, 0, 0, 0]).unwrap_err();
        assert!(e.to_string().contains("not little-endian"), "{e}");
        let mut r = CdrReader::new("geometry_msgs/msg/Twist", &[0, 1, 0, 0, 1, 2]).unwrap();
        let e = r.f64("linear.x").unwrap_err();
        assert!(e.to_string().contains("linear.x"), "{e}");
        let mut nan = CdrWriter::default();
        nan.f64(f64::NAN);
        let b = nan.finish();
        let e = CdrReader::new("t", &b).unwrap().f64("x").unwrap_err();
        assert!(e.to_string().contains("not finite"), "{e}");
        let mut long = CdrWriter::default();
        long.u32(u32::MAX);
        let b = long.finish();
        let e = CdrReader::new("t", &b)
            .unwrap()
            .string("frame_id", 64)
            .unwrap_err();
        assert!(e.to_string().contains("frame_id"), "{e}");
    }
}
