//! ROS maps: the map_server format (a YAML file naming an image), read and written as
//! Nav2's `map_io` reads and writes it.
//!
//! - **YAML**: `image` (relative to the YAML file, or absolute), `resolution` (m per
//!   pixel), `origin` [x, y, yaw] (the lower-left pixel's corner in `map`), `negate` (0/1 or
//!   a boolean), `occupied_thresh` and `free_thresh` are required; `mode` is `trinary`
//!   (the default), `scale` or `raw`.
//! - **Pixels**: the shade is the mean of red, green and blue on 0–1 (in trinary mode the
//!   alpha joins the mean, as in Nav2), and occupancy is 1 − shade (shade itself with
//!   `negate`). Trinary: above `occupied_thresh` occupied, below `free_thresh` free, else
//!   unknown. Scale: a pixel not fully opaque is unknown; between the thresholds the
//!   occupancy is scaled to 0–100. Raw: the grey value itself, 0–100, anything above
//!   unknown. Nav2 compares strictly (`occupied_thresh < occ`, `occ < free_thresh`), and so
//!   does this.
//! - **Rows**: the image's top row is the map's last (the origin is the lower-left pixel).
//!
//! Written maps are what `map_saver` writes for a grid of free, occupied and unknown
//! cells (a PGM of 254, 0 and 205, thresholds 0.65 and 0.196). A grid that also holds
//! probabilities is written in scale mode instead, as a grey PNG with alpha (unknown
//! transparent) and thresholds 1 and 0, so that every cell reads back as it was.

use std::path::{Path, PathBuf};

use conav_protocol::grid::{FREE, GRID_MAX_CELLS, OCCUPIED, UNKNOWN};
use conav_protocol::OccupancyGrid;
use serde_yaml::Value;
use thiserror::Error;

/// How a map's pixels are read (map_server's `mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapMode {
    Trinary,
    Scale,
    Raw,
}

impl MapMode {
    pub fn name(self) -> &'static str {
        match self {
            MapMode::Trinary => "trinary",
            MapMode::Scale => "scale",
            MapMode::Raw => "raw",
        }
    }
}

/// A map YAML's fields.
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    pub image: PathBuf,
    pub resolution_m: f64,
    pub origin: [f64; 3],
    pub negate: bool,
    pub occupied_thresh: f64,
    pub free_thresh: f64,
    pub mode: MapMode,
}

#[derive(Debug, Error)]
#[error("{path}: {problem}")]
pub struct RosMapError {
    pub path: PathBuf,
    pub problem: String,
}

fn error(path: &Path, problem: impl Into<String>) -> RosMapError {
    RosMapError {
        path: path.to_owned(),
        problem: problem.into(),
    }
}

/// Reads a map_server YAML and its image into a grid (0 free, 100 occupied, 1–99 the
/// probability in percent, 255 unknown).
pub fn read(yaml_path: &Path) -> Result<(OccupancyGrid, MapYaml), RosMapError> {
    let text = std::fs::read_to_string(yaml_path)
        .map_err(|e| error(yaml_path, format!("cannot read it: {e}")))?;
    let meta = parse_yaml(&text, yaml_path)?;
    let grid = read_image(&meta)?;
    Ok((grid, meta))
}

