//! The subcommands, and the Zenoh options they share.

pub mod accuracy;
mod anywhere;
pub mod bag;
pub mod bag_map;
pub mod devices;
pub mod echo;
pub mod lidar;
pub mod map;
pub mod publish;
pub mod record;
pub mod replay;
pub mod robot;
pub mod router;
pub mod sim;
pub mod study;
pub mod ui;
pub mod world;

use std::time::Duration;

use anyhow::{bail, Result};
use conav_bus::SessionOptions;

/// The router or chair that `echo` and `pub` reach by default: what `conav sim` listens on.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";
/// Where the web UI listens by default.
pub const DEFAULT_HTTP: &str = "127.0.0.1:8080";

/// Where and how the web UI is served.
#[derive(clap::Args, Debug, Clone)]
pub struct HttpArgs {
    /// Where the web UI listens (loopback by default; see README to expose it with TLS).
    #[arg(long, default_value = DEFAULT_HTTP, value_name = "ADDR")]
    pub http: std::net::SocketAddr,
    /// Serve plain HTTP on an address other machines can reach (the tokens travel in the
    /// URL: only behind a TLS proxy, or inside a container published on loopback).
    #[arg(long)]
    pub insecure_public: bool,
    /// Another origin whose pages may open the socket, e.g. https://chair.example.org behind
    /// a proxy (repeatable).
    #[arg(long, value_name = "ORIGIN")]
    pub allow_origin: Vec<String>,
    /// Where the pages' URLs (each with its role's token) are written, owner-only, when
    /// stdout is not a terminal (a log, `docker logs`, a pipe). Default
    /// `$XDG_RUNTIME_DIR/conav-ui-<port>.urls`, or the temporary folder without one.
    #[arg(long, value_name = "FILE")]
    pub urls_file: Option<std::path::PathBuf>,
}

/// Starts the web UI on `session` with fresh tokens; refuses a reachable plain-HTTP address
/// unless told it is meant.
pub async fn start_ui(session: zenoh::Session, args: &HttpArgs) -> Result<conav_ui::UiServer> {
    let ip = args.http.ip();
    if !ip.is_loopback() {
        if !args.insecure_public {
            bail!(
                "--http {}: this serves plain HTTP beyond this machine, and the tokens travel in \
                 the URL; serve it on loopback behind a TLS proxy (README, \"The web UI\"), or \
                 pass --insecure-public if that is what you mean",
                args.http
            );
        }
        tracing::warn!(
            addr = %args.http,
            "the web UI serves plain HTTP on a reachable address: anyone who sees a URL holds its role"
        );
    }
    let tokens =
        conav_ui::Tokens::generate().map_err(|e| anyhow::anyhow!("cannot make UI tokens: {e}"))?;
    // A token in a request's URL (an HTTP crate's trace line) never reaches a log either.
    for role in conav_ui::Role::ALL {
        crate::log::hide(tokens.token(role));
    }
    let limits = conav_ui::Limits {
        origins: args.allow_origin.clone(),
        ..conav_ui::Limits::default()
    };
    Ok(conav_ui::start_with(session, args.http, tokens, limits).await?)
}

/// The ready-to-open URLs, one line per role, each with its role's token: on stdout when it
/// is a terminal; otherwise (a log file, `docker logs`, a pipe) into an owner-only file
/// whose path is printed instead, so that no token is left in a log.
pub fn print_urls(ui: &conav_ui::UiServer, args: &HttpArgs) -> Result<()> {
    use std::io::IsTerminal;
    let text: String = conav_ui::Role::ALL
        .iter()
        .map(|role| format!("conav ui: {:<9} {}\n", role.name(), ui.url(*role)))
        .collect();
    if std::io::stdout().is_terminal() {
        print!("{text}");
        return Ok(());
    }
    let path = match &args.urls_file {
        Some(p) => p.clone(),
        None => std::env::var_os("XDG_RUNTIME_DIR")
            .map(std::path::PathBuf::from)
            .filter(|d| d.is_dir())
            .unwrap_or_else(std::env::temp_dir)
            .join(format!("conav-ui-{}.urls", ui.addr.port())),
    };
    write_private(&path, &text)
        .map_err(|e| anyhow::anyhow!("--urls-file {}: cannot write it: {e}", path.display()))?;
    println!(
        "conav ui: URLs in {} (owner-only; they are printed here only on a terminal)",
        path.display()
    );
    Ok(())
}

