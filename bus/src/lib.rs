//! conav-bus: the robot's Zenoh edge, commands in, state out, and the loop that ticks it.
//!
//! [`open_session`] opens a Zenoh session from CoNav's few options (used by the robot and
//! by the CLI's tools alike). [`Bus`] declares the chair's publishers and liveliness
//! token, decodes every `cmd/*` sample as it arrives (a bad one becomes a
//! `command_rejected` event naming the key and field, never a panic), and publishes the
//! node's outputs at their documented rates. [`runner::Runner`] is the real-time main loop:
//! it ticks any cycle (a real chair's `conav_robot::cycle`, or the simulator's harness) at
//! its period against the wall clock. The core it serves (`conav-robot`) has no I/O.

pub mod error;
mod flow;
pub mod riders;
pub mod ros2;
pub mod runner;

pub use error::{zenoh_error, BusError};
pub use ros2::Ros2Options;

use flow::{Inbound, Inlet, Pacer};

use std::sync::{mpsc, Arc, Mutex};

use conav_protocol::grid::GRID_ENCODING;
use conav_protocol::{
    bounded, cloud::CLOUD_ENCODING, decode_command, depth::DEPTH_ENCODING, encode, encode_cloud,
    encode_depth, encode_grid, key, keys, parse_key, ChairId, Command, Event, EventKind,
    GlobalPlan, JsonMessage, LocalPlan, Odometry, PoseEstimate, Scan, Status, Topic, Tracks,
    MAX_COMMAND_BYTES, MAX_ECHO_BYTES,
};
use tracing::warn;
use zenoh::bytes::Encoding;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::query::Queryable;
use zenoh::{Config, Session, Wait};

use conav_robot::Outputs;

/// `state/status` is published at this rate (Hz); odometry at every node cycle.
pub const STATUS_RATE_HZ: f64 = 5.0;
/// Depth images are published at most this often (Hz); the robot itself uses every frame.
pub const DEPTH_RATE_HZ: f64 = 5.0;

/// How a process joins the Zenoh network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionOptions {
    /// `peer`, `client` or `router`; with a config file that sets a mode, the file's
    /// (except for a router, which is always one).
    pub mode: &'static str,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Endpoints to connect to; when given, failing to reach them is an error.
    pub connect: Vec<String>,
    /// Multicast scouting (off by default: only what is named is reached).
    pub scout: bool,
    /// A standard Zenoh JSON5 configuration to start from (`--zenoh-config`): every
    /// Zenoh feature without a flag of ours. The options above apply on top where given.
    pub config_file: Option<std::path::PathBuf>,
}

impl Default for SessionOptions {
    fn default() -> Self {
        Self {
            mode: "peer",
            listen: Vec::new(),
            connect: Vec::new(),
            scout: false,
            config_file: None,
        }
    }
}

/// The user name Zenoh's user/password authentication presents, from the environment.
pub const USER_ENV: &str = "CONAV_ZENOH_USER";
/// Its password, from the environment …
pub const PASSWORD_ENV: &str = "CONAV_ZENOH_PASSWORD";
/// … or from the file this names (a secret mounted by the deployment).
pub const PASSWORD_FILE_ENV: &str = "CONAV_ZENOH_PASSWORD_FILE";

/// The user and password to authenticate with, from the environment (never from the
/// command line, where other users of the machine see it).
pub fn credentials() -> Result<Option<(String, String)>, BusError> {
    let Ok(user) = std::env::var(USER_ENV) else {
        return Ok(None);
    };
    let password = match (
        std::env::var(PASSWORD_ENV),
        std::env::var_os(PASSWORD_FILE_ENV),
    ) {
        (Ok(p), _) => p,
        (Err(_), Some(path)) => std::fs::read_to_string(&path)
            .map(|s| s.trim_end_matches(['\n', '\r']).to_owned())
            .map_err(|e| {
                BusError::Credentials(format!(
                    "cannot read {PASSWORD_FILE_ENV}={}: {e}",
                    std::path::Path::new(&path).display()
                ))
            })?,
        (Err(_), None) => {
            return Err(BusError::Credentials(format!(
                "{USER_ENV} is set but neither {PASSWORD_ENV} nor {PASSWORD_FILE_ENV}"
            )))
        }
    };
    Ok(Some((user, password)))
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".into())
}