/// The fields of a map YAML, `image` resolved against the YAML file's folder.
pub fn parse_yaml(text: &str, yaml_path: &Path) -> Result<MapYaml, RosMapError> {
    let doc: Value =
        serde_yaml::from_str(text).map_err(|e| error(yaml_path, format!("not YAML: {e}")))?;
    if !doc.is_mapping() {
        return Err(error(
            yaml_path,
            "not a map YAML: expected `key: value` lines",
        ));
    }
    let field = |key: &str| -> Result<&Value, RosMapError> {
        doc.get(key)
            .filter(|v| !v.is_null())
            .ok_or_else(|| error(yaml_path, format!("field `{key}`: missing")))
    };
    let number = |key: &str| -> Result<f64, RosMapError> {
        let v = field(key)?;
        v.as_f64().filter(|x| x.is_finite()).ok_or_else(|| {
            error(
                yaml_path,
                format!("field `{key}`: expected a number, found {}", shown(v)),
            )
        })
    };
    let image = match field("image")? {
        Value::String(s) if !s.is_empty() => PathBuf::from(s),
        v => {
            return Err(error(
                yaml_path,
                format!(
                    "field `image`: expected the image's file name, found {}",
                    shown(v)
                ),
            ))
        }
    };
    let image = if image.is_absolute() {
        image
    } else {
        yaml_path.parent().unwrap_or(Path::new(".")).join(image)
    };
    let resolution_m = number("resolution")?;
    if resolution_m <= 0.0 {
        return Err(error(
            yaml_path,
            format!("field `resolution`: must be above 0 m per pixel, not {resolution_m}"),
        ));
    }
    let origin = match field("origin")? {
        Value::Sequence(s) if s.len() == 3 => {
            let mut o = [0.0; 3];
            for (slot, v) in o.iter_mut().zip(s) {
                *slot = v.as_f64().filter(|x| x.is_finite()).ok_or_else(|| {
                    error(
                        yaml_path,
                        format!("field `origin`: expected numbers, found {}", shown(v)),
                    )
                })?;
            }
            o
        }
        Value::Sequence(s) => {
            return Err(error(
                yaml_path,
                format!(
                    "field `origin`: expected [x, y, yaw], found {} elements",
                    s.len()
                ),
            ))
        }
        v => {
            return Err(error(
                yaml_path,
                format!("field `origin`: expected [x, y, yaw], found {}", shown(v)),
            ))
        }
    };
    let negate = match field("negate")? {
        Value::Bool(b) => *b,
        Value::Number(n) if n.as_i64() == Some(0) => false,
        Value::Number(n) if n.as_i64() == Some(1) => true,
        v => {
            return Err(error(
                yaml_path,
                format!(
                    "field `negate`: expected 0, 1, true or false, found {}",
                    shown(v)
                ),
            ))
        }
    };
    let occupied_thresh = number("occupied_thresh")?;
    let free_thresh = number("free_thresh")?;
    if !(0.0..=1.0).contains(&occupied_thresh) || !(0.0..=1.0).contains(&free_thresh) {
        return Err(error(
            yaml_path,
            format!("fields `occupied_thresh`, `free_thresh`: must be within 0–1, not {occupied_thresh} and {free_thresh}"),
        ));
    }
    if free_thresh >= occupied_thresh {
        return Err(error(
            yaml_path,
            format!("field `free_thresh`: must be below `occupied_thresh` ({free_thresh} is not below {occupied_thresh})"),
        ));
    }
    let mode = match doc.get("mode") {
        None | Some(Value::Null) => MapMode::Trinary,
        Some(Value::String(s)) => match s.as_str() {
            "trinary" => MapMode::Trinary,
            "scale" => MapMode::Scale,
            "raw" => MapMode::Raw,
            other => {
                return Err(error(
                    yaml_path,
                    format!("field `mode`: expected trinary, scale or raw, found {other:?}"),
                ))
            }
        },
        Some(v) => {
            return Err(error(
                yaml_path,
                format!(
                    "field `mode`: expected trinary, scale or raw, found {}",
                    shown(v)
                ),
            ))
        }
    };
    Ok(MapYaml {
        image,
        resolution_m,
        origin,
        negate,
        occupied_thresh,
        free_thresh,
        mode,
    })
}

/// A YAML value as the error shows it.
fn shown(v: &Value) -> String {
    serde_yaml::to_string(v)
        .map(|s| s.trim_end().to_owned())
        .unwrap_or_else(|_| "?".into())
}

