//! Which simulated building a command runs in: a scenario (built in or a TOML file), or a
//! floor plan (a ROS map) with its walls, start and places.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use conav_protocol::{Place, Pose2};
use conav_sim::floor_plan::{self, FloorPlan, WALL_HEIGHT_M};
use conav_sim::scenario::parse_places;
use conav_sim::{resolve, Scenario};

#[derive(Args, Debug, Clone)]
pub struct WorldArgs {
    /// Built-in scenario name or path of a scenario file.
    #[arg(long, default_value = "corridor", value_name = "NAME|FILE")]
    scenario: String,
    /// A floor plan instead: a ROS map (map_server YAML with its PGM or PNG) whose occupied
    /// cells become walls.
    #[arg(long, value_name = "MAP.yaml", conflicts_with = "scenario")]
    world: Option<PathBuf>,
    /// With --world: the walls' and the ceiling's height (m).
    #[arg(long, default_value_t = WALL_HEIGHT_M, value_name = "M", requires = "world")]
    wall_height: f64,
    /// With --world: where the chair starts, as X,Y,YAW (m, m, rad); default: the
    /// destinations' `start`, or else the most open spot of the plan.
    #[arg(long, value_name = "X,Y,YAW", requires = "world", value_parser = parse_pose)]
    start: Option<Pose2>,
    /// With --world: a TOML file of `[[destination]]` tables (name, pose = { x, y, theta }).
    #[arg(long, value_name = "FILE.toml", requires = "world")]
    destinations: Option<PathBuf>,
}

impl WorldArgs {
    /// The scenario these arguments name, read and checked.
    pub fn scenario(&self) -> Result<Scenario> {
        let Some(yaml) = &self.world else {
            return Ok(resolve(&self.scenario)?);
        };
        let (grid, _) = conav_mapstore::ros::read(yaml)?;
        let places = match &self.destinations {
            Some(path) => read_places(path)?,
            None => Vec::new(),
        };
        let name = yaml
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("floor plan")
            .to_owned();
        let plan = FloorPlan {
            name,
            source: yaml.display().to_string(),
            wall_height_m: self.wall_height,
            start: self.start,
            places,
        };
        Ok(floor_plan::scenario(&grid, plan)?)
    }
}

/// The places a `--destinations` file names.
pub fn read_places(path: &Path) -> Result<Vec<Place>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--destinations {}: cannot read it", path.display()))?;
    Ok(parse_places(&text, &path.display().to_string())?)
}

/// `X,Y,YAW` as a pose: three finite numbers.
pub fn parse_pose(text: &str) -> Result<Pose2> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [x, y, yaw] = parts.as_slice() else {
        bail!("expected X,Y,YAW (three numbers), got {text:?}");
    };
    let number = |name: &str, v: &str| -> Result<f64> {
        v.parse::<f64>()
            .ok()
            .filter(|n| n.is_finite())
            .with_context(|| format!("{name} {v:?} is not a finite number"))
    };
    Ok(Pose2::new(
        number("X", x)?,
        number("Y", y)?,
        number("YAW", yaw)?,
    ))
}
