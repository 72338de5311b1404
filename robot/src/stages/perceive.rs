//! Stage 4, perceive: obstacle points from the LiDAR and the camera, remembered, and what
//! is new in them.
//!
//! Each revolution's obstacle points are placed in `map` by the pose at their firing time
//! (de-skewing: a turning chair would otherwise smear the boards by tens of centimetres),
//! folded into a memory of one point per cell that forgets what is old or far (the VLP-16
//! cannot see a whiteboard's 10 cm feet within 2.8 m, so the chair must remember them from
//! afar; a point ages only while the LiDAR could see it, and what its rays pass is
//! forgotten at once, [`crate::perception::carve`]), and compared with the static map: points it does not explain, clustered so a lone
//! return is not news, are obstacles the map lacks: the plan stage plans around them and
//! checks its path against them.
//!
//! The RGB-D camera's frames feed the same memory by the same rules
//! ([`crate::perception::depth`]): low obstacles the LiDAR cannot see near the chair, and
//! drop-off points where the floor ends. Each remembered cell knows who saw it (LiDAR,
//! camera, or the camera as a missing floor), for the guard's words and the caregiver's map.
//! Without a static map there is nothing to remember against: the memory then keeps only
//! the latest revolution and frame (`unmapped_keep_s`).

use std::collections::{BTreeMap, BTreeSet};

use conav_protocol::grid::{OccupancyGrid, OCCUPIED, UNKNOWN};
use conav_protocol::{PointCloud, Pose2};
use serde::{Deserialize, Serialize};

use crate::cycle::Inputs;
use crate::geometry::{transform_point, Rigid2};
use crate::perception::carve::{CarveConfig, RangeImage};
use crate::perception::depth::{depth_points, DepthConfig};
use crate::perception::obstacles::{obstacle_points, ObstacleConfig, View};
use crate::perception::tracks::{PeopleConfig, Track, Tracker};
use crate::perception::transform::Rigid3;
use crate::stages::localise::{Localiser, Located};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PerceptionConfig {
    pub obstacles: ObstacleConfig,
    /// Obstacle points are remembered this long after last seen (s) …
    pub memory_s: f64,
    /// … and forgotten beyond this distance from the chair (m).
    pub memory_radius_m: f64,
    /// The memory keeps one point per square of this side (m).
    pub memory_cell_m: f64,
    /// Sensed points within this distance of a mapped obstacle are the map, not news (m).
    pub known_tolerance_m: f64,
    /// Unexplained points are news when more than `news_cluster_points` others lie within
    /// `news_cluster_m` of them.
    pub news_cluster_m: f64,
    pub news_cluster_points: usize,
    /// The camera's depth → obstacle and drop-off points.
    pub depth: DepthConfig,
    /// Without a static map, points are kept this long (s): the latest revolution and frame.
    pub unmapped_keep_s: f64,
    /// Remembered LiDAR points that a revolution's rays pass through are forgotten at
    /// once. Absent from older configurations and recordings: off.
    #[serde(default)]
    pub carve: Option<CarveConfig>,
    /// People tracked from the LiDAR ([`crate::perception::tracks`]), with a static map
    /// only: a person is not an obstacle the map lacks, and the MPC keeps its distance
    /// from where each is going. Absent from older configurations and recordings: off.
    #[serde(default)]
    pub people: Option<PeopleConfig>,
}

/// Who saw a remembered cell (bit flags).
pub const SEEN_BY_LIDAR: u8 = 1;
pub const SEEN_BY_CAMERA: u8 = 2;
/// The camera saw the floor missing there.
pub const SEEN_AS_DROP: u8 = 4;
/// Seen on a person tracked: not part of what stands, and forgotten as soon as it is not
/// seen again (`PERSON_KEEP_S`), for a person who walks on leaves nothing behind.
pub const SEEN_ON_PERSON: u8 = 8;
const PERSON_KEEP_S: f64 = 0.3;

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            obstacles: ObstacleConfig::default(),
            memory_s: 10.0,
            memory_radius_m: 7.0,
            memory_cell_m: 0.05,
            known_tolerance_m: 0.15,
            news_cluster_m: 0.12,
            news_cluster_points: 2,
            depth: DepthConfig::default(),
            unmapped_keep_s: 0.15,
            carve: Some(CarveConfig::default()),
            people: Some(PeopleConfig::default()),
        }
    }
}

/// A remembered cell: its latest point.
#[derive(Debug, Clone, Copy)]
struct Cell {
    /// When it was last seen, or last out of the LiDAR's view (s).
    seen: f64,
    /// Where, in `map`.
    at: [f64; 2],
    /// Who saw it (`SEEN_BY_*`, `SEEN_AS_DROP`).
    by: u8,
    /// The lowest and highest it was seen at by the LiDAR (m in `base_link`; NaN if only
    /// the camera saw it).
    z: [f64; 2],
}

