//! The chair as a ROS 2 node: `conav sim --ros2-domain 0` checked by Python peers that speak
//! rmw_zenoh's format themselves and decode with a stock ROS 2 implementation (rosbags' CDR,
//! message definitions and RIHS01 hashes): the graph, every topic's bytes and attachment, a
//! late joiner's map, a /goal_pose driven to, a /cmd_vel refused beside a streaming rider,
//! a bag `conav record --ros2` wrote, and bags mapped offline by `conav map build --from`.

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
    // Mapped again offline: two scan topics, so the one to map is named; the LiDAR's
    // mounting comes from the bag's /tf_static.
    let map = dir.join("chair.db");
    let unnamed = map_build(&bag, &map, &[]);
    let said = String::from_utf8_lossy(&unnamed.stderr);
    assert!(
        !unnamed.status.success()
            && said.contains("--scan")
            && said.contains("/scan")
            && said.contains("/velodyne_points"),
        "{said}"
    );
    let cloud = map_build(&bag, &map, &["--scan", "/velodyne_points"]);
    let said = String::from_utf8_lossy(&cloud.stdout);
    assert!(
        cloud.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&cloud.stderr)
    );
    assert!(
        said.contains("sensor_msgs/msg/PointCloud2")
            && said.contains("/tf_static base_link → velodyne"),
        "{said}"
    );
    let (mapped, registered) = revolutions(&said);
    assert!(mapped >= 30 && registered + 1 >= mapped, "{said}");
    let (precision, recall) = corridor_map_quality(&map);
    eprintln!("the cloud's map: precision {precision:.3}, recall {recall:.3}");
    assert!(precision >= 0.9, "precision {precision:.3}: {said}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `conav map build --from BAG --out MAP` with `extra` flags, run to its end.
fn map_build(bag: &std::path::Path, map: &std::path::Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_conav"))
        .args(["map", "build", "--from"])
        .arg(bag)
        .arg("--out")
        .arg(map)
        .args(extra)
        .output()
        .expect("conav map build runs")
}

/// The revolutions `conav map build --from` says it mapped, and of them registered.
fn revolutions(said: &str) -> (usize, usize) {
    let number_before = |what: &str| -> usize {
        let at = said
            .find(what)
            .unwrap_or_else(|| panic!("no {what:?} in {said}"));
        said[..at]
            .split_whitespace()
            .last()
            .and_then(|n| n.trim_start_matches('(').parse().ok())
            .unwrap_or_else(|| panic!("no number before {what:?} in {said}"))
    };
    (
        number_before("revolution(s) mapped"),
        number_before("registered"),
    )
}

/// The precision and recall of a built map's walls against the corridor's true solids
/// (scored with the simulator's truth, which the robot never sees).
fn corridor_map_quality(map: &std::path::Path) -> (f64, f64) {
    let stored = conav_mapstore::load(map).expect("the map file reads back");
    let scenario = conav_sim::resolve("corridor").unwrap();
    let model = conav_sim::SimConfig::default().chair;
    let truth = conav_sim::raster::rasterize(
        &scenario.world,
        0.05,
        model.clearance_m,
        model.height_m,
        0.5,
    );
    conav_sim::raster::map_quality(&stored.grid, &truth)
}

#[test]
fn a_bag_of_a_planar_laser_and_odometry_from_stock_writers_builds_the_corridors_map() {
    let sim = SimProcess::start(&["--ros2-domain", "0"]);
    let dir = std::env::temp_dir().join(format!("conav-drive-bag-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bag = dir.join("drive.mcap");
    python_says_all_ok(
        "ros2_drive_bag.py",
        &[&sim.endpoint, bag.to_str().unwrap()],
        Duration::from_secs(90),
    );
    drop(sim);
    let map = dir.join("drive.db");
    let out = map_build(&bag, &map, &[]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Found by their types; the scan is in base_link, so no mounting is needed.
    assert!(
        said.contains("of /scan (sensor_msgs/msg/LaserScan, a planar laser)")
            && said.contains("odometry /odom")
            && said.contains("the scan is in base_link"),
        "{said}"
    );
    let (mapped, registered) = revolutions(&said);
    assert!(
        mapped >= 50 && registered * 10 >= mapped * 9,
        "{registered} of {mapped} registered: {said}"
    );
    // The planar scan is the robot's projection of each revolution, not de-skewed: walls
    // seen while turning smear (docs/ros2.md gives the figures).
    let (precision, recall) = corridor_map_quality(&map);
    eprintln!("the planar laser's map: precision {precision:.3}, recall {recall:.3}");
    assert!(
        // The drive runs in real time, so its path (and the smear of the turn about in
        // the projected scan) moves with the machine's load: 0.84–0.94 seen, in fresh clones'
        // suites too. A wrong mount or a map not registered at all is far below.
        precision >= 0.8 && recall >= 0.6,
        "precision {precision:.3}, recall {recall:.3}: {said}"
    );
    // The map's frame is the odometry's, which started where the chair did: the drive
    // ends at the training area's goal.
    let stored = conav_mapstore::load(&map).unwrap();
    let end = stored
        .destinations
        .iter()
        .find(|d| d.name == "end")
        .expect("an end place")
        .pose;
    assert!(
        (end.x + 3.5).hypot(end.y) < 0.35,
        "the drive ended at ({:.2}, {:.2})",
        end.x,
        end.y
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
    // Mapping it: three scan topics to choose from, one that is not a scan, and a laser
    // whose mounting the bag does not give.
    let map = dir.join("foreign.db");
    let refusal = |extra: &[&str]| {
        let out = map_build(&bag, &map, extra);
        assert!(!out.status.success(), "{extra:?} was mapped");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let said = refusal(&[]);
    assert!(
        said.contains("3 topics of a scan or cloud")
            && ["/points", "/scan", "/velodyne_packets", "--scan"]
                .iter()
                .all(|w| said.contains(w)),
        "{said}"
    );
    let said = refusal(&["--scan", "/imu"]);
    assert!(said.contains("holds it as sensor_msgs/msg/Imu"), "{said}");
    let said = refusal(&["--scan", "/scan"]);
    assert!(
        said.contains("`laser`") && said.contains("--config chair.toml"),
        "{said}"
    );
    assert!(!map.exists(), "nothing written");
    // The same bag in zstd and in lz4 chunks reads the same.
    for compression in ["zstd", "lz4"] {
        let packed = dir.join(format!("foreign-{compression}.mcap"));
        python_says_all_ok(
            "ros2_foreign_bag.py",
            &[packed.to_str().unwrap(), compression],
            Duration::from_secs(60),
        );
        let packed_bytes = std::fs::read(&packed).unwrap();
        assert!(
            packed_bytes
                .windows(compression.len())
                .any(|w| w == compression.as_bytes()),
            "{compression} chunks"
        );
        let out = bag_info(&packed);
        let again = String::from_utf8_lossy(&out.stdout);
        let body = |text: &str| text.lines().skip(1).collect::<Vec<_>>().join("\n");
        assert_eq!(body(&again), body(&stdout), "{compression}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
