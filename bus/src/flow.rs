//! What passes between Zenoh's callbacks and the cycle: each received command (or why it
//! was refused), and the pacing of the streams the bus publishes slower than the cycle.

use std::sync::{mpsc, Arc};

use conav_protocol::Command;

/// A decoded command, or why one could not be read.
pub(crate) enum Inbound {
    Command(Command),
    Rejected { key: String, error: String },
}

/// Where every source's commands go in (Zenoh's `cmd/*`, the ROS 2 topics): the bus's
/// inbox, and a wake-up for a main loop waiting between cycles.
#[derive(Clone)]
pub(crate) struct Inlet {
    tx: mpsc::Sender<Inbound>,
    arrived: Arc<tokio::sync::Notify>,
}

impl Inlet {
    /// The inlet, its inbox, and what it wakes.
    pub(crate) fn new() -> (Self, mpsc::Receiver<Inbound>, Arc<tokio::sync::Notify>) {
        let (tx, rx) = mpsc::channel();
        let arrived = Arc::new(tokio::sync::Notify::new());
        let inlet = Self {
            tx,
            arrived: arrived.clone(),
        };
        (inlet, rx, arrived)
    }

    pub(crate) fn put(&self, inbound: Inbound) {
        // The receiver only goes away with the bus itself.
        let _ = self.tx.send(inbound);
        self.arrived.notify_one();
    }
}

/// Lets a stream through at most `rate` times a second of robot time.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pacer {
    next_s: f64,
    period_s: f64,
}

impl Pacer {
    pub(crate) fn new(rate_hz: f64) -> Self {
        Self {
            next_s: f64::NEG_INFINITY,
            period_s: 1.0 / rate_hz,
        }
    }

    /// True when a sample stamped `stamp` is due; the next is due a period later.
    pub(crate) fn due(&mut self, stamp: f64) -> bool {
        if stamp < self.next_s {
            return false;
        }
        self.next_s = if self.next_s.is_finite() {
            (self.next_s + self.period_s).max(stamp)
        } else {
            stamp + self.period_s
        };
        true
    }
}
