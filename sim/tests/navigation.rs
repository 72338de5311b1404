//! Shared and autonomous navigation in the corridor and in an open hall, closed loop with the
//! simulated sensors: the goal is reached without a collision, a rider's push bends the path
//! and the plan takes over again, a failing solver brakes, a pedestrian stepping in where
//! there is no way round is waited for, and a board wheeled onto the path in the open is
//! planned around, never hit, as is a box put on the straight way 4 m ahead, in autonomous
//! and in shared mode with the stick at rest. The plan is made again only when the way
//! changes: once for the board, never on a corridor with nothing new.

use crate::support;

use conav_protocol::{EventKind, Mode};
use conav_robot::control::mpc::Budget;
use conav_sim::geometry::Outline;
use conav_sim::mapping::{on_survey, surveyed_with};
use conav_sim::{resolve, Harness};
use support::{chair, goto, mode, offset_from, reached, run, Script};

fn corridor(seed: u64) -> Harness {
    on_survey(&resolve("corridor").unwrap(), chair("nav"), seed)
}

/// Two seconds at rest first (the gyro's bias is learned while the wheels stand still),
/// then `m` and the goal `end`.
fn start(m: Mode) -> Script {
    Script::new().at(2.0, mode(m)).at(2.0, goto("end"))
}

#[test]
fn autonomous_from_start_to_end_without_a_collision() {
    // The map is the one the robot built from its own scans on the survey drive, which
    // reached every destination.
    let survey = surveyed_with(&resolve("corridor").unwrap(), |_| {});
    assert!(survey.missing.is_empty(), "{:?}", survey.missing);
    let mut h = corridor(11);
    let r = run(&mut h, &start(Mode::Autonomous), 120.0, reached);
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
    // The path is made again only when something the map lacks blocks it: the boards'
    // 10 cm feet, which the LiDAR's survey left off the map, when the camera first sees
    // them (at most once a board; it was every 1–2 s while the plan was checked on a clock).
    let replans = r.events_of(EventKind::Replanned);
    eprintln!(
        "corridor, autonomous: {} re-plans: {replans:?}",
        replans.len()
    );
    assert!(replans.len() <= 8, "{replans:?}");
    assert!(
        replans
            .iter()
            .all(|e| e.message.starts_with("something new blocks the path ahead")),
        "{replans:?}"
    );
    assert_eq!(r.plans, 1 + replans.len(), "plans made");
    assert!(
        r.done_at.is_some(),
        "the goal was reached within 120 s: {:?}",
        r.kinds()
    );
    let end = h.truth().pose;
    assert!(
        (end.x - 25.0).abs() < 0.5 && end.y.abs() < 0.5,
        "the chair is at the end: {end:?}"
    );
    assert!(!r.kinds().contains(&EventKind::GoalFailed));
}

#[test]
fn shared_a_push_left_bends_the_path_then_the_plan_takes_over() {
    let mut h = corridor(12);
    // The rider's stick streams at rest, pushed forward-left from 4 s to 6 s.
    let script = start(Mode::Shared)
        .joy(0.0, 4.0, 0.0, 0.0)
        .joy(4.0, 6.0, 0.8, 0.8)
        .joy(6.0, 120.0, 0.0, 0.0);
    let r = run(&mut h, &script, 120.0, reached);
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
    assert!(!r.plan.is_empty());
    let offsets = |from: f64, to: f64| {
        r.trail
            .iter()
            .filter(move |(t, _)| (from..to).contains(t))
            .map(|(t, p)| offset_from(r.path_at(*t), *p))
    };
    let eta_during_push = r
        .etas
        .iter()
        .filter(|(t, _)| (4.0..6.5).contains(t))
        .map(|(_, e)| *e)
        .fold(0.0, f64::max);
    assert!(
        eta_during_push > 0.8,
        "the rider took the lead: η = {eta_during_push}"
    );
    let max_left = offsets(4.0, 8.0).fold(f64::MIN, f64::max);
    let before = offsets(3.0, 4.0).map(f64::abs).fold(0.0, f64::max);
    assert!(
        max_left > 0.25 && max_left > before + 0.2,
        "deviated left by {max_left:.2} m (before: {before:.2} m)"
    );
    // Back on the plan (the one in force: the boards' feet may have moved it): a few
    // seconds after the push the chair follows it again.
    let later = offsets(12.0, 14.0).map(f64::abs).fold(0.0, f64::max);
    assert!(later < 0.2, "returned to the plan: {later:.2} m off");
    assert!(r.done_at.is_some(), "and reached the end");
}

