//! Localisation on the map the robot surveyed: the scans are checked against it every
//! revolution, so a wrong start is found again or reported, never driven on silently.

use crate::support;

use conav_protocol::{Command, EventKind, InitialPose, Mode, Pose2};
use conav_sim::mapping::on_survey;
use conav_sim::Harness;
use support::{chair, goto, mode, reached, run, Script};

fn set_pose(x: f64, y: f64, theta: f64) -> Command {
    Command::InitialPose(InitialPose {
        pose: Pose2::new(x, y, theta),
    })
}

fn corridor(name: &str, seed: u64) -> Harness {
    on_survey(&conav_sim::resolve("corridor").unwrap(), chair(name), seed)
}

#[test]
fn on_the_right_pose_the_scans_fit_the_map_and_nothing_is_raised() {
    let mut h = corridor("fit", 71);
    let script = Script::new()
        .at(2.0, mode(Mode::Autonomous))
        .at(2.0, goto("end"));
    let mut fits = Vec::new();
    let mut r = support::Run::default();
    while h.sim.time_s() < 30.0 {
        let out = h.step(script.due(h.sim.time_s(), h.period_s()));
        fits.extend(out.pose.as_ref().and_then(|p| p.map_fit));
        r.events.extend(out.events);
    }
    let worst = fits.iter().copied().fold(1.0, f64::min);
    let mean = fits.iter().sum::<f64>() / fits.len() as f64;
    assert!(fits.len() > 250, "a fit every revolution: {}", fits.len());
    assert!(
        worst > 0.5 && mean > 0.75,
        "worst {worst:.2}, mean {mean:.2}"
    );
    assert_eq!(r.count(EventKind::LocalisationLost), 0, "{:?}", r.kinds());
    assert_eq!(r.count(EventKind::Relocalised), 0, "{:?}", r.kinds());
}

#[test]
fn a_start_a_metre_and_twenty_degrees_off_is_found_and_the_run_goes_on() {
    let mut h = corridor("kid", 72);
    // Told it stands 1 m further on and turned 20°: the scans do not fit there.
    let script = Script::new()
        .at(0.5, set_pose(1.0, 0.0, 20f64.to_radians()))
        .at(3.0, mode(Mode::Autonomous))
        .at(3.0, goto("end"));
    let r = run(&mut h, &script, 2.5, |_| false);
    let found = r
        .events
        .iter()
        .find(|e| e.kind == EventKind::Relocalised && e.message.contains("corrected"))
        .unwrap_or_else(|| panic!("found again: {:?}", r.events));
    assert!(found.stamp < 1.5, "within a second: {found:?}");
    // Found where the surveyed map puts the chair: that map itself sits 5–8 cm from the
    // truth near the start (its scans fit it best there), so no closer than that.
    let (est, truth) = (h.node.pose(), h.truth().pose);
    assert!(
        (est.x - truth.x).hypot(est.y - truth.y) < 0.1 && (est.theta - truth.theta).abs() < 0.02,
        "{est:?} against {truth:?}"
    );
    let r = run(&mut h, &script, 90.0, reached);
    assert!(r.done_at.is_some(), "reached the end: {:?}", r.events);
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
}

#[test]
fn a_start_far_off_is_reported_lost_then_found_on_the_whole_map_and_driven_on() {
    let mut h = corridor("lost", 73);
    // Told it stands 12 m on, facing the wall: nothing within the search around that
    // fits, so it is lost, and the search of the whole map finds where it is while the
    // rider turns the chair in place (the corridor's boards repeat every 5.6 m: one
    // revolution from standing still leaves places alike).
    let script = Script::new()
        .at(0.5, set_pose(12.0, 0.0, 90f64.to_radians()))
        .joy(1.0, 11.5, 0.0, 0.5);
    let r = run(&mut h, &script, 12.0, |_| false);
    let lost = r.events_of(EventKind::LocalisationLost);
    assert_eq!(lost.len(), 1, "said once: {:?}", r.events);
    assert!(
        lost[0].message.contains("set the chair's position"),
        "{lost:?}"
    );
    let found = r
        .events
        .iter()
        .find(|e| e.kind == EventKind::Relocalised && e.message.contains("found on the map"))
        .unwrap_or_else(|| panic!("found on the whole map: {:?}", r.events));
    eprintln!("{:.1} s: {}", found.stamp, found.message);
    assert!(
        found.stamp - lost[0].stamp < 10.0,
        "{found:?} after {lost:?}"
    );
    let (est, truth) = (h.node.pose(), h.truth().pose);
    assert!(
        (est.x - truth.x).hypot(est.y - truth.y) < 0.1 && (est.theta - truth.theta).abs() < 0.03,
        "{est:?} against {truth:?}"
    );
    // Lost, it only turned where it stood.
    let moved = (h.truth().pose.x).hypot(h.truth().pose.y);
    assert!(moved < 0.05, "the chair stayed put: {:?}", h.truth().pose);
    // Found, it drives.
    let script = Script::new()
        .at(12.0, mode(Mode::Autonomous))
        .at(12.0, goto("end"));
    let r = run(&mut h, &script, 100.0, reached);
    assert!(r.done_at.is_some(), "reached the end: {:?}", r.events);
    assert!(r.collisions().is_empty());
}

#[test]
fn a_chair_switched_on_where_nobody_said_finds_itself_on_its_map_and_drives() {
    let corridor = conav_sim::resolve("corridor").unwrap();
    let map = conav_sim::mapping::surveyed(&corridor);
    // The chair stands in the corridor between two boards, facing north-west; its node is
    // told nothing.
    let mut elsewhere = corridor.clone();
    elsewhere.start = Pose2::new(7.2, -0.3, 2.2);
    let mut h = Harness::with_map(
        &elsewhere,
        chair("anywhere"),
        74,
        conav_sim::SimConfig::default(),
        conav_robot::NodeConfig::default(),
        map,
    )
    .position_unknown();
    // The rider turns it in place.
    let script = Script::new().joy(0.2, 40.0, 0.0, 0.5);
    let r = run(&mut h, &script, 40.0, |out| {
        out.events.iter().any(|e| e.kind == EventKind::Relocalised)
    });
    let lost = r.events_of(EventKind::LocalisationLost);
    assert!(
        lost.first()
            .is_some_and(|e| e.message.contains("not known")),
        "said it does not know: {:?}",
        r.events
    );
    let found = r
        .events_of(EventKind::Relocalised)
        .first()
        .map(|e| (*e).clone())
        .unwrap_or_else(|| panic!("found within 10 s: {:?}", r.events));
    eprintln!("{:.1} s: {}", found.stamp, found.message);
    assert!(found.message.contains("found on the map"), "{found:?}");
    let (est, truth) = (h.node.pose(), h.truth().pose);
    assert!(
        (est.x - truth.x).hypot(est.y - truth.y) < 0.1
            && conav_robot::geometry::wrap_angle(est.theta - truth.theta).abs() < 0.03,
        "{est:?} against {truth:?}"
    );
    // The rider lets go of the stick (its stream ends, and the dead-man timer says so),
    // then asks for `start`.
    let now = h.sim.time_s();
    let script = Script::new()
        .at(now + 1.0, mode(Mode::Autonomous))
        .at(now + 1.0, goto("start"));
    let r = run(&mut h, &script, now + 40.0, reached);
    assert!(r.done_at.is_some(), "reached the start: {:?}", r.events);
    assert!(r.collisions().is_empty());
}
