//! The local map: a hash of voxels, each with its points and the plane fitted to them
//! (the idea of Faster-LIO's iVox, and KISS-ICP's voxel hash map, with planes).
//!
//! Points are in `map`. A query looks in the voxel of the point and its 26 neighbours for
//! the plane nearest to it; the registration then pulls the point onto that plane.
//!
//! A planar laser (one ring) draws lines, not surfaces: its voxels hold the vertical plane
//! through the line their points make on the floor plan (`single_ring`), which is what a
//! 2D scan matcher pairs a point with (point-to-line), while the floor prior holds height,
//! roll and pitch.

use crate::hashing::CellMap;

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// A plane fitted to a voxel's points: its centroid and unit normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub centroid: Vector3<f64>,
    pub normal: Vector3<f64>,
}

#[derive(Debug, Clone, Default)]
struct Voxel {
    points: Vec<Vector3<f64>>,
    plane: Option<Plane>,
}

type Voxels = CellMap<[i32; 3], Voxel>;

#[derive(Debug, Clone)]
pub struct VoxelMap {
    voxel_m: f64,
    max_points: usize,
    planarity: f64,
    /// The points come from one ring: fit vertical planes through lines.
    single_ring: bool,
    voxels: Voxels,
}

impl VoxelMap {
    pub fn new(voxel_m: f64, max_points: usize, planarity: f64) -> Self {
        Self {
            voxel_m,
            max_points,
            planarity,
            single_ring: false,
            voxels: Voxels::default(),
        }
    }

    /// The local map the LiDAR odometry's settings describe.
    pub fn of(cfg: &super::config::LioConfig) -> Self {
        Self {
            single_ring: cfg.single_ring,
            ..Self::new(cfg.map_voxel_m, cfg.max_points_per_voxel, cfg.planarity)
        }
    }

    /// The voxel holding `p`.
    pub fn key(&self, p: &Vector3<f64>) -> [i32; 3] {
        let k = |v: f64| crate::geometry::cell(v, self.voxel_m) as i32;
        [k(p.x), k(p.y), k(p.z)]
    }

    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    pub fn len(&self) -> usize {
        self.voxels.len()
    }

    /// Adds points (in `map`); a full voxel takes no more. Planes of the voxels that
    /// changed are fitted again.
    pub fn add(&mut self, points_in_map: &[Vector3<f64>]) {
        let mut touched = Vec::new();
        for p in points_in_map {
            let key = self.key(p);
            let voxel = self.voxels.entry(key).or_default();
            // Keep the points spread: a new one must be 5 % of a voxel from the rest.
            let spacing2 = (0.05 * self.voxel_m).powi(2);
            if voxel.points.len() < self.max_points
                && voxel
                    .points
                    .iter()
                    .all(|q| (q - p).norm_squared() > spacing2)
            {
                voxel.points.push(*p);
                touched.push(key);
            }
        }
        touched.sort_unstable();
        touched.dedup();
        let (planarity, single_ring) = (self.planarity, self.single_ring);
        for key in touched {
            if let Some(v) = self.voxels.get_mut(&key) {
                v.plane = if single_ring {
                    fit_vertical_plane(&v.points, planarity)
                } else {
                    fit_plane(&v.points, planarity)
                };
            }
        }
    }

    /// The same points moved by `t` (a loop closure's correction): the map rebuilt from
    /// them, voxel by voxel in key order, so the same map gives the same bits.
    pub fn moved(&self, t: &nalgebra::Isometry3<f64>) -> VoxelMap {
        let mut voxels: Vec<(&[i32; 3], &Voxel)> = self.voxels.iter().collect();
        voxels.sort_unstable_by_key(|(key, _)| **key);
        let points: Vec<Vector3<f64>> = voxels
            .into_iter()
            .flat_map(|(_, v)| &v.points)
            .map(|p| t.transform_vector(p) + t.translation.vector)
            .collect();
        let mut map = VoxelMap {
            voxels: Voxels::default(),
            ..*self
        };
        map.add(&points);
        map
    }

    /// Forgets voxels farther than `radius_m` from `center`.
    pub fn remove_far(&mut self, center: &Vector3<f64>, radius_m: f64) {
        let r2 = radius_m * radius_m;
        self.voxels.retain(|_, v| {
            v.points
                .first()
                .is_some_and(|p| (p - center).norm_squared() <= r2)
        });
    }

    /// The planes of `q`'s voxel and its 26 neighbours, appended to `out`: the candidates
    /// a point near `q` may be paired with (gathered once per scan, not per iteration).
    pub fn planes_near(&self, q: &Vector3<f64>, out: &mut Vec<Plane>) {
        self.planes_around(self.key(q), out);
    }

