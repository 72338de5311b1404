//! The bus's errors, and Zenoh's error text made fit for a user.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum BusError {
    #[error("invalid Zenoh setting {key} = {value}: {detail}")]
    Config {
        key: &'static str,
        value: String,
        detail: String,
    },
    #[error("cannot read the Zenoh configuration {path}: {detail}")]
    ConfigFile { path: String, detail: String },
    #[error("a chair with the id {0} is already alive on this Zenoh network: give this one another --chair")]
    DuplicateChair(String),
    #[error("Zenoh credentials: {0}")]
    Credentials(String),
    #[error("could not open the Zenoh session ({what}): {detail}")]
    Open { what: String, detail: String },
    #[error("could not declare {what} on {key}: {detail}")]
    Declare {
        what: &'static str,
        key: String,
        detail: String,
    },
    #[error("could not publish on {key}: {detail}")]
    Publish { key: String, detail: String },
}

/// Zenoh's error text without the source locations it appends (` at /…/file.rs:123.`),
/// which mean nothing to a user.
pub fn zenoh_error(e: impl std::fmt::Display) -> String {
    let text = e.to_string();
    let mut out = String::with_capacity(text.len());
    let mut rest = text.as_str();
    while let Some(i) = rest.find(" at /") {
        out.push_str(&rest[..i]);
        let tail = &rest[i + 4..];
        let end = tail.find(".rs:").map_or(tail.len(), |j| {
            let digits = tail[j + 4..]
                .find(|c: char| !c.is_ascii_digit())
                .map_or(tail.len() - j - 4, |d| d);
            j + 4 + digits
        });
        rest = tail[end..].strip_prefix('.').unwrap_or(&tail[end..]);
    }
    out.push_str(rest);
    out.trim_end().to_owned()
}
