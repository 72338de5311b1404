//! `conav echo`: one JSON line per sample, for a developer's terminal or a script.

use anyhow::Result;
use clap::Args;
use conav_bus::{open_session, zenoh_error};
use conav_protocol::{describe, parse_key};
use serde_json::{json, Value};
use tokio::time::sleep_until;
use zenoh::sample::Sample;

use super::{client_options, deadline, key_expr, ClientArgs};

#[derive(Args)]
pub struct EchoArgs {
    /// Key expression, e.g. conav/chair1/state/odom or conav/chair1/**.
    keyexpr: String,
    #[command(flatten)]
    zenoh: ClientArgs,
    /// Exit after this many samples.
    #[arg(long, value_name = "N")]
    count: Option<u64>,
    /// Exit after this many seconds.
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
}

/// The JSON line for one sample: CoNav payloads checked and shown, binary ones summarised.
pub fn sample_line(sample: &Sample) -> Value {
    let key = sample.key_expr().as_str();
    let bytes = sample.payload().to_bytes();
    let payload = match parse_key(key) {
        Ok((_, topic)) => describe(&topic, &bytes)
            .unwrap_or_else(|e| json!({"error": e.to_string(), "bytes": bytes.len()})),
        Err(_) => serde_json::from_slice::<Value>(&bytes)
            .unwrap_or_else(|_| json!({"bytes": bytes.len()})),
    };
    json!({
        "key": key,
        "timestamp": sample.timestamp().map(ToString::to_string),
        "encoding": sample.encoding().to_string(),
        "payload": payload,
    })
}

/// Writes one line to stdout; false when the reader has gone (`conav echo … | head -1`):
/// the end of the output, as for any Unix tool, not an error.
fn print_line(line: &Value) -> Result<bool> {
    use std::io::Write;
    let mut out = std::io::stdout();
    match writeln!(out, "{line}").and_then(|()| out.flush()) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(anyhow::anyhow!("cannot write to stdout: {e}")),
    }
}

pub async fn run(args: EchoArgs) -> Result<()> {
    let keyexpr = key_expr(&args.keyexpr)?;
    let until = deadline(args.duration)?;
    let session = open_session(&client_options(&args.zenoh)).await?;
    let subscriber = session.declare_subscriber(keyexpr).await.map_err(|e| {
        anyhow::anyhow!("cannot subscribe to {}: {}", args.keyexpr, zenoh_error(&e))
    })?;
    let mut seen: u64 = 0;
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    loop {
        if args.count.is_some_and(|n| seen >= n) {
            break;
        }
        let timeout = async {
            match until {
                Some(t) => sleep_until(t).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            sample = subscriber.recv_async() => {
                let sample = sample.map_err(|e| anyhow::anyhow!("the Zenoh session closed: {}", zenoh_error(&e)))?;
                if !print_line(&sample_line(&sample))? {
                    break;
                }
                seen += 1;
            }
            _ = timeout => break,
            _ = &mut ctrl_c => break,
        }
    }
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {}", zenoh_error(&e)))?;
    Ok(())
}
