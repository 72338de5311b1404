//! A uniform grid over the world's solids, for ray casting: a ray visits only the solids
//! in the cells it crosses, nearest cell first, and stops at a distance beyond which
//! nothing more can be seen (the cell walk of Amanatides and Woo, as Stage walks its
//! region grid). Without it, each of the VLP-16's 18,000 columns a second tests every
//! solid of the building; with it, a column in the corridor tests the few it passes.

use crate::geometry::{Column, Fan, Marks, Rect, Solid, World, P2};

/// Which solids touch each square cell of a grid laid over all of them.
#[derive(Debug, Clone)]
pub struct SolidGrid {
    /// The lowest corner of cell (0, 0) (m).
    min: P2,
    cell_m: f64,
    nx: usize,
    ny: usize,
    /// Cell `i`'s solids are `items[starts[i]..starts[i + 1]]`, by index into the slice
    /// the grid was built from, in ascending order.
    starts: Vec<u32>,
    items: Vec<u32>,
    solids: usize,
    /// No solid reaches below the floor.
    grounded: bool,
}

/// The world and its grid, as a ray caster takes them.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    pub world: &'a World,
    pub grid: &'a SolidGrid,
}

impl<'a> Scene<'a> {
    pub fn new(world: &'a World, grid: &'a SolidGrid) -> Self {
        Self { world, grid }
    }
}

/// The side of the cells a grid is built with (m): a corridor's width in a few cells,
/// and a campus building's floor in some tens of thousands.
pub const CELL_M: f64 = 1.0;

