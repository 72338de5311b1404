//! conav-ui: the web UI's server.
//!
//! [`server`] serves the browser app (static/) by role and one WebSocket per browser;
//! [`bridge`] subscribes to every chair on Zenoh and keeps the [`hub`] current; [`ws`]
//! sends each browser what changed and turns its commands into `cmd/*` puts after
//! checking them against its [`auth`] role; [`limits`] bounds what any client may hold;
//! [`trips`] keeps every chair's session log from what the bridge relays.

pub mod auth;
pub mod bridge;
pub mod hub;
pub mod limits;
pub mod server;
pub mod trips;
pub mod ws;

pub use auth::{Role, Tokens};
pub use limits::Limits;
pub use server::{start, start_with, UiError, UiServer};
