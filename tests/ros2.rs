//! The chair as a ROS 2 node: `conav sim --ros2-domain 0` checked by a peer that speaks
//! rmw_zenoh's format itself and decodes with a stock ROS 2 implementation (rosbags'
//! CDR and RIHS01 code): the graph, every topic's bytes and attachment, a late joiner's
//! map, a /goal_pose driven to, and a /cmd_vel refused beside a streaming rider.

use crate::support;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::SimProcess;

const PEER: &str = "tests/support/ros2_peer.py";

#[test]
fn a_ros2_peer_sees_the_chair_as_rmw_zenoh_does_and_drives_it() {
    let python = std::env::var("CONAV_PYTHON").unwrap_or_else(|_| "python3".into());
    let has_packages = Command::new(&python)
        .args(["-c", "import zenoh, rosbags"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        has_packages,
        "{python} with eclipse-zenoh and rosbags is needed: pip install eclipse-zenoh==1.10.2 \
         rosbags==0.11.9 (scripts/test.sh installs them in target/python and sets CONAV_PYTHON)"
    );
    let sim = SimProcess::start(&["--ros2-domain", "0"]);
    let mut child = Command::new(&python)
        .arg(format!("{}/{PEER}", env!("CARGO_MANIFEST_DIR")))
        .arg(&sim.endpoint)
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    let stdout = child.stdout.take().expect("stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(120);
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
        "the ROS 2 peer:\n{}",
        lines.join("\n")
    );
}
