//! The chair's own process (`conav robot`) on the simulator as hardware (`conav sim
//! --devices`): VLP-16 packets over loopback UDP, the IMU and the motor board on
//! pseudo-terminals, nothing in-process between them.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use conav_drivers::velodyne::{PacketWriter, DATA_PORT};
use conav_drivers::{LidarSetup, Vlp16};
use conav_protocol::{Event, GoalState, Mode, Odometry, Status, Twist2};
use conav_robot::hal::{Drive, Lidar};
use conav_sim::{Sim, SimConfig};

use crate::support::site::{spawn_reading_lines, Killed};
use crate::support::{connect, Collector};

#[test]
fn the_revolutions_assembled_from_the_simulators_packets_match_its_own_cloud_within_2_mm() {
    let scenario = conav_sim::resolve("corridor").unwrap();
    let mut cfg = SimConfig::default();
    cfg.lidar.exact_firing = true;
    let mut sim = Sim::new(&scenario, cfg, 3);
    sim.stream_lidar();
    // Moving and turning: each point's own firing time and azimuth matter.
    sim.send(Twist2 { v: 0.6, w: 0.3 });
    let column_s = cfg.lidar.column_interval_s();
    let mut writer = PacketWriter::new(cfg.lidar.columns, column_s);
    let mut driver = Vlp16::new(LidarSetup {
        mount: cfg.lidar.mount,
        ..LidarSetup::default()
    });
    let (mut own, mut decoded, mut columns) = (Vec::new(), Vec::new(), Vec::new());
    while decoded.len() < 3 {
        sim.step();
        sim.take_lidar_columns(&mut columns);
        for c in columns.drain(..) {
            if let Some(p) = writer.push(c.revolution_start_s, c.column, &c.returns) {
                // It leaves the sensor as its last column is fired.
                let sent = c.revolution_start_s + (c.column + 1) as f64 * column_s;
                driver.datagram(DATA_PORT, &p, sent).unwrap();
            }
        }
        own.extend(sim.take_cloud());
        decoded.extend(std::iter::from_fn(|| driver.take_revolution()));
    }
    assert_eq!(driver.stats.refused + driver.stats.lost, 0);
    let (mut worst, mut worst_near) = (0f64, 0f64);
    for (k, (mine, theirs)) in own.iter().zip(&decoded).take(3).enumerate() {
        let theirs = &theirs.cloud;
        assert_eq!(
            mine.points.len(),
            theirs.points.len(),
            "revolution {k}: every return, once"
        );
        assert!(mine.points.len() > 10_000);
        // Times are each cloud's own (from its stamp): compare them from the first return.
        let (t0a, t0b) = (mine.points[0].t, theirs.points[0].t);
        for (a, b) in mine.points.iter().zip(&theirs.points) {
            assert_eq!(a.ring, b.ring);
            assert_eq!(a.intensity, b.intensity);
            let d = [a.x - b.x, a.y - b.y, a.z - b.z]
                .map(f64::from)
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt();
            let range = f64::from(a.x.hypot(a.y).hypot(a.z));
            // The wire's resolution: 2 mm of distance, 0.01° of azimuth.
            assert!(
                d <= 0.0011 + range * 0.005f64.to_radians(),
                "{d} m at {range} m"
            );
            let (ta, tb) = (a.t - t0a, b.t - t0b);
            assert!((ta - tb).abs() < 1e-5, "firing times {ta} and {tb}");
            worst = worst.max(d);
            if range <= 20.0 {
                worst_near = worst_near.max(d);
            }
        }
    }
    assert!(worst_near <= 0.002, "within 2 mm up to 20 m: {worst_near}");
    eprintln!(
        "decoded vs simulated: at most {:.2} mm within 20 m, {:.2} mm at any range",
        worst_near * 1e3,
        worst * 1e3
    );
}

/// The simulator as hardware and the chair's process on it.
struct Chair {
    sim: Killed,
    robot: Killed,
    /// The simulator's Zenoh endpoint (the chair's process joins it).
    endpoint: String,
    /// What the chair's process printed at start: where it listens, then one line per device.
    lines: Vec<String>,
    _dir: tempdir::Dir,
}

