//! The Zenoh side closed to strangers, with the repository's router configuration
//! (deploy/router.json5) run by `conav router` on TLS: clients verify the router's
//! certificate, every client authenticates, and the access
//! list decides who may put what. A client with a wrong password is refused; a viewer's
//! `cmd/joy` never reaches the chair (and the router logs the refusal); the UI bridge's
//! does. The chair, the viewer and the bridge are separate processes on loopback, as on a
//! site with one router.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::support;

use support::site::{as_user, make_certificates, Site, BIN};

fn truth_x(config: &Path) -> f64 {
    let out = as_user(
        "viewer",
        &[
            "echo",
            "conav/chair1/sim/truth",
            "--zenoh-config",
            config.to_str().unwrap(),
            "--count",
            "1",
            "--duration",
            "10",
        ],
    )
    .output()
    .unwrap();
    let line: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "one truth sample ({e}): {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    line["payload"]["pose"]["x"].as_f64().unwrap()
}

fn drive(user: &str, config: &Path) -> Output {
    as_user(
        user,
        &[
            "pub",
            "conav/chair1/cmd/joy",
            r#"{"forward": 0.6, "turn": 0}"#,
            "--rate",
            "20",
            "--duration",
            "1.5",
            "--zenoh-config",
            config.to_str().unwrap(),
        ],
    )
    .output()
    .unwrap()
}

/// A site's router on TLS, its client configuration, and chair1 simulated on it as
/// robot-chair1 (with `extra` flags).
fn site_with_chair(
    name: &str,
    extra: &[&str],
) -> (Site, support::site::Router, PathBuf, support::site::Killed) {
    let site = Site::new(name);
    let router = site.router("tls/127.0.0.1:0");
    let config = site.client_config(&router.endpoint);
    let mut args = vec!["sim", "--headless", "--chair", "chair1", "--zenoh-config"];
    args.push(config.to_str().unwrap());
    args.extend_from_slice(extra);
    let robot = as_user("robot-chair1", &args);
    let (robot, line) =
        support::site::spawn_reading_first_line(robot, std::process::Stdio::inherit());
    assert!(line.starts_with("conav sim: chair chair1"), "{line}");
    (site, router, config, robot)
}

#[test]
fn strangers_are_refused_and_only_the_bridge_drives_the_chair() {
    let (site, router, config, _robot) = site_with_chair("acl", &[]);
    let config_arg = config.to_str().unwrap();

    // A wrong password: the session is refused.
    let out = as_user(
        "viewer",
        &[
            "echo",
            "conav/**",
            "--zenoh-config",
            config_arg,
            "--count",
            "1",
        ],
    )
    .env("CONAV_ZENOH_PASSWORD", "guess")
    .output()
    .unwrap();
    assert!(!out.status.success(), "a wrong password must be refused");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("could not open the Zenoh session"), "{err}");
    assert!(
        err.contains("did not accept this user and password"),
        "it says why: {err}"
    );
    assert!(!err.contains("guess"), "the password is never shown: {err}");
    // No credentials at all: refused too.
    let out = Command::new(BIN)
        .args([
            "echo",
            "conav/**",
            "--zenoh-config",
            config_arg,
            "--count",
            "1",
        ])
        .env("RUST_LOG", "error")
        .output()
        .unwrap();
    assert!(!out.status.success(), "an anonymous client must be refused");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no user and password were given"),
        "it says why: {err}"
    );
    // A router whose certificate the client's CA did not sign is not trusted, with the
    // right password or not.
    let other = site.path("other-ca");
    make_certificates(&other);
    let untrusting =
        site.client_config_with_ca(&router.endpoint, &other.join("ca.pem"), "other.json5");
    let out = as_user(
        "viewer",
        &[
            "echo",
            "conav/**",
            "--zenoh-config",
            untrusting.to_str().unwrap(),
            "--count",
            "1",
        ],
    )
    .output()
    .unwrap();
    assert!(
        !out.status.success(),
        "a router with an unknown certificate must not be trusted"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("the router's TLS certificate is not trusted"),
        "it says why: {err}"
    );

    // The viewer sees the chair, but its joystick never reaches it.
    let x0 = truth_x(&config);
    let out = drive("viewer", &config);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::thread::sleep(std::time::Duration::from_millis(500));
    let x1 = truth_x(&config);
    assert!(
        (x1 - x0).abs() < 0.02,
        "a viewer moved the chair: {x0} → {x1}"
    );

    // The bridge's does.
    let out = drive("bridge", &config);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::thread::sleep(std::time::Duration::from_millis(500));
    let x2 = truth_x(&config);
    assert!(x2 - x1 > 0.3, "the bridge drives the chair: {x1} → {x2}");

    let log = router.kill();
    assert!(
        log.lines()
            .any(|l| l.contains("unauthorized") && l.contains("conav/chair1/cmd/joy")),
        "the router logs the refused put: {}",
        log.lines()
            .filter(|l| l.contains("unauthorized"))
            .take(5)
            .collect::<Vec<_>>()
            .join("\n")
    );
}

