//! The chair as a ROS 2 node: `conav sim --ros2-domain 0` checked by Python peers that speak
//! rmw_zenoh's format themselves and decode with a stock ROS 2 implementation (rosbags' CDR,
//! message definitions and RIHS01 hashes): the graph, every topic's bytes and attachment, a
//! late joiner's map, a /goal_pose driven to, a /cmd_vel refused beside a streaming rider,
//! and a bag `conav record --ros2` wrote.

use crate::support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::SimProcess;

/// Runs `tests/support/<script> <args>` with the test's Python until it prints `all ok` or
/// `FAIL: …` (or `limit` passes), and asserts the former.
fn python_says_all_ok(script: &str, args: &[&str], limit: Duration) {
    let python = std::env::var("CONAV_PYTHON").unwrap_or_else(|_| "python3".into());
    let has_packages = Command::new(&python)
        .args(["-c", "import zenoh, mcap, rosbags"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        has_packages,
        "{python} with eclipse-zenoh, mcap and rosbags is needed: pip install \
         eclipse-zenoh==1.10.2 mcap==1.6.0 rosbags==0.11.9 (scripts/test.sh installs them in \
         target/python and sets CONAV_PYTHON)"
    );
    let mut child = Command::new(&python)
        .arg(format!(
            "{}/tests/support/{script}",
            env!("CARGO_MANIFEST_DIR")
        ))
        .args(args)
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    let rx = support::stdout_lines(&mut child);
    let deadline = Instant::now() + limit;
    let mut lines: Vec<String> = Vec::new();
    while Instant::now() < deadline {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(line) => {
                let done = line == "all ok" || line.starts_with("FAIL");
                lines.push(line);
                if done {
                    break;
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(
        lines.last().map(String::as_str),
        Some("all ok"),
        "{script}:\n{}",
        lines.join("\n")
    );
}

/// `conav bag info FILE`, run to its end.
fn bag_info(bag: &std::path::Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_conav"))
        .args(["bag", "info"])
        .arg(bag)
        .output()
        .expect("conav bag info runs")
}

#[test]
fn a_ros2_peer_sees_the_chair_as_rmw_zenoh_does_and_drives_it() {
    let sim = SimProcess::start(&["--ros2-domain", "0"]);
    python_says_all_ok("ros2_peer.py", &[&sim.endpoint], Duration::from_secs(120));
}

#[test]
fn a_bag_recorded_from_the_chairs_ros2_topics_reads_back_with_stock_readers() {
    let sim = SimProcess::start(&["--ros2-domain", "0"]);
    let dir = std::env::temp_dir().join(format!("conav-ros2-bag-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bag = dir.join("chair.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_conav"))
        .args([
            "record",
            "--ros2",
            "--connect",
            &sim.endpoint,
            "--duration",
            "4",
            "--out",
        ])
        .arg(&bag)
        .env("RUST_LOG", "error")
        .output()
        .expect("conav record runs");
    assert!(
        out.status.success(),
        "conav record --ros2: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    python_says_all_ok(
        "ros2_bag.py",
        &[bag.to_str().unwrap()],
        Duration::from_secs(60),
    );
    // And the chair's own reader finds every message fits the definition the bag carries.
    let info = bag_info(&bag);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        info.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&info.stderr)
    );
    assert!(
        text.lines()
            .filter(|l| l.contains("every message fits"))
            .count()
            >= 8,
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bag_info_reads_another_robots_ros2_bag_and_names_the_message_that_does_not_fit() {
    let dir = std::env::temp_dir().join(format!("conav-foreign-bag-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bag = dir.join("foreign.mcap");
    python_says_all_ok(
        "ros2_foreign_bag.py",
        &[bag.to_str().unwrap()],
        Duration::from_secs(60),
    );
    let out = bag_info(&bag);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "one message is cut short: {stdout}");
    assert!(stderr.contains("1 message(s) did not fit"), "{stderr}");
    let row = |topic: &str| {
        stdout
            .lines()
            .find(|l| l.starts_with(&format!("| {topic} |")))
            .unwrap_or_else(|| panic!("no row for {topic}: {stdout}"))
            .to_string()
    };
    for (topic, ty) in [
        ("/points", "sensor_msgs/msg/PointCloud2"),
        ("/imu", "sensor_msgs/msg/Imu"),
        ("/odom", "nav_msgs/msg/Odometry"),
        ("/tf", "tf2_msgs/msg/TFMessage"),
        ("/velodyne_packets", "velodyne_msgs/msg/VelodyneScan"),
    ] {
        let r = row(topic);
        assert!(
            r.contains(ty) && r.contains("| 10 |") && r.contains("every message fits"),
            "{r}"
        );
    }
    assert!(row("/scan").contains("1 did not fit"), "{}", row("/scan"));
    assert!(row("/mystery").contains("skipped"), "{}", row("/mystery"));
    let refused: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("refused:"))
        .collect();
    assert_eq!(refused.len(), 1, "{stdout}");
    assert!(
        refused[0].contains("/scan message 3") && refused[0].contains("ranges"),
        "the topic, the message and the field: {}",
        refused[0]
    );
    let _ = std::fs::remove_dir_all(&dir);
}
