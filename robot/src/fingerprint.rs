//! A fingerprint of any serialisable value that stays the same across machines, Rust
//! releases and runs: the value's serde form, fed word by word into a hash written here.
//!
//! Recordings keep one per cycle (`record`), so the hash must never change with the
//! toolchain: std's `DefaultHasher` documents that it may, and formatting the value with
//! `Debug` first (as this replaced) spent most of a recorded cycle writing decimals. Here
//! every number enters as its bits (a float's NaNs as one NaN, so two fingerprints agree
//! exactly when the values are equal bit for bit, NaN payloads aside), strings and bytes as
//! their length and then their little-endian 8-byte words, an `Option` and an enum's
//! variant as a tag word, a sequence or a map as its length. Struct field names are not
//! hashed: a type's fields come in a fixed order.

use std::fmt;

use serde::ser::{self, Serialize};

/// The fingerprint of `value`.
pub fn fingerprint<T: Serialize + ?Sized>(value: &T) -> u64 {
    let mut f = Fingerprinter::default();
    // Only a `Serialize` impl's own error can stop it; what it wrote so far still counts,
    // and the error is folded in so that such a value differs from a whole one.
    if value.serialize(&mut f).is_err() {
        f.word(u64::MAX);
    }
    f.finish()
}

/// The running hash: each word is xor-ed into a rotated state and multiplied by an odd
/// constant (the golden ratio's), then SplitMix64's finaliser spreads the last state.
#[derive(Debug, Clone, Copy, Default)]
pub struct Fingerprinter {
    state: u64,
}

const MUL: u64 = 0x9E37_79B9_7F4A_7C15;
/// The one NaN every NaN is hashed as.
const NAN_BITS: u64 = 0x7FF8_0000_0000_0000;

impl Fingerprinter {
    #[inline]
    pub fn word(&mut self, w: u64) {
        self.state = (self.state.rotate_left(23) ^ w).wrapping_mul(MUL);
    }

    pub fn bytes(&mut self, b: &[u8]) {
        self.word(b.len() as u64);
        let mut chunks = b.chunks_exact(8);
        for c in &mut chunks {
            let mut w = [0u8; 8];
            w.copy_from_slice(c);
            self.word(u64::from_le_bytes(w));
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            let mut w = [0u8; 8];
            w[..rest.len()].copy_from_slice(rest);
            self.word(u64::from_le_bytes(w));
        }
    }

    pub fn finish(&self) -> u64 {
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn float(&mut self, v: f64) {
        self.word(if v.is_nan() { NAN_BITS } else { v.to_bits() });
    }
}

/// What a `Serialize` impl may report (the fingerprinter itself never fails).
#[derive(Debug)]
pub struct Stopped(String);

impl fmt::Display for Stopped {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "the value stopped its own serialisation: {}", self.0)
    }
}

impl std::error::Error for Stopped {}

impl ser::Error for Stopped {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        Stopped(msg.to_string())
    }
}

type Done = Result<(), Stopped>;

macro_rules! as_word {
    ($($method:ident: $t:ty),*) => {$(
        fn $method(self, v: $t) -> Done {
            self.word(v as u64);
            Ok(())
        }
    )*};
}

impl ser::Serializer for &mut Fingerprinter {
    type Ok = ();
    type Error = Stopped;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Self;
    type SerializeTupleVariant = Self;
    type SerializeMap = Self;
    type SerializeStruct = Self;
    type SerializeStructVariant = Self;

    as_word!(serialize_i8: i8, serialize_i16: i16, serialize_i32: i32, serialize_i64: i64,
        serialize_u8: u8, serialize_u16: u16, serialize_u32: u32, serialize_u64: u64);

