//! Scenarios: the building, the chair's start and the named destinations, as TOML files.
//!
//! The format is documented in docs/scenarios.md. [`resolve`] takes a built-in name
//! (`corridor`) or a path. Every problem is reported with the file, the line and the
//! field: a typo in a scenario is a clear message, never a silently empty room.

use std::path::Path;

use conav_protocol::{Place, Pose2};
use serde::Deserialize;
use thiserror::Error;
use toml::Spanned;

use crate::geometry::{self_crossing, Outline, Solid, World, P2};
use crate::walkers::WalkerSpec;

/// Scenarios shipped with the simulator, by name.
pub const BUILTIN: &[(&str, &str)] = &[
    ("corridor", include_str!("../scenarios/corridor.toml")),
    ("ring", include_str!("../scenarios/ring.toml")),
    ("lhall", include_str!("../scenarios/lhall.toml")),
];

/// Whiteboard on legs: board 1.2 m × 0.9 m from 0.85 m to 1.75 m (bottom tray at
/// 0.8 m), two 4 cm square legs at its ends, and two 0.6 m feet on castors across it.
const BOARD_THICKNESS_M: f64 = 0.03;
const BOARD_Z: [f64; 2] = [0.8, 1.75];
const LEG_SIDE_M: f64 = 0.04;
const FOOT_LENGTH_M: f64 = 0.6;
const FOOT_WIDTH_M: f64 = 0.05;
const FOOT_HEIGHT_M: f64 = 0.1;

#[derive(Debug, Error)]
pub enum ScenarioError {
    #[error("{path}: cannot read the scenario: {detail}")]
    Io { path: String, detail: String },
    #[error("{source_name}: {message}")]
    Parse {
        source_name: String,
        message: String,
    },
    #[error("{source_name}:{line}: field `{field}`: {problem}")]
    Invalid {
        source_name: String,
        line: usize,
        field: String,
        problem: String,
    },
    #[error("unknown scenario {0:?}: give a built-in name ({names}) or the path of a .toml file", names = builtin_names())]
    Unknown(String),
    /// A floor plan's world, or a start or place on it, that cannot be.
    #[error("{source_name}: {what}: {problem}")]
    FloorPlan {
        source_name: String,
        what: String,
        problem: String,
    },
}

/// The world may span at most this on each axis (m): a campus building or an airport's
/// terminal floor. At 5 cm its map is up to 100 M cells; docs/scenarios.md gives the
/// memory that takes.
pub const MAX_EXTENT_M: f64 = 500.0;

/// The object kind of a drop-off: entering one is a fall.
pub const DROP_OFF: &str = "drop-off";

/// Solids lower than this can stand where the chair is (m): a start or a destination
/// inside one is refused. (The chair with its rider, as the simulator models it.)
const CHAIR_HEIGHT_M: f64 = 1.35;

