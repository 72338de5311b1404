//! Record and replay: a fresh node stepped through a run's recorded inputs reproduces every
//! output of the run bit for bit, in each mode, also through the file form.

use crate::support;

use conav_protocol::{Command, Mode, RiderBlend, RiderSession};
use conav_robot::record::Recording;
use conav_sim::mapping::on_survey;
use conav_sim::resolve;
use support::{chair, goto, mode, Script};

/// Runs `script` for `seconds` on the corridor with recording on; the recording and the
/// fingerprint of every output the node made.
fn recorded(seed: u64, script: &Script, seconds: f64) -> (Recording, Vec<u64>) {
    let mut h = on_survey(&resolve("corridor").unwrap(), chair("rec"), seed).recording();
    while h.sim.time_s() < seconds - 1e-9 {
        let t = h.sim.time_s();
        h.step(script.due(t, h.period_s()));
    }
    let rec = h.take_recording().expect("recording was on");
    let prints = rec.outputs.clone();
    (rec, prints)
}

fn assert_replays(seed: u64, script: Script, seconds: f64) {
    let (rec, prints) = recorded(seed, &script, seconds);
    assert_eq!(rec.cycles.len(), prints.len());
    let replayed = rec.replay().unwrap();
    let first_difference = prints.iter().zip(&replayed).position(|(a, b)| a != b);
    assert_eq!(
        first_difference, None,
        "outputs differ from cycle {first_difference:?}"
    );
    // Through the file form: the same again.
    let mut bytes = Vec::new();
    rec.write_to(&mut bytes).unwrap();
    let back = Recording::read_from(bytes.as_slice()).unwrap();
    assert_eq!(back.verify().unwrap(), None);
    assert_eq!(back.outputs, prints);
}

#[test]
fn a_manual_run_replays_bit_for_bit() {
    let script = Script::new()
        .joy(0.0, 3.0, 0.6, 0.0)
        .joy(3.0, 5.0, 0.6, 0.5)
        .joy(5.0, 8.0, 0.3, -0.3);
    assert_replays(21, script, 10.0);
}

#[test]
fn a_shared_run_replays_bit_for_bit() {
    // A rider named with the blend kept for them: the blend is an input the recording holds.
    let rider = Command::Rider(RiderSession {
        rider: "anna".into(),
        reset: false,
        kept: Some(RiderBlend {
            lambda: 0.3,
            window_s: 2.0,
            overrides: 4,
        }),
    });
    let script = Script::new()
        .at(1.0, rider)
        .at(2.0, mode(Mode::Shared))
        .at(2.0, goto("end"))
        .joy(0.0, 4.0, 0.0, 0.0)
        .joy(4.0, 6.0, 0.8, 0.8)
        .joy(6.0, 16.0, 0.0, 0.0);
    assert_replays(22, script, 16.0);
}

#[test]
fn an_autonomous_run_replays_bit_for_bit() {
    let script = Script::new()
        .at(2.0, mode(Mode::Autonomous))
        .at(2.0, goto("end"));
    assert_replays(23, script, 16.0);
}

#[test]
fn a_replay_under_another_setting_does_not_match() {
    let script = Script::new()
        .at(2.0, mode(Mode::Autonomous))
        .at(2.0, goto("end"));
    let (mut rec, prints) = recorded(24, &script, 6.0);
    rec.header.config.control.reference_speed_mps += 1e-6;
    let replayed = rec.replay().unwrap();
    assert_eq!(
        replayed[..50],
        prints[..50],
        "the same until the goal is sent"
    );
    assert_ne!(
        replayed, prints,
        "the fingerprints see a micrometre per second"
    );
}
