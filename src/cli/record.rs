//! `conav record`: Zenoh samples to an MCAP file, one channel per key (see `mcap_log`).

use anyhow::{Context, Result};
use clap::Args;
use conav_bus::{open_session, zenoh_error};
use tokio::sync::mpsc;
use tokio::time::sleep_until;

use super::{client_options, deadline, key_expr, ClientArgs};
use crate::mcap_log::{now_ns, McapLog, FLUSH_EVERY};

/// Samples waiting for the disk; beyond this they are dropped, and counted.
const QUEUE: usize = 16_384;

#[derive(Args)]
pub struct RecordArgs {
    /// Key expressions to record (default conav/**). Give ones that do not overlap: a
    /// sample matching two is recorded twice.
    #[arg(value_name = "KEYEXPR")]
    keyexpr: Vec<String>,
    #[command(flatten)]
    zenoh: ClientArgs,
    /// The MCAP file to write.
    #[arg(long, value_name = "FILE.mcap")]
    out: std::path::PathBuf,
    /// Also write each cloud as a `foxglove.PointCloud` on `<key>/foxglove`, for Foxglove
    /// Studio's 3D panel (a third more than the clouds take already).
    #[arg(long)]
    foxglove_clouds: bool,
    /// Stop after this many seconds (otherwise at Ctrl-C or SIGTERM).
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
}

pub async fn run(args: RecordArgs) -> Result<()> {
    let keys = if args.keyexpr.is_empty() {
        vec!["conav/**".to_owned()]
    } else {
        args.keyexpr.clone()
    };
    let exprs = keys
        .iter()
        .map(|k| key_expr(k))
        .collect::<Result<Vec<_>>>()?;
    let until = deadline(args.duration)?;
    let mut log = McapLog::create(&args.out, args.foxglove_clouds)?;
    let session = open_session(&client_options(&args.zenoh)).await?;
    let (tx, mut rx) = mpsc::channel::<(zenoh::sample::Sample, u64)>(QUEUE);
    let dropped = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut subscribers = Vec::new();
    for (text, expr) in keys.iter().zip(exprs) {
        let (tx, dropped) = (tx.clone(), dropped.clone());
        let sub = session
            .declare_subscriber(expr)
            .callback(move |s| {
                if tx.try_send((s, now_ns())).is_err() {
                    dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
            })
            .await
            .map_err(|e| anyhow::anyhow!("cannot subscribe to {text}: {}", zenoh_error(&e)))?;
        subscribers.push(sub);
    }
    drop(tx);
    eprintln!(
        "conav record: recording {} to {}",
        keys.join(" "),
        args.out.display()
    );
    let shutdown = super::wait_for_shutdown();
    tokio::pin!(shutdown);
    let mut flush = tokio::time::interval(FLUSH_EVERY);
    loop {
        let timeout = async {
            match until {
                Some(t) => sleep_until(t).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            got = rx.recv() => {
                let Some((s, at)) = got else { break };
                log.zenoh_sample(&s, at)?;
            }
            _ = flush.tick() => log.maybe_flush()?,
            _ = timeout => break,
            _ = &mut shutdown => break,
        }
    }
    drop(subscribers);
    // What arrived before the end is kept.
    while let Ok((s, at)) = rx.try_recv() {
        log.zenoh_sample(&s, at)?;
    }
    let written = log
        .finish()
        .with_context(|| format!("--out {}", args.out.display()))?;
    let lost = dropped.load(std::sync::atomic::Ordering::Relaxed);
    println!(
        "conav record: {}: {written} message(s){}",
        args.out.display(),
        if lost > 0 {
            format!(", {lost} sample(s) dropped: the disk did not keep up")
        } else {
            String::new()
        }
    );
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {}", zenoh_error(&e)))
}
