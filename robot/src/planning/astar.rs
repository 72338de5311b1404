//! The global planner: A* over the footprint-aware costmap, then shortcutting.
//!
//! The search runs coarse to fine: first on an optimistic copy at 4× the cell size, then at
//! full resolution inside a band around that route; if the band holds no way through (the
//! coarse copy was too optimistic), over the whole map. The answer is the same kind either
//! way: a path the chair's footprint fits along at full resolution.
//!
//! Each of the eight grid moves must leave the chair's footprint clear at that move's
//! heading, at both ends. Moves cost their length times (1 + the preference cost of the cell
//! entered); the octile distance is the heuristic, which never overestimates. The cell path
//! is then pulled tight: a shortcut is taken only when the straight segment is clear for
//! the chair and costs no more than the cells it replaces, so the rider's preferences
//! survive the smoothing. Via points are visited in order.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use thiserror::Error;

use super::costmap::{Costmap, COARSE_FACTOR, MOVES};

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum PlanError {
    #[error("the {what} {at} is outside the map")]
    OutsideMap { what: &'static str, at: String },
    #[error("the goal {0} has no room for the chair")]
    GoalBlocked(String),
    #[error("no path to the goal: it is cut off")]
    Unreachable,
}

/// Start cells within this distance of the chair may be blocked (it stands there already).
const ESCAPE_RADIUS_M: f64 = 0.35;

fn octile(cm: &Costmap, a: usize, b: usize) -> f32 {
    let (ax, ay) = ((a % cm.width) as f32, (a / cm.width) as f32);
    let (bx, by) = ((b % cm.width) as f32, (b / cm.width) as f32);
    let (dx, dy) = ((ax - bx).abs(), (ay - by).abs());
    let r = cm.resolution_m as f32;
    r * (dx.max(dy) + (std::f32::consts::SQRT_2 - 1.0) * dx.min(dy))
}

/// Half-width of the band searched at full resolution around the coarse route (coarse cells).
const BAND_CELLS: i64 = 4;

/// Cells of a coarse copy that a fine search may enter: (mask, coarse width).
type Band<'a> = (&'a [bool], usize);

/// The cells of the cheapest path from `start` to `goal` (map points), searching only the
/// fine cells whose coarse cell is in `band`, when one is given.
fn search(
    cm: &Costmap,
    start: [f64; 2],
    goal: [f64; 2],
    band: Option<Band>,
) -> Result<Vec<usize>, PlanError> {
    let show = |p: [f64; 2]| format!("({:.2}, {:.2})", p[0], p[1]);
    let outside = |what, p: [f64; 2]| PlanError::OutsideMap { what, at: show(p) };
    let s = cm.cell_of(start).ok_or_else(|| outside("start", start))?;
    let g = cm.cell_of(goal).ok_or_else(|| outside("goal", goal))?;
    if cm.blocked_all(g) || !cm.extra_cost(g).is_finite() {
        return Err(PlanError::GoalBlocked(show(goal)));
    }
    let n = cm.width * cm.height;
    let mut cost = vec![f32::INFINITY; n];
    let mut came = vec![u32::MAX; n];
    let mut heap = BinaryHeap::new();
    cost[s] = 0.0;
    heap.push(Reverse((octile(cm, s, g).to_bits(), s as u32)));
    let r = cm.resolution_m as f32;
    let escape = |i: usize| {
        let c = cm.center_of(i);
        (c[0] - start[0]).hypot(c[1] - start[1]) <= ESCAPE_RADIUS_M
    };
    while let Some(Reverse((f_bits, i))) = heap.pop() {
        let i = i as usize;
        if i == g {
            let mut path = vec![g];
            let mut at = g;
            while at != s {
                at = came[at] as usize;
                path.push(at);
            }
            path.reverse();
            return Ok(path);
        }
        let here = cost[i];
        if f32::from_bits(f_bits) > here + octile(cm, i, g) + 1e-4 {
            continue; // a stale entry
        }
        let (cx, cy) = ((i % cm.width) as i64, (i / cm.width) as i64);
        for &(dx, dy, layer) in &MOVES {
            let (nx, ny) = (cx + i64::from(dx), cy + i64::from(dy));
            let Some(j) = cm.index(nx, ny) else {
                continue;
            };
            if let Some((mask, cw)) = band {
                let f = COARSE_FACTOR as i64;
                if !mask[(ny / f) as usize * cw + (nx / f) as usize] {
                    continue;
                }
            }
            let extra = cm.extra_cost(j);
            if !extra.is_finite() {
                continue;
            }
            let free_here = !cm.blocked(i, layer) || escape(i);
            let free_there = !cm.blocked(j, layer) || escape(j);
            if !(free_here && free_there) {
                continue;
            }
            let len = if dx != 0 && dy != 0 {
                r * std::f32::consts::SQRT_2
            } else {
                r
            };
            let c = here + len * (1.0 + extra);
            if c < cost[j] {
                cost[j] = c;
                came[j] = i as u32;
                heap.push(Reverse(((c + octile(cm, j, g)).to_bits(), j as u32)));
            }
        }
    }
    Err(PlanError::Unreachable)
}

