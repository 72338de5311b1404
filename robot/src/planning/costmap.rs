//! The costmap the global planner searches: what is occupied, where the chair's rectangular
//! footprint fits at each of four headings, and what the rider would rather avoid.
//!
//! Inflation is by the footprint itself, not a circle: for headings 0°, 45°, 90° and 135°
//! (the rectangle is symmetric, so these cover all eight grid moves) a cell is blocked when
//! the chair centred there at that heading would overlap an occupied cell, plus a margin.
//! The preference layer adds cost near walls (the rider's preferred clearance) and makes
//! no-go zones impassable.

use conav_protocol::grid::{OccupancyGrid, FREE};
use conav_protocol::messages::Preferences;

/// Grid moves: (dx, dy, heading layer).
pub const MOVES: [(i32, i32, usize); 8] = [
    (1, 0, 0),
    (1, 1, 1),
    (0, 1, 2),
    (-1, 1, 3),
    (-1, 0, 0),
    (-1, -1, 1),
    (0, -1, 2),
    (1, -1, 3),
];

#[derive(Debug, Clone)]
pub struct Costmap {
    pub resolution_m: f64,
    pub width: usize,
    pub height: usize,
    pub origin: [f64; 2],
    static_occupied: Vec<bool>,
    occupied: Vec<bool>,
    blocked: [Vec<bool>; 4],
    /// Distance to the nearest occupied cell (m), up to `CLEARANCE_CAP_M`.
    clearance: Vec<f32>,
    /// Extra cost per metre travelled through the cell (0 = none); infinite = no-go.
    extra: Vec<f32>,
    /// The footprint at each heading as rows of cells: (dy, first dx, last dx).
    masks: [Vec<(i32, i32, i32)>; 4],
    preferences: Preferences,
    /// The sensed obstacles marked on top of the static map (map points).
    sensed: Vec<[f64; 2]>,
    /// The optimistic coarse copy the planner searches first, kept in step with this map.
    coarse: Option<Box<Costmap>>,
}

/// Coarse cell size of [`Costmap::coarse`], in cells.
pub const COARSE_FACTOR: usize = 4;

/// Clearances are computed up to this distance (m).
const CLEARANCE_CAP_M: f32 = 3.0;

/// Cells covered by a `length × width` rectangle (grown by `margin`) at `yaw`, centred on a
/// cell: the Minkowski sum of one cell with the footprint. The rectangle is convex, so each
/// row's cells are one run: (dy, first dx, last dx).
fn footprint_mask(
    length: f64,
    width: f64,
    margin: f64,
    yaw: f64,
    res: f64,
) -> Vec<(i32, i32, i32)> {
    let (hl, hw) = (0.5 * length + margin, 0.5 * width + margin);
    let reach = (hl.hypot(hw) / res).ceil() as i32 + 1;
    let (s, c) = yaw.sin_cos();
    let mut out = Vec::new();
    for dy in -reach..=reach {
        // The offset cells whose centre lies within the rectangle grown by half a cell.
        let inside = (-reach..=reach).filter(|&dx| {
            let (x, y) = (f64::from(dx) * res, f64::from(dy) * res);
            let (lx, ly) = (c * x + s * y, -s * x + c * y);
            lx.abs() <= hl + 0.5 * res && ly.abs() <= hw + 0.5 * res
        });
        let (first, last) = inside.fold((i32::MAX, i32::MIN), |(a, b), dx| (a.min(dx), b.max(dx)));
        if first <= last {
            out.push((dy, first, last));
        }
    }
    out
}

impl Costmap {
    /// Builds the costmap of `grid` for a chair of `length × width` (m) with `margin` (m).
    /// Unknown cells count as occupied.
    pub fn new(grid: &OccupancyGrid, length: f64, width: f64, margin: f64) -> Self {
        let res = f64::from(grid.resolution_m);
        let (w, h) = (grid.width as usize, grid.height as usize);
        let static_occupied: Vec<bool> = grid.cells.iter().map(|&c| c != FREE).collect();
        let masks = [0.0, 45.0, 90.0, 135.0]
            .map(|d: f64| footprint_mask(length, width, margin, d.to_radians(), res));
        let mut cm = Self {
            resolution_m: res,
            width: w,
            height: h,
            origin: [f64::from(grid.origin[0]), f64::from(grid.origin[1])],
            occupied: static_occupied.clone(),
            static_occupied,
            blocked: std::array::from_fn(|_| vec![false; w * h]),
            clearance: vec![CLEARANCE_CAP_M; w * h],
            extra: vec![0.0; w * h],
            masks,
            preferences: Preferences::default(),
            sensed: Vec::new(),
            coarse: None,
        };
        cm.rebuild();
        cm
    }

