//! The costmap the global planner searches: what is occupied, where the chair's rectangular
//! footprint fits at each of four headings, and what the rider would rather avoid.
//!
//! Inflation is by the footprint itself, not a circle: for headings 0°, 45°, 90° and 135°
//! (the rectangle is symmetric, so these cover all eight grid moves) a cell is blocked when
//! the chair centred there at that heading would overlap an occupied cell, plus a margin.
//! The preference layer adds cost near walls (the rider's preferred clearance) and makes
//! no-go zones impassable.
//!
//! Unknown space is passable at a cost, as Nav2's planners allow it by default: a goal
//! beyond what the map knows is planned to through what has not been seen, and the plan is
//! made again as the chair sees it (what it senses there is news to the map). Only the known
//! map, occupied or uncertain, closes a way: "cut off" means the map shuts it.

use std::sync::{Arc, OnceLock};

use conav_protocol::grid::{OccupancyGrid, FREE, UNKNOWN};
use conav_protocol::messages::Preferences;

use super::landmarks::{self, Graph, Landmarks};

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
    /// The map has not seen the cell.
    unknown: Vec<bool>,
    occupied: Vec<bool>,
    blocked: [Vec<bool>; 4],
    /// Distance to the nearest occupied cell (m), up to `CLEARANCE_CAP_M`.
    clearance: Vec<f32>,
    /// Extra cost per metre travelled through the cell (0 = none); infinite = no-go.
    extra: Vec<f32>,
    /// The footprint at each heading as rows of cells: (dy, first dx, last dx).
    masks: [Vec<(i32, i32, i32)>; 4],
    /// The chair's length and width and the margin kept around them (m).
    footprint: [f64; 3],
    preferences: Preferences,
    /// The sensed obstacles marked on top of the static map (map points).
    sensed: Vec<[f64; 2]>,
    /// The optimistic coarse copy the planner searches first, kept in step with this map.
    coarse: Option<Box<Costmap>>,
    /// A big map's coarse copy: the landmarks' tables its search is guided by, made at the
    /// first plan that wants them, void once the map no longer bounds them.
    landmarks: OnceLock<Option<Arc<Landmarks>>>,
}

/// True for a map cell the chair may not enter: occupied, or uncertain (seen, neither
/// free nor occupied yet). Free and unknown cells do not block.
fn blocks(cell: u8) -> bool {
    cell != FREE && cell != UNKNOWN
}

/// A rectangle of cells: x in `x0..x1`, y in `y0..y1`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Window {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl Window {
    const EMPTY: Window = Window {
        x0: usize::MAX,
        y0: usize::MAX,
        x1: 0,
        y1: 0,
    };

    fn all(w: usize, h: usize) -> Window {
        Window {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        }
    }

    fn is_empty(&self) -> bool {
        self.x0 >= self.x1 || self.y0 >= self.y1
    }

    /// The smallest window holding this one and cell (x, y).
    fn with(self, x: usize, y: usize) -> Window {
        Window {
            x0: self.x0.min(x),
            y0: self.y0.min(y),
            x1: self.x1.max(x + 1),
            y1: self.y1.max(y + 1),
        }
    }

    /// Grown by `by` cells on every side, inside a `w × h` map.
    fn grown(self, by: usize, w: usize, h: usize) -> Window {
        Window {
            x0: self.x0.saturating_sub(by),
            y0: self.y0.saturating_sub(by),
            x1: (self.x1 + by).min(w),
            y1: (self.y1 + by).min(h),
        }
    }
}

/// Coarse cell size of [`Costmap::coarse`], in cells.
pub const COARSE_FACTOR: usize = 4;

