//! Obstacles and drop-offs from the RGB-D camera's depth, below where the LiDAR sees.
//!
//! The VLP-16's lowest beam is 15° down from 0.85 m: it meets the floor 3.2 m ahead, so a
//! whiteboard's 10 cm feet closer than about 2.8 m are invisible to it. The camera looks
//! down at the floor from just ahead of the footrest, so it sees them, and it sees where the
//! floor ends.
//!
//! Each frame, every n-th pixel (at most `columns` a row) is lifted into `base_link` through the intrinsics and
//! `base_from_camera` (nalgebra). The floor is found robustly: RANSAC over the points near
//! the nominal floor, refined by least squares on its inliers; if too few points support a
//! level plane, the calibrated floor (z = 0) stands in. Points in the height band above it
//! become obstacle points, as the LiDAR's do. Where a pixel's ray should meet the floor
//! within `drop_range_m` and meets something lower than a step instead, the floor is
//! missing: the place where it should have been becomes a drop-off point, a no-go for the
//! planner, the MPC and the guard. Thresholds grow with the stereo noise, σ_z = k·z² per
//! metre of depth, so far floor is not read as a kerb.

use conav_protocol::{DepthImage, Mount};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DepthConfig {
    /// At most this many columns of a frame are used: every n-th pixel of every n-th row,
    /// n = ⌈width / columns⌉ (a 168-pixel-wide depth map is read whole, a 672-pixel one at
    /// every 4th).
    pub columns: u32,
    /// Obstacles farther than this (horizontally, from `base_link`) are left to the LiDAR (m).
    pub max_range_m: f64,
    /// Points within this height of the nominal floor are floor candidates (m).
    pub floor_band_m: f64,
    pub ransac_iterations: u32,
    /// A point within this distance of a candidate plane supports it (m).
    pub floor_tolerance_m: f64,
    /// The floor must be level within this (deg) …
    pub max_floor_tilt_deg: f64,
    /// … and supported by at least this many points, or the nominal floor is used.
    pub min_floor_points: usize,
    /// A point this high above the floor is an obstacle (m) (up to the chair's height).
    pub min_height_m: f64,
    pub max_height_m: f64,
    /// Where the floor should be and lies lower than this, it is a drop-off (m).
    pub step_m: f64,
    /// Drop-offs are looked for this far ahead (m, horizontally).
    pub drop_range_m: f64,
    /// The camera's depth noise at 1 m (m): σ_z = k·z²; thresholds allow 3σ.
    pub noise_at_1m_m: f64,
    /// Obstacle and drop-off points are thinned to one per square of this side (m).
    pub voxel_m: f64,
}

impl Default for DepthConfig {
    fn default() -> Self {
        Self {
            columns: 168,
            max_range_m: 4.0,
            floor_band_m: 0.12,
            ransac_iterations: 40,
            floor_tolerance_m: 0.015,
            max_floor_tilt_deg: 8.0,
            min_floor_points: 60,
            min_height_m: 0.03,
            max_height_m: 1.45,
            step_m: 0.05,
            drop_range_m: 3.0,
            // A ZED at 672 px wide: 0.1 px of disparity over f·b = 235 px × 0.12 m.
            noise_at_1m_m: 0.0035,
            voxel_m: 0.05,
        }
    }
}

/// The floor plane in `base_link`: points p with n·p + d = 0, n pointing up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    pub normal: Vector3<f64>,
    pub offset: f64,
    /// True when the image supported it; false when the nominal floor stood in.
    pub found: bool,
}

impl Floor {
    fn nominal() -> Self {
        Self {
            normal: Vector3::z(),
            offset: 0.0,
            found: false,
        }
    }

    /// Height of `p` above the floor (m).
    pub fn height(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) + self.offset
    }
}

/// What one depth frame shows, in `base_link`.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthPoints {
    /// Obstacle points on the floor (x, y), thinned.
    pub obstacles: Vec<[f64; 2]>,
    /// Where the floor should be and is not (x, y), thinned.
    pub drops: Vec<[f64; 2]>,
    pub floor: Floor,
}

/// `base_from_mount` for a mount (R = Rz(yaw)·Ry(pitch)·Rx(roll)).
pub fn mount_isometry(m: &Mount) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(f64::from(m.x), f64::from(m.y), f64::from(m.z)),
        UnitQuaternion::from_euler_angles(f64::from(m.roll), f64::from(m.pitch), f64::from(m.yaw)),
    )
}

