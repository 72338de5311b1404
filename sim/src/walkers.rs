//! People who walk: each along their own path at their own pace, giving way to each other
//! and to the chair by a social-force model (Helbing and Molnár, 1995).
//!
//! Every 5 ms physics step a walker is pulled toward the next point of their path at
//! their preferred speed (relaxing to it over `tau_s`) and pushed off every other walker
//! and the chair's footprint by a force that falls off exponentially with the gap, weighed
//! less for what is behind them. They never step into the chair or a solid: a step that
//! would overlap either is not taken, so a person is touched only by a chair that moves
//! into them. Walls push nobody: paths are drawn clear of them. At the end of their path
//! a walker stands there. A walker is a cylinder (0.25 m radius, 1.75 m tall by default)
//! that the LiDAR and the camera see like any solid.
//!
//! Only the simulator and scoring code know where they are ([`Crowd::people`]); the robot
//! sees them as it sees everything, through its sensors.

use crate::geometry::{Outline, Rect, Solid, World};
use crate::rng::Rng;

/// A person as a scenario gives them.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkerSpec {
    pub name: String,
    /// Where they walk, in order (m, `map`); the first point is where they stand until
    /// `start_s`.
    pub path: Vec<[f64; 2]>,
    /// Their preferred walking speed (m/s); each walker's own is drawn within ±10 % of it
    /// from the run's seed.
    pub speed_mps: f64,
    /// When they set off (s).
    pub start_s: f64,
    pub radius_m: f64,
    pub height_m: f64,
}

impl WalkerSpec {
    /// A person of the default size walking `path` at `speed_mps` from the start.
    pub fn new(name: &str, path: Vec<[f64; 2]>, speed_mps: f64) -> Self {
        Self {
            name: name.to_owned(),
            path,
            speed_mps,
            start_s: 0.0,
            radius_m: 0.25,
            height_m: 1.75,
        }
    }

    pub fn starting_at(mut self, start_s: f64) -> Self {
        self.start_s = start_s;
        self
    }
}

/// The social force's constants (of the order of Helbing's; the chair pushes harder).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SocialForce {
    /// How fast a walker returns to their preferred velocity (s).
    pub tau_s: f64,
    /// Push off another person: strength (m/s²) and range (m) …
    pub people: (f64, f64),
    /// … and off the chair.
    pub chair: (f64, f64),
    /// Weight of what is behind a walker, against 1 for what is ahead.
    pub behind: f64,
    /// A walker never goes faster than this many times their preferred speed.
    pub max_over: f64,
    /// A path's point counts as reached this near (m).
    pub reach_m: f64,
    /// How much of a push from ahead also turns a walker aside.
    pub aside: f64,
}

impl Default for SocialForce {
    fn default() -> Self {
        Self {
            tau_s: 0.5,
            people: (3.0, 0.4),
            chair: (5.0, 0.4),
            behind: 0.35,
            max_over: 1.3,
            reach_m: 0.3,
            aside: 0.6,
        }
    }
}

/// Where a walker is now: for scoring, and for drawing the truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Person {
    pub name: String,
    pub at: [f64; 2],
    pub velocity: [f64; 2],
    pub radius_m: f64,
}

#[derive(Debug, Clone)]
struct Walker {
    spec: WalkerSpec,
    /// The scenario object they are, for contacts.
    object: usize,
    at: [f64; 2],
    velocity: [f64; 2],
    /// Their own preferred speed (m/s).
    speed: f64,
    /// The path's point they walk toward; `path.len()` once there.
    next: usize,
}

/// Everyone who walks in a run.
#[derive(Debug, Clone, Default)]
pub struct Crowd {
    force: SocialForce,
    walkers: Vec<Walker>,
    /// Their solids as of the last step, for the sensors and the contacts.
    solids: Vec<Solid>,
}

impl Crowd {
    /// `specs` as objects `first_object`, `first_object + 1`, …; each one's pace drawn
    /// from `rng`.
    pub fn new(specs: &[WalkerSpec], first_object: usize, rng: &mut Rng) -> Self {
        let mut crowd = Self::default();
        for spec in specs {
            crowd.add(spec.clone(), first_object + crowd.walkers.len(), rng);
        }
        crowd
    }

    /// One more walker, as object `object`.
    pub fn add(&mut self, spec: WalkerSpec, object: usize, rng: &mut Rng) {
        let speed = spec.speed_mps * (1.0 + 0.1 * (2.0 * rng.uniform() - 1.0));
        let at = spec.path.first().copied().unwrap_or_default();
        self.walkers.push(Walker {
            next: usize::from(spec.path.len() > 1),
            spec,
            object,
            at,
            velocity: [0.0; 2],
            speed,
        });
        self.place();
    }