fn builtin_names() -> String {
    BUILTIN
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    world: WorldSpec,
    chair: ChairSpec,
    #[serde(default, rename = "destination")]
    destinations: Vec<Spanned<DestinationSpec>>,
    training_area: Option<Spanned<AreaSpec>>,
    #[serde(default, rename = "obstacle")]
    obstacles: Vec<Spanned<ObstacleSpec>>,
    /// Obstacles (by name) that were not there when the building was surveyed: the robot's
    /// surveyed map lacks them, as it would lack a board wheeled in since.
    #[serde(default)]
    moved_in: Vec<String>,
    /// People who walk (docs/scenarios.md).
    #[serde(default, rename = "walker")]
    walkers: Vec<Spanned<WalkerFileSpec>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WalkerFileSpec {
    name: Option<String>,
    path: Vec<P2>,
    #[serde(default = "walking_speed")]
    speed_mps: f64,
    #[serde(default)]
    start_s: f64,
    #[serde(default = "body_radius")]
    radius_m: f64,
    #[serde(default = "body_height")]
    height_m: f64,
}

fn walking_speed() -> f64 {
    1.2
}

fn body_radius() -> f64 {
    0.25
}

fn body_height() -> f64 {
    1.75
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldSpec {
    #[serde(default = "yes")]
    floor: bool,
    ceiling_m: Option<f64>,
}

impl Default for WorldSpec {
    fn default() -> Self {
        Self {
            floor: true,
            ceiling_m: None,
        }
    }
}

fn yes() -> bool {
    true
}

#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct PoseSpec {
    x: f64,
    y: f64,
    #[serde(default)]
    theta: f64,
}

impl PoseSpec {
    fn pose(&self) -> Pose2 {
        Pose2::new(self.x, self.y, self.theta)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChairSpec {
    start: Spanned<PoseSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DestinationSpec {
    name: String,
    pose: PoseSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AreaSpec {
    min: P2,
    max: P2,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum ObstacleSpec {
    Box {
        name: Option<String>,
        center: P2,
        size: P2,
        #[serde(default)]
        yaw: f64,
        z: [f64; 2],
    },
    Cylinder {
        name: Option<String>,
        center: P2,
        radius: f64,
        z: [f64; 2],
    },
    Polygon {
        name: Option<String>,
        points: Vec<P2>,
        z: [f64; 2],
    },
    Whiteboard {
        name: Option<String>,
        center: P2,
        #[serde(default)]
        yaw: f64,
        #[serde(default = "board_width")]
        width: f64,
    },
    /// A region with no floor: a stair head, a kerb, a platform edge. `depth` is how far
    /// below the floor the lower level lies (m).
    #[serde(rename = "drop_off")]
    DropOff {
        name: Option<String>,
        points: Vec<P2>,
        depth: f64,
    },
}

fn board_width() -> f64 {
    1.2
}

/// A rectangle on the floor, e.g. the training area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Area {
    pub min: P2,
    pub max: P2,
}

impl Area {
    pub fn contains(&self, p: P2) -> bool {
        (self.min[0]..=self.max[0]).contains(&p[0]) && (self.min[1]..=self.max[1]).contains(&p[1])
    }
}

/// A named thing in the scenario, for messages (collisions name what was touched).
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    pub name: String,
    pub kind: &'static str,
}

/// A parsed and checked scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    /// Where it came from: a path, or `built-in <name>`.
    pub source: String,
    pub world: World,
    pub objects: Vec<Object>,
    pub start: Pose2,
    pub destinations: Vec<Place>,
    pub training_area: Option<Area>,
    /// Objects (indices into `objects`) moved in since the building was surveyed.
    pub moved_in: Vec<usize>,
    /// People who walk; not part of the building, so never surveyed.
    pub walkers: Vec<WalkerSpec>,
}

impl Scenario {
    /// The building as it was surveyed: without what was moved in since (the same objects,
    /// so their indices hold).
    pub fn as_surveyed(&self) -> Scenario {
        let mut out = self.clone();
        let moved = |s: &Solid| self.moved_in.contains(&s.object);
        out.world.solids.retain(|s| !moved(s));
        out.world.drops.retain(|s| !moved(s));
        out.moved_in.clear();
        out.walkers.clear();
        out
    }

    pub fn destination(&self, name: &str) -> Option<Pose2> {
        (self.destinations.iter())
            .find(|d| d.name == name)
            .map(|d| d.pose)
    }
}

/// A built-in scenario by name, or a scenario file by path.
pub fn resolve(name_or_path: &str) -> Result<Scenario, ScenarioError> {
    if let Some((name, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
        return parse(text, &format!("built-in {name}"));
    }
    let path = Path::new(name_or_path);
    if path.exists() || name_or_path.ends_with(".toml") || name_or_path.contains('/') {
        return load(path);
    }
    Err(ScenarioError::Unknown(name_or_path.to_owned()))
}

/// Reads and parses a scenario file.
pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
        path: path.display().to_string(),
        detail: e.to_string(),
    })?;
    parse(&text, &path.display().to_string())
}

/// Parses scenario text; `source_name` names it in errors.
/// A places file: `[[destination]]` tables (`name`, `pose = { x, y, theta }`) as a
/// scenario lists them, for a floor plan or a map that has none of its own.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlacesSpec {
    #[serde(default, rename = "destination")]
    destinations: Vec<Spanned<DestinationSpec>>,
}

