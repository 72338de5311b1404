//! The global planner: A* over the footprint-aware costmap, then shortcutting.
//!
//! The search runs coarse to fine: first on an optimistic copy at 4× the cell size, then at
//! full resolution inside a band around that route; if the band holds no way through (the
//! coarse copy was too optimistic), over the whole map. The answer is the same kind either
//! way: a path the chair's footprint fits along at full resolution.
//!
//! Each of the eight grid moves must leave the chair's footprint clear at that move's
//! heading, at both ends. Moves cost their length times (1 + the preference cost of the cell
//! entered); the octile distance is the heuristic, which never overestimates (on a big
//! map's coarse copy, the landmarks' tighter bound, [`super::landmarks`]). The cell path
//! is then pulled tight: a shortcut is taken only when the straight segment is clear for
//! the chair and costs no more than the cells it replaces, so the rider's preferences
//! survive the smoothing. Via points are visited in order.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use thiserror::Error;

use super::costmap::{Costmap, COARSE_FACTOR, MOVES};
use super::landmarks::{key, unkey, Landmarks};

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

/// Half-width of the band searched at full resolution around the coarse route (coarse cells).
const BAND_CELLS: i64 = 4;

/// How much a landmark bound is stretched to order ways of equal cost (see [`search`]).
const LANDMARK_TIE_BREAK: f32 = 1e-3;

/// The coarse cells a fine search may enter, each numbered (`u32::MAX`: not in the band),
/// with the coarse copy's width. A fine search keeps its costs for those cells only, packed
/// by that number: a band along a route across a building is a few hundred thousand cells
/// where the map has millions, and a search that allocated (and the kernel zeroed) costs
/// for every cell spent most of its time there.
struct Band {
    slot: Vec<u32>,
    slots: usize,
    coarse_width: usize,
}

impl Band {
    /// The band's number of the coarse cell over fine cell (x, y), if it is in the band.
    fn coarse_slot(&self, x: usize, y: usize) -> Option<usize> {
        let f = COARSE_FACTOR;
        let s = self.slot[(y / f) * self.coarse_width + x / f];
        (s != u32::MAX).then_some(s as usize)
    }

    /// The blocked layers (bits) and extra cost of each of the band's fine cells of `cm`,
    /// numbered as the search numbers them; cells beyond the map's edge blocked.
    fn gather(&self, cm: &Costmap) -> (Vec<u8>, Vec<f32>) {
        let f = COARSE_FACTOR;
        let n = self.slots * f * f;
        let (mut bits, mut extra) = (vec![0b1111u8; n], vec![f32::INFINITY; n]);
        for (c, &k) in self.slot.iter().enumerate() {
            if k == u32::MAX {
                continue;
            }
            let (cx, cy) = (c % self.coarse_width, c / self.coarse_width);
            for dy in 0..f {
                for dx in 0..f {
                    let (x, y) = (cx * f + dx, cy * f + dy);
                    if x < cm.width && y < cm.height {
                        let (i, at) = (y * cm.width + x, k as usize * f * f + dy * f + dx);
                        bits[at] = cm.blocked_bits(i);
                        extra[at] = cm.extra_cost(i);
                    }
                }
            }
        }
        (bits, extra)
    }
}