    pub fn is_empty(&self) -> bool {
        self.walkers.is_empty()
    }

    /// The walkers as solids now.
    pub fn solids(&self) -> &[Solid] {
        &self.solids
    }

    /// Where everyone is and how they move.
    pub fn people(&self) -> Vec<Person> {
        self.walkers
            .iter()
            .map(|w| Person {
                name: w.spec.name.clone(),
                at: w.at,
                velocity: w.velocity,
                radius_m: w.spec.radius_m,
            })
            .collect()
    }

    fn place(&mut self) {
        self.solids = self
            .walkers
            .iter()
            .map(|w| {
                let outline = Outline::Circle {
                    center: w.at,
                    radius: w.spec.radius_m,
                };
                Solid::new(w.object, outline, 0.0, w.spec.height_m, 90)
            })
            .collect();
    }

    /// Advances everyone by `dt` to time `t + dt`, the chair's footprint at `chair`; no
    /// step is taken into the chair or into a solid of `world` (`height_m`: the band a
    /// walker fills).
    pub fn step(&mut self, t: f64, dt: f64, chair: &Rect, world: &World) {
        if self.walkers.is_empty() {
            return;
        }
        let f = self.force;
        let now: Vec<([f64; 2], f64)> = self
            .walkers
            .iter()
            .map(|w| (w.at, w.spec.radius_m))
            .collect();
        for (i, w) in self.walkers.iter_mut().enumerate() {
            if t < w.spec.start_s || w.next >= w.spec.path.len() {
                w.velocity = [0.0; 2];
                continue;
            }
            let mut target = w.spec.path[w.next];
            if dist(w.at, target) < f.reach_m {
                w.next += 1;
                if w.next >= w.spec.path.len() {
                    w.velocity = [0.0; 2];
                    continue;
                }
                target = w.spec.path[w.next];
            }
            let to = sub(target, w.at);
            let e = scale(to, 1.0 / norm(to).max(1e-9));
            // Toward the path at their own pace …
            let mut acc = scale(sub(scale(e, w.speed), w.velocity), 1.0 / f.tau_s);
            // … off the others …
            let weigh = |n: [f64; 2]| {
                let cos = -(n[0] * e[0] + n[1] * e[1]);
                f.behind + (1.0 - f.behind) * 0.5 * (1.0 + cos)
            };
            // A push from something ahead also turns them aside, to the side of its
            // centre they are on already (the right when within 10 cm of squarely behind
            // it), as people step round what is in the way rather than stop before it.
            let right = [e[1], -e[0]];
            let aside = |n: [f64; 2], push: f64, centre: [f64; 2]| {
                let ahead = -(n[0] * e[0] + n[1] * e[1]);
                let offset = sub(w.at, centre);
                let lateral = offset[0] * right[0] + offset[1] * right[1];
                let side = if lateral.abs() < 0.1 {
                    1.0
                } else {
                    lateral.signum()
                };
                let mut a = scale(n, push * weigh(n));
                if ahead > 0.0 {
                    a = add(a, scale(right, side * push * ahead * f.aside));
                }
                a
            };
            for (j, (at, r)) in now.iter().enumerate() {
                if j == i {
                    continue;
                }
                let d = dist(w.at, *at).max(1e-6);
                let n = scale(sub(w.at, *at), 1.0 / d);
                let push = f.people.0 * ((w.spec.radius_m + r - d) / f.people.1).exp();
                acc = add(acc, aside(n, push, *at));
            }
            // … and off the chair, from the nearest point of its footprint.
            let near = nearest_on(chair, w.at);
            let d = dist(w.at, near).max(1e-6);
            let n = scale(sub(w.at, near), 1.0 / d);
            let push = f.chair.0 * ((w.spec.radius_m - d) / f.chair.1).exp();
            acc = add(acc, aside(n, push, chair.center));
            let mut v = add(w.velocity, scale(acc, dt));
            let top = f.max_over * w.speed;
            let speed = norm(v);
            if speed > top {
                v = scale(v, top / speed);
            }
            let next = add(w.at, scale(v, dt));
            let body = Solid::new(
                w.object,
                Outline::Circle {
                    center: next,
                    radius: w.spec.radius_m,
                },
                0.0,
                w.spec.height_m,
                90,
            );
            let square = Rect::new(next, 0.0, w.spec.radius_m, w.spec.radius_m);
            let blocked = body.overlaps(chair)
                || now
                    .iter()
                    .enumerate()
                    .any(|(j, (at, r))| j != i && dist(next, *at) < w.spec.radius_m + r)
                || world
                    .solids
                    .iter()
                    .any(|s| s.z_min < w.spec.height_m && s.z_max > 0.05 && s.overlaps(&square));
            if blocked {
                w.velocity = [0.0; 2];
            } else {
                w.at = next;
                w.velocity = v;
            }
        }
        self.place();
    }
}