/// The longest straight segment kept: waypoints at least this often make a path the
/// controller can follow around gentle curves, and bound the shortcut search.
const MAX_SEGMENT_M: f64 = 5.0;

/// Pulls a cell path tight (see the module notes); returns map points.
///
/// From each kept point, shortcuts are tried to ever farther cells and the last one that is
/// clear and no costlier than the cells it skips is kept; the search from a point stops at
/// the first blocked segment, which keeps the work near-linear in the path length.
fn shortcut(cm: &Costmap, cells: &[usize], start: [f64; 2], goal: [f64; 2]) -> Vec<[f64; 2]> {
    let mut pts: Vec<[f64; 2]> = cells.iter().map(|&c| cm.center_of(c)).collect();
    if let Some(first) = pts.first_mut() {
        *first = start;
    }
    if let Some(last) = pts.last_mut() {
        *last = goal;
    }
    // cum[j]: cost along the cell path from its start to cell j.
    let mut cum = vec![0.0; pts.len()];
    for j in 1..pts.len() {
        cum[j] = cum[j - 1] + cm.segment_cost(pts[j - 1], pts[j]);
    }
    let mut out = vec![pts[0]];
    let mut i = 0;
    while i + 1 < pts.len() {
        let mut best = i + 1;
        for j in i + 2..pts.len() {
            let (a, b) = (pts[i], pts[j]);
            if (b[0] - a[0]).hypot(b[1] - a[1]) > MAX_SEGMENT_M || !cm.segment_free(a, b) {
                break;
            }
            if cm.segment_cost(pts[i], pts[j]) <= cum[j] - cum[i] + 1e-6 {
                best = j;
            }
        }
        out.push(pts[best]);
        i = best;
    }
    out
}

/// The fine cells of a path: a coarse route first, then a full-resolution search in a band
/// around it, then (only if that finds nothing) the whole map.
fn coarse_to_fine(cm: &Costmap, start: [f64; 2], goal: [f64; 2]) -> Result<Vec<usize>, PlanError> {
    let Some(coarse) = cm.coarse() else {
        return search(cm, start, goal, None);
    };
    let route = match search(coarse, start, goal, None) {
        Ok(route) => route,
        // Optimistic: if even the coarse copy has no way, neither does the map; but let the
        // full search name the reason (goal blocked, outside, unreachable).
        Err(_) => return search(cm, start, goal, None),
    };
    let mut band_coarse = vec![false; coarse.width * coarse.height];
    for &c in &route {
        let (cx, cy) = ((c % coarse.width) as i64, (c / coarse.width) as i64);
        for dy in -BAND_CELLS..=BAND_CELLS {
            for dx in -BAND_CELLS..=BAND_CELLS {
                if let Some(j) = coarse.index(cx + dx, cy + dy) {
                    band_coarse[j] = true;
                }
            }
        }
    }
    match search(cm, start, goal, Some((&band_coarse, coarse.width))) {
        Ok(cells) => Ok(cells),
        Err(PlanError::Unreachable) => search(cm, start, goal, None),
        Err(e) => Err(e),
    }
}

/// Plans from `start` to `goal` through `via` points in order; map points in, map points out.
pub fn plan(
    cm: &Costmap,
    start: [f64; 2],
    goal: [f64; 2],
    via: &[[f64; 2]],
) -> Result<Vec<[f64; 2]>, PlanError> {
    let mut stops: Vec<[f64; 2]> = via.to_vec();
    stops.push(goal);
    let mut from = start;
    let mut path = vec![start];
    for to in stops {
        let cells = coarse_to_fine(cm, from, to)?;
        let leg = shortcut(cm, &cells, from, to);
        path.extend(leg.into_iter().skip(1));
        from = to;
    }
    Ok(path)
}

#[cfg(test)]
mod tests {
    use conav_protocol::grid::{OccupancyGrid, OCCUPIED};
    use conav_protocol::messages::{Preferences, Zone};

    use super::*;

