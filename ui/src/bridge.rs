//! The Zenoh side of the bridge: every chair's samples into the hub, commands out.
//!
//! JSON messages become text frames `{"type": "sample", "chair", "topic", "payload"}`;
//! the cloud and the depth image become binary frames: one byte 1, a u16 (LE) length, the
//! UTF-8 `<chair>/<topic>`, then the payload as published. The map goes the same way but
//! with a byte 2 and its payload zlib-compressed (a building's 13 MB grid is mostly runs
//! of one value: tens of kilobytes), compressed once as it comes and sent so to every page. Events go into the hub's history;
//! liveliness tokens make the chair list. Maps published before the bridge started are
//! fetched from the robot's queryable when a chair appears.

use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};

use conav_protocol::{decode, describe, keys, parse_key, ChairId, Event, Status, Topic};
use tracing::warn;
use zenoh::pubsub::Subscriber;
use zenoh::sample::SampleKind;
use zenoh::Session;

use crate::hub::{Frame, Hub};
use crate::trips::TripLog;

/// The binary frame of one sample.
pub fn binary_frame(chair: &ChairId, topic: &Topic, payload: &[u8]) -> Frame {
    let name = format!("{chair}/{}", topic.suffix());
    let mut out = Vec::with_capacity(3 + name.len() + payload.len());
    out.push(1u8);
    out.extend_from_slice(&(name.len() as u16).to_le_bytes());
    out.extend_from_slice(name.as_bytes());
    out.extend_from_slice(payload);
    Frame::Binary(out)
}

/// The binary frame of one map: [`binary_frame`]'s layout with a byte 2 and the payload
/// zlib-compressed (browsers inflate it with `DecompressionStream("deflate")`).
pub fn deflated_frame(chair: &ChairId, topic: &Topic, payload: &[u8]) -> Frame {
    use std::io::Write;
    let name = format!("{chair}/{}", topic.suffix());
    let mut out = Vec::with_capacity(3 + name.len() + payload.len() / 16);
    out.push(2u8);
    out.extend_from_slice(&(name.len() as u16).to_le_bytes());
    out.extend_from_slice(name.as_bytes());
    let mut z = flate2::write::ZlibEncoder::new(out, flate2::Compression::fast());
    // Writing into a Vec cannot fail.
    let _ = z.write_all(payload);
    Frame::Binary(z.finish().unwrap_or_default())
}

/// Turns a robot sample into a frame for browsers; None for keys browsers do not get.
pub fn frame_of(key: &str, payload: &[u8]) -> Option<(String, Frame, bool)> {
    let (chair, topic) = parse_key(key).ok()?;
    if topic.is_command() || topic == Topic::Alive {
        return None;
    }
    let slot = format!("{chair}/{}", topic.suffix());
    if topic == Topic::Grid {
        return Some((slot, deflated_frame(&chair, &topic, payload), false));
    }
    if matches!(topic, Topic::Cloud | Topic::Depth) {
        return Some((slot, binary_frame(&chair, &topic, payload), false));
    }
    // Only well-formed messages reach the browsers.
    if let Err(e) = describe(&topic, payload) {
        warn!(%key, error = %e, "not forwarding a malformed sample");
        return None;
    }
    let text = std::str::from_utf8(payload).ok()?;
    let json = format!(
        r#"{{"type":"sample","chair":"{chair}","topic":"{}","payload":{text}}}"#,
        topic.suffix()
    );
    Some((slot, Frame::Text(json), matches!(topic, Topic::Event(_))))
}

/// Keeps the Zenoh subscriptions alive.
pub struct Bridge {
    _samples: Subscriber<()>,
    _alive: Subscriber<()>,
}

/// Keeps `trips` current with one sample (statuses and events; the rest is ignored).
pub fn log_trip(trips: &Mutex<TripLog>, key: &str, payload: &[u8]) {
    let Ok((chair, topic)) = parse_key(key) else {
        return;
    };
    let Ok(mut log) = trips.lock() else { return };
    match topic {
        Topic::Status => {
            if let Ok(s) = decode::<Status>(payload) {
                log.status(chair.as_str(), &s);
            }
        }
        Topic::Event(_) => {
            if let Ok(e) = decode::<Event>(payload) {
                log.event(chair.as_str(), e.kind);
            }
        }
        _ => {}
    }
}

