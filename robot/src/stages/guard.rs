//! Stage 8, guard: the last word on every command, independent of the MPC.
//!
//! An engaged e-stop ([`super::latch`]) or silent encoders stop the chair. Then a collision
//! monitor limits motion toward any watched point, so the chair can always back away or
//! turn away:
//!
//! - a slow zone around the footprint caps the speed toward points within it;
//! - the footprint swept by the command over the time the chair needs to stop (its reaction
//!   time at the commanded speed, then braking) must not come nearer than the stop margin to
//!   an obstacle point, or the drop margin to a drop-off point, where it was not already that
//!   near. A turn in place sweeps the corners; an arc sweeps its outer front corner. What
//!   would touch is slowed, keeping the arc, to the fastest command that does not; what
//!   cannot move at all without touching is stopped, and then a pure turn or a pure drive
//!   that is free is still let through.
//!
//! A stop asks the drive for zero at once; the chair's own controller brakes at its
//! programmed deceleration, as the R-Net does when the stick is released.

use conav_protocol::{Event, EventKind, SafetyState, Severity, Twist2};
use serde::{Deserialize, Serialize};

use crate::chair::ChairGeometry;
use crate::stages::health::Verdict;
use crate::stages::latch::Latched;
use crate::stages::perceive::Perception;

/// The collision monitor: a slow zone around the footprint and the swept footprint's
/// margins.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ZoneConfig {
    /// The swept footprint may not come nearer than this to an obstacle point (m).
    pub stop_margin_m: f64,
    /// Within this distance, speed toward a point is capped at `slow_speed_mps` (m).
    pub slow_margin_m: f64,
    pub slow_speed_mps: f64,
    /// The swept footprint may not come nearer than this to a drop-off point (m).
    pub drop_margin_m: f64,
    /// From a command to the chair braking: the drive's latency and motor lag (s).
    pub reaction_s: f64,
    /// The braking the sweep assumes, forward and turning (m/s², rad/s²): below the
    /// chair's, so it stops short of what the sweep allows.
    pub brake_mps2: f64,
    pub brake_rps2: f64,
}

impl Default for ZoneConfig {
    fn default() -> Self {
        Self {
            stop_margin_m: 0.04,
            slow_margin_m: 0.2,
            slow_speed_mps: 0.3,
            drop_margin_m: 0.25,
            reaction_s: 0.25,
            brake_mps2: 1.2,
            brake_rps2: 2.0,
        }
    }
}

/// Distance from the footprint (a rectangle of half-sides `hl`, `hw` centred on the origin)
/// to `p`; 0 inside.
fn rect_distance(p: [f64; 2], hl: f64, hw: f64) -> f64 {
    let dx = (p[0].abs() - hl).max(0.0);
    let dy = (p[1].abs() - hw).max(0.0);
    dx.hypot(dy)
}

/// The poses (x, y, θ in today's `base_link`) the chair passes through if it takes `cmd`
/// now: `reaction_s` at the commanded speed, then braking to a stop, sampled finely enough
/// that no corner moves more than 2 cm between samples.
pub fn sweep(cmd: Twist2, cfg: &ZoneConfig, geometry: &ChairGeometry) -> Vec<[f64; 3]> {
    let stop_v = cfg.reaction_s + cmd.v.abs() / cfg.brake_mps2;
    let stop_w = cfg.reaction_s + cmd.w.abs() / cfg.brake_rps2;
    let horizon = if cmd.w == 0.0 {
        stop_v
    } else {
        stop_v.max(stop_w)
    };
    let speed_at = |t: f64, s: f64, a: f64| {
        let left = (s.abs() - a * (t - cfg.reaction_s).max(0.0)).max(0.0);
        left.copysign(s)
    };
    let corner = 0.5 * geometry.length_m.hypot(geometry.width_m);
    let reach = cmd.v.abs() * horizon + cmd.w.abs() * horizon * corner;
    let n = ((reach / 0.02).ceil() as usize).clamp(1, 200);
    let dt = horizon / n as f64;
    let mut pose = [0.0f64; 3];
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let t = (i as f64 + 0.5) * dt;
        let (v, w) = (
            speed_at(t, cmd.v, cfg.brake_mps2),
            speed_at(t, cmd.w, cfg.brake_rps2),
        );
        let mid = pose[2] + 0.5 * w * dt;
        pose = [
            pose[0] + v * dt * mid.cos(),
            pose[1] + v * dt * mid.sin(),
            pose[2] + w * dt,
        ];
        out.push(pose);
    }
    out
}