pub struct Perception {
    cfg: PerceptionConfig,
    /// The static map, when the node has one: what is not news.
    map: Option<OccupancyGrid>,
    /// Remembered points in `map`, one per cell.
    memory: BTreeMap<(i64, i64), Cell>,
    /// Where the LiDAR sits in `base_link` (x, y, height), from its last cloud.
    lidar_at: Option<[f64; 3]>,
    /// Remembered obstacle and drop-off points, and who saw each.
    remembered: Vec<[f64; 2]>,
    seen_by: Vec<u8>,
    news: Vec<[f64; 2]>,
    /// The remembered obstacle and drop-off points seen from the chair now (`base_link`).
    points_in_base: Vec<[f64; 2]>,
    drops_in_base: Vec<[f64; 2]>,
    /// The camera's last frame found the floor in its image.
    floor_seen: bool,
    /// People, tracked while there is a static map.
    tracker: Option<Tracker>,
    /// The remembered points that are not a person: what stands.
    standing: Vec<[f64; 2]>,
}

impl Perception {
    pub fn new(cfg: PerceptionConfig, map: Option<OccupancyGrid>) -> Self {
        Self {
            cfg,
            map,
            memory: BTreeMap::new(),
            lidar_at: None,
            remembered: Vec::new(),
            seen_by: Vec::new(),
            news: Vec::new(),
            points_in_base: Vec::new(),
            drops_in_base: Vec::new(),
            floor_seen: false,
            tracker: cfg.people.map(Tracker::new),
            standing: Vec::new(),
        }
    }

    /// Forgets the remembered obstacles: they were placed in `map` by a pose that was wrong
    /// (the localisation has just found the chair again). What the guard watches, in
    /// `base_link`, stays until the next revolution replaces it.
    fn forget(&mut self) {
        self.memory.clear();
        self.remembered.clear();
        self.seen_by.clear();
        self.news.clear();
        self.standing.clear();
        if let Some(t) = &mut self.tracker {
            t.clear();
        }
    }

    /// Takes a new static map (one the chair built further).
    pub fn set_map(&mut self, grid: OccupancyGrid) {
        self.map = Some(grid);
    }

    /// Stage 4: folds in this cycle's revolution and camera frame (each if one arrived),
    /// each point placed where the chair was when it was seen (`localiser`'s history).
    /// Every cycle, the remembered points are placed around the chair's pose now
    /// (`located`), for the guard; a relocation forgets them first.
    pub fn update(&mut self, inputs: &Inputs, localiser: &Localiser, located: &Located) {
        if located.relocated {
            self.forget();
        }
        let (now, map_from_base) = (inputs.now, located.pose);
        let (cloud, depth) = (inputs.cloud.as_ref(), inputs.depth.as_ref());
        if cloud.is_some() || depth.is_some() {
            let mut fresh: Vec<([f64; 2], u8, f64)> = Vec::new();
            if let Some(cloud) = cloud {
                self.lidar_at = Some(Rigid3::from_mount(&cloud.base_from_lidar).apply([0.0; 3]));
                fresh.extend(obstacle_points(cloud, &self.cfg.obstacles).iter().map(|p| {
                    let at = localiser.map_from_base_at(p[3]).unwrap_or(map_from_base);
                    (transform_point(at, [p[0], p[1]]), SEEN_BY_LIDAR, p[2])
                }));
            }
            if let Some(image) = depth {
                let seen = depth_points(image, &self.cfg.depth, self.cfg.obstacles.self_body);
                self.floor_seen = seen.floor.found;
                let at = localiser
                    .map_from_base_at(image.stamp)
                    .unwrap_or(map_from_base);
                let place = |p: &[f64; 2], by: u8| (transform_point(at, *p), by, f64::NAN);
                fresh.extend(seen.obstacles.iter().map(|p| place(p, SEEN_BY_CAMERA)));
                fresh.extend(seen.drops.iter().map(|p| place(p, SEEN_AS_DROP)));
            }
            let depth_stamp = depth.map(|d| d.stamp);
            self.remember(fresh, cloud, depth_stamp, localiser, map_from_base, now);
        }
        self.points_in_base.clear();
        self.drops_in_base.clear();
        let chair = Rigid2::of(map_from_base);
        for (p, by) in self.remembered.iter().zip(&self.seen_by) {
            let q = chair.apply_inverse(*p);
            if by & SEEN_AS_DROP != 0 {
                self.drops_in_base.push(q);
            } else {
                self.points_in_base.push(q);
            }
        }
    }

