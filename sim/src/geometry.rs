//! World geometry: vertical prisms and cylinders on a floor, under an optional ceiling.
//!
//! Everything in the building is an extrusion of a 2D outline between two heights, so a
//! LiDAR column (one azimuth, sixteen elevations) needs one 2D ray cast: [`World::column`]
//! finds the intervals where the horizontal ray is inside each shape, and every ring then
//! checks where its sloped ray is within the shape's heights. The same outlines answer
//! whether the chair's footprint touches anything.

/// A point or vector in the plane (m).
pub type P2 = [f64; 2];

fn sub(a: P2, b: P2) -> P2 {
    [a[0] - b[0], a[1] - b[1]]
}

fn dot(a: P2, b: P2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn cross(a: P2, b: P2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// The 2D outline of a shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Outline {
    /// A simple polygon (convex or not), vertices in order.
    Polygon(Vec<P2>),
    Circle {
        center: P2,
        radius: f64,
    },
}

impl Outline {
    /// The axis-aligned box around it: (lowest corner, highest corner).
    pub fn bounds(&self) -> (P2, P2) {
        match self {
            Outline::Circle { center, radius } => (
                [center[0] - radius, center[1] - radius],
                [center[0] + radius, center[1] + radius],
            ),
            Outline::Polygon(pts) => {
                pts.iter()
                    .fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(l, h), p| {
                        (
                            [l[0].min(p[0]), l[1].min(p[1])],
                            [h[0].max(p[0]), h[1].max(p[1])],
                        )
                    })
            }
        }
    }

    /// True when `p` lies inside (even-odd rule for polygons).
    pub fn contains(&self, p: P2) -> bool {
        match self {
            Outline::Circle { center, radius } => {
                let d = sub(p, *center);
                dot(d, d) <= radius * radius
            }
            Outline::Polygon(pts) => point_in_polygon(p, pts),
        }
    }
}

/// The first pair of edges of a closed polygon that cross each other (not at a shared
/// vertex): a polygon that is not simple. Edges that only touch or overlap along a line,
/// as in a "keyhole" outline of a room's walls, do not count.
pub fn self_crossing(pts: &[P2]) -> Option<(usize, usize)> {
    let n = pts.len();
    let orient = |p: P2, q: P2, r: P2| cross(sub(q, p), sub(r, p));
    for i in 0..n {
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue; // neighbours through the closing edge
            }
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            let (c, d) = (pts[j], pts[(j + 1) % n]);
            let (d1, d2) = (orient(c, d, a), orient(c, d, b));
            let (d3, d4) = (orient(a, b, c), orient(a, b, d));
            if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
                return Some((i, j));
            }
        }
    }
    None
}

/// One solid: an outline extruded from `z_min` to `z_max` (m above the floor).
#[derive(Debug, Clone, PartialEq)]
pub struct Solid {
    /// The scenario object this solid belongs to (a whiteboard is several solids).
    pub object: usize,
    pub outline: Outline,
    pub z_min: f64,
    pub z_max: f64,
    /// LiDAR return intensity, 0–255.
    pub reflectivity: u8,
    bound_center: P2,
    bound_radius: f64,
}

impl Solid {
    pub fn new(object: usize, outline: Outline, z_min: f64, z_max: f64, reflectivity: u8) -> Self {
        let (bound_center, bound_radius) = match &outline {
            Outline::Circle { center, radius } => (*center, *radius),
            Outline::Polygon(pts) => {
                let n = pts.len().max(1) as f64;
                let c = [
                    pts.iter().map(|p| p[0]).sum::<f64>() / n,
                    pts.iter().map(|p| p[1]).sum::<f64>() / n,
                ];
                let r = pts
                    .iter()
                    .map(|p| dot(sub(*p, c), sub(*p, c)).sqrt())
                    .fold(0.0, f64::max);
                (c, r)
            }
        };
        Self {
            object,
            outline,
            z_min,
            z_max,
            reflectivity,
            bound_center,
            bound_radius,
        }
    }

    /// A `length × width` rectangle centred at `center`, its length along `yaw`.
    pub fn rectangle(center: P2, length: f64, width: f64, yaw: f64) -> Outline {
        Outline::Polygon(
            Rect::new(center, yaw, 0.5 * length, 0.5 * width)
                .corners()
                .to_vec(),
        )
    }

