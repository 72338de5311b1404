//! The `conav` command line: clear errors that exit non-zero, and `echo`/`pub` against a
//! running simulator.

use crate::support;

use std::process::{Command, Output};

use serde_json::Value;
use support::SimProcess;

fn conav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_conav"))
        .args(args)
        .output()
        .expect("conav runs")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// `conav args` fails, and its error says `says`.
fn refused(args: &[&str], says: &str) {
    let out = conav(args);
    assert!(!out.status.success(), "{args:?} succeeded");
    assert!(stderr(&out).contains(says), "{args:?}: {}", stderr(&out));
}

/// A loopback port that nothing listens on (bound, then released).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn unknown_scenario_and_unreadable_file_are_clear_errors() {
    let out = conav(&["sim", "--scenario", "hallway", "--duration", "1"]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("unknown scenario \"hallway\"") && err.contains("corridor"),
        "{err}"
    );

    refused(
        &[
            "sim",
            "--scenario",
            "/nonexistent/course.toml",
            "--duration",
            "1",
        ],
        "/nonexistent/course.toml: cannot read",
    );
}

/// `conav accuracy --set` takes the robot's and the simulator's settings as a study arm
/// does, and refuses a wrong one by its name before any drive.
#[test]
fn accuracy_refuses_a_setting_it_does_not_know_by_its_name() {
    for (set, says) in [
        (
            "localise.lio.thinning=middle",
            "localise.lio.thinning: unknown variant `middle`",
        ),
        ("sim.lidar.noise=0", "no such setting \"noise\""),
        ("localise.lio.scan_voxel_m", "is not KEY=VALUE"),
    ] {
        refused(&["accuracy", "--seed", "1", "--set", set], says);
    }
    refused(
        &[
            "accuracy",
            "--anywhere",
            "3",
            "--set",
            "localise.lio.thinning=centroid",
        ],
        "--set applies to the drives",
    );
}

#[test]
fn a_bad_scenario_file_names_its_line_and_field() {
    let dir = std::env::temp_dir().join(format!("conav-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("broken.toml");
    std::fs::write(
        &path,
        "name = \"broken\"\n[chair]\nstart = { x = 0.0, y = \"here\" }\n",
    )
    .unwrap();
    let out = conav(&[
        "sim",
        "--scenario",
        path.to_str().unwrap(),
        "--duration",
        "1",
    ]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("broken.toml") && err.contains("line 3"),
        "{err}"
    );
}

#[test]
fn an_endpoint_in_use_is_a_clear_error() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let endpoint = format!("tcp/{}", taken.local_addr().unwrap());
    let out = conav(&["sim", "--listen", &endpoint, "--duration", "1"]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains(&endpoint) && err.contains("in use"), "{err}");
}

#[test]
fn an_unreachable_router_is_a_clear_error() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let out = conav(&["echo", "conav/**", "--connect", &endpoint]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains(&endpoint) && err.contains("connect"), "{err}");
    assert!(
        err.contains("nothing answers at 127.0.0.1:"),
        "it says why: {err}"
    );
}