    fn remember(
        &mut self,
        fresh: Vec<([f64; 2], u8, f64)>,
        cloud: Option<&PointCloud>,
        depth_stamp: Option<f64>,
        localiser: &Localiser,
        map_from_base: Pose2,
        now: f64,
    ) {
        let cell = self.cfg.memory_cell_m;
        // What the tracker measures: this revolution's and frame's obstacle points that the
        // static map does not explain (the camera's too: the rider hides the front on the
        // LiDAR's far side, where the camera still looks).
        let unexplained: Vec<[f64; 2]> = if self.tracker.is_some() && self.map.is_some() {
            (fresh.iter())
                .filter(|(p, by, _)| *by != SEEN_AS_DROP && !self.known(p))
                .map(|(p, _, _)| *p)
                .collect()
        } else {
            Vec::new()
        };
        let stamp = match (cloud, depth_stamp) {
            (Some(c), _) => c.stamp + 0.5 * f64::from(c.scan_duration_s),
            (None, Some(t)) => t,
            (None, None) => now,
        };
        for (p, by, z) in fresh {
            let key = memory_key(&p, cell);
            // Who saw a cell accumulates: one the camera saw as missing floor stays a
            // drop-off until it is forgotten. The height is the LiDAR's.
            let entry = self.memory.entry(key).or_insert(Cell {
                seen: now,
                at: p,
                by: 0,
                z: [f64::NAN; 2],
            });
            let z = if by & SEEN_BY_LIDAR == 0 {
                entry.z
            } else if entry.z[0].is_nan() {
                [z, z]
            } else {
                [entry.z[0].min(z), entry.z[1].max(z)]
            };
            *entry = Cell {
                seen: now,
                at: p,
                by: entry.by | by,
                z,
            };
        }
        if let (Some(cloud), Some(cfg)) = (cloud, self.cfg.carve) {
            self.carve(cloud, &cfg, localiser, map_from_base);
        }
        let looked = Looked {
            lidar: cloud.is_some(),
            camera: depth_stamp.is_some(),
        };
        self.track(stamp, &unexplained, map_from_base, now, looked);
        let mapped = self.map.is_some();
        let keep_s = if mapped {
            self.cfg.memory_s
        } else {
            self.cfg.unmapped_keep_s
        };
        let radius = self.cfg.memory_radius_m;
        let here = [map_from_base.x, map_from_base.y];
        let view = View::of(&self.cfg.obstacles);
        let lidar_at = self.lidar_at;
        let chair = Rigid2::of(map_from_base);
        let people = self.people(now);
        let (body, _) = self.person_reach();
        self.memory.retain(|_, c| {
            // A person's point is kept while their track says they are still there, or
            // while it lies where the LiDAR cannot see (beside the sensor, behind the
            // rider); else it goes soon after it was last seen, so someone who walks on
            // where the LiDAR looks leaves nothing behind.
            if c.by & SEEN_ON_PERSON != 0 {
                let q = chair.apply_inverse(c.at);
                // Nearer than the LiDAR sees, or behind the rider from it: a person there
                // cannot be seen leaving, so is kept as a jamb would be.
                let blind = c.by & SEEN_BY_LIDAR != 0
                    && lidar_at.is_some_and(|sensor| {
                        view.as_ref().is_some_and(|v| {
                            v.too_near(sensor, q) || v.shadowed(sensor, [q[0], q[1], c.z[0]])
                        })
                    });
                if blind || within(&people, &c.at, body) {
                    c.seen = now;
                }
                return now - c.seen <= PERSON_KEEP_S;
            }
            // What the LiDAR saw and cannot see now (a jamb beside the chair, nearer than
            // its least range; a whiteboard's feet below its lowest beam) is still there:
            // not seeing it is no news.
            if let Some(sensor) = lidar_at.filter(|_| c.by & SEEN_BY_LIDAR != 0) {
                let q = chair.apply_inverse(c.at);
                if view
                    .as_ref()
                    .is_some_and(|v| !v.sees(sensor, [q[0], q[1], c.z[1]]))
                {
                    c.seen = now;
                }
            }
            let p = c.at;
            now - c.seen <= keep_s
                && (p[0] - here[0]).powi(2) + (p[1] - here[1]).powi(2) <= radius * radius
        });
        self.remembered = self.memory.values().map(|c| c.at).collect();
        self.seen_by = self.memory.values().map(|c| c.by).collect();
        let people = self.people(now);
        let (body, clear) = self.person_reach();
        let in_person = |p: &[f64; 2]| within(&people, p, body + clear);
        let theirs = |p: &[f64; 2], by: u8| by & SEEN_ON_PERSON != 0 || in_person(p);
        self.standing = if self.seen_by.iter().all(|b| b & SEEN_ON_PERSON == 0) && people.is_empty()
        {
            self.remembered.clone()
        } else {
            (self.remembered.iter().zip(&self.seen_by))
                .filter(|(p, by)| !theirs(p, **by))
                .map(|(p, _)| *p)
                .collect()
        };
        if !mapped {
            self.news.clear();
            return;
        }
        let unexplained: Vec<[f64; 2]> = self
            .remembered
            .iter()
            .zip(&self.seen_by)
            .filter(|(p, by)| **by & SEEN_AS_DROP != 0 || !self.known(p))
            .filter(|(p, by)| !theirs(p, **by))
            .map(|(p, _)| *p)
            .collect();
        // A lone return is noise; something new shows up as a few points together.
        let r2 = self.cfg.news_cluster_m.powi(2);
        self.news = unexplained
            .iter()
            .copied()
            .filter(|p| {
                unexplained
                    .iter()
                    .filter(|q| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) <= r2)
                    .count()
                    > self.cfg.news_cluster_points
            })
            .collect();
    }

    /// Forgets the remembered LiDAR points that `cloud`'s rays passed through: each is
    /// placed in the sensor's frame as the sensor was when it looked its way, and the range
    /// image says whether most rays at its bearing and heights ended beyond it. What this
    /// revolution saw is in the memory already, so its own outliers go too.
    fn carve(
        &mut self,
        cloud: &PointCloud,
        cfg: &CarveConfig,
        localiser: &Localiser,
        fallback: Pose2,
    ) {
        let image = RangeImage::of(cloud);
        let mount = Rigid3::from_mount(&cloud.base_from_lidar);
        let min_range = self.cfg.obstacles.min_range_m;
        let pose_at = |t: f64| localiser.map_from_base_at(t).unwrap_or(fallback);
        let in_lidar = |pose: &Rigid2, at: [f64; 2], z: f64| {
            let b = pose.apply_inverse(at);
            mount.apply_inverse([b[0], b[1], z])
        };
        let middle = Rigid2::of(pose_at(
            cloud.stamp + 0.5 * f64::from(cloud.scan_duration_s),
        ));
        self.memory.retain(|_, c| {
            // The LiDAR's points, the camera's among them where it saw the cell too: its
            // points 3 cm σ in range are joined by the camera's, whose σ is 3–6 cm at 3–4 m,
            // and a cell they both put a jamb's noise in front of it must go as the LiDAR's
            // alone does (kept, it stands 9 cm into a 0.9 m door). What the camera alone saw,
            // a drop-off or a person are not the LiDAR's to carve.
            if c.by & SEEN_BY_LIDAR == 0 || c.by & (SEEN_AS_DROP | SEEN_ON_PERSON) != 0 {
                return true;
            }
            let rough = in_lidar(&middle, c.at, c.z[0]);
            let pose = image
                .time_at(rough[1].atan2(rough[0]))
                .map_or(middle, |t| Rigid2::of(pose_at(cloud.stamp + t)));
            let [lo, hi] =
                [c.z[0] - cfg.band_m, c.z[1] + cfg.band_m].map(|z| in_lidar(&pose, c.at, z));
            let d = lo[0].hypot(lo[1]);
            if d < min_range {
                return true;
            }
            let elevations = [lo[2].atan2(d), hi[2].atan2(d)];
            !image.passed([lo[0], lo[1]], elevations, cfg)
        });
    }

    /// The tracker's update on this revolution's LiDAR points that the static map does not
    /// explain (`unexplained`, in `map`); then what a person left behind is forgotten:
    /// remembered LiDAR points inside a person's body now that were not seen now (their
    /// own near side a revolution ago, where they have walked since).
    fn track(&mut self, t: f64, unexplained: &[[f64; 2]], chair: Pose2, now: f64, looked: Looked) {
        if self.map.is_none() {
            return;
        }
        let Some(tracker) = &mut self.tracker else {
            return;
        };
        let sensor = self
            .lidar_at
            .map_or([chair.x, chair.y], |l| transform_point(chair, [l[0], l[1]]));
        let map = self.map.as_ref();
        // Free floor at the centre, and no wall nearer it than a body's radius (less 5 cm
        // for the map's own offset): a slice of wall is not someone walking along it.
        let reach = tracker.config().body_radius_m - 0.05;
        let on_floor = |p: [f64; 2]| {
            map.is_some_and(|g| {
                let Some((cx, cy)) = g.cell_of(p[0], p[1]) else {
                    return false;
                };
                let n = (reach / f64::from(g.resolution_m)).floor().max(0.0) as i64;
                let (w, h) = (i64::from(g.width), i64::from(g.height));
                let value = |x: i64, y: i64| {
                    if x < 0 || y < 0 || x >= w || y >= h {
                        None
                    } else {
                        g.cells.get((y * w + x) as usize).copied()
                    }
                };
                let (cx, cy) = (i64::from(cx), i64::from(cy));
                value(cx, cy).is_some_and(|v| v < 50)
                    && (-n..=n).all(|dy| {
                        (-n..=n).all(|dx| {
                            dx * dx + dy * dy > n * n
                                || value(cx + dx, cy + dy).is_none_or(|v| v < 50 || v == UNKNOWN)
                        })
                    })
            })
        };
        let theirs = tracker.update(t, unexplained, sensor, on_floor);
        // The cells of a person's points this cycle: theirs, wherever the track's estimate
        // of their centre lies (a person passing near the chair is seen in part, and their
        // estimate lags).
        let cell = self.cfg.memory_cell_m;
        let on_person: BTreeSet<(i64, i64)> = (unexplained.iter().zip(&theirs))
            .filter(|(_, t)| **t)
            .map(|(p, _)| memory_key(p, cell))
            .collect();
        let people = self.people(now);
        let (body, _) = self.person_reach();
        let view = View::of(&self.cfg.obstacles);
        let (lidar_at, base) = (self.lidar_at, Rigid2::of(chair));
        // Where a sensor that delivered this cycle could have seen a point now: the LiDAR
        // where it sees (its revolution came), the camera (its frame came) anywhere. A
        // frame between revolutions is no news of what only the LiDAR saw.
        let seeable = |c: &Cell| {
            if c.by & SEEN_BY_LIDAR == 0 {
                return looked.camera;
            }
            if !looked.lidar {
                return false;
            }
            let q = base.apply_inverse(c.at);
            match (lidar_at, view.as_ref()) {
                (Some(sensor), Some(v)) => v.sees(sensor, [q[0], q[1], c.z[1]]),
                _ => true,
            }
        };
        // Seen now on a person: theirs; seen now elsewhere: not (what stands beside a
        // person is theirs only while they are there). Walked through by a person since it
        // was last seen, and not seen now where it could have been: what they left (their
        // near side before they were known to walk), forgotten.
        self.memory.retain(|k, c| {
            if c.by & SEEN_AS_DROP != 0 {
                return true;
            }
            if c.seen >= now {
                if on_person.contains(k) || within(&people, &c.at, body) {
                    c.by |= SEEN_ON_PERSON;
                } else {
                    c.by &= !SEEN_ON_PERSON;
                }
                true
            } else {
                !seeable(c) || !swept(&people, &c.at, body, now - c.seen)
            }
        });
    }

    /// How near a person's centre a point is theirs (m), and the extra kept clear of
    /// standing obstacles round them (m).
    fn person_reach(&self) -> (f64, f64) {
        self.tracker
            .as_ref()
            .map_or((0.0, 0.0), |t| (t.config().body_radius_m + 0.1, 0.05))
    }

    /// The people tracked (confirmed, and seen to walk), predicted to `now`, in `map`.
    pub fn people(&self, now: f64) -> Vec<Track> {
        self.tracker.as_ref().map_or_else(Vec::new, |t| {
            t.tracks(now)
                .into_iter()
                .filter(|x| x.confirmed && x.person)
                .collect()
        })
    }

    /// The people as the MPC keeps clear of them: a disk of their body and personal space
    /// each, moving as they are.
    pub fn people_barriers(&self, now: f64) -> Vec<crate::control::mpc::Obstacle> {
        let Some(cfg) = self.people_config() else {
            return Vec::new();
        };
        let radius = cfg.body_radius_m + cfg.personal_space_m;
        (self.people(now).iter())
            .map(|t| crate::control::mpc::Obstacle::moving(t.at, radius, t.velocity))
            .collect()
    }

    /// Every track, people or not, predicted to `now` (for `state/tracks`).
    pub fn tracks(&self, now: f64) -> Vec<Track> {
        self.tracker
            .as_ref()
            .map_or_else(Vec::new, |t| t.tracks(now))
    }

    /// The settings the tracker runs with, when it runs.
    pub fn people_config(&self) -> Option<&PeopleConfig> {
        self.tracker.as_ref().map(Tracker::config)
    }

    /// True when the static map has an obstacle within the tolerance of `p`.
    fn known(&self, p: &[f64; 2]) -> bool {
        let Some(grid) = &self.map else { return false };
        let steps = (self.cfg.known_tolerance_m / f64::from(grid.resolution_m)).ceil() as i64;
        grid.cell_of(p[0], p[1]).is_some_and(|(cx, cy)| {
            (-steps..=steps).any(|dy| {
                (-steps..=steps).any(|dx| {
                    let (x, y) = (i64::from(cx) + dx, i64::from(cy) + dy);
                    x >= 0 && y >= 0 && grid.get(x as u32, y as u32) == Some(OCCUPIED)
                })
            })
        })
    }

    /// The remembered obstacle points in `map`.
    pub fn remembered(&self) -> &[[f64; 2]] {
        &self.remembered
    }

    /// Of those, the ones that are not a person tracked: what stands, for the MPC's
    /// barriers (people get their own, moving ones).
    pub fn standing(&self) -> &[[f64; 2]] {
        &self.standing
    }

    /// Of those, the ones the static map does not explain.
    pub fn news(&self) -> &[[f64; 2]] {
        &self.news
    }

    /// Who saw each of [`Perception::remembered`] (`SEEN_BY_*`, `SEEN_AS_DROP` flags).
    pub fn seen_by(&self) -> &[u8] {
        &self.seen_by
    }

    /// The remembered obstacle points seen from the chair now (`base_link`).
    pub fn points_in_base(&self) -> &[[f64; 2]] {
        &self.points_in_base
    }

    /// The remembered drop-off points seen from the chair now (`base_link`).
    pub fn drops_in_base(&self) -> &[[f64; 2]] {
        &self.drops_in_base
    }

    /// The camera's last frame found the floor.
    pub fn floor_seen(&self) -> bool {
        self.floor_seen
    }
}