mod tempdir {
    /// A folder removed when dropped.
    pub struct Dir(pub std::path::PathBuf);

    impl Dir {
        pub fn new(name: &str) -> Self {
            let p = std::env::temp_dir().join(format!("conav-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&p);
            std::fs::create_dir_all(&p).unwrap();
            Self(p)
        }
    }

    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

impl Chair {
    fn start(name: &str, sim_args: &[&str], robot_args: &[&str]) -> Self {
        let dir = tempdir::Dir::new(name);
        let mut sim = Command::new(env!("CARGO_BIN_EXE_conav"));
        sim.args([
            "sim",
            "--headless",
            "--listen",
            "tcp/127.0.0.1:0",
            "--devices",
        ])
        .arg(&dir.0)
        .args(sim_args)
        .env("RUST_LOG", "error");
        let (sim, line) = spawn_reading_lines(sim, Stdio::inherit(), 1);
        let endpoint = line[0]
            .split_whitespace()
            .find(|w| w.starts_with("tcp/"))
            .unwrap_or_else(|| panic!("no endpoint in {line:?}"))
            .to_owned();
        let mut robot = Command::new(env!("CARGO_BIN_EXE_conav"));
        robot
            .args(["robot", "--check", "1", "--config"])
            .arg(dir.0.join("chair.toml"))
            .args(robot_args)
            .env("RUST_LOG", "error");
        let (robot, lines) = spawn_reading_lines(robot, Stdio::inherit(), 4);
        Self {
            sim,
            robot,
            endpoint,
            lines,
            _dir: dir,
        }
    }
}

/// Sends the chair to `end` on its own, as a rider's tablet would.
/// Autonomous mode, and a goal 7.2 m down the corridor: round the first two whiteboards
/// (at 3.0 m from the north wall, 5.8 m from the south), short of the third at 8.6 m. The
/// whole loop, boards dodged included, in a third of the drive to `end`.
async fn autonomous_past_two_boards(session: &zenoh::Session) {
    for (key, payload) in [
        ("conav/chair1/cmd/mode", r#"{"mode": "autonomous"}"#),
        (
            "conav/chair1/cmd/goal",
            r#"{"pose": {"x": 7.2, "y": 0.0, "theta": 0.0}}"#,
        ),
    ] {
        session.put(key, payload.as_bytes().to_vec()).await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn the_chair_process_drives_the_simulated_chair_through_its_wires_past_two_boards() {
    // The chair's process is a ROS 2 node too: its /odom is checked beside state/odom.
    let chair = Chair::start(
        "hil-drive",
        &["--seed", "2", "--duration", "90"],
        &["--ros2-domain", "0"],
    );
    for device in ["lidar", "imu", "board"] {
        assert!(
            chair
                .lines
                .iter()
                .any(|l| l.contains(&format!(" {device} ")) && l.contains("streaming")),
            "{device} found and streaming: {:?}",
            chair.lines
        );
    }
    let session = connect(&chair.endpoint).await;
    let status = Collector::<Status>::subscribe(&session, "conav/chair1/state/status").await;
    let collisions = Collector::<Event>::subscribe(&session, "conav/chair1/event/collision").await;
    let truth = Collector::<Odometry>::subscribe(&session, "conav/chair1/sim/truth").await;
    let odom = Collector::<Odometry>::subscribe(&session, "conav/chair1/state/odom").await;
    let ros_odom = conav_protocol::ros2::published("", "odom").unwrap().key(0);
    let ros = session
        .declare_subscriber(ros_odom.as_str())
        .with(zenoh::handlers::RingChannel::new(1))
        .await
        .unwrap();
    status
        .wait_for(Duration::from_secs(10), |s| {
            s.devices.len() == 3 && s.devices.iter().all(|d| d.ok) && s.cycle.is_some()
        })
        .await
        .expect("the status shows every device delivering, and the cycle's timing");
    autonomous_past_two_boards(&session).await;
    status
        .wait_for(Duration::from_secs(60), |s| {
            s.mode == Mode::Autonomous
                && s.goal
                    .as_ref()
                    .is_some_and(|g| g.state == GoalState::Reached)
        })
        .await
        .expect("the chair reaches its goal through its drivers");
    let end = truth.latest().expect("the simulator's truth");
    assert!(
        (end.pose.x - 7.2).abs() < 0.5 && end.pose.y.abs() < 0.5,
        "at the goal, past the second board: {:?}",
        end.pose
    );
    assert_eq!(collisions.count(), 0, "{:?}", collisions.all());
    // The ROS 2 /odom: rmw_zenoh's attachment, and the pose state/odom says.
    let sample = ros
        .recv_async()
        .await
        .expect("a ROS 2 /odom from the chair's process");
    let attachment = sample
        .attachment()
        .expect("rmw_zenoh's attachment")
        .to_bytes();
    let a = conav_protocol::ros2::Attachment::decode(&attachment).unwrap();
    assert!(a.sequence > 100, "one /odom per cycle: {}", a.sequence);
    let payload = sample.payload().to_bytes();
    let mut r =
        conav_protocol::ros2::cdr::CdrReader::new("nav_msgs/msg/Odometry", &payload).unwrap();
    let (_, _) = (r.i32("sec").unwrap(), r.u32("nanosec").unwrap());
    assert_eq!(r.string("frame_id", 64).unwrap(), "odom");
    assert_eq!(r.string("child_frame_id", 64).unwrap(), "base_link");
    let x = r.f64("pose.pose.position.x").unwrap();
    let native = odom.latest().expect("state/odom").pose.x;
    assert!(
        (x - native).abs() < 0.05,
        "/odom x {x} against state/odom {native}"
    );
    drop(chair.robot);
    drop(chair.sim);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_silent_lidar_then_a_silent_board_each_stop_the_chair_with_an_event_naming_them() {
    let chair = Chair::start(
        "hil-faults",
        &[
            "--seed",
            "3",
            "--duration",
            "60",
            "--stop-lidar-at",
            "9",
            "--stop-board-at",
            "13",
        ],
        &[],
    );
    let session = connect(&chair.endpoint).await;
    let status = Collector::<Status>::subscribe(&session, "conav/chair1/state/status").await;
    let events = Collector::<Event>::subscribe(&session, "conav/chair1/event/*").await;
    let truth = Collector::<Odometry>::subscribe(&session, "conav/chair1/sim/truth").await;
    status
        .wait_for(Duration::from_secs(10), |s| s.devices.iter().all(|d| d.ok))
        .await
        .expect("devices delivering");
    autonomous_past_two_boards(&session).await;
    truth
        .wait_for(Duration::from_secs(8), |o| o.twist.v > 0.3)
        .await
        .expect("the chair drives");
    events
        .wait_any(Duration::from_secs(12), |e| {
            e.message.starts_with("lidar (udp:127.0.0.1) lost")
        })
        .await
        .expect("the LiDAR's loss, named");
    if truth
        .wait_for(Duration::from_secs(6), |o| o.twist.v.abs() < 0.01)
        .await
        .is_none()
    {
        panic!(
            "the chair did not stop: the simulator's truth {:?}, the status {:?}, the events {:?}",
            truth.latest(),
            status.latest(),
            events.all().iter().map(|e| &e.message).collect::<Vec<_>>()
        );
    }
    status
        .wait_for(Duration::from_secs(3), |s| {
            s.command == Twist2::default() && s.devices.iter().any(|d| d.name == "lidar" && !d.ok)
        })
        .await
        .expect("the status says which device");
    events
        .wait_any(Duration::from_secs(10), |e| {
            e.message.starts_with("board (serial:")
        })
        .await
        .expect("the board's loss, named");
    status
        .wait_for(Duration::from_secs(3), |s| {
            s.devices.iter().any(|d| d.name == "board" && !d.ok) && s.command == Twist2::default()
        })
        .await
        .expect("the board shown lost, the chair held");
    drop(chair.robot);
    drop(chair.sim);
}

/// Returns once the chair's next cycle has been heard (its odometry).
async fn next_cycle(odom: &Collector<Odometry>) {
    let (cycles, since) = (odom.count(), Instant::now());
    while odom.count() == cycles {
        assert!(since.elapsed() < Duration::from_secs(3), "no cycle");
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
}

/// How long after `sent` the board heard a command (from the `from`th on) whose turn rate
/// `answers`; `what` was sent, and fails the test when nothing answers it within 2 s.
async fn heard_after(
    chair: &mut crate::support::board::BoardChair,
    from: usize,
    sent: Instant,
    what: &str,
    answers: impl Fn(f64) -> bool,
) -> Duration {
    loop {
        tokio::time::sleep(Duration::from_millis(2)).await;
        chair.drain();
        if let Some(at) = chair.first(from, sent, &answers) {
            return at.duration_since(sent);
        }
        assert!(
            sent.elapsed() < Duration::from_secs(2),
            "{what}: not obeyed"
        );
    }
}

/// A rider's stick is answered on the motor board's wire as it arrives, not at the chair's
/// next cycle: with the cycle slowed to 2 Hz, each turn of the stick, sent just after a
/// cycle (its odometry heard), reaches the board long before the next, half a second off;
/// so does a stop when the rider presses the E-STOP. (How long the answer takes at the real 50 Hz is the bench's: `cargo bench --bench
/// joystick`.)
#[tokio::test(flavor = "multi_thread")]
async fn a_riders_stick_reaches_the_motor_board_on_arrival_not_at_the_next_cycle() {
    use crate::support::board::{turning, BoardChair};
    use futures_util::{SinkExt, StreamExt};

    let mut chair = BoardChair::start(env!("CARGO_BIN_EXE_conav").as_ref(), 2.0).unwrap();
    let session = connect(&chair.endpoint).await;
    let odom: Collector<Odometry> = Collector::subscribe(&session, "conav/bench/state/odom").await;
    let (socket, _) =
        tokio_tungstenite::connect_async_with_config(chair.rider_ws.as_str(), None, true)
            .await
            .unwrap();
    let (mut send, mut frames) = socket.split();
    tokio::spawn(async move { while let Some(Ok(_)) = frames.next().await {} });
    let mut turn = 0.3;
    for flip in 0..3 {
        // The stick streamed at 20 Hz until the board hears a steady turn its way.
        let started = Instant::now();
        let steady = loop {
            send.send(turning(turn)).await.unwrap();
            tokio::time::sleep(Duration::from_millis(50)).await;
            chair.drain();
            if let Some(w) = chair.steady().filter(|w| w.signum() == turn.signum()) {
                break w;
            }
            assert!(
                started.elapsed() < Duration::from_secs(15),
                "flip {flip}: the board heard no steady turn: {:?}",
                chair.heard.iter().rev().take(5).collect::<Vec<_>>()
            );
        };
        next_cycle(&odom).await;
        chair.drain();
        let from = chair.heard.len();
        turn = -turn;
        let sent = Instant::now();
        send.send(turning(turn)).await.unwrap();
        let toward_the_turn = |w: f64| (w - steady) * turn.signum() > 0.0;
        let answered = heard_after(&mut chair, from, sent, "a turn", toward_the_turn).await;
        assert!(
            answered < Duration::from_millis(250),
            "flip {flip}: answered after {answered:?}, as at the next cycle, not on arrival"
        );
    }
    // The E-STOP, pressed just after a cycle while the chair turns: a stop on the wire at once.
    next_cycle(&odom).await;
    chair.drain();
    let from = chair.heard.len();
    let estop = serde_json::json!({"type": "cmd", "chair": "bench", "topic": "cmd/estop",
        "payload": {"engaged": true}});
    let sent = Instant::now();
    send.send(estop.to_string().into()).await.unwrap();
    let stopped = heard_after(&mut chair, from, sent, "the E-STOP", |w| w == 0.0).await;
    assert!(
        stopped < Duration::from_millis(250),
        "the E-STOP reached the board after {stopped:?}, as at the next cycle"
    );
}
