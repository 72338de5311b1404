//! People who walk: toward the chair down a hall, across its path, and past it from
//! behind. In autonomous mode and in shared mode with the rider's stick at rest, the chair
//! goes to `end` with no collision, keeping its distance from each person (measured from
//! its footprint to their body, on the simulator's truth); it tracks them as people, and
//! does not re-plan round them as if they were walls.

use crate::support;

use conav_protocol::{EventKind, Mode, Pose2};
use conav_robot::perception::tracks::PeopleConfig;
use conav_robot::NodeConfig;
use conav_sim::walkers::WalkerSpec;
use conav_sim::{Harness, SimConfig};
use support::{chair, goto, mode, run, Script};

const LENGTH_M: f64 = 20.0;
const WIDTH_M: f64 = 4.0;

/// What a drive with people showed.
struct Met {
    /// The nearest the chair's footprint came to each person's body (m), by name.
    nearest: Vec<(String, f64)>,
    reached_at: Option<f64>,
    collisions: usize,
    replanned: usize,
    /// The most people the node tracked as people at once.
    tracked: usize,
}

/// How far `p` (a body of `radius`) is from the chair's 0.87 m × 0.64 m footprint at `s`.
fn gap(s: Pose2, p: [f64; 2], radius: f64) -> f64 {
    let (sn, cs) = s.theta.sin_cos();
    let (dx, dy) = (p[0] - s.x, p[1] - s.y);
    let (lx, ly) = ((cs * dx + sn * dy).abs(), (-sn * dx + cs * dy).abs());
    (lx - 0.435).max(0.0).hypot((ly - 0.32).max(0.0)) - radius
}

fn drive(name: &str, walkers: Vec<WalkerSpec>, m: Mode) -> Met {
    let (mut scenario, map) = support::hall(&format!("hall-{name}"), LENGTH_M, WIDTH_M);
    scenario.walkers = walkers;
    let cfg = NodeConfig::default();
    let mut h = Harness::with_map(&scenario, chair("hall"), 7, SimConfig::default(), cfg, map);
    let mut script = Script::new().at(1.0, mode(m)).at(1.0, goto("end"));
    if m == Mode::Shared {
        script = script.joy(0.0, 80.0, 0.0, 0.0);
    }
    let mut nearest: Vec<(String, f64)> = Vec::new();
    let mut tracked = 0;
    let r = {
        let mut all = support::Run::default();
        while h.sim.time_s() < 80.0 {
            let until = h.sim.time_s() + 0.02;
            let step = run(&mut h, &script, until, support::reached);
            let pose = h.truth().pose;
            for p in h.sim.people() {
                let d = gap(pose, p.at, p.radius_m);
                match nearest.iter_mut().find(|(n, _)| *n == p.name) {
                    Some((_, best)) => *best = best.min(d),
                    None => nearest.push((p.name.clone(), d)),
                }
            }
            let now = h.sim.time_s();
            tracked = tracked.max(h.node.perception().people(now).len());
            all.events.extend(step.events);
            all.plans += step.plans;
            if step.done_at.is_some() {
                all.done_at = step.done_at;
                break;
            }
        }
        all
    };
    let met = Met {
        nearest,
        reached_at: r.done_at,
        collisions: r.collisions().len(),
        replanned: r.count(EventKind::Replanned),
        tracked,
    };
    eprintln!(
        "{name}, {m:?}: at end {:?}, nearest {:?}, {} collisions, {} re-plans, {} tracked; {:?}",
        met.reached_at,
        met.nearest,
        met.collisions,
        met.replanned,
        met.tracked,
        r.kinds()
    );
    met
}

