//! The Zenoh side closed to strangers, with the repository's router configuration
//! (deploy/router.json5) run by `conav router` on TLS: clients verify the router's
//! certificate, every client authenticates, and the access
//! list decides who may put what. A client with a wrong password is refused; a viewer's
//! `cmd/joy` never reaches the chair (and the router logs the refusal); the UI bridge's
//! does. The chair, the viewer and the bridge are separate processes on loopback, as on a
//! site with one router.

use std::path::Path;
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

#[test]
fn strangers_are_refused_and_only_the_bridge_drives_the_chair() {
    let site = Site::new("acl");
    let router = site.router("tls/127.0.0.1:0");
    let config = site.client_config(&router.endpoint);
    let config_arg = config.to_str().unwrap();

    let robot = as_user(
        "robot-chair1",
        &[
            "sim",
            "--headless",
            "--chair",
            "chair1",
            "--zenoh-config",
            config_arg,
        ],
    );
    let (_robot, line) =
        support::site::spawn_reading_first_line(robot, std::process::Stdio::inherit());
    assert!(line.starts_with("conav sim: chair chair1"), "{line}");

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