    /// Appends to `out` the parameter intervals (t_in, t_out), t ≥ 0, along the ray
    /// `origin + t·dir` (`dir` of unit length) that lie inside the outline.
    pub fn ray_intervals(&self, origin: P2, dir: P2, out: &mut Vec<(f64, f64)>) {
        let w = sub(self.bound_center, origin);
        let tc = dot(w, dir);
        let d2 = dot(w, w) - tc * tc;
        let r = self.bound_radius;
        if d2 > r * r || tc < -r {
            return;
        }
        match &self.outline {
            Outline::Circle { radius, .. } => {
                let half = (radius * radius - d2).max(0.0).sqrt();
                let (t0, t1) = (tc - half, tc + half);
                if t1 > 0.0 {
                    out.push((t0.max(0.0), t1));
                }
            }
            Outline::Polygon(pts) => {
                let mut ts = [0.0f64; 16];
                let mut n = 0;
                let mut spill = Vec::new();
                for (i, a) in pts.iter().enumerate() {
                    let b = pts[(i + 1) % pts.len()];
                    // An edge crosses the ray's line when its ends lie on different sides,
                    // one side taken as closed: a ray through a vertex then counts the two
                    // edges that meet there once if it passes through the outline and twice
                    // or never if it only grazes the corner, so the parity stays right.
                    let (ao, bo) = (sub(*a, origin), sub(b, origin));
                    if (cross(dir, ao) >= 0.0) == (cross(dir, bo) >= 0.0) {
                        continue;
                    }
                    let e = sub(b, *a);
                    let denom = cross(dir, e);
                    if denom.abs() < 1e-12 {
                        continue;
                    }
                    let t = cross(ao, e) / denom;
                    if t > 0.0 {
                        if n < ts.len() {
                            ts[n] = t;
                            n += 1;
                        } else {
                            spill.push(t);
                        }
                    }
                }
                let mut all: Vec<f64>;
                let crossings: &mut [f64] = if spill.is_empty() {
                    &mut ts[..n]
                } else {
                    all = ts[..n].to_vec();
                    all.extend(spill);
                    &mut all
                };
                crossings.sort_by(f64::total_cmp);
                // An odd number of crossings: the origin is inside.
                let mut prev = if crossings.len() % 2 == 1 {
                    Some(0.0)
                } else {
                    None
                };
                for &t in crossings.iter() {
                    match prev.take() {
                        Some(t0) => out.push((t0, t)),
                        None => prev = Some(t),
                    }
                }
            }
        }
    }

    /// True when the outline overlaps the rectangle (touching counts).
    pub fn overlaps(&self, rect: &Rect) -> bool {
        let rc = rect.center;
        let w = sub(self.bound_center, rc);
        let reach = self.bound_radius + rect.half_diagonal();
        if dot(w, w) > reach * reach {
            return false;
        }
        match &self.outline {
            Outline::Circle { center, radius } => {
                let local = rect.local_of(*center);
                let closest = [
                    local[0].clamp(-rect.half_length, rect.half_length),
                    local[1].clamp(-rect.half_width, rect.half_width),
                ];
                let d = sub(local, closest);
                dot(d, d) <= radius * radius
            }
            Outline::Polygon(pts) => {
                let corners = rect.corners();
                let edges_cross = (0..pts.len()).any(|i| {
                    let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
                    (0..4).any(|j| segments_intersect(a, b, corners[j], corners[(j + 1) % 4]))
                });
                edges_cross
                    || pts.first().is_some_and(|p| rect.contains(*p))
                    || point_in_polygon(rc, pts)
            }
        }
    }
}

fn segments_intersect(a: P2, b: P2, c: P2, d: P2) -> bool {
    let orient = |p: P2, q: P2, r: P2| cross(sub(q, p), sub(r, p));
    let (d1, d2) = (orient(c, d, a), orient(c, d, b));
    let (d3, d4) = (orient(a, b, c), orient(a, b, d));
    d1 * d2 <= 0.0 && d3 * d4 <= 0.0 && !(d1 == 0.0 && d2 == 0.0 && d3 == 0.0 && d4 == 0.0)
}