/// The obstacle memory's cell of `p`, cells `cell` m square.
fn memory_key(p: &[f64; 2], cell: f64) -> (i64, i64) {
    (
        crate::geometry::cell(p[0], cell),
        crate::geometry::cell(p[1], cell),
    )
}

/// Which sensors delivered this cycle: what they did not see now, they looked for.
#[derive(Debug, Clone, Copy)]
struct Looked {
    lidar: bool,
    camera: bool,
}

/// How far back a person's walk is followed for what they left behind (s).
const SWEPT_BACK_S: f64 = 0.5;

/// True when one of `people` came within `reach` of `p` in the last `since` seconds (at
/// most `SWEPT_BACK_S`), walking at their velocity now: the stretch they covered, not only
/// where they are. Between two looks of one sensor a person at walking pace moves about a
/// third of a body, so what they stood on at the first look lies behind them at the second.
fn swept(people: &[Track], p: &[f64; 2], reach: f64, since: f64) -> bool {
    let back = since.clamp(0.0, SWEPT_BACK_S);
    people.iter().any(|t| {
        let a = [
            t.at[0] - t.velocity[0] * back,
            t.at[1] - t.velocity[1] * back,
        ];
        crate::geometry::nearest_on_segment(*p, a, t.at).1 <= reach
    })
}

