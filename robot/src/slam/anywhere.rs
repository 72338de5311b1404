//! Where on its whole map is the chair? A search over every free cell and every heading
//! for the pose where one revolution's returns fit the map best, for a chair switched on
//! at a place nobody gave it, or carried while off: the local search of [`super::map_check`]
//! looks only around an estimate.
//!
//! It is a branch-and-bound search over a pyramid of the map's fit scores, as in the fast
//! correlative scan matching of Cartographer (Hess et al., "Real-time loop closure in 2D
//! LIDAR SLAM", 2016): the level-h score of a cell is the best level-0 score in the
//! 2^h × 2^h cells above and to its right, so the sum over the returns of level-h scores
//! bounds every pose in that square from above, and a square whose bound cannot beat what
//! is already found is never looked inside. Returns are scored as the map check scores
//! them, 1 on a wall falling to 0 at its tolerance.
//!
//! A search keeps its own state and does a bounded amount of work a call
//! ([`Search::advance`]), so that the control cycle that drives it keeps its period and a
//! replay repeats it step for step. Its answer is every place (poses at least `distinct_m`
//! or `distinct_rad` apart) that scores within `window` of the best once refined: one, and
//! the scan tells where the chair is; several (a corridor whose ends the scan does not
//! reach, a hall whose furniture moved since the survey), and the localisation follows them
//! all as the chair moves ([`Hypotheses`]) until one leads.

use conav_protocol::grid::{OccupancyGrid, FREE};
use conav_protocol::Pose2;
use serde::{Deserialize, Serialize};

use super::map_match::DistanceField;
use crate::geometry::wrap_angle;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AnywhereConfig {
    /// Search the whole map when the chair's position is unknown, and when the search
    /// around the estimate has not found it.
    pub enabled: bool,
    /// Returns used: one in each square of `thin_m` (m), then thinned evenly to
    /// `max_points`.
    pub thin_m: f64,
    pub max_points: usize,
    /// Returns farther than this are not used (m): they set the heading step (the
    /// tolerance at this range), and few maps are true that far.
    pub max_range_m: f64,
    /// Poses this far apart (m, or rad in heading) are different places.
    pub distinct_m: f64,
    pub distinct_rad: f64,
    /// Following several places as the chair moves, the best is taken once its mean fit
    /// leads every other's by this share …
    pub ambiguity: f64,
    /// … and the chair has moved this far (m) or turned this much (rad) since the search's
    /// revolution, so that the scans have seen something new.
    pub confirm_m: f64,
    pub confirm_rad: f64,
    /// Places followed for this many revolutions without one leading: the search starts
    /// again from the newest revolution.
    pub follow_revolutions: u32,
    /// A pose whose returns score less than this share of their number (each 0–1) is not
    /// worth looking at.
    pub min_score: f64,
    /// Leaves within this share of the best are kept and refined as places: the lattice
    /// they lie on can cost a right pose this much.
    pub window: f64,
    /// The search's own scores count a return on a wall within this (m), wider than the
    /// check's tolerance, so that the lattice costs a right pose little.
    pub coarse_tolerance_m: f64,
    /// Squares scored per call of [`Search::advance`] (each costs a lookup per return):
    /// about 1–2 ms of one core at 200 returns.
    pub budget: usize,
    /// The chair stands on free cells at least this far from a wall (m).
    pub clearance_m: f64,
}

impl Default for AnywhereConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            thin_m: 0.25,
            max_points: 300,
            max_range_m: 20.0,
            distinct_m: 1.0,
            distinct_rad: 0.5,
            ambiguity: 0.1,
            confirm_m: 1.0,
            confirm_rad: 1.0,
            follow_revolutions: 150,
            min_score: 0.4,
            window: 0.25,
            coarse_tolerance_m: 0.3,
            budget: 4000,
            clearance_m: 0.2,
        }
    }
}

impl AnywhereConfig {
    /// For configurations and recordings made before the search existed: off, so that they
    /// replay as they ran.
    pub fn off() -> Self {
        Self {
            enabled: false,
            ..Self::default()
        }
    }
}