/// Even-odd rule.
pub fn point_in_polygon(p: P2, pts: &[P2]) -> bool {
    let mut inside = false;
    for i in 0..pts.len() {
        let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// An oriented rectangle: the chair's footprint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub center: P2,
    pub yaw: f64,
    pub half_length: f64,
    pub half_width: f64,
}

impl Rect {
    pub fn new(center: P2, yaw: f64, half_length: f64, half_width: f64) -> Self {
        Self {
            center,
            yaw,
            half_length,
            half_width,
        }
    }

    pub fn grown(&self, margin: f64) -> Self {
        Self::new(
            self.center,
            self.yaw,
            self.half_length + margin,
            self.half_width + margin,
        )
    }

    fn half_diagonal(&self) -> f64 {
        self.half_length.hypot(self.half_width)
    }

    fn local_of(&self, p: P2) -> P2 {
        let (s, c) = self.yaw.sin_cos();
        let d = sub(p, self.center);
        [c * d[0] + s * d[1], -s * d[0] + c * d[1]]
    }

    pub fn contains(&self, p: P2) -> bool {
        let l = self.local_of(p);
        l[0].abs() <= self.half_length && l[1].abs() <= self.half_width
    }

    pub fn corners(&self) -> [P2; 4] {
        let (s, c) = self.yaw.sin_cos();
        let at = |lx: f64, ly: f64| {
            [
                self.center[0] + c * lx - s * ly,
                self.center[1] + s * lx + c * ly,
            ]
        };
        let (l, w) = (self.half_length, self.half_width);
        [at(l, w), at(-l, w), at(-l, -w), at(l, -w)]
    }
}

/// A ray's hit: horizontal distance travelled and what it struck.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub horizontal_m: f64,
    pub reflectivity: u8,
}

/// Floor reflectivity (grey linoleum) and ceiling's (white tiles).
const FLOOR_REFLECTIVITY: u8 = 40;
const CEILING_REFLECTIVITY: u8 = 90;

/// The static building plus whatever moves with the sensor (the chair's own body).
#[derive(Debug, Clone, Default)]
pub struct World {
    pub solids: Vec<Solid>,
    pub floor: bool,
    pub ceiling_m: Option<f64>,
    /// Drop-offs: regions with no floor (a stair head, a kerb, a platform edge), each as a
    /// solid of empty space from `z_min` (the lower floor, below 0) up to the floor (0).
    pub drops: Vec<Solid>,
}

/// The shape intervals crossed by one horizontal ray, reused across the rings of a column.
#[derive(Debug, Default)]
pub struct Column {
    pub(crate) spans: Vec<(f64, f64, f64, f64, u8)>,
    /// Where the ray is over a drop-off: (t_in, t_out, lower floor's height).
    drops: Vec<(f64, f64, f64)>,
    scratch: Vec<(f64, f64)>,
    pub(crate) marks: Marks,
}

impl Column {
    pub(crate) fn push(&mut self, s: &Solid, origin: P2, dir: P2) {
        self.scratch.clear();
        s.ray_intervals(origin, dir, &mut self.scratch);
        for &(a, b) in &self.scratch {
            self.spans.push((a, b, s.z_min, s.z_max, s.reflectivity));
        }
    }
}

/// Which solids a walk has visited already (a solid spans several cells).
#[derive(Debug, Default, Clone)]
pub struct Marks {
    stamp: Vec<u32>,
    now: u32,
}

impl Marks {
    /// Starts a new walk over `n` solids.
    pub(crate) fn begin(&mut self, n: usize) {
        if self.stamp.len() != n || self.now == u32::MAX {
            self.stamp.clear();
            self.stamp.resize(n, 0);
            self.now = 0;
        }
        self.now += 1;
    }

    /// True the first time solid `i` is met in this walk.
    pub(crate) fn first(&mut self, i: usize) -> bool {
        let seen = self.stamp[i] == self.now;
        self.stamp[i] = self.now;
        !seen
    }
}

/// The beams one column serves: they leave the column's axis between two heights, rise
/// between two slopes, and end at a horizontal distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fan {
    /// The lowest and highest height a beam leaves from (m).
    pub z0: [f64; 2],
    /// The lowest and highest slope (rise per horizontal metre).
    pub tan: [f64; 2],
    pub max_horizontal_m: f64,
}

impl Fan {
    /// The lowest and highest of the beams at horizontal distance `t`.
    pub(crate) fn heights(&self, t: f64) -> (f64, f64) {
        (self.z0[0] + t * self.tan[0], self.z0[1] + t * self.tan[1])
    }
}

impl World {
    /// The part of the world a sensor at `origin` can meet within `range_m` (horizontally):
    /// the solids and drop-offs whose bounds come that near, floor and ceiling as they are.
    pub fn within(&self, origin: P2, range_m: f64) -> World {
        let near = |s: &&Solid| {
            let d = sub(s.bound_center, origin);
            dot(d, d).sqrt() <= range_m + s.bound_radius
        };
        World {
            solids: self.solids.iter().filter(near).cloned().collect(),
            floor: self.floor,
            ceiling_m: self.ceiling_m,
            drops: self.drops.iter().filter(near).cloned().collect(),
        }
    }

