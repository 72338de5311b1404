//! The simulator's sensor models against what the real sensors recorded.

use std::path::Path;

use conav_drivers::pcap::Reader;
use conav_drivers::velodyne::{DataPacket, Model, DATA_PORT};

/// The scatter of a capture's ranges (m), robustly: along each ring, three consecutive
/// returns on a smooth surface (1–20 m, ranges within 5 % of each other) have a second
/// difference r₀ − 2r₁ + r₂ that is noise alone (the surface's own curve over 0.4° is far
/// below a millimetre), of variance 6σ²; σ is its median magnitude / (0.6745·√6). Texture,
/// edges and the 2 mm resolution only add to it, so it bounds the sensor's noise from above.
/// (σ, triples used).
fn range_scatter(path: &Path) -> (f64, usize) {
    let mut reader = Reader::open(path).unwrap();
    let mut rings: Vec<Vec<(u16, f64)>> = vec![Vec::new(); 16];
    let mut points = Vec::new();
    while let Some(d) = reader.next_datagram().unwrap() {
        if d.dst_port != DATA_PORT {
            continue;
        }
        points.clear();
        DataPacket::parse(&d.payload, Model::Vlp16)
            .unwrap()
            .points(&mut points);
        for p in &points {
            let r = f64::from(p.x.hypot(p.y).hypot(p.z));
            rings[usize::from(p.ring)].push((p.azimuth, r));
        }
    }
    let mut second: Vec<f64> = Vec::new();
    for ring in &rings {
        for w in ring.windows(3) {
            let step = |a: u16, b: u16| (i32::from(b) - i32::from(a)).rem_euclid(36000);
            let adjacent = step(w[0].0, w[1].0) <= 50 && step(w[1].0, w[2].0) <= 50;
            let r = [w[0].1, w[1].1, w[2].1];
            let near = r.iter().all(|r| (1.0..=20.0).contains(r));
            if adjacent && near && (r[2] - r[0]).abs() < 0.05 * r[1] {
                second.push((r[0] - 2.0 * r[1] + r[2]).abs());
            }
        }
    }
    second.sort_by(f64::total_cmp);
    let median = second[second.len() / 2];
    (median / (0.6745 * 6f64.sqrt()), second.len())
}

#[test]
fn the_simulated_lidar_is_at_least_as_noisy_as_the_real_one() {
    let simulated = conav_sim::lidar::LidarModel::default().noise_std_m;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut captures = vec![root.join("drivers/tests/fixtures/vlp16-excerpt.pcap")];
    let whole = root.join("../shared/data/vlp16/VLP_16_Single.pcap");
    if whole.exists() {
        captures.push(whole);
    } else {
        eprintln!(
            "{} is absent: only the committed excerpt is measured",
            whole.display()
        );
    }
    for path in captures {
        let (sigma, used) = range_scatter(&path);
        eprintln!(
            "{}: range scatter σ ≈ {:.1} mm over {used} triples; the simulator's {:.1} mm",
            path.display(),
            sigma * 1e3,
            simulated * 1e3
        );
        assert!(used > 10_000, "{used} triples");
        assert!(sigma > 0.002 && sigma <= simulated, "{sigma}");
    }
}
