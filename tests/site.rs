//! A site as on a rehab centre's network, all on loopback: the router (TLS, passwords, the
//! access list of deploy/router.json5), two simulated chairs, the UI bridge, a viewer's
//! `conav echo` and a stock Python client. Then the router dies while a chair drives in
//! shared mode: the chair stops on its own watchdogs, the UI shows the loss, and when the
//! router returns everything reconnects without a restart.

use crate::support;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use conav_protocol::{decode, Odometry};
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use support::site::{
    as_user, password, session_as, spawn_reading_first_line, spawn_reading_lines, Killed, Site,
};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{connect_async, MaybeTlsStream, WebSocketStream};

type Socket = WebSocketStream<MaybeTlsStream<tokio::net::TcpStream>>;

fn chair(id: &str, config: &str, extra: &[&str]) -> Killed {
    let mut args = vec!["sim", "--headless", "--chair", id, "--zenoh-config", config];
    args.extend_from_slice(extra);
    let (child, line) =
        spawn_reading_first_line(as_user(&format!("robot-{id}"), &args), Stdio::inherit());
    assert!(
        line.starts_with(&format!("conav sim: chair {id}")),
        "{line}"
    );
    child
}

/// The bridge (`conav ui`) as the `bridge` user; the rider's WebSocket URL.
fn bridge(config: &str) -> (Killed, String) {
    let (child, lines) = spawn_reading_lines(
        as_user(
            "bridge",
            &["ui", "--zenoh-config", config, "--http", "127.0.0.1:0"],
        ),
        Stdio::inherit(),
        1,
    );
    let urls = support::ui_urls(&lines[0]).unwrap_or_else(|| panic!("no UI URLs in {lines:?}"));
    let rider = urls["rider"].as_str();
    let host = rider
        .trim_start_matches("http://")
        .split('/')
        .next()
        .unwrap();
    let token = rider.rsplit("token=").next().unwrap();
    (child, format!("ws://{host}/ws?token={token}"))
}

/// The next text frame whose JSON satisfies `pred`, within `timeout`.
async fn next_matching(
    ws: &mut futures_util::stream::SplitStream<Socket>,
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

fn chairs_are(v: &Value, want: &[&str]) -> bool {
    v["type"] == "chairs"
        && v["chairs"].as_array().is_some_and(|list| {
            list.len() == want.len() && want.iter().all(|w| list.iter().any(|c| c == w))
        })
}

fn odom_speed(v: &Value, id: &str) -> Option<f64> {
    (v["type"] == "sample" && v["chair"] == id && v["topic"] == "state/odom")
        .then(|| v["payload"]["twist"]["v"].as_f64())
        .flatten()
}

fn cmd(id: &str, topic: &str, payload: Value) -> Message {
    Message::Text(
        json!({"type": "cmd", "chair": id, "topic": topic, "payload": payload})
            .to_string()
            .into(),
    )
}

/// The keys of every reply to a query, sorted.
async fn replied_keys(
    replies: zenoh::handlers::FifoChannelHandler<zenoh::query::Reply>,
) -> Vec<String> {
    let mut keys = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            keys.push(sample.key_expr().to_string());
        }
    }
    keys.sort();
    keys
}