/// True when `p` is within `reach` of one of `people`.
fn within(people: &[Track], p: &[f64; 2], reach: f64) -> bool {
    people
        .iter()
        .any(|t| (t.at[0] - p[0]).powi(2) + (t.at[1] - p[1]).powi(2) <= reach * reach)
}

#[cfg(test)]
mod tests {
    use conav_protocol::{CloudPoint, DepthImage, Intrinsics, Mount};

    use super::*;
    use crate::chair::ChairGeometry;
    use crate::geometry::point_relative;
    use crate::stages::localise::LocaliseConfig;

    /// A revolution at `now` from a LiDAR on the right armrest (0.25, −0.36, 0.85 m, level)
    /// of a chair at `pose`, with returns at `points` (x, y, height in `map`).
    fn revolution(now: f64, pose: Pose2, points: &[[f64; 3]]) -> Inputs {
        let points = points
            .iter()
            .map(|p| {
                let q = point_relative(pose, [p[0], p[1]]);
                CloudPoint {
                    x: (q[0] - 0.25) as f32,
                    y: (q[1] + 0.36) as f32,
                    z: (p[2] - 0.85) as f32,
                    ..CloudPoint::default()
                }
            })
            .collect();
        Inputs {
            now,
            cloud: Some(PointCloud {
                stamp: now,
                scan_duration_s: 0.1,
                base_from_lidar: Mount {
                    x: 0.25,
                    y: -0.36,
                    z: 0.85,
                    ..Mount::default()
                },
                points,
            }),
            ..Inputs::default()
        }
    }

