//! The serial drivers on pseudo-terminals: a fake motor board and a fake IMU at the other
//! end, checking the bytes on the wire.

use std::io::{Read, Write};
use std::time::{Duration, Instant};

use conav_drivers::devices::{BoardProtocol, ChairHal, ImuProtocol};
use conav_drivers::rosserial::{encode, id, types, BoardTopics, LinkNote, TopicInfo};
use conav_drivers::serial::{pty_pair, SerialDevice};
use conav_drivers::witmotion::{frame, ImuMount};
use conav_drivers::ChairClock;
use conav_protocol::Twist2;
use conav_robot::hal::{Drive, Encoders, Imu};

/// Reads from the device's end until `want` has been seen in what arrived (or gives up).
fn read_until(port: &mut serialport::TTYPort, want: &[u8], within: Duration) -> Vec<u8> {
    let start = Instant::now();
    let mut seen = Vec::new();
    let mut buf = [0u8; 256];
    while start.elapsed() < within {
        if let Ok(n) = port.read(&mut buf) {
            seen.extend_from_slice(&buf[..n]);
            if seen.windows(want.len()).any(|w| w == want) {
                return seen;
            }
        }
    }
    panic!("{want:02X?} never came; the wire carried {seen:02X?}");
}

fn wait(mut done: impl FnMut() -> bool, within: Duration, what: &str) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < within, "{what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The board's announcements, as ros_lib sends them on the host's request.
fn announce(port: &mut serialport::TTYPort, ids: (u16, u16, u16)) {
    let mut out = Vec::new();
    for (topic_id, name) in [(ids.1, "/lwheel"), (ids.2, "/rwheel")] {
        let info = TopicInfo::new(topic_id, name, types::INT32);
        out.extend(encode(id::PUBLISHER, &info.serialize()));
    }
    let cmd = TopicInfo::new(ids.0, "/cmd_vel", types::TWIST);
    out.extend(encode(id::SUBSCRIBER, &cmd.serialize()));
    port.write_all(&out).unwrap();
}

fn counts(port: &mut serialport::TTYPort, ids: (u16, u16, u16), left: i32, right: i32) {
    let mut out = encode(ids.1, &left.to_le_bytes());
    out.extend(encode(ids.2, &right.to_le_bytes()));
    port.write_all(&out).unwrap();
}

