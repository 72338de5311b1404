//! Stage 3, perceive: obstacle points from the LiDAR, remembered, and what is new in them.
//!
//! Each revolution's obstacle points are placed in `map` by the pose at their firing time
//! (de-skewing: a turning chair would otherwise smear the boards by tens of centimetres),
//! folded into a memory of one point per cell that forgets what is old or far (the VLP-16
//! cannot see a whiteboard's 10 cm feet within 2.8 m, so the chair must remember them from
//! afar), and compared with the static map: points it does not explain, clustered so a lone
//! return is not news, are obstacles the map lacks. With a goal under way the static map
//! around the chair plus that news becomes the rolling local grid the plan stage checks.

use std::collections::BTreeMap;

use conav_protocol::grid::{OccupancyGrid, OCCUPIED};
use conav_protocol::{PointCloud, Pose2};
use serde::{Deserialize, Serialize};

use crate::config::ChairGeometry;
use crate::geometry::{point_relative, transform_point};
use crate::perception::obstacles::{obstacle_points, ObstacleConfig};
use crate::planning::Costmap;
use crate::stages::localise::Localiser;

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
    /// Side of the rolling local grid (m).
    pub local_window_m: f64,
}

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
            local_window_m: 10.0,
        }
    }
}

pub struct Perception {
    cfg: PerceptionConfig,
    geometry: ChairGeometry,
    /// The planner's margin around the footprint, for the local grid's costmap (m).
    plan_margin_m: f64,
    /// The static map, when the node has one: what is not news.
    map: Option<OccupancyGrid>,
    /// Remembered obstacle points in `map`, one per cell: (last seen, point_in_map).
    memory: BTreeMap<(i64, i64), (f64, [f64; 2])>,
    remembered: Vec<[f64; 2]>,
    news: Vec<[f64; 2]>,
    /// The remembered points seen from the chair now (`base_link`), for the guard.
    points_in_base: Vec<[f64; 2]>,
    local: Option<Costmap>,
}

impl Perception {
    pub fn new(
        cfg: PerceptionConfig,
        geometry: ChairGeometry,
        plan_margin_m: f64,
        map: Option<OccupancyGrid>,
    ) -> Self {
        Self {
            cfg,
            geometry,
            plan_margin_m,
            map,
            memory: BTreeMap::new(),
            remembered: Vec::new(),
            news: Vec::new(),
            points_in_base: Vec::new(),
            local: None,
        }
    }

    /// Forgets the remembered obstacles: they were placed in `map` by a pose that was wrong
    /// (the localisation has just found the chair again). What the guard watches, in
    /// `base_link`, stays until the next revolution replaces it.
    pub fn forget(&mut self) {
        self.memory.clear();
        self.remembered.clear();
        self.news.clear();
        self.local = None;
    }

    /// Takes a new static map (one the chair built further).
    pub fn set_map(&mut self, grid: OccupancyGrid) {
        self.map = Some(grid);
    }

    /// Folds in a revolution (if one completed) seen from `map_from_base`; builds the local
    /// grid when `local_grid_wanted` (a goal is under way).
    pub fn update(
        &mut self,
        cloud: Option<&PointCloud>,
        localiser: &Localiser,
        map_from_base: Pose2,
        now: f64,
        local_grid_wanted: bool,
    ) {
        let Some(cloud) = cloud else { return };
        let points_in_map: Vec<[f64; 2]> = obstacle_points(cloud, &self.cfg.obstacles)
            .iter()
            .map(|p| {
                let at = localiser.map_from_base_at(p[2]).unwrap_or(map_from_base);
                transform_point(at, [p[0], p[1]])
            })
            .collect();
        // Without a map there is nothing to remember against: the scan itself is watched.
        let watched = if self.map.is_some() {
            self.remember(points_in_map, map_from_base, now);
            &self.remembered
        } else {
            self.remembered = points_in_map;
            &self.remembered
        };
        self.points_in_base = watched
            .iter()
            .map(|p| point_relative(map_from_base, *p))
            .collect();
        self.local = local_grid_wanted
            .then(|| self.local_grid(map_from_base))
            .flatten();
    }

    fn remember(&mut self, points_in_map: Vec<[f64; 2]>, map_from_base: Pose2, now: f64) {
        let cell = self.cfg.memory_cell_m;
        for p in points_in_map {
            let key = ((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64);
            self.memory.insert(key, (now, p));
        }
        let (keep_s, radius) = (self.cfg.memory_s, self.cfg.memory_radius_m);
        let here = [map_from_base.x, map_from_base.y];
        self.memory.retain(|_, (seen, p)| {
            now - *seen <= keep_s && (p[0] - here[0]).hypot(p[1] - here[1]) <= radius
        });
        self.remembered = self.memory.values().map(|(_, p)| *p).collect();
        let unexplained: Vec<[f64; 2]> = self
            .remembered
            .iter()
            .copied()
            .filter(|p| !self.known(p))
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

    /// The static map around the chair, plus the news, as a costmap.
    fn local_grid(&self, map_from_base: Pose2) -> Option<Costmap> {
        let g = self.map.as_ref()?;
        let res = g.resolution_m;
        let cells = (self.cfg.local_window_m / f64::from(res)).round() as u32;
        let half = 0.5 * self.cfg.local_window_m;
        // Aligned with the map's cells, so the static part is the map itself, not a resampling.
        let snap = |v: f64, o: f32| {
            f64::from(o) + ((v - half - f64::from(o)) / f64::from(res)).floor() * f64::from(res)
        };
        let origin = [
            snap(map_from_base.x, g.origin[0]) as f32,
            snap(map_from_base.y, g.origin[1]) as f32,
            0.0,
        ];
        let mut window = OccupancyGrid::new(res, cells, cells, origin);
        for cy in 0..cells {
            for cx in 0..cells {
                let (x, y) = window.center_of(cx, cy);
                let occupied = g
                    .cell_of(x, y)
                    .is_none_or(|(gx, gy)| g.get(gx, gy) != Some(0));
                if occupied {
                    if let Some(c) = window.cells.get_mut((cy * cells + cx) as usize) {
                        *c = OCCUPIED;
                    }
                }
            }
        }
        for p in &self.news {
            if let Some((cx, cy)) = window.cell_of(p[0], p[1]) {
                if let Some(c) = window.cells.get_mut((cy * cells + cx) as usize) {
                    *c = OCCUPIED;
                }
            }
        }
        let g = self.geometry;
        Some(Costmap::new(
            &window,
            g.length_m,
            g.width_m,
            self.plan_margin_m,
        ))
    }

    /// The remembered obstacle points in `map`.
    pub fn remembered(&self) -> &[[f64; 2]] {
        &self.remembered
    }

    /// Of those, the ones the static map does not explain.
    pub fn news(&self) -> &[[f64; 2]] {
        &self.news
    }

    /// The remembered points seen from the chair (`base_link`) at the last revolution.
    pub fn points_in_base(&self) -> &[[f64; 2]] {
        &self.points_in_base
    }

    /// The rolling local grid, while a goal is under way.
    pub fn local_grid_costmap(&self) -> Option<&Costmap> {
        self.local.as_ref()
    }
}
