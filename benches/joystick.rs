//! From the rider's stick to the wheels: a WebSocket frame to the drive command on the
//! motor board's wire, end to end on loopback, through the chair's own process.
//!
//! `conav robot --ui` runs on a motor board that this process plays (`tests/support/board.rs`:
//! a pseudo-terminal speaking rosserial; no LiDAR, IMU, camera or map, so manual driving).
//! A rider's WebSocket streams the stick at 20 Hz, as the rider's page does, turning one
//! way; once the board hears a steady command, the stick is turned the other way at a
//! pseudo-random moment of the cycle, and the time from that frame to the first command on
//! the wire that answers it (the socket, the web bridge, Zenoh, the node's stages from the
//! stick's owner to the guard, the serial port) is one sample. Prints median, p99 and the
//! worst of `FLIPS` (target: p99 ≤ 10 ms). `CONAV_BIN` runs another build of `conav` (an
//! earlier one, to compare).

#[path = "../tests/support/board.rs"]
mod board;

use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::connect_async_with_config;

use board::{turning, BoardChair};

const FLIPS: usize = 200;
/// The stick's turn, each way: a small one, so that the rate limit lets the command settle
/// within a few cycles.
const TURN: f64 = 0.3;

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted
        .get(((sorted.len().max(1) - 1) as f64 * q).round() as usize)
        .copied()
        .unwrap_or(f64::NAN)
}

#[tokio::main(flavor = "multi_thread")]
async fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let bin = std::env::var_os("CONAV_BIN")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| env!("CARGO_BIN_EXE_conav").into());
    let mut chair = BoardChair::start(&bin, 50.0)?;
    // Browsers disable Nagle's algorithm on their sockets; so does this client.
    let (socket, _) = connect_async_with_config(chair.rider_ws.as_str(), None, true).await?;
    let (mut send, mut frames) = socket.split();
    // The frames the chair sends the page are read and dropped.
    tokio::spawn(async move { while let Some(Ok(_)) = frames.next().await {} });

    let mut turn = TURN;
    let mut samples = Vec::with_capacity(FLIPS);
    let mut unanswered = 0;
    // A pseudo-random phase against the cycle for each flip (xorshift; reproducible).
    let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut phase = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        Duration::from_micros(seed % 20_000)
    };
    let mut last_steady = Instant::now();
    while samples.len() + unanswered < FLIPS {
        if last_steady.elapsed() > Duration::from_secs(20) {
            return Err("no steady drive command on the board's wire for 20 s".into());
        }
        // Stream the stick until the board hears a steady command that turns its way.
        send.send(turning(turn)).await?;
        tokio::time::sleep(Duration::from_millis(50)).await;
        chair.drain();
        let Some(steady) = chair
            .steady()
            .filter(|w| *w != 0.0 && w.signum() == turn.signum())
        else {
            continue;
        };
        last_steady = Instant::now();
        tokio::time::sleep(phase()).await;
        chair.drain();
        let from = chair.heard.len();
        turn = -turn;
        let sent = Instant::now();
        send.send(turning(turn)).await?;
        let answer = loop {
            tokio::time::sleep(Duration::from_millis(1)).await;
            chair.drain();
            // A turn rate that moved from the steady one toward the new turn.
            if let Some(at) = chair.first(from, sent, |w| (w - steady) * turn.signum() > 0.0) {
                break Some(at);
            }
            if sent.elapsed() > Duration::from_millis(500) {
                break None;
            }
        };
        match answer {
            Some(at) => samples.push(at.duration_since(sent).as_secs_f64() * 1e3),
            None => unanswered += 1,
        }
    }
    samples.sort_by(f64::total_cmp);
    let over = samples.iter().filter(|&&ms| ms > 10.0).count();
    println!(
        "socket -> drive command on the wire ({}): {} of {FLIPS} answered, median {:.2} ms, \
         p99 {:.2} ms, worst {:.2} ms, {over} over 10 ms",
        bin.display(),
        samples.len(),
        percentile(&samples, 0.5),
        percentile(&samples, 0.99),
        samples.last().copied().unwrap_or(f64::NAN),
    );
    Ok(())
}
