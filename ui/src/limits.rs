//! What the web server accepts before it sheds load, so that no client (careless or
//! hostile) can exhaust the robot's process: HTTP connections in all, WebSockets per role,
//! how long a request's headers may take, how long a socket may stay silent, the largest
//! frame, and which origins may open a socket.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::auth::Role;

#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// HTTP connections open at once; more are closed at accept.
    pub max_connections: usize,
    /// A request's headers must arrive within this.
    pub header_timeout: Duration,
    /// WebSockets per role at once (rider, caregiver, viewer); more get 503.
    pub sockets_per_role: [usize; 3],
    /// A socket that sends nothing (the page pings every 250 ms) for this long is closed.
    pub idle_socket: Duration,
    /// The largest WebSocket message or frame accepted (bytes).
    pub max_message_bytes: usize,
    /// Origins besides the served host's own that may open a socket (e.g.
    /// `https://chair.example.org` behind a proxy). A request without `Origin` is not from
    /// a browser page and is let through to the token check.
    pub origins: Vec<String>,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_connections: 128,
            header_timeout: Duration::from_secs(5),
            sockets_per_role: [4, 16, 32],
            idle_socket: Duration::from_secs(30),
            max_message_bytes: 64 * 1024,
            origins: Vec::new(),
        }
    }
}

fn index(role: Role) -> usize {
    match role {
        Role::Rider => 0,
        Role::Caregiver => 1,
        Role::Viewer => 2,
    }
}

/// Counts what is open; a [`Slot`] gives its place back when dropped.
#[derive(Debug, Default)]
pub struct Counters {
    connections: AtomicUsize,
    sockets: [AtomicUsize; 3],
}

/// One counted connection or socket.
#[derive(Debug)]
pub struct Slot {
    counters: Arc<Counters>,
    socket_of: Option<usize>,
}

impl Drop for Slot {
    fn drop(&mut self) {
        let c = match self.socket_of.and_then(|i| self.counters.sockets.get(i)) {
            Some(s) => s,
            None => &self.counters.connections,
        };
        c.fetch_sub(1, Ordering::AcqRel);
    }
}

fn take(counter: &AtomicUsize, max: usize) -> bool {
    counter
        .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
            (n < max).then_some(n + 1)
        })
        .is_ok()
}

impl Counters {
    /// A connection slot, if fewer than `max` are open.
    pub fn connection(self: &Arc<Self>, max: usize) -> Option<Slot> {
        take(&self.connections, max).then(|| Slot {
            counters: self.clone(),
            socket_of: None,
        })
    }

    /// A socket slot for `role`, if it has fewer than its cap open.
    pub fn socket(self: &Arc<Self>, role: Role, limits: &Limits) -> Option<Slot> {
        let i = index(role);
        let max = limits.sockets_per_role.get(i).copied().unwrap_or(0);
        let counter = self.sockets.get(i)?;
        take(counter, max).then(|| Slot {
            counters: self.clone(),
            socket_of: Some(i),
        })
    }

    pub fn open_sockets(&self, role: Role) -> usize {
        self.sockets
            .get(index(role))
            .map_or(0, |s| s.load(Ordering::Acquire))
    }
}

/// May a page from `origin` open a socket on `host`? Its own host (http or https), or one
/// of the configured origins.
pub fn origin_allowed(origin: &str, host: &str, limits: &Limits) -> bool {
    origin == format!("http://{host}")
        || origin == format!("https://{host}")
        || limits.origins.iter().any(|o| o == origin)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_are_capped_and_given_back() {
        let limits = Limits {
            sockets_per_role: [1, 0, 2],
            ..Limits::default()
        };
        let c = Arc::new(Counters::default());
        let a = c.socket(Role::Rider, &limits).unwrap();
        assert!(c.socket(Role::Rider, &limits).is_none());
        assert!(c.socket(Role::Caregiver, &limits).is_none());
        drop(a);
        assert!(c.socket(Role::Rider, &limits).is_some());
        let conns: Vec<Slot> = (0..3).filter_map(|_| c.connection(3)).collect();
        assert_eq!(conns.len(), 3);
        assert!(c.connection(3).is_none());
    }

    #[test]
    fn only_the_own_host_and_listed_origins_may_open_a_socket() {
        let limits = Limits {
            origins: vec!["https://chair.example.org".into()],
            ..Limits::default()
        };
        assert!(origin_allowed(
            "http://127.0.0.1:8080",
            "127.0.0.1:8080",
            &limits
        ));
        assert!(origin_allowed(
            "https://chair.example.org",
            "127.0.0.1:8080",
            &limits
        ));
        assert!(!origin_allowed(
            "http://evil.example",
            "127.0.0.1:8080",
            &limits
        ));
        assert!(!origin_allowed(
            "http://127.0.0.1:8080.evil",
            "127.0.0.1:8080",
            &limits
        ));
    }
}
