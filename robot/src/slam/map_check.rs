//! Is the chair where the localisation says it is? On a given map, each revolution's returns
//! in the chair's height band are checked against the map's walls; when too few of them lie
//! on a wall for a few revolutions in a row, the pose is searched for around the estimate,
//! and taken only where the scan fits the map well. Where no such pose is found the chair is
//! lost: the node stops shared and autonomous driving rather than drive on a wrong pose.

use conav_protocol::Pose2;
use serde::{Deserialize, Serialize};

use super::anywhere::AnywhereConfig;
use super::map_match::DistanceField;
use crate::geometry::wrap_angle;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CheckConfig {
    /// A return this close to a wall of the map fits it (m): three cells, more than the
    /// odometry drifts between two checks.
    pub tolerance_m: f64,
    /// A revolution with fewer fitting returns than this share is doubtful: in the surveyed
    /// corridor a right pose fits 0.8–0.95, one 0.5 m or 10° off under 0.4.
    pub min_fit: f64,
    /// This many doubtful revolutions in a row and the pose is searched for (0.3 s).
    pub doubtful_revolutions: u32,
    /// The search covers this far around the estimate (m) …
    pub search_m: f64,
    /// … and this far in heading (rad, 35°).
    pub search_rad: f64,
    /// The search's best pose is taken only when this share of the returns fits there.
    pub accept_fit: f64,
    /// Poses that score within this share of the search's best look alike (a corridor
    /// looks the same a metre further on): of those, the nearest the estimate is taken.
    pub ambiguity: f64,
    /// The search looks this near the estimate first (m) …
    pub near_m: f64,
    /// … and this far in heading (rad, 10°): a pose there that fits `accept_fit` is taken
    /// without looking farther, since drift moves an estimate by centimetres, not metres.
    /// 0: the whole search at once.
    pub near_rad: f64,
    /// While lost, the search is tried again every this many revolutions (1 s).
    pub retry_revolutions: u32,
    /// Fewer returns in the band than this and the revolution says nothing.
    pub min_points: usize,
    /// The search over the whole map, when the position is unknown or the search around
    /// the estimate did not find it (off in configurations made before it).
    #[serde(default = "AnywhereConfig::off")]
    pub anywhere: AnywhereConfig,
}

impl Default for CheckConfig {
    fn default() -> Self {
        Self {
            tolerance_m: 0.15,
            min_fit: 0.5,
            doubtful_revolutions: 3,
            search_m: 1.5,
            search_rad: 0.6,
            accept_fit: 0.7,
            ambiguity: 0.05,
            near_m: 0.4,
            near_rad: 0.17,
            retry_revolutions: 10,
            min_points: 30,
            anywhere: AnywhereConfig::default(),
        }
    }
}

/// Places `p` (in `base_link`) by `pose`.
fn place(pose: Pose2, (s, c): (f64, f64), p: [f64; 2]) -> [f64; 2] {
    [pose.x + c * p[0] - s * p[1], pose.y + s * p[0] + c * p[1]]
}

/// The share of `points_in_base`, placed by `pose`, within `tolerance_m` of a wall of the
/// map; None with fewer than `min_points` returns.
pub fn fit(
    field: &DistanceField,
    points_in_base: &[[f64; 2]],
    pose: Pose2,
    cfg: &CheckConfig,
) -> Option<f64> {
    if points_in_base.len() < cfg.min_points {
        return None;
    }
    let sc = pose.theta.sin_cos();
    let on_wall = points_in_base
        .iter()
        .filter(|p| {
            field
                .sample(place(pose, sc, **p))
                .is_some_and(|(d, _)| d <= cfg.tolerance_m)
        })
        .count();
    Some(on_wall as f64 / points_in_base.len() as f64)
}

/// A soft score for ranking poses in the search: each return counts 1 on a wall, falling
/// to 0 at the tolerance.
pub fn score(field: &DistanceField, points: &[[f64; 2]], pose: Pose2, tol: f64) -> f64 {
    let sc = pose.theta.sin_cos();
    points
        .iter()
        .filter_map(|p| field.sample(place(pose, sc, *p)))
        .map(|(d, _)| (1.0 - d / tol).max(0.0))
        .sum()
}

/// How far `a` is from `b` for choosing among alike poses: metres, and 0.5 m a radian.
fn apart(a: Pose2, b: Pose2) -> f64 {
    (a.x - b.x).hypot(a.y - b.y) + 0.5 * wrap_angle(a.theta - b.theta).abs()
}

