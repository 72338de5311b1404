//! Doorways as real buildings have them, 0.9 m wide for a 0.64 m chair: one straight
//! ahead, and one off a 1.5 m corridor that the chair reaches by a 90° turn (and leaves,
//! from the room beyond, by one). With the robot configured for narrow doors
//! (`NodeConfig::narrow_doors`: the MPC's footprint as five disks with a 2 cm margin, the
//! default one circle needs 1.08 m; sharp corners turned on in place), in autonomous mode
//! and in shared mode with the rider's stick at rest, and in manual mode, a person
//! steering by joystick (the simulated operator) with the robot's collision monitor in
//! force: the chair goes through with no collision. The clearance on each side is printed.

use crate::support;

use conav_protocol::grid::{OccupancyGrid, OCCUPIED};
use conav_protocol::{Command, JoyCommand, Mode, Place, Pose2};
use conav_robot::NodeConfig;
use conav_sim::floor_plan::{self, FloorPlan};
use conav_sim::mapping::on_survey_with;
use conav_sim::operator::{Operator, OperatorConfig};
use conav_sim::SimConfig;
use support::{chair, goto, mode, reached, run, Script};

const DOOR_M: f64 = 0.9;
const WALL_M: f64 = 0.15;

/// A 10 m × 6 m floor plan at 5 cm: its outer walls and `walls` (x0, y0, x1, y1).
fn plan(walls: &[[f64; 4]]) -> OccupancyGrid {
    let mut g = OccupancyGrid::new(0.05, 200, 120, [0.0, 0.0, 0.0]);
    let outer = [
        [0.0, 0.0, 10.0, WALL_M],
        [0.0, 6.0 - WALL_M, 10.0, 6.0],
        [0.0, 0.0, WALL_M, 6.0],
        [10.0 - WALL_M, 0.0, 10.0, 6.0],
    ];
    for [x0, y0, x1, y1] in outer.iter().chain(walls) {
        let c = |v: f64| (v / 0.05).round() as u32;
        for y in c(*y0)..c(*y1) {
            for x in c(*x0)..c(*x1) {
                g.cells[(y * 200 + x) as usize] = OCCUPIED;
            }
        }
    }
    g
}

/// The door's two jambs: (a point of each, the direction across the opening).
struct Door {
    jambs: [[f64; 2]; 2],
}

/// A wall across the room at x = 5 with the door in its middle; `start` 3 m before it.
fn straight() -> (OccupancyGrid, Vec<Place>, Door) {
    let (lo, hi) = (3.0 - DOOR_M / 2.0, 3.0 + DOOR_M / 2.0);
    let x = [5.0 - WALL_M / 2.0, 5.0 + WALL_M / 2.0];
    let g = plan(&[[x[0], 0.0, x[1], lo], [x[0], hi, x[1], 6.0]]);
    let places = vec![place("start", 2.0, 3.0, 0.0), place("end", 8.0, 3.0, 0.0)];
    (
        g,
        places,
        Door {
            jambs: [[5.0, lo], [5.0, hi]],
        },
    )
}

/// A 1.5 m corridor along the south wall; the door in its north wall at x = 6 opens to
/// the room beyond.
fn turn() -> (OccupancyGrid, Vec<Place>, Door) {
    let y = [WALL_M + 1.5, WALL_M + 1.5 + WALL_M];
    let (lo, hi) = (6.0 - DOOR_M / 2.0, 6.0 + DOOR_M / 2.0);
    let g = plan(&[[0.0, y[0], lo, y[1]], [hi, y[0], 10.0, y[1]]]);
    let places = vec![
        place("start", 1.5, 0.9, 0.0),
        place("end", 6.0, 4.2, std::f64::consts::FRAC_PI_2),
    ];
    (
        g,
        places,
        Door {
            jambs: [[lo, y[0] + WALL_M / 2.0], [hi, y[0] + WALL_M / 2.0]],
        },
    )
}

fn place(name: &str, x: f64, y: f64, theta: f64) -> Place {
    Place {
        name: name.into(),
        pose: Pose2::new(x, y, theta),
    }
}

/// How far `p` is from the chair's 0.87 m × 0.64 m footprint at `s`.
fn from_footprint(s: Pose2, p: [f64; 2]) -> f64 {
    let (sn, cs) = s.theta.sin_cos();
    let (dx, dy) = (p[0] - s.x, p[1] - s.y);
    let (lx, ly) = ((cs * dx + sn * dy).abs(), (-sn * dx + cs * dy).abs());
    (lx - 0.435).max(0.0).hypot((ly - 0.32).max(0.0))
}

