//! Point-to-plane ICP of a scan against the local map, with a robust kernel and a guard
//! against degeneracy.
//!
//! Each iteration pairs every scan point (placed by the current pose) with the nearest
//! map plane within the threshold, and solves the 6×6 normal equations JᵀWJ·δ = −JᵀWr for a
//! small motion δ = (ω, t) about the chair's own position (so rotations and translations
//! do not mix). Weights are Geman–McClure, w = 1 / (1 + r²/κ²)², κ = threshold / 3. The
//! points are weighed by the sensor's noise, and the wheels' prediction enters as a prior
//! with its own uncertainty (and the floor's: height, roll and pitch stay put), so the
//! estimate is the two fused: where the scan sees well it wins, and along what it cannot
//! see (a bare corridor's axis) the prediction holds instead of ICP sliding. The normal
//! matrix's eigenvalues say which directions those were (`degenerate`).

use nalgebra::{
    Isometry3, Matrix6, SymmetricEigen, Translation3, UnitQuaternion, Vector3, Vector6,
};

use super::config::LioConfig;
use super::voxel_map::VoxelMap;
use crate::hashing::CellMap;

/// The outcome of one registration.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// `map_from_base` at the scan's end.
    pub pose: Isometry3<f64>,
    /// Scan points paired with a map plane in the last iteration.
    pub matches: usize,
    pub iterations: usize,
    /// Directions (ω, t; rotations in rad about the chair, translations in m, in `map`)
    /// left to the prediction, with their information.
    pub degenerate: Vec<(Vector6<f64>, f64)>,
    /// Enough matches to trust it at all.
    pub trusted: bool,
    /// The least information of any direction (in aligned points): how well the scan
    /// constrained its weakest direction.
    pub weakest: f64,
}

/// How sure the prediction is, per direction (ω about the chair, then t, in `map`): 1/σ².
pub type PriorInformation = Vector6<f64>;