/// The endpoints `session` listens on, as text (what `conav sim` and `conav router` print).
pub async fn locators(session: &Session) -> Vec<String> {
    session
        .info()
        .locators()
        .await
        .iter()
        .map(ToString::to_string)
        .collect()
}

/// Opens a Zenoh session with `opts`.
pub async fn open_session(opts: &SessionOptions) -> Result<Session, BusError> {
    let mut config = match &opts.config_file {
        Some(path) => Config::from_file(path).map_err(|e| BusError::ConfigFile {
            path: path.display().to_string(),
            detail: zenoh_error(&e),
        })?,
        None => Config::default(),
    };
    let from_file = opts.config_file.is_some();
    let file_mode = config
        .get_json("mode")
        .ok()
        .filter(|m| m != "null" && !m.is_empty());
    if let Some((user, password)) = credentials()? {
        // Inserted as JSON strings; an error names the key, never the password.
        let text = |s: &str| serde_json::to_string(s).unwrap_or_default();
        for (key, value, shown) in [
            ("transport/auth/usrpwd/user", text(&user), text(&user)),
            (
                "transport/auth/usrpwd/password",
                text(&password),
                "(hidden)".to_owned(),
            ),
        ] {
            config
                .insert_json5(key, &value)
                .map_err(|e| BusError::Config {
                    key,
                    value: shown,
                    detail: zenoh_error(&e),
                })?;
        }
    }
    let mut set = |key: &'static str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| BusError::Config {
                key,
                value: value.clone(),
                detail: zenoh_error(&e),
            })
    };
    if file_mode.is_none() || opts.mode == "router" {
        set("mode", format!("\"{}\"", opts.mode))?;
    }
    if !from_file || opts.scout {
        set("scouting/multicast/enabled", opts.scout.to_string())?;
    }
    // Stamp samples at the source, so `conav echo` and recorders see when they were made.
    set("timestamping/enabled", "true".into())?;
    if !from_file || !opts.listen.is_empty() {
        set("listen/endpoints", json_list(&opts.listen))?;
    }
    set("listen/exit_on_failure", "true".into())?;
    if !opts.connect.is_empty() {
        set("connect/endpoints", json_list(&opts.connect))?;
        set("connect/exit_on_failure", "true".into())?;
        set("connect/timeout_ms", "3000".into())?;
    }
    let endpoints: Vec<String> = config
        .get_json("connect/endpoints")
        .ok()
        .and_then(|e| serde_json::from_str(&e).ok())
        .unwrap_or_default();
    let root_ca: Option<String> = config
        .get_json("transport/link/tls/root_ca_certificate")
        .ok()
        .and_then(|c| serde_json::from_str(&c).ok());
    let authenticates = config
        .get_json("transport/auth/usrpwd/user")
        .is_ok_and(|u| u != "null");
    match zenoh::open(config).await {
        Ok(session) => Ok(session),
        Err(e) => {
            let why = tokio::task::spawn_blocking(move || {
                why_refused(&endpoints, root_ca.as_deref(), authenticates)
            })
            .await
            .ok()
            .flatten();
            Err(BusError::Open {
                what: describe(opts),
                detail: match why {
                    Some(why) => format!("{why} (zenoh: {})", zenoh_error(&e)),
                    None => zenoh_error(&e),
                },
            })
        }
    }
}

/// Why a session to the first reachable of `endpoints` failed, where this client can find
/// out by itself (zenoh says only that it could not connect, or "Timeout"): nothing answers
/// at the address; the router's TLS certificate is not one `root_ca` trusts; or the router
/// took the connection and the handshake, then refused the session, which leaves the user
/// and password (or their absence). `None` when the endpoints say nothing probeable.
fn why_refused(endpoints: &[String], root_ca: Option<&str>, authenticates: bool) -> Option<String> {
    use std::net::ToSocketAddrs;
    let (tls, address) = endpoints.iter().find_map(|e| {
        let (proto, rest) = e.split_once('/')?;
        let address = rest.split(['#', '?']).next()?;
        matches!(proto, "tcp" | "tls").then(|| (proto == "tls", address.to_owned()))
    })?;
    let addrs: Vec<std::net::SocketAddr> = match address.to_socket_addrs() {
        Ok(a) => a.collect(),
        Err(e) => {
            return Some(format!(
                "cannot resolve the router's address {address}: {e}"
            ))
        }
    };
    let timeout = std::time::Duration::from_secs(2);
    let Some(stream) = addrs
        .iter()
        .find_map(|a| std::net::TcpStream::connect_timeout(a, timeout).ok())
    else {
        return Some(format!(
            "nothing answers at {address}: is the router running there, and is this its address?"
        ));
    };
    if tls {
        if let Some(ca) = root_ca {
            let host = address
                .rsplit_once(':')
                .map_or(address.as_str(), |(h, _)| h)
                .trim_start_matches('[')
                .trim_end_matches(']');
            if let Some(why) = tls_refusal(stream, host, ca) {
                return Some(why);
            }
        }
    }
    Some(if authenticates {
        format!(
            "the router at {address} took the connection{} but refused the session: most likely \
             it did not accept this user and password ({USER_ENV}, {PASSWORD_ENV} or \
             {PASSWORD_FILE_ENV})",
            if tls { " and trusted TLS" } else { "" }
        )
    } else {
        format!(
            "the router at {address} took the connection but refused the session: no user and \
             password were given, and it asks for them ({USER_ENV} with {PASSWORD_ENV} or \
             {PASSWORD_FILE_ENV})"
        )
    })
}

