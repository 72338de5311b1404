//! Riders' profiles: the blend each rider's shared control learned (`cmd/rider`), kept in a
//! JSON file so that it outlives the process.
//!
//! ```text
//! {"format": "conav.riders", "version": 1,
//!  "riders": {"anna": {"lambda": 0.21, "window_s": 1.4, "overrides": 17}}}
//! ```
//!
//! The file is read once at start; a file that cannot be read, or holds anything the node
//! would refuse, stops the start with the file and the field named (it is not overwritten).
//! Each change is written whole to a file beside it and renamed over it, so a crash
//! leaves the old file or the new one, never half of one.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use conav_protocol::{rider_id_ok, Command, RiderBlend};
use serde_json::{json, Value};

const FORMAT: &str = "conav.riders";
const VERSION: u64 = 1;

/// The riders' blends, in memory and (with a path) on disk.
#[derive(Debug, Default)]
pub struct Riders {
    path: Option<PathBuf>,
    kept: BTreeMap<String, RiderBlend>,
}

impl Riders {
    /// Profiles for this process only.
    pub fn in_memory() -> Self {
        Self::default()
    }

    /// The profiles in `path` (none yet where it does not exist).
    pub fn open(path: &Path) -> Result<Self, String> {
        let named = |e: String| format!("riders file {}: {e}", path.display());
        let kept = match std::fs::read(path) {
            Ok(bytes) => parse(&bytes).map_err(named)?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => BTreeMap::new(),
            Err(e) => return Err(named(e.to_string())),
        };
        Ok(Self {
            path: Some(path.to_owned()),
            kept,
        })
    }

    pub fn get(&self, rider: &str) -> Option<RiderBlend> {
        self.kept.get(rider).copied()
    }

    /// Hands a `cmd/rider` the blend kept for its rider (unless it resets theirs).
    pub fn fill(&self, command: &mut Command) {
        if let Command::Rider(session) = command {
            if !session.reset {
                session.kept = self.get(&session.rider);
            }
        }
    }

    /// Keeps `blend` for `rider`, and writes the file (if there is one).
    pub fn keep(&mut self, rider: &str, blend: RiderBlend) -> Result<(), String> {
        if self.kept.get(rider) == Some(&blend) {
            return Ok(());
        }
        self.kept.insert(rider.to_owned(), blend);
        let Some(path) = &self.path else {
            return Ok(());
        };
        let riders: serde_json::Map<String, Value> = (self.kept.iter())
            .map(|(k, b)| (k.clone(), json!(b)))
            .collect();
        let text = json!({"format": FORMAT, "version": VERSION, "riders": riders});
        let mut bytes = serde_json::to_vec_pretty(&text).map_err(|e| e.to_string())?;
        bytes.push(b'\n');
        let mut fresh = path.clone().into_os_string();
        fresh.push(".new");
        let fresh = PathBuf::from(fresh);
        std::fs::write(&fresh, &bytes)
            .and_then(|()| std::fs::rename(&fresh, path))
            .map_err(|e| format!("riders file {}: {e}", path.display()))
    }
}

fn parse(bytes: &[u8]) -> Result<BTreeMap<String, RiderBlend>, String> {
    let v: Value = serde_json::from_slice(bytes).map_err(|e| format!("not JSON: {e}"))?;
    let field = |name: &str| v.get(name).ok_or_else(|| format!("no `{name}`"));
    if field("format")?.as_str() != Some(FORMAT) {
        return Err(format!("`format` is not \"{FORMAT}\""));
    }
    if field("version")?.as_u64() != Some(VERSION) {
        return Err(format!("`version` {} is not {VERSION}", field("version")?));
    }
    let Value::Object(riders) = field("riders")? else {
        return Err("`riders` is not an object of rider ids".into());
    };
    let mut out = BTreeMap::new();
    for (id, b) in riders {
        if !rider_id_ok(id) {
            return Err(format!(
                "riders.{id:?}: a rider id is 1 to 64 letters, digits, '-', '_' or '.'"
            ));
        }
        let blend: RiderBlend =
            serde_json::from_value(b.clone()).map_err(|e| format!("riders.{id}: {e}"))?;
        blend
            .validate(&format!("riders.{id}"))
            .map_err(|e| e.to_string())?;
        out.insert(id.clone(), blend);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use conav_protocol::RiderSession;

    use super::*;

    fn blend(lambda: f64) -> RiderBlend {
        RiderBlend {
            lambda,
            window_s: 1.2,
            overrides: 3,
        }
    }

    #[test]
    fn kept_blends_outlive_the_process_and_a_reset_takes_none() {
        let dir = std::env::temp_dir().join(format!("conav-riders-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("riders.json");
        let _ = std::fs::remove_file(&path);
        let mut riders = Riders::open(&path).unwrap();
        riders.keep("anna", blend(0.2)).unwrap();
        riders.keep("bo.b", blend(0.3)).unwrap();
        let again = Riders::open(&path).unwrap();
        assert_eq!(again.get("anna"), Some(blend(0.2)));
        assert_eq!(again.get("bo.b"), Some(blend(0.3)));
        let session = |reset| {
            Command::Rider(RiderSession {
                rider: "anna".into(),
                reset,
                kept: None,
            })
        };
        let mut c = session(false);
        again.fill(&mut c);
        assert!(matches!(&c, Command::Rider(s) if s.kept == Some(blend(0.2))));
        let mut c = session(true);
        again.fill(&mut c);
        assert!(matches!(&c, Command::Rider(s) if s.kept.is_none()));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_bad_file_is_refused_with_the_field_named_and_left_as_it_was() {
        let dir = std::env::temp_dir().join(format!("conav-riders-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("riders.json");
        for (text, says) in [
            ("{", "not JSON"),
            (r#"{"format": "x", "version": 1, "riders": {}}"#, "`format`"),
            (
                r#"{"format": "conav.riders", "version": 2, "riders": {}}"#,
                "`version`",
            ),
            (
                r#"{"format": "conav.riders", "version": 1, "riders": []}"#,
                "`riders`",
            ),
            (
                r#"{"format": "conav.riders", "version": 1, "riders": {"a b": {"lambda": 0.1, "window_s": 1, "overrides": 0}}}"#,
                "rider id",
            ),
            (
                r#"{"format": "conav.riders", "version": 1, "riders": {"anna": {"lambda": -1, "window_s": 1, "overrides": 0}}}"#,
                "riders.anna.lambda",
            ),
            (
                r#"{"format": "conav.riders", "version": 1, "riders": {"anna": {"lambda": 0.1, "overrides": 0}}}"#,
                "riders.anna: missing field `window_s`",
            ),
        ] {
            std::fs::write(&path, text).unwrap();
            let err = Riders::open(&path).unwrap_err();
            assert!(
                err.contains(says) && err.contains("riders.json"),
                "{text}: {err}"
            );
            assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
