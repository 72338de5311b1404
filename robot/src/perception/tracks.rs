//! People tracked from the LiDAR: what the static map does not explain, clustered, each
//! cluster of a person's size a measurement, and a constant-velocity Kalman filter per
//! track with gated nearest-neighbour association.
//!
//! One revolution is one update ([`Tracker::update`]):
//! 1. The revolution's obstacle points that the static map does not explain are linked
//!    into clusters (points within `cluster_m` of each other).
//! 2. A cluster of at least `min_points` whose extent is at most `max_extent_m` is a
//!    measurement: its centroid moved away from the sensor by 0.64 of a body's radius
//!    (the LiDAR sees the near half of a person; the mean of a half circle's points lies
//!    2r/π short of its centre).
//! 3. Each track is predicted to the revolution's time; measurements and tracks are paired
//!    nearest first by the Mahalanobis distance of the innovation, within the gate
//!    (χ² with two degrees of freedom, 99 %: 9.21); each pair updates its track.
//! 4. A measurement left over starts a tentative track (velocity unknown, ±1 m/s); a
//!    track hit `confirm_hits` times is confirmed; one not hit for `coast_s` (a
//!    tentative one: two revolutions) is dropped.
//! 5. A confirmed track becomes a person, for good, once it has walked: `walked_m` within
//!    `walk_window_s`, at `walking_mps` or more. A board wheeled in and standing
//!    there stays a track that is not a person: it is an obstacle the map lacks, for the
//!    planner, as before.
//!
//! Everything is in `map`; the order of tracks and of pairs is fixed, so a replay tracks
//! the same to the bit.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PeopleConfig {
    /// Points this near each other are one cluster (m).
    pub cluster_m: f64,
    /// A measurement has at least this many points …
    pub min_points: usize,
    /// … and is no larger across than this (m).
    pub max_extent_m: f64,
    /// A person's radius as the tracker and the MPC take it (m).
    pub body_radius_m: f64,
    /// The centroid's noise (m, one σ) and the walkers' acceleration (m/s², one σ).
    pub measurement_sigma_m: f64,
    pub accel_sigma_mps2: f64,
    /// Mahalanobis gate (squared).
    pub gate: f64,
    pub confirm_hits: u32,
    /// A confirmed track unseen this long is dropped (s).
    pub coast_s: f64,
    /// A confirmed track is a person once it has moved this far (m) within this long (s),
    /// at this speed (m/s): a steady walk, not the drift of a standing thing's estimate
    /// as the chair sees more or less of it.
    pub walked_m: f64,
    pub walk_window_s: f64,
    pub walking_mps: f64,
    /// The gap the MPC keeps between the chair and a person's body (m): personal space,
    /// more than the margin it keeps from walls.
    pub personal_space_m: f64,
}

impl Default for PeopleConfig {
    fn default() -> Self {
        Self {
            cluster_m: 0.25,
            min_points: 3,
            max_extent_m: 0.9,
            body_radius_m: 0.25,
            measurement_sigma_m: 0.06,
            accel_sigma_mps2: 1.5,
            gate: 9.21,
            confirm_hits: 3,
            coast_s: 1.0,
            walked_m: 0.6,
            walk_window_s: 1.5,
            walking_mps: 0.3,
            personal_space_m: 0.4,
        }
    }
}

impl PeopleConfig {
    /// Every setting in range, or what is wrong with the first that is not.
    pub fn check(&self) -> Result<(), String> {
        let positive = [
            ("cluster_m", self.cluster_m, 2.0),
            ("max_extent_m", self.max_extent_m, 5.0),
            ("body_radius_m", self.body_radius_m, 1.0),
            ("measurement_sigma_m", self.measurement_sigma_m, 1.0),
            ("accel_sigma_mps2", self.accel_sigma_mps2, 20.0),
            ("gate", self.gate, 100.0),
            ("coast_s", self.coast_s, 30.0),
            ("walked_m", self.walked_m, 10.0),
            ("walk_window_s", self.walk_window_s, 30.0),
            ("walking_mps", self.walking_mps, 3.0),
            ("personal_space_m", self.personal_space_m, 3.0),
        ];
        for (name, v, top) in positive {
            if !(v.is_finite() && v > 0.0 && v <= top) {
                return Err(format!(
                    "perception.people.{name} must be in (0, {top}], got {v}"
                ));
            }
        }
        if self.min_points == 0 || self.confirm_hits == 0 {
            return Err("perception.people.min_points and confirm_hits must be at least 1".into());
        }
        Ok(())
    }
}