/// True when the footprint swept by `poses` comes nearer than `margin` to `p` and nearer
/// than it is now: motion that only moves away from a close point is never refused.
fn sweep_touches(poses: &[[f64; 3]], p: [f64; 2], margin: f64, hl: f64, hw: f64) -> bool {
    let now = rect_distance(p, hl, hw);
    poses.iter().any(|&[x, y, th]| {
        let (s, c) = th.sin_cos();
        let (dx, dy) = (p[0] - x, p[1] - y);
        let d = rect_distance([c * dx + s * dy, -s * dx + c * dy], hl, hw);
        d < margin && d < now - 1e-3
    })
}

/// What limited a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    Obstacle,
    DropOff,
}

/// The first of `cmd`'s sweep's offenders: an obstacle or a drop-off point it would come too
/// near.
fn offender(
    cmd: Twist2,
    obstacles: &[[f64; 2]],
    drops: &[[f64; 2]],
    geometry: &ChairGeometry,
    cfg: &ZoneConfig,
) -> Option<Limit> {
    if cmd == Twist2::default() {
        return None;
    }
    let (hl, hw) = (0.5 * geometry.length_m, 0.5 * geometry.width_m);
    let poses = sweep(cmd, cfg, geometry);
    let far = poses.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max) + hl.hypot(hw);
    // A prefilter for the exact check below, on squares (a millimetre over, so rounding
    // never drops a point the check would find).
    let near = |p: &&[f64; 2], m: f64| p[0] * p[0] + p[1] * p[1] <= (far + m + 1e-3).powi(2);
    // The wide margin is for driving at an edge (the braking is what is uncertain); a turn
    // in place sweeps exactly where it sweeps.
    let drop_margin = if cmd.v == 0.0 {
        cfg.stop_margin_m
    } else {
        cfg.drop_margin_m
    };
    if drops
        .iter()
        .filter(|p| near(p, drop_margin))
        .any(|p| sweep_touches(&poses, *p, drop_margin, hl, hw))
    {
        return Some(Limit::DropOff);
    }
    obstacles
        .iter()
        .filter(|p| near(p, cfg.stop_margin_m))
        .any(|p| sweep_touches(&poses, *p, cfg.stop_margin_m, hl, hw))
        .then_some(Limit::Obstacle)
}

