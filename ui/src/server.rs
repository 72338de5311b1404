//! The HTTP side: pages by role, the app's files, and the WebSocket, all behind tokens.

use std::net::SocketAddr;
use std::sync::{Arc, OnceLock};

use axum::extract::{Path, Query, State, WebSocketUpgrade};
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::serve::ListenerExt;
use axum::Router;
use conav_protocol::EventKind;
use serde::Deserialize;
use thiserror::Error;
use zenoh::Session;

use crate::auth::{Role, Tokens};
use crate::bridge::{self, Bridge};
use crate::hub::Hub;
use crate::ws;

const INDEX_HTML: &str = include_str!("../../static/index.html");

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
    ("controls.js", include_str!("../../static/controls.js"), JS),
    ("alerts.js", include_str!("../../static/alerts.js"), JS),
    ("style.css", include_str!("../../static/style.css"), CSS),
];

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
    session: Session,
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
        Some(r) if r == role => Html(INDEX_HTML.replace("{{ROLE}}", role.name())).into_response(),
        _ => unauthorized(),
    }
}

/// `/static/{name}`: one of [`ASSETS`], or the generated `vocabulary.js`; anything else is 404.
async fn asset(Path(name): Path<String>) -> Response {
    if name == "vocabulary.js" {
        return ([(header::CONTENT_TYPE, JS)], vocabulary_js()).into_response();
    }
    match ASSETS.iter().find(|(n, _, _)| *n == name) {
        Some(&(_, body, content_type)) => {
            ([(header::CONTENT_TYPE, content_type)], body).into_response()
        }
        None => (StatusCode::NOT_FOUND, "404\n").into_response(),
    }
}

async fn websocket(
    ws: WebSocketUpgrade,
    Query(q): Query<TokenQuery>,
    State(st): State<AppState>,
) -> Response {
    let Some(role) = q.token.as_deref().and_then(|t| st.tokens.role_of(t)) else {
        return unauthorized();
    };
    ws.on_upgrade(move |socket| ws::serve(socket, role, st.hub, st.session))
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

/// Binds `addr`, bridges `session`'s chairs, and serves until the task is dropped.
pub async fn start(
    session: Session,
    addr: SocketAddr,
    tokens: Tokens,
) -> Result<UiServer, UiError> {
    let hub = Arc::new(Hub::default());
    let bridge = bridge::start(&session, hub.clone())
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
    let state = AppState {
        tokens: Arc::new(tokens.clone()),
        hub,
        session,
    };
    let app = Router::new()
        .route("/", get(landing))
        .route("/ws", get(websocket))
        .route("/static/{name}", get(asset))
        .route("/{role}", get(page))
        .with_state(state);
    // No Nagle: a joystick frame must not wait for the previous one's acknowledgement.
    let listener = listener.tap_io(|tcp| {
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::warn!(error = %e, "could not disable Nagle's algorithm on a UI connection");
        }
    });
    let task = tokio::spawn(async move {
        if let Err(e) = axum::serve(listener, app).await {
            tracing::error!(error = %e, "the web UI stopped");
        }
    });
    Ok(UiServer {
        addr,
        tokens,
        _bridge: bridge,
        task,
    })
}
