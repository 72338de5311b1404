//! The scenario as the robot's "predefined map": an occupancy grid at 5 cm.
//!
//! A cell is occupied when it overlaps a solid that stands between the floor
//! clearance and the chair's height (what the chair could hit), the same band the robot's
//! perception keeps. This stands in for the map the SLAM stack will build.

use conav_protocol::grid::{OccupancyGrid, OCCUPIED, UNKNOWN};

use crate::geometry::{Rect, World};

/// Rasterises `world` at `resolution_m`, with `margin_m` of free space around its bounds.
pub fn rasterize(
    world: &World,
    resolution_m: f64,
    clearance_m: f64,
    height_m: f64,
    margin_m: f64,
) -> OccupancyGrid {
    let relevant = || {
        world
            .solids
            .iter()
            .filter(|s| s.z_max > clearance_m && s.z_min < height_m)
            // A drop-off is no place for the chair either.
            .chain(&world.drops)
    };
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for s in relevant() {
        let (l, h) = s.outline.bounds();
        lo = [lo[0].min(l[0]), lo[1].min(l[1])];
        hi = [hi[0].max(h[0]), hi[1].max(h[1])];
    }
    if !lo[0].is_finite() {
        lo = [-5.0, -5.0];
        hi = [5.0, 5.0];
    }
    let origin = [lo[0] - margin_m, lo[1] - margin_m];
    let width = ((hi[0] - lo[0] + 2.0 * margin_m) / resolution_m).ceil() as u32;
    let height = ((hi[1] - lo[1] + 2.0 * margin_m) / resolution_m).ceil() as u32;
    let mut grid = OccupancyGrid::new(
        resolution_m as f32,
        width,
        height,
        [origin[0] as f32, origin[1] as f32, 0.0],
    );
    for s in relevant() {
        let (l, h) = s.outline.bounds();
        let Some((x0, y0)) = grid.cell_of(l[0].max(origin[0]), l[1].max(origin[1])) else {
            continue;
        };
        let (x1, y1) = grid.cell_of(h[0], h[1]).unwrap_or((width - 1, height - 1));
        for cy in y0..=y1 {
            for cx in x0..=x1 {
                // Any overlap counts, so thin solids (a 3 cm board, a 4 cm leg) are not lost
                // between cell centres.
                let (x, y) = grid.center_of(cx, cy);
                let cell = Rect::new([x, y], 0.0, 0.5 * resolution_m, 0.5 * resolution_m);
                if s.overlaps(&cell) {
                    grid.cells[(cy * width + cx) as usize] = OCCUPIED;
                }
            }
        }
    }
    grid
}

/// Precision and recall of `built`'s occupied cells against `truth`'s, each allowed one
/// cell of slack; recall over the true cells the built grid has seen near them.
pub fn map_quality(built: &OccupancyGrid, truth: &OccupancyGrid) -> (f64, f64) {
    let near = |g: &OccupancyGrid, x: f64, y: f64, what: &dyn Fn(u8) -> bool| {
        let r = f64::from(g.resolution_m);
        (-1..=1).any(|dy| {
            (-1..=1).any(|dx| {
                g.cell_of(x + f64::from(dx) * r, y + f64::from(dy) * r)
                    .and_then(|(cx, cy)| g.get(cx, cy))
                    .is_some_and(what)
            })
        })
    };
    let is_occ = |v: u8| v == OCCUPIED;
    let seen = |v: u8| v != UNKNOWN;
    let cells = |g: &OccupancyGrid| -> Vec<(f64, f64)> {
        let w = g.width;
        g.cells
            .iter()
            .enumerate()
            .filter(|(_, v)| **v == OCCUPIED)
            .map(|(i, _)| g.center_of(i as u32 % w, i as u32 / w))
            .collect()
    };
    let built_occ = cells(built);
    let true_pos = built_occ
        .iter()
        .filter(|(x, y)| near(truth, *x, *y, &is_occ))
        .count();
    let truth_seen: Vec<(f64, f64)> = cells(truth)
        .into_iter()
        .filter(|(x, y)| near(built, *x, *y, &seen))
        .collect();
    let found = truth_seen
        .iter()
        .filter(|(x, y)| near(built, *x, *y, &is_occ))
        .count();
    (
        true_pos as f64 / built_occ.len().max(1) as f64,
        found as f64 / truth_seen.len().max(1) as f64,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::resolve;

    #[test]
    fn the_corridor_map_holds_walls_boards_and_manikins_and_a_free_course() {
        let s = resolve("corridor").unwrap();
        let g = rasterize(&s.world, 0.05, 0.02, 1.35, 0.5);
        let occ =
            |x: f64, y: f64| g.cell_of(x, y).and_then(|(cx, cy)| g.get(cx, cy)) == Some(OCCUPIED);
        assert!(occ(5.0, 1.37), "north wall");
        assert!(occ(10.0, -0.85), "manikin 1");
        assert!(occ(3.0, 0.65), "whiteboard 1 board");
        assert!(occ(3.0, 0.07), "whiteboard 1 free-end leg");
        assert!(!occ(0.0, 0.0) && !occ(25.0, 0.0), "start and end are free");
        assert!(!occ(3.0, -0.6), "the gap beside whiteboard 1");
    }
}
