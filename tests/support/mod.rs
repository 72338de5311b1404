//! Shared by the end-to-end tests: the `conav sim` process on a free loopback port, and a
//! Zenoh client that collects decoded samples.

#![allow(dead_code)]

pub mod board;
pub mod site;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use conav_bus::{open_session, SessionOptions};
use conav_protocol::{decode, JsonMessage};

/// The lines `child` prints on its stdout, as they come (a thread reads them).
pub fn stdout_lines(child: &mut Child) -> std::sync::mpsc::Receiver<String> {
    let stdout = child.stdout.take().expect("the child's stdout is piped");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// A running `conav sim`, killed when dropped.
pub struct SimProcess {
    child: Child,
    pub endpoint: String,
    /// The web UI's URLs by role, when it was started with one.
    pub urls: std::collections::HashMap<String, String>,
}

impl SimProcess {
    /// Starts `conav sim --listen tcp/127.0.0.1:0 --headless <extra>` and reads the
    /// endpoint it reports.
    pub fn start(extra: &[&str]) -> Self {
        let mut args = vec!["--headless"];
        args.extend_from_slice(extra);
        Self::spawn(&args, false)
    }

    /// Starts it with the web UI on a free loopback port and reads the URLs it prints.
    pub fn start_with_ui(extra: &[&str]) -> Self {
        let mut args = vec!["--http", "127.0.0.1:0"];
        args.extend_from_slice(extra);
        Self::spawn(&args, true)
    }

    fn spawn(extra: &[&str], ui: bool) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_conav"))
            .args(["sim", "--listen", "tcp/127.0.0.1:0"])
            .args(extra)
            // Only errors reach the test's output; warnings and progress are expected here.
            .env("RUST_LOG", "error")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("conav sim starts");
        let stdout = child.stdout.take().expect("stdout");
        let mut reader = BufReader::new(stdout);
        let mut line = String::new();
        reader.read_line(&mut line).expect("first line");
        let endpoint = line
            .split_whitespace()
            .find(|w| w.starts_with("tcp/"))
            .unwrap_or_else(|| panic!("no endpoint in {line:?}"))
            .to_owned();
        let mut urls = std::collections::HashMap::new();
        while ui && urls.is_empty() {
            line.clear();
            if reader.read_line(&mut line).unwrap_or(0) == 0 {
                panic!("conav sim printed no UI URLs");
            }
            urls = ui_urls(&line).unwrap_or_default();
        }
        Self {
            child,
            endpoint,
            urls,
        }
    }

    /// The WebSocket URL with `token`.
    pub fn ws_url(&self, token: &str) -> String {
        let page = self.urls.get("rider").expect("started with the UI");
        let host = page
            .trim_start_matches("http://")
            .split('/')
            .next()
            .unwrap_or_default();
        format!("ws://{host}/ws?token={token}")
    }

    /// A role's token.
    pub fn token(&self, role: &str) -> String {
        self.urls[role]
            .rsplit("token=")
            .next()
            .unwrap_or_default()
            .to_owned()
    }
}

impl Drop for SimProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The web UI's URLs by role, from the line `conav ui: URLs in FILE …` that a process whose
/// stdout is not a terminal prints (the file, owner-only, holds `conav ui: ROLE URL` lines);
/// `None` for any other line.
pub fn ui_urls(line: &str) -> Option<std::collections::HashMap<String, String>> {
    let path = line
        .strip_prefix("conav ui: URLs in ")?
        .split_whitespace()
        .next()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(path).ok()?.permissions().mode() & 0o777;
        assert_eq!(mode, 0o600, "{path} is for its owner only");
    }
    let text = std::fs::read_to_string(path).ok()?;
    let urls: std::collections::HashMap<String, String> = text
        .lines()
        .filter_map(
            |l| match l.split_whitespace().collect::<Vec<_>>().as_slice() {
                ["conav", "ui:", role, url] => Some(((*role).to_owned(), (*url).to_owned())),
                _ => None,
            },
        )
        .collect();
    assert_eq!(urls.len(), 3, "{path}: one URL per role: {text}");
    Some(urls)
}

/// A client session connected to `endpoint` only.
pub async fn connect(endpoint: &str) -> zenoh::Session {
    open_session(&SessionOptions {
        mode: "peer",
        listen: Vec::new(),
        connect: vec![endpoint.to_owned()],
        scout: false,
        ..SessionOptions::default()
    })
    .await
    .expect("client session")
}

/// Every sample of one key, decoded, with its arrival time.
pub struct Collector<M> {
    samples: Arc<Mutex<Vec<(Instant, M)>>>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl<M: JsonMessage + Clone + Send + 'static> Collector<M> {
    pub async fn subscribe(session: &zenoh::Session, key: &str) -> Self {
        let samples = Arc::new(Mutex::new(Vec::new()));
        let sink = samples.clone();
        let subscriber = session
            .declare_subscriber(key.to_owned())
            .callback(move |s| {
                let msg = decode::<M>(&s.payload().to_bytes())
                    .expect("the robot publishes valid messages");
                sink.lock().unwrap().push((Instant::now(), msg));
            })
            .await
            .expect("subscribe");
        Self {
            samples,
            _subscriber: subscriber,
        }
    }

    /// Waits until a sample that arrives from now on satisfies `pred`; returns its arrival.
    pub async fn wait_for(&self, timeout: Duration, pred: impl Fn(&M) -> bool) -> Option<Instant> {
        self.wait_since(self.count(), timeout, pred).await
    }

    /// Waits until any sample received so far or later satisfies `pred`.
    pub async fn wait_any(&self, timeout: Duration, pred: impl Fn(&M) -> bool) -> Option<Instant> {
        self.wait_since(0, timeout, pred).await
    }

    async fn wait_since(
        &self,
        from: usize,
        timeout: Duration,
        pred: impl Fn(&M) -> bool,
    ) -> Option<Instant> {
        let start = Instant::now();
        loop {
            {
                let samples = self.samples.lock().unwrap();
                if let Some((t, _)) = samples.iter().skip(from).find(|(_, m)| pred(m)) {
                    return Some(*t);
                }
            }
            if start.elapsed() > timeout {
                return None;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    pub fn latest(&self) -> Option<M> {
        self.samples.lock().unwrap().last().map(|(_, m)| m.clone())
    }

    pub fn count(&self) -> usize {
        self.samples.lock().unwrap().len()
    }

    pub fn all(&self) -> Vec<M> {
        self.samples
            .lock()
            .unwrap()
            .iter()
            .map(|(_, m)| m.clone())
            .collect()
    }
}