/// Why a TLS handshake with `host` over `stream` fails against the authority in `ca_file`,
/// if it is the certificate; `None` when the handshake passes (or fails otherwise).
fn tls_refusal(mut stream: std::net::TcpStream, host: &str, ca_file: &str) -> Option<String> {
    let pem = match std::fs::read(ca_file) {
        Ok(p) => p,
        Err(e) => {
            return Some(format!(
                "cannot read transport/link/tls/root_ca_certificate {ca_file}: {e}"
            ))
        }
    };
    let mut roots = rustls::RootCertStore::empty();
    for cert in rustls_pemfile::certs(&mut pem.as_slice()) {
        let added = cert
            .map_err(|e| e.to_string())
            .and_then(|c| roots.add(c).map_err(|e| e.to_string()));
        if let Err(e) = added {
            return Some(format!(
                "root_ca_certificate {ca_file}: not a certificate: {e}"
            ));
        }
    }
    if roots.is_empty() {
        return Some(format!(
            "root_ca_certificate {ca_file}: no PEM certificate in it"
        ));
    }
    // The ring provider, which zenoh's own TLS link is built on (no post-quantum key
    // exchange there either; this handshake only checks the certificate).
    #[allow(deprecated)]
    let provider = std::sync::Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .ok()?
        .with_root_certificates(roots)
        .with_no_client_auth();
    let name = rustls::pki_types::ServerName::try_from(host.to_owned()).ok()?;
    let mut conn = rustls::ClientConnection::new(std::sync::Arc::new(config), name).ok()?;
    let _ = stream.set_read_timeout(Some(std::time::Duration::from_secs(3)));
    let _ = stream.set_write_timeout(Some(std::time::Duration::from_secs(3)));
    while conn.is_handshaking() {
        match conn.complete_io(&mut stream) {
            Ok((0, 0)) => return None,
            Ok(_) => {}
            Err(e) => {
                let cert = e
                    .get_ref()
                    .and_then(|inner| inner.downcast_ref::<rustls::Error>())
                    .is_some_and(|r| matches!(r, rustls::Error::InvalidCertificate(_)));
                return cert.then(|| {
                    format!(
                        "the router's TLS certificate is not trusted: {e} (is \
                         transport/link/tls/root_ca_certificate {ca_file} the authority that \
                         signed it, and {host} a name in it?)"
                    )
                });
            }
        }
    }
    None
}

fn describe(opts: &SessionOptions) -> String {
    let mut parts = Vec::new();
    if let Some(file) = &opts.config_file {
        parts.push(format!("as {}", file.display()));
    }
    if !opts.listen.is_empty() {
        parts.push(format!("listening on {}", opts.listen.join(", ")));
    }
    if !opts.connect.is_empty() {
        parts.push(format!("connecting to {}", opts.connect.join(", ")));
    }
    if parts.is_empty() {
        parts.push("no endpoints".into());
    }
    parts.join(", ")
}

/// What arrived since the last call of [`Bus::take_commands`].
#[derive(Debug, Default)]
pub struct Inbox {
    pub commands: Vec<Command>,
    /// `command_rejected` events, already published.
    pub rejected: Vec<Event>,
}

/// At most this many `command_rejected` events a second; the rest are counted and the
/// next event says how many (a flood of junk must not become a flood of events).
pub const REJECTION_EVENTS_PER_S: usize = 5;

