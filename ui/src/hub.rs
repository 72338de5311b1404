//! The hub: the latest sample of every key, for every client.
//!
//! The Zenoh side writes each sample into its key's slot and bumps a sequence number; a
//! client's task sends the slots that changed since it last looked. A slow client thus
//! skips stale values instead of queueing them, and never holds up the robot or the
//! other clients. Events are the exception: they are kept in a short history, so that an
//! alert is never dropped in favour of a later one.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Mutex;

use tokio::sync::Notify;

/// What goes to a browser.
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    Text(String),
    Binary(Vec<u8>),
}

/// How many events are kept for clients that look late.
const EVENT_HISTORY: usize = 200;

#[derive(Default)]
struct Slots {
    seq: u64,
    latest: BTreeMap<String, (u64, Frame)>,
    events: VecDeque<(u64, Frame)>,
}

#[derive(Default)]
pub struct Hub {
    slots: Mutex<Slots>,
    changed: Notify,
}

impl Hub {
    /// Replaces `key`'s latest frame.
    pub fn put(&self, key: &str, frame: Frame) {
        if let Ok(mut s) = self.slots.lock() {
            s.seq += 1;
            let seq = s.seq;
            s.latest.insert(key.to_owned(), (seq, frame));
        }
        self.changed.notify_waiters();
    }

    /// Appends an event (kept in order, never replaced).
    pub fn event(&self, frame: Frame) {
        if let Ok(mut s) = self.slots.lock() {
            s.seq += 1;
            let seq = s.seq;
            s.events.push_back((seq, frame));
            while s.events.len() > EVENT_HISTORY {
                s.events.pop_front();
            }
        }
        self.changed.notify_waiters();
    }

    /// Everything newer than `since`, and the sequence number to ask from next time.
    pub fn since(&self, since: u64) -> (Vec<Frame>, u64) {
        let Ok(s) = self.slots.lock() else {
            return (Vec::new(), since);
        };
        let mut out: Vec<(u64, Frame)> = s
            .latest
            .values()
            .chain(s.events.iter())
            .filter(|(seq, _)| *seq > since)
            .cloned()
            .collect();
        out.sort_by_key(|(seq, _)| *seq);
        (out.into_iter().map(|(_, f)| f).collect(), s.seq)
    }

    /// A future that completes at the next change; `enable` it before reading with
    /// [`Hub::since`] so that no change can slip in between.
    pub fn notified(&self) -> tokio::sync::futures::Notified<'_> {
        self.changed.notified()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_late_reader_gets_only_the_latest_per_key_but_every_event() {
        let hub = Hub::default();
        for i in 0..100 {
            hub.put("odom", Frame::Text(format!("odom {i}")));
        }
        hub.event(Frame::Text("collision".into()));
        hub.event(Frame::Text("goal_reached".into()));
        let (frames, seq) = hub.since(0);
        assert_eq!(
            frames,
            vec![
                Frame::Text("odom 99".into()),
                Frame::Text("collision".into()),
                Frame::Text("goal_reached".into())
            ]
        );
        assert!(hub.since(seq).0.is_empty());
    }
}