/// Searches around `around` for the pose where the scan fits the map best: a grid of
/// 10 cm and 2°, then one of 2.5 cm and 0.5° around the chosen one. Of the coarse poses
/// that score within `ambiguity` of the best, the one nearest `around` is chosen, so that
/// a corridor's sameness along its length does not move the chair to where it looks alike.
/// With `near_m` set, this is done first within `near_m` and `near_rad` of `around`, and
/// the whole reach is searched only when nothing there fits `accept_fit`.
/// Returns the pose and its fit.
pub fn search(
    field: &DistanceField,
    points_in_base: &[[f64; 2]],
    around: Pose2,
    cfg: &CheckConfig,
) -> Option<(Pose2, f64)> {
    if points_in_base.len() < cfg.min_points {
        return None;
    }
    // An even thinning to at most 240 returns keeps the coarse search near 20 ms.
    let stride = points_in_base.len().div_ceil(240);
    let sparse: Vec<[f64; 2]> = points_in_base.iter().step_by(stride).copied().collect();
    let tol = cfg.tolerance_m;
    // Every pose of a grid around `centre`, scored.
    let sweep = |centre: Pose2, reach_m: f64, step_m: f64, reach_rad: f64, step_rad: f64| {
        let (nxy, nth) = (
            (reach_m / step_m).round() as i32,
            (reach_rad / step_rad).round() as i32,
        );
        let mut scored = Vec::new();
        for k in -nth..=nth {
            let theta = wrap_angle(centre.theta + f64::from(k) * step_rad);
            for i in -nxy..=nxy {
                for j in -nxy..=nxy {
                    let pose = Pose2::new(
                        centre.x + f64::from(i) * step_m,
                        centre.y + f64::from(j) * step_m,
                        theta,
                    );
                    scored.push((pose, score(field, &sparse, pose, tol)));
                }
            }
        }
        scored
    };
    let best = |scored: &[(Pose2, f64)]| scored.iter().map(|c| c.1).fold(0.0, f64::max);
    // Within `reach` of the estimate: the coarse pose chosen, refined, and its fit.
    let within = |reach_m: f64, reach_rad: f64| {
        let coarse = sweep(around, reach_m, 0.1, reach_rad, 2f64.to_radians());
        let alike = (1.0 - cfg.ambiguity) * best(&coarse);
        let chosen = coarse
            .iter()
            .filter(|c| c.1 >= alike)
            .min_by(|a, b| apart(a.0, around).total_cmp(&apart(b.0, around)))?
            .0;
        let fine = sweep(chosen, 0.1, 0.025, 2f64.to_radians(), 0.5f64.to_radians());
        let top = best(&fine);
        let pose = fine.iter().find(|c| c.1 >= top).map_or(chosen, |c| c.0);
        fit(field, points_in_base, pose, cfg).map(|f| (pose, f))
    };
    if cfg.near_m > 0.0 && cfg.near_m < cfg.search_m {
        let near = within(cfg.near_m, cfg.near_rad.min(cfg.search_rad));
        if near.is_some_and(|(_, f)| f >= cfg.accept_fit) {
            return near;
        }
    }
    within(cfg.search_m, cfg.search_rad)
}