/// The fastest `k·cmd` (k in [0, 1], the arc kept) whose sweep touches nothing, and what
/// limited it.
fn scaled(
    cmd: Twist2,
    obstacles: &[[f64; 2]],
    drops: &[[f64; 2]],
    geometry: &ChairGeometry,
    cfg: &ZoneConfig,
) -> (f64, Option<Limit>) {
    let Some(limit) = offender(cmd, obstacles, drops, geometry, cfg) else {
        return (1.0, None);
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..8 {
        let k = 0.5 * (lo + hi);
        let c = Twist2::new(k * cmd.v, k * cmd.w);
        if offender(c, obstacles, drops, geometry, cfg).is_some() {
            hi = k;
        } else {
            lo = k;
        }
    }
    // Too slow to be worth moving (the motors would not turn the wheels): a stop.
    let crawl = lo * cmd.v.abs() < 0.08 && lo * cmd.w.abs() < 0.1;
    (if crawl { 0.0 } else { lo }, Some(limit))
}

/// Checks `cmd` against obstacle and drop-off points in `base_link`: the slow zone, then the
/// swept footprint. Returns the command allowed, the verdict, and what limited it.
pub fn zones(
    obstacles: &[[f64; 2]],
    drops: &[[f64; 2]],
    geometry: &ChairGeometry,
    cfg: &ZoneConfig,
    cmd: Twist2,
) -> (Twist2, SafetyState, Option<Limit>) {
    let (hl, hw) = (0.5 * geometry.length_m, 0.5 * geometry.width_m);
    let toward = |p: &[f64; 2]| (cmd.v > 0.0 && p[0] > 0.0) || (cmd.v < 0.0 && p[0] < 0.0);
    let mut out = cmd;
    let mut state = SafetyState::Clear;
    let slow = obstacles.iter().chain(drops).any(|p| {
        toward(p) && p[0].abs() <= hl + cfg.slow_margin_m && p[1].abs() <= hw + cfg.slow_margin_m
    });
    if slow && out.v.abs() > cfg.slow_speed_mps {
        out.v = out.v.clamp(-cfg.slow_speed_mps, cfg.slow_speed_mps);
        state = SafetyState::Slow;
    }
    let (k, limit) = scaled(out, obstacles, drops, geometry, cfg);
    if k >= 1.0 {
        return (out, state, None);
    }
    if k > 0.0 {
        return (Twist2::new(out.v * k, out.w * k), SafetyState::Slow, limit);
    }
    // Nothing of the arc is free: a pure turn or a pure drive may still be.
    let turn = scaled(Twist2::new(0.0, out.w), obstacles, drops, geometry, cfg).0;
    let drive = scaled(Twist2::new(out.v, 0.0), obstacles, drops, geometry, cfg).0;
    let allowed = if turn * out.w.abs() * 0.5 >= drive * out.v.abs() && turn > 0.0 {
        Twist2::new(0.0, out.w * turn)
    } else if drive > 0.0 {
        Twist2::new(out.v * drive, 0.0)
    } else {
        Twist2::default()
    };
    (allowed, SafetyState::Stop, limit)
}

/// The distance from the footprint (a rectangle centred on `base_link`) to the nearest of
/// `points_in_base` (0 for a point inside it); None without points.
pub fn clearance(points_in_base: &[[f64; 2]], geometry: &ChairGeometry) -> Option<f64> {
    let (hl, hw) = (0.5 * geometry.length_m, 0.5 * geometry.width_m);
    points_in_base
        .iter()
        .map(|p| rect_distance(*p, hl, hw))
        .reduce(f64::min)
}

/// The guard: the chair's footprint, its zones, and what stopped motion last cycle.
#[derive(Debug, Clone)]
pub struct Guard {
    geometry: ChairGeometry,
    zones: ZoneConfig,
    stopping: Option<Limit>,
}

/// What the drive is told this cycle, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guarded {
    pub command: Twist2,
    pub safety: SafetyState,
}

/// What the guard watches this cycle.
#[derive(Debug, Clone, Copy)]
pub struct Watch<'a> {
    /// The e-stop is engaged.
    pub estop: bool,
    pub encoders_ok: bool,
    /// Obstacle and drop-off points in `base_link`.
    pub obstacles: &'a [[f64; 2]],
    pub drops: &'a [[f64; 2]],
    /// A speed cap in force (m/s): the camera is silent.
    pub speed_cap: Option<f64>,
}

impl<'a> Watch<'a> {
    /// What the guard watches this cycle: perception's points around the chair now, the
    /// e-stop, the encoders and the camera's speed cap.
    pub fn of(perception: &'a Perception, health: &Verdict, latched: Latched) -> Self {
        Self {
            estop: latched.engaged,
            encoders_ok: health.encoders_ok,
            obstacles: perception.points_in_base(),
            drops: perception.drops_in_base(),
            speed_cap: health.speed_cap,
        }
    }
}

impl Guard {
    pub fn new(geometry: ChairGeometry, zones: ZoneConfig) -> Self {
        Self {
            geometry,
            zones,
            stopping: None,
        }
    }

