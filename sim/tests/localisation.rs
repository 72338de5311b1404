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
fn a_start_far_off_is_reported_lost_and_the_chair_does_not_drive() {
    let mut h = corridor("lost", 73);
    // Told it stands 12 m on, facing the wall: nothing within the search fits.
    let script = Script::new()
        .at(0.5, set_pose(12.0, 0.0, 90f64.to_radians()))
        .at(3.0, mode(Mode::Autonomous))
        .at(3.0, goto("end"));
    let r = run(&mut h, &script, 12.0, |_| false);
    let lost: Vec<_> = r
        .events
        .iter()
        .filter(|e| e.kind == EventKind::LocalisationLost)
        .collect();
    assert_eq!(lost.len(), 1, "said once: {:?}", r.events);
    assert!(
        lost[0].message.contains("set the chair's position"),
        "{lost:?}"
    );
    let moved = (h.truth().pose.x).hypot(h.truth().pose.y);
    assert!(moved < 0.05, "the chair stayed put: {:?}", h.truth().pose);
    // A person sets the right pose: it drives again.
    let script = Script::new()
        .at(12.0, set_pose(0.0, 0.0, 0.0))
        .at(13.0, goto("end"));
    let r = run(&mut h, &script, 100.0, reached);
    assert!(r.done_at.is_some(), "reached the end: {:?}", r.events);
    assert!(r.collisions().is_empty());
}