/// Refusals: how many in all, and the events of the current second.
#[derive(Debug, Default)]
struct Refusals {
    total: u64,
    window_start_s: f64,
    in_window: usize,
    untold: u64,
}

/// The chair's presence on Zenoh.
pub struct Bus {
    chair: ChairId,
    session: Session,
    odom: Publisher<'static>,
    pose: Publisher<'static>,
    status: Publisher<'static>,
    scan: Publisher<'static>,
    tracks: Publisher<'static>,
    cloud: Publisher<'static>,
    depth: Publisher<'static>,
    grid: Publisher<'static>,
    plan_global: Publisher<'static>,
    plan_local: Publisher<'static>,
    inbound: mpsc::Receiver<Inbound>,
    /// Told when a command arrives, so that a main loop can answer it before the next cycle.
    arrived: Arc<tokio::sync::Notify>,
    /// For the ROS 2 node's subscriptions, which feed the same inbox.
    inlet: Inlet,
    ros2: Option<ros2::Ros2>,
    refusals: Mutex<Refusals>,
    status_pacer: Pacer,
    depth_pacer: Pacer,
    /// The latest map and global plan, for late joiners' queries.
    latest_map: Arc<Mutex<Option<Vec<u8>>>>,
    latest_plan: Arc<Mutex<Option<Vec<u8>>>>,
    _commands: Subscriber<()>,
    _map_queryable: Queryable<()>,
    _plan_queryable: Queryable<()>,
    _alive: LivelinessToken,
}

/// Answers `get` on `key` with the latest value held in `latest`.
async fn latest_value_queryable(
    session: &Session,
    key: String,
    encoding: String,
    latest: Arc<Mutex<Option<Vec<u8>>>>,
) -> Result<Queryable<()>, BusError> {
    let reply_key = key.clone();
    session
        .declare_queryable(key.clone())
        .callback(move |query| {
            let value = latest.lock().ok().and_then(|v| v.clone());
            if let Some(bytes) = value {
                let sent = query
                    .reply(reply_key.clone(), bytes)
                    .encoding(Encoding::from(encoding.clone()))
                    .wait();
                if let Err(e) = sent {
                    warn!(key = %reply_key, error = %zenoh_error(&e), "could not answer a query");
                }
            }
        })
        .await
        .map_err(|e| BusError::Declare {
            what: "a queryable",
            key,
            detail: zenoh_error(&e),
        })
}

