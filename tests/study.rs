//! `conav study` end to end on a building of its own (not the corridor): every output file,
//! a participant's trial the same for the same seed whatever `--jobs` is, however many take
//! part and whichever other modes run, `conav study score` giving a
//! trajectory the same measures, and bad arguments refused before any trial runs.

use std::path::Path;
use std::process::{Command, Output};

/// A 14 m × 8 m hall: a table across the straight way from start to end, a pillar north
/// of it and a cabinet to the south, so every mode has to choose a side.
const HALL: &str = r#"
name = "study-hall"
description = "A hall with a table across the way"
[chair]
start = { x = 1.5, y = 4.0 }
[[destination]]
name = "start"
pose = { x = 1.5, y = 4.0 }
[[destination]]
name = "end"
pose = { x = 12.0, y = 4.0 }
[[obstacle]]
kind = "polygon"
name = "walls"
points = [[0.0, 0.0], [14.0, 0.0], [14.0, 8.0], [0.0, 8.0], [0.0, 7.9], [13.9, 7.9], [13.9, 0.1], [0.1, 0.1], [0.1, 7.9], [0.0, 7.9]]
z = [0.0, 3.0]
[[obstacle]]
kind = "box"
name = "table"
center = [6.5, 4.0]
size = [1.2, 1.6]
z = [0.0, 0.75]
[[obstacle]]
kind = "cylinder"
name = "pillar"
center = [6.5, 6.6]
radius = 0.3
z = [0.0, 3.0]
[[obstacle]]
kind = "box"
name = "cabinet"
center = [9.0, 1.0]
size = [1.0, 0.6]
z = [0.0, 1.8]
"#;

fn conav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_conav"))
        .args(args)
        .env("RUST_LOG", "error")
        .output()
        .expect("conav runs")
}

fn study(scenario: &Path, out: &Path, participants: &str, jobs: &str, modes: &str) -> Output {
    conav(&[
        "study",
        "--modes",
        modes,
        "--participants",
        participants,
        "--reps",
        "1",
        "--scenario",
        scenario.to_str().unwrap(),
        "--seed",
        "7",
        "--jobs",
        jobs,
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn a_short_study_runs_end_to_end_and_is_the_same_whatever_the_jobs() {
    let dir = std::env::temp_dir().join(format!("conav-study-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("hall.toml");
    std::fs::write(&scenario, HALL).unwrap();

    let (a, b) = (dir.join("a"), dir.join("b"));
    let out = study(&scenario, &a, "2", "2", "manual,shared,autonomous");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        said.contains("| default | manual |") && said.contains("6 trials"),
        "{said}"
    );
    for file in [
        "trials.csv",
        "summary.csv",
        "report.md",
        "figures/trajectories-default.svg",
        "figures/trajectories-default.png",
        "figures/measures.svg",
        "figures/measures.png",
    ] {
        assert!(a.join(file).is_file(), "{file} is written");
    }
    let trajectories: Vec<_> = std::fs::read_dir(a.join("trajectories")).unwrap().collect();
    assert_eq!(trajectories.len(), 6, "one trajectory per trial");
    let trials = std::fs::read_to_string(a.join("trials.csv")).unwrap();
    assert_eq!(trials.lines().count(), 7, "{trials}");
    // Every trial reached the end of this hall.
    for line in trials.lines().skip(1) {
        assert_eq!(line.split(',').nth(5), Some("1"), "not reached: {line}");
    }
    let report = std::fs::read_to_string(a.join("report.md")).unwrap();
    assert!(
        report.contains("study-hall") && report.contains("Completion time"),
        "{report}"
    );
    assert!(
        report.contains("## Modes compared, arm default") && report.contains("Wald χ²(2)"),
        "the report has the tests between modes: {report}"
    );

    // One thread, the first participant alone, and one mode of three: their shared trial
    // the same bytes but its place in the session (`order`, the fifth column: a trial's
    // seed and person come from the study's seed, the participant's index and the mode,
    // never from the thread that ran it, from how many took part, or from which other
    // modes ran).
    let out = study(&scenario, &b, "1", "1", "shared");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let alone = std::fs::read_to_string(b.join("trials.csv")).unwrap();
    let but_order = |line: &str| {
        let mut fields: Vec<&str> = line.split(',').collect();
        fields.remove(4);
        fields.join(",")
    };
    let first: Vec<String> = trials
        .lines()
        .filter(|l| l.starts_with("default,1,shared,"))
        .map(but_order)
        .collect();
    assert_eq!(first.len(), 1, "{trials}");
    assert_eq!(
        alone.lines().skip(1).map(but_order).collect::<Vec<_>>(),
        first,
        "the first participant's shared trial differs between --jobs 2 with three modes and --jobs 1 with one"
    );
    assert_eq!(alone.lines().next(), trials.lines().next(), "the header");

    // A trajectory scored as a recorded one: the same measures.
    let manual = a.join("trajectories/default-p01-manual-1.csv");
    let out = conav(&["study", "score", manual.to_str().unwrap(), "--end", "12,4"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let scored = String::from_utf8_lossy(&out.stdout);
    let row = scored.lines().nth(1).unwrap();
    let listed = trials
        .lines()
        .find(|l| l.starts_with("default,1,manual,"))
        .unwrap();
    let field = |line: &str, k: usize| line.split(',').nth(k).unwrap().parse::<f64>().unwrap();
    // score: file,reached,completion,length,angle,control,collisions; trials.csv from col 5.
    for (s, t, tol) in [
        (2, 6, 0.01),
        (3, 7, 0.01),
        (4, 8, 0.01),
        (5, 9, 0.05),
        (6, 10, 0.0),
    ] {
        assert!(
            (field(row, s) - field(listed, t)).abs() <= tol,
            "score {row} vs trial {listed}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_study_arguments_fail_before_any_trial_naming_what_is_wrong() {
    for (args, says) in [
        (vec!["--arm", "x:blend.lamda=1"], "--arm arm x: blend.lamda"),
        (vec!["--modes", "manual,fast"], "\"fast\" is not manual"),
        (vec!["--scenario", "nowhere"], "nowhere"),
        (vec!["--participants", "0"], "at least 1"),
        (
            vec!["--arm", "a:", "--arm", "a:blend.lambda=0.5"],
            "given twice",
        ),
    ] {
        let mut all = vec!["study", "--out", "/nonexistent/never-written"];
        all.extend(args.iter());
        let out = conav(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(says),
            "{args:?}: {err}"
        );
    }
    let dir = std::env::temp_dir().join(format!("conav-score-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "t,x,y,theta,forward,turn\n0,0,0,0,0,0\n0,1,0,0,0,0\n").unwrap();
    let out = conav(&["study", "score", bad.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("bad.csv: line 3"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
