//! The Zenoh side closed to strangers, with the repository's router configuration
//! (deploy/router.json5) run by `conav router`: every client authenticates, and the access
//! list decides who may put what. A client with a wrong password is refused; a viewer's
//! `cmd/joy` never reaches the chair (and the router logs the refusal); the UI bridge's
//! does. The chair, the viewer and the bridge are separate processes on loopback, as on a
//! site with one router.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_conav");

/// A child killed when the test ends, however it ends.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A private folder with the users' dictionary and a client configuration for `router`.
struct Site {
    dir: PathBuf,
}

impl Site {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("conav-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("users.txt"),
            "robot-chair1:robot-secret-1\nbridge:bridge-secret\nviewer:viewer-secret\n",
        )
        .unwrap();
        Self { dir }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    fn client_config(&self, router: &str) -> PathBuf {
        let path = self.path("client.json5");
        std::fs::write(
            &path,
            format!("{{ mode: \"client\", connect: {{ endpoints: [\"{router}\"] }} }}"),
        )
        .unwrap();
        path
    }
}

impl Drop for Site {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// `conav` with `user`'s credentials in its environment (never on its command line).
fn as_user(user: &str, password: &str, args: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.args(args)
        .env("CONAV_ZENOH_USER", user)
        .env("CONAV_ZENOH_PASSWORD", password)
        .env("RUST_LOG", "error");
    c
}

/// Starts a process and reads its first stdout line, which names where it listens.
fn spawn_reading_first_line(mut cmd: Command, stderr: Stdio) -> (Killed, String) {
    let mut child = cmd.stdout(Stdio::piped()).stderr(stderr).spawn().unwrap();
    let mut reader = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    reader.read_line(&mut line).unwrap();
    // Keep draining stdout so the child never blocks on a full pipe.
    std::thread::spawn(move || {
        let _ = std::io::copy(&mut reader, &mut std::io::sink());
    });
    (Killed(child), line)
}

fn truth_x(config: &Path) -> f64 {
    let out = as_user(
        "viewer",
        "viewer-secret",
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

fn drive(user: &str, password: &str, config: &Path) -> Output {
    as_user(
        user,
        password,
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
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut router = Command::new(BIN);
    router
        .args(["router", "--zenoh-config"])
        .arg(repo.join("deploy/router.json5"))
        .args(["--listen", "tcp/127.0.0.1:0", "--users"])
        .arg(site.path("users.txt"))
        // The access list's refusals are logged at trace level.
        .env(
            "RUST_LOG",
            "error,zenoh::net::routing::interceptor::access_control=trace",
        );
    let (mut router, line) = spawn_reading_first_line(router, Stdio::piped());
    let endpoint = line
        .split_whitespace()
        .find(|w| w.starts_with("tcp/"))
        .unwrap_or_else(|| panic!("no endpoint in {line:?}"))
        .to_owned();
    let router_log = router.0.stderr.take().unwrap();
    let log = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = BufReader::new(router_log).read_to_string(&mut text);
        text
    });
    let config = site.client_config(&endpoint);
    let config_arg = config.to_str().unwrap();

    let mut robot = as_user(
        "robot-chair1",
        "robot-secret-1",
        &[
            "sim",
            "--headless",
            "--chair",
            "chair1",
            "--zenoh-config",
            config_arg,
        ],
    );
    if let Ok(cache) = std::env::var("CONAV_CACHE_DIR") {
        robot.env("CONAV_CACHE_DIR", cache);
    }
    let (_robot, line) = spawn_reading_first_line(robot, Stdio::inherit());
    assert!(line.starts_with("conav sim: chair chair1"), "{line}");

    // A wrong password: the session is refused.
    let out = as_user(
        "viewer",
        "guess",
        &[
            "echo",
            "conav/**",
            "--zenoh-config",
            config_arg,
            "--count",
            "1",
        ],
    )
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

    // The viewer sees the chair, but its joystick never reaches it.
    let x0 = truth_x(&config);
    let out = drive("viewer", "viewer-secret", &config);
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
    let out = drive("bridge", "bridge-secret", &config);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::thread::sleep(std::time::Duration::from_millis(500));
    let x2 = truth_x(&config);
    assert!(x2 - x1 > 0.3, "the bridge drives the chair: {x1} → {x2}");

    drop(router);
    let log = log.join().unwrap();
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
