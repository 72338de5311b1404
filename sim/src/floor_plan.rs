//! A simulated building made from a floor plan: an occupancy grid (a ROS map, say) whose
//! occupied cells become walls of a given height, under a ceiling at that height.
//!
//! Occupied cells are merged into rectangles (runs along each row, stacked while the run
//! below is the same), so a 150 m × 220 m plan at 5 cm becomes some thousands of solids, not
//! hundreds of thousands; the simulator's ray casts walk them by grid cell
//! ([`crate::solid_grid`]). Unknown cells stay open space (they are usually outside the
//! building). The robot never sees this world: it learns the building by its survey, or is
//! given a map file, as on any scenario.

use conav_protocol::grid::{OccupancyGrid, FREE, OCCUPIED};
use conav_protocol::{Place, Pose2};
use conav_robot::slam::map_match::DistanceField;

use crate::geometry::{Solid, World};
use crate::scenario::{inside, Object, Scenario, ScenarioError};

/// A cell at least this occupied is a wall (map_saver's occupied threshold, in percent).
pub const WALL_FROM: u8 = 65;

/// True for a cell the plan makes wall (unknown, 255, is not).
fn is_wall(c: u8) -> bool {
    (WALL_FROM..=OCCUPIED).contains(&c)
}

/// Walls' and the ceiling's height when none is given (m).
pub const WALL_HEIGHT_M: f64 = 2.0;

/// How far from anything a chosen start keeps the chair's centre (m).
const START_CLEARANCE_M: f64 = 0.8;

/// What a floor plan's world needs besides the plan.
#[derive(Debug, Clone)]
pub struct FloorPlan {
    pub name: String,
    /// Where the plan came from (its file), for people and the survey's cache.
    pub source: String,
    pub wall_height_m: f64,
    /// The chair's start; None: the `start` place, or else the most open free spot.
    pub start: Option<Pose2>,
    pub places: Vec<Place>,
}

/// The world of `plan` on `grid`, with its start and places checked against it.
pub fn scenario(grid: &OccupancyGrid, plan: FloorPlan) -> Result<Scenario, ScenarioError> {
    let invalid = |what: &str, problem: String| ScenarioError::FloorPlan {
        source_name: plan.source.clone(),
        what: what.into(),
        problem,
    };
    if !(plan.wall_height_m.is_finite() && plan.wall_height_m > 0.0) {
        return Err(invalid(
            "wall height",
            format!("{} m: give a height above 0", plan.wall_height_m),
        ));
    }
    if grid.origin[2] != 0.0 {
        return Err(invalid("origin", "a rotated grid is not supported".into()));
    }
    let world = world(grid, plan.wall_height_m);
    let objects = vec![Object {
        name: "a wall".into(),
        kind: "wall",
    }];
    let on_plan = |what: &str, p: Pose2| -> Result<(), ScenarioError> {
        let free = grid
            .cell_of(p.x, p.y)
            .and_then(|(cx, cy)| grid.get(cx, cy))
            .is_some_and(|c| c < WALL_FROM);
        let finite = p.x.is_finite() && p.y.is_finite() && p.theta.is_finite();
        if !(finite && free) {
            return Err(invalid(
                what,
                format!("({:.2}, {:.2}) is not on the plan's open floor", p.x, p.y),
            ));
        }
        match inside(&world, &objects, p.x, p.y) {
            Some(wall) => Err(invalid(
                what,
                format!("({:.2}, {:.2}) is inside {wall}", p.x, p.y),
            )),
            None => Ok(()),
        }
    };
    let start = match plan.start {
        Some(p) => p,
        None => match plan.places.iter().find(|p| p.name == "start") {
            Some(p) => p.pose,
            None => most_open(grid).ok_or_else(|| {
                invalid(
                    "start",
                    "the plan has no free spot the chair fits in".into(),
                )
            })?,
        },
    };
    on_plan("start", start)?;
    let mut destinations = Vec::new();
    for p in &plan.places {
        on_plan(&format!("destination {:?}", p.name), p.pose)?;
        if destinations.iter().any(|d: &Place| d.name == p.name) {
            return Err(invalid(
                "destination",
                format!("{:?} is named twice", p.name),
            ));
        }
        destinations.push(p.clone());
    }
    if !destinations.iter().any(|d| d.name == "start") {
        destinations.insert(
            0,
            Place {
                name: "start".into(),
                pose: start,
            },
        );
    }
    Ok(Scenario {
        name: plan.name,
        description: format!(
            "{} × {} cells at {} m, walls {} m high",
            grid.width, grid.height, grid.resolution_m, plan.wall_height_m
        ),
        source: plan.source,
        world,
        objects,
        start,
        destinations,
        training_area: None,
        moved_in: Vec::new(),
        walkers: Vec::new(),
    })
}