/// The point of `rect` nearest `p` (`p` itself when inside).
fn nearest_on(rect: &Rect, p: [f64; 2]) -> [f64; 2] {
    let (s, c) = rect.yaw.sin_cos();
    let d = sub(p, rect.center);
    let local = [c * d[0] + s * d[1], -s * d[0] + c * d[1]];
    let q = [
        local[0].clamp(-rect.half_length, rect.half_length),
        local[1].clamp(-rect.half_width, rect.half_width),
    ];
    [
        rect.center[0] + c * q[0] - s * q[1],
        rect.center[1] + s * q[0] + c * q[1],
    ]
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}

fn scale(a: [f64; 2], k: f64) -> [f64; 2] {
    [a[0] * k, a[1] * k]
}

fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    norm(sub(a, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn far_chair() -> Rect {
        Rect::new([100.0, 100.0], 0.0, 0.435, 0.32)
    }

    fn run(crowd: &mut Crowd, chair: &Rect, seconds: f64) -> f64 {
        let world = World::default();
        let mut closest = f64::INFINITY;
        let steps = (seconds / 0.005).round() as usize;
        for k in 0..steps {
            crowd.step(k as f64 * 0.005, 0.005, chair, &world);
            let p = crowd.people();
            for (i, a) in p.iter().enumerate() {
                for b in &p[i + 1..] {
                    closest = closest.min(dist(a.at, b.at) - a.radius_m - b.radius_m);
                }
            }
        }
        closest
    }

    #[test]
    fn a_walker_follows_their_path_at_their_pace_and_stands_at_its_end() {
        let mut rng = Rng::new(3);
        let spec = WalkerSpec::new("a", vec![[0.0, 0.0], [5.0, 0.0], [5.0, 3.0]], 1.2);
        let mut crowd = Crowd::new(&[spec], 0, &mut rng);
        run(&mut crowd, &far_chair(), 2.0);
        let p = &crowd.people()[0];
        let speed = norm(p.velocity);
        assert!((1.08..=1.32).contains(&speed), "{speed}");
        assert!(p.at[1].abs() < 0.05 && p.at[0] > 1.6, "{:?}", p.at);
        run(&mut crowd, &far_chair(), 10.0);
        let p = &crowd.people()[0];
        assert!(dist(p.at, [5.0, 3.0]) < 0.35, "{:?}", p.at);
        assert_eq!(p.velocity, [0.0; 2]);
    }

    #[test]
    fn two_walkers_head_on_pass_each_other_without_touching() {
        let mut rng = Rng::new(4);
        let a = WalkerSpec::new("a", vec![[0.0, 0.0], [8.0, 0.05]], 1.2);
        let b = WalkerSpec::new("b", vec![[8.0, 0.0], [0.0, -0.05]], 1.2);
        let mut crowd = Crowd::new(&[a, b], 0, &mut rng);
        let closest = run(&mut crowd, &far_chair(), 12.0);
        let p = crowd.people();
        assert!(closest > 0.0, "they touched: {closest}");
        assert!(p[0].at[0] > 7.5 && p[1].at[0] < 0.5, "{p:?}");
    }

    #[test]
    fn a_walker_gives_way_to_the_chair_and_never_steps_into_it() {
        let mut rng = Rng::new(5);
        let chair = Rect::new([4.0, 0.0], 0.0, 0.435, 0.32);
        let a = WalkerSpec::new("a", vec![[0.0, 0.02], [8.0, 0.02]], 1.2);
        let mut crowd = Crowd::new(&[a], 0, &mut rng);
        let world = World::default();
        let mut gap = f64::INFINITY;
        for k in 0..2400 {
            crowd.step(k as f64 * 0.005, 0.005, &chair, &world);
            let p = &crowd.people()[0];
            gap = gap.min(dist(p.at, nearest_on(&chair, p.at)) - p.radius_m);
        }
        let p = &crowd.people()[0];
        assert!(gap > 0.0, "stepped into the chair: {gap}");
        assert!(p.at[0] > 7.0, "walked round it: {:?}", p.at);
    }
}
