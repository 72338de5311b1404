//! The people tracker on a seeded crowd: a 20 m × 8 m hall (its plan the robot's map), a
//! chair standing at its middle, and eight people walking between random points of the
//! floor for 60 s, each from the seed. At every LiDAR revolution the confirmed person
//! tracks are paired with the true people nearest first (within 0.5 m), counting only
//! people the sensors could see: within 6 m of the chair and not behind its rider. Prints
//! the position error of the pairs (median, p95), the misses (a person in view with no
//! track, after their first 2 s in view) and the false tracks (a person track with nobody
//! near), and the tracker's time per revolution.
//!
//! `cargo bench -p conav-sim --bench tracks` (seeds: `-- 1 2 3`; default 1 2 3).

use conav_protocol::{ChairId, Place, Pose2};
use conav_robot::planning::floors;
use conav_robot::stages::plan::MapData;
use conav_robot::NodeConfig;
use conav_sim::floor_plan::{self, FloorPlan};
use conav_sim::rng::Rng;
use conav_sim::walkers::WalkerSpec;
use conav_sim::{Harness, SimConfig};

const LENGTH_M: f64 = 20.0;
const WIDTH_M: f64 = 8.0;
const PEOPLE: usize = 8;
const SECONDS: f64 = 60.0;
const VIEW_M: f64 = 6.0;
const PAIR_M: f64 = 0.5;

fn crowd(seed: u64) -> Vec<WalkerSpec> {
    let mut rng = Rng::new(seed ^ 0x7ac5);
    let mut point = || {
        [
            0.6 + (LENGTH_M - 1.2) * rng.uniform(),
            0.6 + (WIDTH_M - 1.2) * rng.uniform(),
        ]
    };
    (0..PEOPLE)
        .map(|i| {
            let path: Vec<[f64; 2]> = (0..12).map(|_| point()).collect();
            WalkerSpec::new(
                &format!("walker {i}"),
                path,
                1.0 + 0.3 * (i % 3) as f64 / 2.0,
            )
        })
        .collect()
}

struct Figures {
    errors: Vec<f64>,
    in_view: usize,
    missed: usize,
    false_tracks: usize,
    /// Of the false tracks, those with a person within 1 m (a second track on someone, or
    /// one that lost them), and those on what stands (a track no person came within 1 m of).
    near_someone: usize,
    revolutions: usize,
}

fn run(seed: u64) -> Figures {
    let grid = floors::hall(LENGTH_M, WIDTH_M);
    let middle = Pose2::new(LENGTH_M / 2.0, WIDTH_M / 2.0, 0.0);
    let places = vec![Place {
        name: "start".into(),
        pose: middle,
    }];
    let plan = FloorPlan {
        name: "crowd".into(),
        source: "benches/tracks.rs".into(),
        wall_height_m: 2.0,
        start: Some(middle),
        places: places.clone(),
    };
    let mut scenario = floor_plan::scenario(&grid, plan).expect("the hall");
    // Nobody starts on the chair.
    scenario.walkers = crowd(seed)
        .into_iter()
        .filter(|w| {
            let p = w.path[0];
            (p[0] - middle.x).hypot(p[1] - middle.y) > 1.5
        })
        .collect();
    let map = MapData {
        grid,
        destinations: places,
    };
    let cfg = NodeConfig::default();
    let mut h = Harness::with_map(
        &scenario,
        ChairId::new("crowd").unwrap(),
        seed,
        SimConfig::default(),
        cfg,
        map,
    );
    let mut f = Figures {
        errors: Vec::new(),
        in_view: 0,
        missed: 0,
        false_tracks: 0,
        near_someone: 0,
        revolutions: 0,
    };
    // When each person came into view (s).
    let mut since: Vec<Option<f64>> = vec![None; scenario.walkers.len()];
    while h.sim.time_s() < SECONDS {
        let out = h.step(Vec::new());
        if out.tracks.is_none() {
            continue;
        }
        f.revolutions += 1;
        let now = h.sim.time_s();
        let chair = h.truth().pose;
        let people = h.sim.people();
        let tracks = h.node.perception().people(now);
        let visible: Vec<bool> = people
            .iter()
            .map(|p| {
                let (dx, dy) = (p.at[0] - chair.x, p.at[1] - chair.y);
                let ahead = dx * chair.theta.cos() + dy * chair.theta.sin();
                dx.hypot(dy) <= VIEW_M && ahead > -0.3
            })
            .collect();
        // Pairs nearest first.
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, p) in people.iter().enumerate() {
            for (j, t) in tracks.iter().enumerate() {
                let d = (p.at[0] - t.at[0]).hypot(p.at[1] - t.at[1]);
                if d <= PAIR_M {
                    pairs.push((d, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (mut person_paired, mut track_paired) =
            (vec![false; people.len()], vec![false; tracks.len()]);
        for (d, i, j) in pairs {
            if !person_paired[i] && !track_paired[j] {
                person_paired[i] = true;
                track_paired[j] = true;
                f.errors.push(d);
            }
        }
        for (i, seen) in visible.iter().enumerate() {
            if !seen {
                since[i] = None;
                continue;
            }
            let from = *since[i].get_or_insert(now);
            if now - from >= 2.0 {
                f.in_view += 1;
                if !person_paired[i] {
                    f.missed += 1;
                }
            }
        }
        for (j, t) in tracks.iter().enumerate() {
            if track_paired[j] {
                continue;
            }
            f.false_tracks += 1;
            if people
                .iter()
                .any(|p| (p.at[0] - t.at[0]).hypot(p.at[1] - t.at[1]) <= 1.0)
            {
                f.near_someone += 1;
            }
        }
    }
    f
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(((v.len() as f64 - 1.0) * q).round() as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

fn main() {
    let seeds: Vec<u64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let seeds = if seeds.is_empty() {
        vec![1, 2, 3]
    } else {
        seeds
    };
    println!(
        "people tracker: {PEOPLE} walkers in a {LENGTH_M} m × {WIDTH_M} m hall, the chair standing \
         at its middle, {SECONDS} s a seed"
    );
    for seed in seeds {
        let mut f = run(seed);
        println!(
            "seed {seed}: position error median {:.3} m, p95 {:.3} m ({} pairs); missed {} of \
             {} people-revolutions in view ({:.1} %); {} false person tracks in {} revolutions \
             ({} with someone within 1 m)",
            quantile(&mut f.errors, 0.5),
            quantile(&mut f.errors, 0.95),
            f.errors.len(),
            f.missed,
            f.in_view,
            100.0 * f.missed as f64 / f.in_view.max(1) as f64,
            f.false_tracks,
            f.revolutions,
            f.near_someone,
        );
    }
}