impl SolidGrid {
    /// Indexes `solids` (each in every cell its outline overlaps) in cells of `cell_m`.
    pub fn new(solids: &[Solid], cell_m: f64) -> Self {
        let bounds: Vec<(P2, P2)> = solids.iter().map(|s| s.outline.bounds()).collect();
        let (lo, hi) = bounds.iter().fold(
            ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
            |(l, h), (a, b)| {
                (
                    [l[0].min(a[0]), l[1].min(a[1])],
                    [h[0].max(b[0]), h[1].max(b[1])],
                )
            },
        );
        if !(lo[0].is_finite() && lo[1].is_finite() && hi[0].is_finite() && hi[1].is_finite()) {
            return Self {
                min: [0.0; 2],
                cell_m,
                nx: 0,
                ny: 0,
                starts: vec![0],
                items: Vec::new(),
                solids: solids.len(),
                grounded: true,
            };
        }
        let cells = |extent: f64| ((extent / cell_m).floor() as usize + 1).max(1);
        let (nx, ny) = (cells(hi[0] - lo[0]), cells(hi[1] - lo[1]));
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); nx * ny];
        let index =
            |v: f64, o: f64, n: usize| (((v - o) / cell_m).floor().max(0.0) as usize).min(n - 1);
        for (i, (s, (a, b))) in solids.iter().zip(&bounds).enumerate() {
            for iy in index(a[1], lo[1], ny)..=index(b[1], lo[1], ny) {
                for ix in index(a[0], lo[0], nx)..=index(b[0], lo[0], nx) {
                    let center = [
                        lo[0] + (ix as f64 + 0.5) * cell_m,
                        lo[1] + (iy as f64 + 0.5) * cell_m,
                    ];
                    // A hair larger than the cell, so that a solid on a cell's edge is in both.
                    let half = 0.5 * cell_m + 1e-9;
                    if s.overlaps(&Rect::new(center, 0.0, half, half)) {
                        lists[iy * nx + ix].push(i as u32);
                    }
                }
            }
        }
        let mut starts = Vec::with_capacity(nx * ny + 1);
        let mut items = Vec::new();
        starts.push(0);
        for list in lists {
            items.extend(list);
            starts.push(items.len() as u32);
        }
        Self {
            min: lo,
            cell_m,
            nx,
            ny,
            starts,
            items,
            solids: solids.len(),
            grounded: solids.iter().all(|s| s.z_min >= 0.0),
        }
    }

    /// The grid of a world's solids, in cells of [`CELL_M`].
    pub fn of(world: &World) -> Self {
        Self::new(&world.solids, CELL_M)
    }

    /// How many solids it was built from.
    pub fn len(&self) -> usize {
        self.solids
    }

    pub fn is_empty(&self) -> bool {
        self.solids == 0
    }

    /// Walks the ray `origin + t·dir` (`dir` of unit length) from t = 0 to `reach`, cell by
    /// cell, calling `visit(i, reach)` once for each solid `i` in the cells it crosses; each
    /// call returns the reach from then on (the nearest distance beyond which it needs
    /// nothing), and the walk stops at the first cell that starts beyond it.
    pub fn walk(
        &self,
        origin: P2,
        dir: P2,
        mut reach: f64,
        marks: &mut Marks,
        mut visit: impl FnMut(usize, f64) -> f64,
    ) {
        marks.begin(self.solids);
        if self.nx == 0 {
            return;
        }
        // Where the ray is within the grid's box (the slab method).
        let size = [self.nx as f64 * self.cell_m, self.ny as f64 * self.cell_m];
        let (mut t0, mut t1) = (0.0f64, reach);
        for k in 0..2 {
            let o = origin[k] - self.min[k];
            if dir[k] == 0.0 {
                if !(0.0..=size[k]).contains(&o) {
                    return;
                }
            } else {
                let (a, b) = ((0.0 - o) / dir[k], (size[k] - o) / dir[k]);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        if t0 > t1 {
            return;
        }
        // The cell the ray enters at t0, and the distances to its next x and y edges.
        let mut cell = [0usize; 2];
        let mut step = [0isize; 2];
        let mut next = [f64::INFINITY; 2];
        let mut delta = [f64::INFINITY; 2];
        let n = [self.nx, self.ny];
        for k in 0..2 {
            let p = origin[k] + t0 * dir[k] - self.min[k];
            let c = ((p / self.cell_m).floor().max(0.0) as usize).min(n[k] - 1);
            cell[k] = c;
            if dir[k] > 0.0 {
                step[k] = 1;
                delta[k] = self.cell_m / dir[k];
                next[k] = ((c + 1) as f64 * self.cell_m - (origin[k] - self.min[k])) / dir[k];
            } else if dir[k] < 0.0 {
                step[k] = -1;
                delta[k] = -self.cell_m / dir[k];
                next[k] = (c as f64 * self.cell_m - (origin[k] - self.min[k])) / dir[k];
            }
        }
        loop {
            let i = cell[1] * self.nx + cell[0];
            for &s in &self.items[self.starts[i] as usize..self.starts[i + 1] as usize] {
                let s = s as usize;
                if marks.first(s) {
                    reach = visit(s, reach);
                }
            }
            // The next cell is the one whose edge the ray crosses first.
            let k = usize::from(next[1] < next[0]);
            let entry = next[k];
            if entry > reach || entry > t1 {
                return;
            }
            let c = cell[k] as isize + step[k];
            if c < 0 || c as usize >= n[k] {
                return;
            }
            cell[k] = c as usize;
            next[k] += delta[k];
        }
    }

    /// [`World::column`] for the beams of `fan` only, walking this grid (built from the
    /// world's solids) cell by cell: it stops where a solid stands across every beam's height, so
    /// what lies beyond, which no beam can reach, is never tested. `first_hit` finds the
    /// same hit for each beam as on a full column.
    pub fn column(
        &self,
        world: &World,
        fan: &Fan,
        origin: P2,
        dir: P2,
        extra: &[Solid],
        col: &mut Column,
    ) {
        debug_assert_eq!(self.len(), world.solids.len(), "a grid of these solids");
        col.spans.clear();
        for s in extra {
            col.push(s, origin, dir);
        }
        // Below the floor a beam has already struck it (or fallen into a drop-off, whose
        // hit no solid standing on the floor can take), above the ceiling it has hit that.
        let floor = (world.floor && self.grounded).then_some(0.0);
        let mut marks = std::mem::take(&mut col.marks);
        self.walk(
            origin,
            dir,
            fan.max_horizontal_m,
            &mut marks,
            |i, mut reach| {
                let s = &world.solids[i];
                let from = col.spans.len();
                col.push(s, origin, dir);
                for &(t_in, ..) in &col.spans[from..] {
                    let (mut lo, mut hi) = fan.heights(t_in);
                    if let Some(f) = floor {
                        lo = lo.max(f);
                    }
                    if let Some(c) = world.ceiling_m {
                        hi = hi.min(c);
                    }
                    if s.z_min <= lo && s.z_max >= hi {
                        reach = reach.min(t_in);
                    }
                }
                reach
            },
        );
        col.marks = marks;
        world.column_drops(origin, dir, col);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Outline;

    fn post(object: usize, x: f64, y: f64) -> Solid {
        Solid::new(
            object,
            Solid::rectangle([x, y], 0.2, 0.2, 0.0),
            0.0,
            2.0,
            100,
        )
    }

    /// Every solid a ray can enter within `reach`, by brute force.
    fn entered(solids: &[Solid], origin: P2, dir: P2, reach: f64) -> Vec<usize> {
        let mut spans = Vec::new();
        (0..solids.len())
            .filter(|&i| {
                spans.clear();
                solids[i].ray_intervals(origin, dir, &mut spans);
                spans.iter().any(|&(t, _)| t <= reach)
            })
            .collect()
    }

    #[test]
    fn a_walk_meets_every_solid_the_ray_enters_and_stops_where_told() {
        // A field of posts, a long diagonal wall and a round pillar.
        let mut solids: Vec<Solid> = (0..40)
            .map(|i| post(i, (i % 8) as f64 * 1.7 - 3.0, (i / 8) as f64 * 2.3 - 4.0))
            .collect();
        solids.push(Solid::new(
            40,
            Solid::rectangle([2.0, 1.0], 12.0, 0.15, 0.6),
            0.0,
            2.7,
            100,
        ));
        solids.push(Solid::new(
            41,
            Outline::Circle {
                center: [-1.0, 3.5],
                radius: 0.4,
            },
            0.0,
            2.7,
            100,
        ));
        let grid = SolidGrid::new(&solids, 1.0);
        let mut marks = Marks::default();
        let mut spans = Vec::new();
        for k in 0..720 {
            let a = k as f64 * std::f64::consts::TAU / 720.0;
            let dir = [a.cos(), a.sin()];
            // From inside the grid, from its edge and from well outside it.
            for origin in [[0.3, -0.2], [-3.0, -4.0], [-20.0, 7.0]] {
                let truth = entered(&solids, origin, dir, 100.0);
                let mut met = Vec::new();
                grid.walk(origin, dir, 100.0, &mut marks, |i, reach| {
                    met.push(i);
                    reach
                });
                assert!(
                    truth.iter().all(|i| met.contains(i)),
                    "ray at {a} from {origin:?}: {truth:?} not within {met:?}"
                );
                // Stopped at the nearest entry, it still meets whatever starts before it.
                let mut nearest = f64::INFINITY;
                grid.walk(origin, dir, 100.0, &mut marks, |i, reach| {
                    spans.clear();
                    solids[i].ray_intervals(origin, dir, &mut spans);
                    nearest = spans.iter().map(|s| s.0).fold(nearest, f64::min);
                    reach.min(nearest)
                });
                let first = truth
                    .iter()
                    .map(|&i| {
                        spans.clear();
                        solids[i].ray_intervals(origin, dir, &mut spans);
                        spans[0].0
                    })
                    .fold(f64::INFINITY, f64::min);
                assert_eq!(nearest, first, "ray at {a} from {origin:?}");
            }
        }
    }

    #[test]
    fn every_beam_hits_what_a_full_column_hits() {
        // The study's corridor and the L-shaped hall, from poses among their obstacles;
        // every laser of every 0.5° column, through the grid and against every solid.
        let lasers: Vec<(f64, f64)> = (0..16)
            .map(|i| (-15.0f64 + 2.0 * i as f64).to_radians())
            .map(|e| (e.tan(), 100.0 * e.cos()))
            .collect();
        for (name, poses) in [
            ("corridor", [[0.0, 0.0], [12.0, 0.3], [24.5, -1.0]]),
            ("lhall", [[1.0, 0.0], [6.0, 0.5], [12.6, 6.0]]),
        ] {
            let world = crate::scenario::resolve(name).expect("built in").world;
            let grid = SolidGrid::of(&world);
            let fan = Fan {
                z0: [0.85; 2],
                tan: [lasers[0].0, lasers[15].0],
                max_horizontal_m: lasers[7].1,
            };
            let (mut full, mut walked) = (Column::default(), Column::default());
            for origin in poses {
                for k in 0..720 {
                    let a = k as f64 * std::f64::consts::TAU / 720.0;
                    let dir = [a.cos(), a.sin()];
                    world.column(origin, dir, &[], &mut full);
                    grid.column(&world, &fan, origin, dir, &[], &mut walked);
                    for &(tan, max_h) in &lasers {
                        assert_eq!(
                            world.first_hit(&walked, 0.85, tan, max_h),
                            world.first_hit(&full, 0.85, tan, max_h),
                            "{name} from {origin:?} at {a} rad, slope {tan}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn an_empty_world_walks_nothing() {
        let grid = SolidGrid::new(&[], 1.0);
        let mut called = false;
        grid.walk([0.0; 2], [1.0, 0.0], 10.0, &mut Marks::default(), |_, r| {
            called = true;
            r
        });
        assert!(!called && grid.is_empty());
    }
}