/// The extra cost per metre of unknown space: a way through what the map has not seen
/// costs twice a known one, so a known way a little longer is taken first.
pub const UNKNOWN_EXTRA: f32 = 1.0;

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
    /// Occupied and uncertain cells block; unknown ones cost [`UNKNOWN_EXTRA`] more.
    pub fn new(grid: &OccupancyGrid, length: f64, width: f64, margin: f64) -> Self {
        let res = f64::from(grid.resolution_m);
        let (w, h) = (grid.width as usize, grid.height as usize);
        let static_occupied: Vec<bool> = grid.cells.iter().map(|&c| blocks(c)).collect();
        let unknown: Vec<bool> = grid.cells.iter().map(|&c| c == UNKNOWN).collect();
        let masks = [0.0, 45.0, 90.0, 135.0]
            .map(|d: f64| footprint_mask(length, width, margin, d.to_radians(), res));
        let mut cm = Self {
            resolution_m: res,
            width: w,
            height: h,
            origin: [f64::from(grid.origin[0]), f64::from(grid.origin[1])],
            occupied: static_occupied.clone(),
            static_occupied,
            unknown,
            blocked: std::array::from_fn(|_| vec![false; w * h]),
            clearance: vec![CLEARANCE_CAP_M; w * h],
            extra: vec![0.0; w * h],
            masks,
            footprint: [length, width, margin],
            preferences: Preferences::default(),
            sensed: Vec::new(),
            coarse: None,
            landmarks: OnceLock::new(),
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
            unknown: Vec::new(),
            occupied: Vec::new(),
            blocked,
            clearance,
            extra,
            masks: std::array::from_fn(|_| Vec::new()),
            footprint: self.footprint,
            preferences: self.preferences.clone(),
            sensed: Vec::new(),
            coarse: None,
            landmarks: OnceLock::new(),
        }
    }

    /// The coarse copy (see [`Costmap::coarsened`]); a coarse copy has none of its own.
    pub fn coarse(&self) -> Option<&Costmap> {
        self.coarse.as_deref()
    }

    /// The landmarks the coarse copy is searched with, when it has
    /// [`landmarks::MIN_CELLS`] cells or more (see [`Landmarks`]). Made here the first time
    /// they are wanted after the map changed, taking a few searches of the coarse copy, and
    /// only while no sensed obstacle is marked: tables made without one stay true when it
    /// goes, where tables that took one as a wall would be void the moment it moved.
    pub fn landmarks(&self) -> Option<&Landmarks> {
        let coarse = self.coarse.as_deref()?;
        if coarse.width * coarse.height < landmarks::MIN_CELLS {
            return None;
        }
        if let Some(made) = coarse.landmarks.get() {
            return made.as_deref();
        }
        if !self.sensed.is_empty() {
            return None;
        }
        coarse
            .landmarks
            .get_or_init(|| Landmarks::new(coarse).map(Arc::new))
            .as_deref()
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
    /// ones, and updates the layers in the window where the cells changed (the footprint's
    /// reach and the clearance's cap around them), never the whole map.
    pub fn set_sensed(&mut self, points: &[[f64; 2]]) {
        let cells = |ps: &[[f64; 2]]| -> Vec<usize> {
            let mut c: Vec<usize> = ps.iter().filter_map(|p| self.cell_of(*p)).collect();
            c.sort_unstable();
            c.dedup();
            c
        };
        let (old, new) = (cells(&self.sensed), cells(points));
        self.sensed = points.to_vec();
        let mut changed = Window::EMPTY;
        for &i in old.iter().chain(&new) {
            let now = self.static_occupied[i] || new.binary_search(&i).is_ok();
            if now != self.occupied[i] {
                self.occupied[i] = now;
                changed = changed.with(i % self.width, i / self.width);
            }
        }
        self.refresh(changed);
    }

    /// Takes a new static map of the same size and place as this one (one the chair built
    /// further), keeping the sensed marks; updates the layers only where cells changed. False
    /// (nothing changed) when the map's size, cell or origin differ: build a new costmap.
    pub fn update_static(&mut self, grid: &OccupancyGrid) -> bool {
        let same = grid.width as usize == self.width
            && grid.height as usize == self.height
            && f64::from(grid.resolution_m) == self.resolution_m
            && [f64::from(grid.origin[0]), f64::from(grid.origin[1])] == self.origin;
        if !same {
            return false;
        }
        let mut sensed: Vec<usize> = self
            .sensed
            .iter()
            .filter_map(|p| self.cell_of(*p))
            .collect();
        sensed.sort_unstable();
        let mut changed = Window::EMPTY;
        for (i, &c) in grid.cells.iter().enumerate() {
            if self.unknown[i] != (c == UNKNOWN) {
                self.unknown[i] = c == UNKNOWN;
                changed = changed.with(i % self.width, i / self.width);
            }
            let was = self.static_occupied[i];
            let is = blocks(c);
            if was != is {
                self.static_occupied[i] = is;
                let now = is || sensed.binary_search(&i).is_ok();
                if now != self.occupied[i] {
                    self.occupied[i] = now;
                    changed = changed.with(i % self.width, i / self.width);
                }
            }
        }
        self.refresh(changed);
        true
    }

    /// Every layer over the whole map.
    fn rebuild(&mut self) {
        self.refresh(Window::all(self.width, self.height));
    }

    /// The layers again where `changed` (cells whose occupancy changed) reaches: the
    /// footprint's blocking within its reach of them, the clearance (and so the costs)
    /// within its cap, and the coarse copy over both.
    fn refresh(&mut self, changed: Window) {
        if changed.is_empty() {
            return;
        }
        let (w, h) = (self.width, self.height);
        let reach = self
            .masks
            .iter()
            .flatten()
            .map(|&(dy, x0, x1)| {
                dy.unsigned_abs()
                    .max(x0.unsigned_abs())
                    .max(x1.unsigned_abs())
            })
            .max()
            .unwrap_or(0) as usize;
        self.stamp_blocked(changed.grown(reach, w, h), reach);
        let cap = (CLEARANCE_CAP_M / self.resolution_m as f32).ceil() as usize + 1;
        let costs = changed.grown(cap, w, h);
        self.stamp_clearance(costs, cap);
        self.stamp_extra(costs);
        self.stamp_coarse(costs.grown(reach, w, h));
    }

    /// The blocked layers inside `win`, from the occupied cells within `reach` of it.
    fn stamp_blocked(&mut self, win: Window, reach: usize) {
        let (w, h) = (self.width as i64, self.height as i64);
        let src = win.grown(reach, self.width, self.height);
        // Only boundary cells need stamping: an interior cell's mask is covered by its
        // neighbours'. Interior cells are blocked themselves.
        let mut boundary = Vec::new();
        let mut interior = Vec::new();
        for cy in src.y0 as i64..src.y1 as i64 {
            for cx in src.x0 as i64..src.x1 as i64 {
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
        // Each stamp marks its rows' runs in a difference array over the window (+1 at a
        // run's first cell, −1 after its last); a running sum along each row then finds the
        // blocked cells.
        let (wx0, wy0) = (win.x0 as i64, win.y0 as i64);
        let (ww, wh) = (win.x1 as i64 - wx0, win.y1 as i64 - wy0);
        let stride = ww as usize + 1;
        let mut marks = vec![0i32; stride * wh as usize];
        let mark = |marks: &mut [i32], y: i64, x0: i64, x1: i64| {
            let (a, b) = (x0.max(wx0), x1.min(wx0 + ww - 1));
            if (wy0..wy0 + wh).contains(&y) && a <= b {
                let row = (y - wy0) as usize * stride;
                marks[row + (a - wx0) as usize] += 1;
                marks[row + (b - wx0) as usize + 1] -= 1;
            }
        };
        debug_assert!(wx0 + ww <= w && wy0 + wh <= h);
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
            for (r, row) in marks.chunks_exact(stride).enumerate() {
                let start = (win.y0 + r) * self.width + win.x0;
                let cells = &mut layer[start..start + ww as usize];
                let mut run = 0;
                for (m, b) in row.iter().zip(cells) {
                    run += m;
                    *b = run > 0;
                }
            }
        }
    }

    /// The clearance inside `win`: a two-pass chamfer distance transform (1, √2) over `win`
    /// grown by `cap` cells, which holds every occupied cell nearer than the cap.
    fn stamp_clearance(&mut self, win: Window, cap: usize) {
        let reg = win.grown(cap, self.width, self.height);
        let (w, h) = (reg.x1 - reg.x0, reg.y1 - reg.y0);
        let r = self.resolution_m as f32;
        let mut d = vec![CLEARANCE_CAP_M; w * h];
        for y in 0..h {
            let row = (reg.y0 + y) * self.width + reg.x0;
            for (x, c) in d[y * w..(y + 1) * w].iter_mut().enumerate() {
                if self.occupied[row + x] {
                    *c = 0.0;
                }
            }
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
        for y in win.y0..win.y1 {
            let from = (y - reg.y0) * w + (win.x0 - reg.x0);
            let to = y * self.width + win.x0;
            let n = win.x1 - win.x0;
            self.clearance[to..to + n].copy_from_slice(&d[from..from + n]);
        }
    }

    fn rebuild_costs(&mut self) {
        let all = Window::all(self.width, self.height);
        self.stamp_extra(all);
        self.stamp_coarse(all);
    }

    /// The preference cost inside `win`: short of the rider's wall distance, and no-go.
    fn stamp_extra(&mut self, win: Window) {
        let p = &self.preferences;
        let want = p.wall_distance_m as f32;
        let weight = p.wall_weight as f32;
        for y in win.y0..win.y1 {
            for x in win.x0..win.x1 {
                let i = y * self.width + x;
                let short = (want - self.clearance[i]).max(0.0);
                self.extra[i] = weight * short * short / (want * want).max(1e-6);
                if self.unknown[i] {
                    self.extra[i] += UNKNOWN_EXTRA;
                }
                let cx = self.origin[0] + (x as f64 + 0.5) * self.resolution_m;
                let cy = self.origin[1] + (y as f64 + 0.5) * self.resolution_m;
                if p.no_go.iter().any(|zone| zone.contains(cx, cy)) {
                    self.extra[i] = f32::INFINITY;
                }
            }
        }
    }

    /// The coarse copy's cells over `win` (see [`Costmap::coarsened`]).
    fn stamp_coarse(&mut self, win: Window) {
        if self.masks[0].is_empty() {
            return; // a coarse copy itself
        }
        let f = COARSE_FACTOR;
        let Some(coarse) = self.coarse.as_deref_mut() else {
            self.coarse = Some(Box::new(self.coarsened(f)));
            return;
        };
        let mut bounds = true;
        for cy in win.y0 / f..win.y1.div_ceil(f) {
            for cx in win.x0 / f..win.x1.div_ceil(f) {
                let c = cy * coarse.width + cx;
                let (mut blocked, mut extra, mut clearance) = ([true; 4], f32::INFINITY, 0.0f32);
                for y in cy * f..((cy + 1) * f).min(self.height) {
                    for x in cx * f..((cx + 1) * f).min(self.width) {
                        let i = y * self.width + x;
                        for (b, fine) in blocked.iter_mut().zip(&self.blocked) {
                            *b &= fine[i];
                        }
                        extra = extra.min(self.extra[i]);
                        clearance = clearance.max(self.clearance[i]);
                    }
                }
                for (layer, b) in coarse.blocked.iter_mut().zip(blocked) {
                    layer[c] = b;
                }
                if let Some(Some(marks)) = coarse.landmarks.get() {
                    bounds &= marks.still_bounds(c, coarse.blocked_bits(c), extra);
                }
                coarse.extra[c] = extra;
                coarse.clearance[c] = clearance;
            }
        }
        if !bounds {
            // A cell is freer or cheaper than the tables took it: made again when wanted.
            coarse.landmarks = OnceLock::new();
        }
    }

    /// True when the chair standing at `c` (a map point) can turn in place from heading
    /// `from` to `to` the short way round: its footprint, grown by the margin, meets no
    /// blocking cell at any heading on the way (5° apart, both ends included).
    pub fn turn_free(&self, c: [f64; 2], from: f64, to: f64) -> bool {
        let [length, width, margin] = self.footprint;
        let Some(i) = self.cell_of(c) else {
            return false;
        };
        let (cx, cy) = ((i % self.width) as i64, (i / self.width) as i64);
        let span = crate::geometry::wrap_angle(to - from);
        let steps = (span.abs() / 5f64.to_radians()).ceil().max(1.0) as usize;
        (0..=steps).all(|k| {
            let yaw = from + span * k as f64 / steps as f64;
            footprint_mask(length, width, margin, yaw, self.resolution_m)
                .iter()
                .all(|&(dy, x0, x1)| {
                    (x0..=x1).all(|dx| {
                        self.index(cx + i64::from(dx), cy + i64::from(dy))
                            .is_some_and(|j| !self.occupied[j])
                    })
                })
        })
    }

    /// How far the straight segment a → b passes from the nearest blocking cell's centre
    /// (m), looked for within `reach` of it (`reach` when none is nearer).
    pub fn segment_clearance(&self, a: [f64; 2], b: [f64; 2], reach: f64) -> f64 {
        let res = self.resolution_m;
        let cells = |v: f64, o: f64| ((v - o) / res).floor() as i64;
        let (x0, x1) = (a[0].min(b[0]) - reach, a[0].max(b[0]) + reach);
        let (y0, y1) = (a[1].min(b[1]) - reach, a[1].max(b[1]) + reach);
        let mut best = reach;
        for cy in cells(y0, self.origin[1])..=cells(y1, self.origin[1]) {
            for cx in cells(x0, self.origin[0])..=cells(x1, self.origin[0]) {
                let Some(i) = self.index(cx, cy).filter(|&i| self.occupied[i]) else {
                    continue;
                };
                let (_, d) = crate::geometry::nearest_on_segment(self.center_of(i), a, b);
                best = best.min(d);
            }
        }
        best
    }

    /// The heading layers blocked at `cell`, one bit each.
    pub fn blocked_bits(&self, cell: usize) -> u8 {
        (0..4).fold(0, |bits, l| bits | (u8::from(self.blocked[l][cell]) << l))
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

/// The planner's moves as the landmarks' tables take them.
impl Graph for Costmap {
    fn cells(&self) -> usize {
        self.width * self.height
    }

    fn state(&self, cell: usize) -> (u8, f32) {
        (self.blocked_bits(cell), self.extra[cell])
    }

    fn moves(&self, cell: usize, out: &mut Vec<(usize, f32)>) {
        out.clear();
        let r = self.resolution_m as f32;
        let (x, y) = ((cell % self.width) as i64, (cell / self.width) as i64);
        for &(dx, dy, layer) in &MOVES {
            if self.blocked[layer][cell] {
                continue;
            }
            let Some(j) = self.index(x + i64::from(dx), y + i64::from(dy)) else {
                continue;
            };
            let len = if dx != 0 && dy != 0 {
                r * std::f32::consts::SQRT_2
            } else {
                r
            };
            if !self.blocked[layer][j] && self.extra[j].is_finite() {
                out.push((j, len * (1.0 + self.extra[j])));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use conav_protocol::grid::OCCUPIED;

    /// An 8 m × 6 m room at 5 cm: border walls, a wall with a door, a pillar.
    fn room() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.05, 160, 120, [-1.0, -2.0, 0.0]);
        for cy in 0..120u32 {
            for cx in 0..160u32 {
                let (x, y) = g.center_of(cx, cy);
                let border = cx == 0 || cy == 0 || cx == 159 || cy == 119;
                let wall = (x - 3.0).abs() < 0.1 && !(0.5..1.5).contains(&y);
                let pillar = (x - 5.0).hypot(y - 2.5) < 0.3;
                if border || wall || pillar {
                    g.cells[(cy * 160 + cx) as usize] = OCCUPIED;
                }
            }
        }
        g
    }

    /// Every layer of `a` as `b` has it (clearances to float rounding).
    fn same_layers(a: &Costmap, b: &Costmap) {
        assert_eq!(a.occupied, b.occupied);
        assert_eq!(a.blocked, b.blocked);
        for (i, (x, y)) in a.clearance.iter().zip(&b.clearance).enumerate() {
            assert!((x - y).abs() < 1e-5, "clearance at {i}: {x} vs {y}");
        }
        for (i, (x, y)) in a.extra.iter().zip(&b.extra).enumerate() {
            assert!(x == y || (x - y).abs() < 1e-4, "cost at {i}: {x} vs {y}");
        }
        let (ca, cb) = (a.coarse().unwrap(), b.coarse().unwrap());
        assert_eq!(ca.blocked, cb.blocked);
        for (x, y) in ca.extra.iter().zip(&cb.extra) {
            assert!(x == y || (x - y).abs() < 1e-4, "coarse cost: {x} vs {y}");
        }
    }

    #[test]
    fn a_window_update_gives_the_layers_a_full_rebuild_gives() {
        let grid = room();
        let mut cm = Costmap::new(&grid, 0.87, 0.64, 0.05);
        cm.set_preferences(Preferences {
            wall_distance_m: 1.0,
            wall_weight: 2.0,
            ..Preferences::default()
        });
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for round in 0..6 {
            // A cluster of sensed points somewhere (none in the last round: all forgotten).
            let n = if round == 5 { 0 } else { 5 + round * 3 };
            let (cx, cy) = (-0.5 + 8.0 * next(), -1.5 + 5.0 * next());
            let points: Vec<[f64; 2]> = (0..n)
                .map(|_| [cx + 0.6 * next(), cy + 0.6 * next()])
                .collect();
            cm.set_sensed(&points);
            let mut marked = grid.clone();
            for p in &points {
                if let Some((x, y)) = marked.cell_of(p[0], p[1]) {
                    marked.cells[(y * marked.width + x) as usize] = OCCUPIED;
                }
            }
            let mut whole = Costmap::new(&marked, 0.87, 0.64, 0.05);
            whole.set_preferences(cm.preferences().clone());
            same_layers(&cm, &whole);
        }
        // A map built further (a board now on it) is taken where it changed.
        let mut further = grid.clone();
        for cx in 40..60 {
            further.cells[(80 * 160 + cx) as usize] = OCCUPIED;
        }
        assert!(cm.update_static(&further));
        let mut whole = Costmap::new(&further, 0.87, 0.64, 0.05);
        whole.set_preferences(cm.preferences().clone());
        same_layers(&cm, &whole);
        // One of another size is not.
        let smaller = OccupancyGrid::new(0.05, 100, 100, [-1.0, -2.0, 0.0]);
        assert!(!cm.update_static(&smaller));
    }
}