/// The map's scores at every level, built once per map.
#[derive(Debug, Clone)]
pub struct PlaceIndex {
    resolution_m: f64,
    origin: [f64; 2],
    width: i64,
    height: i64,
    /// Level h: `(width + pad) × (height + pad)` scores (0–255), `pad = 2^h − 1` cells
    /// before the grid's first column and row, so that a square reaching out of the grid
    /// on the low side still bounds the cells of it that are inside.
    levels: Vec<Vec<u8>>,
    /// Cells the chair may stand on (free, clear of walls).
    standable: Vec<bool>,
}

impl PlaceIndex {
    /// The index of `grid`, its walls' distances from `field` (whose reach must be at least
    /// `tolerance_m`), returns scored within `tolerance_m` of a wall.
    pub fn new(
        grid: &OccupancyGrid,
        field: &DistanceField,
        tolerance_m: f64,
        cfg: &AnywhereConfig,
    ) -> Self {
        let (w, h) = (i64::from(grid.width), i64::from(grid.height));
        let mut base = vec![0u8; (w * h) as usize];
        let mut standable = vec![false; (w * h) as usize];
        for cy in 0..grid.height {
            for cx in 0..grid.width {
                let i = (i64::from(cy) * w + i64::from(cx)) as usize;
                let (x, y) = grid.center_of(cx, cy);
                let d = field.sample([x, y]).map(|(d, _)| d);
                if let Some(d) = d.filter(|d| *d < tolerance_m) {
                    base[i] = (255.0 * (1.0 - d / tolerance_m)).round() as u8;
                }
                standable[i] = grid.cells[i] == FREE && d.is_none_or(|d| d >= cfg.clearance_m);
            }
        }
        // Enough levels that the top one has about 16 squares a side.
        let top = (w.max(h) as f64 / 16.0).log2().ceil().clamp(0.0, 10.0) as u32;
        let mut levels = vec![base];
        for level in 1..=top {
            let (half, pad) = (1i64 << (level - 1), (1i64 << level) - 1);
            let below = &levels[level as usize - 1];
            let get = |x: i64, y: i64| -> u8 {
                let p = half - 1;
                if x < -p || y < -p || x >= w || y >= h {
                    0
                } else {
                    below[((y + p) * (w + p) + x + p) as usize]
                }
            };
            let stride = w + pad;
            let mut scores = vec![0u8; (stride * (h + pad)) as usize];
            for y in -pad..h {
                for x in -pad..w {
                    scores[((y + pad) * stride + x + pad) as usize] = get(x, y)
                        .max(get(x + half, y))
                        .max(get(x, y + half))
                        .max(get(x + half, y + half));
                }
            }
            levels.push(scores);
        }
        Self {
            resolution_m: f64::from(grid.resolution_m),
            origin: [f64::from(grid.origin[0]), f64::from(grid.origin[1])],
            width: w,
            height: h,
            levels,
            standable,
        }
    }

    /// The level-h score at cell (x, y); 0 outside.
    fn score(&self, level: usize, x: i64, y: i64) -> u32 {
        let pad = (1i64 << level) - 1;
        if x < -pad || y < -pad || x >= self.width || y >= self.height {
            return 0;
        }
        u32::from(self.levels[level][((y + pad) * (self.width + pad) + x + pad) as usize])
    }

    fn standable(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && x < self.width
            && y < self.height
            && self.standable[(y * self.width + x) as usize]
    }

    /// The pose of the chair at cell (x, y) facing `theta`.
    fn pose(&self, x: i64, y: i64, theta: f64) -> Pose2 {
        Pose2::new(
            self.origin[0] + (x as f64 + 0.5) * self.resolution_m,
            self.origin[1] + (y as f64 + 0.5) * self.resolution_m,
            theta,
        )
    }
}

/// One of `points` in each square of `cell_m`, in their order: what stands far off (a
/// corridor's end, a door) then weighs as much as the wall beside the chair, which gives
/// most returns.
pub fn spread(points: &[[f64; 2]], cell_m: f64) -> Vec<[f64; 2]> {
    let mut seen = crate::hashing::CellSet::<(i64, i64)>::default();
    points
        .iter()
        .filter(|p| {
            seen.insert((
                (p[0] / cell_m).floor() as i64,
                (p[1] / cell_m).floor() as i64,
            ))
        })
        .copied()
        .collect()
}

