//! `conav accuracy --anywhere N`: can a chair switched on anywhere on its map find itself?
//! N poses drawn at random on the map's free floor, each heading at random; at each, one
//! simulated VLP-16 revolution from a chair standing still, and the localisation's search
//! of the whole map (`conav_robot::slam::anywhere`) from it, advanced a budget at a time as
//! the node does once a revolution. Scored against the drawn pose, which only this scoring
//! code sees.

use std::time::Instant;

use anyhow::Result;
use conav_protocol::grid::{FREE, OCCUPIED};
use conav_protocol::Pose2;
use conav_robot::geometry::wrap_angle;
use conav_robot::slam::anywhere::{Hypotheses, Verdict};
use conav_robot::slam::LidarOdometry;
use conav_robot::{MapData, NodeConfig};
use conav_sim::raster::rasterize;
use conav_sim::rng::Rng;
use conav_sim::{Scenario, Sim, SimConfig};

/// A found pose this near the truth is at the right place (m, rad); one farther is wrong.
const RIGHT_M: f64 = 0.3;
const RIGHT_RAD: f64 = 0.09;
/// Drawn poses keep this far from every true solid (m): where a chair can stand.
const STAND_CLEAR_M: f64 = 0.45;

pub fn run(scenario: &Scenario, map: &MapData, starts: usize, seed: u64) -> Result<()> {
    let model = SimConfig::default();
    let truth = rasterize(
        &scenario.world,
        0.05,
        model.chair.clearance_m,
        model.chair.height_m,
        0.5,
    );
    // The cells where a chair can stand: clear of every true solid, and free on the map.
    let clear = (STAND_CLEAR_M / 0.05).ceil() as i64;
    let occupied = |cx: i64, cy: i64| {
        cx < 0
            || cy < 0
            || truth
                .get(cx as u32, cy as u32)
                .is_none_or(|c| c == OCCUPIED)
    };
    let mut standing = Vec::new();
    for cy in 0..i64::from(truth.height) {
        for cx in 0..i64::from(truth.width) {
            let (x, y) = truth.center_of(cx as u32, cy as u32);
            let on_map = map
                .grid
                .cell_of(x, y)
                .and_then(|(mx, my)| map.grid.get(mx, my))
                == Some(FREE);
            if !on_map {
                continue;
            }
            let near = (-clear..=clear).any(|dy| {
                (-clear..=clear)
                    .any(|dx| dx * dx + dy * dy <= clear * clear && occupied(cx + dx, cy + dy))
            });
            if !near {
                standing.push((x, y));
            }
        }
    }
    anyhow::ensure!(
        !standing.is_empty(),
        "{}: no free floor on the map to place a chair on",
        scenario.name
    );

    let cfg = NodeConfig::default();
    let o = &cfg.perception.obstacles;
    let built = Instant::now();
    let mut lio = LidarOdometry::new(cfg.localise.lio, None);
    lio.localise_in(
        &map.grid,
        None,
        cfg.localise.check,
        [o.floor_clearance_m, o.max_height_m],
    );
    let index_s = built.elapsed().as_secs_f64();
    let sim = Sim::new(scenario, model, seed);
    let mut rng = Rng::new(seed);
    let accept = cfg.localise.check.accept_fit;
    let anywhere = cfg.localise.check.anywhere;
    let (mut right, mut wrong, mut ambiguous, mut unfit) = (0, 0, 0, 0);
    let (mut times, mut calls, mut errors) = (Vec::new(), Vec::new(), Vec::new());
    println!(
        "{}: {} × {} cells at {} m; the index built in {:.0} ms; {} places a chair can stand",
        scenario.name,
        map.grid.width,
        map.grid.height,
        map.grid.resolution_m,
        1e3 * index_s,
        standing.len()
    );
    let scan_at = |pose: Pose2, stamp: f64, rng: &mut Rng| {
        let body = [conav_sim::sim::self_body_at(pose)];
        model.lidar.full_scan(sim.scene(), &body, pose, stamp, rng)
    };
    let right_pose = |p: Pose2, truth: Pose2| {
        (p.x - truth.x).hypot(p.y - truth.y) <= RIGHT_M
            && wrap_angle(p.theta - truth.theta).abs() <= RIGHT_RAD
    };
    let mut turned_s = Vec::new();
    let (mut after_turn, mut wrong_after_turn, mut still_alike) = (0, 0, 0);
    for k in 0..starts {
        let (x, y) = standing[(rng.next_u64() % standing.len() as u64) as usize];
        let pose = Pose2::new(x, y, wrap_angle(std::f64::consts::TAU * rng.uniform()));
        let stamp = 1000.0 * k as f64;
        let cloud = scan_at(pose, stamp, &mut rng);
        lio.restart();
        let standing_still = |_: f64| Some(Pose2::default());
        let Some(first) = lio.process(&cloud, standing_still, o.self_body, Pose2::default()) else {
            unfit += 1;
            continue;
        };
        let Some(mut search) = lio.search_anywhere() else {
            unfit += 1;
            continue;
        };
        let started = Instant::now();
        let mut n = 1;
        let band = lio.band().to_vec();
        while !lio.advance(&mut search, &band) {
            n += 1;
        }
        let decided = search.decision();
        times.push(started.elapsed().as_secs_f64());
        calls.push(n);
        match decided {
            Some(d) if d.fit >= accept && d.unique() => {
                if right_pose(d.pose, pose) {
                    right += 1;
                    errors.push((d.pose.x - pose.x).hypot(d.pose.y - pose.y));
                } else {
                    wrong += 1;
                    println!(
                        "  WRONG: at ({:.2}, {:.2}, {:.0}°) it found ({:.2}, {:.2}, {:.0}°), fit {:.0} %",
                        pose.x,
                        pose.y,
                        pose.theta.to_degrees(),
                        d.pose.x,
                        d.pose.y,
                        d.pose.theta.to_degrees(),
                        100.0 * d.fit
                    );
                }
            }
            Some(d) if d.fit >= accept => {
                // Places alike: the chair turns in place at 0.5 rad/s, its wheels telling
                // the turn (as the wheel odometry would), and the places are followed.
                ambiguous += 1;
                let mut places = Hypotheses::new(&d, anywhere);
                let mut verdict = Verdict::Following(places.len());
                let mut r = 0;
                while let Verdict::Following(_) = verdict {
                    r += 1;
                    if r > 200 {
                        break;
                    }
                    let turn = 0.05 * f64::from(r);
                    let now = Pose2::new(pose.x, pose.y, wrap_angle(pose.theta + turn));
                    let t = stamp + 0.1 * f64::from(r);
                    let cloud = scan_at(now, t, &mut rng);
                    let wheels = move |_: f64| Some(Pose2::new(0.0, 0.0, turn));
                    let Some(report) = lio.process(&cloud, wheels, o.self_body, Pose2::default())
                    else {
                        break;
                    };
                    let motion =
                        conav_robot::geometry::relative(first.map_from_base, report.map_from_base);
                    let seen = lio.spread_band();
                    verdict = places.observe(motion, |p| lio.fit_of(&seen, p), accept);
                    if let Verdict::Found(leader) = verdict {
                        let found = lio.refine(lio.band(), leader).map_or(leader, |r| r.0);
                        if right_pose(found, now) {
                            after_turn += 1;
                            errors.push((found.x - now.x).hypot(found.y - now.y));
                            turned_s.push(0.1 * f64::from(r));
                        } else {
                            wrong_after_turn += 1;
                            println!(
                                "  WRONG after turning: at ({:.2}, {:.2}) it found ({:.2}, {:.2})",
                                now.x, now.y, found.x, found.y
                            );
                        }
                    }
                }
                if !matches!(verdict, Verdict::Found(_)) {
                    still_alike += 1;
                }
            }
            _ => unfit += 1,
        }
    }
    let pct = |v: &[f64], q: f64| -> f64 {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v.get(((v.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let revolutions: Vec<f64> = calls.iter().map(|&n| f64::from(n)).collect();
    println!(
        "{}: {starts} starts, standing still: {right} found from one revolution, {wrong} wrong; {ambiguous} with places alike; {unfit} said nothing fits",
        scenario.name
    );
    println!(
        "  of those with places alike, turning in place at 0.5 rad/s: {after_turn} found (after {:.1} s median, {:.1} s max), {wrong_after_turn} wrong, {still_alike} still alike after 20 s",
        pct(&turned_s, 0.5),
        pct(&turned_s, 1.0)
    );
    println!(
        "  search: median {:.0} ms, p95 {:.0} ms, max {:.0} ms of one core; {:.0} revolutions median, {:.0} max at the budget of {} squares (÷ 10 Hz: seconds)",
        1e3 * pct(&times, 0.5),
        1e3 * pct(&times, 0.95),
        1e3 * pct(&times, 1.0),
        pct(&revolutions, 0.5),
        pct(&revolutions, 1.0),
        cfg.localise.check.anywhere.budget
    );
    if !errors.is_empty() {
        println!(
            "  position error of those found: median {:.3} m, max {:.3} m",
            pct(&errors, 0.5),
            pct(&errors, 1.0)
        );
    }
    Ok(())
}