    /// Collects, for the horizontal ray from `origin` along `dir`, every span inside a
    /// solid (t_in, t_out, z_min, z_max, reflectivity). `extra` solids are cast too.
    pub fn column(&self, origin: P2, dir: P2, extra: &[Solid], col: &mut Column) {
        col.spans.clear();
        for s in self.solids.iter().chain(extra) {
            col.push(s, origin, dir);
        }
        self.column_drops(origin, dir, col);
    }

    pub(crate) fn column_drops(&self, origin: P2, dir: P2, col: &mut Column) {
        col.drops.clear();
        for d in &self.drops {
            col.scratch.clear();
            d.ray_intervals(origin, dir, &mut col.scratch);
            for &(a, b) in &col.scratch {
                col.drops.push((a, b, d.z_min));
            }
        }
    }

    /// The first hit of the ray that leaves height `z0` with slope `tan_elev`
    /// (rise per horizontal metre) along a column, within `max_horizontal_m`.
    pub fn first_hit(
        &self,
        col: &Column,
        z0: f64,
        tan_elev: f64,
        max_horizontal_m: f64,
    ) -> Option<Hit> {
        let mut best = Hit {
            horizontal_m: max_horizontal_m,
            reflectivity: 0,
        };
        let mut found = false;
        let mut consider = |t: f64, refl: u8| {
            if t >= 0.0 && t < best.horizontal_m {
                best = Hit {
                    horizontal_m: t,
                    reflectivity: refl,
                };
                found = true;
            }
        };
        if self.floor && tan_elev < 0.0 {
            // Over a drop-off the ray goes on down: to the lower floor, or to the far side
            // of the hole if it leaves the hole first.
            let t_floor = -z0 / tan_elev;
            match col
                .drops
                .iter()
                .find(|&&(a, b, _)| (a..=b).contains(&t_floor))
            {
                Some(&(_, b, z_low)) => {
                    consider(((z_low - z0) / tan_elev).min(b), FLOOR_REFLECTIVITY)
                }
                None => consider(t_floor, FLOOR_REFLECTIVITY),
            }
        }
        if let Some(zc) = self.ceiling_m {
            if tan_elev > 0.0 {
                consider((zc - z0) / tan_elev, CEILING_REFLECTIVITY);
            }
        }
        for &(t_in, t_out, z_min, z_max, refl) in &col.spans {
            // Where along the ray is the height within [z_min, z_max]?
            let (lo, hi) = if tan_elev == 0.0 {
                if (z_min..=z_max).contains(&z0) {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    continue;
                }
            } else {
                let a = (z_min - z0) / tan_elev;
                let b = (z_max - z0) / tan_elev;
                (a.min(b), a.max(b))
            };
            let start = t_in.max(lo);
            if start <= t_out.min(hi) {
                consider(start, refl);
            }
        }
        found.then_some(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall_at_x(x: f64) -> Solid {
        // A 0.2 m thick wall whose near face is at `x`, 2.5 m tall, 20 m long.
        Solid::new(
            0,
            Solid::rectangle([x + 0.1, 0.0], 0.2, 20.0, 0.0),
            0.0,
            2.5,
            100,
        )
    }

    #[test]
    fn horizontal_ray_hits_the_near_face() {
        let world = World {
            solids: vec![wall_at_x(5.0)],
            floor: true,
            ceiling_m: None,
            drops: Vec::new(),
        };
        let mut col = Column::default();
        world.column([0.0, 0.0], [1.0, 0.0], &[], &mut col);
        let hit = world.first_hit(&col, 0.9, 0.0, 100.0).unwrap();
        assert!((hit.horizontal_m - 5.0).abs() < 1e-12);
        // At 30° off the normal the distance is 5 / cos 30°.
        let a: f64 = 30f64.to_radians();
        world.column([0.0, 0.0], [a.cos(), a.sin()], &[], &mut col);
        let hit = world.first_hit(&col, 0.9, 0.0, 100.0).unwrap();
        assert!((hit.horizontal_m - 5.0 / a.cos()).abs() < 1e-9);
    }

    #[test]
    fn sloped_rays_hit_floor_ceiling_or_pass_over() {
        let low = Solid::new(
            0,
            Solid::rectangle([3.0, 0.0], 1.0, 1.0, 0.0),
            0.0,
            0.5,
            100,
        );
        let world = World {
            solids: vec![low, wall_at_x(10.0)],
            floor: true,
            ceiling_m: Some(2.7),
            drops: Vec::new(),
        };
        let mut col = Column::default();
        world.column([0.0, 0.0], [1.0, 0.0], &[], &mut col);
        let z0 = 0.9;
        // −15°: at the box's near side (2.5 m) the ray is 0.23 m high: it hits the side.
        let t15 = 15f64.to_radians().tan();
        let hit = world.first_hit(&col, z0, -t15, 100.0).unwrap();
        assert!((hit.horizontal_m - 2.5).abs() < 1e-9, "{hit:?}");
        // −5°: 0.68 m high at the box's near side, 0.59 m at its far side: over the lid;
        // the floor would be at 10.3 m, the wall at 10 m comes first.
        let t5 = 5f64.to_radians().tan();
        let hit = world.first_hit(&col, z0, -t5, 100.0).unwrap();
        assert!((hit.horizontal_m - 10.0).abs() < 1e-9, "{hit:?}");
        // −9°: 0.504 m high at the near side, below 0.5 m inside: it enters through the lid.
        let t9 = 9f64.to_radians().tan();
        let hit = world.first_hit(&col, z0, -t9, 100.0).unwrap();
        assert!((hit.horizontal_m - 0.4 / t9).abs() < 1e-9, "{hit:?}");
        // +15°: the ceiling at 1.8 / tan 15° = 6.72 m, before the wall.
        let hit = world.first_hit(&col, z0, t15, 100.0).unwrap();
        assert!((hit.horizontal_m - 1.8 / t15).abs() < 1e-9, "{hit:?}");
    }

    #[test]
    fn a_ray_through_a_corner_enters_only_what_it_crosses() {
        let square = Solid::new(0, Solid::rectangle([3.0, 3.0], 2.0, 2.0, 0.0), 0.0, 1.0, 1);
        let diagonal = [std::f64::consts::FRAC_1_SQRT_2; 2];
        let mut out = Vec::new();
        // The line y = 4 − x from (0, 4) meets the square at its corner (2, 2) alone.
        square.ray_intervals([0.0, 4.0], [diagonal[0], -diagonal[1]], &mut out);
        assert!(out.is_empty(), "a grazed corner is no span: {out:?}");
        // Through the corner (2, 2) and out at (4, 4): one span, not one from the origin.
        square.ray_intervals([0.0, 0.0], diagonal, &mut out);
        assert_eq!(out.len(), 1, "{out:?}");
        let (t0, t1) = out[0];
        assert!(
            (t0 - 8f64.sqrt()).abs() < 1e-9 && (t1 - 32f64.sqrt()).abs() < 1e-9,
            "{out:?}"
        );
    }

    #[test]
    fn ray_from_inside_a_polygon_and_circles() {
        let room = Solid::new(0, Solid::rectangle([0.0, 0.0], 4.0, 4.0, 0.0), 0.0, 1.0, 1);
        let mut out = Vec::new();
        room.ray_intervals([0.0, 0.0], [1.0, 0.0], &mut out);
        assert_eq!(out.len(), 1);
        assert!((out[0].0).abs() < 1e-12 && (out[0].1 - 2.0).abs() < 1e-12);
        let post = Solid::new(
            0,
            Outline::Circle {
                center: [5.0, 0.3],
                radius: 0.5,
            },
            0.0,
            1.0,
            1,
        );
        out.clear();
        post.ray_intervals([0.0, 0.0], [1.0, 0.0], &mut out);
        let expected = 5.0 - (0.25f64 - 0.09).sqrt();
        assert!((out[0].0 - expected).abs() < 1e-12);
        out.clear();
        post.ray_intervals([0.0, 0.0], [-1.0, 0.0], &mut out);
        assert!(out.is_empty(), "behind the origin");
    }

    #[test]
    fn footprint_overlap() {
        let chair = Rect::new([0.0, 0.0], 0.0, 0.435, 0.32);
        let post = |x: f64, y: f64| {
            Solid::new(
                0,
                Outline::Circle {
                    center: [x, y],
                    radius: 0.25,
                },
                0.0,
                1.0,
                1,
            )
        };
        assert!(post(0.68, 0.0).overlaps(&chair));
        assert!(!post(0.69, 0.0).overlaps(&chair));
        assert!(!post(0.6, 0.6).overlaps(&chair), "corner gap");
        let board = |x: f64| Solid::new(0, Solid::rectangle([x, 0.0], 0.03, 1.2, 0.0), 0.0, 1.0, 1);
        assert!(board(0.44).overlaps(&chair));
        assert!(!board(0.46).overlaps(&chair));
        let around = Solid::new(
            0,
            Solid::rectangle([0.0, 0.0], 10.0, 10.0, 0.0),
            0.0,
            1.0,
            1,
        );
        assert!(around.overlaps(&chair), "chair inside a polygon");
    }
}
