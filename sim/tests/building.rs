//! A building the test makes: 100 m × 100 m at 5 cm, corridors 2.4 m wide every 25 m each
//! way, each block between them four rooms with a 1.2 m door onto the corridor south of
//! it. The robot surveys it (a mapping drive between two rooms, as `conav sim --world`
//! does first), then goes from one room to the other, over 100 m, autonomously and in
//! shared mode with the stick at rest: it arrives, and touches nothing.

use crate::support;

use conav_protocol::grid::{OccupancyGrid, OCCUPIED};
use conav_protocol::{EventKind, Mode, Place, Pose2};
use conav_sim::floor_plan::{self, FloorPlan};
use conav_sim::mapping::{on_survey, surveyed_with};
use conav_sim::Scenario;
use support::{chair, goto, mode, reached, run, Script};

const SIDE_M: f64 = 100.0;
const PERIOD_M: f64 = 25.0;
const CORRIDOR_M: f64 = 2.4;
const WALL_M: f64 = 0.15;

/// True where the building has a wall.
fn wall(x: f64, y: f64) -> bool {
    if x < WALL_M || y < WALL_M || x > SIDE_M - WALL_M || y > SIDE_M - WALL_M {
        return true;
    }
    let (px, py) = (x % PERIOD_M, y % PERIOD_M);
    if px < CORRIDOR_M || py < CORRIDOR_M {
        return false; // a corridor
    }
    let side = |p: f64| !(CORRIDOR_M + WALL_M..PERIOD_M - WALL_M).contains(&p);
    // Four rooms to a block, from the corridor's wall to the next one's.
    let room_m = (PERIOD_M - CORRIDOR_M - 2.0 * WALL_M) / 4.0;
    let along = px - CORRIDOR_M - WALL_M;
    let in_room = along.rem_euclid(room_m);
    let partition = along > 0.0 && in_room < WALL_M && along < 4.0 * room_m - WALL_M;
    // Each room's door: 1.2 m in the middle of its wall onto the corridor to the south.
    let door = py < CORRIDOR_M + WALL_M && (in_room - room_m / 2.0).abs() < 0.6;
    (side(px) || side(py) || partition) && !door
}

fn building() -> Scenario {
    let n = (SIDE_M / 0.05) as u32;
    let mut grid = OccupancyGrid::new(0.05, n, n, [0.0, 0.0, 0.0]);
    for cy in 0..n {
        for cx in 0..n {
            let (x, y) = grid.center_of(cx, cy);
            if wall(x, y) {
                grid.cells[(cy * n + cx) as usize] = OCCUPIED;
            }
        }
    }
    let place = |name: &str, x: f64, y: f64, theta: f64| Place {
        name: name.into(),
        pose: Pose2::new(x, y, theta),
    };
    // The first room of the south-west block, and the last of the south-east one.
    let plan = FloorPlan {
        name: "building".into(),
        source: "building.rs".into(),
        wall_height_m: 2.0,
        start: None,
        places: vec![
            place("start", 5.4, 8.0, -std::f64::consts::FRAC_PI_2),
            place("end", 97.0, 8.0, std::f64::consts::FRAC_PI_2),
        ],
    };
    floor_plan::scenario(&grid, plan).expect("the building is a floor plan")
}

fn trip(m: Mode) {
    let scenario = building();
    let survey = surveyed_with(&scenario, |_| {});
    assert!(survey.missing.is_empty(), "{:?}", survey.missing);
    let mut h = on_survey(&scenario, chair("building"), 31);
    let mut script = Script::new().at(2.0, mode(m)).at(2.0, goto("end"));
    if m == Mode::Shared {
        script = script.joy(0.0, 400.0, 0.0, 0.0);
    }
    let r = run(&mut h, &script, 400.0, reached);
    let length: f64 = r
        .trail
        .windows(2)
        .map(|w| (w[1].1.x - w[0].1.x).hypot(w[1].1.y - w[0].1.y))
        .sum();
    eprintln!("building, {m:?}: {length:.1} m in {:?} s", r.done_at);
    for e in &r.events {
        eprintln!("  {:.1} s {:?}: {}", e.stamp, e.kind, e.message);
    }
    assert!(r.collisions().is_empty(), "{m:?}: {:?}", r.collisions());
    assert!(
        r.done_at.is_some(),
        "{m:?}: not there in 400 s, at {:?}: {:?}",
        h.truth().pose,
        r.kinds()
    );
    assert!(length > 100.0, "{m:?}: {length:.1} m");
    // Steady all the way: a way round longer than the straight line is progress.
    assert_eq!(r.count(EventKind::NoProgress), 0, "{m:?}: {:?}", r.kinds());
}

#[test]
fn from_room_to_room_across_a_building_autonomous() {
    trip(Mode::Autonomous);
}

#[test]
fn from_room_to_room_across_a_building_shared_hands_off() {
    trip(Mode::Shared);
}