/// Subscribes to every chair's keys and keeps `hub` and `trips` current.
pub async fn start(
    session: &Session,
    hub: Arc<Hub>,
    trips: Arc<Mutex<TripLog>>,
) -> zenoh::Result<Bridge> {
    let sink = hub.clone();
    let samples = session
        .declare_subscriber("conav/**")
        .callback(move |s| {
            let bytes = s.payload().to_bytes();
            log_trip(&trips, s.key_expr().as_str(), &bytes);
            if let Some((slot, frame, is_event)) = frame_of(s.key_expr().as_str(), &bytes) {
                if is_event {
                    sink.event(frame);
                } else {
                    sink.put(&slot, frame);
                }
            }
        })
        .await?;
    let chairs = Arc::new(Mutex::new(BTreeSet::<String>::new()));
    let (list, sink, fetch_session) = (chairs.clone(), hub.clone(), session.clone());
    let alive = session
        .liveliness()
        .declare_subscriber(keys::alive_wildcard())
        .history(true)
        .callback(move |s| {
            let Ok((chair, _)) = parse_key(s.key_expr().as_str()) else {
                return;
            };
            let appeared = {
                let Ok(mut set) = list.lock() else { return };
                let changed = match s.kind() {
                    SampleKind::Put => set.insert(chair.to_string()),
                    SampleKind::Delete => set.remove(chair.as_str()),
                };
                if changed {
                    let names: Vec<&String> = set.iter().collect();
                    let json = serde_json::json!({"type": "chairs", "chairs": names}).to_string();
                    sink.put("chairs", Frame::Text(json));
                }
                changed && s.kind() == SampleKind::Put
            };
            if appeared {
                // Ask for what it published before we listened: its map and plan.
                let (session, hub) = (fetch_session.clone(), sink.clone());
                tokio::spawn(async move {
                    for topic in [Topic::Grid, Topic::PlanGlobal] {
                        fetch_latest(&session, &hub, &keys::key(&chair, &topic)).await;
                    }
                });
            }
        })
        .await?;
    Ok(Bridge {
        _samples: samples,
        _alive: alive,
    })
}

async fn fetch_latest(session: &Session, hub: &Hub, key: &str) {
    let Ok(replies) = session.get(key).await else {
        return;
    };
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            let bytes = sample.payload().to_bytes();
            if let Some((slot, frame, _)) = frame_of(sample.key_expr().as_str(), &bytes) {
                hub.put(&slot, frame);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    #[test]
    fn a_map_goes_to_browsers_compressed_and_inflates_to_the_sample() {
        let mut grid = conav_protocol::OccupancyGrid::new(0.05, 2000, 1000, [0.0, 0.0, 0.0]);
        for (i, c) in grid.cells.iter_mut().enumerate() {
            *c = if i % 2000 < 4 { 100 } else { 0 };
        }
        let payload = conav_protocol::encode_grid(&grid);
        let (slot, frame, _) = frame_of("conav/nav/map/grid", &payload).expect("a frame");
        assert_eq!(slot, "nav/map/grid");
        let Frame::Binary(b) = frame else {
            panic!("a binary frame")
        };
        assert_eq!(b[0], 2);
        let n = usize::from(u16::from_le_bytes([b[1], b[2]]));
        assert_eq!(&b[3..3 + n], b"nav/map/grid");
        assert!(
            b.len() < payload.len() / 50,
            "{} of {} bytes",
            b.len(),
            payload.len()
        );
        let mut inflated = Vec::new();
        flate2::read::ZlibDecoder::new(&b[3 + n..])
            .read_to_end(&mut inflated)
            .expect("zlib");
        assert_eq!(inflated, payload);
        // The cloud is not compressed.
        let (_, frame, _) = frame_of("conav/nav/sensor/cloud", &[1, 2, 3]).expect("a frame");
        assert!(matches!(frame, Frame::Binary(b) if b[0] == 1));
    }
}
