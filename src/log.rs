//! The process's log: `tracing` to stderr at the level `RUST_LOG` asks for, with every
//! secret the process holds written as `(hidden)`, at every level and from every crate.
//!
//! Zenoh logs its whole configuration at debug level, the user/password pair included, and
//! a router's dictionary passes through its own logging too. Capping one module's level
//! would leave the next such line (another crate, another version) in the clear; so each
//! log line is filtered as it is written instead: the passwords this process was given
//! (its own, from the environment or a file, and a router's dictionary) are registered
//! with [`hide`] before any session opens.

use std::io::Write;
use std::sync::RwLock;

use tracing_subscriber::fmt::MakeWriter;

/// What a hidden secret reads as in the log.
const HIDDEN: &str = "(hidden)";

/// The secrets to hide, in every form a log line may quote them in, longest first.
static SECRETS: RwLock<Vec<String>> = RwLock::new(Vec::new());

/// Starts logging to stderr (`RUST_LOG`, by default errors and CoNav's own information).
pub fn init() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("error,conav=info")),
        )
        .with_writer(Redacting)
        .init();
}

/// Hides `secret` from every later log line: as it is, and as Rust's `{:?}` and JSON
/// quote it (escaped quotes and backslashes).
pub fn hide(secret: &str) {
    if secret.is_empty() {
        return;
    }
    let quoted = format!("{secret:?}");
    let json = serde_json::to_string(secret).unwrap_or_default();
    let forms = [
        secret.to_owned(),
        quoted[1..quoted.len() - 1].to_owned(),
        json.get(1..json.len().saturating_sub(1))
            .unwrap_or_default()
            .to_owned(),
    ];
    let mut list = SECRETS.write().unwrap_or_else(|e| e.into_inner());
    for form in forms {
        if !form.is_empty() && !list.contains(&form) {
            list.push(form);
        }
    }
    list.sort_by_key(|s| std::cmp::Reverse(s.len()));
}

/// `text` with every hidden secret replaced.
pub fn redact(text: &str) -> String {
    let list = SECRETS.read().unwrap_or_else(|e| e.into_inner());
    let mut out = text.to_owned();
    for secret in list.iter() {
        if out.contains(secret.as_str()) {
            out = out.replace(secret.as_str(), HIDDEN);
        }
    }
    out
}

/// Makes one [`Line`] per log event.
struct Redacting;

impl<'a> MakeWriter<'a> for Redacting {
    type Writer = Line;

    fn make_writer(&'a self) -> Line {
        Line(Vec::new())
    }
}

/// One log event, held until it is complete, then written redacted (a secret split across
/// two writes is still found).
struct Line(Vec<u8>);

impl Write for Line {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for Line {
    fn drop(&mut self) {
        if self.0.is_empty() {
            return;
        }
        let text = redact(&String::from_utf8_lossy(&self.0));
        let _ = std::io::stderr().lock().write_all(text.as_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_secret_is_hidden_as_it_is_and_as_quoted() {
        hide("s3cr\"et\\x");
        assert_eq!(redact("password: s3cr\"et\\x."), "password: (hidden).");
        assert_eq!(
            redact(&format!("{:?}", "s3cr\"et\\x")),
            format!("\"{HIDDEN}\"")
        );
        assert_eq!(redact("nothing here"), "nothing here");
    }
}