#[test]
fn a_failing_solver_brakes_the_chair_and_says_so() {
    let mut h = corridor(15);
    run(&mut h, &start(Mode::Autonomous), 7.0, |_| false);
    assert!(
        h.truth().twist.v > 0.3,
        "driving before the fault: {:?}",
        h.truth().twist
    );
    // One iteration cannot solve the QP: every solve from now on fails.
    h.node
        .controller_mut()
        .mpc_mut()
        .set_budget(Budget::Iterations(1));
    let r = run(&mut h, &Script::new(), 9.0, |_| false);
    assert_eq!(
        r.count(EventKind::SolverFallback),
        1,
        "one event per episode"
    );
    assert!(
        h.truth().twist.v.abs() < 0.02,
        "stopped: {:?}",
        h.truth().twist
    );
}

/// A pedestrian, 0.25 m in radius, standing at `at`.
fn pedestrian(at: [f64; 2], _heading: f64) -> Outline {
    Outline::Circle {
        center: at,
        radius: 0.25,
    }
}

/// A rectangle `2·half_along` by `2·half_across`, centred at `at`, square to a chair
/// heading `heading`.
fn rectangle(at: [f64; 2], heading: f64, half_along: f64, half_across: f64) -> Outline {
    let (along, across) = (
        [heading.cos(), heading.sin()],
        [-heading.sin(), heading.cos()],
    );
    let corner = |a: f64, c: f64| {
        [
            at[0] + a * along[0] + c * across[0],
            at[1] + a * along[1] + c * across[1],
        ]
    };
    Outline::Polygon(vec![
        corner(-half_along, -half_across),
        corner(half_along, -half_across),
        corner(half_along, half_across),
        corner(-half_along, half_across),
    ])
}

/// A board 1.2 m wide and 5 cm thick, across the way at `at` for a chair heading `heading`.
fn board(at: [f64; 2], heading: f64) -> Outline {
    rectangle(at, heading, 0.025, 0.6)
}

/// A box 0.6 m square, centred at `at`, square to a chair heading `heading`.
fn crate_box(at: [f64; 2], heading: f64) -> Outline {
    rectangle(at, heading, 0.3, 0.3)
}

/// Drives by `script`; once `due` says so, `what` (placed by `shape`) is put on the path
/// `ahead_m` in front of the chair. Returns the run and whether the goal was reached.
fn with_obstacle(
    h: &mut Harness,
    script: &Script,
    limit_s: f64,
    ahead_m: f64,
    shape: fn([f64; 2], f64) -> Outline,
    due: impl Fn(&Harness) -> bool,
) -> (support::Run, bool) {
    let mut placed = false;
    let mut all = support::Run::default();
    let mut done = false;
    while h.sim.time_s() < limit_s && !done {
        let r = run(h, script, (h.sim.time_s() + 0.02).min(limit_s), |o| {
            reached(o)
        });
        done = r.done_at.is_some();
        all.events.extend(r.events);
        all.plans += r.plans;
        if !placed && due(h) {
            let p = h.truth().pose;
            let at = [p.x + ahead_m * p.theta.cos(), p.y + ahead_m * p.theta.sin()];
            h.sim
                .add_obstacle("moved in", shape(at, p.theta), [0.0, 1.75]);
            placed = true;
        }
    }
    assert!(placed, "the obstacle was moved in");
    (all, done)
}