    fn serialize_bool(self, v: bool) -> Done {
        self.word(u64::from(v));
        Ok(())
    }
    fn serialize_i128(self, v: i128) -> Done {
        self.bytes(&v.to_le_bytes());
        Ok(())
    }
    fn serialize_u128(self, v: u128) -> Done {
        self.bytes(&v.to_le_bytes());
        Ok(())
    }
    fn serialize_f32(self, v: f32) -> Done {
        self.float(f64::from(v));
        Ok(())
    }
    fn serialize_f64(self, v: f64) -> Done {
        self.float(v);
        Ok(())
    }
    fn serialize_char(self, v: char) -> Done {
        self.word(u64::from(v));
        Ok(())
    }
    fn serialize_str(self, v: &str) -> Done {
        self.bytes(v.as_bytes());
        Ok(())
    }
    fn serialize_bytes(self, v: &[u8]) -> Done {
        self.bytes(v);
        Ok(())
    }
    fn serialize_none(self) -> Done {
        self.word(0);
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, value: &T) -> Done {
        self.word(1);
        value.serialize(self)
    }
    fn serialize_unit(self) -> Done {
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Done {
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, index: u32, _: &'static str) -> Done {
        self.word(u64::from(index));
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(self, _: &'static str, value: &T) -> Done {
        value.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        index: u32,
        _: &'static str,
        value: &T,
    ) -> Done {
        self.word(u64::from(index));
        value.serialize(self)
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<Self, Stopped> {
        // A sequence of unknown length is closed by a marker instead (see `end`).
        self.word(len.map_or(u64::MAX, |n| n as u64));
        Ok(self)
    }
    fn serialize_tuple(self, _: usize) -> Result<Self, Stopped> {
        Ok(self)
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Self, Stopped> {
        Ok(self)
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        index: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, Stopped> {
        self.word(u64::from(index));
        Ok(self)
    }
    fn serialize_map(self, len: Option<usize>) -> Result<Self, Stopped> {
        self.word(len.map_or(u64::MAX, |n| n as u64));
        Ok(self)
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, Stopped> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        index: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, Stopped> {
        self.word(u64::from(index));
        Ok(self)
    }
}

/// Every compound form is its parts in order; a closing word where the length was unknown
/// would be ambiguous without it, and costs one word everywhere else.
macro_rules! compound {
    ($($tr:ident :: $method:ident),*) => {$(
        impl ser::$tr for &mut Fingerprinter {
            type Ok = ();
            type Error = Stopped;
            fn $method<T: Serialize + ?Sized>(&mut self, value: &T) -> Done {
                value.serialize(&mut **self)
            }
            fn end(self) -> Done {
                self.word(0xE0D);
                Ok(())
            }
        }
    )*};
}

compound!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field
);

impl ser::SerializeMap for &mut Fingerprinter {
    type Ok = ();
    type Error = Stopped;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Done {
        key.serialize(&mut **self)
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, value: &T) -> Done {
        value.serialize(&mut **self)
    }
    fn end(self) -> Done {
        self.word(0xE0D);
        Ok(())
    }
}

macro_rules! fields {
    ($($tr:ident),*) => {$(
        impl ser::$tr for &mut Fingerprinter {
            type Ok = ();
            type Error = Stopped;
            fn serialize_field<T: Serialize + ?Sized>(&mut self, _: &'static str, value: &T) -> Done {
                value.serialize(&mut **self)
            }
            fn skip_field(&mut self, _: &'static str) -> Done {
                // A skipped field still holds its place.
                self.word(0x5C1);
                Ok(())
            }
            fn end(self) -> Done {
                self.word(0xE0D);
                Ok(())
            }
        }
    )*};
}

fields!(SerializeStruct, SerializeStructVariant);

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Serialize)]
    struct Sample {
        a: f64,
        b: Option<Vec<f32>>,
        c: String,
        d: Kind,
    }

    #[derive(serde::Serialize)]
    enum Kind {
        One,
        Two(u8),
    }

    fn sample() -> Sample {
        Sample {
            a: 1.5,
            b: Some(vec![1.0, -0.0]),
            c: "conav".into(),
            d: Kind::Two(3),
        }
    }

    #[test]
    fn the_fingerprint_is_fixed_and_sees_every_bit() {
        let base = fingerprint(&sample());
        // Written down once: a toolchain or a dependency that changes it breaks this line,
        // and with it every recording's check.
        assert_eq!(base, 0x7929_30ba_4eae_cc4f, "{base:#x}");
        let mut s = sample();
        s.a = f64::from_bits(1.5f64.to_bits() + 1);
        assert_ne!(fingerprint(&s), base, "one ulp");
        let mut s = sample();
        s.b = Some(vec![1.0, 0.0]);
        assert_ne!(fingerprint(&s), base, "the sign of zero");
        let mut s = sample();
        s.b = None;
        assert_ne!(fingerprint(&s), base);
        let mut s = sample();
        s.d = Kind::One;
        assert_ne!(fingerprint(&s), base);
        let mut s = sample();
        s.c = "conaw".into();
        assert_ne!(fingerprint(&s), base);
        assert_eq!(fingerprint(&f64::NAN), fingerprint(&-f64::NAN));
        // Moving a value between neighbouring sequences changes the fingerprint.
        assert_ne!(
            fingerprint(&(vec![1u8, 2], vec![3u8])),
            fingerprint(&(vec![1u8], vec![2u8, 3]))
        );
    }
}
