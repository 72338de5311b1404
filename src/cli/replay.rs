//! `conav replay`: step a fresh node through a recorded run and check that it reproduces
//! every output, bit for bit (`--verify`, and always for a `.cycles` file); or publish an
//! MCAP recording's samples on Zenoh again, at their pace, for the UI to show as if the
//! chair were live.

use std::collections::{BTreeSet, HashMap};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Args;
use conav_bus::{open_session, zenoh_error};
use conav_protocol::{key, parse_key, ChairId, Topic};
use conav_robot::record::Recording;
use tokio::time::{sleep_until, Instant};
use zenoh::bytes::Encoding;

use super::{positive, start_ui, HttpArgs, PeerArgs};
use crate::mcap_log::{self, Entry};

#[derive(Args)]
pub struct ReplayArgs {
    /// A recording: an MCAP file (`conav record`, `conav sim --record FILE.mcap`) or a
    /// cycle file (`conav sim --record FILE.cycles`).
    #[arg(value_name = "FILE")]
    file: std::path::PathBuf,
    /// Re-run the node on the recorded cycle inputs and report whether every output
    /// matched bit for bit (instead of publishing).
    #[arg(long)]
    verify: bool,
    /// Recorded seconds per wall-clock second.
    #[arg(long, default_value_t = 1.0, value_name = "FACTOR")]
    speed: f64,
    /// Start again from the beginning at the end (after half a second), until stopped.
    #[arg(long = "loop")]
    repeat: bool,
    #[command(flatten)]
    zenoh: PeerArgs,
    /// Publish without serving the web UI.
    #[arg(long)]
    headless: bool,
    #[command(flatten)]
    http: HttpArgs,
}

fn is_mcap(path: &std::path::Path) -> bool {
    std::fs::File::open(path)
        .and_then(|mut f| {
            let mut magic = [0u8; 8];
            std::io::Read::read_exact(&mut f, &mut magic).map(|()| magic)
        })
        .is_ok_and(|m| m.as_slice() == mcap::MAGIC)
}

pub async fn run(args: ReplayArgs) -> Result<()> {
    let shown = args.file.display().to_string();
    if !is_mcap(&args.file) {
        let file = std::fs::File::open(&args.file)
            .with_context(|| format!("{shown}: cannot open the recording"))?;
        let rec =
            Recording::read_from(std::io::BufReader::new(file)).with_context(|| shown.clone())?;
        return verify(&shown, &rec);
    }
    let back = mcap_log::read(&args.file)?;
    if let Some(damage) = &back.damage {
        eprintln!("conav replay: {shown}: the file ends early, {damage}; using what came before");
    }
    if args.verify {
        let rec = back
            .recording()
            .with_context(|| shown.clone())?
            .with_context(|| {
                format!("{shown}: it holds no cycle inputs to verify (record with `conav sim --record FILE.mcap`)")
            })?;
        return verify(&shown, &rec);
    }
    publish(&shown, &back.entries, &args).await
}

fn verify(shown: &str, rec: &Recording) -> Result<()> {
    let span_s = match (rec.cycles.first(), rec.cycles.last()) {
        (Some(a), Some(b)) => b.now - a.now,
        _ => 0.0,
    };
    let what = format!(
        "{} cycles ({span_s:.1} s) of chair {}, {}",
        rec.cycles.len(),
        rec.header.chair,
        rec.header.source
    );
    if rec.outputs.is_empty() {
        rec.replay().with_context(|| shown.to_owned())?;
        println!("conav replay: {shown}: replayed {what}; it holds no outputs to compare");
        return Ok(());
    }
    match rec.verify().with_context(|| shown.to_owned())? {
        None => {
            println!("conav replay: {shown}: replayed {what}: every output reproduced");
            Ok(())
        }
        Some(d) => bail!(
            "{shown}: the replay differs from the recorded run from cycle {} (t = {:.2} s) on",
            d.cycle,
            d.stamp
        ),
    }
}

/// What a replay publishes: a chair's state, sensors, map, plans and events, never a
/// command (a recorded joystick must not drive a chair of the same id).
fn republished(e: &Entry) -> Option<ChairId> {
    if e.source != "zenoh" {
        return None;
    }
    let (chair, topic) = parse_key(&e.topic).ok()?;
    (!topic.is_command() && topic != Topic::Alive).then_some(chair)
}

