//! Safety semantics, closed loop: a released e-stop starts no motion until the rider asks
//! for it, and one input source holds the joystick at a time.

use crate::support;

use conav_protocol::{EventKind, Mode};
use conav_sim::mapping::on_survey;
use conav_sim::resolve;
use support::{chair, estop, goto, mode, resume, speeds, top_speed, Script};

fn released_then_resumed(m: Mode, script: Script) {
    let mut h = on_survey(&resolve("corridor").unwrap(), chair("safe"), 31);
    let script = script
        .at(2.0, mode(m))
        .at(2.0, goto("end"))
        .at(8.0, estop(true))
        .at(9.0, estop(false))
        .at(15.0, resume());
    let (r, v) = speeds(&mut h, &script, 20.0);
    assert!(top_speed(&v, 6.0, 8.0) > 0.3, "driving before the e-stop");
    // Stopped by 9.5 s, and still stopped until the resume at 15 s.
    assert!(
        top_speed(&v, 9.5, 15.0) < 0.02,
        "a release must not restart motion: {:.2} m/s",
        top_speed(&v, 9.5, 15.0)
    );
    assert!(
        top_speed(&v, 16.0, 20.0) > 0.3,
        "driving again after the resume"
    );
    assert!(r.collisions().is_empty(), "{:?}", r.collisions());
}

#[test]
fn autonomous_after_an_estop_release_stays_stopped_until_resumed() {
    released_then_resumed(Mode::Autonomous, Script::new());
}

#[test]
fn shared_after_an_estop_release_stays_stopped_until_resumed_with_the_stick_at_rest() {
    released_then_resumed(Mode::Shared, Script::new().joy(0.0, 20.0, 0.0, 0.0));
}

#[test]
fn a_second_joystick_source_is_refused_and_the_first_keeps_driving() {
    let mut h = on_survey(&resolve("corridor").unwrap(), chair("two"), 32);
    let script = Script::new()
        .joy_from("tablet", 0.0, 4.0, 0.45, 0.0)
        .joy_from("laptop", 0.5, 4.0, 0.0, 0.0);
    let (r, v) = speeds(&mut h, &script, 4.0);
    assert!(
        v.iter().filter(|(t, _)| *t > 2.0).all(|(_, v)| *v > 0.35),
        "the neutral stream from the laptop did not slow the tablet's chair: {:?} {:?}",
        v.iter()
            .step_by(25)
            .map(|(t, v)| format!("{t:.1}:{v:.2}"))
            .collect::<Vec<_>>(),
        r.kinds()
    );
    let refusals: Vec<_> = r
        .events
        .iter()
        .filter(|e| e.kind == EventKind::CommandRejected)
        .collect();
    assert!(
        (3..=4).contains(&refusals.len()),
        "about one refusal a second: {refusals:?}"
    );
    assert!(refusals[0].message.contains("laptop") && refusals[0].message.contains("tablet"));
    // Once the tablet lets go (silent at neutral), the laptop may drive.
    let script = Script::new()
        .joy_from("tablet", 4.0, 5.0, 0.0, 0.0)
        .joy_from("laptop", 6.0, 9.0, -0.5, 0.0);
    let (_, v) = speeds(&mut h, &script, 9.0);
    assert!(
        v.iter().any(|(_, v)| *v < -0.1),
        "the laptop drives after the hand-over"
    );
}