#[test]
fn a_pedestrian_blocking_the_corridor_is_waited_for_then_the_goal_given_up_standing_still() {
    // At 14 s, a pedestrian steps onto the path 1.8 m ahead, where the corridor leaves no
    // way round between the boards.
    let mut h = corridor(14);
    let (r, reached) = with_obstacle(
        &mut h,
        &start(Mode::Autonomous),
        60.0,
        1.8,
        pedestrian,
        |h| h.sim.time_s() >= 14.0,
    );
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
    assert!(!reached);
    assert!(
        r.kinds().contains(&EventKind::GoalFailed),
        "{:?}",
        r.kinds()
    );
    assert!(
        h.truth().twist.v.abs() < 0.02,
        "stopped: {:?}",
        h.truth().twist
    );
}

/// A 12 m × 6 m hall, room enough to go round someone.
const HALL: &str = r#"
name = "hall"
[world]
ceiling_m = 3.0
[chair]
start = { x = 1.0, y = 3.0 }
[[destination]]
name = "start"
pose = { x = 1.0, y = 3.0 }
[[destination]]
name = "end"
pose = { x = 11.0, y = 3.0 }
[[obstacle]]
kind = "polygon"
name = "walls"
points = [[0.0, 0.0], [12.0, 0.0], [12.0, 6.0], [0.0, 6.0], [0.0, 5.9], [11.9, 5.9], [11.9, 0.1], [0.1, 0.1], [0.1, 5.9], [0.0, 5.9]]
z = [0.0, 3.0]
"#;

#[test]
fn in_the_open_with_nothing_new_the_chair_goes_on_one_plan() {
    let hall = conav_sim::scenario::parse(HALL, "hall.toml").unwrap();
    let mut h = on_survey(&hall, chair("hall"), 16);
    let r = run(&mut h, &start(Mode::Autonomous), 40.0, reached);
    assert!(r.done_at.is_some(), "reached the end: {:?}", r.kinds());
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
    assert_eq!(r.count(EventKind::Replanned), 0, "{:?}", r.events);
    assert_eq!(r.plans, 1, "plans made");
}

#[test]
fn in_the_open_a_board_wheeled_onto_the_path_is_planned_around_once() {
    let hall = conav_sim::scenario::parse(HALL, "hall.toml").unwrap();
    let mut h = on_survey(&hall, chair("hall"), 16);
    // A board is wheeled across the straight path 2.5 m ahead once the chair is under way.
    let (r, reached) = with_obstacle(&mut h, &start(Mode::Autonomous), 60.0, 2.5, board, |h| {
        h.truth().pose.x >= 3.0
    });
    assert!(reached, "reached the end: {:?}", r.kinds());
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
    // The first plan, then one around the board: the way changed once.
    let replans = r.events_of(EventKind::Replanned);
    assert_eq!(replans.len(), 1, "{replans:?}");
    assert_eq!(r.plans, 2, "plans made");
}

#[test]
fn a_box_put_on_the_straight_path_4_m_ahead_is_passed_autonomous_and_shared_hands_off() {
    // The case the MPC's tangent barriers are for: a box centred on the way the reference
    // runs, unknown to the map, 4 m ahead once the chair is under way.
    let hall = conav_sim::scenario::parse(HALL, "hall.toml").unwrap();
    for (m, seed) in [(Mode::Autonomous, 17), (Mode::Shared, 18)] {
        let mut h = on_survey(&hall, chair("hall"), seed);
        let mut script = start(m);
        if m == Mode::Shared {
            script = script.joy(0.0, 60.0, 0.0, 0.0);
        }
        let (r, reached) = with_obstacle(&mut h, &script, 60.0, 4.0, crate_box, |h| {
            h.truth().pose.x >= 2.0
        });
        assert!(reached, "{m:?}: reached the end: {:?}", r.kinds());
        assert!(r.collisions().is_empty(), "{m:?}: {:?}", r.collisions());
        assert_eq!(r.count(EventKind::NoProgress), 0, "{m:?}: {:?}", r.kinds());
    }
}
