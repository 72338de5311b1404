//! The Zenoh side of the bridge: every chair's samples into the hub, commands out.
//!
//! JSON messages become text frames `{"type": "sample", "chair", "topic", "payload"}`;
//! the cloud and the depth image become binary frames: one byte 1, a u16 (LE) length, the
//! UTF-8 `<chair>/<topic>`, then the payload as published. The map goes the same way but
//! with a byte 2 and its payload zlib-compressed (a building's 13 MB grid is mostly runs
//! of one value: tens of kilobytes), compressed once as it comes and sent so to every page.
//! A map of the same size and place as the chair's one before goes, to a page that has
//! that one, as the window of cells that changed ([`MapWindows`]); a map that did not
//! change at all is not sent again. Events go into the hub's history;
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

/// The magic of a map window's payload (conav.grid-window.v1): "CNGW", then u16 version 1,
/// u16 0, f64 the new map's stamp, u32 x0, u32 y0, u32 width, u32 height (cells, from the
/// map's bottom-left corner), then width × height cells row by row from row y0 up.
pub const WINDOW_MAGIC: [u8; 4] = *b"CNGW";
const WINDOW_HEADER_BYTES: usize = 32;

/// The map each chair sent last, to send the next one as the window that changed.
#[derive(Default)]
pub struct MapWindows {
    last: std::collections::HashMap<String, conav_protocol::OccupancyGrid>,
}

impl MapWindows {
    /// The frames for `chair`'s new map `payload`: the whole map (compressed) and, when the
    /// map before had its size and place, the window of cells that changed; None when
    /// nothing changed (or the payload is not a map: it goes whole, as published).
    pub fn frames(&mut self, chair: &ChairId, payload: &[u8]) -> Option<(Frame, Option<Frame>)> {
        let Ok(grid) = conav_protocol::decode_grid(payload) else {
            return Some((deflated_frame(chair, &Topic::Grid, payload), None));
        };
        let window = self.last.get(chair.as_str()).and_then(|before| {
            let same = (
                before.width,
                before.height,
                before.resolution_m,
                before.origin,
            ) == (grid.width, grid.height, grid.resolution_m, grid.origin);
            same.then(|| changed(before, &grid))
        });
        let Some(window) = window else {
            self.last.insert(chair.to_string(), grid);
            return Some((deflated_frame(chair, &Topic::Grid, payload), None));
        };
        let [x0, y0, x1, y1] = window?; // None: nothing changed
        let (w, h) = (x1 - x0, y1 - y0);
        let mut out = Vec::with_capacity(WINDOW_HEADER_BYTES + (w * h) as usize);
        out.extend_from_slice(&WINDOW_MAGIC);
        out.extend_from_slice(&1u16.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        out.extend_from_slice(&grid.stamp.to_le_bytes());
        for v in [x0, y0, w, h] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for y in y0..y1 {
            let row = (y * grid.width) as usize;
            out.extend_from_slice(&grid.cells[row + x0 as usize..row + x1 as usize]);
        }
        let delta = deflated_frame(chair, &Topic::Grid, &out);
        self.last.insert(chair.to_string(), grid);
        Some((deflated_frame(chair, &Topic::Grid, payload), Some(delta)))
    }
}

/// The cells where `a` and `b` (of one size) differ, as [x0, y0, x1, y1) or None.
fn changed(
    a: &conav_protocol::OccupancyGrid,
    b: &conav_protocol::OccupancyGrid,
) -> Option<[u32; 4]> {
    let w = b.width as usize;
    let mut bounds: Option<[u32; 4]> = None;
    for (y, (ra, rb)) in a
        .cells
        .chunks(w.max(1))
        .zip(b.cells.chunks(w.max(1)))
        .enumerate()
    {
        if ra == rb {
            continue;
        }
        let first = ra.iter().zip(rb).position(|(p, q)| p != q).unwrap_or(0) as u32;
        let last = ra.iter().zip(rb).rposition(|(p, q)| p != q).unwrap_or(0) as u32;
        let y = y as u32;
        bounds = Some(match bounds {
            None => [first, y, last + 1, y + 1],
            Some([x0, y0, x1, _]) => [x0.min(first), y0, x1.max(last + 1), y + 1],
        });
    }
    bounds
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
    let windows = Arc::new(Mutex::new(MapWindows::default()));
    let maps = windows.clone();
    let samples = session
        .declare_subscriber("conav/**")
        .callback(move |s| {
            let bytes = s.payload().to_bytes();
            log_trip(&trips, s.key_expr().as_str(), &bytes);
            if put_map(&sink, &maps, s.key_expr().as_str(), &bytes) {
                return;
            }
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
                let maps = windows.clone();
                tokio::spawn(async move {
                    for topic in [Topic::Grid, Topic::PlanGlobal] {
                        fetch_latest(&session, &hub, &maps, &keys::key(&chair, &topic)).await;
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

async fn fetch_latest(session: &Session, hub: &Hub, maps: &Mutex<MapWindows>, key: &str) {
    let Ok(replies) = session.get(key).await else {
        return;
    };
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            let bytes = sample.payload().to_bytes();
            let key = sample.key_expr().as_str();
            if put_map(hub, maps, key, &bytes) {
                continue;
            }
            if let Some((slot, frame, _)) = frame_of(key, &bytes) {
                hub.put(&slot, frame);
            }
        }
    }
}

/// Puts a map sample into `hub` (whole, and as the window that changed; not at all when
/// nothing did); false when `key` is not a map's.
fn put_map(hub: &Hub, maps: &Mutex<MapWindows>, key: &str, payload: &[u8]) -> bool {
    let Ok((chair, Topic::Grid)) = parse_key(key) else {
        return false;
    };
    let Ok(mut maps) = maps.lock() else {
        return true;
    };
    if let Some((whole, window)) = maps.frames(&chair, payload) {
        hub.put_with_delta(&format!("{chair}/{}", Topic::Grid.suffix()), whole, window);
    }
    true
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
        // The same map again is not sent; one with a board on it, as the window it changed.
        let mut maps = MapWindows::default();
        let chair = ChairId::new("nav").unwrap();
        assert!(matches!(maps.frames(&chair, &payload), Some((_, None))));
        assert!(maps.frames(&chair, &payload).is_none());
        for x in 100..120 {
            grid.cells[300 * 2000 + x] = 100;
        }
        grid.cells[310 * 2000 + 130] = 100;
        grid.stamp = 2.0;
        let (_, window) = maps
            .frames(&chair, &conav_protocol::encode_grid(&grid))
            .unwrap();
        let Some(Frame::Binary(b)) = window else {
            panic!("a window")
        };
        let mut w = Vec::new();
        flate2::read::ZlibDecoder::new(&b[3 + n..])
            .read_to_end(&mut w)
            .expect("zlib");
        assert_eq!(&w[..4], b"CNGW");
        assert_eq!(f64::from_le_bytes(w[8..16].try_into().unwrap()), 2.0);
        let word = |at: usize| u32::from_le_bytes(w[at..at + 4].try_into().unwrap());
        assert_eq!([word(16), word(20), word(24), word(28)], [100, 300, 31, 11]);
        assert_eq!(w.len(), 32 + 31 * 11);
        assert_eq!(w[32 + 10 * 31 + 30], 100, "the last changed cell");
        // The cloud is not compressed.
        let (_, frame, _) = frame_of("conav/nav/sensor/cloud", &[1, 2, 3]).expect("a frame");
        assert!(matches!(frame, Frame::Binary(b) if b[0] == 1));
    }
}