/// The building of `grid`: its walls ([`walls`]) `height_m` high on a floor, under a ceiling
/// as high.
pub fn world(grid: &OccupancyGrid, height_m: f64) -> World {
    World {
        solids: walls(grid, height_m),
        floor: true,
        ceiling_m: Some(height_m),
        drops: Vec::new(),
    }
}

/// The occupied cells of `grid` as rectangles of height `height_m` (object 0).
pub fn walls(grid: &OccupancyGrid, height_m: f64) -> Vec<Solid> {
    let (w, h) = (grid.width as usize, grid.height as usize);
    let r = f64::from(grid.resolution_m);
    let (ox, oy) = (f64::from(grid.origin[0]), f64::from(grid.origin[1]));
    let mut solids = Vec::new();
    let mut close = |x0: usize, x1: usize, y0: usize, y1: usize| {
        let center = [
            ox + 0.5 * (x0 + x1) as f64 * r,
            oy + 0.5 * (y0 + y1) as f64 * r,
        ];
        let (length, width) = ((x1 - x0) as f64 * r, (y1 - y0) as f64 * r);
        solids.push(Solid::new(
            0,
            Solid::rectangle(center, length, width, 0.0),
            0.0,
            height_m,
            120,
        ));
    };
    // Rectangles still growing: (x0, x1, first row), ordered by x0.
    let mut open: Vec<(usize, usize, usize)> = Vec::new();
    let mut runs = Vec::new();
    for y in 0..=h {
        runs.clear();
        if y < h {
            let row = &grid.cells[y * w..(y + 1) * w];
            let mut x = 0;
            while x < w {
                if is_wall(row[x]) {
                    let x0 = x;
                    while x < w && is_wall(row[x]) {
                        x += 1;
                    }
                    runs.push((x0, x));
                } else {
                    x += 1;
                }
            }
        }
        // A rectangle goes on where this row has its very run; the others end here.
        let mut next = Vec::with_capacity(runs.len());
        let mut i = 0;
        for &(x0, x1) in &runs {
            while i < open.len() && open[i].0 < x0 {
                let (a, b, y0) = open[i];
                close(a, b, y0, y);
                i += 1;
            }
            if i < open.len() && open[i].0 == x0 && open[i].1 == x1 {
                next.push(open[i]);
                i += 1;
            } else {
                next.push((x0, x1, y));
            }
        }
        for &(a, b, y0) in &open[i..] {
            close(a, b, y0, y);
        }
        open = next;
    }
    solids
}