    /// The command the drive gets: zero under the e-stop or without encoders, else `cmd`
    /// under the speed cap, limited by the zones. Raises `safety_stop` when motion is
    /// stopped, saying whether by an obstacle or by a drop-off.
    pub fn check(
        &mut self,
        now: f64,
        cmd: Twist2,
        watch: Watch<'_>,
        events: &mut Vec<Event>,
    ) -> Guarded {
        let mut cmd = if watch.estop || !watch.encoders_ok {
            Twist2::default()
        } else {
            cmd
        };
        let mut capped = false;
        if let Some(cap) = watch.speed_cap {
            if cmd.v.abs() > cap {
                let k = cap / cmd.v.abs();
                cmd = Twist2::new(cmd.v * k, cmd.w * k);
                capped = true;
            }
        }
        let (out, mut safety, limit) = zones(
            watch.obstacles,
            watch.drops,
            &self.geometry,
            &self.zones,
            cmd,
        );
        if capped && safety == SafetyState::Clear {
            safety = SafetyState::Slow;
        }
        // Obstacles are news when they stop the chair; a drop-off as soon as it limits it.
        let stopping = match limit {
            Some(Limit::DropOff) => limit,
            _ => (safety == SafetyState::Stop).then_some(limit).flatten(),
        };
        if stopping.is_some() && stopping != self.stopping {
            events.push(match stopping {
                Some(Limit::DropOff) => EventKind::SafetyStop
                    .at(
                        now,
                        "drop-off ahead: the chair stops before the edge; turn away or back up",
                    )
                    .with_severity(Severity::Critical),
                _ => EventKind::SafetyStop.at(
                    now,
                    "obstacle in the chair's path: motion toward it stopped",
                ),
            });
        }
        self.stopping = stopping;
        Guarded {
            command: out,
            safety,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(points: &[[f64; 2]], cmd: Twist2) -> (Twist2, SafetyState) {
        let (out, s, _) = zones(
            points,
            &[],
            &ChairGeometry::default(),
            &ZoneConfig::default(),
            cmd,
        );
        (out, s)
    }

    #[test]
    fn stops_toward_near_points_slows_near_ones_and_lets_the_chair_back_away() {
        let fwd = Twist2::new(0.8, 0.0);
        let (cmd, s) = check(&[[0.46, 0.0]], fwd);
        assert_eq!((cmd.v, s), (0.0, SafetyState::Stop));
        let (cmd, s) = check(&[[0.6, 0.0]], fwd);
        assert_eq!((cmd.v, s), (0.3, SafetyState::Slow));
        let (cmd, s) = check(&[[0.46, 0.0]], Twist2::new(-0.3, 0.0));
        assert_eq!((cmd.v, s), (-0.3, SafetyState::Clear));
        let (cmd, s) = check(&[[2.0, 0.0]], fwd);
        assert_eq!((cmd, s), (fwd, SafetyState::Clear));
    }

    #[test]
    fn a_point_within_stopping_distance_slows_the_chair_to_what_stops_short_of_it() {
        // 1 m/s needs 0.25 s + 1/1.2 s of braking: 0.67 m; the point is 0.57 m ahead.
        let cfg = ZoneConfig::default();
        let (cmd, s) = check(&[[1.0, 0.0]], Twist2::new(1.0, 0.0));
        assert_eq!(s, SafetyState::Slow);
        assert!(cmd.v > 0.3 && cmd.v < 1.0, "{cmd:?}");
        let stop = cmd.v * cfg.reaction_s + cmd.v * cmd.v / (2.0 * cfg.brake_mps2);
        assert!(
            stop <= 0.565 - cfg.stop_margin_m + 0.01,
            "stops within {stop} m"
        );
    }

    #[test]
    fn a_turn_in_place_is_refused_toward_a_point_beside_any_corner_and_allowed_away() {
        let g = ChairGeometry::default();
        let (hl, hw) = (0.5 * g.length_m, 0.5 * g.width_m);
        for sx in [1.0f64, -1.0] {
            for sy in [1.0f64, -1.0] {
                // Beside the corner (off its side) and ahead of it (off its end).
                let beside = [sx * (hl - 0.05), sy * (hw + 0.03)];
                let ahead = [sx * (hl + 0.03), sy * (hw - 0.05)];
                for (p, toward) in [(beside, sx * sy), (ahead, -sx * sy)] {
                    let (cmd, s) = check(&[p], Twist2::new(0.0, 0.8 * toward));
                    assert_eq!(
                        (cmd, s),
                        (Twist2::default(), SafetyState::Stop),
                        "corner ({sx}, {sy}), point {p:?}: turning toward it"
                    );
                    let away = Twist2::new(0.0, -0.8 * toward);
                    let (cmd, s) = check(&[p], away);
                    assert_eq!((cmd, s), (away, SafetyState::Clear), "point {p:?}: away");
                }
            }
        }
    }

    #[test]
    fn an_arc_into_a_point_the_straight_path_passes_is_slowed_or_stopped() {
        let g = ChairGeometry::default();
        let (hl, hw) = (0.5 * g.length_m, 0.5 * g.width_m);
        // 6 cm right of the right side, 30 cm ahead of the front (beyond the slow zone).
        let p = [hl + 0.3, -(hw + 0.06)];
        let straight = Twist2::new(1.0, 0.0);
        assert_eq!(
            check(&[p], straight),
            (straight, SafetyState::Clear),
            "passing it"
        );
        let left = Twist2::new(1.0, 0.8);
        assert_eq!(
            check(&[p], left),
            (left, SafetyState::Clear),
            "veering away"
        );
        let right = Twist2::new(1.0, -0.8);
        let (cmd, s) = check(&[p], right);
        assert_ne!(s, SafetyState::Clear, "veering into it");
        assert!(cmd.v < 1.0, "{cmd:?}");
        // Whatever it allows, its own sweep stays off the point.
        let cfg = ZoneConfig::default();
        assert!(offender(cmd, &[p], &[], &g, &cfg).is_none(), "{cmd:?}");
    }

    #[test]
    fn drop_offs_keep_a_wider_margin_and_say_so() {
        let mut guard = Guard::new(ChairGeometry::default(), ZoneConfig::default());
        let mut events = Vec::new();
        // Inside the drop margin (0.25 m) of the front.
        let drops = [[0.435 + 0.2, 0.0], [0.435 + 0.2, 0.1]];
        let watch = Watch {
            estop: false,
            encoders_ok: true,
            obstacles: &[],
            drops: &drops,
            speed_cap: None,
        };
        let Guarded {
            command: cmd,
            safety: s,
        } = guard.check(0.0, Twist2::new(1.0, 0.0), watch, &mut events);
        assert_eq!((cmd, s), (Twist2::default(), SafetyState::Stop));
        assert!(events[0].message.contains("drop-off"), "{events:?}");
        // An obstacle there would only slow the chair.
        let (cmd, s) = check(&drops, Twist2::new(1.0, 0.0));
        assert!(cmd.v > 0.0 && s == SafetyState::Slow, "{cmd:?}");
        // Turning away, or backing up, is allowed.
        let back = Twist2::new(-0.3, 0.0);
        let cmd = guard.check(1.0, back, watch, &mut events).command;
        assert_eq!(cmd, back);
        let turn = Twist2::new(0.0, 0.8);
        let cmd = guard.check(1.1, turn, watch, &mut events).command;
        assert_eq!(cmd, turn);
    }

    #[test]
    fn the_speed_cap_slows_and_is_reported() {
        let mut guard = Guard::new(ChairGeometry::default(), ZoneConfig::default());
        let watch = Watch {
            estop: false,
            encoders_ok: true,
            obstacles: &[],
            drops: &[],
            speed_cap: Some(0.5),
        };
        let Guarded {
            command: cmd,
            safety: s,
        } = guard.check(0.0, Twist2::new(1.0, 0.4), watch, &mut Vec::new());
        assert_eq!((cmd, s), (Twist2::new(0.5, 0.2), SafetyState::Slow));
    }

    #[test]
    fn the_guard_stops_under_the_estop_whatever_it_is_given() {
        let mut g = Guard::new(ChairGeometry::default(), ZoneConfig::default());
        let mut events = Vec::new();
        let watch = Watch {
            estop: true,
            encoders_ok: true,
            obstacles: &[],
            drops: &[],
            speed_cap: None,
        };
        let out = g.check(0.0, Twist2::new(0.8, 0.5), watch, &mut events);
        assert_eq!(out.command, Twist2::default());
    }
}