/// Runs `conav ARGS` as `user` at `RUST_LOG=trace`, its password read from `password_file`,
/// until it ends or for at most `secs`; everything it printed, stdout then stderr.
fn traced(user: &str, password_file: &Path, args: &[&str], secs: f64) -> String {
    use std::io::Read;
    let mut child = Command::new(BIN)
        .args(args)
        .env("CONAV_ZENOH_USER", user)
        .env("CONAV_ZENOH_PASSWORD_FILE", password_file)
        .env_remove("CONAV_ZENOH_PASSWORD")
        .env("RUST_LOG", "trace")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let drain = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            let _ = r.read_to_end(&mut bytes);
            String::from_utf8_lossy(&bytes).into_owned()
        })
    };
    let out = drain(Box::new(child.stdout.take().unwrap()));
    let err = drain(Box::new(child.stderr.take().unwrap()));
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs_f64(secs);
    while child.try_wait().unwrap().is_none() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
    out.join().unwrap() + &err.join().unwrap()
}

#[test]
fn no_password_reaches_any_output_at_trace_level() {
    let site = Site::new("trace");
    let router = site.router_logging("tls/127.0.0.1:0", "trace");
    let config = site.client_config(&router.endpoint);
    let config_arg = config.to_str().unwrap();
    let file = |user: &str| site.path(&format!("{user}.password"));
    let wrong = site.path("wrong.password");
    std::fs::write(&wrong, "wrong-guess-4711\n").unwrap();
    let recording = site.path("trace.mcap");
    let recording_arg = recording.to_str().unwrap();

    let mut outputs = Vec::new();
    // The chair, and while it runs the clients that watch, drive and record it.
    let chair = std::thread::spawn({
        let (file, config) = (file("robot-chair1"), config_arg.to_owned());
        move || {
            let args = [
                "sim",
                "--headless",
                "--chair",
                "chair1",
                "--zenoh-config",
                &config,
            ];
            traced("robot-chair1", &file, &args, 14.0)
        }
    });
    std::thread::sleep(std::time::Duration::from_secs(4));
    let echo = traced(
        "viewer",
        &file("viewer"),
        &[
            "echo",
            "conav/chair1/state/odom",
            "--zenoh-config",
            config_arg,
            "--count",
            "1",
            "--duration",
            "8",
        ],
        10.0,
    );
    assert!(
        echo.contains("\"conav/chair1/state/odom\""),
        "echo saw the chair: {}",
        tail(&echo)
    );
    outputs.push(("echo", echo));
    let publish = traced(
        "bridge",
        &file("bridge"),
        &[
            "pub",
            "conav/chair1/cmd/joy",
            r#"{"forward": 0.2, "turn": 0}"#,
            "--zenoh-config",
            config_arg,
        ],
        8.0,
    );
    outputs.push(("pub", publish));
    let record = traced(
        "viewer",
        &file("viewer"),
        &[
            "record",
            "--zenoh-config",
            config_arg,
            "--out",
            recording_arg,
            "--duration",
            "2",
        ],
        8.0,
    );
    assert!(
        recording.exists(),
        "record wrote its file: {}",
        tail(&record)
    );
    outputs.push(("record", record));
    let refused = traced(
        "viewer",
        &wrong,
        &[
            "echo",
            "conav/**",
            "--zenoh-config",
            config_arg,
            "--count",
            "1",
        ],
        10.0,
    );
    outputs.push(("echo with a wrong password", refused));
    let sim = chair.join().unwrap();
    assert!(
        sim.contains("conav sim: chair chair1"),
        "the chair ran: {}",
        tail(&sim)
    );
    assert!(
        sim.contains("usrpwd") && sim.contains("(hidden)"),
        "zenoh's configuration line, which carries the password, is logged with it hidden"
    );
    outputs.push(("sim", sim));
    let replay = traced(
        "robot-chair1",
        &file("robot-chair1"),
        &[
            "replay",
            recording_arg,
            "--headless",
            "--speed",
            "4",
            "--zenoh-config",
            config_arg,
        ],
        8.0,
    );
    outputs.push(("replay", replay));
    let ui = traced(
        "bridge",
        &file("bridge"),
        &["ui", "--zenoh-config", config_arg, "--http", "127.0.0.1:0"],
        4.0,
    );
    assert!(
        ui.contains("conav ui: URLs in"),
        "the UI ran: {}",
        tail(&ui)
    );
    assert!(
        !ui.contains("token="),
        "no token on a stdout that is not a terminal"
    );
    outputs.push(("ui", ui));
    outputs.push(("router", router.kill()));

    for (what, text) in &outputs {
        assert!(
            text.len() > 1000,
            "{what} logged at trace level: {}",
            tail(text)
        );
        for secret in support::site::USERS
            .iter()
            .map(|(_, p)| *p)
            .chain(["wrong-guess-4711"])
        {
            assert!(
                !text.contains(secret),
                "{what} printed a password: {}",
                text.lines()
                    .find(|l| l.contains(secret))
                    .unwrap_or_default()
                    .replace(secret, "<HERE>")
            );
        }
    }
}

