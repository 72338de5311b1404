//! The web UI's server over real sockets: tokens, roles, malformed frames, slow clients.

use crate::support;

use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use support::SimProcess;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{connect_async, MaybeTlsStream, WebSocketStream};

type Socket = WebSocketStream<MaybeTlsStream<tokio::net::TcpStream>>;

async fn open(sim: &SimProcess, role: &str) -> Socket {
    let (ws, _) = connect_async(sim.ws_url(&sim.token(role)))
        .await
        .expect("websocket");
    ws
}

/// The next text frame whose JSON satisfies `pred`, within `timeout`.
async fn next_matching(
    ws: &mut Socket,
    timeout: Duration,
    pred: impl Fn(&Value) -> bool,
) -> Option<Value> {
    let deadline = Instant::now() + timeout;
    while let Ok(Some(Ok(msg))) = tokio::time::timeout_at(deadline.into(), ws.next()).await {
        if let Message::Text(t) = msg {
            let v: Value = serde_json::from_str(t.as_str()).expect("the server sends JSON");
            if pred(&v) {
                return Some(v);
            }
        }
    }
    None
}

#[tokio::test(flavor = "multi_thread")]
async fn a_missing_or_wrong_token_is_401() {
    let sim = SimProcess::start_with_ui(&["--chair", "ui1"]);
    for url in [sim.ws_url("wrong"), sim.ws_url("").replace("?token=", "")] {
        let err = connect_async(url).await.expect_err("refused");
        assert!(err.to_string().contains("401"), "{err}");
    }
    let page = sim.urls["caregiver"].replace(&sim.token("caregiver"), &sim.token("rider"));
    let status = reqwest_status(&page).await;
    assert_eq!(
        status, 401,
        "a rider's token does not open the caregiver page"
    );
}

/// The HTTP status of a GET, by hand (no HTTP client dependency for one request).
async fn reqwest_status(url: &str) -> u16 {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let rest = url.trim_start_matches("http://");
    let (host, path) = rest.split_once('/').unwrap_or((rest, ""));
    let mut stream = tokio::net::TcpStream::connect(host).await.expect("connect");
    let request = format!("GET /{path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n");
    stream.write_all(request.as_bytes()).await.expect("write");
    let mut head = vec![0u8; 64];
    let n = stream.read(&mut head).await.expect("read");
    let text = String::from_utf8_lossy(&head[..n]);
    text.split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0)
}

#[tokio::test(flavor = "multi_thread")]
async fn a_caregiver_may_stop_but_not_drive_and_bad_frames_keep_the_socket_open() {
    let sim = SimProcess::start_with_ui(&["--chair", "ui2"]);
    let mut care = open(&sim, "caregiver").await;
    let hello = next_matching(&mut care, Duration::from_secs(5), |v| v["type"] == "hello")
        .await
        .expect("hello");
    assert_eq!(hello["role"], "caregiver");

    let drive = json!({"type": "cmd", "chair": "ui2", "topic": "cmd/joy", "payload": {"forward": 1, "turn": 0}});
    care.send(Message::Text(drive.to_string().into()))
        .await
        .unwrap();
    let refused = next_matching(&mut care, Duration::from_secs(3), |v| v["type"] == "error")
        .await
        .expect("an error frame");
    assert_eq!(refused["code"], 403);

    for bad in [
        "not json",
        r#"{"type": "dance"}"#,
        r#"{"type": "cmd", "chair": "ui2", "topic": "cmd/estop", "payload": {"engaged": "yes"}}"#,
    ] {
        care.send(Message::Text(bad.into())).await.unwrap();
        let err = next_matching(&mut care, Duration::from_secs(3), |v| v["type"] == "error")
            .await
            .expect("an error frame");
        assert_eq!(err["code"], 400, "{bad}: {err}");
    }
    // Still open, and the e-stop goes through.
    let stop =
        json!({"type": "cmd", "chair": "ui2", "topic": "cmd/estop", "payload": {"engaged": true}});
    care.send(Message::Text(stop.to_string().into()))
        .await
        .unwrap();
    let status = next_matching(&mut care, Duration::from_secs(5), |v| {
        v["type"] == "sample" && v["topic"] == "state/status" && v["payload"]["estop"] == true
    })
    .await;
    assert!(status.is_some(), "the robot engaged the e-stop");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_rider_drives_and_a_slow_client_does_not_delay_a_fast_one() {
    let sim = SimProcess::start_with_ui(&["--chair", "ui3"]);
    // A client that never reads: its socket fills up with clouds and maps.
    let _stalled = open(&sim, "viewer").await;
    let mut rider = open(&sim, "rider").await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    let drive = json!({"type": "cmd", "chair": "ui3", "topic": "cmd/joy", "payload": {"forward": 0.5, "turn": 0}});
    let started = Instant::now();
    let mut odometry = 0;
    let mut moving = false;
    while started.elapsed() < Duration::from_secs(3) {
        rider
            .send(Message::Text(drive.to_string().into()))
            .await
            .unwrap();
        if let Some(v) = next_matching(&mut rider, Duration::from_millis(200), |v| {
            v["topic"] == "state/odom"
        })
        .await
        {
            odometry += 1;
            moving |= v["payload"]["twist"]["v"].as_f64().unwrap_or(0.0) > 0.1;
        }
    }
    assert!(
        odometry >= 10,
        "the rider kept getting odometry: {odometry} samples"
    );
    assert!(moving, "and the joystick drove the chair");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_riders_preferences_reach_the_robot_and_replan_the_goal() {
    let sim = SimProcess::start_with_ui(&["--chair", "ui4"]);
    let mut rider = open(&sim, "rider").await;
    let cmd = |topic: &str, payload: Value| {
        Message::Text(
            json!({"type": "cmd", "chair": "ui4", "topic": topic, "payload": payload})
                .to_string()
                .into(),
        )
    };
    rider
        .send(cmd("cmd/goal", json!({"destination": "end"})))
        .await
        .unwrap();
    let first = next_matching(&mut rider, Duration::from_secs(5), |v| {
        v["topic"] == "plan/global"
    })
    .await
    .expect("a plan for the goal");
    rider
        .send(cmd("cmd/preferences", json!({"wall_distance_m": 0.5})))
        .await
        .unwrap();
    let again = next_matching(&mut rider, Duration::from_secs(5), |v| {
        v["type"] == "error"
            || (v["topic"] == "plan/global" && v["payload"]["stamp"] != first["payload"]["stamp"])
    })
    .await
    .expect("an answer to the preferences");
    assert_eq!(again["topic"], "plan/global", "not refused: {again}");
}

#[tokio::test(flavor = "multi_thread")]
async fn the_estop_engages_after_a_burst_of_joystick_frames_on_the_same_socket() {
    let sim = SimProcess::start_with_ui(&["--chair", "ui5"]);
    let mut rider = open(&sim, "rider").await;
    let joy = json!({"type": "cmd", "chair": "ui5", "topic": "cmd/joy", "payload": {"forward": 0.3, "turn": 0}});
    for _ in 0..200 {
        rider
            .send(Message::Text(joy.to_string().into()))
            .await
            .unwrap();
    }
    let stop =
        json!({"type": "cmd", "chair": "ui5", "topic": "cmd/estop", "payload": {"engaged": true}});
    rider
        .send(Message::Text(stop.to_string().into()))
        .await
        .unwrap();
    let engaged = next_matching(&mut rider, Duration::from_secs(5), |v| {
        v["topic"] == "state/status" && v["payload"]["estop"] == true
    })
    .await;
    assert!(engaged.is_some(), "the e-stop was not rate-limited away");
}