/// The latest map and plan replayed, by key: payload and encoding.
type Latest = HashMap<String, (Vec<u8>, String)>;

async fn publish(shown: &str, entries: &[Entry], args: &ReplayArgs) -> Result<()> {
    let speed = positive("--speed", args.speed)?;
    let samples: Vec<(&Entry, ChairId)> = entries
        .iter()
        .filter_map(|e| republished(e).map(|c| (e, c)))
        .collect();
    let Some((first, _)) = samples.first() else {
        bail!("{shown}: it holds no chair samples to publish");
    };
    let t0 = first.log_ns;
    let chairs: BTreeSet<ChairId> = samples.iter().map(|(_, c)| c.clone()).collect();
    let session = open_session(&args.zenoh.options()).await?;
    // A replay under a live chair's id would mix with it: refuse, as a second robot does.
    let mut tokens = Vec::new();
    for chair in &chairs {
        let alive = key(chair, &Topic::Alive);
        if let Ok(replies) = session.liveliness().get(alive.clone()).await {
            if replies.recv_async().await.is_ok_and(|r| r.result().is_ok()) {
                bail!("chair {chair} is alive on the network: a replay of it would mix with the live chair");
            }
        }
        let token = session
            .liveliness()
            .declare_token(alive.clone())
            .await
            .map_err(|e| anyhow::anyhow!("cannot declare {alive}: {}", zenoh_error(&e)))?;
        tokens.push(token);
    }
    // A UI that joins late asks for the map and the plan: answer with the latest replayed.
    let latest: Arc<Mutex<Latest>> = Arc::default();
    let answers = latest.clone();
    let _queryable = session
        .declare_queryable("conav/**")
        .callback(move |query| {
            let Ok(held) = answers.lock() else { return };
            for (k, (bytes, encoding)) in held.iter() {
                let Ok(ke) = zenoh::key_expr::KeyExpr::try_from(k.as_str()) else {
                    continue;
                };
                if query.key_expr().intersects(&ke) {
                    let _ = zenoh::Wait::wait(
                        query
                            .reply(ke.clone(), bytes.clone())
                            .encoding(Encoding::from(encoding.clone())),
                    );
                }
            }
        })
        .await
        .map_err(|e| {
            anyhow::anyhow!("cannot declare the replay's queryable: {}", zenoh_error(&e))
        })?;
    let ui = if args.headless {
        None
    } else {
        Some(start_ui(session.clone(), &args.http).await?)
    };
    let names: Vec<String> = chairs.iter().map(ToString::to_string).collect();
    let span_s = (samples.last().map_or(t0, |(e, _)| e.log_ns) - t0) as f64 * 1e-9;
    println!(
        "conav replay: {shown}: {} sample(s) of chair(s) {} over {span_s:.1} s, listening on {}",
        samples.len(),
        names.join(", "),
        conav_bus::locators(&session).await.join(" ")
    );
    if let Some(ui) = &ui {
        super::print_urls(ui, &args.http)?;
    }
    let shutdown = super::wait_for_shutdown();
    tokio::pin!(shutdown);
    let mut rounds = 0u64;
    'replay: loop {
        let start = Instant::now();
        for (e, _) in &samples {
            let due = Duration::from_secs_f64((e.log_ns.saturating_sub(t0)) as f64 * 1e-9 / speed);
            tokio::select! {
                _ = sleep_until(start + due) => {}
                _ = &mut shutdown => break 'replay,
            }
            if let Ok((_, Topic::Grid | Topic::PlanGlobal)) = parse_key(&e.topic) {
                if let Ok(mut held) = latest.lock() {
                    held.insert(e.topic.clone(), (e.data.clone(), e.encoding.clone()));
                }
            }
            session
                .put(e.topic.as_str(), e.data.clone())
                .encoding(Encoding::from(e.encoding.clone()))
                .await
                .map_err(|err| {
                    anyhow::anyhow!("cannot publish on {}: {}", e.topic, zenoh_error(&err))
                })?;
        }
        rounds += 1;
        if !args.repeat {
            break;
        }
        // A pause between rounds, which a screen shows as the chair standing still.
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(500)) => {}
            _ = &mut shutdown => break 'replay,
        }
    }
    println!("conav replay: {shown}: published {rounds} time(s) through");
    if let Some(ui) = ui {
        ui.abort();
    }
    drop(tokens);
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {}", zenoh_error(&e)))
}