/// Reads a places file (its name in errors: `source_name`).
pub fn parse_places(text: &str, source_name: &str) -> Result<Vec<Place>, ScenarioError> {
    let spec: PlacesSpec = toml::from_str(text).map_err(|e| ScenarioError::Parse {
        source_name: source_name.to_owned(),
        message: e.to_string().trim_end().to_owned(),
    })?;
    let check = Check { text, source_name };
    check.places(&spec.destinations, &World::default(), &[])
}

pub fn parse(text: &str, source_name: &str) -> Result<Scenario, ScenarioError> {
    let spec: FileSpec = toml::from_str(text).map_err(|e| ScenarioError::Parse {
        source_name: source_name.to_owned(),
        message: e.to_string().trim_end().to_owned(),
    })?;
    let check = Check { text, source_name };
    let mut world = World {
        solids: Vec::new(),
        floor: spec.world.floor,
        ceiling_m: check.ceiling(spec.world.ceiling_m)?,
        drops: Vec::new(),
    };
    let mut objects: Vec<Object> = Vec::new();
    let mut extent = Extent::default();
    for (i, ob) in spec.obstacles.iter().enumerate() {
        let object = check.obstacle(i, objects.len(), ob, &mut world)?;
        check.extent(&mut extent, objects.len(), ob, &object, &world)?;
        objects.push(object);
    }
    let start = check.start(&spec.chair.start, &world, &objects)?;
    let destinations = check.destinations(&spec.destinations, &world, &objects)?;
    let training_area = (spec.training_area.as_ref())
        .map(|a| check.area(a))
        .transpose()?;
    let moved_in = check.moved_in(&spec.moved_in, &objects)?;
    let walkers = (spec.walkers.iter().enumerate())
        .map(|(i, w)| check.walker(i, w))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Scenario {
        name: spec.name,
        description: spec.description,
        source: source_name.to_owned(),
        world,
        objects,
        start,
        destinations,
        training_area,
        moved_in,
        walkers,
    })
}

/// The text being parsed, for errors that name its file, line and field.
struct Check<'a> {
    text: &'a str,
    source_name: &'a str,
}

/// The world's bounds so far.
struct Extent {
    lo: P2,
    hi: P2,
}

impl Default for Extent {
    fn default() -> Self {
        Self {
            lo: [f64::INFINITY; 2],
            hi: [f64::NEG_INFINITY; 2],
        }
    }
}

type Span = std::ops::Range<usize>;