/// The camera's optical frame (x right, y down, z forward) in the frame its mount places
/// (`camera_link`: x forward, y left, z up).
pub fn link_from_optical() -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    )))
}

/// `base_from_optical` of a camera on `mount`.
pub fn base_from_optical(mount: &Mount) -> Isometry3<f64> {
    mount_isometry(mount) * link_from_optical()
}

/// A small deterministic generator for RANSAC: the same frame gives the same floor.
struct Lcg(u64);

impl Lcg {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 33) as usize) % n.max(1)
    }
}

/// Hypotheses are scored on an even thinning of the candidates to at most this many.
const SCORED_CANDIDATES: usize = 1000;

/// RANSAC over `candidates` for a level plane, refined by least squares on its inliers.
fn find_floor(candidates: &[Point3<f64>], cfg: &DepthConfig) -> Floor {
    if candidates.len() < cfg.min_floor_points.max(3) {
        return Floor::nominal();
    }
    let min_nz = cfg.max_floor_tilt_deg.to_radians().cos();
    let mut rng = Lcg(candidates.len() as u64);
    let mut best: Option<(usize, Vector3<f64>, f64)> = None;
    let thin = candidates.len().div_ceil(SCORED_CANDIDATES);
    for _ in 0..cfg.ransac_iterations {
        let [a, b, c] = [0, 1, 2].map(|_| candidates[rng.below(candidates.len())]);
        let Some(mut n) = (b - a).cross(&(c - a)).try_normalize(1e-9) else {
            continue;
        };
        if n.z < 0.0 {
            n = -n;
        }
        if n.z < min_nz {
            continue;
        }
        let d = -n.dot(&a.coords);
        let support = candidates
            .iter()
            .step_by(thin)
            .filter(|p| (n.dot(&p.coords) + d).abs() <= cfg.floor_tolerance_m)
            .count();
        if best.is_none_or(|(s, _, _)| support > s) {
            best = Some((support, n, d));
        }
    }
    let Some((_, n, d)) = best else {
        return Floor::nominal();
    };
    let support = candidates
        .iter()
        .filter(|p| (n.dot(&p.coords) + d).abs() <= cfg.floor_tolerance_m)
        .count();
    if support < cfg.min_floor_points {
        return Floor::nominal();
    }
    // Least squares z = αx + βy + γ over the inliers.
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for p in candidates
        .iter()
        .filter(|p| (n.dot(&p.coords) + d).abs() <= cfg.floor_tolerance_m)
    {
        let row = Vector3::new(p.x, p.y, 1.0);
        ata += row * row.transpose();
        atb += row * p.z;
    }
    match ata.lu().solve(&atb) {
        Some(s) => {
            let n = Vector3::new(-s.x, -s.y, 1.0);
            let len = n.norm();
            Floor {
                normal: n / len,
                offset: -s.z / len,
                found: true,
            }
        }
        None => Floor {
            normal: n,
            offset: d,
            found: true,
        },
    }
}

/// Thins points to one per square of `cell` metres within `reach` of `base_link`: a dense
/// bitmap of the squares, so the first point in each is kept as a set would keep it.
struct Thinning {
    cell: f64,
    /// Squares from the centre to the edge, and the side in squares.
    half: i64,
    side: i64,
    taken: Vec<u64>,
}

impl Thinning {
    fn new(cell: f64, reach: f64) -> Self {
        let half = (reach / cell).ceil() as i64 + 1;
        let side = 2 * half;
        let words = (side * side) as usize;
        Self {
            cell,
            half,
            side,
            taken: vec![0; words.div_ceil(64)],
        }
    }

    /// True the first time a point of `p`'s square is offered (and never for one beyond the
    /// reach).
    fn first(&mut self, p: [f64; 2]) -> bool {
        let (x, y) = (
            crate::geometry::cell(p[0], self.cell) + self.half,
            crate::geometry::cell(p[1], self.cell) + self.half,
        );
        if !(0..self.side).contains(&x) || !(0..self.side).contains(&y) {
            return false;
        }
        let bit = (x * self.side + y) as usize;
        let (word, mask) = (bit / 64, 1u64 << (bit % 64));
        let fresh = self.taken[word] & mask == 0;
        self.taken[word] |= mask;
        fresh
    }
}

