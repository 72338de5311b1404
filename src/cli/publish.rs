//! `conav pub`: publish a message by hand, e.g. drive the chair with a joystick message.

use std::time::Duration;

use anyhow::{bail, Result};
use clap::Args;
use conav_bus::{open_session, zenoh_error};
use conav_protocol::{describe, encoding_for, parse_key};
use tokio::time::{sleep, Instant};
use tracing::warn;
use zenoh::bytes::Encoding;

use super::{client_options, deadline, key_expr, positive, ClientArgs};

#[derive(Args)]
pub struct PubArgs {
    /// The key, e.g. conav/chair1/cmd/joy.
    keyexpr: String,
    /// The message, e.g. '{"forward": 0.5, "turn": 0}'.
    json: String,
    /// Publish repeatedly at this rate until stopped (Hz).
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// With --rate: stop after this many messages.
    #[arg(long, value_name = "N")]
    count: Option<u64>,
    /// With --rate: stop after this many seconds.
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
    #[command(flatten)]
    zenoh: ClientArgs,
}

/// How long to wait for a subscriber before publishing a one-off message anyway.
const MATCH_WAIT: Duration = Duration::from_secs(2);

pub async fn run(args: PubArgs) -> Result<()> {
    let keyexpr = key_expr(&args.keyexpr)?;
    if keyexpr.as_str().contains(['*', '$']) {
        bail!(
            "{}: publish on a concrete key, not a wildcard",
            args.keyexpr
        );
    }
    // Check the message the way the robot will read it, before it leaves.
    let encoding = match parse_key(&args.keyexpr) {
        Ok((_, topic)) => {
            describe(&topic, args.json.as_bytes())
                .map_err(|e| anyhow::anyhow!("{}: {e}", args.keyexpr))?;
            encoding_for(&topic).unwrap_or_else(|| "application/json".into())
        }
        Err(_) => {
            serde_json::from_str::<serde_json::Value>(&args.json)
                .map_err(|e| anyhow::anyhow!("the message is not valid JSON: {e}"))?;
            "application/json".into()
        }
    };
    let rate = args.rate.map(|r| positive("--rate", r)).transpose()?;
    let until = deadline(args.duration)?;
    let session = open_session(&client_options(&args.zenoh)).await?;
    let publisher = session
        .declare_publisher(keyexpr)
        .encoding(Encoding::from(encoding))
        .await
        .map_err(|e| anyhow::anyhow!("cannot publish on {}: {}", args.keyexpr, zenoh_error(&e)))?;

    // Give routing a moment to find the subscriber, so a one-off message is not lost.
    let waited = Instant::now();
    while waited.elapsed() < MATCH_WAIT {
        if publisher
            .matching_status()
            .await
            .is_ok_and(|m| m.matching())
        {
            break;
        }
        sleep(Duration::from_millis(20)).await;
    }
    if !publisher
        .matching_status()
        .await
        .is_ok_and(|m| m.matching())
    {
        warn!(key = %args.keyexpr, "nobody subscribes to this key yet; publishing anyway");
    }

    let put = || async {
        publisher
            .put(args.json.clone().into_bytes())
            .await
            .map_err(|e| anyhow::anyhow!("publishing on {}: {}", args.keyexpr, zenoh_error(&e)))
    };
    match rate {
        None => put().await?,
        Some(hz) => {
            let period = Duration::from_secs_f64(1.0 / hz);
            let start = Instant::now();
            let ctrl_c = tokio::signal::ctrl_c();
            tokio::pin!(ctrl_c);
            let mut sent: u64 = 0;
            loop {
                if args.count.is_some_and(|n| sent >= n)
                    || until.is_some_and(|t| Instant::now() >= t)
                {
                    break;
                }
                put().await?;
                sent += 1;
                tokio::select! {
                    _ = tokio::time::sleep_until(start + period * u32::try_from(sent).unwrap_or(u32::MAX)) => {}
                    _ = &mut ctrl_c => break,
                }
            }
        }
    }
    drop(publisher);
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {}", zenoh_error(&e)))?;
    Ok(())
}
