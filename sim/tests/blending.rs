//! The blend that learns its rider. In shared mode on the way to `end` of a hall, a rider
//! who pushes the stick for 2 s in every 5 (`cmd/rider` named them) is given the chair
//! sooner and kept longer: λ and the window grow. What was learned leaves the node as the
//! blend to keep with their profile; a second drive that starts from it gives them the
//! chair sooner than the first did; a caregiver's reset sets it back to the fixed blend.

use crate::support;

use conav_protocol::{Command, Mode, RiderBlend, RiderSession};
use conav_robot::NodeConfig;
use conav_sim::{Harness, SimConfig};
use support::{chair, goto, mode, Script};

fn rider(kept: Option<RiderBlend>, reset: bool) -> Command {
    Command::Rider(RiderSession {
        rider: "anna".into(),
        reset,
        kept,
    })
}

/// What a drive showed: each blend the node handed out to keep, the last status's blend,
/// and η's highest in the first push (4.0–4.4 s).
struct Drove {
    kept: Vec<RiderBlend>,
    last: Option<RiderBlend>,
    first_push_eta: f64,
}

/// Shared mode to `end`, the rider named at 0.5 s (with `kept`), pushing the stick
/// forward for 2 s of every 5 from 4 s, at rest between; `extra` once at its time.
fn drive(kept: Option<RiderBlend>, extra: Option<(f64, Command)>, until_s: f64) -> Drove {
    let (scenario, map) = support::hall("hall-blending", 30.0, 4.0);
    let mut cfg = NodeConfig::default();
    cfg.blend.learn.on = true;
    let mut h = Harness::with_map(&scenario, chair("blend"), 3, SimConfig::default(), cfg, map);
    let mut script = Script::new()
        .at(0.5, rider(kept, false))
        .at(1.0, mode(Mode::Shared))
        .at(1.0, goto("end"));
    let mut t = 0.0;
    while t < until_s {
        let push = t >= 4.0 && (t - 4.0) % 5.0 < 2.0 - 1e-9;
        let next = if t < 4.0 {
            4.0
        } else {
            t + if push { 2.0 } else { 3.0 }
        };
        script = script.joy(t, next.min(until_s), if push { 1.0 } else { 0.0 }, 0.0);
        t = next;
    }
    if let Some((at, c)) = extra {
        script = script.at(at, c);
    }
    let mut drove = Drove {
        kept: Vec::new(),
        last: None,
        first_push_eta: 0.0,
    };
    let period = h.period_s();
    while h.sim.time_s() < until_s - 1e-9 {
        let t = h.sim.time_s();
        let out = h.step(script.due(t, period));
        if let Some((who, b)) = &out.keep_blend {
            assert_eq!(who, "anna");
            drove.kept.push(*b);
        }
        drove.last = out.status.blend.as_ref().map(|b| b.blend);
        if (4.0..4.4).contains(&t) {
            drove.first_push_eta = drove.first_push_eta.max(out.status.eta);
        }
    }
    drove
}

#[test]
fn a_rider_who_overrides_often_is_given_the_chair_sooner_next_time_and_a_reset_forgets_it() {
    let fixed = NodeConfig::default().blend.fixed();
    let first = drive(None, None, 40.0);
    assert_eq!(
        first.kept.first(),
        Some(&fixed),
        "named: the fixed blend to start"
    );
    let learned = *first.kept.last().unwrap();
    assert!(learned.overrides >= 5, "{:?}", first.kept);
    assert!(
        learned.lambda > fixed.lambda && learned.window_s > fixed.window_s,
        "{learned:?}"
    );
    assert_eq!(
        first.last,
        Some(learned),
        "the status says what was learned"
    );
    eprintln!(
        "learned over the drive: {learned:?}; η in the first push {:.3}",
        first.first_push_eta
    );

    // The next drive starts from it: the same first push gives them the chair sooner.
    let second = drive(Some(learned), None, 6.0);
    assert_eq!(second.kept.first(), Some(&learned));
    assert!(
        second.first_push_eta > first.first_push_eta + 0.05,
        "η {} against {}",
        second.first_push_eta,
        first.first_push_eta
    );
    eprintln!(
        "η in the first push, starting from it: {:.3}",
        second.first_push_eta
    );

    // A caregiver's reset: back to the fixed blend, kept so.
    let reset = drive(Some(learned), Some((2.0, rider(None, true))), 3.0);
    assert_eq!(reset.kept.last(), Some(&fixed), "{:?}", reset.kept);
    assert_eq!(reset.last, Some(fixed));
}
