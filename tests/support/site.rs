//! A site on loopback, as processes: the router with the repository's configuration
//! (deploy/router.json5: TLS, passwords, the access list), with test certificates from
//! scripts/make-certificates.sh, and clients that join it as a given user.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

pub const BIN: &str = env!("CARGO_BIN_EXE_conav");

/// The users of the test site and their passwords.
pub const USERS: [(&str, &str); 4] = [
    ("robot-chair1", "robot-secret-1"),
    ("robot-chair2", "robot-secret-2"),
    ("bridge", "bridge-secret"),
    ("viewer", "viewer-secret"),
];

pub fn password(user: &str) -> &'static str {
    USERS
        .iter()
        .find(|(u, _)| *u == user)
        .map(|(_, p)| *p)
        .expect("a site user")
}

/// A child killed when the test ends, however it ends.
pub struct Killed(pub Child);

impl Killed {
    /// Sends a signal (`-INT`, `-KILL`, …) by the `kill` command.
    pub fn signal(&self, name: &str) {
        let ok = Command::new("kill")
            .args([name, &self.0.id().to_string()])
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "kill {name}");
    }
}

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A private folder with the users' dictionary and the site's certificates.
pub struct Site {
    pub dir: PathBuf,
}

/// A running router: the process, its TLS endpoint, and its log once it has ended.
pub struct Router {
    pub process: Killed,
    pub endpoint: String,
    log: Option<std::thread::JoinHandle<String>>,
}

impl Router {
    /// Stops it (SIGKILL) and returns everything it logged.
    pub fn kill(mut self) -> String {
        let _ = self.process.0.kill();
        let _ = self.process.0.wait();
        self.log
            .take()
            .map(|h| h.join().unwrap_or_default())
            .unwrap_or_default()
    }
}

impl Site {
    pub fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("conav-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let users: String = USERS.iter().map(|(u, p)| format!("{u}:{p}\n")).collect();
        std::fs::write(dir.join("users.txt"), users).unwrap();
        for (user, password) in USERS {
            std::fs::write(
                dir.join(format!("{user}.password")),
                format!("{password}\n"),
            )
            .unwrap();
        }
        make_certificates(&dir);
        Self { dir }
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// The router on `listen` (e.g. `tls/127.0.0.1:0`), its access refusals logged.
    pub fn router(&self, listen: &str) -> Router {
        self.router_logging(
            listen,
            "error,zenoh::net::routing::interceptor::access_control=trace",
        )
    }

    /// The router on `listen`, logging at `rust_log`.
    pub fn router_logging(&self, listen: &str, rust_log: &str) -> Router {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
        let tls = |key: &str, file: &str| {
            format!(
                "transport/link/tls/{key}:{:?}",
                self.path(file).display().to_string()
            )
        };
        let mut cmd = Command::new(BIN);
        cmd.args(["router", "--zenoh-config"])
            .arg(repo.join("deploy/router.json5"))
            .args(["--listen", listen, "--users"])
            .arg(self.path("users.txt"))
            .args(["--cfg", &tls("listen_certificate", "router.pem")])
            .args(["--cfg", &tls("listen_private_key", "router-key.pem")])
            .env("RUST_LOG", rust_log);
        let (mut process, line) = spawn_reading_first_line(cmd, Stdio::piped());
        let endpoint = line
            .split_whitespace()
            .find(|w| w.starts_with("tls/"))
            .unwrap_or_else(|| panic!("no TLS endpoint in {line:?}"))
            .to_owned();
        let stderr = process.0.stderr.take().unwrap();
        let log = std::thread::spawn(move || {
            let mut text = String::new();
            let _ = BufReader::new(stderr).read_to_string(&mut text);
            text
        });
        Router {
            process,
            endpoint,
            log: Some(log),
        }
    }

    /// A client's configuration: the router at `endpoint`, verified against `ca`.
    pub fn client_config_with_ca(&self, endpoint: &str, ca: &Path, name: &str) -> PathBuf {
        let path = self.path(name);
        std::fs::write(
            &path,
            format!(
                "{{ mode: \"client\", connect: {{ endpoints: [\"{endpoint}\"] }},\n  \
                 transport: {{ link: {{ tls: {{ root_ca_certificate: {:?} }} }} }} }}",
                ca.display().to_string()
            ),
        )
        .unwrap();
        path
    }

    /// A client's configuration for this site's router.
    pub fn client_config(&self, endpoint: &str) -> PathBuf {
        self.client_config_with_ca(endpoint, &self.path("ca.pem"), "client.json5")
    }
}

impl Drop for Site {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Test certificates in `dir`, by the repository's script.
pub fn make_certificates(dir: &Path) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/make-certificates.sh");
    let out = Command::new("bash")
        .arg(script)
        .arg(dir)
        .output()
        .expect("bash runs");
    assert!(
        out.status.success(),
        "scripts/make-certificates.sh (needs openssl): {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `conav` with `user`'s credentials in its environment (never on its command line).
pub fn as_user(user: &str, args: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.args(args)
        .env("CONAV_ZENOH_USER", user)
        .env("CONAV_ZENOH_PASSWORD", password(user))
        .env("RUST_LOG", "error");
    if let Ok(cache) = std::env::var("CONAV_CACHE_DIR") {
        c.env("CONAV_CACHE_DIR", cache);
    }
    c
}

/// A Zenoh session of this test as `user`, with the client configuration at `config`.
pub async fn session_as(user: &str, config: &Path) -> zenoh::Session {
    let mut conf = zenoh::Config::from_file(config).expect("the client configuration");
    conf.insert_json5("transport/auth/usrpwd/user", &format!("{user:?}"))
        .unwrap();
    conf.insert_json5(
        "transport/auth/usrpwd/password",
        &format!("{:?}", password(user)),
    )
    .unwrap();
    zenoh::open(conf)
        .await
        .unwrap_or_else(|e| panic!("a session as {user}: {e}"))
}

/// Starts a process and reads its first stdout line, which names where it listens.
pub fn spawn_reading_first_line(cmd: Command, stderr: Stdio) -> (Killed, String) {
    let (child, mut lines) = spawn_reading_lines(cmd, stderr, 1);
    (child, lines.remove(0))
}

/// Starts a process and reads its first `n` stdout lines; the rest is drained.
pub fn spawn_reading_lines(mut cmd: Command, stderr: Stdio, n: usize) -> (Killed, Vec<String>) {
    let mut child = cmd.stdout(Stdio::piped()).stderr(stderr).spawn().unwrap();
    let mut reader = BufReader::new(child.stdout.take().unwrap());
    let mut lines = Vec::new();
    for _ in 0..n {
        let mut line = String::new();
        reader.read_line(&mut line).unwrap();
        lines.push(line);
    }
    // Keep draining stdout so the child never blocks on a full pipe.
    std::thread::spawn(move || {
        let _ = std::io::copy(&mut reader, &mut std::io::sink());
    });
    (Killed(child), lines)
}