/// Places that a search could not tell apart, followed as the chair moves: each placed by
/// the LiDAR odometry's motion since the search's revolution and scored on every
/// revolution's returns, until one leads.
#[derive(Debug, Clone, PartialEq)]
pub struct Hypotheses {
    /// Each place at the search's revolution and its summed fit, and how many revolutions.
    places: Vec<(Pose2, f64)>,
    revolutions: u32,
    cfg: AnywhereConfig,
}

/// What following the places says after a revolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// This place (now) leads: take it.
    Found(Pose2),
    /// Not yet: still this many places.
    Following(usize),
    /// Followed long enough without one leading.
    GaveUp { best: Pose2, second: Pose2 },
}

impl Hypotheses {
    pub fn new(decision: &Decision, cfg: AnywhereConfig) -> Self {
        Self {
            places: decision.hypotheses.iter().map(|h| (h.pose, 0.0)).collect(),
            revolutions: 0,
            cfg,
        }
    }

    /// How many places are followed.
    pub fn len(&self) -> usize {
        self.places.len()
    }

    /// Whether none is.
    pub fn is_empty(&self) -> bool {
        self.places.is_empty()
    }

    /// One revolution: `motion` is where the chair is now relative to where it was at the
    /// search's revolution (the LiDAR odometry's), `fit_at` a pose's fit on the map for this
    /// revolution's returns (None: too few returns).
    pub fn observe(
        &mut self,
        motion: Pose2,
        fit_at: impl Fn(Pose2) -> Option<f64>,
        accept_fit: f64,
    ) -> Verdict {
        let now = |p: Pose2| crate::geometry::compose(p, motion);
        let fits: Vec<Option<f64>> = self.places.iter().map(|(p, _)| fit_at(now(*p))).collect();
        if fits.iter().all(Option::is_none) {
            return Verdict::Following(self.places.len());
        }
        // Each place's mean fit over the revolutions since the search. (An average that
        // forgets, a fifth a revolution, was tried: it took a wrong place in the L-hall, whose
        // furniture moved since its survey, twice in 50 starts; the mean, none.)
        for ((_, sum), f) in self.places.iter_mut().zip(&fits) {
            *sum += f.unwrap_or(0.0);
        }
        self.revolutions += 1;
        let mean = |sum: f64| sum / f64::from(self.revolutions);
        self.places.sort_by(|a, b| b.1.total_cmp(&a.1));
        let best = mean(self.places[0].1);
        let cfg = self.cfg;
        // Places that fall out of the window are dropped.
        self.places
            .retain(|(_, sum)| mean(*sum) >= (1.0 - cfg.window) * best);
        let leader = now(self.places[0].0);
        let current = fit_at(leader).unwrap_or(0.0);
        let moved = motion.x.hypot(motion.y) >= cfg.confirm_m
            || wrap_angle(motion.theta).abs() >= cfg.confirm_rad;
        let leads = self
            .places
            .get(1)
            .is_none_or(|(_, sum)| mean(*sum) < (1.0 - cfg.ambiguity) * best);
        if current >= accept_fit && (self.places.len() == 1 || (moved && leads)) {
            return Verdict::Found(leader);
        }
        if self.revolutions >= cfg.follow_revolutions {
            let second = self.places.get(1).map_or(leader, |(p, _)| now(*p));
            return Verdict::GaveUp {
                best: leader,
                second,
            };
        }
        Verdict::Following(self.places.len())
    }
}

/// A square of candidate positions: cells `[x, x + 2^level) × [y, y + 2^level)`.
#[derive(Debug, Clone, Copy)]
struct Square {
    x: i64,
    y: i64,
    level: usize,
    bound: u32,
}

/// A pose found, and its score (the sum over the returns, each 0–1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scored {
    pub pose: Pose2,
    pub score: f64,
}

/// At most this many places are refined; a search that keeps more cannot tell them apart.
const MAX_PLACES: usize = 48;
/// A refinement costs about as much as this many squares (its 800 poses).
const REFINE_COST: usize = 800;

