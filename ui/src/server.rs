//! The HTTP side: pages by role, the app's files, and the WebSocket, all behind tokens.
//!
//! Connections are accepted by our own loop so that the [`Limits`] hold: at most so many
//! open at once (the rest closed at accept), request headers within a timeout (a client
//! that sends half a request is dropped), WebSockets capped per role, and a socket only
//! from a page of our own origin.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use axum::extract::{Path, Query, State, WebSocketUpgrade};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use conav_protocol::{bounded, ChairId, EventKind, MAX_ECHO_BYTES};
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use serde::Deserialize;
use thiserror::Error;
use zenoh::Session;

use crate::auth::{Role, Tokens};
use crate::bridge::{self, Bridge};
use crate::hub::Hub;
use crate::limits::{origin_allowed, Counters, Limits};
use crate::trips::TripLog;
use crate::ws;

const INDEX_HTML: &str = include_str!("../../static/index.html");
const OVERVIEW_HTML: &str = include_str!("../../static/overview.html");

const JS: &str = "text/javascript; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";

/// The browser app's files under `/static/`: name, contents, content type. Plain ES modules,
/// no build step; `vocabulary.js` is not here but generated (see [`vocabulary_js`]).
const ASSETS: &[(&str, &str, &str)] = &[
    ("app.js", include_str!("../../static/app.js"), JS),
    ("socket.js", include_str!("../../static/socket.js"), JS),
    ("codec.js", include_str!("../../static/codec.js"), JS),
    ("state.js", include_str!("../../static/state.js"), JS),
    ("mapview.js", include_str!("../../static/mapview.js"), JS),
    ("mapimage.js", include_str!("../../static/mapimage.js"), JS),
    ("controls.js", include_str!("../../static/controls.js"), JS),
    ("alerts.js", include_str!("../../static/alerts.js"), JS),
    ("grammar.js", include_str!("../../static/grammar.js"), JS),
    ("access.js", include_str!("../../static/access.js"), JS),
    ("plots.js", include_str!("../../static/plots.js"), JS),
    ("trips.js", include_str!("../../static/trips.js"), JS),
    (
        "depthview.js",
        include_str!("../../static/depthview.js"),
        JS,
    ),
    ("overview.js", include_str!("../../static/overview.js"), JS),
    ("style.css", include_str!("../../static/style.css"), CSS),
];

/// Where the page's files are read from at each request instead of the built-in copies,
/// when set: a developer edits `static/` and reloads, with no rebuild. Only the names in
/// [`ASSETS`] and the two pages are served from it.
pub const STATIC_DIR_ENV: &str = "CONAV_STATIC_DIR";

/// `name`'s contents: from [`STATIC_DIR_ENV`] when set (a missing file there is a 404, not
/// the built-in copy, so a typo shows), else `builtin`.
fn static_file(name: &str, builtin: &'static str) -> Option<std::borrow::Cow<'static, str>> {
    match std::env::var_os(STATIC_DIR_ENV) {
        Some(dir) => std::fs::read_to_string(std::path::Path::new(&dir).join(name))
            .ok()
            .map(std::borrow::Cow::Owned),
        None => Some(std::borrow::Cow::Borrowed(builtin)),
    }
}

/// `/static/vocabulary.js`: the event kinds' severities and labels as an ES module, generated
/// once from [`EventKind`] so the page reads the robot's own vocabulary.
fn vocabulary_js() -> &'static str {
    static MODULE: OnceLock<String> = OnceLock::new();
    MODULE.get_or_init(EventKind::browser_module)
}

#[derive(Debug, Error)]
pub enum UiError {
    #[error("cannot serve the web UI on {addr}: {detail}")]
    Bind { addr: SocketAddr, detail: String },
    #[error("cannot subscribe to the chairs on Zenoh: {0}")]
    Zenoh(String),
}

#[derive(Clone)]
struct AppState {
    tokens: Arc<Tokens>,
    hub: Arc<Hub>,
    trips: Arc<Mutex<TripLog>>,
    session: Session,
    limits: Arc<Limits>,
    counters: Arc<Counters>,
    /// Numbers the sockets, which name them as joystick sources (`ui-rider-3`).
    next_socket: Arc<AtomicU64>,
}

#[derive(Deserialize)]
struct TokenQuery {
    token: Option<String>,
}

fn unauthorized() -> Response {
    (
        StatusCode::UNAUTHORIZED,
        "401: a valid token is needed; open the URL printed when the server started\n",
    )
        .into_response()
}

async fn landing() -> Html<&'static str> {
    Html("<!doctype html><meta charset=utf-8><title>CoNav</title><p>CoNav: open the rider, caregiver or viewer URL printed when the server started.</p>")
}