    /// A 10 m × 4 m room at 5 cm with a wall across the middle that leaves a gap at `gap_y`.
    fn room(gap_y: f64, gap_m: f64) -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.05, 200, 80, [0.0, 0.0, 0.0]);
        for cy in 0..80u32 {
            for cx in 0..200u32 {
                let (x, y) = g.center_of(cx, cy);
                let border = cx == 0 || cy == 0 || cx == 199 || cy == 79;
                let wall = (x - 5.0).abs() < 0.1 && (y - gap_y).abs() > gap_m / 2.0;
                if border || wall {
                    g.cells[(cy * 200 + cx) as usize] = OCCUPIED;
                }
            }
        }
        g
    }

    fn chair_costmap(grid: &OccupancyGrid) -> Costmap {
        Costmap::new(grid, 0.87, 0.64, 0.05)
    }

    #[test]
    fn goes_through_the_gap_and_keeps_the_footprint_clear() {
        let cm = chair_costmap(&room(1.0, 1.2));
        let path = plan(&cm, [1.0, 3.0], [9.0, 3.0], &[]).unwrap();
        assert_eq!(*path.first().unwrap(), [1.0, 3.0]);
        assert_eq!(*path.last().unwrap(), [9.0, 3.0]);
        let crossing = path
            .windows(2)
            .find(|w| (w[0][0] - 5.0) * (w[1][0] - 5.0) <= 0.0)
            .unwrap();
        let f = (5.0 - crossing[0][0]) / (crossing[1][0] - crossing[0][0]);
        let y = crossing[0][1] + f * (crossing[1][1] - crossing[0][1]);
        assert!((y - 1.0).abs() < 0.2, "crosses the wall at y = {y}");
        for w in path.windows(2) {
            assert!(cm.segment_free(w[0], w[1]), "{w:?}");
        }
    }

    #[test]
    fn a_gap_narrower_than_the_chair_is_no_way_through() {
        // 0.6 m is less than the chair's 0.64 m width.
        let cm = chair_costmap(&room(2.0, 0.6));
        assert_eq!(
            plan(&cm, [1.0, 2.0], [9.0, 2.0], &[]),
            Err(PlanError::Unreachable)
        );
        // 0.8 m fits sideways-on but not with margins at 45°; straight through it fits.
        let cm = chair_costmap(&room(2.0, 0.85));
        assert!(plan(&cm, [1.0, 2.0], [9.0, 2.0], &[]).is_ok());
    }

    #[test]
    fn preferences_shape_the_path() {
        let mut cm = chair_costmap(&room(2.0, 3.6));
        // A no-go zone over the straight line forces a detour.
        cm.set_preferences(Preferences {
            no_go: vec![Zone {
                min: [2.5, 1.0],
                max: [3.5, 3.0],
            }],
            ..Preferences::default()
        });
        let path = plan(&cm, [1.0, 2.0], [9.0, 2.0], &[]).unwrap();
        for w in path.windows(2) {
            for k in 0..=20 {
                let f = f64::from(k) / 20.0;
                let p = [
                    w[0][0] + f * (w[1][0] - w[0][0]),
                    w[0][1] + f * (w[1][1] - w[0][1]),
                ];
                assert!(
                    !(2.5..=3.5).contains(&p[0]) || !(1.0..=3.0).contains(&p[1]),
                    "{p:?} in the no-go zone"
                );
            }
        }
        // A via point is visited.
        let path = plan(&cm, [1.0, 2.0], [9.0, 2.0], &[[6.0, 3.2]]).unwrap();
        assert!(path.contains(&[6.0, 3.2]));
        // Wanting more clearance from walls keeps the path off the room's edge.
        let near_wall = plan(&cm, [1.0, 0.6], [9.0, 0.6], &[]).unwrap();
        let mut wide = cm.clone();
        wide.set_preferences(Preferences {
            wall_distance_m: 1.5,
            wall_weight: 5.0,
            ..Preferences::default()
        });
        let kept_off = plan(&wide, [1.0, 0.6], [9.0, 0.6], &[]).unwrap();
        let max_y = |p: &[[f64; 2]]| p.iter().map(|q| q[1]).fold(0.0, f64::max);
        assert!(
            max_y(&kept_off) > max_y(&near_wall) + 0.3,
            "{kept_off:?} vs {near_wall:?}"
        );
    }

    #[test]
    fn goals_in_walls_or_outside_are_refused() {
        let cm = chair_costmap(&room(2.0, 1.2));
        assert!(matches!(
            plan(&cm, [1.0, 2.0], [5.0, 0.3], &[]),
            Err(PlanError::GoalBlocked(..))
        ));
        assert!(matches!(
            plan(&cm, [1.0, 2.0], [50.0, 2.0], &[]),
            Err(PlanError::OutsideMap { .. })
        ));
    }
}
