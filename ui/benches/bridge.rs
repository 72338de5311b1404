//! The bridge under load: 50 WebSocket clients while odometry streams at 50 Hz.
//!
//! A robot-side Zenoh peer publishes `state/odom` at 50 Hz for 10 s, each message stamped
//! with the time it was sent; 50 viewers measure sample-to-socket latency. Then a rider
//! sends 200 joystick messages one at a time and a Zenoh subscriber times each from socket
//! to `cmd/joy`. Prints p50 and p99 of both (targets: p99 ≤ 20 ms and ≤ 5 ms).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use conav_bus::{open_session, SessionOptions};
use conav_protocol::{encode, JsonMessage, Odometry, Pose2, Twist2};
use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::connect_async_with_config;
use tokio_tungstenite::tungstenite::Message;

const CLIENTS: usize = 50;
const SECONDS: u64 = 10;

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(((v.len().max(1) - 1) as f64 * q).round() as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

#[tokio::main(flavor = "multi_thread")]
async fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let robot = open_session(&SessionOptions {
        mode: "peer",
        listen: vec!["tcp/127.0.0.1:0".into()],
        connect: vec![],
        scout: false,
        ..SessionOptions::default()
    })
    .await?;
    let locator = robot
        .info()
        .locators()
        .await
        .first()
        .map(ToString::to_string)
        .ok_or("no locator")?;
    let bridge = open_session(&SessionOptions {
        mode: "peer",
        listen: vec![],
        connect: vec![locator],
        scout: false,
        ..SessionOptions::default()
    })
    .await?;
    let tokens = conav_ui::Tokens::generate()?;
    // The bench's 50 viewers are more than a server admits by default (32): it measures the
    // bridge under that load, not the limit.
    let defaults = conav_ui::Limits::default();
    let mut sockets_per_role = defaults.sockets_per_role;
    sockets_per_role[2] = sockets_per_role[2].max(CLIENTS);
    let limits = conav_ui::Limits {
        sockets_per_role,
        max_connections: defaults.max_connections.max(2 * CLIENTS),
        ..defaults
    };
    let ui = conav_ui::start_with(bridge, "127.0.0.1:0".parse()?, tokens.clone(), limits).await?;
    let epoch = Instant::now();

    let latencies = Arc::new(Mutex::new(Vec::new()));
    let mut clients = Vec::new();
    for _ in 0..CLIENTS {
        let (ws, _) = connect_async_with_config(
            format!("ws://{}/ws?token={}", ui.addr, tokens.viewer),
            None,
            true,
        )
        .await?;
        let sink = latencies.clone();
        clients.push(tokio::spawn(async move {
            let (_, mut rx) = ws.split();
            while let Some(Ok(msg)) = rx.next().await {
                let Message::Text(t) = msg else { continue };
                let Ok(v) = serde_json::from_str::<serde_json::Value>(t.as_str()) else {
                    continue;
                };
                if v["topic"] == "state/odom" {
                    if let Some(sent) = v["payload"]["stamp"].as_f64() {
                        let ms = (epoch.elapsed().as_secs_f64() - sent) * 1e3;
                        if let Ok(mut l) = sink.lock() {
                            l.push(ms);
                        }
                    }
                }
            }
        }));
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let publisher = robot
        .declare_publisher("conav/bench/state/odom")
        .encoding(Odometry::encoding())
        .await?;
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    for _ in 0..(50 * SECONDS) {
        tick.tick().await;
        let odom = Odometry {
            stamp: epoch.elapsed().as_secs_f64(),
            frame: "odom".into(),
            child_frame: "base_link".into(),
            pose: Pose2::default(),
            twist: Twist2::default(),
        };
        publisher.put(encode(&odom)).await?;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut odom_ms = latencies.lock().map(|l| l.clone()).unwrap_or_default();
    for c in &clients {
        c.abort();
    }
    let received = odom_ms.len();
    let (p50, p99) = (
        percentile(&mut odom_ms, 0.5),
        percentile(&mut odom_ms, 0.99),
    );
    println!("zenoh -> socket, {CLIENTS} clients, odom at 50 Hz for {SECONDS} s: {received} frames, p50 {p50:.2} ms, p99 {p99:.2} ms");

    // Joystick: socket -> cmd/joy on Zenoh, one message at a time.
    let (tx, mut arrivals) = tokio::sync::mpsc::unbounded_channel();
    let _sub = robot
        .declare_subscriber("conav/bench/cmd/joy")
        .callback(move |_| {
            let _ = tx.send(Instant::now());
        })
        .await?;
    // Browsers disable Nagle's algorithm on their sockets; so does this client.
    let (mut rider, _) = connect_async_with_config(
        format!("ws://{}/ws?token={}", ui.addr, tokens.rider),
        None,
        true,
    )
    .await?;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let joy = serde_json::json!({"type": "cmd", "chair": "bench", "topic": "cmd/joy", "payload": {"forward": 0.2, "turn": 0.0}}).to_string();
    let mut joy_ms = Vec::new();
    for _ in 0..200 {
        let sent = Instant::now();
        rider.send(Message::Text(joy.clone().into())).await?;
        if let Ok(Some(at)) = tokio::time::timeout(Duration::from_secs(1), arrivals.recv()).await {
            joy_ms.push(at.duration_since(sent).as_secs_f64() * 1e3);
        }
        // Stay under the per-client rate limit, and let the reader drain frames.
        tokio::time::sleep(Duration::from_millis(25)).await;
        while let Ok(Some(_)) = tokio::time::timeout(Duration::from_millis(1), rider.next()).await {
        }
    }
    let n = joy_ms.len();
    let slow = joy_ms.iter().filter(|&&ms| ms > 5.0).count();
    let (p50, p95, p99) = (
        percentile(&mut joy_ms, 0.5),
        percentile(&mut joy_ms, 0.95),
        percentile(&mut joy_ms, 0.99),
    );
    println!("socket -> cmd/joy: {n} of 200 arrived, p50 {p50:.2} ms, p95 {p95:.2} ms, p99 {p99:.2} ms, {slow} over 5 ms");
    ui.abort();
    Ok(())
}