/// The best pose within 15 cm and 3° of `around`, its fit and its score: a pose the whole
/// map's search found (`super::anywhere`), made as exact as the search here makes one.
pub fn refine(
    field: &DistanceField,
    points_in_base: &[[f64; 2]],
    around: Pose2,
    cfg: &CheckConfig,
) -> Option<(Pose2, f64, f64)> {
    let narrow = CheckConfig {
        search_m: 0.15,
        search_rad: 0.05,
        near_m: 0.0,
        ..*cfg
    };
    let (pose, fit) = search(field, points_in_base, around, &narrow)?;
    Some((
        pose,
        fit,
        score(field, points_in_base, pose, cfg.tolerance_m),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use conav_protocol::grid::OCCUPIED;
    use conav_protocol::OccupancyGrid;

    /// An L of walls with a pillar: a place with no symmetry to confuse the search.
    fn place_grid() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.05, 200, 160, [-2.0, -2.0, 0.0]);
        for cy in 0..160u32 {
            for cx in 0..200u32 {
                let (x, y) = g.center_of(cx, cy);
                let near = |v: f64, at: f64| (v - at).abs() < 0.026;
                let wall = near(y, -1.0) && (-1.0..=6.0).contains(&x)
                    || near(x, -1.0) && (-1.0..=5.0).contains(&y)
                    || near(y, 2.0) && (2.0..=6.0).contains(&x)
                    || (x - 4.0).hypot(y - 0.5) < 0.2;
                if wall {
                    g.cells[(cy * 200 + cx) as usize] = OCCUPIED;
                }
            }
        }
        g
    }

    /// The occupied cells' centres seen from `truth`, in `base_link`.
    fn scan_from(g: &OccupancyGrid, truth: Pose2) -> Vec<[f64; 2]> {
        let (s, c) = truth.theta.sin_cos();
        (0..g.cells.len())
            .filter(|i| g.cells[*i] == OCCUPIED)
            .map(|i| g.center_of(i as u32 % g.width, i as u32 / g.width))
            .map(|(x, y)| {
                let (dx, dy) = (x - truth.x, y - truth.y);
                [c * dx + s * dy, -s * dx + c * dy]
            })
            .collect()
    }

    #[test]
    fn a_pose_a_metre_and_twenty_degrees_off_is_found_again() {
        let grid = place_grid();
        let field = DistanceField::new(&grid, 0.5);
        let truth = Pose2::new(1.0, 0.5, 0.1);
        let scan = scan_from(&grid, truth);
        let cfg = CheckConfig::default();
        assert!(fit(&field, &scan, truth, &cfg).unwrap() > 0.99);
        let wrong = Pose2::new(1.8, -0.1, 0.1 + 20f64.to_radians());
        assert!(fit(&field, &scan, wrong, &cfg).unwrap() < cfg.min_fit);
        let (found, f) = search(&field, &scan, wrong, &cfg).unwrap();
        assert!(f > cfg.accept_fit, "fit {f}");
        let err = (found.x - truth.x).hypot(found.y - truth.y);
        assert!(
            err < 0.05 && wrap_angle(found.theta - truth.theta).abs() < 0.02,
            "{found:?}"
        );
    }

    #[test]
    fn along_a_featureless_corridor_the_search_keeps_to_the_estimate() {
        // Walls at y = ±1 m for 20 m: every x fits alike.
        let mut grid = OccupancyGrid::new(0.05, 400, 60, [-10.0, -1.5, 0.0]);
        for cy in 0..60u32 {
            for cx in 0..400u32 {
                if (grid.center_of(cx, cy).1.abs() - 1.0).abs() < 0.026 {
                    grid.cells[(cy * 400 + cx) as usize] = OCCUPIED;
                }
            }
        }
        let field = DistanceField::new(&grid, 0.5);
        let truth = Pose2::new(0.0, 0.0, 0.0);
        // What a LiDAR sees to 4 m: the walls, not their ends.
        let scan: Vec<[f64; 2]> = scan_from(&grid, truth)
            .into_iter()
            .filter(|p| p[0].abs() < 4.0)
            .collect();
        let estimate = Pose2::new(0.4, 0.3, 0.15);
        let cfg = CheckConfig {
            near_m: 0.0,
            ..CheckConfig::default()
        };
        let (found, f) = search(&field, &scan, estimate, &cfg).unwrap();
        assert!(f > 0.95, "fit {f}");
        assert!(
            (found.x - estimate.x).abs() < 0.15 && found.y.abs() < 0.05 && found.theta.abs() < 0.02,
            "the walls corrected, the length kept: {found:?}"
        );
    }

    #[test]
    fn a_scan_from_somewhere_else_fits_nowhere() {
        let grid = place_grid();
        let field = DistanceField::new(&grid, 0.5);
        // A round room of 3 m radius: nothing like the L.
        let scan: Vec<[f64; 2]> = (0..360)
            .map(|i| f64::from(i).to_radians())
            .map(|a| [3.0 * a.cos(), 3.0 * a.sin()])
            .collect();
        let cfg = CheckConfig::default();
        let (_, f) = search(&field, &scan, Pose2::new(1.0, 0.5, 0.0), &cfg).unwrap();
        assert!(f < cfg.accept_fit, "fit {f}");
        assert!(fit(&field, &scan[..10], Pose2::default(), &cfg).is_none());
    }
}
