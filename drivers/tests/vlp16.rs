//! The VLP-16 driver on a real capture: an excerpt committed beside this file (its first
//! 202 frames, 170 data packets; tests/fixtures/README.md) always, and the whole capture at
//! ../shared/data/vlp16/VLP_16_Single.pcap when this checkout has it beside it.

use std::path::{Path, PathBuf};

use conav_drivers::pcap::Reader;
use conav_drivers::velodyne::{DataPacket, Model, ReturnMode, DATA_PORT, POSITION_PORT};
use conav_drivers::{LidarSetup, Vlp16};
use conav_protocol::Pose2;
use conav_robot::slam::{LidarOdometry, LioConfig};
use proptest::prelude::*;

fn excerpt() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/vlp16-excerpt.pcap")
}

/// The whole capture, if it is where the project keeps its test data.
fn whole_capture() -> Option<PathBuf> {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/vlp16/VLP_16_Single.pcap");
    if path.exists() {
        Some(path)
    } else {
        eprintln!(
            "{} is absent: only the committed excerpt is tested",
            path.display()
        );
        None
    }
}

/// Every datagram of a capture through the driver: (driver, points decoded packet by
/// packet, data packets, position packets).
fn run(path: &Path) -> (Vlp16, usize, usize, usize) {
    let mut reader = Reader::open(path).unwrap();
    let mut driver = Vlp16::new(LidarSetup::default());
    let (mut decoded, mut data, mut position) = (0, 0, 0);
    let mut points = Vec::new();
    let mut first_time = None;
    while let Some(d) = reader.next_datagram().unwrap() {
        let t0 = *first_time.get_or_insert(d.time);
        if d.dst_port == DATA_PORT {
            data += 1;
            let packet = DataPacket::parse(&d.payload, Model::Vlp16)
                .unwrap_or_else(|e| panic!("data packet {data}: {e}"));
            assert_eq!(packet.mode, ReturnMode::Strongest);
            points.clear();
            packet.points(&mut points);
            decoded += points.len();
        } else if d.dst_port == POSITION_PORT {
            position += 1;
        }
        driver
            .datagram(d.dst_port, &d.payload, d.time - t0)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    driver.finish();
    assert_eq!(reader.skipped, 0, "every frame is UDP");
    (driver, decoded, data, position)
}

#[test]
fn the_first_block_is_the_one_the_capture_describes() {
    let mut reader = Reader::open(&excerpt()).unwrap();
    let first = loop {
        let d = reader.next_datagram().unwrap().expect("a data packet");
        if d.dst_port == DATA_PORT {
            break d;
        }
    };
    assert_eq!(
        &first.payload[..7],
        &[0xff, 0xee, 0xa7, 0x8b, 0x60, 0x02, 0x0d]
    );
    let packet = DataPacket::parse(&first.payload, Model::Vlp16).unwrap();
    assert_eq!(packet.product, 0x22);
    let mut points = Vec::new();
    packet.points(&mut points);
    // Block 0's first return: laser 0 (−15°, ring 0) at 0x0260 × 2 mm = 1.216 m, azimuth
    // 357.51°, reflectivity 13.
    let p = points[0];
    assert_eq!((p.azimuth, p.ring, p.intensity), (35751, 0, 13));
    let range = (p.x * p.x + p.y * p.y + p.z * p.z).sqrt();
    assert!((range - 1.216).abs() < 0.012, "range {range}");
    assert!(p.z < 0.0 && p.x > 1.0, "{p:?}");
}

#[test]
fn the_excerpt_assembles_into_revolutions_with_no_point_lost_or_doubled() {
    let (mut driver, decoded, data, position) = run(&excerpt());
    assert_eq!((data, position), (170, 32));
    assert_eq!(driver.stats.refused, 0);
    assert_eq!(driver.stats.lost, 0);
    let mut revolutions = Vec::new();
    while let Some(r) = driver.take_revolution() {
        revolutions.push(r);
    }
    let kept: usize = revolutions.iter().map(|r| r.cloud.points.len()).sum();
    assert_eq!(
        kept, decoded,
        "each decoded point in exactly one revolution"
    );
    let whole: Vec<_> = revolutions.iter().filter(|r| r.complete).collect();
    assert_eq!(whole.len(), 2, "two whole revolutions between partial ends");
    assert!(!revolutions[0].complete && !revolutions.last().unwrap().complete);
    for r in &whole {
        // About 75 packets of 384 returns over 0.1 s at 600 rpm; the sky and the floor
        // nearby give none (the capture's have about 14,000 each).
        assert!(
            (0.09..0.11).contains(&r.cloud.scan_duration_s),
            "{}",
            r.cloud.scan_duration_s
        );
        assert!(r.cloud.points.len() > 10_000, "{}", r.cloud.points.len());
        assert!(r
            .cloud
            .points
            .iter()
            .all(|p| p.t >= 0.0 && p.t <= r.cloud.scan_duration_s));
        assert!(r.cloud.points.iter().all(|p| p.ring < 16));
    }
    assert!(whole[1].cloud.stamp > whole[0].cloud.stamp);
}

#[test]
fn the_whole_capture_decodes_and_the_odometry_follows_it() {
    let Some(path) = whole_capture() else {
        return;
    };
    let (mut driver, decoded, data, position) = run(&path);
    assert_eq!((data, position), (827, 155));
    assert_eq!((driver.stats.refused, driver.stats.lost), (0, 0));
    let mut clouds = Vec::new();
    let mut kept = 0;
    while let Some(r) = driver.take_revolution() {
        kept += r.cloud.points.len();
        if r.complete {
            clouds.push(r.cloud);
        }
    }
    assert_eq!(kept, decoded);
    assert!(clouds.len() >= 10, "{} whole revolutions", clouds.len());
    // A hand-carried sensor: no wheels, so the prediction is "where it was" with a loose
    // prior, and the scans alone must carry the motion.
    let cfg = LioConfig {
        odom_sigma_m: 1.0,
        odom_sigma_rad: 1.0,
        odom_sigma_per_motion: 1.0,
        ..LioConfig::default()
    };
    let mut lio = LidarOdometry::new(cfg, None);
    let mut path = Vec::new();
    for (k, cloud) in clouds.iter().enumerate() {
        let report = lio
            .process(
                cloud,
                |_| Some(Pose2::default()),
                [0.0; 4],
                Pose2::default(),
            )
            .unwrap_or_else(|| panic!("revolution {k} gave no report"));
        assert!(
            k == 0 || report.trusted,
            "revolution {k} did not converge: {report:?}"
        );
        path.push(report.map_from_base);
    }
    eprintln!("the odometry's path on the capture (x m, y m, yaw °):");
    for p in &path {
        eprintln!("  {:7.3} {:7.3} {:7.2}", p.x, p.y, p.theta.to_degrees());
    }
}

#[test]
fn the_capture_sent_over_loopback_arrives_whole() {
    use conav_drivers::udp::UdpSource;
    let mut source = UdpSource::bind("127.0.0.1".parse().unwrap(), 0, Some(0)).unwrap();
    let ports = source.ports();
    let mut driver = Vlp16::new(LidarSetup {
        data_port: ports[0],
        position_port: ports[1],
        ..LidarSetup::default()
    });
    let sender = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut reader = Reader::open(&excerpt()).unwrap();
    let mut sent = 0;
    let start = std::time::Instant::now();
    let now = || start.elapsed().as_secs_f64();
    while let Some(d) = reader.next_datagram().unwrap() {
        let port = if d.dst_port == DATA_PORT {
            ports[0]
        } else {
            ports[1]
        };
        sender.send_to(&d.payload, ("127.0.0.1", port)).unwrap();
        sent += 1;
        if sent % 20 == 0 {
            source.poll(&mut driver, now).unwrap();
        }
    }
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    while driver.stats.data_packets + driver.stats.position_packets < sent
        && std::time::Instant::now() < deadline
    {
        source.poll(&mut driver, now).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert_eq!(
        (driver.stats.data_packets, driver.stats.position_packets),
        (170, 32)
    );
    assert_eq!(
        (driver.stats.lost, driver.stats.refused, source.odd_sizes),
        (0, 0, 0)
    );
    let whole = std::iter::from_fn(|| driver.take_revolution())
        .filter(|r| r.complete)
        .count();
    assert_eq!(whole, 2);
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 512,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Random bytes, and real packets cut or with bytes flipped: refused or decoded, never a
    /// panic, and every point the driver hands on is finite.
    #[test]
    fn no_packet_makes_the_driver_panic(
        cut in 0usize..1300,
        flips in proptest::collection::vec((0usize..1206, any::<u8>()), 0..8),
        noise in proptest::collection::vec(any::<u8>(), 0..1300),
        port in prop_oneof![Just(DATA_PORT), Just(POSITION_PORT), any::<u16>()],
    ) {
        let mut reader = Reader::open(&excerpt()).unwrap();
        let mut real = Vec::new();
        while let Some(d) = reader.next_datagram().unwrap() {
            if d.dst_port == DATA_PORT && real.len() < 3 {
                real.push(d.payload);
            }
        }
        let mut driver = Vlp16::new(LidarSetup {
            model: Model::Vlp16AnyProduct,
            ..LidarSetup::default()
        });
        let mut packet = real[1].clone();
        for (i, b) in &flips {
            packet[*i] = *b;
        }
        let _ = driver.datagram(DATA_PORT, &real[0], 0.0);
        let _ = driver.datagram(port, &packet, 0.001);
        let _ = driver.datagram(port, &packet[..cut.min(packet.len())], 0.002);
        let _ = driver.datagram(port, &noise, 0.003);
        let _ = driver.datagram(DATA_PORT, &real[2], 0.004);
        driver.finish();
        while let Some(r) = driver.take_revolution() {
            prop_assert!(r.cloud.points.iter().all(|p| p.x.is_finite() && p.y.is_finite() && p.z.is_finite() && p.t.is_finite()));
        }
    }

    /// A capture file cut anywhere or with bytes flipped: an error or datagrams, never a panic.
    #[test]
    fn no_capture_file_makes_the_reader_panic(
        cut in 0usize..6000,
        flips in proptest::collection::vec((0usize..6000, any::<u8>()), 0..6),
    ) {
        let mut bytes = std::fs::read(excerpt()).unwrap();
        bytes.truncate(cut.max(1));
        for (i, b) in &flips {
            if let Some(x) = bytes.get_mut(*i) {
                *x = *b;
            }
        }
        if let Ok(mut r) = Reader::new(std::io::Cursor::new(bytes), "cut".into()) {
            while let Ok(Some(_)) = r.next_datagram() {}
        }
    }
}
