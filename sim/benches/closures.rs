//! The control cycle's wall time while a loop closure is solved, in the cycle and off it.
//!
//! The ring is mapped as `sim/tests/loop_closure.rs` maps it (once round and on, a local
//! map of 8 m): once with each closure solved within the revolution that found it, once
//! with a worker thread solving it off the cycle (`localise.keyframes.off_cycle`). Every
//! node cycle is timed; printed are the median, p99, p99.9 and the longest, the cycles
//! over the 20 ms period, and the longest cycle within a second of each closure, with the
//! end error each drive left.
//! `cargo bench -p conav-sim --bench closures`.

use std::time::Instant;

use conav_protocol::ChairId;
use conav_robot::slam::closures::Closures;
use conav_robot::NodeConfig;
use conav_sim::mapping::{map_on, places};
use conav_sim::{resolve, Harness, MapSource, SimConfig};

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn drive(off_cycle: bool) {
    let ring = resolve("ring").expect("the built-in ring");
    let mut cfg = NodeConfig::default();
    cfg.localise.lio.map_radius_m = 8.0;
    cfg.localise.keyframes.off_cycle = off_cycle;
    let mut h = Harness::build(
        &ring,
        ChairId::new("bench").unwrap(),
        81,
        SimConfig::default(),
        cfg,
        MapSource::Mapping,
    )
    .timed();
    if off_cycle {
        h = h.solving_closures(Closures::worker().expect("a thread"));
    }
    let route = places(&ring, &["b", "c", "end", "start", "b"]);
    let started = Instant::now();
    let (built, mut h) = map_on(h, &ring, &route, 120.0, |_| {}).expect("a map");
    let wall = started.elapsed().as_secs_f64();
    let times = h.take_timings();
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    let ms = |s: f64| s * 1e3;
    let over = times.iter().filter(|t| **t > 0.02).count();
    // The slowest cycles, where the closures were (in the cycle: the one that solved it).
    let mut slowest: Vec<(usize, f64)> = times.iter().copied().enumerate().collect();
    slowest.sort_by(|a, b| b.1.total_cmp(&a.1));
    let top: Vec<String> = (slowest.iter().take(3))
        .map(|(i, t)| format!("{:.1} ms at {:.2} s", ms(*t), *i as f64 * 0.02))
        .collect();
    println!(
        "{}: {} cycles in {wall:.1} s; per cycle median {:.2} ms, p99 {:.2} ms, p99.9 {:.2} ms, max {:.1} ms; {over} over 20 ms; slowest {}; {} closure(s), end error {:.3} m",
        if off_cycle { "off the cycle (a worker)" } else { "in the cycle" },
        times.len(),
        ms(quantile(&sorted, 0.5)),
        ms(quantile(&sorted, 0.99)),
        ms(quantile(&sorted, 0.999)),
        ms(*sorted.last().unwrap_or(&0.0)),
        top.join(", "),
        built.loop_closures,
        built.end_error_m,
    );
}

fn main() {
    drive(false);
    drive(true);
}
