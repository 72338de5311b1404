//! The shared MPC in a receding-horizon run: N = 25, dt = 0.1 s, 150 steps along a straight
//! reference at 0.8 m/s with 20 circular obstacles (radius 0.3 m; chair radius 0.45 m)
//! scattered over x ∈ [2, 30] m, y ∈ [−1, 1] m, each a CBF row at every step.
//!
//! Criterion times one receding-horizon step (a solve, then the unicycle moves on); before
//! that the run is timed solve by solve and the median and p99 are printed, with how far
//! the tenth run got, how near the chair came to an obstacle and the largest barrier
//! slack. `CONAV_MPC_PLAIN_BARRIERS=1` runs it with the untilted barriers, for comparison.

use std::time::Instant;

use conav_protocol::{Pose2, Twist2};
use conav_robot::control::mpc::{step, Mpc, MpcConfig, Obstacle};
use criterion::{criterion_group, criterion_main, Criterion};

/// The obstacles of the benchmark, from a fixed linear congruential sequence.
fn obstacles() -> Vec<Obstacle> {
    let mut state: u64 = 0x2545_F491_4F6C_DD1D;
    let mut uniform = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..20)
        .map(|_| {
            let x = 2.0 + 28.0 * uniform();
            Obstacle::moving([x, -1.0 + 2.0 * uniform()], 0.3, [0.0; 2])
        })
        .collect()
}

struct Run {
    mpc: Mpc,
    cfg: MpcConfig,
    obstacles: Vec<Obstacle>,
    state: Pose2,
    command: Twist2,
    steps: usize,
    iterations: u64,
    /// The nearest the chair's circle came to an obstacle's (m; < 0: inside), and the
    /// largest barrier slack a solution used.
    clearance: f64,
    slack: f64,
}

impl Run {
    fn new() -> Self {
        let cfg = MpcConfig {
            chair_radius_m: 0.45,
            tangent_barriers: std::env::var_os("CONAV_MPC_PLAIN_BARRIERS").is_none(),
            ..MpcConfig::default()
        };
        Self {
            mpc: Mpc::new(cfg),
            cfg,
            obstacles: obstacles(),
            state: Pose2::default(),
            command: Twist2::default(),
            steps: 0,
            iterations: 0,
            clearance: f64::INFINITY,
            slack: 0.0,
        }
    }

    /// One receding-horizon step; starts over after 150.
    fn step(&mut self) -> bool {
        if self.steps == 150 {
            self.state = Pose2::default();
            self.command = Twist2::default();
            self.mpc.reset();
            self.steps = 0;
        }
        let x0 = self.state.x;
        let reference: Vec<Pose2> = (0..=self.cfg.horizon)
            .map(|k| Pose2::new(x0 + 0.8 * self.cfg.dt_s * k as f64, 0.0, 0.0))
            .collect();
        let ok = match self
            .mpc
            .solve(self.state, self.command, &reference, &self.obstacles)
        {
            Ok(sol) => {
                self.command = sol.command;
                self.iterations += u64::from(sol.report.iterations);
                self.slack = self.slack.max(sol.report.slack_max);
                true
            }
            Err(_) => {
                self.command = Twist2::default();
                false
            }
        };
        self.state = step(self.state, self.command, self.cfg.dt_s);
        self.steps += 1;
        for o in &self.obstacles {
            let d = (self.state.x - o.x).hypot(self.state.y - o.y) - o.radius;
            self.clearance = self.clearance.min(d - self.cfg.chair_radius_m);
        }
        ok
    }
}

fn percentiles() {
    let mut run = Run::new();
    let mut times = Vec::new();
    let mut failed = 0;
    for _ in 0..(150 * 10) {
        let t = Instant::now();
        if !run.step() {
            failed += 1;
        }
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let at = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
    eprintln!(
        "mpc receding horizon, {} solves: median {:.3} ms, p99 {:.3} ms, max {:.3} ms, {failed} failed (fallbacks), {:.1} iterations on average; final x = {:.1} m, nearest {:.3} m from an obstacle (chair radius {:.2} m), largest slack {:.3} m",
        times.len(),
        at(0.5),
        at(0.99),
        at(1.0),
        run.iterations as f64 / times.len() as f64,
        run.state.x,
        run.clearance,
        run.cfg.chair_radius_m,
        run.slack
    );
}

fn mpc_step(c: &mut Criterion) {
    percentiles();
    let mut run = Run::new();
    c.bench_function("mpc_receding_horizon_step_n25_20_obstacles", |b| {
        b.iter(|| run.step())
    });
}

criterion_group!(benches, mpc_step);
criterion_main!(benches);
