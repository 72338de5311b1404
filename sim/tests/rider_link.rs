//! The rider's page is the rider's input device: it streams the stick at 20 Hz, at rest
//! included, so shared driving follows the plan hands-off; the robot says why it waits;
//! and a rider link lost in autonomous mode holds the chair until the goal is resumed.

use crate::support;

use conav_protocol::{EventKind, Mode};
use conav_sim::mapping::on_survey;
use conav_sim::{resolve, Harness};
use support::{chair, goto, mode, resume, speeds, top_speed, Script};

fn corridor(seed: u64) -> Harness {
    on_survey(&resolve("corridor").unwrap(), chair("link"), seed)
}

/// The waiting reason the status gave at each cycle, sampled to `until_s`.
fn reasons(h: &mut Harness, script: &Script, until_s: f64) -> Vec<(f64, Option<String>)> {
    let mut out = Vec::new();
    while h.sim.time_s() < until_s - 1e-9 {
        let t = h.sim.time_s();
        let o = h.step(script.due(t, h.period_s()));
        out.push((t, o.status.waiting.clone()));
    }
    out
}

#[test]
fn shared_with_the_stick_at_rest_follows_the_plan_hands_off() {
    let mut h = corridor(41);
    // The page streams the resting stick from when it opens.
    let script = Script::new()
        .joy(0.0, 60.0, 0.0, 0.0)
        .at(2.0, mode(Mode::Shared))
        .at(2.0, goto("end"));
    let (r, v) = speeds(&mut h, &script, 20.0);
    assert!(
        top_speed(&v, 5.0, 20.0) > 0.3,
        "the plan drives the chair with the stick at rest: {:.2} m/s",
        top_speed(&v, 5.0, 20.0)
    );
    assert!(h.truth().pose.x > 4.0, "under way: {:?}", h.truth().pose);
    assert_eq!(r.count(EventKind::NoProgress), 0, "{:?}", r.kinds());
    assert_eq!(r.count(EventKind::JoystickTimeout), 0, "{:?}", r.kinds());
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
}

#[test]
fn shared_with_no_stream_says_it_waits_for_the_joystick_and_raises_no_stuck() {
    let mut h = corridor(42);
    let script = Script::new()
        .at(2.0, mode(Mode::Shared))
        .at(2.0, goto("end"));
    let said = reasons(&mut h, &script, 16.0);
    let (_, last) = said.last().unwrap();
    assert_eq!(last.as_deref(), Some("waiting for the rider's joystick"));
    let mut h = corridor(42);
    let (r, v) = speeds(&mut h, &script, 16.0);
    assert!(top_speed(&v, 0.0, 16.0) < 0.02, "held still");
    assert_eq!(
        r.count(EventKind::NoProgress),
        0,
        "a held chair is not stuck: {:?}",
        r.events
    );
}

#[test]
fn autonomous_a_lost_rider_link_holds_the_chair_until_resumed() {
    let mut h = corridor(43);
    let script = Script::new()
        .joy(0.0, 8.0, 0.0, 0.0)
        .at(2.0, mode(Mode::Autonomous))
        .at(2.0, goto("end"))
        .at(14.0, resume());
    let (r, v) = speeds(&mut h, &script, 18.0);
    assert!(
        top_speed(&v, 6.0, 8.0) > 0.3,
        "driving while the link lives"
    );
    let lost = r
        .events
        .iter()
        .find(|e| e.kind == EventKind::JoystickTimeout && e.message.contains("autonomous"))
        .unwrap_or_else(|| panic!("the loss is said: {:?}", r.events));
    assert!(
        (9.4..9.7).contains(&lost.stamp),
        "after 1.5 s of silence: {lost:?}"
    );
    assert!(
        top_speed(&v, 11.0, 14.0) < 0.02,
        "held until resumed: {:.2} m/s",
        top_speed(&v, 11.0, 14.0)
    );
    assert!(
        top_speed(&v, 15.0, 18.0) > 0.3,
        "driving again after the resume"
    );
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
}

#[test]
fn autonomous_a_stall_shorter_than_the_link_timeout_costs_no_resume() {
    let mut h = corridor(45);
    let script = Script::new()
        .joy(0.0, 6.0, 0.0, 0.0)
        .joy(7.0, 20.0, 0.0, 0.0)
        .at(2.0, mode(Mode::Autonomous))
        .at(2.0, goto("end"));
    let (r, v) = speeds(&mut h, &script, 12.0);
    assert_eq!(r.count(EventKind::JoystickTimeout), 0, "{:?}", r.events);
    assert!(
        top_speed(&v, 9.0, 12.0) > 0.3,
        "still driving after a 1 s stall"
    );
}

#[test]
fn autonomous_with_no_rider_device_at_all_drives() {
    // A chair sent by a caregiver, no rider page open: nothing was ever heard, nothing lost.
    let mut h = corridor(44);
    let script = Script::new()
        .at(2.0, mode(Mode::Autonomous))
        .at(2.0, goto("end"));
    let start = h.truth().pose;
    let said = reasons(&mut h, &script, 10.0);
    assert!(
        said.iter()
            .filter(|(t, _)| *t > 3.0)
            .all(|(_, w)| w.is_none()),
        "{said:?}"
    );
    // And it drives: under way towards `end` (more than 2 m in the 8 s since the goal).
    let now = h.truth().pose;
    assert!(
        (now.x - start.x).hypot(now.y - start.y) > 2.0,
        "from {start:?} to {now:?}"
    );
}
