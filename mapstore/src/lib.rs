//! conav-mapstore: a map the robot built, in one SQLite file.
//!
//! A map file holds its metadata (format, version, where it came from, when), the
//! occupancy grid (`conav.grid.v1` bytes) and the named destinations an operator marked on
//! it. [`save`] is atomic: it writes a new file beside the old and renames it over, so a
//! crash midway leaves the previous map as it was. [`load`] refuses, naming the file, what
//! is not a CoNav map, a map from a newer version, and a damaged or truncated file.

use std::path::{Path, PathBuf};

use conav_protocol::{decode_grid, encode_grid, OccupancyGrid, Pose2};
use rusqlite::{params, Connection, OpenFlags};
use thiserror::Error;

/// What the `format` metadata says of a CoNav map.
pub const FORMAT: &str = "conav-map";
/// The version this build writes and the newest it reads.
pub const VERSION: i64 = 1;

/// A map as the robot uses it.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredMap {
    pub grid: OccupancyGrid,
    pub destinations: Vec<(String, Pose2)>,
    /// How it was made, for people (e.g. "built by conav map build on corridor, seed 1").
    pub source: String,
}

#[derive(Debug, Error)]
pub enum MapStoreError {
    #[error("{path}: {problem}")]
    Refused { path: PathBuf, problem: String },
    #[error("{path}: cannot write the map: {problem}")]
    Write { path: PathBuf, problem: String },
}

fn refused(path: &Path, problem: impl Into<String>) -> MapStoreError {
    MapStoreError::Refused {
        path: path.to_owned(),
        problem: problem.into(),
    }
}