/// The obstacles, drop-offs and floor one depth frame shows, in `base_link`. Points inside
/// `self_body` (x from, x to, y from, y to) are the chair's own.
pub fn depth_points(image: &DepthImage, cfg: &DepthConfig, self_body: [f64; 4]) -> DepthPoints {
    let k = &image.intrinsics;
    let (fx, fy, cx, cy) = (
        f64::from(k.fx),
        f64::from(k.fy),
        f64::from(k.cx),
        f64::from(k.cy),
    );
    let empty = DepthPoints {
        obstacles: Vec::new(),
        drops: Vec::new(),
        floor: Floor::nominal(),
    };
    let (width, height) = (image.width as usize, image.height as usize);
    if image.depth_mm.len() != width * height || fx <= 0.0 || fy <= 0.0 {
        return empty;
    }
    let base_from_optical = base_from_optical(&image.base_from_camera);
    let origin = base_from_optical * Point3::origin();
    // As a matrix: a fifth faster than the quaternion per ray, equal to rounding.
    let rotation = base_from_optical.rotation.to_rotation_matrix();
    let stride = image.width.div_ceil(cfg.columns.max(1)).max(1) as usize;
    // Every sampled pixel with depth: its ray (optical z = 1) in base_link, its depth and
    // its point.
    let mut seen = Vec::new();
    let mut candidates = Vec::new();
    for v in (0..height).step_by(stride) {
        let row = &image.depth_mm[v * width..(v + 1) * width];
        let y = (v as f64 - cy) / fy;
        for (u, &mm) in row.iter().enumerate().step_by(stride) {
            if mm == 0 {
                continue;
            }
            let ray = rotation * Vector3::new((u as f64 - cx) / fx, y, 1.0);
            let d = f64::from(mm) * 1e-3;
            let p = origin + ray * d;
            if p.z.abs() <= cfg.floor_band_m {
                candidates.push(p);
            }
            seen.push((ray, d, p));
        }
    }
    let floor = find_floor(&candidates, cfg);
    let [bx0, bx1, by0, by1] = self_body;
    let own = |p: &Point3<f64>| (bx0..=bx1).contains(&p.x) && (by0..=by1).contains(&p.y);
    let mut thin_obstacles = Thinning::new(cfg.voxel_m, cfg.max_range_m);
    let mut thin_drops = Thinning::new(cfg.voxel_m, cfg.drop_range_m);
    let mut obstacles = Vec::new();
    let mut drops = Vec::new();
    let origin_height = floor.height(&origin);
    for (ray, d, p) in seen {
        let sigma = cfg.noise_at_1m_m * d * d;
        let h = floor.height(&p);
        let noise_h = 3.0 * sigma * floor.normal.dot(&ray).abs();
        if p.x * p.x + p.y * p.y <= cfg.max_range_m * cfg.max_range_m
            && h >= cfg.min_height_m + noise_h
            && h <= cfg.max_height_m
            && !own(&p)
        {
            if thin_obstacles.first([p.x, p.y]) {
                obstacles.push([p.x, p.y]);
            }
            continue;
        }
        // Where should this ray have met the floor? Lower than a step there: no floor.
        let down = floor.normal.dot(&ray);
        if down >= 0.0 || h >= -(cfg.step_m + noise_h) {
            continue;
        }
        let f = origin + ray * (origin_height / -down);
        if f.x * f.x + f.y * f.y <= cfg.drop_range_m * cfg.drop_range_m
            && !own(&f)
            && thin_drops.first([f.x, f.y])
        {
            drops.push([f.x, f.y]);
        }
    }
    DepthPoints {
        obstacles,
        drops,
        floor,
    }
}

#[cfg(test)]
mod tests {
    use conav_protocol::Intrinsics;

    use super::*;