/// What a finished search found.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The best place refined: its pose, the share of the returns on a wall there, and its
    /// score.
    pub pose: Pose2,
    pub fit: f64,
    pub score: f64,
    /// Every place that scores within the window of the best, refined, best first (the
    /// best among them): more than one, and the scan alone cannot tell which it is.
    pub hypotheses: Vec<Scored>,
    /// Returns scored, squares scored, places refined.
    pub points: usize,
    pub squares: usize,
    pub places: usize,
}

impl Decision {
    /// The best place stands out from every other by more than the window.
    pub fn unique(&self) -> bool {
        self.hypotheses.len() <= 1
    }

    /// The best place other than the best.
    pub fn alike(&self) -> Option<Scored> {
        self.hypotheses.get(1).copied()
    }
}

fn apart(a: Pose2, b: Pose2, cfg: &AnywhereConfig) -> bool {
    (a.x - b.x).hypot(a.y - b.y) > cfg.distinct_m
        || wrap_angle(a.theta - b.theta).abs() > cfg.distinct_rad
}

/// One search, advanced a budget at a time: first the branch and bound over every heading,
/// then each place it kept refined (the leaves lie on a 5 cm, half-degree lattice, which
/// can cost a right pose more than a wrong one, so places are compared only once each is
/// where it fits best).
#[derive(Debug, Clone)]
pub struct Search {
    cfg: AnywhereConfig,
    points: Vec<[f64; 2]>,
    step_rad: f64,
    headings: usize,
    /// The heading being searched, its returns' cell offsets, and its squares to look in.
    heading: usize,
    offsets: Vec<(i64, i64)>,
    stack: Vec<Square>,
    started: bool,
    /// Leaves that scored within the window of the best, as (x, y, heading, score);
    /// pruned as the best rises.
    kept: Vec<(i64, i64, usize, u32)>,
    best: u32,
    squares: usize,
    /// Once the branch and bound is done: the places to refine (best leaf first), whether
    /// there were more than can be refined, and those refined (pose, fit, score).
    places: Option<Vec<Scored>>,
    overflow: Option<Scored>,
    refined: Vec<(Pose2, f64, f64)>,
}

impl Search {
    /// A search for where `points_in_base` (returns in the chair's height band, x and y in
    /// `base_link`) were seen from. None with too few returns to say anything.
    pub fn new(
        points_in_base: &[[f64; 2]],
        tolerance_m: f64,
        min_points: usize,
        cfg: AnywhereConfig,
    ) -> Option<Self> {
        let near: Vec<[f64; 2]> = points_in_base
            .iter()
            .filter(|p| p[0].hypot(p[1]) <= cfg.max_range_m)
            .copied()
            .collect();
        let spread = spread(&near, cfg.thin_m);
        if spread.len() < min_points.max(1) {
            return None;
        }
        let stride = spread.len().div_ceil(cfg.max_points.max(1));
        let points: Vec<[f64; 2]> = spread.iter().step_by(stride).copied().collect();
        // The heading step moves the 90th-percentile return by the check's tolerance.
        let mut ranges: Vec<f64> = points.iter().map(|p| p[0].hypot(p[1])).collect();
        ranges.sort_by(f64::total_cmp);
        let far = ranges[(ranges.len() * 9 / 10).min(ranges.len() - 1)].max(1.0);
        let headings = (std::f64::consts::TAU / (tolerance_m / far))
            .ceil()
            .max(8.0) as usize;
        Some(Self {
            cfg,
            points,
            step_rad: std::f64::consts::TAU / headings as f64,
            headings,
            heading: 0,
            offsets: Vec::new(),
            stack: Vec::new(),
            started: false,
            kept: Vec::new(),
            best: 0,
            squares: 0,
            places: None,
            overflow: None,
            refined: Vec::new(),
        })
    }

    /// The score a square must reach to be looked into: the floor, or within the window
    /// of the best so far.
    fn threshold(&self) -> u32 {
        let floor = (self.cfg.min_score * 255.0 * self.points.len() as f64) as u32;
        let window = ((1.0 - self.cfg.window).max(0.0) * f64::from(self.best)) as u32;
        floor.max(window)
    }

    fn bound(&self, index: &PlaceIndex, level: usize, x: i64, y: i64) -> u32 {
        self.offsets
            .iter()
            .map(|(ox, oy)| index.score(level, x + ox, y + oy))
            .sum()
    }