/// Writes `map` to `path` atomically (a temporary file beside it, then a rename).
pub fn save(path: &Path, map: &StoredMap) -> Result<(), MapStoreError> {
    let write = |problem: String| MapStoreError::Write {
        path: path.to_owned(),
        problem,
    };
    // A partial file of this process alone: two writers of one path never share one. A
    // partial file an earlier crash left is removed.
    let _ = std::fs::remove_file(path.with_extension("db.partial"));
    let tmp = path.with_extension(format!("db.partial-{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    {
        let db = Connection::open(&tmp).map_err(|e| write(e.to_string()))?;
        let sql = |e: rusqlite::Error| write(e.to_string());
        db.execute_batch(
            "PRAGMA journal_mode = DELETE;
             CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
             CREATE TABLE grid (id INTEGER PRIMARY KEY CHECK (id = 1), bytes BLOB NOT NULL);
             CREATE TABLE destination (name TEXT PRIMARY KEY, x REAL NOT NULL, y REAL NOT NULL,
                                       theta REAL NOT NULL);",
        )
        .map_err(sql)?;
        let tx = db.unchecked_transaction().map_err(sql)?;
        for (k, v) in [
            ("format", FORMAT.to_owned()),
            ("version", VERSION.to_string()),
            ("source", map.source.clone()),
        ] {
            tx.execute(
                "INSERT INTO meta (key, value) VALUES (?1, ?2)",
                params![k, v],
            )
            .map_err(sql)?;
        }
        tx.execute(
            "INSERT INTO grid (id, bytes) VALUES (1, ?1)",
            params![encode_grid(&map.grid)],
        )
        .map_err(sql)?;
        for (name, p) in &map.destinations {
            tx.execute(
                "INSERT INTO destination (name, x, y, theta) VALUES (?1, ?2, ?3, ?4)",
                params![name, p.x, p.y, p.theta],
            )
            .map_err(sql)?;
        }
        tx.commit().map_err(sql)?;
        db.close().map_err(|(_, e)| sql(e))?;
    }
    // The file is complete on disk before it replaces the old one.
    std::fs::File::open(&tmp)
        .and_then(|f| f.sync_all())
        .map_err(|e| write(e.to_string()))?;
    std::fs::rename(&tmp, path).map_err(|e| write(e.to_string()))
}

/// Reads a map written by [`save`].
pub fn load(path: &Path) -> Result<StoredMap, MapStoreError> {
    if !path.is_file() {
        return Err(refused(path, "no such map file"));
    }
    let db = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY)
        .map_err(|e| refused(path, format!("cannot open it: {e}")))?;
    let not_ours = |e: rusqlite::Error| {
        refused(
            path,
            format!("not a CoNav map (made by `conav map build`): {e}"),
        )
    };
    let meta = |key: &str| -> Result<String, MapStoreError> {
        db.query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .map_err(not_ours)
    };
    let format = meta("format")?;
    if format != FORMAT {
        return Err(refused(
            path,
            format!("not a CoNav map (format {format:?})"),
        ));
    }
    let version: i64 = meta("version")?
        .parse()
        .map_err(|_| refused(path, "its version is not a number"))?;
    if version > VERSION {
        return Err(refused(
            path,
            format!(
                "map version {version} is newer than this build reads ({VERSION}); update CoNav"
            ),
        ));
    }
    let source = meta("source").unwrap_or_default();
    let bytes: Vec<u8> = db
        .query_row("SELECT bytes FROM grid WHERE id = 1", [], |r| r.get(0))
        .map_err(|e| refused(path, format!("its grid is missing or damaged: {e}")))?;
    let grid = decode_grid(&bytes).map_err(|e| refused(path, format!("its grid: {e}")))?;
    let mut stmt = db
        .prepare("SELECT name, x, y, theta FROM destination ORDER BY name")
        .map_err(not_ours)?;
    let destinations = stmt
        .query_map([], |r| {
            Ok((
                r.get::<_, String>(0)?,
                Pose2::new(r.get(1)?, r.get(2)?, r.get(3)?),
            ))
        })
        .and_then(|rows| rows.collect::<Result<Vec<_>, _>>())
        .map_err(|e| refused(path, format!("its destinations are damaged: {e}")))?;
    Ok(StoredMap {
        grid,
        destinations,
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> StoredMap {
        let mut grid = OccupancyGrid::new(0.05, 30, 20, [-1.0, -0.5, 0.0]);
        for (i, c) in grid.cells.iter_mut().enumerate() {
            *c = [0u8, 100, 255, 42][i % 4];
        }
        StoredMap {
            grid,
            destinations: vec![
                ("end".into(), Pose2::new(25.0, 0.0, 0.0)),
                ("start".into(), Pose2::new(0.0, 0.0, 0.0)),
            ],
            source: "test".into(),
        }
    }

    fn dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!(
            "conav-mapstore-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_map_round_trips_cell_for_cell() {
        let path = dir().join("map.db");
        save(&path, &sample()).unwrap();
        assert_eq!(load(&path).unwrap(), sample());
        // Saving again replaces it whole.
        let mut other = sample();
        other.destinations.pop();
        save(&path, &other).unwrap();
        assert_eq!(load(&path).unwrap(), other);
    }

    #[test]
    fn foreign_truncated_and_newer_files_are_refused_naming_the_file() {
        let d = dir();
        let text = d.join("notes.db");
        std::fs::write(&text, "just some text, not a database").unwrap();
        let err = load(&text).unwrap_err().to_string();
        assert!(
            err.contains("notes.db") && err.contains("cannot open")
                || err.contains("not a CoNav map"),
            "{err}"
        );

        let other = d.join("other.db");
        let _ = std::fs::remove_file(&other);
        Connection::open(&other)
            .unwrap()
            .execute_batch("CREATE TABLE t (x INTEGER);")
            .unwrap();
        let err = load(&other).unwrap_err().to_string();
        assert!(
            err.contains("other.db") && err.contains("not a CoNav map"),
            "{err}"
        );

        let good = d.join("good.db");
        save(&good, &sample()).unwrap();
        let bytes = std::fs::read(&good).unwrap();
        let cut = d.join("cut.db");
        std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
        assert!(load(&cut).unwrap_err().to_string().contains("cut.db"));

        let newer = d.join("newer.db");
        save(&newer, &sample()).unwrap();
        Connection::open(&newer)
            .unwrap()
            .execute("UPDATE meta SET value = '9' WHERE key = 'version'", [])
            .unwrap();
        let err = load(&newer).unwrap_err().to_string();
        assert!(err.contains("version 9 is newer"), "{err}");
        assert!(load(&d.join("absent.db"))
            .unwrap_err()
            .to_string()
            .contains("no such map"));
    }

    #[test]
    fn a_save_that_dies_midway_leaves_the_old_map_readable() {
        let path = dir().join("kept.db");
        save(&path, &sample()).unwrap();
        // A save that got as far as its temporary file and no farther.
        let partial = path.with_extension("db.partial");
        std::fs::write(&partial, b"SQLite format 3\0 half a map").unwrap();
        assert_eq!(load(&path).unwrap(), sample(), "the old map is intact");
        // The next save clears the leftover and succeeds.
        save(&path, &sample()).unwrap();
        assert!(!partial.exists());
    }
}
