//! `conav record` and `conav replay` end to end: every sample read back with the mcap
//! crate and with the stock Python reader, a recorder killed outright, a file cut in the
//! middle of a chunk, and a replay that a subscriber sees as the same sequence.

use crate::support;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use conav_bus::{open_session, SessionOptions};
use conav_protocol::{encode, JsonMessage, Odometry, Pose2, Twist2};
use futures_util::StreamExt;
use support::Collector;
use tokio_tungstenite::tungstenite::Message;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;

const ODOM: &str = "conav/rec1/state/odom";

fn odom(k: u32) -> Odometry {
    Odometry {
        stamp: f64::from(k) * 0.02,
        frame: "odom".into(),
        child_frame: "base_link".into(),
        pose: Pose2::new(f64::from(k) * 0.01, 0.5, 0.0),
        twist: Twist2 { v: 0.5, w: 0.1 },
    }
}

fn recorder(endpoint: &str, out: &std::path::Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_conav"))
        .args(["record", "--connect", endpoint, "--out"])
        .arg(out)
        .arg("conav/rec1/**")
        .env("RUST_LOG", "error")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("conav record starts")
}

fn signal(child: &Child, name: &str) {
    let ok = Command::new("kill")
        .args([name, &child.id().to_string()])
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "kill {name}");
}