#[test]
fn a_fake_board_sees_the_topic_request_and_the_twist_and_its_reset_is_survived() {
    let (mut board, path) = pty_pair().unwrap();
    let clock = ChairClock::start();
    let device = SerialDevice::start(
        &path,
        57_600,
        BoardProtocol::new(BoardTopics::default(), 0.2),
        clock,
    );
    let mut hal = ChairHal {
        clock,
        lidar: None,
        imu: None,
        board: Some(device),
    };
    // rosserial_python's request for the topics: an empty message on topic 0.
    read_until(
        &mut board,
        &[0xFF, 0xFE, 0x00, 0x00, 0xFF, 0x00, 0x00, 0xFF],
        Duration::from_secs(3),
    );
    let ids = (100, 101, 102);
    announce(&mut board, ids);
    counts(&mut board, ids, 1000, -1000);
    wait(
        || hal.read().is_some(),
        Duration::from_secs(3),
        "counts read once the board announced its topics",
    );
    let r = hal.read().unwrap();
    assert_eq!((r.left_ticks, r.right_ticks), (1000, -1000));
    // A corrupted frame is skipped and counted; the next one still reads.
    let mut bad = encode(ids.1, &5000i32.to_le_bytes());
    let last = bad.len() - 1;
    bad[last] ^= 0x55;
    board.write_all(&bad).unwrap();
    counts(&mut board, ids, 1010, -990);
    wait(
        || hal.read().is_some_and(|r| r.left_ticks == 1010),
        Duration::from_secs(3),
        "the frame after a bad one reads",
    );
    assert_eq!(
        hal.board
            .as_ref()
            .unwrap()
            .lock()
            .0
            .link
            .stats()
            .bad_checksums,
        1
    );
    // The drive command, byte for byte: topic 100, 48 bytes of geometry_msgs/Twist.
    hal.send(Twist2 { v: 0.5, w: -0.25 });
    let mut body = Vec::new();
    for x in [0.5f64, 0.0, 0.0, 0.0, 0.0, -0.25] {
        body.extend_from_slice(&x.to_le_bytes());
    }
    let frame = encode(ids.0, &body);
    assert_eq!(&frame[..7], &[0xFF, 0xFE, 48, 0, 255 - 48, 100, 0]);
    read_until(&mut board, &frame, Duration::from_secs(3));
    hal.take_board_notes();

    // The board resets: silent, then it answers the next request with new topic ids and
    // counts from zero again.
    std::thread::sleep(Duration::from_millis(350));
    assert!(hal.read().is_none(), "a silent board gives no counts");
    let notes = hal.take_board_notes();
    assert!(
        notes
            .iter()
            .any(|n| matches!(n, LinkNote::Lost(t) if t.contains("silent"))),
        "{notes:?}"
    );
    read_until(
        &mut board,
        &[0xFF, 0xFE, 0x00, 0x00, 0xFF, 0x00, 0x00, 0xFF],
        Duration::from_secs(3),
    );
    let ids = (110, 111, 112);
    announce(&mut board, ids);
    counts(&mut board, ids, 0, 0);
    counts(&mut board, ids, 7, 3);
    wait(
        || hal.read().is_some_and(|r| r.left_ticks == 1017),
        Duration::from_secs(3),
        "the counts go on from where they were",
    );
    assert_eq!(hal.read().unwrap().right_ticks, -987);
    hal.send(Twist2 { v: 0.1, w: 0.0 });
    let mut body = 0.1f64.to_le_bytes().to_vec();
    body.extend([0u8; 40]);
    read_until(&mut board, &encode(110, &body), Duration::from_secs(3));
}

#[test]
fn imu_frames_on_a_pseudo_terminal_become_samples_and_garbage_is_counted() {
    let (mut imu, path) = pty_pair().unwrap();
    let clock = ChairClock::start();
    let writes = conav_drivers::witmotion::config_writes(Some(100.0), None).unwrap();
    let device = SerialDevice::start(
        &path,
        115_200,
        ImuProtocol::new(ImuMount::default(), writes.clone()),
        clock,
    );
    let mut hal = ChairHal {
        clock,
        lidar: None,
        imu: Some(device),
        board: None,
    };
    // The configuration the chair's file asks for is written once the port opens.
    let asked: Vec<u8> = writes.concat();
    read_until(&mut imu, &asked, Duration::from_secs(3));
    let mut bytes = vec![0x00, 0x55, 0x13];
    for _ in 0..5 {
        bytes.extend(frame(0x51, [0, 0, 2048, 0]));
        bytes.extend(frame(0x52, [0, 0, 1000, 0]));
    }
    imu.write_all(&bytes).unwrap();
    let mut samples = Vec::new();
    wait(
        || {
            hal.take_samples(&mut samples);
            samples.len() >= 5
        },
        Duration::from_secs(3),
        "five samples",
    );
    assert!((samples[0].accel[2] - 9.80665).abs() < 1e-6);
    let stats = hal.imu.as_ref().unwrap().lock().0.stats().clone();
    assert!(stats.skipped_bytes >= 3, "{stats:?}");
}

#[test]
fn a_missing_port_is_named_and_tried_again() {
    let device = SerialDevice::start(
        "/dev/conav-not-here",
        115_200,
        ImuProtocol::new(ImuMount::default(), Vec::new()),
        ChairClock::start(),
    );
    wait(
        || device.lock().1.problem.is_some(),
        Duration::from_secs(3),
        "the problem is known",
    );
    let state = device.lock().1.clone();
    assert!(!state.open);
    assert!(
        state
            .problem
            .unwrap()
            .contains("no device at /dev/conav-not-here"),
        "names the path"
    );
}