async fn page(
    Path(role): Path<String>,
    Query(q): Query<TokenQuery>,
    State(st): State<AppState>,
) -> Response {
    let Some(role) = Role::from_name(&role) else {
        return (
            StatusCode::NOT_FOUND,
            "404: pages are /rider, /caregiver and /viewer\n",
        )
            .into_response();
    };
    match q.token.as_deref().and_then(|t| st.tokens.role_of(t)) {
        Some(r) if r == role => html_page("index.html", INDEX_HTML, role),
        _ => unauthorized(),
    }
}

/// `/overview`: every chair on the network at a glance, for a caregiver (with an E-STOP
/// per chair) or a viewer.
async fn overview(Query(q): Query<TokenQuery>, State(st): State<AppState>) -> Response {
    match q.token.as_deref().and_then(|t| st.tokens.role_of(t)) {
        Some(role @ (Role::Caregiver | Role::Viewer)) => {
            html_page("overview.html", OVERVIEW_HTML, role)
        }
        Some(Role::Rider) => (
            StatusCode::FORBIDDEN,
            "403: the overview is for caregivers and viewers\n",
        )
            .into_response(),
        None => unauthorized(),
    }
}

#[derive(Deserialize)]
struct TripsQuery {
    token: Option<String>,
    chair: Option<String>,
}

/// The chair a `/trips` request names, once its token is a caregiver's or a viewer's.
fn trips_chair(q: &TripsQuery, st: &AppState) -> Result<ChairId, Response> {
    match q.token.as_deref().and_then(|t| st.tokens.role_of(t)) {
        Some(Role::Caregiver | Role::Viewer) => {}
        Some(Role::Rider) => {
            return Err((
                StatusCode::FORBIDDEN,
                "403: the session log is for caregivers and viewers\n",
            )
                .into_response())
        }
        None => return Err(unauthorized()),
    }
    let name = q.chair.as_deref().unwrap_or("");
    ChairId::new(name).map_err(|e| {
        (
            StatusCode::BAD_REQUEST,
            format!("400: chair {:?}: {e}\n", bounded(name, MAX_ECHO_BYTES)),
        )
            .into_response()
    })
}

/// `/trips?chair=ID&token=T`: the chair's session log as JSON.
async fn trips_json(Query(q): Query<TripsQuery>, State(st): State<AppState>) -> Response {
    let chair = match trips_chair(&q, &st) {
        Ok(c) => c,
        Err(r) => return r,
    };
    let trips = st
        .trips
        .lock()
        .map(|l| l.trips(chair.as_str()))
        .unwrap_or_default();
    axum::Json(serde_json::json!({"chair": chair.as_str(), "trips": trips})).into_response()
}