/// The cells of the cheapest path from `start` to `goal` (map points), searching only the
/// fine cells of `band`, when one is given, guided by `marks` (landmarks of `cm`) if any.
///
/// The heuristic is the octile distance, which never overestimates (a coarse copy's cost
/// to go, tried as a guide inside the band, is not consistent at the coarse cells' edges
/// and made the search pop more cells, not fewer), or on a big map's coarse copy the
/// greater of it and the landmarks' bound ([`super::landmarks`]).
fn search(
    cm: &Costmap,
    start: [f64; 2],
    goal: [f64; 2],
    band: Option<&Band>,
    marks: Option<&Landmarks>,
) -> Result<Vec<usize>, PlanError> {
    let show = |p: [f64; 2]| format!("({:.2}, {:.2})", p[0], p[1]);
    let outside = |what, p: [f64; 2]| PlanError::OutsideMap { what, at: show(p) };
    let s = cm.cell_of(start).ok_or_else(|| outside("start", start))?;
    let g = cm.cell_of(goal).ok_or_else(|| outside("goal", goal))?;
    if cm.blocked_all(g) || !cm.extra_cost(g).is_finite() {
        return Err(PlanError::GoalBlocked(show(goal)));
    }
    let (w, f) = (cm.width, COARSE_FACTOR);
    let n = band.map_or(w * cm.height, |b| b.slots * f * f);
    // Where cell (x, y) keeps its cost and whence it came; None: outside the band.
    let (gx, gy) = (g % w, g / w);
    let r = cm.resolution_m as f32;
    let place = |x: usize, y: usize| -> Option<usize> {
        match band {
            None => Some(y * w + x),
            Some(b) => {
                let k = b.coarse_slot(x, y)?;
                Some(k * f * f + (y % f) * f + x % f)
            }
        }
    };
    let heuristic = |x: usize, y: usize| -> f32 {
        let (dx, dy) = (x.abs_diff(gx) as f32, y.abs_diff(gy) as f32);
        let octile = r * (dx.max(dy) + (std::f32::consts::SQRT_2 - 1.0) * dx.min(dy));
        match marks {
            None => octile,
            // Near-exact: of the many ways that cost the same (a building's corridors hold
            // many), the one nearer the goal is opened first (the bound stretched by 1 in
            // 1000 of itself), or all of them are.
            Some(m) => octile.max(m.lower_bound(y * w + x, g)) * (1.0 + LANDMARK_TIE_BREAK),
        }
    };
    // A band's search reads its cells' blocked layers and costs from copies numbered as its
    // own costs are: a few hundred thousand cells that stay in the cache, where the map's
    // layers across a building are tens of megabytes.
    let local = band.map(|b| b.gather(cm));
    let blocked = |j: usize, j_at: usize, layer: usize| match &local {
        Some((bits, _)) => bits[j_at] >> layer & 1 != 0,
        None => cm.blocked(j, layer),
    };
    let extra_cost = |j: usize, j_at: usize| match &local {
        Some((_, extra)) => extra[j_at],
        None => cm.extra_cost(j),
    };
    let mut cost = vec![f32::INFINITY; n];
    let mut came = vec![u32::MAX; n];
    // Expanded cells: the first time a cell comes off the heap its cost is the least it
    // can have (the heuristic is consistent), so it is never expanded again.
    let mut closed = vec![false; n];
    let mut heap = BinaryHeap::new();
    let Some(s_at) = place(s % w, s / w) else {
        return Err(PlanError::Unreachable);
    };
    cost[s_at] = 0.0;
    heap.push(Reverse(key(heuristic(s % w, s / w), s)));
    let escape = |i: usize| {
        let c = cm.center_of(i);
        (c[0] - start[0]).hypot(c[1] - start[1]) <= ESCAPE_RADIUS_M
    };
    while let Some(Reverse(k)) = heap.pop() {
        let (i, _) = unkey(k);
        let (cx, cy) = (i % w, i / w);
        // Every cell pushed has its place.
        let i_at = place(cx, cy).unwrap_or(s_at);
        if i == g {
            let mut path = vec![g];
            let (mut cell, mut cell_at) = (g, i_at);
            while cell != s {
                cell = came[cell_at] as usize;
                cell_at = place(cell % w, cell / w).unwrap_or(s_at);
                path.push(cell);
            }
            path.reverse();
            return Ok(path);
        }
        if std::mem::replace(&mut closed[i_at], true) {
            continue; // expanded already: a stale entry
        }
        let here = cost[i_at];
        let mut free_here = [false; 4];
        for (layer, free) in free_here.iter_mut().enumerate() {
            *free = !blocked(i, i_at, layer);
        }
        let escapes_here = free_here.contains(&false) && escape(i);
        for &(dx, dy, layer) in &MOVES {
            let Some(j) = cm.index(cx as i64 + i64::from(dx), cy as i64 + i64::from(dy)) else {
                continue;
            };
            if !(free_here[layer] || escapes_here) {
                continue;
            }
            let (jx, jy) = (j % w, j / w);
            let Some(j_at) = place(jx, jy) else {
                continue;
            };
            if closed[j_at] {
                continue;
            }
            let extra = extra_cost(j, j_at);
            if !extra.is_finite() || (blocked(j, j_at, layer) && !escape(j)) {
                continue;
            }
            let len = if dx != 0 && dy != 0 {
                r * std::f32::consts::SQRT_2
            } else {
                r
            };
            let c = here + len * (1.0 + extra);
            if c < cost[j_at] {
                cost[j_at] = c;
                came[j_at] = i as u32;
                heap.push(Reverse(key(c + heuristic(jx, jy), j)));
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
        // The clear segments from i end at the first blocked one; of them, the farthest
        // that costs no more is kept, so their costs are tried from the far end down.
        let a = pts[i];
        let clear = (i + 2..pts.len())
            .find(|&j| {
                let b = pts[j];
                (b[0] - a[0]).hypot(b[1] - a[1]) > MAX_SEGMENT_M || !cm.segment_free(a, b)
            })
            .unwrap_or(pts.len());
        let best = (i + 2..clear)
            .rev()
            .find(|&j| cm.segment_cost(a, pts[j]) <= cum[j] - cum[i] + 1e-6)
            .unwrap_or(i + 1);
        out.push(pts[best]);
        i = best;
    }
    out
}

/// The fine cells of a path: a coarse route first, then a full-resolution search in a band
/// around it, then (only if that finds nothing) the whole map.
fn coarse_to_fine(cm: &Costmap, start: [f64; 2], goal: [f64; 2]) -> Result<Vec<usize>, PlanError> {
    let Some(coarse) = cm.coarse() else {
        return search(cm, start, goal, None, None);
    };
    let route = match search(coarse, start, goal, None, cm.landmarks()) {
        Ok(route) => route,
        // Optimistic: if even the coarse copy has no way, neither does the map; but let the
        // full search name the reason (goal blocked, outside, unreachable).
        Err(_) => return search(cm, start, goal, None, None),
    };
    let mut band = Band {
        slot: vec![u32::MAX; coarse.width * coarse.height],
        slots: 0,
        coarse_width: coarse.width,
    };
    for &c in &route {
        let (cx, cy) = ((c % coarse.width) as i64, (c / coarse.width) as i64);
        for dy in -BAND_CELLS..=BAND_CELLS {
            for dx in -BAND_CELLS..=BAND_CELLS {
                if let Some(j) = coarse.index(cx + dx, cy + dy) {
                    if band.slot[j] == u32::MAX {
                        band.slot[j] = band.slots as u32;
                        band.slots += 1;
                    }
                }
            }
        }
    }
    match search(cm, start, goal, Some(&band), None) {
        Ok(cells) => Ok(cells),
        Err(PlanError::Unreachable) => search(cm, start, goal, None, None),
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

/// How far a corner the chair cannot turn on is looked to be moved (m), in steps of …
const MOVE_CORNER_M: f64 = 1.5;
/// … this (m), and how many points of the path before or after it may be cut short.
const MOVE_CORNER_STEP_M: f64 = 0.05;
const MOVE_CORNER_POINTS: usize = 4;

fn heading(a: [f64; 2], b: [f64; 2]) -> f64 {
    (b[1] - a[1]).atan2(b[0] - a[0])
}

/// Where `path` turns by more than `min_turn_rad` the chair turns in place
/// (`control::reference::TurnInPlace`). A corner where it cannot, its footprint sweeping a
/// wall on the way round, is moved to where it can: back along the leg that leaves it,
/// joined by a clear straight segment to a point before it, or on along the leg that
/// comes to it, joined to a point after it; the nearest such place, with the points
/// between left out. (A door off a corridor, planned to diagonally, has its corners in
/// the doorway, where a chair cannot turn: moved back along the line through the door,
/// the chair turns in the corridor and drives through straight.) A corner that cannot be
/// moved is left.
pub fn turnable(cm: &Costmap, path: &[[f64; 2]], min_turn_rad: f64) -> Vec<[f64; 2]> {
    let mut pts = path.to_vec();
    let mut i = 1;
    while i + 1 < pts.len() {
        let (a, v, b) = (pts[i - 1], pts[i], pts[i + 1]);
        if turns(cm, v, heading(a, v), heading(v, b), min_turn_rad) {
            i += 1;
            continue;
        }
        match moved_corner(cm, &pts, i, min_turn_rad) {
            Some((keep, q, resume)) => {
                let mut next = pts[..=keep].to_vec();
                next.push(q);
                next.extend_from_slice(&pts[resume..]);
                pts = next;
                i = keep + 2;
            }
            None => i += 1,
        }
    }
    pts
}

/// True when the chair at `c` can turn from `from` to `to`: a gentle bend (the MPC rounds
/// it), or a corner with room to turn on.
fn turns(cm: &Costmap, c: [f64; 2], from: f64, to: f64, min_turn_rad: f64) -> bool {
    crate::geometry::wrap_angle(to - from).abs() <= min_turn_rad || cm.turn_free(c, from, to)
}

/// How far across its leg a moved corner may be shifted to centre the leg (m).
const CENTRE_M: f64 = 0.15;

/// `q` shifted across the leg q → `b` (1 cm steps, within [`CENTRE_M`], where it still
/// `fits`) to where the leg passes farthest from what blocks it: a corner moved back from
/// a doorway, whose leg was pulled tight past one jamb, sends the chair through the middle.
fn centred(cm: &Costmap, q: [f64; 2], b: [f64; 2], fits: impl Fn([f64; 2]) -> bool) -> [f64; 2] {
    let d = [b[0] - q[0], b[1] - q[1]];
    let len = d[0].hypot(d[1]).max(1e-9);
    let across = [-d[1] / len, d[0] / len];
    let clearance = |q: [f64; 2]| cm.segment_clearance(q, b, 1.0);
    let reach = (CENTRE_M / 0.01).round() as i32;
    let mut best = (clearance(q), q);
    // Nearest shifts first, so that of equal clearances the least shift is kept.
    for o in (1..=reach).flat_map(|o| [o, -o]) {
        let s = f64::from(o) * 0.01;
        let p = [q[0] + s * across[0], q[1] + s * across[1]];
        let c = clearance(p);
        if c > best.0 && fits(p) {
            best = (c, p);
        }
    }
    best.1
}

/// Where corner `i` of `pts` can go (see [`turnable`]): the last point kept before it, the
/// corner, and the first point kept after it.
fn moved_corner(
    cm: &Costmap,
    pts: &[[f64; 2]],
    i: usize,
    min_turn_rad: f64,
) -> Option<(usize, [f64; 2], usize)> {
    let (a, v, b) = (pts[i - 1], pts[i], pts[i + 1]);
    let unit = |p: [f64; 2], q: [f64; 2]| {
        let d = [q[0] - p[0], q[1] - p[1]];
        let n = d[0].hypot(d[1]).max(1e-9);
        [d[0] / n, d[1] / n]
    };
    let (out, inward) = (unit(v, b), unit(a, v));
    let steps = (MOVE_CORNER_M / MOVE_CORNER_STEP_M).round() as usize;
    let (mut back, mut on) = (true, true);
    for k in 1..=steps {
        let s = k as f64 * MOVE_CORNER_STEP_M;
        // Back along the leg that leaves the corner, reached from a point before it.
        let q = [v[0] - s * out[0], v[1] - s * out[1]];
        back = back && cm.segment_free(q, b);
        if back {
            for j in (i.saturating_sub(MOVE_CORNER_POINTS)..i).rev() {
                let p = pts[j];
                let fits = |q: [f64; 2]| {
                    let there = heading(p, q);
                    cm.segment_free(p, q)
                        && cm.segment_free(q, b)
                        && turns(cm, q, there, heading(q, b), min_turn_rad)
                        && (j == 0 || turns(cm, p, heading(pts[j - 1], p), there, min_turn_rad))
                };
                if fits(q) {
                    return Some((j, centred(cm, q, b, fits), i + 1));
                }
            }
        }
        // On along the leg that comes to it, to a point after it.
        let q = [v[0] + s * inward[0], v[1] + s * inward[1]];
        on = on && cm.segment_free(a, q);
        if on {
            for j in i + 1..(i + 1 + MOVE_CORNER_POINTS).min(pts.len()) {
                let n = pts[j];
                let there = heading(q, n);
                if cm.segment_free(q, n)
                    && turns(cm, q, heading(a, q), there, min_turn_rad)
                    && (j + 1 == pts.len()
                        || turns(cm, n, there, heading(n, pts[j + 1]), min_turn_rad))
                {
                    return Some((i - 1, q, j));
                }
            }
        }
        if !back && !on {
            break;
        }
    }
    None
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
    fn a_goal_beyond_the_known_map_is_planned_through_unknown_space() {
        // The far third of the room has not been seen, its border wall included.
        let mut grid = room(1.0, 1.2);
        for cy in 0..80 {
            for cx in 140..200 {
                grid.cells[cy * 200 + cx] = conav_protocol::grid::UNKNOWN;
            }
        }
        let cm = chair_costmap(&grid);
        let path = plan(&cm, [1.0, 3.0], [9.0, 3.0], &[]).expect("through the unknown");
        assert_eq!(*path.last().unwrap(), [9.0, 3.0]);
        // Through the gap in the known wall all the same: the known map shuts the rest.
        assert!(
            path.iter().any(|p| (p[0] - 5.0).abs() < 1.0 && p[1] < 2.0),
            "{path:?}"
        );
        // A known wall with no gap closes the way, unknown beyond it or not.
        let mut shut = room(1.0, 0.0);
        for cy in 0..80 {
            for cx in 140..200 {
                shut.cells[cy * 200 + cx] = conav_protocol::grid::UNKNOWN;
            }
        }
        assert_eq!(
            plan(&chair_costmap(&shut), [1.0, 3.0], [9.0, 3.0], &[]),
            Err(PlanError::Unreachable)
        );
        // A way through unknown space costs more than the same way known.
        let known = chair_costmap(&room(1.0, 1.2));
        let cost = |cm: &Costmap| {
            let p = plan(cm, [1.0, 3.0], [9.0, 3.0], &[]).unwrap();
            p.windows(2)
                .map(|w| cm.segment_cost(w[0], w[1]))
                .sum::<f64>()
        };
        assert!(
            cost(&cm) > cost(&known) + 1.5,
            "{} vs {}",
            cost(&cm),
            cost(&known)
        );
    }

    /// The cost of a cell path of `cm` as the search counts it.
    fn cost_of(cm: &Costmap, cells: &[usize]) -> f32 {
        let r = cm.resolution_m as f32;
        cells
            .windows(2)
            .map(|w| {
                let diagonal =
                    w[0] % cm.width != w[1] % cm.width && w[0] / cm.width != w[1] / cm.width;
                let len = if diagonal {
                    r * std::f32::consts::SQRT_2
                } else {
                    r
                };
                len * (1.0 + cm.extra_cost(w[1]))
            })
            .sum()
    }

    /// The landmarks of `cm` bound the cost from cells across the floor to `goal` (each
    /// found by a search without them) and leave the coarse search's cost as it was.
    fn landmarks_bound(cm: &Costmap, start: [f64; 2], goal: [f64; 2]) {
        let marks = cm.landmarks().expect("a floor this big has landmarks");
        let coarse = cm.coarse().unwrap();
        let g = coarse.cell_of(goal).unwrap();
        let mut tried = 0;
        for k in 0..60 {
            let p = [
                2.0 + 1.6 * f64::from(k),
                2.0 + 36.0 * f64::from(k % 7) / 6.0,
            ];
            let Ok(cells) = search(coarse, p, goal, None, None) else {
                continue; // in a wall
            };
            let bound = marks.lower_bound(coarse.cell_of(p).unwrap(), g);
            let cost = cost_of(coarse, &cells);
            assert!(
                bound <= cost + 1e-3,
                "from {p:?}: bound {bound} over the cost {cost}"
            );
            tried += 1;
        }
        assert!(tried > 40, "{tried} starts");
        let guided = search(coarse, start, goal, None, Some(marks)).unwrap();
        let plain = search(coarse, start, goal, None, None).unwrap();
        let (a, b) = (cost_of(coarse, &guided), cost_of(coarse, &plain));
        assert!(
            (a - b).abs() <= b * LANDMARK_TIE_BREAK,
            "{a} guided, {b} without landmarks"
        );
    }

    #[test]
    fn landmarks_bound_the_cost_to_go_and_keep_the_least_cost() {
        let mut cm = chair_costmap(&crate::planning::floors::long_floor());
        let (start, goal) = ([2.0, 2.0], [98.0, 38.0]);
        landmarks_bound(&cm, start, goal);
        // A sensed board only adds cost: the tables stay, and still bound.
        let board: Vec<[f64; 2]> = (0..30).map(|k| [50.0, 5.0 + 0.05 * f64::from(k)]).collect();
        let made = std::ptr::from_ref(cm.landmarks().unwrap());
        cm.set_sensed(&board);
        assert!(
            std::ptr::eq(made, cm.landmarks().unwrap()),
            "the tables were made again"
        );
        landmarks_bound(&cm, start, goal);
        cm.set_sensed(&[]);
        assert!(
            std::ptr::eq(made, cm.landmarks().unwrap()),
            "the tables were made again"
        );
        // Preferences that cost less near walls make the old tables overestimate: they are
        // made void, and made again under the new costs.
        cm.set_preferences(Preferences {
            wall_weight: 0.0,
            ..Preferences::default()
        });
        landmarks_bound(&cm, start, goal);
    }

    #[test]
    fn landmarks_are_not_made_while_a_sensed_obstacle_is_marked() {
        let mut cm = chair_costmap(&crate::planning::floors::long_floor());
        cm.set_sensed(&[[50.0, 5.0]]);
        assert!(cm.landmarks().is_none());
        cm.set_sensed(&[]);
        assert!(cm.landmarks().is_some());
        // A small map has none: it plans fast without them.
        assert!(chair_costmap(&room(1.0, 1.2)).landmarks().is_none());
    }

    /// A 1.5 m corridor along the south wall of a 10 m × 6 m floor at 5 cm, and in its
    /// north wall (15 cm thick) a 0.9 m door at x = 6 to the room beyond.
    fn door_off_a_corridor() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.05, 200, 120, [0.0, 0.0, 0.0]);
        for cy in 0..120u32 {
            for cx in 0..200u32 {
                let (x, y) = g.center_of(cx, cy);
                let border = x < 0.15 || y < 0.15 || x > 9.85 || y > 5.85;
                let wall = (1.65..1.8).contains(&y) && !(5.55..6.45).contains(&x);
                if border || wall {
                    g.cells[(cy * 200 + cx) as usize] = OCCUPIED;
                }
            }
        }
        g
    }

    #[test]
    fn a_corner_the_chair_cannot_turn_on_is_moved_to_where_it_can() {
        let cm = chair_costmap(&door_off_a_corridor());
        let (start, goal) = ([1.5, 0.9], [6.0, 4.2]);
        let path = plan(&cm, start, goal, &[]).unwrap();
        let min_turn = 0.5;
        let corners = |p: &[[f64; 2]]| -> Vec<([f64; 2], bool)> {
            p.windows(3)
                .filter(|w| {
                    crate::geometry::wrap_angle(heading(w[1], w[2]) - heading(w[0], w[1])).abs()
                        > min_turn
                })
                .map(|w| {
                    (
                        w[1],
                        cm.turn_free(w[1], heading(w[0], w[1]), heading(w[1], w[2])),
                    )
                })
                .collect()
        };
        // Pulled tight, the path comes to the door on a diagonal and turns in the doorway,
        // where the chair has no room to.
        assert!(corners(&path).iter().any(|(_, free)| !free), "{path:?}");
        let moved = turnable(&cm, &path, min_turn);
        let turns = corners(&moved);
        assert!(
            !turns.is_empty() && turns.iter().all(|(_, free)| *free),
            "{moved:?}"
        );
        // The last turn is in the corridor, and the way on goes through the door's middle.
        let (last, _) = *turns.last().unwrap();
        assert!(last[1] < 1.3, "{moved:?}");
        let through = moved
            .windows(2)
            .find(|w| w[0][1] < 1.65 && w[1][1] > 1.8)
            .unwrap();
        let f = (1.72 - through[0][1]) / (through[1][1] - through[0][1]);
        let x = through[0][0] + f * (through[1][0] - through[0][0]);
        assert!(
            (x - 6.0).abs() < 0.03,
            "through the door at x = {x}: {moved:?}"
        );
        for w in moved.windows(2) {
            assert!(cm.segment_free(w[0], w[1]), "{w:?}");
        }
        assert_eq!((moved[0], *moved.last().unwrap()), (start, goal));
        // A path whose corners the chair can turn on is left as it is.
        assert_eq!(turnable(&cm, &moved, min_turn), moved);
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
