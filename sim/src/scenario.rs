//! Scenarios: the building, the chair's start and the named destinations, as TOML files.
//!
//! The format is documented in docs/scenarios.md. [`resolve`] takes a built-in name
//! (`corridor`) or a path. Every problem is reported with the file, the line and the
//! field: a typo in a scenario is a clear message, never a silently empty room.

use std::path::Path;

use conav_protocol::Pose2;
use serde::Deserialize;
use thiserror::Error;
use toml::Spanned;

use crate::geometry::{self_crossing, Outline, Solid, World, P2};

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
}

/// The world may span at most this on each axis (m): its map at 5 cm stays under 16 M
/// cells.
pub const MAX_EXTENT_M: f64 = 200.0;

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
    pub destinations: Vec<(String, Pose2)>,
    pub training_area: Option<Area>,
    /// Objects (indices into `objects`) moved in since the building was surveyed.
    pub moved_in: Vec<usize>,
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
        out
    }

    pub fn destination(&self, name: &str) -> Option<Pose2> {
        self.destinations
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| *p)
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
pub fn parse(text: &str, source_name: &str) -> Result<Scenario, ScenarioError> {
    let spec: FileSpec = toml::from_str(text).map_err(|e| ScenarioError::Parse {
        source_name: source_name.to_owned(),
        message: e.to_string().trim_end().to_owned(),
    })?;
    let line_of = |span: std::ops::Range<usize>| {
        text.get(..span.start)
            .map_or(1, |t| t.matches('\n').count() + 1)
    };
    let invalid =
        |span: std::ops::Range<usize>, field: &str, problem: String| ScenarioError::Invalid {
            source_name: source_name.to_owned(),
            line: line_of(span),
            field: field.to_owned(),
            problem,
        };
    let finite = |span: &std::ops::Range<usize>, field: &str, vals: &[f64]| {
        if vals.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(invalid(
                span.clone(),
                field,
                "must be finite numbers".into(),
            ))
        }
    };
    let heights = |span: &std::ops::Range<usize>, z: [f64; 2]| {
        finite(span, "z", &z)?;
        if z[0] < z[1] && z[0] >= 0.0 {
            Ok(())
        } else {
            Err(invalid(
                span.clone(),
                "z",
                format!("needs 0 <= bottom < top, got {z:?}"),
            ))
        }
    };
    let positive = |span: &std::ops::Range<usize>, field: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(invalid(
                span.clone(),
                field,
                format!("must be > 0, got {v}"),
            ))
        }
    };

    let polygon = |span: &std::ops::Range<usize>, points: &[P2]| {
        if points.len() < 3 {
            return Err(invalid(
                span.clone(),
                "points",
                format!("needs at least 3 points, got {}", points.len()),
            ));
        }
        finite(
            span,
            "points",
            &points.iter().flatten().copied().collect::<Vec<_>>(),
        )?;
        match self_crossing(points) {
            Some((a, b)) => Err(invalid(
                span.clone(),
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
    };

    let mut solids = Vec::new();
    let mut drops = Vec::new();
    let mut objects: Vec<Object> = Vec::new();
    let mut extent_lo = [f64::INFINITY; 2];
    let mut extent_hi = [f64::NEG_INFINITY; 2];
    for (i, ob) in spec.obstacles.iter().enumerate() {
        let span = ob.span();
        let id = objects.len();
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
                finite(&span, "center", center)?;
                finite(&span, "yaw", &[*yaw])?;
                positive(&span, "size", size[0].min(size[1]))?;
                heights(&span, *z)?;
                solids.push(Solid::new(
                    id,
                    Solid::rectangle(*center, size[0], size[1], *yaw),
                    z[0],
                    z[1],
                    120,
                ));
                (label(name, "box"), "box")
            }
            ObstacleSpec::Cylinder {
                name,
                center,
                radius,
                z,
            } => {
                finite(&span, "center", center)?;
                positive(&span, "radius", *radius)?;
                heights(&span, *z)?;
                let outline = Outline::Circle {
                    center: *center,
                    radius: *radius,
                };
                solids.push(Solid::new(id, outline, z[0], z[1], 150));
                (label(name, "cylinder"), "cylinder")
            }
            ObstacleSpec::Polygon { name, points, z } => {
                polygon(&span, points)?;
                heights(&span, *z)?;
                solids.push(Solid::new(
                    id,
                    Outline::Polygon(points.clone()),
                    z[0],
                    z[1],
                    120,
                ));
                (label(name, "polygon"), "polygon")
            }
            ObstacleSpec::DropOff {
                name,
                points,
                depth,
            } => {
                polygon(&span, points)?;
                positive(&span, "depth", *depth)?;
                drops.push(Solid::new(
                    id,
                    Outline::Polygon(points.clone()),
                    -depth,
                    0.0,
                    40,
                ));
                (label(name, "drop-off"), DROP_OFF)
            }
            ObstacleSpec::Whiteboard {
                name,
                center,
                yaw,
                width,
            } => {
                finite(&span, "center", center)?;
                finite(&span, "yaw", &[*yaw])?;
                positive(&span, "width", *width)?;
                solids.extend(whiteboard(id, *center, *yaw, *width));
                (label(name, "whiteboard"), "whiteboard")
            }
        };
        // The world must stay small enough for its 5 cm map (and for the sensors' rays).
        for s in solids.iter().chain(&drops).filter(|s| s.object == id) {
            let (l, h) = s.outline.bounds();
            extent_lo = [extent_lo[0].min(l[0]), extent_lo[1].min(l[1])];
            extent_hi = [extent_hi[0].max(h[0]), extent_hi[1].max(h[1])];
        }
        let span_m = [extent_hi[0] - extent_lo[0], extent_hi[1] - extent_lo[1]];
        if span_m[0] > MAX_EXTENT_M || span_m[1] > MAX_EXTENT_M {
            let field = match ob.get_ref() {
                ObstacleSpec::Box { size, .. } if size[0].max(size[1]) > MAX_EXTENT_M => "size",
                ObstacleSpec::Polygon { .. } | ObstacleSpec::DropOff { .. } => "points",
                _ => "center",
            };
            return Err(invalid(
                span,
                field,
                format!(
                    "with {name} the world spans {:.0} m × {:.0} m; at most {MAX_EXTENT_M} m on \
                     a side",
                    span_m[0], span_m[1]
                ),
            ));
        }
        objects.push(Object { name, kind });
    }

    if let Some(c) = spec.world.ceiling_m {
        if !(c.is_finite() && c > 0.0) {
            return Err(ScenarioError::Invalid {
                source_name: source_name.to_owned(),
                line: line_of_key(text, "ceiling_m"),
                field: "world.ceiling_m".into(),
                problem: format!("must be > 0, got {c}"),
            });
        }
    }
    let pose = |p: &PoseSpec| Pose2::new(p.x, p.y, p.theta);
    let start_span = spec.chair.start.span();
    let start = *spec.chair.start.get_ref();
    finite(&start_span, "chair.start", &[start.x, start.y, start.theta])?;
    // What the chair could stand in: a solid in its height band that holds the point.
    let inside = |x: f64, y: f64| {
        solids
            .iter()
            .filter(|s| s.z_min < CHAIR_HEIGHT_M && s.z_max > 0.0)
            .chain(&drops)
            .find(|s| s.outline.contains([x, y]))
            .and_then(|s| objects.get(s.object))
            .map(|o| o.name.clone())
    };
    if let Some(obstacle) = inside(start.x, start.y) {
        return Err(invalid(
            start_span,
            "chair.start",
            format!(
                "the start ({:.2}, {:.2}) is inside {obstacle}",
                start.x, start.y
            ),
        ));
    }

    let mut destinations: Vec<(String, Pose2)> = Vec::new();
    for d in &spec.destinations {
        let span = d.span();
        let d = d.get_ref();
        finite(&span, "pose", &[d.pose.x, d.pose.y, d.pose.theta])?;
        if let Some(obstacle) = inside(d.pose.x, d.pose.y) {
            return Err(invalid(
                span,
                "pose",
                format!(
                    "destination {:?} at ({:.2}, {:.2}) is inside {obstacle}",
                    d.name, d.pose.x, d.pose.y
                ),
            ));
        }
        if destinations.iter().any(|(n, _)| *n == d.name) {
            return Err(invalid(
                span,
                "name",
                format!("destination {:?} is defined twice", d.name),
            ));
        }
        destinations.push((d.name.clone(), pose(&d.pose)));
    }
    for required in ["start", "end"] {
        if !destinations.iter().any(|(n, _)| n == required) {
            return Err(ScenarioError::Invalid {
                source_name: source_name.to_owned(),
                line: 1,
                field: "destination".into(),
                problem: format!("a destination named {required:?} is required"),
            });
        }
    }
    let training_area = match &spec.training_area {
        Some(a) => {
            let span = a.span();
            let a = a.get_ref();
            finite(
                &span,
                "training_area",
                &[a.min[0], a.min[1], a.max[0], a.max[1]],
            )?;
            if a.min[0] >= a.max[0] || a.min[1] >= a.max[1] {
                return Err(invalid(
                    span,
                    "training_area",
                    "min must be below max on both axes".into(),
                ));
            }
            Some(Area {
                min: a.min,
                max: a.max,
            })
        }
        None => None,
    };

    let mut moved_in = Vec::new();
    for name in &spec.moved_in {
        match objects.iter().position(|o| o.name == *name) {
            Some(i) => moved_in.push(i),
            None => {
                return Err(ScenarioError::Invalid {
                    source_name: source_name.to_owned(),
                    line: line_of_key(text, "moved_in"),
                    field: "moved_in".into(),
                    problem: format!("no obstacle is named {name:?}"),
                })
            }
        }
    }
    Ok(Scenario {
        name: spec.name,
        description: spec.description,
        source: source_name.to_owned(),
        world: World {
            solids,
            floor: spec.world.floor,
            ceiling_m: spec.world.ceiling_m,
            drops,
        },
        objects,
        start: pose(&start),
        destinations,
        training_area,
        moved_in,
    })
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
    fn a_world_too_large_to_map_is_refused_not_a_crash() {
        let err =
            refused("kind = \"box\"\ncenter = [0.0, 0.0]\nsize = [1e12, 1e12]\nz = [0.0, 1.0]");
        assert!(err.starts_with("room.toml:12: field `size`"), "{err}");
        assert!(err.contains("at most 200 m"), "{err}");
        let err =
            refused("kind = \"box\"\ncenter = [0.0, 0.0]\nsize = [2000.0, 2.0]\nz = [0.0, 1.0]");
        assert!(err.contains("2000 m"), "{err}");
        // Two small boxes far apart are as large a world.
        let text = format!(
            "{MINIMAL}\n[[obstacle]]\nkind = \"cylinder\"\ncenter = [-150.0, 5.0]\nradius = 0.5\nz = [0.0, 1.0]\n\
             [[obstacle]]\nname = \"far post\"\nkind = \"cylinder\"\ncenter = [150.0, 5.0]\nradius = 0.5\nz = [0.0, 1.0]\n"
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
