//! The hub: the latest sample of every key, for every client.
//!
//! The Zenoh side writes each sample into its key's slot and bumps a sequence number; a
//! client's task sends the slots that changed since it last looked. A slow client thus
//! skips stale values instead of queueing them, and never holds up the robot or the
//! other clients. Events are the exception: they are kept in a short history, so that an
//! alert is never dropped in favour of a later one. A slot may also hold, beside its
//! frame, the change from the frame before (the map's changed window): a client that had
//! that earlier frame gets the change, any other the frame whole.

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

/// A key's latest frame, and the change from the one before it.
struct Slot {
    seq: u64,
    frame: Frame,
    /// The sequence number of the frame this changes, and the change.
    delta: Option<(u64, Frame)>,
}

#[derive(Default)]
struct Slots {
    seq: u64,
    latest: BTreeMap<String, Slot>,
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
        self.put_with_delta(key, frame, None);
    }

    /// Replaces `key`'s latest frame; `delta`, when given, turns the frame it replaces into
    /// this one, and goes instead of it to a client that had the one before.
    pub fn put_with_delta(&self, key: &str, frame: Frame, delta: Option<Frame>) {
        if let Ok(mut s) = self.slots.lock() {
            s.seq += 1;
            let seq = s.seq;
            let before = s.latest.get(key).map(|slot| slot.seq);
            let delta = before.zip(delta);
            s.latest.insert(key.to_owned(), Slot { seq, frame, delta });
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
        let latest = s.latest.values().map(|slot| {
            let frame = match &slot.delta {
                // The client had the frame this changes (and nothing after it).
                Some((before, delta)) if since >= *before => delta,
                _ => &slot.frame,
            };
            (slot.seq, frame)
        });
        let mut out: Vec<(u64, Frame)> = latest
            .chain(s.events.iter().map(|(seq, f)| (*seq, f)))
            .filter(|(seq, _)| *seq > since)
            .map(|(seq, f)| (seq, f.clone()))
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

    #[test]
    fn a_client_that_had_the_frame_before_gets_the_change_any_other_the_frame() {
        let hub = Hub::default();
        hub.put("map", Frame::Text("map 1".into()));
        let (_, had_one) = hub.since(0);
        hub.put_with_delta(
            "map",
            Frame::Text("map 2".into()),
            Some(Frame::Text("1 → 2".into())),
        );
        assert_eq!(hub.since(had_one).0, vec![Frame::Text("1 → 2".into())]);
        assert_eq!(hub.since(0).0, vec![Frame::Text("map 2".into())]);
        // Two changes on, the first change is gone: the frame whole.
        hub.put_with_delta(
            "map",
            Frame::Text("map 3".into()),
            Some(Frame::Text("2 → 3".into())),
        );
        assert_eq!(hub.since(had_one).0, vec![Frame::Text("map 3".into())]);
    }
}
