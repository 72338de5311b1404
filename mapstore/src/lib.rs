//! conav-mapstore: a map the robot built, in one SQLite file.
//!
//! A map file holds its metadata (format, version, where it came from, when), the
//! occupancy grid (`conav.grid.v1` bytes), the named destinations an operator marked on
//! it, and (from version 2) the keyframes it was built from: each one's optimised pose and
//! its scan, compressed to millimetres in 16 bits, with the pose graph's edges. [`save`] is atomic: it writes a new file beside the old and renames it over, so a
//! crash midway leaves the previous map as it was. [`load`] refuses, naming the file, what
//! is not a CoNav map, a map from a newer version, and a damaged or truncated file.
//! [`ros`] reads and writes the ROS map_server format (YAML with a PGM or PNG).

pub mod ros;

use std::path::{Path, PathBuf};

use conav_protocol::{decode_grid, encode_grid, OccupancyGrid, Place, Pose2};
use rusqlite::{params, Connection, OpenFlags};
use thiserror::Error;

/// What the `format` metadata says of a CoNav map.
pub const FORMAT: &str = "conav-map";
/// The version this build writes and the newest it reads (1: no keyframes).
pub const VERSION: i64 = 2;

/// A keyframe of the map: its pose in `map` and its scan in `base_link` (x, y, z above the
/// floor), with the sensor's position.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredKeyframe {
    pub pose: Pose2,
    pub travelled_m: f64,
    pub sensor: [f32; 3],
    pub cloud: Vec<[f32; 3]>,
}

/// An edge of the keyframes' pose graph.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StoredEdge {
    pub from: usize,
    pub to: usize,
    pub measured: Pose2,
    pub info: [f64; 3],
    pub is_loop: bool,
}

/// The scan's points as 16-bit millimetres (x, y, z): 6 bytes a point instead of 12. A
/// point beyond ±32.7 m is left out (the LiDAR's returns are kept to 30 m).
fn pack_cloud(cloud: &[[f32; 3]]) -> Vec<u8> {
    let mm = |v: f32| {
        let q = (v * 1000.0).round();
        (q.abs() <= f32::from(i16::MAX)).then_some(q as i16)
    };
    cloud
        .iter()
        .filter_map(|p| Some([mm(p[0])?, mm(p[1])?, mm(p[2])?]))
        .flat_map(|q| q.into_iter().flat_map(i16::to_le_bytes))
        .collect()
}

fn unpack_cloud(bytes: &[u8]) -> Option<Vec<[f32; 3]>> {
    if !bytes.len().is_multiple_of(6) {
        return None;
    }
    let v = |b: &[u8]| f32::from(i16::from_le_bytes([b[0], b[1]])) / 1000.0;
    Some(
        bytes
            .chunks_exact(6)
            .map(|c| [v(&c[0..2]), v(&c[2..4]), v(&c[4..6])])
            .collect(),
    )
}