/// Reads the image a map YAML names into a grid.
pub fn read_image(meta: &MapYaml) -> Result<OccupancyGrid, RosMapError> {
    let path = &meta.image;
    if meta.origin[2].abs() > 1e-9 {
        return Err(error(
            path,
            format!(
                "origin yaw {} rad: a rotated map is not supported (rotate the image, and give yaw 0)",
                meta.origin[2]
            ),
        ));
    }
    let img = image::io::Reader::open(path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| error(path, format!("cannot open the map's image: {e}")))?;
    let img = img
        .decode()
        .map_err(|e| error(path, format!("cannot read the map's image: {e}")))?;
    let (w, h) = (img.width(), img.height());
    if w == 0 || h == 0 || u64::from(w) * u64::from(h) > GRID_MAX_CELLS {
        return Err(error(
            path,
            format!("{w} × {h} pixels: a map has 1 to {GRID_MAX_CELLS} cells"),
        ));
    }
    let has_alpha = img.color().has_alpha();
    let rgba = img.to_rgba16();
    let mut grid = OccupancyGrid::new(
        meta.resolution_m as f32,
        w,
        h,
        [meta.origin[0] as f32, meta.origin[1] as f32, 0.0],
    );
    for (x, y, p) in rgba.enumerate_pixels() {
        let row = (h - 1 - y) as usize;
        grid.cells[row * w as usize + x as usize] = cell_of(meta, p.0, has_alpha);
    }
    Ok(grid)
}

/// One pixel (16-bit RGBA) as map_server reads it.
fn cell_of(meta: &MapYaml, [r, g, b, a]: [u16; 4], has_alpha: bool) -> u8 {
    const MAX: f64 = 65535.0;
    let (r, g, b, a) = (f64::from(r), f64::from(g), f64::from(b), f64::from(a));
    let shade = if meta.mode == MapMode::Trinary && has_alpha {
        (r + g + b + a) / 4.0 / MAX
    } else {
        (r + g + b) / 3.0 / MAX
    };
    let occ = if meta.negate { shade } else { 1.0 - shade };
    let (occupied, free) = (meta.occupied_thresh, meta.free_thresh);
    match meta.mode {
        MapMode::Trinary if occupied < occ => OCCUPIED,
        MapMode::Trinary if occ < free => FREE,
        MapMode::Trinary => UNKNOWN,
        MapMode::Scale if a < MAX => UNKNOWN,
        MapMode::Scale if occupied < occ => OCCUPIED,
        MapMode::Scale if occ < free => FREE,
        MapMode::Scale => ((occ - free) / (occupied - free) * 100.0).round_ties_even() as u8,
        MapMode::Raw => {
            let v = (shade * 255.0).round();
            if v <= f64::from(OCCUPIED) {
                v as u8
            } else {
                UNKNOWN
            }
        }
    }
}

/// The files [`write`] made.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    pub yaml: PathBuf,
    pub image: PathBuf,
    pub mode: MapMode,
}

/// map_saver's thresholds, written with a trinary map.
pub const SAVER_OCCUPIED_THRESH: f64 = 0.65;
pub const SAVER_FREE_THRESH: f64 = 0.196;