impl Check<'_> {
    fn invalid(&self, span: &Span, field: &str, problem: String) -> ScenarioError {
        let line = (self.text.get(..span.start)).map_or(1, |t| t.matches('\n').count() + 1);
        self.at_line(line, field, problem)
    }

    fn at_line(&self, line: usize, field: &str, problem: String) -> ScenarioError {
        ScenarioError::Invalid {
            source_name: self.source_name.to_owned(),
            line,
            field: field.to_owned(),
            problem,
        }
    }

    fn finite(&self, span: &Span, field: &str, vals: &[f64]) -> Result<(), ScenarioError> {
        if vals.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(self.invalid(span, field, "must be finite numbers".into()))
        }
    }

    fn positive(&self, span: &Span, field: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(span, field, format!("must be > 0, got {v}")))
        }
    }

    fn heights(&self, span: &Span, z: [f64; 2]) -> Result<(), ScenarioError> {
        self.finite(span, "z", &z)?;
        if z[0] < z[1] && z[0] >= 0.0 {
            Ok(())
        } else {
            Err(self.invalid(span, "z", format!("needs 0 <= bottom < top, got {z:?}")))
        }
    }

    fn polygon(&self, span: &Span, points: &[P2]) -> Result<(), ScenarioError> {
        if points.len() < 3 {
            let problem = format!("needs at least 3 points, got {}", points.len());
            return Err(self.invalid(span, "points", problem));
        }
        let flat: Vec<f64> = points.iter().flatten().copied().collect();
        self.finite(span, "points", &flat)?;
        match self_crossing(points) {
            Some((a, b)) => Err(self.invalid(
                span,
                "points",
                format!(
                    "the polygon crosses itself (edge {} from point {} and edge {} from \
                     point {}); give a simple polygon, its points in order",
                    a + 1,
                    a + 1,
                    b + 1,
                    b + 1
                ),
            )),
            None => Ok(()),
        }
    }

    /// The `i`th walker, checked.
    fn walker(&self, i: usize, w: &Spanned<WalkerFileSpec>) -> Result<WalkerSpec, ScenarioError> {
        let span = w.span();
        let spec = w.get_ref();
        if spec.path.is_empty() {
            return Err(self.invalid(&span, "path", "needs at least 1 point".into()));
        }
        let flat: Vec<f64> = spec.path.iter().flatten().copied().collect();
        self.finite(&span, "path", &flat)?;
        if flat.iter().any(|v| v.abs() > MAX_EXTENT_M) {
            let problem = format!("points must lie within ±{MAX_EXTENT_M} m");
            return Err(self.invalid(&span, "path", problem));
        }
        for (field, v, top) in [
            ("speed_mps", spec.speed_mps, 3.0),
            ("radius_m", spec.radius_m, 1.0),
            ("height_m", spec.height_m, 3.0),
        ] {
            self.positive(&span, field, v)?;
            if v > top {
                return Err(self.invalid(&span, field, format!("must be <= {top}, got {v}")));
            }
        }
        if !(spec.start_s.is_finite() && spec.start_s >= 0.0) {
            let problem = format!("must be >= 0, got {}", spec.start_s);
            return Err(self.invalid(&span, "start_s", problem));
        }
        Ok(WalkerSpec {
            name: (spec.name.clone()).unwrap_or_else(|| format!("walker #{}", i + 1)),
            path: spec.path.clone(),
            speed_mps: spec.speed_mps,
            start_s: spec.start_s,
            radius_m: spec.radius_m,
            height_m: spec.height_m,
        })
    }

    fn ceiling(&self, ceiling_m: Option<f64>) -> Result<Option<f64>, ScenarioError> {
        match ceiling_m {
            Some(c) if !(c.is_finite() && c > 0.0) => Err(self.at_line(
                line_of_key(self.text, "ceiling_m"),
                "world.ceiling_m",
                format!("must be > 0, got {c}"),
            )),
            _ => Ok(ceiling_m),
        }
    }

    /// The `i`th obstacle, checked, its solids (object `id`) added to `world`.
    fn obstacle(
        &self,
        i: usize,
        id: usize,
        ob: &Spanned<ObstacleSpec>,
        world: &mut World,
    ) -> Result<Object, ScenarioError> {
        let span = ob.span();
        let label = |name: &Option<String>, kind: &str| {
            name.clone().unwrap_or_else(|| format!("{kind} #{}", i + 1))
        };
        let (name, kind) = match ob.get_ref() {
            ObstacleSpec::Box {
                name,
                center,
                size,
                yaw,
                z,
            } => {
                self.finite(&span, "center", center)?;
                self.finite(&span, "yaw", &[*yaw])?;
                self.positive(&span, "size", size[0].min(size[1]))?;
                self.heights(&span, *z)?;
                let outline = Solid::rectangle(*center, size[0], size[1], *yaw);
                world.solids.push(Solid::new(id, outline, z[0], z[1], 120));
                (label(name, "box"), "box")
            }
            ObstacleSpec::Cylinder {
                name,
                center,
                radius,
                z,
            } => {
                self.finite(&span, "center", center)?;
                self.positive(&span, "radius", *radius)?;
                self.heights(&span, *z)?;
                let outline = Outline::Circle {
                    center: *center,
                    radius: *radius,
                };
                world.solids.push(Solid::new(id, outline, z[0], z[1], 150));
                (label(name, "cylinder"), "cylinder")
            }
            ObstacleSpec::Polygon { name, points, z } => {
                self.polygon(&span, points)?;
                self.heights(&span, *z)?;
                let outline = Outline::Polygon(points.clone());
                world.solids.push(Solid::new(id, outline, z[0], z[1], 120));
                (label(name, "polygon"), "polygon")
            }
            ObstacleSpec::DropOff {
                name,
                points,
                depth,
            } => {
                self.polygon(&span, points)?;
                self.positive(&span, "depth", *depth)?;
                let outline = Outline::Polygon(points.clone());
                world.drops.push(Solid::new(id, outline, -depth, 0.0, 40));
                (label(name, "drop-off"), DROP_OFF)
            }
            ObstacleSpec::Whiteboard {
                name,
                center,
                yaw,
                width,
            } => {
                self.finite(&span, "center", center)?;
                self.finite(&span, "yaw", &[*yaw])?;
                self.positive(&span, "width", *width)?;
                world.solids.extend(whiteboard(id, *center, *yaw, *width));
                (label(name, "whiteboard"), "whiteboard")
            }
        };
        Ok(Object { name, kind })
    }

    /// Grows `extent` by object `id` (`ob`, `object`); the world must stay small enough for
    /// its 5 cm map (and for the sensors' rays).
    fn extent(
        &self,
        extent: &mut Extent,
        id: usize,
        ob: &Spanned<ObstacleSpec>,
        object: &Object,
        world: &World,
    ) -> Result<(), ScenarioError> {
        for s in world
            .solids
            .iter()
            .chain(&world.drops)
            .filter(|s| s.object == id)
        {
            let (l, h) = s.outline.bounds();
            extent.lo = [extent.lo[0].min(l[0]), extent.lo[1].min(l[1])];
            extent.hi = [extent.hi[0].max(h[0]), extent.hi[1].max(h[1])];
        }
        let span_m = [extent.hi[0] - extent.lo[0], extent.hi[1] - extent.lo[1]];
        if span_m[0] <= MAX_EXTENT_M && span_m[1] <= MAX_EXTENT_M {
            return Ok(());
        }
        let field = match ob.get_ref() {
            ObstacleSpec::Box { size, .. } if size[0].max(size[1]) > MAX_EXTENT_M => "size",
            ObstacleSpec::Polygon { .. } | ObstacleSpec::DropOff { .. } => "points",
            _ => "center",
        };
        Err(self.invalid(
            &ob.span(),
            field,
            format!(
                "with {} the world spans {:.0} m × {:.0} m; at most {MAX_EXTENT_M} m on a side",
                object.name, span_m[0], span_m[1]
            ),
        ))
    }

    fn start(
        &self,
        start: &Spanned<PoseSpec>,
        world: &World,
        objects: &[Object],
    ) -> Result<Pose2, ScenarioError> {
        let span = start.span();
        let p = start.get_ref().pose();
        self.finite(&span, "chair.start", &[p.x, p.y, p.theta])?;
        match inside(world, objects, p.x, p.y) {
            Some(obstacle) => Err(self.invalid(
                &span,
                "chair.start",
                format!("the start ({:.2}, {:.2}) is inside {obstacle}", p.x, p.y),
            )),
            None => Ok(p),
        }
    }

    fn destinations(
        &self,
        specs: &[Spanned<DestinationSpec>],
        world: &World,
        objects: &[Object],
    ) -> Result<Vec<Place>, ScenarioError> {
        let out = self.places(specs, world, objects)?;
        for required in ["start", "end"] {
            if !out.iter().any(|o| o.name == required) {
                let problem = format!("a destination named {required:?} is required");
                return Err(self.at_line(1, "destination", problem));
            }
        }
        Ok(out)
    }

    /// Named places, each with finite numbers, outside every solid, named once.
    fn places(
        &self,
        specs: &[Spanned<DestinationSpec>],
        world: &World,
        objects: &[Object],
    ) -> Result<Vec<Place>, ScenarioError> {
        let mut out: Vec<Place> = Vec::new();
        for d in specs {
            let span = d.span();
            let d = d.get_ref();
            let p = d.pose.pose();
            self.finite(&span, "pose", &[p.x, p.y, p.theta])?;
            if let Some(obstacle) = inside(world, objects, p.x, p.y) {
                let problem = format!(
                    "destination {:?} at ({:.2}, {:.2}) is inside {obstacle}",
                    d.name, p.x, p.y
                );
                return Err(self.invalid(&span, "pose", problem));
            }
            if out.iter().any(|o| o.name == d.name) {
                let problem = format!("destination {:?} is defined twice", d.name);
                return Err(self.invalid(&span, "name", problem));
            }
            out.push(Place {
                name: d.name.clone(),
                pose: p,
            });
        }
        Ok(out)
    }

    fn area(&self, a: &Spanned<AreaSpec>) -> Result<Area, ScenarioError> {
        let span = a.span();
        let a = a.get_ref();
        let field = "training_area";
        self.finite(&span, field, &[a.min[0], a.min[1], a.max[0], a.max[1]])?;
        if a.min[0] >= a.max[0] || a.min[1] >= a.max[1] {
            let problem = "min must be below max on both axes".into();
            return Err(self.invalid(&span, field, problem));
        }
        Ok(Area {
            min: a.min,
            max: a.max,
        })
    }

    fn moved_in(&self, names: &[String], objects: &[Object]) -> Result<Vec<usize>, ScenarioError> {
        (names.iter())
            .map(|name| {
                objects.iter().position(|o| o.name == *name).ok_or_else(|| {
                    self.at_line(
                        line_of_key(self.text, "moved_in"),
                        "moved_in",
                        format!("no obstacle is named {name:?}"),
                    )
                })
            })
            .collect()
    }
}