impl Bus {
    /// Declares the chair's publishers, its command subscriber and its liveliness token;
    /// refuses when a chair of the same id is already alive on the network (two robots
    /// under one id would each obey the other's commands).
    pub async fn open(session: Session, chair: ChairId) -> Result<Self, BusError> {
        let alive_key = key(&chair, &Topic::Alive);
        if let Ok(replies) = session.liveliness().get(alive_key.clone()).await {
            if replies.recv_async().await.is_ok_and(|r| r.result().is_ok()) {
                return Err(BusError::DuplicateChair(chair.to_string()));
            }
        }
        let publisher = |topic: Topic, encoding: String, congestion: CongestionControl| {
            let session = session.clone();
            let k = key(&chair, &topic);
            async move {
                session
                    .declare_publisher(k.clone())
                    .encoding(Encoding::from(encoding))
                    .congestion_control(congestion)
                    .await
                    .map_err(|e| BusError::Declare {
                        what: "a publisher",
                        key: k,
                        detail: zenoh_error(&e),
                    })
            }
        };
        let drop = CongestionControl::Drop;
        let odom = publisher(Topic::Odom, Odometry::encoding(), drop).await?;
        let pose = publisher(Topic::Pose, PoseEstimate::encoding(), drop).await?;
        let status = publisher(Topic::Status, Status::encoding(), drop).await?;
        let tracks = publisher(Topic::Tracks, Tracks::encoding(), drop).await?;
        let scan = publisher(Topic::Scan, Scan::encoding(), drop).await?;
        let cloud = publisher(Topic::Cloud, CLOUD_ENCODING.into(), drop).await?;
        let depth = publisher(Topic::Depth, DEPTH_ENCODING.into(), drop).await?;
        let block = CongestionControl::Block;
        let grid = publisher(Topic::Grid, GRID_ENCODING.into(), block).await?;
        let plan_global = publisher(Topic::PlanGlobal, GlobalPlan::encoding(), block).await?;
        let plan_local = publisher(Topic::PlanLocal, LocalPlan::encoding(), drop).await?;
        let latest_map = Arc::new(Mutex::new(None));
        let latest_plan = Arc::new(Mutex::new(None));
        let map_queryable = latest_value_queryable(
            &session,
            key(&chair, &Topic::Grid),
            GRID_ENCODING.into(),
            latest_map.clone(),
        )
        .await?;
        let plan_queryable = latest_value_queryable(
            &session,
            key(&chair, &Topic::PlanGlobal),
            GlobalPlan::encoding(),
            latest_plan.clone(),
        )
        .await?;

        let (inlet, inbound, arrived) = Inlet::new();
        let tx = inlet.clone();
        let cmd_key = keys::command_wildcard(&chair);
        let commands = session
            .declare_subscriber(cmd_key.clone())
            .callback(move |sample| {
                let k = sample.key_expr().as_str();
                let payload = sample.payload();
                let rejected = |error: String| Inbound::Rejected {
                    key: bounded(k, MAX_ECHO_BYTES),
                    error: bounded(&error, MAX_ECHO_BYTES),
                };
                let msg = match parse_key(k) {
                    // Refused before it is copied or parsed.
                    Ok(_) if payload.len() > MAX_COMMAND_BYTES => rejected(format!(
                        "{} bytes is larger than a command may be ({MAX_COMMAND_BYTES} bytes)",
                        payload.len()
                    )),
                    Ok((_, topic)) => match decode_command(&topic, &payload.to_bytes()) {
                        Ok(cmd) => Inbound::Command(cmd),
                        Err(e) => rejected(e.to_string()),
                    },
                    Err(e) => rejected(e.to_string()),
                };
                tx.put(msg);
            })
            .await
            .map_err(|e| BusError::Declare {
                what: "the command subscriber",
                key: cmd_key,
                detail: zenoh_error(&e),
            })?;
        let alive = session
            .liveliness()
            .declare_token(alive_key.clone())
            .await
            .map_err(|e| BusError::Declare {
                what: "the liveliness token",
                key: alive_key,
                detail: zenoh_error(&e),
            })?;
        Ok(Self {
            chair,
            session,
            odom,
            pose,
            status,
            scan,
            tracks,
            cloud,
            depth,
            grid,
            plan_global,
            plan_local,
            inbound,
            arrived,
            inlet,
            ros2: None,
            refusals: Mutex::new(Refusals::default()),
            status_pacer: Pacer::new(STATUS_RATE_HZ),
            depth_pacer: Pacer::new(DEPTH_RATE_HZ),
            latest_map,
            latest_plan,
            _commands: commands,
            _map_queryable: map_queryable,
            _plan_queryable: plan_queryable,
            _alive: alive,
        })
    }

    pub fn session(&self) -> &Session {
        &self.session
    }

    /// Joins a ROS 2 graph as rmw_zenoh does (`ros2` module): the chair's state is also
    /// published as ROS 2 topics, and RViz2's goal and pose estimate and a `/cmd_vel` come
    /// in as commands, checked and refused as the `cmd/*` ones are.
    pub async fn join_ros2(&mut self, opts: Ros2Options) -> Result<(), BusError> {
        self.ros2 = Some(ros2::Ros2::open(&self.session, opts, &self.inlet).await?);
        Ok(())
    }

    /// Returns when a command has arrived (on `cmd/*`, or a ROS 2 topic) since the last
    /// return, at once when one came in the meantime; [`Bus::take_commands`] then takes it.
    pub async fn arrival(&self) {
        self.arrived.notified().await;
    }

    /// Everything that arrived since the last call; rejections are published as events
    /// (at most [`REJECTION_EVENTS_PER_S`] a second, the rest counted).
    pub async fn take_commands(&self, now: f64) -> Result<Inbox, BusError> {
        let mut inbox = Inbox::default();
        while let Ok(msg) = self.inbound.try_recv() {
            match msg {
                Inbound::Command(c) => inbox.commands.push(c),
                Inbound::Rejected { key, error } => {
                    let Some(untold) = self.count_refusal(now) else {
                        continue;
                    };
                    let more = if untold > 0 {
                        format!(" ({untold} more refused before this)")
                    } else {
                        String::new()
                    };
                    warn!(%key, %error, untold, "command rejected");
                    let ev = EventKind::CommandRejected.at(now, format!("{key}: {error}{more}"));
                    self.publish_event(&ev).await?;
                    inbox.rejected.push(ev);
                }
            }
        }
        Ok(inbox)
    }