    /// Perception on a 10 m square of free floor, and a localiser at the origin.
    fn mapped(cfg: PerceptionConfig) -> (Perception, Localiser) {
        let map = OccupancyGrid::new(0.05, 200, 200, [-5.0, -5.0, 0.0]);
        let localiser = Localiser::new(
            ChairGeometry::default(),
            Pose2::default(),
            LocaliseConfig::default(),
        );
        (Perception::new(cfg, Some(map)), localiser)
    }

    /// The chair localised at `pose`.
    fn at(pose: Pose2) -> Located {
        Located::at(pose)
    }

    /// Sees `seen` once from the origin, then stands at `then` for 15 s of revolutions that
    /// return nothing; what is remembered at the end (in `map`).
    fn after_15_s(obstacles: ObstacleConfig, seen: &[[f64; 3]], then: Pose2) -> Vec<[f64; 2]> {
        let cfg = PerceptionConfig {
            obstacles,
            ..PerceptionConfig::default()
        };
        let (mut perception, localiser) = mapped(cfg);
        perception.update(
            &revolution(0.0, Pose2::default(), seen),
            &localiser,
            &at(Pose2::default()),
        );
        assert_eq!(perception.remembered().len(), seen.len());
        for k in 1..=150 {
            let now = f64::from(k) * 0.1;
            perception.update(&revolution(now, then, &[]), &localiser, &at(then));
        }
        perception.remembered().to_vec()
    }