/// The chair through the door in `m` within 90 s, with no collision; the clearance on
/// each side printed.
fn through(name: &str, (grid, places, door): (OccupancyGrid, Vec<Place>, Door), m: Mode) {
    let cfg = NodeConfig::default().narrow_doors();
    let plan = FloorPlan {
        name: format!("door-{name}"),
        source: format!("doorways.rs ({name})"),
        wall_height_m: 2.0,
        start: None,
        places,
    };
    let scenario = floor_plan::scenario(&grid, plan).unwrap();
    let mut h = on_survey_with(&scenario, chair("door"), 21, SimConfig::default(), cfg);
    let r = if m == Mode::Manual {
        by_hand(&mut h, &scenario)
    } else {
        let mut script = Script::new().at(2.0, mode(m)).at(2.0, goto("end"));
        if m == Mode::Shared {
            script = script.joy(0.0, 90.0, 0.0, 0.0);
        }
        run(&mut h, &script, 90.0, reached)
    };
    // The jamb faces, sampled along the wall's thickness, nearest on each side.
    let clearance = |jamb: [f64; 2]| {
        let faces: Vec<[f64; 2]> = (-3..=3)
            .map(|i| f64::from(i) * WALL_M / 6.0)
            .map(|d| {
                if name == "straight" {
                    [jamb[0] + d, jamb[1]]
                } else {
                    [jamb[0], jamb[1] + d]
                }
            })
            .collect();
        r.trail
            .iter()
            .flat_map(|(_, p)| faces.iter().map(move |f| from_footprint(*p, *f)))
            .fold(f64::INFINITY, f64::min)
    };
    let (a, b) = (clearance(door.jambs[0]), clearance(door.jambs[1]));
    eprintln!(
        "{name} 0.9 m door, {m:?}: clearance {a:.3} m and {b:.3} m; {:?}",
        r.kinds()
    );
    assert!(
        r.collisions().is_empty(),
        "{name}, {m:?}: {:?}",
        r.collisions()
    );
    assert!(a > 0.0 && b > 0.0, "{name}, {m:?}: {a} {b}");
    assert!(
        r.done_at.is_some(),
        "{name}, {m:?}: not through in 90 s, at {:?}: {:?}",
        h.truth().pose,
        r.kinds()
    );
}

/// Manual mode: a person steers to `end` by joystick at 20 Hz (the operator that drives
/// surveys, who sees the room, and who backs up when the chair holds them at a jamb), for
/// at most 90 s. The run is done when they let go there.
fn by_hand(h: &mut conav_sim::Harness, scenario: &conav_sim::Scenario) -> support::Run {
    let geometry = conav_robot::ChairGeometry::default();
    let mut operator = Operator::new(
        scenario,
        geometry,
        conav_robot::DriveLimits::default(),
        OperatorConfig::default(),
    );
    let end = scenario.destination("end").expect("an end");
    let mut r = support::Run::default();
    let (mut commands, mut next_stick) = (vec![mode(Mode::Manual)], 2.0);
    // Two seconds at rest first (the gyro learns its bias), then the way to the end.
    let mut heading = false;
    while h.sim.time_s() < 90.0 {
        let t = h.sim.time_s();
        if t >= 2.0 && !heading {
            operator
                .head_for(h.truth().pose, end)
                .expect("a way to the end");
            heading = true;
        }
        if heading && t >= next_stick - 1e-9 {
            next_stick = t + 0.05;
            let Some(s) = operator.stick(h.truth().pose) else {
                r.done_at = Some(t);
                break;
            };
            commands.push(Command::Joy(JoyCommand {
                source: Some("rider".into()),
                ..s.into()
            }));
        }
        let out = h.step(std::mem::take(&mut commands));
        r.events.extend(out.events.iter().cloned());
        r.trail.push((t, h.truth().pose));
    }
    r
}

#[test]
fn a_09_m_door_straight_ahead_in_every_mode() {
    through("straight", straight(), Mode::Autonomous);
    through("straight", straight(), Mode::Shared);
    through("straight", straight(), Mode::Manual);
}

/// Off the corridor the chair turns 90° into the door: the planner moves the corner to
/// where the footprint can turn (in the corridor, before the door, the leg through the
/// door's middle), and the chair turns there in place before it goes on (a reference
/// that only follows the path has the MPC start the turn early and wedge at 58° across
/// the opening). Through in every mode.
#[test]
fn a_09_m_door_off_a_15_m_corridor_in_every_mode() {
    through("turn", turn(), Mode::Autonomous);
    through("turn", turn(), Mode::Shared);
    through("turn", turn(), Mode::Manual);
}

/// The other way, as in an office: from a room through the 0.9 m door and a 90° turn
/// into the 1.5 m corridor, in every mode.
#[test]
fn a_09_m_door_out_of_a_room_into_a_15_m_corridor_in_every_mode() {
    let out = || {
        let (grid, _, door) = turn();
        let places = vec![
            place("start", 6.0, 4.2, -std::f64::consts::FRAC_PI_2),
            place("end", 1.5, 0.9, std::f64::consts::PI),
        ];
        (grid, places, door)
    };
    through("turn out", out(), Mode::Autonomous);
    through("turn out", out(), Mode::Shared);
    through("turn out", out(), Mode::Manual);
}