/// Registers `points_in_base` (de-skewed, thinned) against `map`, from `initial` (the
/// prediction, weighed by `prior`).
pub fn register(
    map: &VoxelMap,
    points_in_base: &[Vector3<f64>],
    initial: Isometry3<f64>,
    prior: &PriorInformation,
    threshold_m: f64,
    cfg: &LioConfig,
) -> Registration {
    let point_info = 1.0 / cfg.point_sigma_m.powi(2);
    // Each point's candidate planes, gathered around where the pose puts it, and again only
    // once the pose has moved a point by more than half a voxel since (the iterations of a
    // revolution move points by centimetres).
    let reach_m = points_in_base.iter().map(|p| p.norm()).fold(0.0, f64::max);
    let mut candidates = Vec::new();
    let mut spans = Vec::with_capacity(points_in_base.len());
    let mut by_voxel = CellMap::<[i32; 3], std::ops::Range<usize>>::default();
    let mut gathered_at: Option<Isometry3<f64>> = None;
    let kappa2 = (threshold_m / 3.0).powi(2);
    let mut pose = initial;
    let mut matches = 0;
    let mut degenerate = Vec::new();
    let mut iterations = 0;
    let mut weakest = 0.0;
    for _ in 0..cfg.max_iterations {
        iterations += 1;
        let moved_far = gathered_at.is_none_or(|g| {
            let d = g.inverse() * pose;
            d.translation.vector.norm() + d.rotation.angle() * reach_m > 0.5 * cfg.map_voxel_m
        });
        if moved_far {
            // Points in one voxel share its neighbourhood's planes: gathered once per voxel.
            candidates.clear();
            spans.clear();
            by_voxel.clear();
            for p in points_in_base {
                let q = (pose * nalgebra::Point3::from(*p)).coords;
                let span = by_voxel.entry(map.key(&q)).or_insert_with_key(|key| {
                    let from = candidates.len();
                    map.planes_around(*key, &mut candidates);
                    from..candidates.len()
                });
                spans.push(span.clone());
            }
            gathered_at = Some(pose);
        }
        let center = pose.translation.vector;
        let mut h = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        matches = 0;
        for (p, span) in points_in_base.iter().zip(&spans) {
            let q = (pose * nalgebra::Point3::from(*p)).coords;
            let Some(near) = candidates.get(span.clone()) else {
                continue;
            };
            let Some((plane, r)) = map.nearest_of(near, &q, threshold_m) else {
                continue;
            };
            let n = plane.normal;
            let arm = (q - center).cross(&n);
            let j = Vector6::new(arm.x, arm.y, arm.z, n.x, n.y, n.z);
            let w = 1.0 / (1.0 + r * r / kappa2).powi(2);
            h += (w * point_info) * j * j.transpose();
            g += (w * point_info * r) * j;
            matches += 1;
        }
        if matches < cfg.min_matches {
            return Registration {
                pose: initial,
                matches,
                iterations,
                degenerate: Vec::new(),
                trusted: false,
                weakest: 0.0,
            };
        }
        // Which directions the scan alone sees poorly (in units of aligned points).
        let eig = SymmetricEigen::new(h / point_info);
        weakest = eig.eigenvalues.min();
        degenerate.clear();
        for i in 0..6 {
            let (lambda, v) = (eig.eigenvalues[i], eig.eigenvectors.column(i).into_owned());
            if lambda < cfg.min_information {
                degenerate.push((v, lambda));
            }
        }
        // The prior: the pose's departure from the prediction, e (ω, t), costs eᵀΛe.
        let rel = pose.rotation * initial.rotation.inverse();
        let e_omega = rel.scaled_axis();
        let e_t = pose.translation.vector - initial.translation.vector;
        let e = Vector6::new(e_omega.x, e_omega.y, e_omega.z, e_t.x, e_t.y, e_t.z);
        let lambda = Matrix6::from_diagonal(prior);
        let h = h + lambda;
        let g = g + lambda * e;
        let Some(delta) = h.cholesky().map(|c| -c.solve(&g)) else {
            return Registration {
                pose: initial,
                matches,
                iterations,
                degenerate,
                trusted: false,
                weakest,
            };
        };
        let omega = Vector3::new(delta[0], delta[1], delta[2]);
        let t = Vector3::new(delta[3], delta[4], delta[5]);
        // q' = c + R(ω)(q − c) + t.
        let step = Translation3::from(center + t)
            * UnitQuaternion::from_scaled_axis(omega)
            * Translation3::from(-center);
        pose = step * pose;
        if delta.norm() < cfg.convergence {
            break;
        }
    }
    Registration {
        pose,
        matches,
        iterations,
        degenerate,
        trusted: true,
        weakest,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A room's floor, walls and a few boxes: every direction well seen.
    fn room() -> Vec<Vector3<f64>> {
        let mut pts = Vec::new();
        for i in 0..60 {
            for j in 0..30 {
                let (a, b) = (-6.0 + 0.2 * f64::from(i), 0.1 * f64::from(j));
                pts.push(Vector3::new(a, -3.0, b)); // south wall
                pts.push(Vector3::new(a, 3.0, b)); // north wall
                pts.push(Vector3::new(a, -3.0 + 0.2 * f64::from(j), 0.0)); // floor
                pts.push(Vector3::new(a + 0.1, -2.9 + 0.2 * f64::from(j), 0.0));
                pts.push(Vector3::new(
                    6.0,
                    -3.0 + 0.2 * f64::from(j),
                    0.1 * f64::from(i % 30),
                )); // east
                pts.push(Vector3::new(
                    -6.0,
                    -3.0 + 0.2 * f64::from(j),
                    0.1 * f64::from(i % 30),
                )); // west
            }
        }
        // A box in the room, for texture.
        for i in 0..20 {
            for j in 0..10 {
                pts.push(Vector3::new(
                    2.0 + 0.05 * f64::from(i),
                    1.0,
                    0.1 * f64::from(j),
                ));
                pts.push(Vector3::new(
                    2.0,
                    1.0 + 0.05 * f64::from(i),
                    0.1 * f64::from(j),
                ));
            }
        }
        pts
    }

    /// A prediction barely trusted (σ = 1 m, 1 rad).
    fn weak() -> PriorInformation {
        Vector6::from_element(1.0)
    }

    fn map_of(points: &[Vector3<f64>]) -> VoxelMap {
        let mut map = VoxelMap::new(0.4, 30, 0.3);
        map.add(points);
        map
    }

    #[test]
    fn a_known_rigid_motion_is_recovered() {
        let cfg = LioConfig::default();
        let world = room();
        let map = map_of(&world);
        let truth = Isometry3::new(Vector3::new(0.3, -0.2, 0.0), Vector3::new(0.0, 0.0, 0.08));
        // The scan: the world seen from `truth`.
        let inv = truth.inverse();
        let scan: Vec<Vector3<f64>> = world
            .iter()
            .step_by(3)
            .map(|p| (inv * nalgebra::Point3::from(*p)).coords)
            .collect();
        let reg = register(&map, &scan, Isometry3::identity(), &weak(), 1.0, &cfg);
        assert!(reg.trusted && reg.degenerate.is_empty(), "{reg:?}");
        let err = truth.inverse() * reg.pose;
        assert!(err.translation.vector.norm() < 0.01, "{:?}", err);
        assert!(err.rotation.angle() < 0.002, "{:?}", err.rotation.angle());
    }

    #[test]
    fn unrelated_clouds_are_a_failure_not_a_pose() {
        let cfg = LioConfig::default();
        let map = map_of(&room());
        // Scattered points nowhere near a plane of the map.
        let scan: Vec<Vector3<f64>> = (0..500)
            .map(|i| {
                let a = f64::from(i) * 0.7;
                Vector3::new(
                    20.0 + a.sin() * 3.0,
                    15.0 + a.cos() * 3.0,
                    5.0 + (a * 0.3).sin(),
                )
            })
            .collect();
        let reg = register(&map, &scan, Isometry3::identity(), &weak(), 1.0, &cfg);
        assert!(!reg.trusted, "{} matches", reg.matches);
        assert_eq!(reg.pose, Isometry3::identity());
    }

    #[test]
    fn along_a_bare_corridor_the_axis_is_left_to_the_prediction() {
        let cfg = LioConfig::default();
        // Two long walls and a floor: nothing says where along x the chair is.
        let mut world = Vec::new();
        for i in 0..150 {
            for j in 0..15 {
                let (a, b) = (-15.0 + 0.2 * f64::from(i), 0.15 * f64::from(j));
                world.push(Vector3::new(a, -1.3, b));
                world.push(Vector3::new(a, 1.3, b));
                world.push(Vector3::new(a, -1.0 + 0.14 * f64::from(j), 0.0));
            }
        }
        let map = map_of(&world);
        let scan: Vec<Vector3<f64>> = world.iter().step_by(2).copied().collect();
        // The prediction says 0.5 m along x (the wheels moved); the scan cannot tell.
        let predicted = Isometry3::translation(0.5, 0.05, 0.0);
        // The wheels are sure to a centimetre.
        let prior = Vector6::from_element(1e4);
        let reg = register(&map, &scan, predicted, &prior, 1.0, &cfg);
        assert!(reg.trusted);
        assert!(!reg.degenerate.is_empty(), "the axis is found degenerate");
        let t = reg.pose.translation.vector;
        assert!((t.x - 0.5).abs() < 1e-3, "x held at the prediction: {t:?}");
        assert!(t.y.abs() < 0.01, "y corrected by the walls: {t:?}");
    }
}