    /// A synthetic camera 0.8 m up, pitched down 35°, over a floor; `scene(point of the ray
    /// at unit depth, origin) -> depth` gives each pixel's depth.
    fn frame(scene: impl Fn(Point3<f64>, Vector3<f64>) -> Option<f64>) -> DepthImage {
        let mount = Mount {
            x: 0.3,
            y: 0.0,
            z: 0.8,
            pitch: 35f32.to_radians(),
            ..Mount::default()
        };
        let (w, h) = (160u32, 90u32);
        let intrinsics = Intrinsics {
            fx: 56.0,
            fy: 64.0,
            cx: 79.5,
            cy: 44.5,
        };
        let t = base_from_optical(&mount);
        let o = t * Point3::origin();
        let mut depth_mm = Vec::new();
        for v in 0..h {
            for u in 0..w {
                let ray = t.rotation
                    * Vector3::new(
                        (f64::from(u) - 79.5) / 56.0,
                        (f64::from(v) - 44.5) / 64.0,
                        1.0,
                    );
                depth_mm.push(scene(o, ray).map_or(0, |d| (d * 1000.0).round() as u16));
            }
        }
        DepthImage {
            stamp: 0.0,
            width: w,
            height: h,
            intrinsics,
            base_from_camera: mount,
            depth_mm,
        }
    }

    /// Depth to the plane z = `z` along `ray`, if it goes down to it.
    fn to_plane(o: Point3<f64>, ray: Vector3<f64>, z: f64) -> Option<f64> {
        (ray.z < 0.0).then(|| (z - o.z) / ray.z)
    }

    const NO_BODY: [f64; 4] = [0.0; 4];

    #[test]
    fn a_bare_floor_is_found_and_shows_nothing() {
        let img = frame(|o, r| to_plane(o, r, 0.0));
        let out = depth_points(&img, &DepthConfig::default(), NO_BODY);
        assert!(out.floor.found);
        assert!(out.floor.offset.abs() < 0.002, "{:?}", out.floor);
        assert!(out.obstacles.is_empty(), "{:?}", out.obstacles);
        assert!(out.drops.is_empty(), "{:?}", out.drops);
    }

    #[test]
    fn a_low_box_is_an_obstacle_at_its_place() {
        // A 10 cm high box from x = 1.5 to 1.6 m, |y| < 0.3 m: its top and its front face.
        let img = frame(|o, r| {
            let floor = to_plane(o, r, 0.0)?;
            let top = to_plane(o, r, 0.1).filter(|&d| {
                let p = o + r * d;
                (1.5..=1.6).contains(&p.x) && p.y.abs() < 0.3
            });
            let face = (r.x > 0.0).then(|| (1.5 - o.x) / r.x).filter(|&d| {
                let p = o + r * d;
                (0.0..=0.1).contains(&p.z) && p.y.abs() < 0.3
            });
            [Some(floor), top, face]
                .into_iter()
                .flatten()
                .reduce(f64::min)
        });
        let out = depth_points(&img, &DepthConfig::default(), NO_BODY);
        assert!(!out.obstacles.is_empty());
        for p in &out.obstacles {
            assert!((1.45..=1.65).contains(&p[0]) && p[1].abs() < 0.35, "{p:?}");
        }
        assert!(out.drops.is_empty());
    }

    #[test]
    fn missing_floor_beyond_an_edge_is_a_drop_off() {
        // The floor ends at x = 1.2 m; beyond it, a lower floor 0.3 m down.
        let img = frame(|o, r| {
            let d = to_plane(o, r, 0.0)?;
            if (o + r * d).x < 1.2 {
                Some(d)
            } else {
                to_plane(o, r, -0.3)
            }
        });
        // Every pixel: rows this coarse image's are 4 cm apart on the floor there.
        let cfg = DepthConfig {
            columns: u32::MAX,
            ..DepthConfig::default()
        };
        let out = depth_points(&img, &cfg, NO_BODY);
        assert!(out.obstacles.is_empty(), "{:?}", out.obstacles);
        assert!(!out.drops.is_empty());
        let nearest = out.drops.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
        assert!(
            (1.2..1.25).contains(&nearest),
            "the edge is at 1.2 m: {nearest}"
        );
    }

    #[test]
    fn a_damaged_frame_gives_nothing() {
        let mut img = frame(|o, r| to_plane(o, r, 0.0));
        img.depth_mm.pop();
        let out = depth_points(&img, &DepthConfig::default(), NO_BODY);
        assert!(out.obstacles.is_empty() && out.drops.is_empty() && !out.floor.found);
    }
}
