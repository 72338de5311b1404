//! The declared Rust version is true: `scripts/check_versions.py` passes on the workspace,
//! and reports a copy whose rust-version (and Dockerfile image) were lowered, naming the
//! crates and their versions.

use std::path::Path;
use std::process::Command;

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let name = entry.file_name();
        if ["target", ".git", "node_modules"]
            .iter()
            .any(|n| name == *n)
        {
            continue;
        }
        let (src, dst) = (entry.path(), to.join(&name));
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&src, &dst);
        } else {
            std::fs::copy(&src, &dst).unwrap();
        }
    }
}

fn check(root: &Path) -> (bool, String) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/check_versions.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(root)
        .output()
        .expect("python3 runs");
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

#[test]
fn the_declared_rust_version_holds_and_a_lowered_one_is_reported() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (ok, text) = check(root);
    assert!(ok, "the workspace itself: {text}");

    let copy = std::env::temp_dir().join(format!("conav-versions-{}", std::process::id()));
    copy_tree(root, &copy);
    let manifest = std::fs::read_to_string(copy.join("Cargo.toml")).unwrap();
    let lowered = manifest
        .lines()
        .map(|l| {
            if l.starts_with("rust-version") {
                "rust-version = \"1.80\"".to_owned()
            } else {
                l.to_owned()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(copy.join("Cargo.toml"), lowered).unwrap();
    let dockerfile = std::fs::read_to_string(copy.join("Dockerfile")).unwrap();
    let old_image: String = dockerfile
        .lines()
        .map(|l| match l.strip_prefix("FROM rust:") {
            Some(rest) => format!(
                "FROM rust:1.79{}",
                &rest[rest.find('-').unwrap_or(rest.len())..]
            ),
            None => l.to_owned(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(copy.join("Dockerfile"), old_image).unwrap();
    let (ok, text) = check(&copy);
    std::fs::remove_dir_all(&copy).ok();
    assert!(!ok, "a lowered rust-version must be reported");
    let crate_line = text
        .lines()
        .find(|l| l.contains(" needs Rust ") && l.contains("rust-version 1.80"))
        .unwrap_or_else(|| panic!("no crate named: {text}"));
    let mut words = crate_line.split(' ');
    let (name, version) = (words.next().unwrap(), words.next().unwrap());
    assert!(!name.is_empty() && version.contains('.'), "{crate_line}");
    assert!(
        text.contains("Dockerfile: the build image rust:1.79 is older"),
        "{text}"
    );
}