/// A map as the robot uses it.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredMap {
    pub grid: OccupancyGrid,
    pub destinations: Vec<Place>,
    /// How it was made, for people (e.g. "built by conav map build on corridor, seed 1").
    pub source: String,
    /// The keyframes the grid was projected from, and their pose graph (empty in maps of
    /// version 1).
    pub keyframes: Vec<StoredKeyframe>,
    pub edges: Vec<StoredEdge>,
    /// What the map lacks, a line each: the destinations the drive that built it did not
    /// reach, and why (empty for a map made whole).
    pub missing: Vec<String>,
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
                                       theta REAL NOT NULL);
             CREATE TABLE keyframe (id INTEGER PRIMARY KEY, x REAL NOT NULL, y REAL NOT NULL,
                                    theta REAL NOT NULL, travelled_m REAL NOT NULL,
                                    sensor_x REAL NOT NULL, sensor_y REAL NOT NULL,
                                    sensor_z REAL NOT NULL, cloud BLOB NOT NULL);
             CREATE TABLE edge (id INTEGER PRIMARY KEY, from_id INTEGER NOT NULL,
                                to_id INTEGER NOT NULL, x REAL NOT NULL, y REAL NOT NULL,
                                theta REAL NOT NULL, info_x REAL NOT NULL, info_y REAL NOT NULL,
                                info_theta REAL NOT NULL, is_loop INTEGER NOT NULL);",
        )
        .map_err(sql)?;
        let tx = db.unchecked_transaction().map_err(sql)?;
        for (k, v) in [
            ("format", FORMAT.to_owned()),
            ("version", VERSION.to_string()),
            ("source", map.source.clone()),
        ]
        .into_iter()
        .chain((!map.missing.is_empty()).then(|| ("missing", map.missing.join("\n"))))
        {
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
        for Place { name, pose: p } in &map.destinations {
            tx.execute(
                "INSERT INTO destination (name, x, y, theta) VALUES (?1, ?2, ?3, ?4)",
                params![name, p.x, p.y, p.theta],
            )
            .map_err(sql)?;
        }
        for (id, k) in map.keyframes.iter().enumerate() {
            tx.execute(
                "INSERT INTO keyframe VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                params![
                    id as i64,
                    k.pose.x,
                    k.pose.y,
                    k.pose.theta,
                    k.travelled_m,
                    f64::from(k.sensor[0]),
                    f64::from(k.sensor[1]),
                    f64::from(k.sensor[2]),
                    pack_cloud(&k.cloud)
                ],
            )
            .map_err(sql)?;
        }
        for (id, e) in map.edges.iter().enumerate() {
            tx.execute(
                "INSERT INTO edge VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
                params![
                    id as i64,
                    e.from as i64,
                    e.to as i64,
                    e.measured.x,
                    e.measured.y,
                    e.measured.theta,
                    e.info[0],
                    e.info[1],
                    e.info[2],
                    e.is_loop
                ],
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
    let missing = meta("missing")
        .map(|m| m.lines().map(str::to_owned).collect())
        .unwrap_or_default();
    let bytes: Vec<u8> = db
        .query_row("SELECT bytes FROM grid WHERE id = 1", [], |r| r.get(0))
        .map_err(|e| refused(path, format!("its grid is missing or damaged: {e}")))?;
    let grid = decode_grid(&bytes).map_err(|e| refused(path, format!("its grid: {e}")))?;
    let mut stmt = db
        .prepare("SELECT name, x, y, theta FROM destination ORDER BY name")
        .map_err(not_ours)?;
    let destinations = stmt
        .query_map([], |r| {
            Ok(Place {
                name: r.get(0)?,
                pose: Pose2::new(r.get(1)?, r.get(2)?, r.get(3)?),
            })
        })
        .and_then(|rows| rows.collect::<Result<Vec<_>, _>>())
        .map_err(|e| refused(path, format!("its destinations are damaged: {e}")))?;
    let (keyframes, edges) = if version >= 2 {
        graph(&db, path)?
    } else {
        (Vec::new(), Vec::new())
    };
    Ok(StoredMap {
        grid,
        destinations,
        source,
        keyframes,
        edges,
        missing,
    })
}

/// The keyframes and the pose graph of a map of version 2 or later.
fn graph(
    db: &Connection,
    path: &Path,
) -> Result<(Vec<StoredKeyframe>, Vec<StoredEdge>), MapStoreError> {
    let damaged = |what: &str, e: String| refused(path, format!("its {what} are damaged: {e}"));
    let mut stmt = db
        .prepare("SELECT x, y, theta, travelled_m, sensor_x, sensor_y, sensor_z, cloud FROM keyframe ORDER BY id")
        .map_err(|e| damaged("keyframes", e.to_string()))?;
    let rows = stmt
        .query_map([], |r| {
            Ok((
                Pose2::new(r.get(0)?, r.get(1)?, r.get(2)?),
                r.get::<_, f64>(3)?,
                [
                    r.get::<_, f64>(4)?,
                    r.get::<_, f64>(5)?,
                    r.get::<_, f64>(6)?,
                ],
                r.get::<_, Vec<u8>>(7)?,
            ))
        })
        .and_then(|rows| rows.collect::<Result<Vec<_>, _>>())
        .map_err(|e| damaged("keyframes", e.to_string()))?;
    let mut keyframes = Vec::with_capacity(rows.len());
    for (i, (pose, travelled_m, s, blob)) in rows.into_iter().enumerate() {
        let cloud = unpack_cloud(&blob).ok_or_else(|| {
            damaged(
                "keyframes",
                format!(
                    "keyframe {i}'s cloud is {} bytes, not whole points",
                    blob.len()
                ),
            )
        })?;
        keyframes.push(StoredKeyframe {
            pose,
            travelled_m,
            sensor: s.map(|v| v as f32),
            cloud,
        });
    }
    let mut stmt = db
        .prepare("SELECT from_id, to_id, x, y, theta, info_x, info_y, info_theta, is_loop FROM edge ORDER BY id")
        .map_err(|e| damaged("pose graph's edges", e.to_string()))?;
    let edges = stmt
        .query_map([], |r| {
            Ok(StoredEdge {
                from: r.get::<_, i64>(0)? as usize,
                to: r.get::<_, i64>(1)? as usize,
                measured: Pose2::new(r.get(2)?, r.get(3)?, r.get(4)?),
                info: [r.get(5)?, r.get(6)?, r.get(7)?],
                is_loop: r.get(8)?,
            })
        })
        .and_then(|rows| rows.collect::<Result<Vec<_>, _>>())
        .map_err(|e| damaged("pose graph's edges", e.to_string()))?;
    if let Some(e) = edges
        .iter()
        .find(|e| e.from >= keyframes.len() || e.to >= keyframes.len())
    {
        return Err(damaged(
            "pose graph's edges",
            format!(
                "an edge joins keyframes {} and {} of {}",
                e.from,
                e.to,
                keyframes.len()
            ),
        ));
    }
    Ok((keyframes, edges))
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
                Place {
                    name: "end".into(),
                    pose: Pose2::new(25.0, 0.0, 0.0),
                },
                Place {
                    name: "start".into(),
                    pose: Pose2::new(0.0, 0.0, 0.0),
                },
            ],
            source: "test".into(),
            keyframes: vec![
                StoredKeyframe {
                    pose: Pose2::new(0.0, 0.0, 0.0),
                    travelled_m: 0.0,
                    sensor: [0.2, 0.0, 1.1],
                    cloud: vec![[1.25, -0.5, 0.3], [-3.0, 2.001, 1.0]],
                },
                StoredKeyframe {
                    pose: Pose2::new(0.5, 0.01, 0.02),
                    travelled_m: 0.5,
                    sensor: [0.2, 0.0, 1.1],
                    cloud: vec![[30.0, 0.0, 0.05]],
                },
            ],
            edges: vec![StoredEdge {
                from: 0,
                to: 1,
                measured: Pose2::new(0.5, 0.01, 0.02),
                info: [1e4, 1e4, 1e5],
                is_loop: false,
            }],
            missing: vec![
                "kitchen: stalled for 30 s; the chair stopped at (3.00, 1.00), 2.5 m from it"
                    .into(),
                "lift: no way to it".into(),
            ],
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
    fn a_version_1_map_reads_without_keyframes_and_a_damaged_cloud_is_refused() {
        let d = dir();
        let old = d.join("old.db");
        save(&old, &sample()).unwrap();
        let db = Connection::open(&old).unwrap();
        db.execute_batch(
            "DROP TABLE keyframe; DROP TABLE edge;
             UPDATE meta SET value = '1' WHERE key = 'version';",
        )
        .unwrap();
        drop(db);
        let map = load(&old).unwrap();
        assert!(map.keyframes.is_empty() && map.edges.is_empty());
        assert_eq!(map.grid, sample().grid);

        let bad = d.join("bad.db");
        save(&bad, &sample()).unwrap();
        Connection::open(&bad)
            .unwrap()
            .execute("UPDATE keyframe SET cloud = x'0102030405' WHERE id = 1", [])
            .unwrap();
        let err = load(&bad).unwrap_err().to_string();
        assert!(
            err.contains("bad.db") && err.contains("keyframe 1's cloud is 5 bytes"),
            "{err}"
        );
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
