//! Landmark lower bounds (ALT: A*, landmarks, the triangle inequality) for the coarse search
//! on a big map.
//!
//! In a building of corridors the octile distance falls far short of the way round, and
//! every corridor cell between start and goal lies on some path of the least cost: the
//! coarse search on a campus floor expanded a third of the building for one plan. A table
//! of the distance from each of a few landmarks to every cell bounds the cost to go from
//! below: for a landmark L, the way from L to the goal is at most the way from L to the
//! cell plus the way on, so d(cell → goal) ≥ d(L → goal) − d(L → cell). Where the goal
//! lies beyond the cell as seen from a landmark, the bound is the cost itself.
//!
//! The tables are costs as the search counts them (length times one plus the cell's extra
//! cost) on the coarse copy as it was when they were made: a later map that blocks at least
//! as much and costs at least as much everywhere (a sensed obstacle) is bounded all the
//! same. A change that frees a cell the tables took as blocked, or makes one cheaper (the
//! rider's preferences, unknown space seen), voids them ([`Landmarks::still_bounds`]); the
//! planner then falls back to the octile distance, exact as before, only slower. Tables of
//! lengths alone would survive every change, and bound nothing: the preference cost near
//! walls and doors added 3.5 m to a 300 m plan across a campus, and every cell that a
//! detour of under 3.5 m reaches was opened, more than with the octile distance. The
//! chair's escape from a start cell it blocks is not in the tables; the coarse route is a
//! guide for the band search, which is exact in its band.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Landmarks per map: the tables take this many searches of the whole coarse copy to make
/// and this many distances a cell (32 bytes, one cache line's half, read at once).
pub const COUNT: usize = 8;

/// Coarse copies of at least this many cells get landmarks (a 100 m × 40 m floor at 5 cm
/// has 50,000 coarse cells); a smaller map plans in a few milliseconds without them.
pub const MIN_CELLS: usize = 50_000;

/// A search's heap entry: the cost (never negative, so its bits order as the numbers do)
/// above the cell's index, which breaks ties. One word compares in one instruction where
/// the pair took two.
pub fn key(cost: f32, cell: usize) -> u64 {
    (u64::from(cost.to_bits()) << 32) | cell as u64
}

/// The cell and the cost of an entry made by [`key`].
pub fn unkey(k: u64) -> (usize, f32) {
    (
        (k & u64::from(u32::MAX)) as usize,
        f32::from_bits((k >> 32) as u32),
    )
}

/// What the tables are made over (the planner's coarse copy): cells, what each blocks and
/// costs, and the moves between them as the planner's search takes them.
pub trait Graph {
    fn cells(&self) -> usize;
    /// The heading layers blocked at `cell` (one bit each) and its extra cost.
    fn state(&self, cell: usize) -> (u8, f32);
    /// The moves out of `cell` (both ends free at the move's heading, the cell entered not
    /// a no-go) with their costs, into `out`.
    fn moves(&self, cell: usize, out: &mut Vec<(usize, f32)>);
}

#[derive(Debug)]
pub struct Landmarks {
    /// d(landmark k → cell) at `dist[cell][k]`; infinite where there is no way.
    dist: Vec<[f32; COUNT]>,
    /// The heading layers (one bit each) blocked at each cell when the tables were made.
    blocked: Vec<u8>,
    /// Each cell's extra cost then.
    extra: Vec<f32>,
    /// The landmarks' cells, each as far from the ones before it as the map allows.
    pub cells: Vec<usize>,
}

/// A cell of the largest set of cells the moves connect (the building, not a pocket
/// between its walls), if any cell is free.
fn in_largest_part(g: &impl Graph) -> Option<usize> {
    let n = g.cells();
    let mut seen = vec![false; n];
    let mut best: Option<(usize, usize)> = None;
    let (mut stack, mut out) = (Vec::new(), Vec::new());
    for first in 0..n {
        if seen[first] || g.state(first).0 == 0b1111 {
            continue;
        }
        seen[first] = true;
        stack.push(first);
        let mut size = 0;
        while let Some(i) = stack.pop() {
            size += 1;
            g.moves(i, &mut out);
            for &(j, _) in &out {
                if !std::mem::replace(&mut seen[j], true) {
                    stack.push(j);
                }
            }
        }
        if best.is_none_or(|(_, most)| size > most) {
            best = Some((first, size));
        }
    }
    best.map(|(cell, _)| cell)
}

/// The cost of the cheapest way from `from` to every cell of `g` (Dijkstra).
fn distances(g: &impl Graph, from: usize) -> Vec<f32> {
    let mut d = vec![f32::INFINITY; g.cells()];
    let mut out = Vec::new();
    let mut heap = BinaryHeap::new();
    d[from] = 0.0;
    heap.push(Reverse(key(0.0, from)));
    while let Some(Reverse(k)) = heap.pop() {
        let (i, here) = unkey(k);
        if here > d[i] {
            continue; // a stale entry: the cell was reached for less since
        }
        g.moves(i, &mut out);
        for &(j, cost) in &out {
            let c = here + cost;
            if c < d[j] {
                d[j] = c;
                heap.push(Reverse(key(c, j)));
            }
        }
    }
    d
}

impl Landmarks {
    /// Tables for `g` (a coarse copy): landmarks chosen farthest first, each the cell
    /// farthest from those before it, starting from the cell farthest from one in the
    /// largest connected part. None when no cell is free.
    pub fn new(g: &impl Graph) -> Option<Self> {
        let n = g.cells();
        let seed = in_largest_part(g)?;
        let mut nearest = distances(g, seed);
        let mut dist = vec![[f32::INFINITY; COUNT]; n];
        let mut cells = Vec::with_capacity(COUNT);
        for k in 0..COUNT {
            let far = (0..n)
                .filter(|&i| nearest[i].is_finite())
                .max_by(|&a, &b| nearest[a].total_cmp(&nearest[b]))
                .unwrap_or(seed);
            let d = distances(g, far);
            for (i, (row, near)) in dist.iter_mut().zip(nearest.iter_mut()).enumerate() {
                row[k] = d[i];
                *near = if k == 0 { d[i] } else { near.min(d[i]) };
            }
            cells.push(far);
        }
        Some(Self {
            dist,
            blocked: (0..n).map(|i| g.state(i).0).collect(),
            extra: (0..n).map(|i| g.state(i).1).collect(),
            cells,
        })
    }

    /// A lower bound of the cost from `cell` to `goal` (0 where no landmark bounds it).
    pub fn lower_bound(&self, cell: usize, goal: usize) -> f32 {
        let (to_goal, to_cell) = (&self.dist[goal], &self.dist[cell]);
        let mut h = 0.0f32;
        for k in 0..COUNT {
            // Infinite or undefined where a landmark reaches neither or only one of them.
            let d = to_goal[k] - to_cell[k];
            if d.is_finite() {
                h = h.max(d);
            }
        }
        h
    }

    /// True while the tables still bound the map at `cell`, now blocked at the layers in
    /// `blocked_now` and costing `extra_now`: no layer free that was blocked when they were
    /// made, no less extra cost.
    pub fn still_bounds(&self, cell: usize, blocked_now: u8, extra_now: f32) -> bool {
        self.blocked[cell] & !blocked_now == 0 && extra_now >= self.extra[cell]
    }
}