#[test]
fn pub_checks_the_message_before_sending_it() {
    let out = conav(&[
        "pub",
        "conav/chair1/cmd/joy",
        r#"{"forward": 3, "turn": 0}"#,
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("field `forward`"), "{}", stderr(&out));
    let out = conav(&["pub", "conav/chair1/cmd/joy", "not json"]);
    assert!(!out.status.success());
    let out = conav(&["pub", "conav/*/cmd/joy", r#"{"forward": 0, "turn": 0}"#]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("wildcard"), "{}", stderr(&out));
    let out = conav(&["sim", "--speed", "0"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--speed"), "{}", stderr(&out));
}

#[test]
fn echo_prints_json_lines_and_pub_drives_the_chair() {
    let sim = SimProcess::start(&["--chair", "cli"]);
    let out = conav(&[
        "echo",
        "conav/cli/**",
        "--connect",
        &sim.endpoint,
        "--count",
        "60",
        "--duration",
        "10",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("each line is JSON"))
        .collect();
    assert_eq!(lines.len(), 60);
    for l in &lines {
        assert!(l["key"].as_str().unwrap().starts_with("conav/cli/"));
        assert!(
            l["timestamp"].is_string(),
            "samples carry Zenoh timestamps: {l}"
        );
    }
    let odom = lines
        .iter()
        .find(|l| l["key"] == "conav/cli/state/odom")
        .expect("odom");
    assert_eq!(odom["payload"]["version"], 1);
    assert!(odom["payload"]["pose"]["x"].is_number());
    if let Some(cloud) = lines.iter().find(|l| l["key"] == "conav/cli/sensor/cloud") {
        assert!(cloud["payload"]["points"].as_u64().unwrap() > 1000);
        assert!(
            cloud.to_string().len() < 500,
            "binary payloads are summarised"
        );
    }

    let out = conav(&[
        "pub",
        "conav/cli/cmd/joy",
        r#"{"forward": 0.6, "turn": 0}"#,
        "--rate",
        "20",
        "--duration",
        "1.5",
        "--connect",
        &sim.endpoint,
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = conav(&[
        "echo",
        "conav/cli/sim/truth",
        "--connect",
        &sim.endpoint,
        "--count",
        "1",
    ]);
    let truth: Value = serde_json::from_slice(&out.stdout).expect("one JSON line");
    let x = truth["payload"]["pose"]["x"].as_f64().unwrap();
    assert!(x > 0.3, "the chair drove forward: x = {x}");

    // A reader that goes away ends echo quietly, with status 0, as for any Unix tool.
    let piped = Command::new("bash")
        .arg("-c")
        .arg(format!(
            "set -o pipefail; '{}' echo 'conav/cli/state/odom' --connect '{}' --duration 10 | head -1",
            env!("CARGO_BIN_EXE_conav"),
            sim.endpoint
        ))
        .output()
        .expect("bash runs");
    assert!(
        piped.status.success(),
        "exit {:?}: {}",
        piped.status,
        stderr(&piped)
    );
    assert!(!stderr(&piped).contains("panicked"), "{}", stderr(&piped));
    assert_eq!(String::from_utf8_lossy(&piped.stdout).lines().count(), 1);
}

#[test]
fn a_recorded_run_replays_and_a_damaged_recording_is_refused() {
    let dir = std::env::temp_dir().join(format!("conav-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.cycles");
    let file = path.to_str().unwrap();
    let out = conav(&[
        "sim",
        "--headless",
        "--listen",
        "tcp/127.0.0.1:0",
        "--speed",
        "50",
        "--duration",
        "3",
        "--record",
        file,
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = conav(&["replay", file]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        said.contains("150 cycles") && said.contains("every output reproduced"),
        "{said}"
    );
    // Cut short: refused, naming what is wrong.
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.cycles");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = conav(&["replay", cut.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("cut.cycles: frame"),
        "{}",
        stderr(&out)
    );
    // The same run in MCAP: the cycles beside the chair's samples, verified alike.
    let mcap = dir.join("run.mcap");
    let out = conav(&[
        "sim",
        "--headless",
        "--listen",
        "tcp/127.0.0.1:0",
        "--speed",
        "50",
        "--duration",
        "3",
        "--record",
        mcap.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = conav(&["replay", "--verify", mcap.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        said.contains("150 cycles") && said.contains("every output reproduced"),
        "{said}"
    );
    let out = conav(&["replay", "/nonexistent/run.cycles"]);
    assert!(
        stderr(&out).contains("cannot open the recording"),
        "{}",
        stderr(&out)
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A 12 m × 6 m hall with a pillar, small enough to map in seconds.
const HALL: &str = r#"
name = "hall"
[chair]
start = { x = 1.0, y = 3.0 }
[[destination]]
name = "start"
pose = { x = 1.0, y = 3.0 }
[[destination]]
name = "end"
pose = { x = 10.0, y = 3.0 }
[[obstacle]]
kind = "polygon"
name = "walls"
points = [[0.0, 0.0], [12.0, 0.0], [12.0, 6.0], [0.0, 6.0], [0.0, 5.9], [11.9, 5.9], [11.9, 0.1], [0.1, 0.1], [0.1, 5.9], [0.0, 5.9]]
z = [0.0, 3.0]
[[obstacle]]
kind = "cylinder"
name = "pillar"
center = [6.0, 4.5]
radius = 0.3
z = [0.0, 3.0]
"#;

/// The hall with a closet whose door is shut: a destination no drive reaches.
const CLOSET: &str = r#"
[[destination]]
name = "closet"
pose = { x = 3.0, y = 1.0 }
[[obstacle]]
kind = "polygon"
name = "closet walls"
points = [[2.2, 0.1], [3.8, 0.1], [3.8, 1.9], [2.2, 1.9], [2.2, 1.8], [3.7, 1.8], [3.7, 0.2], [2.3, 0.2], [2.3, 1.8], [2.2, 1.8]]
z = [0.0, 3.0]
"#;

#[test]
fn a_map_is_built_described_and_driven_on_and_a_bad_one_is_refused() {
    let dir = std::env::temp_dir().join(format!("conav-map-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("hall.toml");
    std::fs::write(&scenario, format!("{HALL}{CLOSET}")).unwrap();
    let map = dir.join("hall.db");
    let (s, m) = (scenario.to_str().unwrap(), map.to_str().unwrap());
    // The closet is not reached: the map is written, marked incomplete, and the drive
    // fails naming it and where the chair was.
    let out = conav(&["map", "build", "--scenario", s, "--out", m]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success(), "{said}");
    assert!(
        said.contains("1 of 2 destinations reached") && said.contains("0 collision(s)"),
        "{said}"
    );
    assert!(
        stderr(&out).contains("incomplete: 1 destination(s) not reached")
            && stderr(&out).contains("closet: no way to it from ("),
        "{}",
        stderr(&out)
    );
    let out = conav(&["map", "info", m]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success()
            && said.contains("destination end")
            && said.contains("incomplete: closet: no way to it"),
        "{said}"
    );
    let occupied: usize = said
        .split(" occupied")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(occupied > 200, "the walls and the pillar are in it: {said}");
    let out = conav(&[
        "sim",
        "--headless",
        "--listen",
        "tcp/127.0.0.1:0",
        "--scenario",
        s,
        "--map",
        m,
        "--speed",
        "50",
        "--duration",
        "2",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    // Not a map, and a destination the scenario lacks: clear errors.
    let out = conav(&[
        "sim",
        "--headless",
        "--listen",
        "tcp/127.0.0.1:0",
        "--map",
        s,
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("hall.toml: not a CoNav map"),
        "{}",
        stderr(&out)
    );
    let out = conav(&[
        "map",
        "build",
        "--scenario",
        s,
        "--via",
        "kitchen",
        "--out",
        m,
    ]);
    assert!(
        stderr(&out).contains("--via kitchen: no such destination"),
        "{}",
        stderr(&out)
    );
    // A leg the chair cannot drive in the time given says where it was left.
    let out = conav(&[
        "map",
        "build",
        "--scenario",
        s,
        "--via",
        "end",
        "--leg-limit",
        "3",
        "--out",
        m,
    ]);
    assert!(
        !out.status.success()
            && stderr(&out).contains("end: not reached in 3 s; the chair stopped at ("),
        "{}",
        stderr(&out)
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A floor plan as a ROS map would have it, at 5 cm: a 16 m × 10 m building with a 2 m
/// corridor along y = 5 and a room either side, each through a 1.4 m door; `start` in
/// the south room, `end` in the north one.
fn floor_plan(dir: &std::path::Path) -> (String, String) {
    let (w, h) = (320usize, 200usize);
    let mut px = vec![254u8; w * h];
    let mut wall = |x0: f64, y0: f64, x1: f64, y1: f64| {
        let c = |v: f64| (v / 0.05).round() as usize;
        for y in c(y0)..c(y1) {
            for x in c(x0)..c(x1) {
                px[(h - 1 - y) * w + x] = 0; // the image's top row is the map's last
            }
        }
    };
    wall(0.0, 0.0, 16.0, 0.15);
    wall(0.0, 9.85, 16.0, 10.0);
    wall(0.0, 0.0, 0.15, 10.0);
    wall(15.85, 0.0, 16.0, 10.0);
    for (y, door) in [(4.0, 4.0), (6.0, 11.0)] {
        wall(0.0, y - 0.075, door - 0.7, y + 0.075);
        wall(door + 0.7, y - 0.075, 16.0, y + 0.075);
    }
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.extend(&px);
    std::fs::write(dir.join("plan.pgm"), pgm).unwrap();
    let yaml = dir.join("plan.yaml");
    std::fs::write(
        &yaml,
        "image: plan.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    let places = dir.join("places.toml");
    std::fs::write(
        &places,
        "[[destination]]\nname = \"start\"\npose = { x = 3.0, y = 2.0, theta = 0.0 }\n\
         [[destination]]\nname = \"end\"\npose = { x = 12.0, y = 8.0, theta = 1.57 }\n",
    )
    .unwrap();
    let s = |p: std::path::PathBuf| p.to_str().unwrap().to_owned();
    (s(yaml), s(places))
}

#[test]
fn a_ros_floor_plan_is_imported_exported_and_driven_through() {
    let dir = std::env::temp_dir().join(format!("conav-plan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (yaml, places) = floor_plan(&dir);
    let db = dir.join("plan.db");
    let db = db.to_str().unwrap();
    let out = conav(&[
        "map",
        "import",
        &yaml,
        "--out",
        db,
        "--destinations",
        &places,
    ]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        said.contains("320 × 200 cells at 0.05 m") && said.contains("2 destination(s)"),
        "{said}"
    );
    // Exported, the image is the one imported, pixel for pixel (map_saver's shades).
    let exported = dir.join("out");
    let out = conav(&[
        "map",
        "export",
        db,
        "--out",
        exported.to_str().unwrap(),
        "--name",
        "floor",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let pixels = |p: std::path::PathBuf| {
        let b = std::fs::read(p).unwrap();
        b[b.len() - 320 * 200..].to_vec()
    };
    assert_eq!(
        pixels(exported.join("floor.pgm")),
        pixels(dir.join("plan.pgm"))
    );
    let written = std::fs::read_to_string(exported.join("floor.yaml")).unwrap();
    assert!(
        written.contains("image: floor.pgm") && written.contains("free_thresh: 0.196"),
        "{written}"
    );
    // The plan as the simulated building: surveyed (the robot learns it by driving), then
    // driven autonomously from one room to the other.
    let out = Command::new(env!("CARGO_BIN_EXE_conav"))
        .args([
            "sim",
            "--headless",
            "--listen",
            "tcp/127.0.0.1:0",
            "--speed",
            "1000",
        ])
        .args(["--world", &yaml, "--destinations", &places, "--goal", "end"])
        .env("CONAV_CACHE_DIR", dir.join("cache"))
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{said}{}", stderr(&out));
    assert!(
        said.contains("goal end reached") && said.contains(" 0 collision(s)"),
        "{said}"
    );
    // A plan with a field missing, and a place on a wall: each named.
    let broken = dir.join("broken.yaml");
    std::fs::write(&broken, "image: plan.pgm\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n").unwrap();
    let out = conav(&["sim", "--headless", "--world", broken.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("broken.yaml: field `resolution`: missing"),
        "{}",
        stderr(&out)
    );
    let on_wall = dir.join("wall.toml");
    std::fs::write(
        &on_wall,
        "[[destination]]\nname = \"sofa\"\npose = { x = 8.0, y = 4.0 }\n",
    )
    .unwrap();
    let out = conav(&[
        "sim",
        "--headless",
        "--world",
        &yaml,
        "--destinations",
        on_wall.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("destination \"sofa\"")
            && stderr(&out).contains("not on the plan's open floor"),
        "{}",
        stderr(&out)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_second_chair_with_an_id_already_alive_refuses_to_start() {
    let first = SimProcess::start(&["--chair", "twin"]);
    let out = Command::new(env!("CARGO_BIN_EXE_conav"))
        .args([
            "sim",
            "--headless",
            "--chair",
            "twin",
            "--listen",
            "tcp/127.0.0.1:0",
        ])
        .args(["--connect", &first.endpoint, "--duration", "5"])
        .env("RUST_LOG", "error")
        .output()
        .expect("conav runs");
    assert!(!out.status.success(), "a duplicate id must not start");
    let err = stderr(&out);
    assert!(
        err.contains("twin") && err.contains("already alive"),
        "{err}"
    );
    // Another id beside it starts.
    let out = Command::new(env!("CARGO_BIN_EXE_conav"))
        .args([
            "sim",
            "--headless",
            "--chair",
            "other",
            "--listen",
            "tcp/127.0.0.1:0",
        ])
        .args([
            "--connect",
            &first.endpoint,
            "--duration",
            "1",
            "--speed",
            "4",
        ])
        .env("RUST_LOG", "error")
        .output()
        .expect("conav runs");
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn lidar_dump_and_info_decode_a_real_capture() {
    let capture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/drivers/tests/fixtures/vlp16-excerpt.pcap"
    );
    let out = conav(&["lidar", "info", capture]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    for want in [
        "170 data, 32 position",
        "0 refused",
        "2 whole, 2 partial",
        "return mode: strongest",
        "0x22 (VLP-16)",
        "gaps:        0",
    ] {
        assert!(text.contains(want), "{want:?} in {text}");
    }
    let out = conav(&["lidar", "dump", capture, "--format", "csv"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("revolution,x,y,z,intensity,ring,time,return")
    );
    let first: Vec<&str> = lines.next().unwrap().split(',').collect();
    // The capture's first return: ring 0 (−15°) at 1.216 m, just left of straight ahead.
    assert_eq!(
        (first[0], first[4], first[5], first[7]),
        ("0", "13", "0", "strongest")
    );
    let xyz: Vec<f64> = first[1..4].iter().map(|v| v.parse().unwrap()).collect();
    let range = xyz.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(
        (range - 1.216).abs() < 0.012 && xyz[0] > 1.1 && xyz[2] < 0.0,
        "{xyz:?}"
    );
    let points = text.lines().count() - 1;
    let revolutions: std::collections::BTreeSet<&str> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(revolutions.len(), 4);
    assert!(points > 30_000, "{points}");
    // Not a capture: said, with nothing on stdout.
    let out = conav(&[
        "lidar",
        "dump",
        concat!(env!("CARGO_MANIFEST_DIR"), "/README.md"),
    ]);
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    assert!(
        stderr(&out).contains("not a capture file"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn conav_robot_refuses_a_chair_file_with_a_wrong_field_naming_its_line() {
    let dir = std::env::temp_dir().join(format!("conav-robot-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("chair.toml");
    std::fs::write(
        &file,
        "[chair]\nid = \"c1\"\n\n[board]\nsource = \"serial:/dev/ttyACM0\"\n",
    )
    .unwrap();
    let out = conav(&["robot", "--config", file.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("line 5: board.source") && err.contains("no baud rate"),
        "{err}"
    );
    std::fs::write(&file, "[chair]\nid = \"c1\"\nwheelz = 3\n").unwrap();
    let err = stderr(&conav(&["robot", "--config", file.to_str().unwrap()]));
    assert!(err.contains("line 3") && err.contains("wheelz"), "{err}");
    let err = stderr(&conav(&["robot", "--config", "/nonexistent/chair.toml"]));
    assert!(err.contains("cannot read /nonexistent/chair.toml"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