    /// Starts heading `k`: its returns' offsets and the top level's squares; returns
    /// how many were scored.
    fn start_heading(&mut self, index: &PlaceIndex, k: usize) -> usize {
        let theta = k as f64 * self.step_rad;
        let (s, c) = theta.sin_cos();
        let res = index.resolution_m;
        self.offsets = self
            .points
            .iter()
            .map(|p| {
                let (x, y) = (c * p[0] - s * p[1], s * p[0] + c * p[1]);
                (
                    (x / res + 0.5).floor() as i64,
                    (y / res + 0.5).floor() as i64,
                )
            })
            .collect();
        let top = index.levels.len() - 1;
        let size = 1i64 << top;
        let mut squares = Vec::new();
        for y in (0..index.height).step_by(size as usize) {
            for x in (0..index.width).step_by(size as usize) {
                let bound = self.bound(index, top, x, y);
                squares.push(Square {
                    x,
                    y,
                    level: top,
                    bound,
                });
            }
        }
        let n = squares.len();
        self.squares += n;
        // Best last: the stack pops it first.
        squares.sort_by_key(|s| s.bound);
        self.stack = squares;
        n
    }

    /// Does up to the configured budget of work; true when the search is done.
    /// `refine`: where a pose fits best nearby, its fit and its score.
    pub fn advance(
        &mut self,
        index: &PlaceIndex,
        refine: impl Fn(Pose2) -> Option<(Pose2, f64, f64)>,
    ) -> bool {
        let mut spent = 0usize;
        if self.places.is_none() {
            if !self.branch_and_bound(index, &mut spent) {
                return false;
            }
            self.places = Some(self.distinct_places(index));
        }
        let places = self.places.as_deref().unwrap_or_default();
        while self.refined.len() < places.len() {
            if spent >= self.cfg.budget {
                return false;
            }
            let place = places[self.refined.len()];
            self.refined
                .push(refine(place.pose).unwrap_or((place.pose, 0.0, 0.0)));
            spent += REFINE_COST;
        }
        true
    }

    /// The branch and bound, within `spent` of the budget; true when it is done.
    fn branch_and_bound(&mut self, index: &PlaceIndex, spent: &mut usize) -> bool {
        loop {
            if self.stack.is_empty() {
                let next = if self.started { self.heading + 1 } else { 0 };
                if next >= self.headings {
                    return true;
                }
                self.started = true;
                self.heading = next;
                *spent += self.start_heading(index, next);
            }
            if *spent >= self.cfg.budget {
                return false;
            }
            let Some(sq) = self.stack.pop() else { continue };
            if sq.bound < self.threshold() {
                // Squares are pushed best last, so what is below it in this batch is no
                // better, but other batches may be: go on popping.
                continue;
            }
            if sq.level == 0 {
                if index.standable(sq.x, sq.y) {
                    self.keep(sq.x, sq.y, sq.bound);
                }
                continue;
            }
            let level = sq.level - 1;
            let half = 1i64 << level;
            let mut scored: Vec<Square> = [(0, 0), (half, 0), (0, half), (half, half)]
                .into_iter()
                .map(|(dx, dy)| (sq.x + dx, sq.y + dy))
                .filter(|(x, y)| *x < index.width && *y < index.height)
                .map(|(x, y)| Square {
                    x,
                    y,
                    level,
                    bound: self.bound(index, level, x, y),
                })
                .collect();
            *spent += scored.len();
            self.squares += scored.len();
            scored.sort_by_key(|s| s.bound);
            self.stack.extend(scored);
        }
    }

    fn keep(&mut self, x: i64, y: i64, score: u32) {
        if score > self.best {
            self.best = score;
            let t = self.threshold();
            self.kept.retain(|k| k.3 >= t);
        }
        self.kept.push((x, y, self.heading, score));
    }