/// Streams the rider's joystick at 20 Hz on the socket's sender until dropped.
fn stream_joystick(
    mut tx: futures_util::stream::SplitSink<Socket, Message>,
    id: &'static str,
    forward: f64,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        loop {
            let joy = cmd(id, "cmd/joy", json!({"forward": forward, "turn": 0.0}));
            if tx.send(joy).await.is_err() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
}

#[tokio::test(flavor = "multi_thread")]
async fn two_chairs_a_bridge_a_viewer_and_python_share_one_router() {
    let site = Site::new("site");
    let router = site.router("tls/127.0.0.1:0");
    let config = site.client_config(&router.endpoint);
    let config = config.to_str().unwrap();
    let _chair1 = chair("chair1", config, &[]);
    let _chair2 = chair("chair2", config, &[]);
    let (_bridge, ws_url) = bridge(config);

    // Both chairs are in the UI's list, and the rider drives chair2 through the bridge.
    let (ws, _) = connect_async(&ws_url).await.expect("websocket");
    let (tx, mut rx) = ws.split();
    let listed = next_matching(&mut rx, Duration::from_secs(20), |v| {
        chairs_are(v, &["chair1", "chair2"])
    })
    .await;
    assert!(listed.is_some(), "both chairs in the UI's chair list");
    let joystick = stream_joystick(tx, "chair2", 0.6);
    let moving = next_matching(&mut rx, Duration::from_secs(15), |v| {
        odom_speed(v, "chair2").is_some_and(|s| s > 0.2)
    })
    .await;
    joystick.abort();
    assert!(
        moving.is_some(),
        "the rider's joystick drove chair2 through the router"
    );
    let still = next_matching(&mut rx, Duration::from_secs(5), |v| {
        odom_speed(v, "chair1").is_some_and(|s| s.abs() > 0.05)
    })
    .await;
    assert!(
        still.is_none(),
        "chair1 moved with chair2's joystick: {still:?}"
    );

    // A viewer's `conav echo` on a wildcard sees both chairs.
    let out = as_user(
        "viewer",
        &[
            "echo",
            "conav/*/state/odom",
            "--zenoh-config",
            config,
            "--count",
            "200",
            "--duration",
            "15",
        ],
    )
    .output()
    .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    for id in ["chair1", "chair2"] {
        assert!(
            text.lines()
                .any(|l| l.contains(&format!("\"conav/{id}/state/odom\""))),
            "conav echo saw no odometry of {id}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }

    // The stock Python client, as a viewer, with TLS and the password from its environment.
    let python = std::env::var("CONAV_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = r#"
import json, os, sys, threading, zenoh
conf = zenoh.Config.from_json5(json.dumps({
    "mode": "client",
    "connect": {"endpoints": [sys.argv[1]]},
    "scouting": {"multicast": {"enabled": False}},
    "transport": {
        "link": {"tls": {"root_ca_certificate": sys.argv[2]}},
        "auth": {"usrpwd": {"user": "viewer", "password": os.environ["VIEWER_PASSWORD"]}},
    },
}))
seen, done = set(), threading.Event()
def on_sample(s):
    seen.add(str(s.key_expr).split("/")[1])
    if len(seen) == 2:
        done.set()
with zenoh.open(conf) as session:
    sub = session.declare_subscriber("conav/*/state/odom", on_sample)
    done.wait(15)
print(" ".join(sorted(seen)))
"#;
    let out = Command::new(&python)
        .args([
            "-c",
            script,
            &router.endpoint,
            site.path("ca.pem").to_str().unwrap(),
        ])
        .env("VIEWER_PASSWORD", password("viewer"))
        .output()
        .expect("python runs");
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        "chair1 chair2",
        "the Python client: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    // One chair's credentials cannot make another chair alive: robot-chair1's token on
    // chair3's key is refused at the router (and logged), while its own chair's is seen.
    let impostor = session_as("robot-chair1", Path::new(config)).await;
    let _token = impostor
        .liveliness()
        .declare_token("conav/chair3/alive")
        .await
        .expect("the declaration itself is local");
    let viewer = session_as("viewer", Path::new(config)).await;
    tokio::time::sleep(Duration::from_secs(1)).await;
    let alive = replied_keys(viewer.liveliness().get("conav/*/alive").await.unwrap()).await;
    assert_eq!(
        alive,
        ["conav/chair1/alive", "conav/chair2/alive"],
        "only the chairs themselves are alive (what the UI's chair list shows)"
    );

    // A caregiver's tool asks every chair for its map at once, and each answers for itself.
    // (Asked up to three times: once, in a loaded suite, one chair's reply did not come
    // within the query's time; a chair that never answers still fails.)
    let mut maps = Vec::new();
    for attempt in 1..=3 {
        let replies = viewer.get("conav/*/map/grid").await.unwrap();
        maps = replied_keys(replies).await;
        if maps.len() == 2 {
            break;
        }
        eprintln!("map query {attempt}: only {maps:?} answered");
    }
    assert_eq!(
        maps,
        ["conav/chair1/map/grid", "conav/chair2/map/grid"],
        "every chair's map, to one wildcard query"
    );
    let _ = impostor.close().await;
    let _ = viewer.close().await;

    let log = router.kill();
    assert!(
        log.lines().any(|l| l.contains("unauthorized")
            && l.to_lowercase().contains("liveliness")
            && l.contains("conav/chair3/alive")),
        "the router logs the refused token: {}",
        log.lines()
            .filter(|l| l.contains("unauthorized"))
            .take(5)
            .collect::<Vec<_>>()
            .join("\n")
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_lost_router_stops_the_chair_and_on_its_return_everything_reconnects() {
    let site = Site::new("loss");
    let router = site.router("tls/127.0.0.1:0");
    let endpoint = router.endpoint.clone();
    let config = site.client_config(&endpoint);
    let config = config.to_str().unwrap();
    // The chair keeps its own record of what it published, which the router's loss cannot
    // interrupt: the stop is measured on it, in simulated time.
    let record = site.path("chair1.mcap");
    let chair1 = chair("chair1", config, &["--record", record.to_str().unwrap()]);
    let (_bridge, ws_url) = bridge(config);
    let (ws, _) = connect_async(&ws_url).await.expect("websocket");
    let (mut tx, mut rx) = ws.split();
    assert!(
        next_matching(&mut rx, Duration::from_secs(20), |v| chairs_are(
            v,
            &["chair1"]
        ))
        .await
        .is_some(),
        "chair1 in the UI's list"
    );
    tx.send(cmd("chair1", "cmd/mode", json!({"mode": "shared"})))
        .await
        .unwrap();
    let joystick = stream_joystick(tx, "chair1", 0.5);
    let moving = next_matching(&mut rx, Duration::from_secs(15), |v| {
        odom_speed(v, "chair1").is_some_and(|s| s > 0.2)
    })
    .await;
    assert!(moving.is_some(), "the chair drives in shared mode");

    // The router dies; the rider keeps pushing the stick.
    let killed_at = conav_now_ns();
    let log = router.kill();
    let lost = next_matching(&mut rx, Duration::from_secs(15), |v| chairs_are(v, &[])).await;
    assert!(
        lost.is_some(),
        "the UI shows the chair gone: {}",
        log.lines().rev().take(5).collect::<Vec<_>>().join("\n")
    );
    tokio::time::sleep(Duration::from_secs(3)).await;

    // It returns on the same endpoint: the chair is listed again and drives again, with
    // neither the robot nor the bridge restarted.
    let returned = site.router(&endpoint);
    let back_at = Instant::now();
    let relisted = next_matching(&mut rx, Duration::from_secs(30), |v| {
        chairs_are(v, &["chair1"])
    })
    .await;
    assert!(
        relisted.is_some(),
        "the chair is listed again once the router is back"
    );
    let listed_s = back_at.elapsed().as_secs_f64();
    let moving = next_matching(&mut rx, Duration::from_secs(20), |v| {
        odom_speed(v, "chair1").is_some_and(|s| s > 0.2)
    })
    .await;
    assert!(
        moving.is_some(),
        "the rider drives again after the router's return"
    );
    let driving_s = back_at.elapsed().as_secs_f64();
    joystick.abort();

    // The chair's own record: from the router's loss to standing still, in simulated time.
    chair1.signal("-INT");
    let mut chair1 = chair1;
    let deadline = Instant::now() + Duration::from_secs(20);
    while chair1.0.try_wait().unwrap().is_none() {
        assert!(
            Instant::now() < deadline,
            "the chair did not stop on SIGINT"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let bytes = std::fs::read(&record).unwrap();
    let truth: Vec<(u64, Odometry)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter_map(Result::ok)
        .filter(|m| m.channel.topic == "conav/chair1/sim/truth")
        .filter_map(|m| decode::<Odometry>(&m.data).ok().map(|o| (m.log_time, o)))
        .collect();
    let at_loss = truth
        .iter()
        .rev()
        .find(|(t, _)| *t <= killed_at)
        .expect("truth before the loss");
    assert!(
        at_loss.1.twist.v > 0.1,
        "moving when the router died: {:?}",
        at_loss.1.twist
    );
    let stopped = truth
        .iter()
        .find(|(t, o)| *t > killed_at && o.twist.v.abs() < 0.01)
        .expect("the chair stopped after the router's loss");
    let stop_s = stopped.1.stamp - at_loss.1.stamp;
    eprintln!(
        "router lost at {:.2} m/s: chair stopped in {stop_s:.2} s simulated; after the router's \
         return listed again in {listed_s:.1} s, driving again in {driving_s:.1} s",
        at_loss.1.twist.v
    );
    assert!(
        stop_s < 2.0,
        "the chair took {stop_s:.2} s to stop after the router's loss"
    );
    drop(returned);
}

fn conav_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