/// What the chair could stand in at (x, y): a solid in its height band, or a drop-off, that
/// holds the point; its name.
/// The name of the object whose solid (one the chair could not stand in) holds (x, y).
pub(crate) fn inside(world: &World, objects: &[Object], x: f64, y: f64) -> Option<String> {
    (world.solids.iter())
        .filter(|s| s.z_min < CHAIR_HEIGHT_M && s.z_max > 0.0)
        .chain(&world.drops)
        .find(|s| s.outline.contains([x, y]))
        .and_then(|s| objects.get(s.object))
        .map(|o| o.name.clone())
}

/// The solids of a whiteboard on legs; `yaw` is the direction along the board's face.
pub fn whiteboard(object: usize, center: P2, yaw: f64, width: f64) -> Vec<Solid> {
    let (s, c) = yaw.sin_cos();
    let along = |d: f64| [center[0] + c * d, center[1] + s * d];
    let end = 0.5 * width - 0.5 * LEG_SIDE_M;
    let mut out = vec![Solid::new(
        object,
        Solid::rectangle(center, width, BOARD_THICKNESS_M, yaw),
        BOARD_Z[0],
        BOARD_Z[1],
        220,
    )];
    for d in [-end, end] {
        out.push(Solid::new(
            object,
            Solid::rectangle(along(d), LEG_SIDE_M, LEG_SIDE_M, yaw),
            0.0,
            BOARD_Z[0],
            160,
        ));
        out.push(Solid::new(
            object,
            Solid::rectangle(along(d), FOOT_WIDTH_M, FOOT_LENGTH_M, yaw),
            0.0,
            FOOT_HEIGHT_M,
            160,
        ));
    }
    out
}