/// Writes `text` to a new file at `path` that only its owner may read; whatever was there
/// (a file, a link planted in a shared folder) is replaced, never followed.
fn write_private(path: &std::path::Path, text: &str) -> std::io::Result<()> {
    use std::io::Write;
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e),
        _ => {}
    }
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    options.open(path)?.write_all(text.as_bytes())
}

/// The chair as a ROS 2 node (docs/ros2.md).
#[derive(clap::Args)]
pub struct Ros2Args {
    /// Also be a ROS 2 node on this domain (ROS_DOMAIN_ID, 0–232), as ROS 2's rmw_zenoh
    /// middleware sees one: the chair's state as ROS 2 topics (/odom, /tf, /map, /scan, …),
    /// RViz2's goal and pose estimate and /cmd_vel as commands. Off unless given.
    #[arg(long, value_name = "ID", value_parser = clap::value_parser!(u32).range(0..=232))]
    ros2_domain: Option<u32>,
    /// The ROS 2 namespace of the chair's topics, e.g. /chair1 where several chairs share
    /// a domain (none by default: /odom, /map, …).
    #[arg(long, value_name = "NS", default_value = "", requires = "ros2_domain")]
    ros2_namespace: String,
}

impl Ros2Args {
    pub fn domain(&self) -> Option<u32> {
        self.ros2_domain
    }

    pub fn namespace(&self) -> &str {
        &self.ros2_namespace
    }

    /// The node's options, when a domain was given.
    pub fn options(
        &self,
        limits: conav_robot::DriveLimits,
        clock: bool,
    ) -> Option<conav_bus::Ros2Options> {
        self.ros2_domain.map(|domain| conav_bus::Ros2Options {
            domain,
            namespace: self.ros2_namespace.clone(),
            node: "conav".into(),
            clock,
            limits,
        })
    }
}

/// The Zenoh flags every command that joins the network shares.
#[derive(clap::Args)]
pub struct ZenohArgs {
    /// Zenoh endpoint to connect to: a chair, a router or another peer (repeatable). The
    /// tools that only connect (echo, pub, record, ui) use tcp/127.0.0.1:7447 when neither
    /// this nor --zenoh-config says where.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Enable multicast scouting (off: only named endpoints are reached).
    #[arg(long)]
    scout: bool,
    /// A standard Zenoh JSON5 configuration file to start from (every Zenoh feature: a
    /// router's endpoints, TLS, …); the endpoints given as flags apply on top. Credentials
    /// come from CONAV_ZENOH_USER and CONAV_ZENOH_PASSWORD (or CONAV_ZENOH_PASSWORD_FILE),
    /// never from the command line.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<std::path::PathBuf>,
}

impl ZenohArgs {
    /// A peer's options, listening on `listen`: the side `default_side` names gets
    /// tcp/127.0.0.1:7447 when neither the flags nor a configuration file say where.
    fn options(&self, listen: &[String], default_side: Side) -> SessionOptions {
        let default = |given: &[String]| {
            if given.is_empty() && self.zenoh_config.is_none() {
                vec![DEFAULT_ENDPOINT.to_owned()]
            } else {
                given.to_vec()
            }
        };
        let (listen, connect) = match default_side {
            Side::Connect => (listen.to_vec(), default(&self.connect)),
            Side::Listen => (default(listen), self.connect.clone()),
        };
        SessionOptions {
            mode: "peer",
            listen,
            connect,
            scout: self.scout,
            config_file: self.zenoh_config.clone(),
        }
    }
}

/// Which endpoint list gets tcp/127.0.0.1:7447 when none is given.
#[derive(Clone, Copy)]
enum Side {
    Connect,
    Listen,
}

/// How a tool joins the Zenoh network: it connects (by default to tcp/127.0.0.1:7447, a
/// chair or router on this machine).
#[derive(clap::Args)]
pub struct ClientArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
}

pub fn client_options(args: &ClientArgs) -> SessionOptions {
    args.zenoh.options(&[], Side::Connect)
}

