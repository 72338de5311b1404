//! The chair's own process (`conav robot --ui`) on a motor board that this process plays,
//! for the joystick's path from a rider's socket to the wheels: a pseudo-terminal speaking
//! rosserial as the real board does (the wheels' counts at 50 Hz, standing still; every
//! drive command it reads stamped as read). No LiDAR, IMU, camera or map: manual driving.
//! Shared by the end-to-end test and the bench (`benches/joystick.rs`), which includes it
//! by path.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use conav_drivers::rosserial::{BoardInput, BoardLink, BoardTopics, Count};
use serialport::SerialPort;
use tokio_tungstenite::tungstenite::Message;

/// The chair's process and the board it drives, killed and removed when dropped.
pub struct BoardChair {
    child: Child,
    dir: PathBuf,
    /// The chair's Zenoh endpoint.
    pub endpoint: String,
    /// The rider's WebSocket URL, with its token.
    pub rider_ws: String,
    rx: mpsc::Receiver<(Instant, f64)>,
    /// Every drive command's turn rate the board has read, with when, in order.
    pub heard: Vec<(Instant, f64)>,
}

impl Drop for BoardChair {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The board: drive commands in (their turn rate, stamped as read, onto `heard`), the
/// wheels' counts out at 50 Hz. Ends when nobody takes what it hears.
fn board(mut port: serialport::TTYPort, heard: mpsc::Sender<(Instant, f64)>) {
    let mut link = BoardLink::new(BoardTopics::default(), Count::I32);
    let mut buf = [0u8; 512];
    let mut out = Vec::new();
    let mut next_counts = Instant::now();
    loop {
        match port.read(&mut buf) {
            Ok(n) if n > 0 => {
                let at = Instant::now();
                for input in link.feed(&buf[..n], &mut out) {
                    if let BoardInput::Command(t) = input {
                        if heard.send((at, t.w)).is_err() {
                            return;
                        }
                    }
                }
            }
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            // Until the chair opens its end, the pseudo-terminal reads as an error.
            Err(_) => std::thread::sleep(Duration::from_millis(1)),
        }
        if Instant::now() >= next_counts {
            next_counts += Duration::from_millis(20);
            link.counts(0, 0, &mut out);
        }
        if !out.is_empty() {
            // Nobody listening yet is no error: a real board sends all the same.
            let _ = port.write_all(&out);
            out.clear();
        }
    }
}

impl BoardChair {
    /// Starts `bin robot --ui` on this board, its cycle at `rate_hz`, and waits for its
    /// endpoint and the rider's URL.
    pub fn start(bin: &Path, rate_hz: f64) -> Result<Self, String> {
        let dir = std::env::temp_dir().join(format!(
            "conav-board-chair-{}-{}",
            std::process::id(),
            rate_hz
        ));
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let (mut port, chair_end) = conav_drivers::serial::pty_pair()?;
        port.set_timeout(Duration::from_millis(1))
            .map_err(|e| format!("the board's pseudo-terminal: {e}"))?;
        let config = dir.join("chair.toml");
        let toml = format!(
            "[chair]\nid = \"bench\"\nrate_hz = {rate_hz:?}\n\n[lidar]\nsource = \"none\"\n\n\
             [imu]\nsource = \"none\"\n\n[board]\nsource = \"serial:{chair_end}@115200\"\n\n\
             [camera]\nsource = \"none\"\n\n[gamepad]\nenabled = false\n\n\
             [zenoh]\nlisten = [\"tcp/127.0.0.1:0\"]\nconnect = []\n"
        );
        std::fs::write(&config, toml).map_err(|e| format!("{}: {e}", config.display()))?;
        let urls = dir.join("urls");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || board(port, tx));
        let mut child = Command::new(bin)
            .args(["robot", "--ui", "--http", "127.0.0.1:0", "--check", "0.5"])
            .arg("--config")
            .arg(&config)
            .arg("--urls-file")
            .arg(&urls)
            .env("RUST_LOG", "error")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| format!("{}: {e}", bin.display()))?;
        let stdout = child.stdout.take().ok_or("no stdout")?;
        let (lines_tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if lines_tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut chair = Self {
            child,
            dir,
            endpoint: String::new(),
            rider_ws: String::new(),
            rx,
            heard: Vec::new(),
        };
        let started = Instant::now();
        while chair.endpoint.is_empty() || chair.rider_ws.is_empty() {
            if started.elapsed() > Duration::from_secs(30) {
                return Err(format!("{} gave no endpoint or URL in 30 s", bin.display()));
            }
            while let Ok(line) = lines.try_recv() {
                if let Some(at) = line.split_once("listening on ") {
                    let first = at.1.split_whitespace().next().unwrap_or_default();
                    chair.endpoint = first.to_owned();
                }
            }
            let text = std::fs::read_to_string(&urls).unwrap_or_default();
            let rider = text
                .split_whitespace()
                .find(|w| w.contains("/rider?token="));
            if let Some((addr, token)) =
                rider.and_then(|u| u.trim_start_matches("http://").split_once("/rider?token="))
            {
                chair.rider_ws = format!("ws://{addr}/ws?token={token}");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(chair)
    }

    /// Takes what the board has heard since.
    pub fn drain(&mut self) {
        self.heard.extend(self.rx.try_iter());
    }

    /// The turn rate of the last three commands heard, when they are the same and the last
    /// is recent.
    pub fn steady(&self) -> Option<f64> {
        let n = self.heard.len();
        let last = self.heard.get(n.checked_sub(3)?..)?;
        let w = last[2].1;
        (last.iter().all(|c| c.1 == w) && last[2].0.elapsed() < Duration::from_millis(100))
            .then_some(w)
    }

    /// When the board first heard, at or after `sent` (from `from` on), a command whose turn
    /// rate `answers`.
    pub fn first(
        &self,
        from: usize,
        sent: Instant,
        answers: impl Fn(f64) -> bool,
    ) -> Option<Instant> {
        self.heard
            .get(from..)?
            .iter()
            .find(|(at, w)| *at >= sent && answers(*w))
            .map(|c| c.0)
    }
}

/// The rider's joystick frame, turning by `turn`.
pub fn turning(turn: f64) -> Message {
    Message::Text(
        serde_json::json!({"type": "cmd", "chair": "bench", "topic": "cmd/joy",
            "payload": {"forward": 0.0, "turn": turn}})
        .to_string()
        .into(),
    )
}