/// The line (from 1) where `key` is first set in `text`, for errors about a whole key; 1
/// when it is not found.
fn line_of_key(text: &str, key: &str) -> usize {
    text.lines()
        .position(|l| l.trim_start().starts_with(key))
        .map_or(1, |p| p + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
name = "room"
[chair]
start = { x = 0.0, y = 0.0 }
[[destination]]
name = "start"
pose = { x = 0.0, y = 0.0 }
[[destination]]
name = "end"
pose = { x = 3.0, y = 0.0 }
"#;

    #[test]
    fn the_corridor_is_the_study_course() {
        let s = resolve("corridor").unwrap();
        let (a, b) = (
            s.destination("start").unwrap(),
            s.destination("end").unwrap(),
        );
        let straight = (b.x - a.x).hypot(b.y - a.y);
        assert!((straight - 25.0).abs() < 1.0, "{straight}");
        assert_eq!(
            s.objects.iter().filter(|o| o.kind == "whiteboard").count(),
            8
        );
        assert_eq!(
            s.objects
                .iter()
                .filter(|o| o.name.contains("manikin"))
                .count(),
            2
        );
        assert!(s.training_area.is_some());
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let text = format!("{MINIMAL}\n[[obstacle]]\nkind = \"cylinder\"\ncenter = [1.0, 1.0]\nradius = -0.2\nz = [0.0, 1.0]\n");
        let err = parse(&text, "room.toml").unwrap_err().to_string();
        assert!(err.starts_with("room.toml:12: field `radius`"), "{err}");

        let text = format!(
            "{MINIMAL}\n[[obstacle]]\nkind = \"box\"\ncenter = [1.0, 1.0]\nsize = [1.0, 1.0]\n"
        );
        let err = parse(&text, "room.toml").unwrap_err().to_string();
        assert!(
            err.contains("room.toml") && err.contains("line 12") && err.contains("`z`"),
            "{err}"
        );

        let text = format!("{MINIMAL}\n[[obstacle]]\nkind = \"cone\"\n");
        let err = parse(&text, "room.toml").unwrap_err().to_string();
        assert!(err.contains("cone") && err.contains("line 13"), "{err}");

        let text = MINIMAL.replace("name = \"end\"", "name = \"finish\"");
        let err = parse(&text, "room.toml").unwrap_err().to_string();
        assert!(err.contains("\"end\" is required"), "{err}");

        let text = MINIMAL.replace(
            "y = 0.0 }\n[[destination]]\nname = \"start\"",
            "y = 0.0, yy = 1 }\n[[destination]]\nname = \"start\"",
        );
        let err = parse(&text, "room.toml").unwrap_err().to_string();
        assert!(err.contains("yy") && err.contains("line 4"), "{err}");
    }

    /// `MINIMAL` with one more obstacle; the error it gives.
    fn refused(obstacle: &str) -> String {
        let text = format!("{MINIMAL}\n[[obstacle]]\n{obstacle}\n");
        parse(&text, "room.toml").unwrap_err().to_string()
    }

    #[test]
    fn walkers_are_read_with_their_defaults_and_refused_with_their_field() {
        let text = format!("{MINIMAL}\n[[walker]]\nname = \"visitor\"\npath = [[2.0, 0.5], [0.0, 0.5]]\nstart_s = 2.0\n");
        let s = parse(&text, "room.toml").unwrap();
        assert_eq!(s.walkers.len(), 1);
        let w = &s.walkers[0];
        assert_eq!(
            (
                w.name.as_str(),
                w.speed_mps,
                w.start_s,
                w.radius_m,
                w.height_m
            ),
            ("visitor", 1.2, 2.0, 0.25, 1.75)
        );
        assert!(
            s.as_surveyed().walkers.is_empty(),
            "surveyed without people"
        );
        for (field, bad) in [
            ("path", "path = []"),
            ("path", "path = [[0.0, 1e9]]"),
            ("speed_mps", "path = [[0.0, 0.5]]\nspeed_mps = 9.0"),
            ("radius_m", "path = [[0.0, 0.5]]\nradius_m = -1.0"),
            ("start_s", "path = [[0.0, 0.5]]\nstart_s = -1.0"),
        ] {
            let text = format!("{MINIMAL}\n[[walker]]\n{bad}\n");
            let err = parse(&text, "room.toml").unwrap_err().to_string();
            assert!(
                err.starts_with(&format!("room.toml:12: field `{field}`")),
                "{bad}: {err}"
            );
        }
    }

    #[test]
    fn a_world_too_large_to_map_is_refused_not_a_crash() {
        let err =
            refused("kind = \"box\"\ncenter = [0.0, 0.0]\nsize = [1e12, 1e12]\nz = [0.0, 1.0]");
        assert!(err.starts_with("room.toml:12: field `size`"), "{err}");
        assert!(err.contains("at most 500 m"), "{err}");
        let err =
            refused("kind = \"box\"\ncenter = [0.0, 0.0]\nsize = [2000.0, 2.0]\nz = [0.0, 1.0]");
        assert!(err.contains("2000 m"), "{err}");
        // Two small boxes far apart are as large a world.
        let text = format!(
            "{MINIMAL}\n[[obstacle]]\nkind = \"cylinder\"\ncenter = [-260.0, 5.0]\nradius = 0.5\nz = [0.0, 1.0]\n\
             [[obstacle]]\nname = \"far post\"\nkind = \"cylinder\"\ncenter = [260.0, 5.0]\nradius = 0.5\nz = [0.0, 1.0]\n"
        );
        let err = parse(&text, "room.toml").unwrap_err().to_string();
        assert!(
            err.starts_with("room.toml:17: field `center`") && err.contains("far post"),
            "{err}"
        );
    }

    #[test]
    fn a_start_or_a_destination_inside_an_obstacle_is_refused_naming_both() {
        let err = refused("name = \"pillar\"\nkind = \"cylinder\"\ncenter = [0.1, 0.0]\nradius = 0.3\nz = [0.0, 2.0]");
        assert!(
            err.contains("chair.start") && err.contains("pillar"),
            "{err}"
        );
        let err = refused("name = \"crate\"\nkind = \"box\"\ncenter = [3.0, 0.0]\nsize = [1.0, 1.0]\nz = [0.0, 0.5]");
        assert!(
            err.starts_with("room.toml:8:") && err.contains("\"end\"") && err.contains("crate"),
            "{err}"
        );
        // Under a board on legs is not inside it: its board hangs above the chair.
        let ok = format!("{MINIMAL}\n[[obstacle]]\nkind = \"box\"\ncenter = [3.0, 0.0]\nsize = [1.0, 1.0]\nz = [1.5, 2.0]\n");
        assert!(parse(&ok, "room.toml").is_ok());
    }

    #[test]
    fn a_self_crossing_polygon_is_refused_and_a_keyhole_room_is_not() {
        let err = refused("kind = \"polygon\"\npoints = [[5.0, 5.0], [7.0, 7.0], [7.0, 5.0], [5.0, 7.0]]\nz = [0.0, 1.0]");
        assert!(
            err.contains("`points`") && err.contains("crosses itself"),
            "{err}"
        );
        let room = "kind = \"polygon\"\npoints = [[-1.0, -1.0], [5.0, -1.0], [5.0, 2.0], [-1.0, 2.0], [-1.0, 1.9], [4.9, 1.9], [4.9, -0.9], [-0.9, -0.9], [-0.9, 1.9], [-1.0, 1.9]]\nz = [0.0, 3.0]";
        let text = format!("{MINIMAL}\n[[obstacle]]\n{room}\n");
        assert!(
            parse(&text, "room.toml").is_ok(),
            "{:?}",
            parse(&text, "room.toml").err()
        );
    }

    #[test]
    fn unknown_names_and_missing_files_are_clear() {
        let err = resolve("hallway").unwrap_err().to_string();
        assert!(err.contains("hallway") && err.contains("corridor"), "{err}");
        let err = resolve("/nonexistent/x.toml").unwrap_err().to_string();
        assert!(err.starts_with("/nonexistent/x.toml: cannot read"), "{err}");
    }

    #[test]
    fn what_was_moved_in_is_not_in_the_surveyed_building() {
        let s = resolve("lhall").unwrap();
        assert_eq!(s.moved_in.len(), 4);
        assert_eq!(s.world.drops.len(), 1, "the stair head");
        let surveyed = s.as_surveyed();
        let boards = |sc: &Scenario| {
            sc.world
                .solids
                .iter()
                .filter(|x| sc.objects[x.object].kind == "whiteboard")
                .count()
        };
        assert_eq!(boards(&s), 15);
        assert_eq!(boards(&surveyed), 0);
        assert_eq!(surveyed.world.drops.len(), 1, "the stairs were there");
        let text = MINIMAL.replace(
            "name = \"room\"",
            "name = \"room\"\nmoved_in = [\"nothing\"]",
        );
        let err = parse(&text, "t.toml").unwrap_err().to_string();
        assert!(err.contains("moved_in") && err.contains("nothing"), "{err}");
    }
}