/// `min_gap_m`: the least gap accepted between the chair's footprint and a person's body.
fn check(name: &str, walkers: Vec<WalkerSpec>, m: Mode, min_gap_m: f64) {
    let people = walkers.len();
    let met = drive(name, walkers, m);
    assert_eq!(met.collisions, 0, "{name}, {m:?}: touched someone");
    assert!(met.reached_at.is_some(), "{name}, {m:?}: never reached end");
    let space = PeopleConfig::default().personal_space_m;
    for (who, d) in &met.nearest {
        assert!(
            *d >= min_gap_m,
            "{name}, {m:?}: came within {d:.2} m of {who} (personal space {space} m)"
        );
    }
    assert_eq!(
        met.tracked, people,
        "{name}, {m:?}: tracked {}",
        met.tracked
    );
    assert_eq!(met.replanned, 0, "{name}, {m:?}: re-planned round a person");
}

/// The personal space the MPC keeps (m): what a person walking toward the chair or
/// across its path is given.
fn space() -> f64 {
    PeopleConfig::default().personal_space_m
}

/// Someone overtaking comes from behind the rider, where the LiDAR cannot see: the chair
/// knows them only once they are beside it, and the room they have is mostly their own
/// doing (the 0.36–0.39 m measured; the walkers' model keeps off the chair).
const OVERTAKEN_GAP_M: f64 = 0.3;

fn toward() -> Vec<WalkerSpec> {
    let mid = WIDTH_M / 2.0;
    vec![WalkerSpec::new(
        "someone coming",
        vec![[17.0, mid + 0.1], [1.0, mid + 0.1]],
        1.1,
    )
    .starting_at(3.0)]
}

fn crossing() -> Vec<WalkerSpec> {
    vec![WalkerSpec::new(
        "someone crossing",
        vec![[9.0, WIDTH_M - 0.4], [9.0, 0.4]],
        1.0,
    )
    .starting_at(9.0)]
}

fn overtaking() -> Vec<WalkerSpec> {
    let mid = WIDTH_M / 2.0;
    vec![WalkerSpec::new("someone in a hurry", vec![[0.4, mid], [19.5, mid]], 1.4).starting_at(4.0)]
}

#[test]
fn a_person_walking_toward_the_chair_is_given_room_autonomous() {
    check("toward", toward(), Mode::Autonomous, space());
}

#[test]
fn a_person_walking_toward_the_chair_is_given_room_shared() {
    check("toward", toward(), Mode::Shared, space());
}

#[test]
fn a_person_crossing_its_path_is_given_room_autonomous() {
    check("crossing", crossing(), Mode::Autonomous, space());
}

#[test]
fn a_person_crossing_its_path_is_given_room_shared() {
    check("crossing", crossing(), Mode::Shared, space());
}

#[test]
fn a_person_overtaking_is_given_room_autonomous() {
    check(
        "overtaking",
        overtaking(),
        Mode::Autonomous,
        OVERTAKEN_GAP_M,
    );
}

#[test]
fn a_person_overtaking_is_given_room_shared() {
    check("overtaking", overtaking(), Mode::Shared, OVERTAKEN_GAP_M);
}

/// Nobody walks in the study corridor: driven from `start` to `end` through its
/// whiteboards and past its two manikins, the chair takes nothing for a person (a standing
/// thing's estimate drifts as the chair sees more or less of it; a wall's slice slides).
#[test]
fn in_the_study_corridor_with_nobody_walking_nothing_is_taken_for_a_person() {
    let corridor = conav_sim::resolve("corridor").unwrap();
    let mut h = conav_sim::mapping::on_survey(&corridor, chair("nobody"), 3);
    let script = Script::new()
        .at(2.0, mode(Mode::Autonomous))
        .at(2.0, goto("end"));
    let (mut people, mut reached) = (Vec::new(), false);
    while h.sim.time_s() < 90.0 {
        let until = h.sim.time_s() + 0.02;
        let step = run(&mut h, &script, until, support::reached);
        let now = h.sim.time_s();
        people.extend(
            h.node
                .perception()
                .people(now)
                .into_iter()
                .map(|t| (now, t)),
        );
        if step.done_at.is_some() {
            reached = true;
            break;
        }
    }
    assert!(reached, "never reached end");
    assert!(
        people.is_empty(),
        "taken for people: {:?}",
        &people[..people.len().min(3)]
    );
}