/// Writes `grid` as `dir/name.yaml` with `dir/name.pgm` (trinary) or, where the grid holds
/// probabilities, `dir/name.png` (scale). Each file goes to a temporary name first and is
/// renamed into place, so a failure leaves no half-written map.
pub fn write(grid: &OccupancyGrid, dir: &Path, name: &str) -> Result<Written, RosMapError> {
    if grid.origin[2].abs() > 1e-9 {
        return Err(error(
            dir,
            format!(
                "the grid's origin is turned by {} rad: a ROS map is written unrotated only",
                grid.origin[2]
            ),
        ));
    }
    if name.is_empty() || name.contains(['/', '\\']) {
        return Err(error(
            dir,
            format!("map name {name:?}: give a plain file name"),
        ));
    }
    std::fs::create_dir_all(dir).map_err(|e| error(dir, format!("cannot make the folder: {e}")))?;
    let trinary = grid
        .cells
        .iter()
        .all(|&c| c == FREE || c == OCCUPIED || c == UNKNOWN);
    let (w, h) = (grid.width as usize, grid.height as usize);
    // Rows from the top: the grid's last row first.
    let rows = (0..h).rev().map(|row| &grid.cells[row * w..(row + 1) * w]);
    let (mode, image, bytes, thresholds) = if trinary {
        let mut out = format!("P5\n# CREATOR: conav map export\n{w} {h}\n255\n").into_bytes();
        for row in rows {
            out.extend(row.iter().map(|&c| match c {
                FREE => 254,
                OCCUPIED => 0,
                _ => 205,
            }));
        }
        let image = dir.join(format!("{name}.pgm"));
        (
            MapMode::Trinary,
            image,
            out,
            (SAVER_OCCUPIED_THRESH, SAVER_FREE_THRESH),
        )
    } else {
        let mut grey_alpha = Vec::with_capacity(2 * w * h);
        for row in rows {
            for &c in row {
                if c > OCCUPIED {
                    grey_alpha.extend([128, 0]);
                } else {
                    let grey = (f64::from(OCCUPIED - c) / 100.0 * 255.0).round() as u8;
                    grey_alpha.extend([grey, 255]);
                }
            }
        }
        let img = image::GrayAlphaImage::from_raw(grid.width, grid.height, grey_alpha)
            .ok_or_else(|| error(dir, "the grid's cells do not match its size"))?;
        let mut out = std::io::Cursor::new(Vec::new());
        img.write_to(&mut out, image::ImageOutputFormat::Png)
            .map_err(|e| error(dir, format!("cannot encode the PNG: {e}")))?;
        let image = dir.join(format!("{name}.png"));
        (MapMode::Scale, image, out.into_inner(), (1.0, 0.0))
    };
    let file_name = image
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default()
        .to_owned();
    let yaml = format!(
        "image: {file_name}\nmode: {}\nresolution: {}\norigin: [{}, {}, 0]\nnegate: 0\noccupied_thresh: {}\nfree_thresh: {}\n",
        mode.name(),
        grid.resolution_m,
        grid.origin[0],
        grid.origin[1],
        thresholds.0,
        thresholds.1,
    );
    let yaml_path = dir.join(format!("{name}.yaml"));
    put(&image, &bytes)?;
    put(&yaml_path, yaml.as_bytes())?;
    Ok(Written {
        yaml: yaml_path,
        image,
        mode,
    })
}