    pub fn index(&self, cx: i64, cy: i64) -> Option<usize> {
        (cx >= 0 && cy >= 0 && (cx as usize) < self.width && (cy as usize) < self.height)
            .then(|| cy as usize * self.width + cx as usize)
    }

    pub fn cell_of(&self, p: [f64; 2]) -> Option<usize> {
        let cx = crate::geometry::cell(p[0] - self.origin[0], self.resolution_m);
        let cy = crate::geometry::cell(p[1] - self.origin[1], self.resolution_m);
        self.index(cx, cy)
    }

    pub fn center_of(&self, idx: usize) -> [f64; 2] {
        let (cx, cy) = (idx % self.width, idx / self.width);
        [
            self.origin[0] + (cx as f64 + 0.5) * self.resolution_m,
            self.origin[1] + (cy as f64 + 0.5) * self.resolution_m,
        ]
    }

    pub fn blocked(&self, idx: usize, layer: usize) -> bool {
        self.blocked[layer][idx]
    }

    /// Blocked at every heading: nowhere for the chair to stand.
    pub fn blocked_all(&self, idx: usize) -> bool {
        (0..4).all(|l| self.blocked[l][idx])
    }

    pub fn extra_cost(&self, idx: usize) -> f32 {
        self.extra[idx]
    }

    pub fn clearance_m(&self, idx: usize) -> f32 {
        self.clearance[idx]
    }

    pub fn preferences(&self) -> &Preferences {
        &self.preferences
    }

    /// A coarser, optimistic copy for a first search: a coarse cell is blocked at a heading
    /// only when every fine cell in it is, and costs the least of them. A path found there
    /// may not exist at full resolution, never the other way round.
    pub fn coarsened(&self, factor: usize) -> Costmap {
        let f = factor.max(1);
        let (w, h) = (self.width.div_ceil(f), self.height.div_ceil(f));
        let mut blocked: [Vec<bool>; 4] = std::array::from_fn(|_| vec![true; w * h]);
        let mut extra = vec![f32::INFINITY; w * h];
        let mut clearance = vec![0.0f32; w * h];
        for y in 0..self.height {
            for x in 0..self.width {
                let (i, c) = (y * self.width + x, (y / f) * w + x / f);
                for (coarse, fine) in blocked.iter_mut().zip(&self.blocked) {
                    coarse[c] &= fine[i];
                }
                extra[c] = extra[c].min(self.extra[i]);
                clearance[c] = clearance[c].max(self.clearance[i]);
            }
        }
        Costmap {
            resolution_m: self.resolution_m * f as f64,
            width: w,
            height: h,
            origin: self.origin,
            static_occupied: Vec::new(),
            occupied: Vec::new(),
            blocked,
            clearance,
            extra,
            masks: std::array::from_fn(|_| Vec::new()),
            preferences: self.preferences.clone(),
            sensed: Vec::new(),
            coarse: None,
        }
    }

    /// The coarse copy (see [`Costmap::coarsened`]); a coarse copy has none of its own.
    pub fn coarse(&self) -> Option<&Costmap> {
        self.coarse.as_deref()
    }

    /// Replaces the rider's preferences and recomputes the cost layer.
    pub fn set_preferences(&mut self, prefs: Preferences) {
        self.preferences = prefs;
        self.rebuild_costs();
    }

    /// The sensed obstacles marked now.
    pub fn sensed(&self) -> &[[f64; 2]] {
        &self.sensed
    }

    /// Marks sensed obstacles (map points) on top of the static map, replacing the previous
    /// ones, and updates the layers.
    pub fn set_sensed(&mut self, points: &[[f64; 2]]) {
        self.sensed = points.to_vec();
        self.occupied.clone_from(&self.static_occupied);
        for p in points {
            if let Some(i) = self.cell_of(*p) {
                self.occupied[i] = true;
            }
        }
        self.rebuild();
    }

