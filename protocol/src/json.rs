//! The JSON codec shared by every small message.
//!
//! A message type says its schema name, version and how to check its values; [`encode`]
//! stamps the version in, [`decode`] checks it (commands may leave it out, state messages
//! may not), parses with the path of any bad field, and then runs the value checks. Nothing
//! here panics on any input.

use std::collections::HashSet;
use std::fmt;

use serde::de::{self, DeserializeOwned, DeserializeSeed, MapAccess, SeqAccess, Visitor};
use serde::{Deserializer, Serialize};
use serde_json::Value;

use crate::DecodeError;

/// A JSON message of the protocol.
pub trait JsonMessage: Serialize + DeserializeOwned {
    /// Schema name without version, e.g. `conav.odom`.
    const SCHEMA: &'static str;
    /// The version this build writes and reads.
    const VERSION: u32 = 1;
    /// Commands typed by hand may omit `"version"`; published state must carry it.
    const VERSION_REQUIRED: bool;

    /// Range and finiteness checks beyond what the types say.
    fn validate(&self) -> Result<(), DecodeError>;

    /// `conav.odom.v1`: the schema named in the Zenoh encoding.
    fn schema_id() -> String {
        format!("{}.v{}", Self::SCHEMA, Self::VERSION)
    }

    /// The Zenoh encoding string, e.g. `application/json;conav.odom.v1`.
    fn encoding() -> String {
        format!("application/json;{}", Self::schema_id())
    }
}

/// The JSON Schema of a message as it goes on the wire (with its `"version"`), for tools
/// that read recordings (Foxglove, the MCAP schema records).
pub fn json_schema<M: JsonMessage + schemars::JsonSchema>() -> Value {
    let mut schema = serde_json::to_value(schemars::schema_for!(M)).unwrap_or(Value::Null);
    if let Some(Value::Object(props)) = schema.get_mut("properties") {
        props.insert(
            "version".into(),
            serde_json::json!({"type": "integer", "const": M::VERSION}),
        );
    }
    if let Value::Object(map) = &mut schema {
        map.insert("title".into(), Value::from(<M as JsonMessage>::schema_id()));
    }
    schema
}

/// Serialises `msg` with `"version"` set to the current schema version.
pub fn encode<M: JsonMessage>(msg: &M) -> Vec<u8> {
    // Serialising plain structs of numbers, strings and enums cannot fail, and every
    // message type is an object, so the version goes in at the top level.
    let mut value = serde_json::to_value(msg).unwrap_or(Value::Null);
    if let Value::Object(map) = &mut value {
        map.insert("version".into(), Value::from(M::VERSION));
    }
    serde_json::to_vec(&value).unwrap_or_default()
}

/// Parses and checks a message. A key given twice in any object is refused (JSON parsers
/// disagree on which one wins; for `{"engaged": true, "engaged": false}` none should).
pub fn decode<M: JsonMessage>(bytes: &[u8]) -> Result<M, DecodeError> {
    let schema = M::schema_id();
    let mut value: Value = serde_json::from_slice(bytes).map_err(|e| DecodeError::Json {
        schema: schema.clone(),
        detail: e.to_string(),
    })?;
    if let Some(field) = duplicate_key(bytes) {
        return Err(DecodeError::Field {
            field,
            problem: "given twice".into(),
        });
    }
    let Value::Object(map) = &mut value else {
        return Err(DecodeError::Json {
            schema,
            detail: "expected a JSON object".into(),
        });
    };
    match map.remove("version") {
        None if M::VERSION_REQUIRED => return Err(DecodeError::missing("version")),
        None => {}
        Some(v) => {
            let found = v.as_u64().ok_or(DecodeError::Field {
                field: "version".into(),
                problem: format!("must be a whole number, got {v}"),
            })?;
            if found != u64::from(M::VERSION) {
                return Err(DecodeError::Version {
                    schema: M::SCHEMA,
                    found,
                    supported: M::VERSION,
                });
            }
        }
    }
    let msg: M = serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        DecodeError::Field {
            field: if path == "." {
                "(message)".into()
            } else {
                path
            },
            problem: e.into_inner().to_string(),
        }
    })?;
    msg.validate()?;
    Ok(msg)
}

/// The path of the first key that appears twice in one object, if any (`pose.x`, `a[2].b`).
pub fn duplicate_key(bytes: &[u8]) -> Option<String> {
    let mut path = Vec::new();
    let mut found = None;
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let _ = Walk {
        path: &mut path,
        found: &mut found,
    }
    .deserialize(&mut de);
    found
}

/// Walks a JSON document, stopping at the first duplicate key.
struct Walk<'a> {
    path: &'a mut Vec<String>,
    found: &'a mut Option<String>,
}

impl Walk<'_> {
    fn child(&mut self) -> Walk<'_> {
        Walk {
            path: self.path,
            found: self.found,
        }
    }

    fn here(&self, key: &str) -> String {
        let mut p = self.path.concat();
        if !p.is_empty() {
            p.push('.');
        }
        p.push_str(key);
        p
    }
}

impl<'de> DeserializeSeed<'de> for Walk<'_> {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Walk<'_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("any JSON value")
    }
    fn visit_bool<E>(self, _: bool) -> Result<(), E> {
        Ok(())
    }
    fn visit_i64<E>(self, _: i64) -> Result<(), E> {
        Ok(())
    }
    fn visit_u64<E>(self, _: u64) -> Result<(), E> {
        Ok(())
    }
    fn visit_f64<E>(self, _: f64) -> Result<(), E> {
        Ok(())
    }
    fn visit_str<E>(self, _: &str) -> Result<(), E> {
        Ok(())
    }
    fn visit_unit<E>(self) -> Result<(), E> {
        Ok(())
    }
    fn visit_seq<A: SeqAccess<'de>>(mut self, mut seq: A) -> Result<(), A::Error> {
        let mut i = 0usize;
        loop {
            self.path.push(format!("[{i}]"));
            let more = seq.next_element_seed(self.child())?;
            self.path.pop();
            if more.is_none() {
                return Ok(());
            }
            i += 1;
        }
    }
    fn visit_map<A: MapAccess<'de>>(mut self, mut map: A) -> Result<(), A::Error> {
        let mut seen = HashSet::new();
        while let Some(key) = map.next_key::<String>()? {
            if !seen.insert(key.clone()) {
                *self.found = Some(self.here(&key));
                return Err(de::Error::custom("duplicate key"));
            }
            let segment = if self.path.is_empty() {
                key
            } else {
                format!(".{key}")
            };
            self.path.push(segment);
            map.next_value_seed(self.child())?;
            self.path.pop();
        }
        Ok(())
    }
}

/// At most `max` bytes of `text` (cut at a character boundary and marked as cut), for
/// echoing what a client sent back in events, logs and error frames.
pub fn bounded(text: &str, max: usize) -> String {
    if text.len() <= max {
        return text.to_owned();
    }
    let mut end = max;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}… (cut, {} bytes in all)", &text[..end], text.len())
}

/// Checks that a number is finite.
pub fn finite(field: &str, x: f64) -> Result<(), DecodeError> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(DecodeError::Field {
            field: field.into(),
            problem: format!("must be a finite number, got {x}"),
        })
    }
}

/// Checks that a number lies in `[lo, hi]` (and so is finite).
pub fn in_range(field: &str, x: f64, lo: f64, hi: f64) -> Result<(), DecodeError> {
    finite(field, x)?;
    if (lo..=hi).contains(&x) {
        Ok(())
    } else {
        Err(DecodeError::Field {
            field: field.into(),
            problem: format!("must lie in [{lo}, {hi}], got {x}"),
        })
    }
}