    /// The near half of a person of radius 0.25 m at `c` (in `map`), as the armrest LiDAR
    /// of a chair at `pose` returns it: every 5 cm of arc at the sensor's height and 15 cm
    /// above, where it can see (not nearer than its least range, nor behind the rider).
    fn person_seen(c: [f64; 2], pose: Pose2) -> Vec<[f64; 3]> {
        let sensor = transform_point(pose, [0.25, -0.36]);
        let toward = (sensor[1] - c[1]).atan2(sensor[0] - c[0]);
        let view = View::of(&ObstacleConfig::default()).expect("a field of view");
        (-7..=7)
            .map(|i| toward + f64::from(i) * 0.2)
            .map(|a| [c[0] + 0.25 * a.cos(), c[1] + 0.25 * a.sin()])
            .flat_map(|p| [[p[0], p[1], 0.85], [p[0], p[1], 1.0]])
            .filter(|p| {
                let q = point_relative(pose, [p[0], p[1]]);
                view.sees([0.25, -0.36, 0.85], [q[0], q[1], p[2]])
            })
            .collect()
    }

    /// Walks a person from 3 m ahead at 1 m/s to `stop` (in `map`; the chair at the
    /// origin), along y = `stop`'s, where they stand; a second after they arrive the chair
    /// turns in place to `heading` over a second, and stands so until 8 s. How many of the
    /// points the memory keeps (what the collision monitor watches) are theirs at the end.
    fn kept_after_standing_at(stop: [f64; 2], heading: f64) -> usize {
        let (mut perception, localiser) = mapped(PerceptionConfig::default());
        let arrive = 3.0 - stop[0];
        let mut tracked = false;
        for k in 0..80 {
            let now = f64::from(k) * 0.1;
            let turned = ((now - arrive - 1.0).clamp(0.0, 1.0)) * heading;
            let chair = Pose2::new(0.0, 0.0, turned);
            let x = (3.0 - now).max(stop[0]);
            let seen = person_seen([x, stop[1]], chair);
            perception.update(&revolution(now, chair, &seen), &localiser, &at(chair));
            if (now - (arrive - 0.2)).abs() < 0.05 {
                tracked = perception.people(now).len() == 1;
            }
        }
        assert!(tracked, "tracked as a person as they came");
        assert_eq!(
            perception.remembered().len(),
            perception.points_in_base().len() + perception.drops_in_base().len()
        );
        (perception.remembered().iter())
            .filter(|p| (p[0] - stop[0]).hypot(p[1] - stop[1]) < 0.35)
            .count()
    }

    /// A camera frame between two revolutions is no news of what the LiDAR saw: a person
    /// walking, seen on the last revolution, is still among what the collision monitor
    /// watches after a cycle that brought only a frame (one that sees nothing); and the
    /// next revolution still takes away what they left behind.
    #[test]
    fn a_camera_frame_between_revolutions_does_not_take_a_person_away() {
        let (mut perception, localiser) = mapped(PerceptionConfig::default());
        let here = at(Pose2::default());
        let near = |p: &Perception, c: [f64; 2], r: f64| {
            (p.points_in_base().iter())
                .filter(|q| (q[0] - c[0]).hypot(q[1] - c[1]) < r)
                .count()
        };
        let walk = |now: f64| [4.0 - now, 0.5];
        for k in 0..20 {
            let now = f64::from(k) * 0.1;
            let seen = person_seen(walk(now), Pose2::default());
            perception.update(&revolution(now, Pose2::default(), &seen), &localiser, &here);
        }
        assert_eq!(perception.people(1.9).len(), 1, "tracked as a person");
        let before = near(&perception, walk(1.9), 0.35);
        assert!(before > 0);
        let frame = Inputs {
            now: 1.93,
            depth: Some(DepthImage {
                stamp: 1.93,
                width: 8,
                height: 8,
                intrinsics: Intrinsics {
                    fx: 4.0,
                    fy: 4.0,
                    cx: 4.0,
                    cy: 4.0,
                },
                depth_mm: vec![0; 64],
                ..DepthImage::default()
            }),
            ..Inputs::default()
        };
        perception.update(&frame, &localiser, &here);
        assert_eq!(
            near(&perception, walk(1.9), 0.35),
            before,
            "lost at a camera frame"
        );
        // The next revolution: their near side of 0.1 s ago, now inside them, is gone; and
        // nothing of the walk is left behind them.
        let seen = person_seen(walk(2.0), Pose2::default());
        perception.update(&revolution(2.0, Pose2::default(), &seen), &localiser, &here);
        assert_eq!(
            near(&perception, walk(2.0), 0.2),
            0,
            "their old near side is kept"
        );
        assert_eq!(
            near(&perception, walk(2.0), 0.4),
            perception.remembered().len(),
            "a trail is left"
        );
    }