    fn rebuild(&mut self) {
        let (w, h) = (self.width as i64, self.height as i64);
        // Only boundary cells need stamping: an interior cell's mask is covered by its
        // neighbours'. Interior cells are blocked themselves.
        let mut boundary = Vec::new();
        let mut interior = Vec::new();
        for cy in 0..h {
            for cx in 0..w {
                let i = (cy * w + cx) as usize;
                if !self.occupied[i] {
                    continue;
                }
                let inside = [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().all(|(dx, dy)| {
                    self.index(cx + dx, cy + dy)
                        .is_some_and(|j| self.occupied[j])
                });
                if inside {
                    interior.push((cx, cy));
                } else {
                    boundary.push((cx, cy));
                }
            }
        }
        // Each stamp marks its rows' runs in a difference array (+1 at a run's first cell,
        // −1 after its last); a running sum along each row then finds the blocked cells.
        let stride = w as usize + 1;
        let mut marks = vec![0i32; stride * h as usize];
        let mark = |marks: &mut [i32], y: i64, x0: i64, x1: i64| {
            let (a, b) = (x0.max(0), x1.min(w - 1));
            if (0..h).contains(&y) && a <= b {
                let row = y as usize * stride;
                marks[row + a as usize] += 1;
                marks[row + b as usize + 1] -= 1;
            }
        };
        for (layer, spans) in self.blocked.iter_mut().zip(&self.masks) {
            marks.fill(0);
            for &(cx, cy) in &interior {
                mark(&mut marks, cy, cx, cx);
            }
            for &(cx, cy) in &boundary {
                for &(dy, x0, x1) in spans {
                    mark(
                        &mut marks,
                        cy + i64::from(dy),
                        cx + i64::from(x0),
                        cx + i64::from(x1),
                    );
                }
            }
            for (row, cells) in marks
                .chunks_exact(stride)
                .zip(layer.chunks_exact_mut((w as usize).max(1)))
            {
                let mut run = 0;
                for (m, b) in row.iter().zip(cells) {
                    run += m;
                    *b = run > 0;
                }
            }
        }
        self.rebuild_clearance();
        self.rebuild_costs();
    }

    /// Two-pass chamfer distance transform (1, √2) from the occupied cells.
    fn rebuild_clearance(&mut self) {
        let (w, h) = (self.width, self.height);
        let r = self.resolution_m as f32;
        let d = &mut self.clearance;
        for (i, c) in d.iter_mut().enumerate() {
            *c = if self.occupied[i] {
                0.0
            } else {
                CLEARANCE_CAP_M
            };
        }
        let diag = r * std::f32::consts::SQRT_2;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let mut v = d[i];
                if x > 0 {
                    v = v.min(d[i - 1] + r);
                }
                if y > 0 {
                    v = v.min(d[i - w] + r);
                    if x > 0 {
                        v = v.min(d[i - w - 1] + diag);
                    }
                    if x + 1 < w {
                        v = v.min(d[i - w + 1] + diag);
                    }
                }
                d[i] = v;
            }
        }
        for y in (0..h).rev() {
            for x in (0..w).rev() {
                let i = y * w + x;
                let mut v = d[i];
                if x + 1 < w {
                    v = v.min(d[i + 1] + r);
                }
                if y + 1 < h {
                    v = v.min(d[i + w] + r);
                    if x + 1 < w {
                        v = v.min(d[i + w + 1] + diag);
                    }
                    if x > 0 {
                        v = v.min(d[i + w - 1] + diag);
                    }
                }
                d[i] = v;
            }
        }
    }

    fn rebuild_costs(&mut self) {
        self.rebuild_extra();
        if !self.masks[0].is_empty() {
            self.coarse = Some(Box::new(self.coarsened(COARSE_FACTOR)));
        }
    }

    fn rebuild_extra(&mut self) {
        let p = &self.preferences;
        let want = p.wall_distance_m as f32;
        let weight = p.wall_weight as f32;
        for (i, e) in self.extra.iter_mut().enumerate() {
            let short = (want - self.clearance[i]).max(0.0);
            *e = weight * short * short / (want * want).max(1e-6);
        }
        for zone in &p.no_go {
            for (i, e) in self.extra.iter_mut().enumerate() {
                let (cx, cy) = (i % self.width, i / self.width);
                let x = self.origin[0] + (cx as f64 + 0.5) * self.resolution_m;
                let y = self.origin[1] + (cy as f64 + 0.5) * self.resolution_m;
                if zone.contains(x, y) {
                    *e = f32::INFINITY;
                }
            }
        }
    }

    /// True when the chair can move along the straight segment a → b (map points).
    pub fn segment_free(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = d[0].hypot(d[1]);
        let angle = d[1].atan2(d[0]).rem_euclid(std::f64::consts::PI);
        let layer = ((angle / std::f64::consts::FRAC_PI_4).round() as usize) % 4;
        let steps = (len / (0.5 * self.resolution_m)).ceil().max(1.0) as usize;
        (0..=steps).all(|k| {
            let f = k as f64 / steps as f64;
            self.cell_of([a[0] + f * d[0], a[1] + f * d[1]])
                .is_some_and(|i| !self.blocked[layer][i] && self.extra[i].is_finite())
        })
    }

    /// The cost of the straight segment a → b: length × (1 + extra cost) along it.
    pub fn segment_cost(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = d[0].hypot(d[1]);
        let steps = (len / (0.5 * self.resolution_m)).ceil().max(1.0) as usize;
        let mut total = 0.0;
        for k in 0..steps {
            let f = (k as f64 + 0.5) / steps as f64;
            let extra = self
                .cell_of([a[0] + f * d[0], a[1] + f * d[1]])
                .map_or(f32::INFINITY, |i| self.extra[i]);
            total += (len / steps as f64) * (1.0 + f64::from(extra));
        }
        total
    }
}