/// A track as the rest of the node sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    pub id: u64,
    /// Position (m) and velocity (m/s) in `map`.
    pub at: [f64; 2],
    pub velocity: [f64; 2],
    /// Position σ (m), the larger axis.
    pub sigma_m: f64,
    pub confirmed: bool,
    /// It has walked: a person.
    pub person: bool,
    /// When it was last measured (s).
    pub seen_s: f64,
}

#[derive(Debug, Clone)]
struct Filter {
    id: u64,
    /// x, y, vx, vy.
    x: [f64; 4],
    p: [[f64; 4]; 4],
    /// When the state is for (s).
    t: f64,
    hits: u32,
    seen_s: f64,
    /// Where it was measured to be, over the last `walk_window_s`.
    trail: Vec<(f64, [f64; 2])>,
    person: bool,
}

impl Filter {
    /// Takes measurement `z` at `t`: the correction, the count, the trail; and whether it
    /// has now walked (steadily, `walked_m` within `walk_window_s`, at `walking_mps` or
    /// more).
    fn measured(&mut self, t: f64, z: [f64; 2], r: f64, cfg: &PeopleConfig) {
        correct(self, z, r);
        self.hits += 1;
        self.seen_s = t;
        self.trail.retain(|(s, _)| t - s <= cfg.walk_window_s);
        self.trail.push((t, z));
        if self.hits >= cfg.confirm_hits
            && walked_steadily(&self.trail, cfg)
            && self.x[2].hypot(self.x[3]) >= cfg.walking_mps
        {
            self.person = true;
        }
    }
}