    /// The kept leaves as places, the best leaf of each, best first; beyond
    /// `MAX_PLACES`, the first left out is kept aside.
    fn distinct_places(&mut self, index: &PlaceIndex) -> Vec<Scored> {
        let mut leaves: Vec<Scored> = self
            .kept
            .iter()
            .map(|k| Scored {
                pose: index.pose(k.0, k.1, wrap_angle(k.2 as f64 * self.step_rad)),
                score: f64::from(k.3) / 255.0,
            })
            .collect();
        leaves.sort_by(|a, b| b.score.total_cmp(&a.score));
        let mut places: Vec<Scored> = Vec::new();
        for leaf in leaves {
            if places.iter().all(|p| apart(p.pose, leaf.pose, &self.cfg)) {
                if places.len() == MAX_PLACES {
                    self.overflow = Some(leaf);
                    break;
                }
                places.push(leaf);
            }
        }
        places
    }

    /// What the search decided, once [`Search::advance`] said it is done. None where no
    /// pose reached the floor score. Where more places scored near the best than can be
    /// refined, the first of those left out stands as a hypothesis too: the search cannot
    /// tell.
    pub fn decision(&self) -> Option<Decision> {
        let mut refined = self.refined.clone();
        refined.sort_by(|a, b| b.2.total_cmp(&a.2));
        let &(pose, fit, score) = refined.first()?;
        let mut hypotheses: Vec<Scored> = Vec::new();
        for r in &refined {
            if r.2 >= (1.0 - self.cfg.window) * score
                && hypotheses.iter().all(|h| apart(h.pose, r.0, &self.cfg))
            {
                hypotheses.push(Scored {
                    pose: r.0,
                    score: r.2,
                });
            }
        }
        hypotheses.extend(self.overflow);
        Some(Decision {
            pose,
            fit,
            score,
            hypotheses,
            points: self.points.len(),
            squares: self.squares,
            places: refined.len(),
        })
    }

    /// The heading being searched, of how many.
    pub fn progress(&self) -> (usize, usize) {
        (self.heading, self.headings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slam::map_check::{fit, refine, CheckConfig};
    use conav_protocol::grid::OCCUPIED;

    /// A grid of 5 cm cells from (-0.5, -0.5) m, `width` × `height`, occupied where `wall`
    /// says of a cell's centre.
    fn grid(width: u32, height: u32, wall: impl Fn(f64, f64) -> bool) -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.05, width, height, [-0.5, -0.5, 0.0]);
        for cy in 0..height {
            for cx in 0..width {
                let (x, y) = g.center_of(cx, cy);
                if wall(x, y) {
                    g.cells[(cy * width + cx) as usize] = OCCUPIED;
                }
            }
        }
        g
    }

    /// A 12 m × 8 m room with its north-east corner cut off, an inner wall, a pillar and a
    /// niche: no two places alike.
    fn room() -> OccupancyGrid {
        let near = |v: f64, at: f64| (v - at).abs() < 0.026;
        grid(260, 180, |x, y| {
            near(y, 0.0) && (0.0..=12.0).contains(&x)
                || near(y, 8.0) && (0.0..=9.0).contains(&x)
                || near(y, 6.5) && (9.0..=12.0).contains(&x)
                || near(x, 0.0) && (0.0..=8.0).contains(&y)
                || near(x, 9.0) && (6.5..=8.0).contains(&y)
                || near(x, 12.0) && (0.0..=6.5).contains(&y)
                || near(x, 5.0) && (0.0..=4.5).contains(&y)
                || (x - 8.5).hypot(y - 4.5) < 0.25
                || near(y, 6.5) && (0.0..=2.0).contains(&x)
        })
    }

    /// What a LiDAR at `truth` sees of `g`'s walls: the nearest wall cell along each of
    /// 720 rays, in `base_link`.
    fn scan(g: &OccupancyGrid, truth: Pose2) -> Vec<[f64; 2]> {
        let mut out = Vec::new();
        for i in 0..720 {
            let a = truth.theta + f64::from(i) * std::f64::consts::TAU / 720.0;
            let mut r = 0.3;
            while r < 20.0 {
                let (x, y) = (truth.x + r * a.cos(), truth.y + r * a.sin());
                match g.cell_of(x, y).and_then(|(cx, cy)| g.get(cx, cy)) {
                    Some(OCCUPIED) => {
                        let b = a - truth.theta;
                        out.push([r * b.cos(), r * b.sin()]);
                        break;
                    }
                    None => break,
                    _ => r += 0.02,
                }
            }
        }
        out
    }