    /// The safety property of people's points: someone who stands where the LiDAR cannot
    /// see them (at the armrest, nearer than it sees; behind the rider from it, once the
    /// chair has turned) stays among what the collision monitor watches long after the
    /// tracker has let them go (nothing measured for 1 s).
    #[test]
    fn a_person_who_walks_up_to_the_armrest_stays_with_the_collision_monitor() {
        assert!(
            kept_after_standing_at([0.25, -0.66], 0.0) > 0,
            "lost at the armrest"
        );
    }

    #[test]
    fn a_person_the_chair_turns_away_from_into_the_riders_shadow_stays_with_it() {
        // Standing at the front left corner, in view; the chair turns 61° right, and they
        // are beside the rider, wholly behind them from the right-armrest LiDAR.
        assert!(
            kept_after_standing_at([0.6, 0.57], -1.06) > 0,
            "lost beside the rider"
        );
    }

    #[test]
    fn what_the_lidar_cannot_see_now_is_remembered_and_what_it_sees_gone_is_forgotten() {
        // A jamb 1.2 m ahead at the sensor's height, a whiteboard's foot 2 m ahead 5 cm
        // up, a wall 4 m ahead.
        let (jamb, foot, wall) = ([1.2, -0.36, 0.85], [2.0, 0.5, 0.05], [4.0, 0.0, 0.85]);
        // The chair then stands with the jamb 10 cm from its sensor (nearer than the
        // LiDAR's least range) and the foot 1.3 m off, below its lowest beam: the two are
        // out of its view, the wall in it.
        let then = Pose2::new(0.9, 0.0, 0.0);
        let kept = after_15_s(ObstacleConfig::default(), &[jamb, foot, wall], then);
        let has = |p: [f64; 3]| {
            kept.iter()
                .any(|q| (q[0] - p[0]).abs() < 1e-6 && (q[1] - p[1]).abs() < 1e-6)
        };
        assert!(has(jamb) && has(foot), "{kept:?}");
        assert!(
            !has(wall),
            "the wall, in view and not seen for 15 s, is forgotten: {kept:?}"
        );
        // Older configurations: everything ages alike.
        let older = ObstacleConfig {
            vertical_fov_deg: None,
            ..ObstacleConfig::default()
        };
        assert!(after_15_s(older, &[jamb, foot, wall], then).is_empty());
    }

    /// A jamb's range noise that both the LiDAR and the camera put in front of it is
    /// carved as the LiDAR's alone is: the chair before a wall 2 m ahead, and remembered
    /// 10 cm in front of it a cell both sensors saw, one the camera alone saw, and one both
    /// saw on the wall itself. A revolution whose rays end on the wall takes the first away
    /// and keeps the other two.
    #[test]
    fn noise_in_front_of_a_wall_that_both_sensors_saw_is_carved() {
        let (mut perception, localiser) = mapped(PerceptionConfig::default());
        let here = at(Pose2::default());
        // The wall at x = 2, every 0.05° of bearing from the armrest's sensor, at its height.
        let wall: Vec<[f64; 3]> = (-200..=200)
            .map(|k| f64::from(k) * 0.05f64.to_radians())
            .map(|a| [2.0, -0.36 + 1.75 * a.tan(), 0.85])
            .collect();
        perception.update(&revolution(0.0, Pose2::default(), &wall), &localiser, &here);
        let cell = perception.cfg.memory_cell_m;
        let both = SEEN_BY_LIDAR | SEEN_BY_CAMERA;
        // Seen by the LiDAR at the wall's heights.
        let heights = perception.memory.values().next().expect("the wall").z;
        let mut remember = |at: [f64; 2], by: u8| {
            let z = if by & SEEN_BY_LIDAR != 0 {
                heights
            } else {
                [f64::NAN; 2]
            };
            (perception.memory).insert(
                memory_key(&at, cell),
                Cell {
                    seen: 0.05,
                    at,
                    by,
                    z,
                },
            );
        };
        let (noise, camera, on_wall) = ([1.9, -0.36], [1.9, -0.06], [2.0, 0.14]);
        remember(noise, both);
        remember(camera, SEEN_BY_CAMERA);
        remember(on_wall, both);
        perception.update(&revolution(0.1, Pose2::default(), &wall), &localiser, &here);
        let kept = |p: [f64; 2]| perception.remembered().contains(&p);
        assert!(
            !kept(noise),
            "the noise both saw stays 10 cm in front of the wall"
        );
        assert!(
            kept(camera),
            "what the camera alone saw is not the LiDAR's to carve"
        );
        assert!(kept(on_wall), "the wall itself is carved");
    }
}
