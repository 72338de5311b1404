//! `map/grid`: the binary occupancy-grid layout `conav.grid.v1` (little-endian).
//!
//! ```text
//! header, 40 bytes
//!   0  [u8; 4]  magic "CNGR"
//!   4  u16      version = 1
//!   6  u16      reserved, 0
//!   8  f64      stamp (s)
//!  16  f32      resolution: cell edge (m)
//!  20  u32      width: cells along x
//!  24  u32      height: cells along y
//!  28  f32      origin x: the `map` position of cell (0, 0)'s outer corner (m)
//!  32  f32      origin y (m)
//!  36  f32      origin yaw (rad; 0: rows along +x)
//! cells, width × height bytes, row-major from (0, 0), x fastest:
//!   0 = free, 100 = occupied, 1–99 = probability of occupancy in percent, 255 = unknown
//! ```
//! The message is exactly 40 + width·height bytes; anything else is rejected.

use crate::DecodeError;

pub const GRID_MAGIC: [u8; 4] = *b"CNGR";
pub const GRID_VERSION: u16 = 1;
pub const GRID_HEADER_BYTES: usize = 40;
pub const GRID_ENCODING: &str = "application/octet-stream;conav.grid.v1";
pub const FREE: u8 = 0;
pub const OCCUPIED: u8 = 100;
pub const UNKNOWN: u8 = 255;
/// A grid larger than this many cells (1 km × 1 km at 5 cm) is refused.
pub const GRID_MAX_CELLS: u64 = 400_000_000;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OccupancyGrid {
    pub stamp: f64,
    pub resolution_m: f32,
    pub width: u32,
    pub height: u32,
    pub origin: [f32; 3],
    pub cells: Vec<u8>,
}

impl OccupancyGrid {
    /// An all-free grid.
    pub fn new(resolution_m: f32, width: u32, height: u32, origin: [f32; 3]) -> Self {
        Self {
            stamp: 0.0,
            resolution_m,
            width,
            height,
            origin,
            cells: vec![FREE; width as usize * height as usize],
        }
    }

    /// The cell holding `map` point (x, y), if inside (origin yaw 0).
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(u32, u32)> {
        let r = f64::from(self.resolution_m);
        let cx = ((x - f64::from(self.origin[0])) / r).floor();
        let cy = ((y - f64::from(self.origin[1])) / r).floor();
        (cx >= 0.0 && cy >= 0.0 && cx < f64::from(self.width) && cy < f64::from(self.height))
            .then_some((cx as u32, cy as u32))
    }

    /// The `map` position of a cell's centre.
    pub fn center_of(&self, cx: u32, cy: u32) -> (f64, f64) {
        let r = f64::from(self.resolution_m);
        (
            f64::from(self.origin[0]) + (f64::from(cx) + 0.5) * r,
            f64::from(self.origin[1]) + (f64::from(cy) + 0.5) * r,
        )
    }

    pub fn get(&self, cx: u32, cy: u32) -> Option<u8> {
        if cx < self.width && cy < self.height {
            self.cells
                .get(cy as usize * self.width as usize + cx as usize)
                .copied()
        } else {
            None
        }
    }
}

/// Writes `grid` in the `conav.grid.v1` layout.
pub fn encode_grid(grid: &OccupancyGrid) -> Vec<u8> {
    let mut out = Vec::with_capacity(GRID_HEADER_BYTES + grid.cells.len());
    out.extend_from_slice(&GRID_MAGIC);
    out.extend_from_slice(&GRID_VERSION.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&grid.stamp.to_le_bytes());
    out.extend_from_slice(&grid.resolution_m.to_le_bytes());
    out.extend_from_slice(&grid.width.to_le_bytes());
    out.extend_from_slice(&grid.height.to_le_bytes());
    for v in grid.origin {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&grid.cells);
    out
}

fn bad(field: &str, problem: String) -> DecodeError {
    DecodeError::Binary {
        schema: "conav.grid.v1",
        field: field.into(),
        problem,
    }
}

fn word<const N: usize>(bytes: &[u8], at: usize) -> [u8; N] {
    let mut b = [0u8; N];
    if let Some(s) = bytes.get(at..at + N) {
        b.copy_from_slice(s);
    }
    b
}

/// Parses a `conav.grid.v1` message.
pub fn decode_grid(bytes: &[u8]) -> Result<OccupancyGrid, DecodeError> {
    if bytes.len() < GRID_HEADER_BYTES {
        return Err(bad(
            "header",
            format!("{} bytes, need {GRID_HEADER_BYTES}", bytes.len()),
        ));
    }
    if word::<4>(bytes, 0) != GRID_MAGIC {
        return Err(bad("magic", "not \"CNGR\"".into()));
    }
    let version = u16::from_le_bytes(word(bytes, 4));
    if version != GRID_VERSION {
        return Err(bad(
            "version",
            format!("{version}, this build reads {GRID_VERSION}"),
        ));
    }
    let stamp = f64::from_le_bytes(word(bytes, 8));
    let resolution_m = f32::from_le_bytes(word(bytes, 16));
    let width = u32::from_le_bytes(word(bytes, 20));
    let height = u32::from_le_bytes(word(bytes, 24));
    let origin = [28, 32, 36].map(|at| f32::from_le_bytes(word(bytes, at)));
    if !stamp.is_finite() {
        return Err(bad("stamp", format!("must be finite, got {stamp}")));
    }
    if !(resolution_m.is_finite() && resolution_m > 0.0) {
        return Err(bad(
            "resolution",
            format!("must be > 0, got {resolution_m}"),
        ));
    }
    if let Some(i) = origin.iter().position(|v| !v.is_finite()) {
        return Err(bad(
            ["origin.x", "origin.y", "origin.yaw"][i],
            "must be finite".into(),
        ));
    }
    let cells = u64::from(width) * u64::from(height);
    if cells > GRID_MAX_CELLS {
        return Err(bad(
            "width",
            format!("{width} × {height} cells, at most {GRID_MAX_CELLS}"),
        ));
    }
    if (bytes.len() - GRID_HEADER_BYTES) as u64 != cells {
        return Err(bad(
            "cells",
            format!(
                "{width} × {height} cells do not match a message of {} bytes",
                bytes.len()
            ),
        ));
    }
    if let Some(i) = bytes[GRID_HEADER_BYTES..]
        .iter()
        .position(|&c| c > OCCUPIED && c != UNKNOWN)
    {
        return Err(bad(
            &format!("cells[{i}]"),
            format!("{} is not 0-100 or 255", bytes[GRID_HEADER_BYTES + i]),
        ));
    }
    Ok(OccupancyGrid {
        stamp,
        resolution_m,
        width,
        height,
        origin,
        cells: bytes[GRID_HEADER_BYTES..].to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_rejections() {
        let mut g = OccupancyGrid::new(0.05, 4, 3, [-1.0, 2.0, 0.0]);
        g.cells[5] = OCCUPIED;
        g.cells[6] = UNKNOWN;
        let bytes = encode_grid(&g);
        assert_eq!(bytes.len(), 40 + 12);
        assert_eq!(decode_grid(&bytes).unwrap(), g);
        assert!(decode_grid(&bytes[..51]).is_err());
        let mut bad_cell = bytes.clone();
        bad_cell[40] = 150;
        assert!(decode_grid(&bad_cell)
            .unwrap_err()
            .to_string()
            .contains("cells[0]"));
        let mut huge = bytes;
        huge[20..24].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode_grid(&huge).is_err());
        assert_eq!(g.cell_of(-0.99, 2.01), Some((0, 0)));
        assert_eq!(g.cell_of(-1.01, 2.01), None);
    }
}