    /// Counts one refusal; Some(untold before it) when it may be told.
    fn count_refusal(&self, now: f64) -> Option<u64> {
        let mut r = self.refusals.lock().ok()?;
        r.total += 1;
        if now - r.window_start_s >= 1.0 {
            r.window_start_s = now;
            r.in_window = 0;
        }
        if r.in_window >= REJECTION_EVENTS_PER_S {
            r.untold += 1;
            return None;
        }
        r.in_window += 1;
        Some(std::mem::take(&mut r.untold))
    }

    /// Commands refused since the bus opened.
    pub fn refused_total(&self) -> u64 {
        self.refusals.lock().map_or(0, |r| r.total)
    }

    /// Publishes one cycle's outputs: odometry every cycle, the pose in `map` at each
    /// revolution, status at 5 Hz, scan and cloud
    /// when a revolution completed, the camera's depth at 5 Hz, the map and the global plan when they change (and keeps
    /// them for queries), the local plan at each MPC solve, every event.
    pub async fn publish(&mut self, out: &Outputs) -> Result<(), BusError> {
        // The map and the plan first: a late joiner that asks for them on hearing this
        // cycle's odometry finds them kept already.
        if let Some(map) = &out.map {
            put_latest(&self.grid, &self.latest_map, encode_grid(map)).await?;
        }
        if let Some(plan) = &out.global_plan {
            put_latest(&self.plan_global, &self.latest_plan, encode(plan)).await?;
        }
        put(&self.odom, encode(&out.odom)).await?;
        if let Some(pose) = &out.pose {
            put(&self.pose, encode(pose)).await?;
        }
        if self.status_pacer.due(out.status.stamp) {
            put(&self.status, encode(&out.status)).await?;
        }
        if let Some(scan) = &out.scan {
            put(&self.scan, encode(scan)).await?;
        }
        if let Some(tracks) = &out.tracks {
            put(&self.tracks, encode(tracks)).await?;
        }
        if let Some(cloud) = &out.cloud {
            put(&self.cloud, encode_cloud(cloud)).await?;
        }
        if let Some(depth) = out.depth.as_ref().filter(|d| self.depth_pacer.due(d.stamp)) {
            put(&self.depth, encode_depth(depth)).await?;
        }
        if let Some(plan) = &out.local_plan {
            put(&self.plan_local, encode(plan)).await?;
        }
        for ev in &out.events {
            self.publish_event(ev).await?;
        }
        if let Some(ros2) = &mut self.ros2 {
            ros2.publish(out).await?;
        }
        Ok(())
    }

    /// Publishes an event on `event/<kind>`.
    pub async fn publish_event(&self, ev: &Event) -> Result<(), BusError> {
        let k = key(&self.chair, &Topic::Event(ev.kind));
        self.session
            .put(k.clone(), encode(ev))
            .encoding(Encoding::from(Event::encoding()))
            .await
            .map_err(|e| BusError::Publish {
                key: k,
                detail: zenoh_error(&e),
            })
    }
}

/// Publishes `bytes` and keeps them for the key's queryable.
async fn put_latest(
    publisher: &Publisher<'static>,
    latest: &Mutex<Option<Vec<u8>>>,
    bytes: Vec<u8>,
) -> Result<(), BusError> {
    if let Ok(mut held) = latest.lock() {
        *held = Some(bytes.clone());
    }
    put(publisher, bytes).await
}

async fn put(publisher: &Publisher<'static>, bytes: Vec<u8>) -> Result<(), BusError> {
    publisher.put(bytes).await.map_err(|e| BusError::Publish {
        key: publisher.key_expr().to_string(),
        detail: zenoh_error(&e),
    })
}

#[cfg(test)]
mod tests {
    use super::zenoh_error;

    #[test]
    fn source_locations_are_dropped_from_zenoh_errors() {
        let raw = "Can not bind [127.0.0.1:1: in use (os error 98) at /root/x/tcp.rs:61.] at /root/y/unicast.rs:338.";
        assert_eq!(
            zenoh_error(raw),
            "Can not bind [127.0.0.1:1: in use (os error 98)]"
        );
        assert_eq!(zenoh_error("plain"), "plain");
    }
}