/// How a process that others reach (a simulated chair, a replay) joins the Zenoh network.
#[derive(clap::Args)]
pub struct PeerArgs {
    /// Zenoh endpoint to listen on (repeatable; tcp/127.0.0.1:0 picks a free port).
    /// Default tcp/127.0.0.1:7447, unless --zenoh-config says where.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

impl PeerArgs {
    pub fn options(&self) -> SessionOptions {
        self.zenoh.options(&self.listen, Side::Listen)
    }
}

/// Ctrl-C or SIGTERM (a container's stop).
pub async fn wait_for_shutdown() {
    #[cfg(unix)]
    {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(s) => s,
                Err(_) => return std::future::pending().await,
            };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// Parses a key expression given on the command line.
pub fn key_expr(text: &str) -> Result<zenoh::key_expr::KeyExpr<'static>> {
    zenoh::key_expr::KeyExpr::try_from(text.to_owned()).map_err(|e| {
        anyhow::anyhow!(
            "invalid key expression {text:?}: {}",
            conav_bus::zenoh_error(&e)
        )
    })
}

/// Parses a positive, finite number of seconds or hertz from the command line.
pub fn positive(what: &str, value: f64) -> Result<f64> {
    if !(value.is_finite() && value > 0.0) {
        bail!("{what} must be a positive number, got {value}");
    }
    Ok(value)
}

/// `--duration` as a deadline, if given.
pub fn deadline(duration_s: Option<f64>) -> Result<Option<tokio::time::Instant>> {
    duration_s
        .map(|d| {
            Ok(tokio::time::Instant::now() + Duration::from_secs_f64(positive("--duration", d)?))
        })
        .transpose()
}

/// `--goal DEST`: a run that drives to a destination on its own, for a figure or a script.
/// The mode and the goal are given once the run has settled (the gyro's bias is learnt at
/// rest); the run ends when the goal is reached or given up.
pub struct GoalRun {
    destination: String,
    settle_s: f64,
    start_s: Option<f64>,
    given_at: Option<f64>,
    /// How it ended (the event) and when (s on the run's clock).
    pub outcome: Option<(conav_protocol::Event, f64)>,
}

impl GoalRun {
    pub fn new(destination: &str) -> Self {
        Self {
            destination: destination.to_owned(),
            settle_s: 2.0,
            start_s: None,
            given_at: None,
            outcome: None,
        }
    }

    /// The commands to add to this cycle's.
    pub fn commands(&mut self, now: f64) -> Vec<conav_protocol::Command> {
        let start = *self.start_s.get_or_insert(now);
        if self.given_at.is_some() || now - start < self.settle_s {
            return Vec::new();
        }
        self.given_at = Some(now);
        vec![
            conav_protocol::Command::Mode(conav_protocol::Mode::Autonomous),
            conav_protocol::Command::Goal(conav_protocol::GoalCommand {
                pose: None,
                destination: Some(self.destination.clone()),
                cancel: false,
                resume: false,
            }),
        ]
    }

    /// Watches a cycle's events; true once the goal is reached or given up.
    pub fn done(&mut self, out: &conav_robot::Outputs, now: f64) -> bool {
        use conav_protocol::EventKind;
        if self.given_at.is_some() && self.outcome.is_none() {
            if let Some(e) = out
                .events
                .iter()
                .find(|e| matches!(e.kind, EventKind::GoalReached | EventKind::GoalFailed))
            {
                self.outcome = Some((e.clone(), now));
            }
        }
        self.outcome.is_some()
    }

    /// One line: the destination, the outcome and the time it took.
    pub fn report(&self, program: &str) -> String {
        match (&self.outcome, self.given_at) {
            (Some((e, at)), Some(given)) => format!(
                "{program}: goal {} {} after {:.2} s ({})",
                self.destination,
                if e.kind == conav_protocol::EventKind::GoalReached {
                    "reached"
                } else {
                    "given up"
                },
                at - given,
                e.message
            ),
            _ => format!("{program}: goal {} not reached", self.destination),
        }
    }
}

/// The riders' profiles `--riders` names (none: this process only).
pub fn riders(path: Option<&std::path::Path>) -> anyhow::Result<conav_bus::riders::Riders> {
    Ok(match path {
        Some(p) => conav_bus::riders::Riders::open(p).map_err(anyhow::Error::msg)?,
        None => conav_bus::riders::Riders::in_memory(),
    })
}