/// The last lines of a long output, for a failure's message.
fn tail(text: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(15)..].join("\n")
}

#[test]
fn a_router_with_an_access_list_and_no_users_refuses_to_start() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(BIN)
        .args(["router", "--zenoh-config"])
        .arg(repo.join("deploy/router.json5"))
        .args(["--listen", "tcp/127.0.0.1:0"])
        .env("RUST_LOG", "error")
        .output()
        .unwrap();
    assert!(!out.status.success(), "it must not start open");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no users dictionary")
            && err.contains("--users FILE")
            && err.contains("--allow-anonymous"),
        "{err}"
    );
    // An empty dictionary is no better.
    let empty = std::env::temp_dir().join(format!("conav-empty-users-{}", std::process::id()));
    std::fs::write(&empty, "\n").unwrap();
    let out = Command::new(BIN)
        .args(["router", "--zenoh-config"])
        .arg(repo.join("deploy/router.json5"))
        .args(["--listen", "tcp/127.0.0.1:0", "--users"])
        .arg(&empty)
        .env("RUST_LOG", "error")
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&empty);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("names no user"), "{err}");
}

#[cfg(unix)]
#[test]
fn the_secret_scripts_make_an_existing_folder_private() {
    use std::os::unix::fs::PermissionsExt;
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("conav-secrets-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir(&dir).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    // Left by someone before: readable by everyone.
    for old in [
        "users.txt",
        "viewer.password",
        "developer.password",
        "router-key.pem",
    ] {
        std::fs::write(dir.join(old), "old\n").unwrap();
        std::fs::set_permissions(dir.join(old), std::fs::Permissions::from_mode(0o644)).unwrap();
    }
    for script in [
        "scripts/make-credentials.sh",
        "scripts/make-certificates.sh",
    ] {
        let out = Command::new("bash")
            .arg(repo.join(script))
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{script}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(
            String::from_utf8_lossy(&out.stdout).trim(),
            dir.to_str().unwrap()
        );
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("owner-only (0700)"),
            "{script} says so"
        );
    }
    let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode(&dir), 0o700, "the folder");
    let mut secrets = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".password") || name == "users.txt" || name.ends_with("-key.pem") {
            assert_eq!(mode(&path), 0o600, "{name}");
            secrets += 1;
        } else {
            assert!(
                name == "ca.pem" || name == "router.pem",
                "an unexpected file {name}"
            );
        }
    }
    assert_eq!(secrets, 7, "users.txt, five passwords, the router's key");
    assert!(!std::fs::read_to_string(dir.join("users.txt"))
        .unwrap()
        .contains("old"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A twist as `/cmd_vel` carries it: CDR, 0.6 m/s forward.
fn cmd_vel_twist() -> Vec<u8> {
    let mut w = conav_protocol::ros2::cdr::CdrWriter::default();
    for v in [0.6, 0.0, 0.0, 0.0, 0.0, 0.0] {
        w.f64(v);
    }
    w.finish()
}

/// Puts `/chair1/cmd_vel` as `user` for 1.5 s at 20 Hz.
async fn ros2_drive(user: &str, config: &Path, key: &str) {
    let session = support::site::session_as(user, config).await;
    for i in 0..30i64 {
        let attachment = conav_protocol::ros2::Attachment {
            sequence: i + 1,
            source_time_ns: 0,
            gid: [7; 16],
        };
        session
            .put(key, cmd_vel_twist())
            .attachment(attachment.encode())
            .await
            .unwrap();
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    session.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn a_chairs_ros2_topics_are_its_own_and_only_a_commander_drives_it_through_ros2() {
    use conav_protocol::ros2::{msgs, Qos, RosTopic};

    let (_site, _router, config, _robot) = site_with_chair(
        "acl-ros2",
        &["--ros2-domain", "0", "--ros2-namespace", "/chair1"],
    );

    let odom = RosTopic::new("/chair1", "odom", msgs::ODOMETRY, Qos::reliable(10)).key(0);
    let cmd_vel = RosTopic::new("/chair1", "cmd_vel", msgs::TWIST, Qos::reliable(10)).key(0);
    // The viewer reads the chair's /chair1/odom; what another chair puts there never
    // reaches it (every genuine sample counts from 1, the impostor's says -5).
    let viewer = support::site::session_as("viewer", &config).await;
    let seen = viewer.declare_subscriber(odom.as_str()).await.unwrap();
    let impostor = support::site::session_as("robot-chair2", &config).await;
    let fake = conav_protocol::ros2::Attachment {
        sequence: -5,
        source_time_ns: 0,
        gid: [9; 16],
    };
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(3);
    let (mut genuine, mut forged) = (0, 0);
    while std::time::Instant::now() < deadline {
        impostor
            .put(odom.as_str(), vec![0, 1, 0, 0])
            .attachment(fake.encode())
            .await
            .unwrap();
        while let Ok(Some(s)) = seen.try_recv() {
            let a = conav_protocol::ros2::Attachment::decode(&s.attachment().unwrap().to_bytes())
                .unwrap();
            if a.sequence < 0 {
                forged += 1;
            } else {
                genuine += 1;
            }
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    assert!(genuine > 20, "the viewer gets /chair1/odom: {genuine}");
    assert_eq!(forged, 0, "another chair published on /chair1/odom");
    impostor.close().await.unwrap();

    // A viewer's /cmd_vel never moves the chair; the bridge's does.
    let x0 = truth_x(&config);
    ros2_drive("viewer", &config, &cmd_vel).await;
    tokio::time::sleep(std::time::Duration::from_millis(500)).await;
    let x1 = truth_x(&config);
    assert!(
        (x1 - x0).abs() < 0.02,
        "a viewer's /cmd_vel moved the chair: {x0} → {x1}"
    );
    ros2_drive("bridge", &config, &cmd_vel).await;
    tokio::time::sleep(std::time::Duration::from_millis(500)).await;
    let x2 = truth_x(&config);
    assert!(
        x2 - x1 > 0.3,
        "the bridge's /cmd_vel drives the chair: {x1} → {x2}"
    );
    viewer.close().await.unwrap();
}