/// `/trips.csv?chair=ID&token=T`: the same as a CSV download.
async fn trips_csv(Query(q): Query<TripsQuery>, State(st): State<AppState>) -> Response {
    let chair = match trips_chair(&q, &st) {
        Ok(c) => c,
        Err(r) => return r,
    };
    let csv = st
        .trips
        .lock()
        .map(|l| l.csv(chair.as_str()))
        .unwrap_or_default();
    let disposition = format!("attachment; filename=\"conav-{chair}-trips.csv\"");
    (
        [
            (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_owned()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        csv,
    )
        .into_response()
}

fn html_page(name: &str, builtin: &'static str, role: Role) -> Response {
    match static_file(name, builtin) {
        Some(html) => Html(html.replace("{{ROLE}}", role.name())).into_response(),
        None => (StatusCode::NOT_FOUND, "404\n").into_response(),
    }
}

/// `/static/{name}`: one of [`ASSETS`], or the generated `vocabulary.js`; anything else is 404.
async fn asset(Path(name): Path<String>) -> Response {
    if name == "vocabulary.js" {
        return ([(header::CONTENT_TYPE, JS)], vocabulary_js()).into_response();
    }
    match ASSETS.iter().find(|(n, _, _)| *n == name) {
        Some(&(name, body, content_type)) => match static_file(name, body) {
            Some(body) => {
                ([(header::CONTENT_TYPE, content_type)], body.into_owned()).into_response()
            }
            None => (StatusCode::NOT_FOUND, "404\n").into_response(),
        },
        None => (StatusCode::NOT_FOUND, "404\n").into_response(),
    }
}

async fn websocket(
    ws: WebSocketUpgrade,
    headers: HeaderMap,
    Query(q): Query<TokenQuery>,
    State(st): State<AppState>,
) -> Response {
    let text = |name: header::HeaderName| headers.get(name).and_then(|v| v.to_str().ok());
    if let Some(origin) = headers.get(header::ORIGIN) {
        let host = text(header::HOST).unwrap_or("");
        let allowed = origin
            .to_str()
            .is_ok_and(|o| origin_allowed(o, host, &st.limits));
        if !allowed {
            tracing::warn!(origin = ?origin, host, "refused a socket from a foreign origin");
            return (
                StatusCode::FORBIDDEN,
                "403: this page's origin may not open the chair's socket\n",
            )
                .into_response();
        }
    }
    let Some(role) = q.token.as_deref().and_then(|t| st.tokens.role_of(t)) else {
        return unauthorized();
    };
    let Some(slot) = st.counters.socket(role, &st.limits) else {
        tracing::warn!(%role, "refused a socket: the role's sockets are all in use");
        return (
            StatusCode::SERVICE_UNAVAILABLE,
            format!("503: all {role} connections are in use; close another tab or device\n"),
        )
            .into_response();
    };
    let n = st.next_socket.fetch_add(1, Ordering::Relaxed);
    let peer = ws::Peer {
        role,
        source: format!("ui-{role}-{n}"),
        idle: st.limits.idle_socket,
    };
    let max = st.limits.max_message_bytes;
    ws.max_message_size(max)
        .max_frame_size(max)
        .on_upgrade(move |socket| async move {
            ws::serve(socket, peer, st.hub, st.session).await;
            drop(slot);
        })
}

/// A running UI server.
pub struct UiServer {
    pub addr: SocketAddr,
    pub tokens: Tokens,
    _bridge: Bridge,
    task: tokio::task::JoinHandle<()>,
}

impl UiServer {
    /// The ready-to-open URL of a role.
    pub fn url(&self, role: Role) -> String {
        format!(
            "http://{}/{}?token={}",
            self.addr,
            role.name(),
            self.tokens.token(role)
        )
    }

    pub fn abort(&self) {
        self.task.abort();
    }
}

/// Binds `addr`, bridges `session`'s chairs, and serves until the task is dropped, with
/// the default [`Limits`].
pub async fn start(
    session: Session,
    addr: SocketAddr,
    tokens: Tokens,
) -> Result<UiServer, UiError> {
    start_with(session, addr, tokens, Limits::default()).await
}

/// [`start`] with the given limits.
pub async fn start_with(
    session: Session,
    addr: SocketAddr,
    tokens: Tokens,
    limits: Limits,
) -> Result<UiServer, UiError> {
    let hub = Arc::new(Hub::default());
    let trips = Arc::new(Mutex::new(TripLog::default()));
    let bridge = bridge::start(&session, hub.clone(), trips.clone())
        .await
        .map_err(|e| UiError::Zenoh(e.to_string()))?;
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| UiError::Bind {
            addr,
            detail: e.to_string(),
        })?;
    let addr = listener.local_addr().map_err(|e| UiError::Bind {
        addr,
        detail: e.to_string(),
    })?;
    let limits = Arc::new(limits);
    let counters = Arc::new(Counters::default());
    let state = AppState {
        tokens: Arc::new(tokens.clone()),
        hub,
        trips,
        session,
        limits: limits.clone(),
        counters: counters.clone(),
        next_socket: Arc::new(AtomicU64::new(1)),
    };
    let app = Router::new()
        .route("/", get(landing))
        .route("/ws", get(websocket))
        .route("/static/{name}", get(asset))
        .route("/overview", get(overview))
        .route("/trips", get(trips_json))
        .route("/trips.csv", get(trips_csv))
        .route("/{role}", get(page))
        .with_state(state);
    let task = tokio::spawn(accept_loop(listener, app, limits, counters));
    Ok(UiServer {
        addr,
        tokens,
        _bridge: bridge,
        task,
    })
}

/// Accepts connections while fewer than the limit are open, each served with a header
/// timeout; the rest are closed at once (shedding load before it reaches the robot).
async fn accept_loop(
    listener: tokio::net::TcpListener,
    app: Router,
    limits: Arc<Limits>,
    counters: Arc<Counters>,
) {
    let mut shed: u64 = 0;
    loop {
        let (tcp, peer) = match listener.accept().await {
            Ok(c) => c,
            Err(e) => {
                // Out of file descriptors, say: wait rather than spin.
                tracing::warn!(error = %e, "could not accept a UI connection");
                tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                continue;
            }
        };
        let Some(slot) = counters.connection(limits.max_connections) else {
            shed += 1;
            if shed.is_power_of_two() {
                tracing::warn!(%peer, shed, "UI connections at the limit: closing new ones");
            }
            drop(tcp);
            continue;
        };
        // No Nagle: a joystick frame must not wait for the previous one's acknowledgement.
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::warn!(error = %e, "could not disable Nagle's algorithm on a UI connection");
        }
        let service = TowerToHyperService::new(app.clone());
        let header_timeout = limits.header_timeout;
        tokio::spawn(async move {
            let served = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(header_timeout)
                .serve_connection(TokioIo::new(tcp), service)
                .with_upgrades()
                .await;
            if let Err(e) = served {
                tracing::debug!(%peer, error = %e, "UI connection ended");
            }
            drop(slot);
        });
    }
}
