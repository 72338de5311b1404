//! `conav record`: Zenoh samples to an MCAP file, one channel per key (see `mcap_log`), or
//! with `--ros2` the chair's ROS 2 topics as a ROS 2 bag.

use anyhow::{Context, Result};
use clap::Args;
use conav_bus::{open_session, zenoh_error};
use conav_protocol::ros2::{Attachment, RosTopic};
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
    /// Record the chair's ROS 2 topics instead (a chair run with --ros2-domain): a ROS 2
    /// bag, MCAP's `ros2` profile with `ros2msg` schemas and CDR messages, that `ros2 bag
    /// play` and Foxglove open. The domain and namespace are the chair's (domain 0 unless
    /// --ros2-domain says).
    #[arg(long, conflicts_with_all = ["keyexpr", "foxglove_clouds"])]
    ros2: bool,
    #[command(flatten)]
    ros2_graph: super::Ros2Args,
    /// Stop after this many seconds (otherwise at Ctrl-C or SIGTERM).
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
}

pub async fn run(args: RecordArgs) -> Result<()> {
    // With --ros2, each of the chair's ROS 2 topics by its data key; else the key expressions.
    let ros2_topics: Vec<RosTopic> = if args.ros2 {
        let ns = args.ros2_graph.namespace();
        conav_protocol::ros2::PUBLISHED
            .iter()
            .map(|(name, ty, qos)| RosTopic::new(ns, name, *ty, *qos))
            .collect()
    } else {
        Vec::new()
    };
    let keys = if args.ros2 {
        let domain = args.ros2_graph.domain().unwrap_or(0);
        ros2_topics.iter().map(|t| t.key(domain)).collect()
    } else if args.keyexpr.is_empty() {
        vec!["conav/**".to_owned()]
    } else {
        args.keyexpr.clone()
    };
    let exprs = keys
        .iter()
        .map(|k| key_expr(k))
        .collect::<Result<Vec<_>>>()?;
    let until = deadline(args.duration)?;
    let mut log = if args.ros2 {
        McapLog::create_ros2(&args.out)?
    } else {
        McapLog::create(&args.out, args.foxglove_clouds)?
    };
    let session = open_session(&client_options(&args.zenoh)).await?;
    // Each sample with its log time and, for a ROS 2 topic, which one.
    let (tx, mut rx) = mpsc::channel::<(zenoh::sample::Sample, u64, Option<usize>)>(QUEUE);
    let dropped = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut subscribers = Vec::new();
    for (i, (text, expr)) in keys.iter().zip(exprs).enumerate() {
        let (tx, dropped) = (tx.clone(), dropped.clone());
        let ros2 = args.ros2.then_some(i);
        let sub = session
            .declare_subscriber(expr)
            .callback(move |s| {
                if tx.try_send((s, now_ns(), ros2)).is_err() {
                    dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
            })
            .await
            .map_err(|e| anyhow::anyhow!("cannot subscribe to {text}: {}", zenoh_error(&e)))?;
        subscribers.push(sub);
    }
    drop(tx);
    // A transient-local topic's last sample (the map, the static transforms) was published
    // before this recorder joined: its cache is asked, as a late ROS 2 subscriber asks it.
    for (i, topic) in ros2_topics.iter().enumerate() {
        if !topic.qos.transient_local {
            continue;
        }
        let selector = format!("{}/@adv/**", keys[i]);
        let replies = session
            .get(selector.as_str())
            .accept_replies(zenoh::query::ReplyKeyExpr::Any)
            .await
            .map_err(|e| anyhow::anyhow!("cannot ask {selector}: {}", zenoh_error(&e)))?;
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.into_result() {
                keep(&mut log, &ros2_topics, &sample, now_ns(), Some(i))?;
            }
        }
    }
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
                let Some((s, at, ros2)) = got else { break };
                keep(&mut log, &ros2_topics, &s, at, ros2)?;
            }
            _ = flush.tick() => log.maybe_flush()?,
            _ = timeout => break,
            _ = &mut shutdown => break,
        }
    }
    drop(subscribers);
    // What arrived before the end is kept.
    while let Ok((s, at, ros2)) = rx.try_recv() {
        keep(&mut log, &ros2_topics, &s, at, ros2)?;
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

/// Writes one sample: as its ROS 2 topic's CDR message (published when its rmw_zenoh
/// attachment says), or as the Zenoh sample it is.
fn keep(
    log: &mut McapLog,
    ros2_topics: &[RosTopic],
    s: &zenoh::sample::Sample,
    at: u64,
    ros2: Option<usize>,
) -> Result<()> {
    match ros2.and_then(|i| ros2_topics.get(i)) {
        Some(topic) => {
            let published = s
                .attachment()
                .and_then(|a| Attachment::decode(&a.to_bytes()).ok())
                .and_then(|a| u64::try_from(a.source_time_ns).ok());
            log.ros2_message(topic, &s.payload().to_bytes(), (at, published))
        }
        None => log.zenoh_sample(s, at),
    }
}
