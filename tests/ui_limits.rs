//! The web server under careless and hostile clients, in-process on loopback with small
//! limits: connections beyond the cap are closed at accept, half-sent requests time out,
//! a role's sockets are capped, a foreign origin is refused, echoes are cut.

use std::time::{Duration, Instant};

use conav_bus::{open_session, SessionOptions};
use conav_ui::{Limits, Role, Tokens, UiServer};
use futures_util::{SinkExt, StreamExt};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

async fn server(limits: Limits) -> (UiServer, zenoh::Session) {
    let session = open_session(&SessionOptions {
        mode: "peer",
        listen: vec!["tcp/127.0.0.1:0".into()],
        connect: Vec::new(),
        scout: false,
        ..SessionOptions::default()
    })
    .await
    .expect("a loopback Zenoh session");
    let tokens = Tokens::generate().unwrap();
    let ui = conav_ui::start_with(
        session.clone(),
        "127.0.0.1:0".parse().unwrap(),
        tokens,
        limits,
    )
    .await
    .expect("the UI server");
    (ui, session)
}

/// True when the peer closes `tcp` within `within`.
async fn closed_within(tcp: &mut TcpStream, within: Duration) -> bool {
    let mut buf = [0u8; 512];
    let deadline = Instant::now() + within;
    loop {
        match tokio::time::timeout_at(deadline.into(), tcp.read(&mut buf)).await {
            Err(_) => return false,
            Ok(Ok(0)) | Ok(Err(_)) => return true,
            Ok(Ok(_)) => {}
        }
    }
}

fn ws_request(
    ui: &UiServer,
    role: Role,
    origin: Option<&str>,
) -> tokio_tungstenite::tungstenite::handshake::client::Request {
    let url = format!("ws://{}/ws?token={}", ui.addr, ui.tokens.token(role));
    let mut req = url.into_client_request().unwrap();
    if let Some(o) = origin {
        req.headers_mut().insert("origin", o.parse().unwrap());
    }
    req
}

#[tokio::test(flavor = "multi_thread")]
async fn connections_past_the_cap_are_closed_and_half_sent_requests_time_out() {
    let (ui, _session) = server(Limits {
        max_connections: 3,
        header_timeout: Duration::from_millis(400),
        ..Limits::default()
    })
    .await;
    // Three clients that send half a request and stop.
    let mut slow = Vec::new();
    for _ in 0..3 {
        let mut tcp = TcpStream::connect(ui.addr).await.unwrap();
        tcp.write_all(b"GET /rider HTTP/1.1\r\nHost: x\r\n")
            .await
            .unwrap();
        slow.push(tcp);
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    // A fourth is closed at once: the server sheds it.
    let mut extra = TcpStream::connect(ui.addr).await.unwrap();
    assert!(
        closed_within(&mut extra, Duration::from_millis(300)).await,
        "the cap held"
    );
    // The half-sent ones are dropped once their headers are late.
    for tcp in &mut slow {
        assert!(
            closed_within(tcp, Duration::from_secs(2)).await,
            "the header timeout held"
        );
    }
    // And the server serves again.
    let mut ok = TcpStream::connect(ui.addr).await.unwrap();
    ok.write_all(b"GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut reply = String::new();
    ok.read_to_string(&mut reply).await.unwrap();
    assert!(reply.starts_with("HTTP/1.1 200"), "{reply}");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_roles_sockets_are_capped_and_a_foreign_origin_is_refused() {
    let (ui, _session) = server(Limits {
        sockets_per_role: [1, 1, 1],
        ..Limits::default()
    })
    .await;
    let own = format!("http://{}", ui.addr);
    let (first, _) = tokio_tungstenite::connect_async(ws_request(&ui, Role::Rider, Some(&own)))
        .await
        .expect("the first rider socket");
    let second = tokio_tungstenite::connect_async(ws_request(&ui, Role::Rider, None)).await;
    let err = second
        .expect_err("a second rider socket is refused")
        .to_string();
    assert!(err.contains("503"), "{err}");
    drop(first);
    let foreign = tokio_tungstenite::connect_async(ws_request(
        &ui,
        Role::Viewer,
        Some("http://evil.example"),
    ))
    .await;
    let err = foreign
        .expect_err("a foreign origin is refused")
        .to_string();
    assert!(err.contains("403"), "{err}");
    // Once the first rider closed, another may open.
    let mut again = None;
    for _ in 0..20 {
        if let Ok((ws, _)) =
            tokio_tungstenite::connect_async(ws_request(&ui, Role::Rider, None)).await
        {
            again = Some(ws);
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(again.is_some(), "the slot was given back");
}

/// The next error frame on `ws`, within 3 s.
async fn next_error<S>(ws: &mut S) -> String
where
    S: StreamExt<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    let deadline = Instant::now() + Duration::from_secs(3);
    loop {
        let msg = tokio::time::timeout_at(deadline.into(), ws.next())
            .await
            .expect("an answer")
            .unwrap()
            .unwrap();
        if let Message::Text(t) = msg {
            if t.contains("\"error\"") {
                return t.to_string();
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn an_error_frame_echoes_at_most_a_little_of_what_it_refuses() {
    let (ui, _session) = server(Limits::default()).await;
    let (mut ws, _) = tokio_tungstenite::connect_async(ws_request(&ui, Role::Rider, None))
        .await
        .unwrap();
    let field = "x".repeat(50_000);
    let frame = format!(
        r#"{{"type": "cmd", "chair": "c1", "topic": "cmd/estop", "payload": {{"engaged": true, "{field}": 1}}}}"#
    );
    ws.send(Message::Text(frame.into())).await.unwrap();
    let t = next_error(&mut ws).await;
    assert!(t.len() < 500, "{} bytes echoed", t.len());
    assert!(t.contains("cut"), "{t}");
    // A key given twice is refused whole, however the payload would read.
    let twice = r#"{"type": "cmd", "chair": "c1", "topic": "cmd/estop", "payload": {"engaged": true, "engaged": false}}"#;
    ws.send(Message::Text(twice.into())).await.unwrap();
    let t = next_error(&mut ws).await;
    assert!(
        t.contains("payload.engaged") && t.contains("given twice"),
        "{t}"
    );
    // A frame larger than any command closes nothing but is not taken either.
    let huge = format!(r#"{{"type": "ping", "pad": "{}"}}"#, "y".repeat(200_000));
    let _ = ws.send(Message::Text(huge.into())).await;
}