/// True when the measurements of `trail` (time, position) went `walked_m` or more, at
/// least `STEADY_POINTS` of them, each within `STEADY_M` of where a steady walk from the
/// first to the last would have been then: a walk, not a jump (a cluster that took in
/// something beside it, or lost it) nor a drift back and forth.
fn walked_steadily(trail: &[(f64, [f64; 2])], cfg: &PeopleConfig) -> bool {
    const STEADY_POINTS: usize = 8;
    const STEADY_M: f64 = 0.15;
    let (Some(&(t0, a)), Some(&(t1, b))) = (trail.first(), trail.last()) else {
        return false;
    };
    let far = (b[0] - a[0]).hypot(b[1] - a[1]) >= cfg.walked_m;
    if trail.len() < STEADY_POINTS || t1 <= t0 || !far {
        return false;
    }
    trail.iter().all(|(t, p)| {
        let f = (t - t0) / (t1 - t0);
        let on = [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
        (p[0] - on[0]).hypot(p[1] - on[1]) <= STEADY_M
    })
}

#[derive(Debug, Clone, Default)]
pub struct Tracker {
    cfg: PeopleConfig,
    filters: Vec<Filter>,
    next_id: u64,
}

impl Tracker {
    pub fn new(cfg: PeopleConfig) -> Self {
        Self {
            cfg,
            filters: Vec::new(),
            next_id: 1,
        }
    }

    pub fn config(&self) -> &PeopleConfig {
        &self.cfg
    }

    /// Forgets every track (the chair's position was wrong).
    pub fn clear(&mut self) {
        self.filters.clear();
    }

    /// The tracks as of the last update, predicted to `now`.
    pub fn tracks(&self, now: f64) -> Vec<Track> {
        self.filters
            .iter()
            .map(|f| {
                let dt = (now - f.t).max(0.0);
                Track {
                    id: f.id,
                    at: [f.x[0] + f.x[2] * dt, f.x[1] + f.x[3] * dt],
                    velocity: [f.x[2], f.x[3]],
                    sigma_m: f.p[0][0].max(f.p[1][1]).sqrt(),
                    confirmed: f.hits >= self.cfg.confirm_hits,
                    person: f.person,
                    seen_s: f.seen_s,
                }
            })
            .collect()
    }

    /// One revolution at time `t`: `points` (in `map`) are those the static map does not
    /// explain, seen from `sensor` (in `map`); a cluster is measured only where
    /// `on_floor` says the map has free floor for a body (nobody stands in a wall or beyond the map:
    /// a slice of wall that the map does not quite explain, sliding along as the chair
    /// passes, is not someone walking). Returns, for each of `points`, whether it belongs
    /// to a person: to a cluster measured on a person's track.
    pub fn update(
        &mut self,
        t: f64,
        points: &[[f64; 2]],
        sensor: [f64; 2],
        on_floor: impl Fn([f64; 2]) -> bool,
    ) -> Vec<bool> {
        let cfg = self.cfg;
        let (measurements, members): (Vec<[f64; 2]>, Vec<Vec<usize>>) =
            (clusters(points, sensor, &cfg).into_iter())
                .filter(|(z, _)| on_floor(*z))
                .unzip();
        // Which track each measurement went to (by id).
        let mut went = vec![None; measurements.len()];
        for f in &mut self.filters {
            predict(f, t, cfg.accel_sigma_mps2);
        }
        // Every pair within the gate, nearest first.
        let r = cfg.measurement_sigma_m.powi(2);
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, f) in self.filters.iter().enumerate() {
            for (j, z) in measurements.iter().enumerate() {
                let d2 = mahalanobis(f, *z, r);
                if d2 <= cfg.gate {
                    pairs.push((d2, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let (mut taken_f, mut taken_z) = (
            vec![false; self.filters.len()],
            vec![false; measurements.len()],
        );
        for (_, i, j) in pairs {
            if taken_f[i] || taken_z[j] {
                continue;
            }
            taken_f[i] = true;
            taken_z[j] = true;
            went[j] = Some(self.filters[i].id);
            self.filters[i].measured(t, measurements[j], r, &cfg);
        }
        // A confirmed track that lost its way while unseen (a person behind the rider turns
        // or stops) takes a measurement left over near where it was predicted, rather
        // than a second track being started on the same person.
        for (j, z) in measurements.iter().enumerate() {
            if taken_z[j] {
                continue;
            }
            let reach2 = (2.0 * cfg.body_radius_m + cfg.cluster_m).powi(2);
            let nearest = (self.filters.iter().enumerate())
                .filter(|(i, f)| !taken_f[*i] && f.hits >= cfg.confirm_hits)
                .map(|(i, f)| (i, (f.x[0] - z[0]).powi(2) + (f.x[1] - z[1]).powi(2)))
                .filter(|(_, d2)| *d2 <= reach2)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((i, _)) = nearest {
                taken_f[i] = true;
                taken_z[j] = true;
                went[j] = Some(self.filters[i].id);
                self.filters[i].measured(t, *z, r, &cfg);
            }
        }
        let confirm = cfg.confirm_hits;
        let coast = cfg.coast_s;
        self.filters.retain(|f| {
            let unseen = t - f.seen_s;
            if f.hits >= confirm {
                unseen <= coast
            } else {
                unseen <= 0.15
            }
        });
        for (j, z) in measurements.iter().enumerate() {
            if taken_z[j] {
                continue;
            }
            let mut p = [[0.0; 4]; 4];
            p[0][0] = r;
            p[1][1] = r;
            p[2][2] = 1.0;
            p[3][3] = 1.0;
            self.filters.push(Filter {
                id: self.next_id,
                x: [z[0], z[1], 0.0, 0.0],
                p,
                t,
                hits: 1,
                seen_s: t,
                trail: vec![(t, *z)],
                person: false,
            });
            self.next_id += 1;
        }
        let mut theirs = vec![false; points.len()];
        let person = |id: u64| self.filters.iter().any(|f| f.id == id && f.person);
        for (j, id) in went.iter().enumerate() {
            if id.is_some_and(person) {
                for &i in &members[j] {
                    theirs[i] = true;
                }
            }
        }
        theirs
    }
}

/// The clusters of `points` that are a person's size: each as its body's centre and the
/// indices of its points.
fn clusters(
    points: &[[f64; 2]],
    sensor: [f64; 2],
    cfg: &PeopleConfig,
) -> Vec<([f64; 2], Vec<usize>)> {
    let link = cfg.cluster_m;
    // Points by cell of the link's size, sorted: a point's neighbours are in the 3 × 3
    // cells around its own.
    let key = |p: &[f64; 2]| {
        (
            crate::geometry::cell(p[0], link),
            crate::geometry::cell(p[1], link),
        )
    };
    let mut order: Vec<((i64, i64), usize)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| (key(p), i))
        .collect();
    order.sort_unstable();
    let mut label = vec![usize::MAX; points.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..points.len() {
        if label[start] != usize::MAX {
            continue;
        }
        label[start] = start;
        stack.push(start);
        let mut members = Vec::new();
        while let Some(i) = stack.pop() {
            members.push(i);
            let (cx, cy) = key(&points[i]);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let c = (cx + dx, cy + dy);
                    let from = order.partition_point(|(k, _)| *k < c);
                    for &(k, j) in &order[from..] {
                        if k != c {
                            break;
                        }
                        if label[j] == usize::MAX
                            && (points[j][0] - points[i][0]).powi(2)
                                + (points[j][1] - points[i][1]).powi(2)
                                <= link * link
                        {
                            label[j] = start;
                            stack.push(j);
                        }
                    }
                }
            }
        }
        if members.len() < cfg.min_points {
            continue;
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let mut sum = [0.0; 2];
        members.sort_unstable();
        for &i in &members {
            for a in 0..2 {
                lo[a] = lo[a].min(points[i][a]);
                hi[a] = hi[a].max(points[i][a]);
                sum[a] += points[i][a];
            }
        }
        if (hi[0] - lo[0]).hypot(hi[1] - lo[1]) > cfg.max_extent_m {
            continue;
        }
        let n = members.len() as f64;
        let c = [sum[0] / n, sum[1] / n];
        let away = [c[0] - sensor[0], c[1] - sensor[1]];
        let d = away[0].hypot(away[1]).max(1e-6);
        let shift = 2.0 / std::f64::consts::PI * cfg.body_radius_m;
        out.push((
            [c[0] + shift * away[0] / d, c[1] + shift * away[1] / d],
            members,
        ));
    }
    out
}

/// The constant-velocity prediction to `t`, white acceleration of σ `accel`.
fn predict(f: &mut Filter, t: f64, accel: f64) {
    let dt = t - f.t;
    if dt <= 0.0 {
        return;
    }
    f.x[0] += dt * f.x[2];
    f.x[1] += dt * f.x[3];
    // P ← F P Fᵀ + Q, F = [I dt·I; 0 I].
    let mut fp = f.p;
    let (r2, r3) = (f.p[2], f.p[3]);
    for (a, row) in fp.iter_mut().take(2).enumerate() {
        let below = if a == 0 { r2 } else { r3 };
        for (v, b) in row.iter_mut().zip(below) {
            *v += dt * b;
        }
    }
    let mut p = fp;
    for row in p.iter_mut() {
        row[0] += dt * row[2];
        row[1] += dt * row[3];
    }
    let q = accel * accel;
    let (d2, d3, d4) = (dt * dt, dt * dt * dt / 2.0, dt.powi(4) / 4.0);
    for a in 0..2 {
        p[a][a] += q * d4;
        p[a][a + 2] += q * d3;
        p[a + 2][a] += q * d3;
        p[a + 2][a + 2] += q * d2;
    }
    f.p = p;
    f.t = t;
}

/// The innovation's covariance S = H P Hᵀ + R (H takes the position).
fn innovation_cov(f: &Filter, r: f64) -> [[f64; 2]; 2] {
    [[f.p[0][0] + r, f.p[0][1]], [f.p[1][0], f.p[1][1] + r]]
}

fn inverse2(s: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    let det = (s[0][0] * s[1][1] - s[0][1] * s[1][0]).max(1e-12);
    [
        [s[1][1] / det, -s[0][1] / det],
        [-s[1][0] / det, s[0][0] / det],
    ]
}

fn mahalanobis(f: &Filter, z: [f64; 2], r: f64) -> f64 {
    let y = [z[0] - f.x[0], z[1] - f.x[1]];
    let si = inverse2(innovation_cov(f, r));
    y[0] * (si[0][0] * y[0] + si[0][1] * y[1]) + y[1] * (si[1][0] * y[0] + si[1][1] * y[1])
}

fn correct(f: &mut Filter, z: [f64; 2], r: f64) {
    let si = inverse2(innovation_cov(f, r));
    let y = [z[0] - f.x[0], z[1] - f.x[1]];
    // K = P Hᵀ S⁻¹ (4 × 2).
    let mut k = [[0.0; 2]; 4];
    for (row, kr) in k.iter_mut().enumerate() {
        for (c, kc) in kr.iter_mut().enumerate() {
            *kc = f.p[row][0] * si[0][c] + f.p[row][1] * si[1][c];
        }
    }
    for (row, kr) in k.iter().enumerate() {
        f.x[row] += kr[0] * y[0] + kr[1] * y[1];
    }
    // P ← (I − K H) P.
    let p = f.p;
    for ((out, old), kr) in f.p.iter_mut().zip(p).zip(k) {
        for (c, v) in out.iter_mut().enumerate() {
            *v = old[c] - kr[0] * p[0][c] - kr[1] * p[1][c];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The near half of a body of radius 0.25 at `c`, as a LiDAR at `sensor` sees it,
    /// a point every 5 cm of arc.
    fn seen_body(c: [f64; 2], sensor: [f64; 2]) -> Vec<[f64; 2]> {
        let toward = (sensor[1] - c[1]).atan2(sensor[0] - c[0]);
        (-7..=7)
            .map(|i| {
                let a = toward + f64::from(i) * 0.2;
                [c[0] + 0.25 * a.cos(), c[1] + 0.25 * a.sin()]
            })
            .collect()
    }

    #[test]
    fn a_person_walking_is_tracked_with_their_velocity_and_called_a_person() {
        let mut t = Tracker::new(PeopleConfig::default());
        let sensor = [0.0, 0.0];
        let mut theirs = Vec::new();
        for k in 0..30 {
            let s = f64::from(k) * 0.1;
            let c = [6.0 - 1.2 * s, 0.5];
            let mut points = seen_body(c, sensor);
            points.push([2.0, -1.5]);
            theirs.push(t.update(s, &points, sensor, |_| true));
        }
        // Their points are a person's once they have walked, the lone return never.
        assert!(theirs[1].iter().all(|p| !p), "{:?}", theirs[1]);
        let last = theirs.last().cloned().unwrap_or_default();
        assert!(last[..last.len() - 1].iter().all(|p| *p), "{last:?}");
        assert_eq!(last.last(), Some(&false));
        let tracks = t.tracks(2.9);
        assert_eq!(tracks.len(), 1, "{tracks:?}");
        let tr = tracks[0];
        assert!(tr.confirmed && tr.person, "{tr:?}");
        let truth = [6.0 - 1.2 * 2.9, 0.5];
        let err = (tr.at[0] - truth[0]).hypot(tr.at[1] - truth[1]);
        assert!(err < 0.06, "{err} {tr:?}");
        assert!(
            (tr.velocity[0] + 1.2).abs() < 0.1 && tr.velocity[1].abs() < 0.1,
            "{tr:?}"
        );
    }

    #[test]
    fn something_standing_is_tracked_but_never_a_person_and_a_lone_cluster_never_confirms() {
        let mut t = Tracker::new(PeopleConfig::default());
        // A box's corner seen from a chair driving past it at 0.6 m/s.
        let corner: Vec<[f64; 2]> = (0..8)
            .map(|i| [4.0 + 0.05 * f64::from(i), 1.0])
            .chain((1..8).map(|i| [4.0, 1.0 + 0.05 * f64::from(i)]))
            .collect();
        for k in 0..40 {
            let s = f64::from(k) * 0.1;
            let mut points = corner.clone();
            if k == 7 {
                points.extend(seen_body([2.0, -1.0], [0.6 * s, 0.0]));
            }
            let theirs = t.update(s, &points, [0.6 * s, 0.0], |_| true);
            assert!(theirs.iter().all(|p| !p), "a standing thing is no person's");
        }
        let tracks = t.tracks(3.9);
        assert_eq!(tracks.len(), 1, "{tracks:?}");
        assert!(tracks[0].confirmed && !tracks[0].person, "{tracks:?}");
    }

    #[test]
    fn two_people_crossing_keep_their_own_tracks() {
        let mut t = Tracker::new(PeopleConfig::default());
        let sensor = [0.0, 0.0];
        let (mut first, mut last) = (Vec::new(), Vec::new());
        for k in 0..40 {
            let s = f64::from(k) * 0.1;
            let a = [3.0 + 1.0 * s, -2.0 + 1.0 * s];
            let b = [3.8 + 1.0 * s, 2.0 - 1.0 * s];
            let mut points = seen_body(a, sensor);
            points.extend(seen_body(b, sensor));
            t.update(s, &points, sensor, |_| true);
            let people: Vec<Track> = t.tracks(s).into_iter().filter(|x| x.person).collect();
            if people.len() == 2 && first.is_empty() {
                first = people.clone();
            }
            last = people;
        }
        assert_eq!(last.len(), 2, "{last:?}");
        // The one that started south is still heading north, under the same id.
        let south = first.iter().find(|x| x.velocity[1] > 0.0).unwrap().id;
        let now = last.iter().find(|x| x.id == south).unwrap();
        assert!(now.velocity[1] > 0.7 && now.at[1] > 1.0, "{now:?}");
    }

    #[test]
    fn the_settings_are_checked() {
        assert!(PeopleConfig::default().check().is_ok());
        let bad = PeopleConfig {
            cluster_m: 0.0,
            ..PeopleConfig::default()
        };
        assert!(bad.check().unwrap_err().contains("cluster_m"));
    }
}
