//! One browser's WebSocket: frames out as they change, commands in after checks.
//!
//! Out: a hello with the role, every changed slot of the hub (latest only), events, and a
//! heartbeat every 250 ms so the page notices a dead link within a second. Clouds (about
//! 0.5 MB each) only to a client that asks with `{"type": "options", "cloud": true}`, so
//! they never crowd out the state on a slow link. In: JSON commands
//! `{"type": "cmd", "chair", "topic": "cmd/joy", "payload": {...}}`, options and pings.
//! A command is checked for form (the robot's own decoder), for the role, and against a
//! rate limit (never an e-stop that engages); a refusal is an error frame (what it echoes
//! is cut at 200 bytes), logged, and the socket stays open. A joystick sample is sent on
//! under the socket's own name (`ui-rider-3`), so the robot knows which device holds the
//! stick. A socket silent past the idle limit is closed. The robot's watchdogs, not a close
//! frame, are what stop the chair when commands cease.

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::ws::{Message, WebSocket};
use conav_protocol::json::duplicate_key;
use conav_protocol::{
    bounded, decode_command, encode, encoding_for, keys, ChairId, Command, Topic, MAX_ECHO_BYTES,
};
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tracing::{info, warn};
use zenoh::bytes::Encoding;
use zenoh::Session;

use crate::auth::Role;
use crate::hub::{Frame, Hub};

/// Commands a client may send per second (burst of the same size).
pub const COMMANDS_PER_S: f64 = 60.0;
const HEARTBEAT: Duration = Duration::from_millis(250);

/// A token bucket.
struct RateLimit {
    tokens: f64,
    at: Instant,
}

