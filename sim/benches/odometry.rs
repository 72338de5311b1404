//! The LiDAR-inertial odometry per simulated VLP-16 revolution (16 × 1,800 returns before
//! thinning) of the study corridor, on one core.
//!
//! A 40 s autonomous run from `start` toward `end` is recorded; its cycles are then fed to a
//! fresh localisation stage, and every revolution's registration (pre-processing,
//! de-skewing, ICP, map update) is timed; median and p99 are printed. Criterion then times
//! the registration of one mid-run revolution from the state just before it.

use std::time::Instant;

use conav_protocol::{ChairId, Command, GoalCommand, Mode};
use conav_robot::stages::localise::Localiser;
use conav_robot::{Inputs, NodeConfig};
use conav_sim::mapping::on_survey;
use conav_sim::resolve;
use criterion::{criterion_group, criterion_main, BatchSize, Criterion};

fn recorded_run() -> (NodeConfig, conav_protocol::Pose2, Vec<Inputs>) {
    let corridor = resolve("corridor").expect("the built-in corridor");
    let mut h = on_survey(&corridor, ChairId::new("bench").unwrap(), 7).recording();
    let goal = Command::Goal(GoalCommand {
        destination: Some("end".into()),
        ..GoalCommand::default()
    });
    while h.sim.time_s() < 40.0 {
        let t = h.sim.time_s();
        let cmds = if (2.0..2.0 + h.period_s() - 1e-9).contains(&t) {
            vec![Command::Mode(Mode::Autonomous), goal.clone()]
        } else {
            Vec::new()
        };
        h.step(cmds);
    }
    let rec = h.take_recording().expect("recording was on");
    let start = rec.header.initial_pose.unwrap_or_default();
    (rec.header.config, start, rec.cycles)
}

fn localiser(cfg: &NodeConfig, start: conav_protocol::Pose2) -> Localiser {
    Localiser::new(cfg.geometry, start, cfg.localise)
}

fn bench(c: &mut Criterion) {
    let (cfg, start, cycles) = recorded_run();
    let body = cfg.perception.obstacles.self_body;
    let mut loc = localiser(&cfg, start);
    let mut times = Vec::new();
    let mut points = 0usize;
    let mut iterations = 0usize;
    let mut before_mid = None;
    for (k, inputs) in cycles.iter().enumerate() {
        loc.update(inputs.now, inputs.encoders, &inputs.imu);
        if let Some(cloud) = &inputs.cloud {
            if k >= cycles.len() / 2 && before_mid.is_none() {
                before_mid = Some((loc.clone(), cloud.clone()));
            }
            let t0 = Instant::now();
            let report = loc
                .register(inputs.now, cloud, body, &mut Vec::new())
                .cloned();
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            points += report.as_ref().map_or(0, |r| r.points);
            iterations += report.map_or(0, |r| r.iterations);
        }
    }
    times.sort_by(f64::total_cmp);
    let pick = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
    eprintln!(
        "LiDAR odometry, {} revolutions of the corridor ({} points each after thinning, {:.1} ICP iterations): median {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        times.len(),
        points / times.len().max(1),
        iterations as f64 / times.len().max(1) as f64,
        pick(0.5),
        pick(0.99),
        times.last().copied().unwrap_or(0.0)
    );
    let (state, cloud) = before_mid.expect("a mid-run revolution");
    c.bench_function("lidar_odometry_one_revolution", |b| {
        b.iter_batched(
            || state.clone(),
            |mut loc| {
                loc.register(0.0, &cloud, body, &mut Vec::new());
                loc
            },
            BatchSize::LargeInput,
        )
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);
