//! The JSON codec shared by every small message.
//!
//! A message type says its schema name, version and how to check its values; [`encode`]
//! stamps the version in, [`decode`] checks it (commands may leave it out, state messages
//! may not), parses with the path of any bad field, and then runs the value checks. Nothing
//! here panics on any input.

use serde::{de::DeserializeOwned, Serialize};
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

/// Parses and checks a message.
pub fn decode<M: JsonMessage>(bytes: &[u8]) -> Result<M, DecodeError> {
    let schema = M::schema_id();
    let mut value: Value = serde_json::from_slice(bytes).map_err(|e| DecodeError::Json {
        schema: schema.clone(),
        detail: e.to_string(),
    })?;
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