    /// The planes of voxel `key` and its 26 neighbours, appended to `out`.
    pub fn planes_around(&self, key: [i32; 3], out: &mut Vec<Plane>) {
        let [kx, ky, kz] = key;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(p) = self
                        .voxels
                        .get(&[kx + dx, ky + dy, kz + dz])
                        .and_then(|v| v.plane)
                    {
                        out.push(p);
                    }
                }
            }
        }
    }

    /// Of `candidates`, the plane nearest to `q` within `max_distance_m` of it and within
    /// one voxel and a half of its centroid: (plane, signed distance).
    pub fn nearest_of(
        &self,
        candidates: &[Plane],
        q: &Vector3<f64>,
        max_distance_m: f64,
    ) -> Option<(Plane, f64)> {
        let reach2 = (1.5 * self.voxel_m).powi(2);
        let mut best: Option<(Plane, f64)> = None;
        for plane in candidates {
            if (q - plane.centroid).norm_squared() > reach2 {
                continue;
            }
            let d = plane.normal.dot(&(q - plane.centroid));
            if d.abs() <= max_distance_m && best.is_none_or(|(_, b)| d.abs() < b.abs()) {
                best = Some((*plane, d));
            }
        }
        best
    }

    /// The plane nearest to `q` among its voxel's and the 26 neighbours', within
    /// `max_distance_m` of it (point-to-plane) and of the plane's centroid (one voxel and
    /// a half): (plane, signed distance).
    pub fn nearest_plane(&self, q: &Vector3<f64>, max_distance_m: f64) -> Option<(Plane, f64)> {
        let mut candidates = Vec::new();
        self.planes_near(q, &mut candidates);
        self.nearest_of(&candidates, q, max_distance_m)
    }
}

/// The plane through `points` when they are flat enough: the smallest spread below
/// `planarity` times the middle one; at least five points.
pub fn fit_plane(points: &[Vector3<f64>], planarity: f64) -> Option<Plane> {
    if points.len() < 5 {
        return None;
    }
    let n = points.len() as f64;
    let centroid = points.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - centroid;
        cov += d * d.transpose();
    }
    cov /= n;
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (small, middle) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
    if middle <= 0.0 || small > planarity * planarity * middle {
        return None;
    }
    let normal = eig.eigenvectors.column(order[0]).into_owned().normalize();
    normal
        .iter()
        .all(|v| v.is_finite())
        .then_some(Plane { centroid, normal })
}