    fn run(g: &OccupancyGrid, points: &[[f64; 2]]) -> Decision {
        let check = CheckConfig::default();
        let cfg = AnywhereConfig::default();
        let field = DistanceField::new(g, cfg.coarse_tolerance_m);
        let index = PlaceIndex::new(g, &field, cfg.coarse_tolerance_m, &cfg);
        let mut s = Search::new(points, check.tolerance_m, check.min_points, cfg).unwrap();
        let mut calls = 0;
        while !s.advance(&index, |p| refine(&field, points, p, &check)) {
            calls += 1;
            assert!(calls < 10_000, "the search ends");
        }
        s.decision().expect("something fits")
    }

    #[test]
    fn a_chair_anywhere_in_the_room_facing_anywhere_is_found() {
        let g = room();
        let check = CheckConfig::default();
        let field = DistanceField::new(&g, check.tolerance_m);
        for truth in [
            Pose2::new(2.0, 2.0, 0.3),
            Pose2::new(9.5, 2.5, -2.6),
            Pose2::new(3.0, 7.2, 1.9),
            Pose2::new(10.5, 5.5, 3.1),
        ] {
            let points = scan(&g, truth);
            let d = run(&g, &points);
            assert!(d.unique(), "{truth:?}: {d:?}");
            let p = d.pose;
            let err = (p.x - truth.x).hypot(p.y - truth.y);
            let turn = wrap_angle(p.theta - truth.theta).abs();
            assert!(err < 0.04 && turn < 0.02, "{truth:?}: found {p:?}");
            assert!(d.fit > 0.95, "fit {}", d.fit);
            assert!((fit(&field, &points, p, &check).unwrap() - d.fit).abs() < 1e-9);
        }
    }

    #[test]
    fn a_corridor_whose_ends_it_cannot_see_is_ambiguous_and_an_end_in_view_ranks_the_right_place_first(
    ) {
        // Walls at y = 0 and 2 m for 40 m, a cabinet near one end (else each end looks
        // like the other turned about), a room open to it 10.5 m from that end; the scan keeps
        // to 6 m.
        let near = |v: f64, at: f64| (v - at).abs() < 0.026;
        let g = grid(820, 60, |x, y| {
            let wall = (near(y, 0.0) || near(y, 2.0)) && (0.0..=40.0).contains(&x)
                || (near(x, 0.0) || near(x, 40.0)) && (0.0..=2.0).contains(&y)
                || (0.0..=0.8).contains(&y) && (near(x, 1.0) || near(x, 2.0))
                || near(y, 0.8) && (1.0..=2.0).contains(&x)
                || near(y, 5.0) && (10.5..=14.5).contains(&x)
                || (near(x, 10.5) || near(x, 14.5)) && (2.0..=5.0).contains(&y);
            // The room north of the corridor is open to it along 3.8 m.
            wall && !(near(y, 2.0) && (10.6..14.4).contains(&x))
        });
        let truth = Pose2::new(20.0, 1.0, 0.2);
        let near: Vec<[f64; 2]> = scan(&g, truth)
            .into_iter()
            .filter(|p| p[0].hypot(p[1]) < 6.0)
            .collect();
        let d = run(&g, &near);
        assert!(!d.unique() && d.hypotheses.len() > 10, "{d:?}");
        // Near an end, the end it sees ranks the right place first; the other end, turned
        // about, looks alike but for the cabinet.
        let start = Pose2::new(4.0, 1.0, 0.2);
        let within = |p: Pose2, r: f64| -> Vec<[f64; 2]> {
            scan(&g, p)
                .into_iter()
                .filter(|q| q[0].hypot(q[1]) < r)
                .collect()
        };
        let d = run(&g, &within(start, 8.0));
        assert!(
            (d.pose.x - start.x).hypot(d.pose.y - start.y) < 0.1,
            "{d:?}"
        );
        assert!(!d.unique(), "{d:?}");
    }

