//! The HTTP side: pages by role, the app's files, and the WebSocket, all behind tokens.

use std::net::SocketAddr;
use std::sync::Arc;

use axum::extract::{Path, Query, State, WebSocketUpgrade};
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::serve::ListenerExt;
use axum::Router;
use serde::Deserialize;
use thiserror::Error;
use zenoh::Session;

use crate::auth::{Role, Tokens};
use crate::bridge::{self, Bridge};
use crate::hub::Hub;
use crate::ws;

const INDEX_HTML: &str = include_str!("../../static/index.html");
const APP_JS: &str = include_str!("../../static/app.js");
const STYLE_CSS: &str = include_str!("../../static/style.css");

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

async fn asset(Path(name): Path<String>) -> Response {
    match name.as_str() {
        "app.js" => (
            [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
            APP_JS,
        )
            .into_response(),
        "style.css" => (
            [(header::CONTENT_TYPE, "text/css; charset=utf-8")],
            STYLE_CSS,
        )
            .into_response(),
        _ => (StatusCode::NOT_FOUND, "404\n").into_response(),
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