impl RateLimit {
    fn allow(&mut self) -> bool {
        let now = Instant::now();
        self.tokens = (self.tokens + now.duration_since(self.at).as_secs_f64() * COMMANDS_PER_S)
            .min(COMMANDS_PER_S);
        self.at = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

fn error_frame(code: u16, message: &str) -> Message {
    let message = bounded(message, MAX_ECHO_BYTES);
    Message::Text(
        json!({"type": "error", "code": code, "message": message})
            .to_string()
            .into(),
    )
}

/// Who is at the other end of a socket.
#[derive(Debug, Clone)]
pub struct Peer {
    pub role: Role,
    /// The name its joystick samples carry to the robot.
    pub source: String,
    /// Closed after this long without a frame from it.
    pub idle: Duration,
}

/// What a client asked for: the heavy binary streams are sent only on request.
#[derive(Debug, Default)]
struct Options {
    cloud: bool,
    depth: bool,
}

impl Options {
    /// True when the client gets `frame`: anything but a cloud or a depth image it did not
    /// ask for.
    fn wants(&self, frame: &Frame) -> bool {
        let Frame::Binary(b) = frame else { return true };
        let n = b
            .get(1..3)
            .map_or(0, |l| usize::from(u16::from_le_bytes([l[0], l[1]])));
        match b.get(3..3 + n) {
            Some(name) if name.ends_with(b"/sensor/cloud") => self.cloud,
            Some(name) if name.ends_with(b"/sensor/depth") => self.depth,
            _ => true,
        }
    }
}

/// Checks and publishes one client frame; Err is the error frame to send back.
async fn handle_text(
    session: &Session,
    peer: &Peer,
    text: &str,
    limit: &mut RateLimit,
    options: &mut Options,
) -> Result<Option<Message>, Message> {
    let role = peer.role;
    let v: Value =
        serde_json::from_str(text).map_err(|e| error_frame(400, &format!("not JSON: {e}")))?;
    // The parsed value keeps only the last of a key given twice: refuse such a frame whole,
    // so `{"engaged": true, "engaged": false}` can never pass as a release.
    if let Some(field) = duplicate_key(text.as_bytes()) {
        return Err(error_frame(400, &format!("field `{field}` given twice")));
    }
    match v.get("type").and_then(Value::as_str) {
        Some("ping") => {
            return Ok(Some(Message::Text(
                json!({"type": "pong"}).to_string().into(),
            )))
        }
        Some("options") => {
            let flag = |name: &str| v.get(name).and_then(Value::as_bool).unwrap_or(false);
            options.cloud = flag("cloud");
            options.depth = flag("depth");
            return Ok(None);
        }
        Some("cmd") => {}
        other => {
            return Err(error_frame(
                400,
                &format!("unknown frame type {other:?}: expected \"cmd\", \"options\" or \"ping\""),
            ))
        }
    }
    let chair = v
        .get("chair")
        .and_then(Value::as_str)
        .ok_or_else(|| error_frame(400, "field `chair` missing"))?;
    let chair =
        ChairId::new(chair).map_err(|e| error_frame(400, &format!("field `chair`: {e}")))?;
    let suffix = v
        .get("topic")
        .and_then(Value::as_str)
        .ok_or_else(|| error_frame(400, "field `topic` missing"))?;
    let key = format!("{}/{chair}/{suffix}", keys::ROOT);
    let topic = keys::parse_key(&key)
        .map(|(_, t)| t)
        .ok()
        .filter(Topic::is_command)
        .ok_or_else(|| error_frame(400, &format!("field `topic`: {suffix:?} is not a command (cmd/joy, cmd/goal, cmd/mode, cmd/estop, cmd/preferences, cmd/initial_pose, cmd/rider)")))?;
    if !role.may_send(&topic) {
        warn!(%role, %key, "refused: the role may not send this");
        return Err(error_frame(403, &format!("a {role} may not send {suffix}")));
    }
    // Stopping the chair is never rate-limited (the decoder below still checks the frame).
    let engages_estop = topic == Topic::Estop
        && v.get("payload").and_then(|p| p.get("engaged")) == Some(&Value::Bool(true));
    if !engages_estop && !limit.allow() {
        return Err(error_frame(
            429,
            &format!("more than {COMMANDS_PER_S} commands a second"),
        ));
    }
    let payload = v.get("payload").cloned().unwrap_or(Value::Null).to_string();
    let command = decode_command(&topic, payload.as_bytes())
        .map_err(|e| error_frame(400, &format!("{suffix}: {e}")))?;
    let payload = match command {
        Command::Joy(mut joy) => {
            joy.source = Some(peer.source.clone());
            String::from_utf8(encode(&joy)).unwrap_or(payload)
        }
        _ => payload,
    };
    let encoding = encoding_for(&topic).unwrap_or_else(|| "application/json".into());
    session
        .put(key.clone(), payload.into_bytes())
        .encoding(Encoding::from(encoding))
        // Commands skip the transport's batching: a joystick message should not wait.
        .express(true)
        .await
        .map_err(|e| error_frame(503, &format!("could not publish on {key}: {e}")))?;
    Ok(None)
}

fn to_message(frame: Frame) -> Message {
    match frame {
        Frame::Text(t) => Message::Text(t.into()),
        Frame::Binary(b) => Message::Binary(b.into()),
    }
}

/// Serves one WebSocket until it closes or falls silent.
pub async fn serve(socket: WebSocket, peer: Peer, hub: Arc<Hub>, session: Session) {
    let role = peer.role;
    let (mut tx, mut rx) = socket.split();
    let hello = json!({"type": "hello", "role": role.name(),
        "heartbeat_ms": HEARTBEAT.as_millis() as u64, "source": peer.source});
    if tx
        .send(Message::Text(hello.to_string().into()))
        .await
        .is_err()
    {
        return;
    }
    let mut limit = RateLimit {
        tokens: COMMANDS_PER_S,
        at: Instant::now(),
    };
    let mut options = Options::default();
    let mut seen = 0u64;
    let mut heartbeat = tokio::time::interval(HEARTBEAT);
    let started = Instant::now();
    let mut heard = Instant::now();
    info!(%role, source = %peer.source, "browser connected");
    loop {
        // Register for the next change before reading, so no change slips between.
        let changed = hub.notified();
        tokio::pin!(changed);
        changed.as_mut().enable();
        let (frames, next) = hub.since(seen);
        seen = next;
        for f in frames.into_iter().filter(|f| options.wants(f)) {
            if tx.send(to_message(f)).await.is_err() {
                return;
            }
        }
        tokio::select! {
            _ = &mut changed => {}
            _ = heartbeat.tick() => {
                if heard.elapsed() > peer.idle {
                    info!(%role, source = %peer.source, "browser silent: closing its socket");
                    return;
                }
                let beat = json!({"type": "heartbeat", "t": started.elapsed().as_secs_f64()});
                if tx.send(Message::Text(beat.to_string().into())).await.is_err() {
                    return;
                }
            }
            msg = rx.next() => match msg {
                Some(Ok(Message::Text(text))) => {
                    heard = Instant::now();
                    let reply = match handle_text(&session, &peer, text.as_str(), &mut limit, &mut options).await {
                        Ok(r) => r,
                        Err(e) => Some(e),
                    };
                    if let Some(r) = reply {
                        if tx.send(r).await.is_err() {
                            return;
                        }
                    }
                }
                Some(Ok(Message::Binary(_))) => {
                    heard = Instant::now();
                    if tx.send(error_frame(400, "binary frames are not accepted")).await.is_err() {
                        return;
                    }
                }
                Some(Ok(_)) => heard = Instant::now(),
                Some(Err(_)) | None => {
                    info!(%role, "browser disconnected");
                    return;
                }
            },
        }
    }
}