/// Publishes odometry `range` on a publisher that waits for the network, once the
/// recorder's subscriber is known.
async fn publish(session: &zenoh::Session, range: std::ops::Range<u32>) {
    let publisher = session
        .declare_publisher(ODOM)
        .encoding(Encoding::from(Odometry::encoding()))
        .congestion_control(CongestionControl::Block)
        .await
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(15);
    while !publisher.matching_status().await.unwrap().matching() {
        assert!(Instant::now() < deadline, "the recorder never subscribed");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    for k in range {
        publisher.put(encode(&odom(k))).await.unwrap();
        if k % 20 == 0 {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
}

/// The odometry messages of a file, in file order, and whether it read to the end.
fn odometry_in(bytes: &[u8]) -> (Vec<Vec<u8>>, bool) {
    let stream =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
            .expect("an MCAP file");
    let mut out = Vec::new();
    for m in stream {
        match m {
            Ok(m) if m.channel.topic == ODOM => out.push(m.data.into_owned()),
            Ok(_) => {}
            Err(_) => return (out, false),
        }
    }
    (out, true)
}

/// Checks that `got` is the recorded sequence from its first sample on, at least
/// `at_least` long (said by index, not by dumping bytes).
fn assert_prefix(got: &[Vec<u8>], at_least: usize, what: &str) {
    assert!(
        got.len() >= at_least,
        "{what}: {} messages, expected at least {at_least}",
        got.len()
    );
    if let Some(k) = (0..got.len()).find(|&k| got[k] != encode(&odom(k as u32))) {
        panic!("{what}: message {k} is not the one published");
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn recorded_samples_read_back_survive_a_kill_and_replay_in_order() {
    let dir = std::env::temp_dir().join(format!("conav-recording-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let session = open_session(&SessionOptions {
        mode: "peer",
        listen: vec!["tcp/127.0.0.1:0".into()],
        ..SessionOptions::default()
    })
    .await
    .unwrap();
    let endpoint = conav_bus::locators(&session).await[0].clone();

    // A whole recording, stopped as a service is (SIGTERM).
    let path = dir.join("whole.mcap");
    let mut rec = recorder(&endpoint, &path);
    publish(&session, 0..150).await;
    // Long enough for the recorder to close a chunk.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    publish(&session, 150..300).await;
    // One command, which a replay must never publish.
    session
        .put("conav/rec1/cmd/joy", r#"{"forward": 1.0, "turn": 0.0}"#)
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    signal(&rec, "-TERM");
    let status = rec.wait().unwrap();
    let mut said = String::new();
    BufReader::new(rec.stdout.take().unwrap())
        .read_line(&mut said)
        .unwrap();
    assert!(status.success(), "conav record: {status}");
    assert!(said.contains("301 message(s)"), "{said}");
    let bytes = std::fs::read(&path).unwrap();
    let (all, whole) = odometry_in(&bytes);
    assert!(whole);
    assert_prefix(&all, 300, "the whole recording");
    assert_eq!(all.len(), 300);
    // Chunked and indexed, with the message's JSON Schema on its channel.
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    assert!(
        summary.chunk_indexes.len() >= 2,
        "{} chunk(s)",
        summary.chunk_indexes.len()
    );
    let channel = summary
        .channels
        .values()
        .find(|c| c.topic == ODOM)
        .expect("the odometry channel");
    assert_eq!(channel.message_encoding, "json");
    let schema = channel.schema.as_ref().expect("a schema");
    assert_eq!(
        (schema.name.as_str(), schema.encoding.as_str()),
        ("conav.odom.v1", "jsonschema")
    );
    let schema: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
    assert!(schema["properties"]["twist"].is_object(), "{schema}");

    // The stock Python reader opens it.
    let python = std::env::var("CONAV_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = Command::new(&python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/examples/read_mcap.py"
        ))
        .arg(&path)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{python} examples/read_mcap.py (pip install mcap==1.6.0; scripts/test.sh does): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(read["topics"][ODOM]["messages"], 300, "{read}");
    assert_eq!(read["topics"][ODOM]["schema"], "conav.odom.v1", "{read}");

    // Cut in the middle of its last chunk: every earlier chunk is read whole.
    let last = summary.chunk_indexes.last().unwrap();
    let before: usize = summary.chunk_indexes[..summary.chunk_indexes.len() - 1]
        .iter()
        .map(|c| {
            summary
                .stream_chunk(&bytes, c)
                .unwrap()
                .filter(|m| m.as_ref().is_ok_and(|m| m.channel.topic == ODOM))
                .count()
        })
        .sum();
    let cut = (last.chunk_start_offset + last.chunk_length / 2) as usize;
    let (survived, whole) = odometry_in(&bytes[..cut]);
    assert!(!whole);
    assert!(before >= 150, "{before} messages before the last chunk");
    assert_prefix(&survived, before, "the file cut in its last chunk");

    // A recorder killed outright: what it closed before is readable.
    let killed = dir.join("killed.mcap");
    let mut rec = recorder(&endpoint, &killed);
    publish(&session, 0..100).await;
    tokio::time::sleep(Duration::from_millis(2500)).await;
    publish(&session, 100..150).await;
    signal(&rec, "-KILL");
    rec.wait().unwrap();
    let (survived, whole) = odometry_in(&std::fs::read(&killed).unwrap());
    assert!(!whole, "a killed recorder wrote no summary");
    assert_prefix(&survived, 100, "the killed recorder's file");

    // The replay: a subscriber sees the same sequence, and no command.
    let mut replay = Command::new(env!("CARGO_BIN_EXE_conav"))
        .args([
            "replay",
            "--http",
            "127.0.0.1:0",
            "--loop",
            "--speed",
            "4",
            "--listen",
            "tcp/127.0.0.1:0",
        ])
        .arg(&path)
        .env("RUST_LOG", "error")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(replay.stdout.take().unwrap());
    let mut read_line = || {
        let mut line = String::new();
        out.read_line(&mut line).unwrap();
        line
    };
    let line = read_line();
    let viewer_page =
        support::ui_urls(&read_line()).expect("the replay serves the UI")["viewer"].clone();
    let replay_endpoint = line
        .split_whitespace()
        .find(|w| w.starts_with("tcp/"))
        .unwrap_or_else(|| panic!("no endpoint in {line:?}"))
        .to_owned();
    let watcher = support::connect(&replay_endpoint).await;
    let seen = Collector::<Odometry>::subscribe(&watcher, ODOM).await;
    let commands = watcher
        .declare_subscriber("conav/rec1/cmd/**")
        .await
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let sequence: Vec<Odometry> = (0..300).map(odom).collect();
    let found = loop {
        let all = seen.all();
        let whole_round = all.windows(300).any(|w| w == sequence.as_slice());
        if whole_round || Instant::now() > deadline {
            break whole_round;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    // The replay's own UI lists the recorded chair and streams its samples, as if live.
    let host = viewer_page
        .trim_start_matches("http://")
        .split('/')
        .next()
        .unwrap();
    let token = viewer_page.rsplit("token=").next().unwrap();
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{host}/ws?token={token}"))
        .await
        .expect("the replay's UI socket");
    let (mut listed, mut streamed) = (false, false);
    let ui_deadline = Instant::now() + Duration::from_secs(15);
    while !(listed && streamed) {
        let t = match tokio::time::timeout_at(ui_deadline.into(), ws.next()).await {
            Ok(Some(Ok(Message::Text(t)))) => t,
            Ok(Some(Ok(_))) => continue,
            _ => break,
        };
        let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
        listed |= v["type"] == "chairs"
            && v["chairs"]
                .as_array()
                .is_some_and(|c| c.iter().any(|c| c == "rec1"));
        streamed |= v["type"] == "sample" && v["chair"] == "rec1" && v["topic"] == "state/odom";
    }
    let _ = replay.kill();
    let _ = replay.wait();
    assert!(
        listed && streamed,
        "the replay's UI: chair listed {listed}, odometry streamed {streamed}"
    );
    assert!(
        found,
        "no whole round of the recording among {} samples",
        seen.count()
    );
    assert!(
        commands.try_recv().unwrap().is_none(),
        "a replay published a command"
    );
    std::fs::remove_dir_all(&dir).ok();
}