/// Writes `bytes` to `path` by way of a temporary file beside it.
fn put(path: &Path, bytes: &[u8]) -> Result<(), RosMapError> {
    let tmp = path.with_extension(format!("partial-{}", std::process::id()));
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            error(path, format!("cannot write it: {e}"))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!(
            "conav-rosmap-{}-{}",
            std::process::id(),
            rand_suffix()
        ));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn rand_suffix() -> u64 {
        use std::sync::atomic::{AtomicU64, Ordering};
        static N: AtomicU64 = AtomicU64::new(0);
        N.fetch_add(1, Ordering::Relaxed)
    }

    /// A 7 × 5 grid at 5 cm with every kind of cell, its origin off zero.
    fn grid(values: &[u8]) -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.05, 7, 5, [-1.25, 3.5, 0.0]);
        for (i, c) in g.cells.iter_mut().enumerate() {
            *c = values[i % values.len()];
        }
        g
    }

    fn yaml(image: &str, extra: &str) -> String {
        format!("image: {image}\nresolution: 0.1\norigin: [2.0, -3.0, 0.0]\n{extra}")
    }

    const THRESH: &str = "occupied_thresh: 0.65\nfree_thresh: 0.196\n";

    /// A binary PGM of `w × h` grey values, top row first.
    fn pgm(dir: &Path, name: &str, w: usize, pixels: &[u8]) -> PathBuf {
        let mut out = format!("P5\n{w} {}\n255\n", pixels.len() / w).into_bytes();
        out.extend(pixels);
        let p = dir.join(name);
        std::fs::write(&p, out).unwrap();
        p
    }

    #[test]
    fn a_trinary_grid_round_trips_as_map_saver_writes_it() {
        let d = dir();
        let g = grid(&[FREE, OCCUPIED, UNKNOWN, FREE, FREE]);
        let w = write(&g, &d, "floor").unwrap();
        assert_eq!(w.mode, MapMode::Trinary);
        let bytes = std::fs::read(&w.image).unwrap();
        assert!(bytes.starts_with(b"P5\n"));
        // map_saver's three shades only.
        let header_end = bytes.len() - 35;
        assert!(bytes[header_end..]
            .iter()
            .all(|b| [254, 0, 205].contains(b)));
        let (back, meta) = read(&w.yaml).unwrap();
        assert_eq!(back.cells, g.cells);
        assert_eq!((back.width, back.height, back.origin), (7, 5, g.origin));
        assert_eq!(back.resolution_m, g.resolution_m);
        assert_eq!((meta.occupied_thresh, meta.free_thresh), (0.65, 0.196));
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn probabilities_round_trip_through_a_scale_png_with_unknown_transparent() {
        let d = dir();
        let values: Vec<u8> = (0..=100).chain([UNKNOWN, 1, 99, 50]).collect();
        let mut g = OccupancyGrid::new(0.05, 15, 7, [0.0, 0.0, 0.0]);
        for (i, c) in g.cells.iter_mut().enumerate() {
            *c = values[i % values.len()];
        }
        let w = write(&g, &d, "probabilities").unwrap();
        assert_eq!(w.mode, MapMode::Scale);
        assert_eq!(w.image.extension().unwrap(), "png");
        let (back, meta) = read(&w.yaml).unwrap();
        assert_eq!(meta.mode, MapMode::Scale);
        assert_eq!(back.cells, g.cells, "cell for cell");
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn rows_are_flipped_and_thresholds_are_strict_as_in_nav2() {
        let d = dir();
        // Top row: white, black, 205 grey; bottom row: a 0.65-occupied grey and a
        // 0.196-occupied one, each exactly at its threshold.
        let at_occ = (255.0 * (1.0 - 0.65f64)).round() as u8; // 89: occ 0.651
        let at_free = 205; // occ 0.196078…, above 0.196: unknown
        pgm(&d, "m.pgm", 3, &[255, 0, 205, at_occ, at_free, 254]);
        let p = d.join("m.yaml");
        std::fs::write(&p, yaml("m.pgm", &format!("negate: 0\n{THRESH}"))).unwrap();
        let (g, _) = read(&p).unwrap();
        assert_eq!((g.width, g.height), (3, 2));
        // The image's bottom row is the grid's first.
        assert_eq!(&g.cells[0..3], &[OCCUPIED, UNKNOWN, FREE]);
        assert_eq!(&g.cells[3..6], &[FREE, OCCUPIED, UNKNOWN]);
        assert_eq!(g.origin, [2.0, -3.0, 0.0]);
        // Negated: black is free, white occupied, and 205 grey (occupancy 0.80) occupied.
        std::fs::write(&p, yaml("m.pgm", &format!("negate: true\n{THRESH}"))).unwrap();
        let (g, _) = read(&p).unwrap();
        assert_eq!(&g.cells[3..6], &[OCCUPIED, FREE, OCCUPIED]);
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn scale_raw_and_alpha_read_as_map_server_reads_them() {
        let d = dir();
        // Scale with thresholds 0.65 / 0.25: grey 128 (occ 0.498) scales to
        // (0.498 − 0.25) / 0.4 · 100 = 62; a transparent white pixel is unknown.
        let img = image::GrayAlphaImage::from_raw(3, 1, vec![128, 255, 255, 0, 0, 255]).unwrap();
        img.save(d.join("s.png")).unwrap();
        let p = d.join("s.yaml");
        let thresholds = "occupied_thresh: 0.65\nfree_thresh: 0.25\nnegate: 0\n";
        std::fs::write(&p, yaml("s.png", &format!("mode: scale\n{thresholds}"))).unwrap();
        let (g, _) = read(&p).unwrap();
        assert_eq!(g.cells, vec![62, UNKNOWN, OCCUPIED]);
        // Trinary averages the alpha in: the transparent white is (3 · 1 + 0) / 4 = 0.75
        // bright, occupancy 0.25: between the thresholds, unknown; so is it in scale mode.
        std::fs::write(&p, yaml("s.png", thresholds)).unwrap();
        let (g, _) = read(&p).unwrap();
        assert_eq!(g.cells, vec![UNKNOWN, UNKNOWN, OCCUPIED]);
        // Raw: the grey value itself, 0–100; above, unknown.
        pgm(&d, "r.pgm", 4, &[0, 37, 100, 101]);
        let p = d.join("r.yaml");
        std::fs::write(
            &p,
            yaml("r.pgm", &format!("mode: raw\nnegate: 0\n{THRESH}")),
        )
        .unwrap();
        let (g, _) = read(&p).unwrap();
        assert_eq!(g.cells, vec![0, 37, 100, UNKNOWN]);
        // An RGB image: the mean of its channels.
        let rgb = image::RgbImage::from_raw(1, 1, vec![0, 0, 30]).unwrap();
        rgb.save(d.join("c.png")).unwrap();
        let p = d.join("c.yaml");
        std::fs::write(&p, yaml("c.png", &format!("negate: 0\n{THRESH}"))).unwrap();
        assert_eq!(read(&p).unwrap().0.cells, vec![OCCUPIED]);
        std::fs::remove_dir_all(d).unwrap();
    }

    #[test]
    fn a_missing_or_wrong_field_is_refused_by_name() {
        let p = Path::new("/maps/floor.yaml");
        let full = "image: floor.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
        let meta = parse_yaml(full, p).unwrap();
        assert_eq!(meta.image, Path::new("/maps/floor.pgm"));
        assert_eq!(meta.mode, MapMode::Trinary);
        for key in [
            "image",
            "resolution",
            "origin",
            "negate",
            "occupied_thresh",
            "free_thresh",
        ] {
            let text: String = full
                .lines()
                .filter(|l| !l.starts_with(&format!("{key}:")))
                .map(|l| format!("{l}\n"))
                .collect();
            let e = parse_yaml(&text, p).unwrap_err().to_string();
            assert_eq!(e, format!("/maps/floor.yaml: field `{key}`: missing"));
        }
        for (bad, named) in [
            ("resolution: -0.05", "`resolution`"),
            ("resolution: fine", "`resolution`"),
            ("origin: [0, 0]", "`origin`"),
            ("origin: [0, a, 0]", "`origin`"),
            ("negate: 2", "`negate`"),
            ("free_thresh: 0.7", "`free_thresh`"),
            ("occupied_thresh: 1.5", "`occupied_thresh`"),
        ] {
            let key = bad.split(':').next().unwrap();
            let text = full.replace(
                full.lines()
                    .find(|l| l.starts_with(&format!("{key}:")))
                    .unwrap(),
                bad,
            );
            let e = parse_yaml(&text, p).unwrap_err().to_string();
            assert!(e.contains(named), "{bad}: {e}");
        }
        let e = parse_yaml(&format!("{full}mode: fancy\n"), p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("field `mode`") && e.contains("fancy"), "{e}");
        assert!(parse_yaml("- a\n- b\n", p)
            .unwrap_err()
            .to_string()
            .contains("not a map YAML"));
        assert!(parse_yaml("image: [\n", p)
            .unwrap_err()
            .to_string()
            .contains("not YAML"));
    }

    #[test]
    fn a_missing_or_damaged_image_and_a_rotated_map_are_refused_naming_the_file() {
        let d = dir();
        let p = d.join("m.yaml");
        std::fs::write(&p, yaml("nowhere.pgm", &format!("negate: 0\n{THRESH}"))).unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(
            e.contains("nowhere.pgm") && e.contains("cannot open"),
            "{e}"
        );
        std::fs::write(d.join("bad.pgm"), b"P5\n4 4\n255\nxx").unwrap();
        std::fs::write(&p, yaml("bad.pgm", &format!("negate: 0\n{THRESH}"))).unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("bad.pgm") && e.contains("cannot read"), "{e}");
        pgm(&d, "ok.pgm", 1, &[255]);
        let turned = "image: ok.pgm\nresolution: 0.1\norigin: [0, 0, 0.5]\nnegate: 0\n";
        std::fs::write(&p, format!("{turned}{THRESH}")).unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("yaw 0.5"), "{e}");
        std::fs::remove_dir_all(d).unwrap();
    }
}
