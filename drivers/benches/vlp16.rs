//! Decoding one VLP-16 revolution (75 data packets of the real capture's excerpt) into the
//! node's cloud, on one core: every packet checked, its 384 returns decoded and placed,
//! the revolution cut and handed over. Prints the median and p99 of 2,000 revolutions
//! (target ≤ 0.5 ms), then criterion's estimate.

use std::path::Path;
use std::time::Instant;

use conav_drivers::pcap::Reader;
use conav_drivers::velodyne::DATA_PORT;
use conav_drivers::{LidarSetup, Vlp16};
use conav_robot::hal::Lidar;
use criterion::{criterion_group, criterion_main, Criterion};

/// 75 consecutive data packets and their arrival times.
fn packets() -> Vec<(f64, Vec<u8>)> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/vlp16-excerpt.pcap");
    let mut reader = Reader::open(&path).expect("the committed excerpt");
    let mut out = Vec::new();
    while let Some(d) = reader.next_datagram().expect("a readable capture") {
        if d.dst_port == DATA_PORT && out.len() < 75 {
            out.push((d.time, d.payload));
        }
    }
    out
}

/// One revolution's packets through a driver, its cloud taken (the driver's cut is set
/// at the first packet's azimuth, so each pass completes one).
fn revolution(driver: &mut Vlp16, packets: &[(f64, Vec<u8>)], base: f64) -> usize {
    for (t, p) in packets {
        driver
            .datagram(DATA_PORT, p, base + t)
            .expect("a real packet");
    }
    driver.take_cloud().map_or(0, |c| c.points.len())
}

fn bench(c: &mut Criterion) {
    let packets = packets();
    let first_azimuth = f64::from(u16::from_le_bytes([packets[0].1[2], packets[0].1[3]])) * 0.01;
    let setup = LidarSetup {
        cut_azimuth_deg: first_azimuth,
        ..LidarSetup::default()
    };
    let mut driver = Vlp16::new(setup);
    revolution(&mut driver, &packets, 0.0);
    let mut times = Vec::new();
    let mut points = 0;
    for k in 1..=2000 {
        let t0 = Instant::now();
        points = revolution(&mut driver, &packets, k as f64 * 0.1);
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "one revolution (75 packets, {points} points): median {:.3} ms, p99 {:.3} ms",
        times[times.len() / 2],
        times[times.len() * 99 / 100]
    );
    let mut k = 2000;
    c.bench_function("vlp16/revolution_75_packets", |b| {
        b.iter(|| {
            k += 1;
            revolution(&mut driver, &packets, k as f64 * 0.1)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
