//! The README's Python example, run unchanged with the stock `eclipse-zenoh` package
//! against a running simulator.

use crate::support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::SimProcess;

const EXAMPLE: &str = "examples/subscribe_odom.py";

#[test]
fn the_readme_shows_the_example_verbatim() {
    let root = env!("CARGO_MANIFEST_DIR");
    let readme = std::fs::read_to_string(format!("{root}/README.md")).expect("README.md");
    let example = std::fs::read_to_string(format!("{root}/{EXAMPLE}")).expect("example");
    assert!(
        readme.contains(example.trim()),
        "README.md must show {EXAMPLE} as it is"
    );
}

#[test]
fn the_python_example_prints_odometry() {
    let python = std::env::var("CONAV_PYTHON").unwrap_or_else(|_| "python3".into());
    let has_zenoh = Command::new(&python)
        .args(["-c", "import zenoh"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        has_zenoh,
        "{python} with the eclipse-zenoh package is needed: pip install eclipse-zenoh==1.10.2 \
         (scripts/test.sh installs it in target/python and sets CONAV_PYTHON)"
    );
    let sim = SimProcess::start(&[]);
    let mut child = Command::new(&python)
        .arg(format!("{}/{EXAMPLE}", env!("CARGO_MANIFEST_DIR")))
        .arg(&sim.endpoint)
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    let rx = support::stdout_lines(&mut child);
    let deadline = Instant::now() + Duration::from_secs(15);
    let mut lines = Vec::new();
    while lines.len() < 3 && Instant::now() < deadline {
        if let Ok(line) = rx.recv_timeout(Duration::from_millis(100)) {
            lines.push(line);
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(
        lines.len(),
        3,
        "three odometry lines from Python: {lines:?}"
    );
    assert!(
        lines
            .iter()
            .all(|l| l.contains(" s  x=") && l.ends_with("m/s")),
        "{lines:?}"
    );
}