    #[test]
    fn of_places_followed_the_one_that_keeps_fitting_as_the_chair_moves_is_taken() {
        // Two places alike at the search; once the chair has moved half a metre, returns
        // fit only at the first. Each is placed by the motion since the search.
        let (a, b) = (Pose2::new(4.0, 1.0, 0.2), Pose2::new(36.0, 1.0, -2.94));
        let decision = Decision {
            pose: a,
            fit: 1.0,
            score: 100.0,
            hypotheses: vec![
                Scored {
                    pose: a,
                    score: 100.0,
                },
                Scored {
                    pose: b,
                    score: 97.0,
                },
            ],
            points: 100,
            squares: 0,
            places: 2,
        };
        let cfg = AnywhereConfig::default();
        let mut places = Hypotheses::new(&decision, cfg);
        let mut found = None;
        for k in 1..=40 {
            let motion = Pose2::new(0.05 * f64::from(k), 0.0, 0.0);
            let (at_a, at_b) = (
                crate::geometry::compose(a, motion),
                crate::geometry::compose(b, motion),
            );
            let seen_more = motion.x > 0.5;
            let fit_at = |p: Pose2| {
                let near = |q: Pose2| (p.x - q.x).hypot(p.y - q.y) < 1e-6;
                Some(if near(at_a) {
                    0.95
                } else if near(at_b) && seen_more {
                    0.6
                } else {
                    0.93
                })
            };
            match places.observe(motion, fit_at, 0.7) {
                Verdict::Found(p) => {
                    found = Some((k, p));
                    break;
                }
                Verdict::Following(n) => assert!(n >= 1),
                other => panic!("{other:?}"),
            }
        }
        let (k, p) = found.expect("one place taken");
        // Not while both fitted alike (the first 10 revolutions), and the right one.
        assert!(k > 10, "after {k} revolutions");
        assert!(
            (p.x - (a.x + 0.05 * f64::from(k) * a.theta.cos())).abs() < 1e-6,
            "{p:?}"
        );
    }

    #[test]
    fn places_that_stay_alike_are_given_up_on() {
        // A featureless corridor, both ends out of reach: driving on tells nothing.
        let g = grid(820, 60, |x, y| {
            (y.abs() < 0.026 || (y - 2.0).abs() < 0.026) && (0.05..40.0).contains(&x)
        });
        let short = |p: Pose2| -> Vec<[f64; 2]> {
            scan(&g, p)
                .into_iter()
                .filter(|q| q[0].hypot(q[1]) < 5.0)
                .collect()
        };
        let start = Pose2::new(20.0, 1.0, 0.0);
        let d = run(&g, &short(start));
        let check = CheckConfig::default();
        let cfg = AnywhereConfig::default();
        let field = DistanceField::new(&g, cfg.coarse_tolerance_m);
        let mut places = Hypotheses::new(&d, cfg);
        let mut verdict = Verdict::Following(places.len());
        for k in 1..=cfg.follow_revolutions {
            let now = Pose2::new(start.x + 0.02 * f64::from(k), 1.0, 0.0);
            let seen = spread(&short(now), cfg.thin_m);
            let motion = crate::geometry::relative(start, now);
            verdict = places.observe(motion, |p| fit(&field, &seen, p, &check), check.accept_fit);
            assert!(!matches!(verdict, Verdict::Found(_)), "{verdict:?} at {k}");
        }
        assert!(matches!(verdict, Verdict::GaveUp { .. }), "{verdict:?}");
    }

    #[test]
    fn a_scan_from_another_building_scores_low_and_a_short_one_says_nothing() {
        let g = room();
        // A round room of 3 m radius.
        let circle: Vec<[f64; 2]> = (0..360)
            .map(|i| f64::from(i).to_radians())
            .map(|a| [3.0 * a.cos(), 3.0 * a.sin()])
            .collect();
        let check = CheckConfig::default();
        let cfg = AnywhereConfig::default();
        let field = DistanceField::new(&g, cfg.coarse_tolerance_m);
        let index = PlaceIndex::new(&g, &field, cfg.coarse_tolerance_m, &cfg);
        let mut s = Search::new(&circle, check.tolerance_m, check.min_points, cfg).unwrap();
        while !s.advance(&index, |p| refine(&field, &circle, p, &check)) {}
        if let Some(d) = s.decision() {
            assert!(d.fit < check.accept_fit, "fit {}", d.fit);
        }
        assert!(Search::new(&circle[..10], check.tolerance_m, check.min_points, cfg).is_none());
    }
}