/// The free cell farthest from anything not free (walls, unknown space and the grid's
/// edge alike), if the chair fits there: the robot's distance field over a copy of the
/// grid in which every cell that is not free, and the border, is occupied.
fn most_open(grid: &OccupancyGrid) -> Option<Pose2> {
    let (w, h) = (grid.width as usize, grid.height as usize);
    let mut closed = grid.clone();
    for (i, c) in closed.cells.iter_mut().enumerate() {
        let (x, y) = (i % w, i / w);
        if *c != FREE || x == 0 || y == 0 || x + 1 == w || y + 1 == h {
            *c = OCCUPIED;
        }
    }
    let r = f64::from(grid.resolution_m);
    let field = DistanceField::new(&closed, r * (w + h) as f64);
    let (clearance_m, i) = (0..w * h)
        .filter(|&i| closed.cells[i] == FREE)
        .filter_map(|i| {
            let (x, y) = grid.center_of((i % w) as u32, (i / w) as u32);
            field.sample([x, y]).map(|(d, _)| (d, i))
        })
        .max_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)))?;
    (clearance_m >= START_CLEARANCE_M).then(|| {
        let (x, y) = grid.center_of((i % w) as u32, (i / w) as u32);
        Pose2::new(x, y, 0.0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use conav_protocol::grid::UNKNOWN;

    /// A 10 m × 6 m room at 5 cm, walls two cells thick, a pillar and an unknown patch.
    fn room() -> OccupancyGrid {
        let mut g = OccupancyGrid::new(0.05, 200, 120, [-1.0, -2.0, 0.0]);
        for y in 0..120u32 {
            for x in 0..200u32 {
                let wall = x < 2 || y < 2 || x >= 198 || y >= 118;
                let pillar = (120..130).contains(&x) && (50..60).contains(&y);
                let i = (y * 200 + x) as usize;
                if wall || pillar {
                    g.cells[i] = OCCUPIED;
                } else if (20..30).contains(&x) && (90..100).contains(&y) {
                    g.cells[i] = UNKNOWN;
                }
            }
        }
        g
    }

    #[test]
    fn every_occupied_cell_is_in_a_wall_and_nothing_else_is() {
        let g = room();
        let solids = walls(&g, 2.0);
        // Four walls and a pillar, the side walls as one rectangle each (the rows repeat).
        assert!(solids.len() <= 8, "{} rectangles", solids.len());
        for y in 0..g.height {
            for x in 0..g.width {
                let (cx, cy) = g.center_of(x, y);
                let walled = solids.iter().any(|s| s.outline.contains([cx, cy]));
                let occupied = g.get(x, y) == Some(OCCUPIED);
                assert_eq!(walled, occupied, "cell ({x}, {y})");
            }
        }
    }

    #[test]
    fn a_plan_becomes_a_scenario_with_its_start_and_places_checked() {
        let g = room();
        let plan = |start: Option<Pose2>, places: Vec<Place>| FloorPlan {
            name: "room".into(),
            source: "room.yaml".into(),
            wall_height_m: 2.5,
            start,
            places,
        };
        let end = Place {
            name: "end".into(),
            pose: Pose2::new(7.0, 2.0, 0.0),
        };
        let s = scenario(&g, plan(None, vec![end.clone()])).unwrap();
        // The most open spot: midway between the west wall and the pillar, or east of it.
        assert!(s.world.ceiling_m == Some(2.5) && s.world.solids.iter().all(|w| w.z_max == 2.5));
        assert_eq!(s.destinations[0].name, "start");
        assert_eq!(s.destinations[0].pose, s.start);
        assert!(inside(&s.world, &s.objects, s.start.x, s.start.y).is_none());
        assert_eq!(s.destination("end"), Some(end.pose));
        // A place on the pillar, in the unknown patch or off the plan is refused by name.
        for (x, y) in [(5.25, 0.75), (0.25, 2.75), (20.0, 0.0)] {
            let bad = Place {
                name: "sofa".into(),
                pose: Pose2::new(x, y, 0.0),
            };
            let e = scenario(&g, plan(None, vec![bad])).unwrap_err().to_string();
            assert!(
                e.contains("destination \"sofa\"") && e.contains("open floor"),
                "{e}"
            );
        }
        let e = scenario(&g, plan(Some(Pose2::new(5.25, 0.75, 0.0)), vec![]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("start"), "{e}");
    }
}
