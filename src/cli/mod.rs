//! The subcommands, and the Zenoh options they share.

pub mod echo;
pub mod publish;
pub mod replay;
pub mod sim;
pub mod ui;

use std::time::Duration;

use anyhow::{bail, Result};
use conav_bus::SessionOptions;

/// The router or chair that `echo` and `pub` reach by default: what `conav sim` listens on.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";
/// Where the web UI listens by default.
pub const DEFAULT_HTTP: &str = "127.0.0.1:8080";

/// Starts the web UI on `session` with fresh tokens.
pub async fn start_ui(
    session: zenoh::Session,
    http: std::net::SocketAddr,
) -> Result<conav_ui::UiServer> {
    let tokens =
        conav_ui::Tokens::generate().map_err(|e| anyhow::anyhow!("cannot make UI tokens: {e}"))?;
    Ok(conav_ui::start(session, http, tokens).await?)
}

/// The ready-to-open URLs, one line each, on stdout.
pub fn print_urls(ui: &conav_ui::UiServer) {
    for role in conav_ui::Role::ALL {
        println!("conav ui: {:<9} {}", role.name(), ui.url(role));
    }
}

/// `--connect` for the client tools: a peer that listens nowhere and reaches what it is told.
pub fn client_options(connect: &[String], scout: bool) -> SessionOptions {
    let connect = if connect.is_empty() {
        vec![DEFAULT_ENDPOINT.to_owned()]
    } else {
        connect.to_vec()
    };
    SessionOptions {
        mode: "peer",
        listen: Vec::new(),
        connect,
        scout,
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