/// The vertical plane through `points` seen from above, when they lie along a line there:
/// the spread across it below `planarity` times the spread along it; at least five points.
/// For a planar laser, whose voxels hold one ring's points, not a surface.
pub fn fit_vertical_plane(points: &[Vector3<f64>], planarity: f64) -> Option<Plane> {
    if points.len() < 5 {
        return None;
    }
    let n = points.len() as f64;
    let centroid = points.iter().sum::<Vector3<f64>>() / n;
    let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
    for p in points {
        let (dx, dy) = (p.x - centroid.x, p.y - centroid.y);
        xx += dx * dx;
        xy += dx * dy;
        yy += dy * dy;
    }
    let (xx, xy, yy) = (xx / n, xy / n, yy / n);
    // The 2 × 2 covariance's eigenvalues, and the normal: the eigenvector of the smaller.
    let mean = 0.5 * (xx + yy);
    let root = (0.25 * (xx - yy).powi(2) + xy * xy).sqrt();
    let (large, small) = (mean + root, mean - root);
    if large <= 0.0 || small > planarity * planarity * large {
        return None;
    }
    let (nx, ny) = if xy.abs() > 1e-15 {
        (xy, small - xx)
    } else if xx <= yy {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let normal = Vector3::new(nx, ny, 0.0).try_normalize(1e-12)?;
    Some(Plane { centroid, normal })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_is_a_plane_and_a_post_is_not() {
        let wall: Vec<Vector3<f64>> = (0..30)
            .map(|i| {
                Vector3::new(
                    0.002 * f64::from(i % 3),
                    0.05 * f64::from(i),
                    0.03 * f64::from(i % 7),
                )
            })
            .collect();
        let p = fit_plane(&wall, 0.1).expect("flat");
        assert!(p.normal.x.abs() > 0.95, "{:?}", p.normal);
        let post: Vec<Vector3<f64>> = (0..30)
            .map(|i| {
                Vector3::new(
                    0.01 * f64::from(i % 2),
                    0.01 * f64::from(i % 3),
                    0.05 * f64::from(i),
                )
            })
            .collect();
        assert!(fit_plane(&post, 0.3).is_none(), "a line is no plane");
        // A wall with the sensor's 3 cm noise is still a wall.
        let noisy: Vec<Vector3<f64>> = (0..40)
            .map(|i| {
                let f = f64::from(i);
                Vector3::new(
                    0.03 * (f * 1.7).sin(),
                    0.01 * f,
                    0.15 * (f * 0.37).cos() + 0.2,
                )
            })
            .collect();
        assert!(fit_plane(&noisy, 0.3).is_some());
    }

    #[test]
    fn one_rings_line_is_a_vertical_plane_and_its_corner_is_not() {
        // A wall along y at x = 2 seen by a planar laser 0.3 m up, with 1 cm noise.
        let line: Vec<Vector3<f64>> = (0..20)
            .map(|i| {
                let f = f64::from(i);
                Vector3::new(2.0 + 0.01 * (f * 2.3).sin(), 0.02 * f, 0.3)
            })
            .collect();
        // In 3D the ring's line with its noise reads as a sliver of floor, not as a wall.
        let flat = fit_plane(&line, 0.3);
        assert!(flat.is_none_or(|p| p.normal.z.abs() > 0.9), "{flat:?}");
        let p = fit_vertical_plane(&line, 0.3).expect("a line on the plan");
        assert!(
            p.normal.x.abs() > 0.99 && p.normal.z == 0.0,
            "{:?}",
            p.normal
        );
        // The same along a diagonal.
        let diagonal: Vec<Vector3<f64>> = (0..20)
            .map(|i| Vector3::new(0.02 * f64::from(i), 0.02 * f64::from(i), 0.3))
            .collect();
        let p = fit_vertical_plane(&diagonal, 0.3).unwrap();
        assert!((p.normal.x + p.normal.y).abs() < 1e-9, "{:?}", p.normal);
        // A corner's two legs are no line.
        let corner: Vec<Vector3<f64>> = (0..10)
            .map(|i| Vector3::new(0.03 * f64::from(i), 0.0, 0.3))
            .chain((1..10).map(|i| Vector3::new(0.0, 0.03 * f64::from(i), 0.3)))
            .collect();
        assert!(fit_vertical_plane(&corner, 0.3).is_none());
    }

    /// A map of one wall: 0.4 m square at x = 2 m, a point every 2 cm.
    fn wall_map() -> VoxelMap {
        let mut map = VoxelMap::new(0.4, 20, 0.1);
        let wall: Vec<Vector3<f64>> = (0..400)
            .map(|i| Vector3::new(2.0, 0.02 * f64::from(i % 20), 0.02 * f64::from(i / 20)))
            .collect();
        map.add(&wall);
        map
    }

    #[test]
    fn the_nearest_plane_is_found_across_voxels() {
        let map = wall_map();
        let (plane, d) = map
            .nearest_plane(&Vector3::new(1.9, 0.2, 0.2), 0.5)
            .unwrap();
        assert!((d.abs() - 0.1).abs() < 0.02, "{d}");
        assert!(plane.normal.x.abs() > 0.99);
        assert!(map
            .nearest_plane(&Vector3::new(0.5, 0.2, 0.2), 0.5)
            .is_none());
    }

    /// A loop closure's correction moves the whole local map: the wall is where the
    /// correction puts it, made of the map's points moved, and the same map moved the same
    /// way gives the same planes (replay).
    #[test]
    fn a_moved_map_holds_its_walls_where_the_correction_puts_them() {
        let map = wall_map();
        let t = nalgebra::Isometry3::new(Vector3::new(0.3, -0.2, 0.0), Vector3::new(0.0, 0.0, 0.1));
        let moved = map.moved(&t);
        // Each point it holds is one the map held, moved (a voxel full after the move
        // takes no more, as when the points first came).
        let held: Vec<Vector3<f64>> = map.voxels.values().flat_map(|v| v.points.clone()).collect();
        let points: Vec<&Vector3<f64>> = moved.voxels.values().flat_map(|v| &v.points).collect();
        assert!(
            points.len() >= held.len() / 2,
            "{} of {}",
            points.len(),
            held.len()
        );
        for p in points {
            assert!(
                held.iter()
                    .any(|h| ((t * nalgebra::Point3::from(*h)).coords - p).norm() < 1e-9),
                "{p:?} is no point of the map moved"
            );
        }
        let q = t * nalgebra::Point3::new(1.9, 0.2, 0.2);
        let (plane, d) = moved.nearest_plane(&q.coords, 0.5).unwrap();
        assert!((d.abs() - 0.1).abs() < 0.02, "{d}");
        let normal = t.rotation * Vector3::x();
        assert!(plane.normal.dot(&normal).abs() > 0.99, "{:?}", plane.normal);
        // Where the wall was before the move, nothing is.
        let was = Vector3::new(2.0, 0.2, 0.2);
        assert!(map.nearest_plane(&was, 0.05).is_some());
        assert!(moved.nearest_plane(&was, 0.05).is_none());
        let again = map.moved(&t);
        assert_eq!(
            again.nearest_plane(&q.coords, 0.5),
            moved.nearest_plane(&q.coords, 0.5)
        );
    }
}
