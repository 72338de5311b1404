//! `conav bag info FILE.mcap`: what an MCAP recording holds, topic by topic (a ROS 2 bag
//! from any robot, or one of CoNav's own), with every CDR message checked against the
//! definition its channel's schema carries.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use conav_protocol::ros2::walk::Definitions;

#[derive(Args)]
pub struct BagArgs {
    #[command(subcommand)]
    command: BagCommand,
}

#[derive(Subcommand)]
enum BagCommand {
    /// Topics, types, message counts, rates and sizes; each ROS 2 (CDR) message is walked
    /// through its schema's definition, and one that does not fit is named with its topic,
    /// its place and the field. Exits non-zero when one did not fit or the file is damaged.
    Info {
        /// The MCAP file.
        #[arg(value_name = "FILE.mcap")]
        file: PathBuf,
    },
}

/// A refused message is listed at most this many times per topic.
const LISTED_PER_TOPIC: usize = 3;

#[derive(Default)]
struct Topic {
    ty: String,
    encoding: String,
    messages: u64,
    bytes: u64,
    first_ns: Option<u64>,
    last_ns: u64,
    /// Why its messages are not checked, when they are not.
    unchecked: Option<String>,
    refused: u64,
    listed: Vec<String>,
}

pub fn run(args: &BagArgs) -> Result<()> {
    let BagCommand::Info { file } = &args.command;
    let shown = file.display();
    let bytes = read_mcap(file)?;
    let profile = mcap::read::LinearReader::new_with_options(
        &bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .ok()
    .and_then(|mut records| match records.next() {
        Some(Ok(mcap::records::Record::Header(h))) => Some(h.profile),
        _ => None,
    })
    .unwrap_or_default();
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .with_context(|| format!("{shown}: not an MCAP file"))?;
    let mut topics: BTreeMap<String, Topic> = BTreeMap::new();
    let mut definitions: BTreeMap<u16, Result<Definitions, String>> = BTreeMap::new();
    let mut damage = None;
    for message in stream {
        let m = match message {
            Ok(m) => m,
            Err(e) => {
                damage = Some(e.to_string());
                break;
            }
        };
        let t = topics.entry(m.channel.topic.clone()).or_default();
        if t.messages == 0 {
            t.encoding = m.channel.message_encoding.clone();
            t.ty = m
                .channel
                .schema
                .as_ref()
                .map_or_else(String::new, |s| s.name.clone());
        }
        t.messages += 1;
        t.bytes += m.data.len() as u64;
        t.first_ns.get_or_insert(m.log_time);
        t.last_ns = t.last_ns.max(m.log_time);
        if m.channel.message_encoding != "cdr" {
            t.unchecked = Some(format!(
                "{} messages are not CDR",
                m.channel.message_encoding
            ));
            continue;
        }
        let Some(schema) = m.channel.schema.as_ref() else {
            t.unchecked = Some("no schema".into());
            continue;
        };
        if schema.encoding != "ros2msg" {
            t.unchecked = Some(format!("a {} schema", schema.encoding));
            continue;
        }
        if schema.data.is_empty() {
            t.unchecked = Some(format!(
                "the schema of {} carries no definition",
                schema.name
            ));
            continue;
        }
        let defs = definitions.entry(schema.id).or_insert_with(|| {
            let text = String::from_utf8_lossy(&schema.data);
            Definitions::parse(&schema.name, &text)
        });
        match defs {
            Err(e) => t.unchecked = Some(format!("its definition does not parse: {e}")),
            Ok(defs) => {
                if let Err(e) = defs.check(&m.data) {
                    t.refused += 1;
                    if t.listed.len() < LISTED_PER_TOPIC {
                        t.listed.push(format!(
                            "{} message {} (log time {}): {e}",
                            m.channel.topic,
                            t.messages,
                            seconds(m.log_time)
                        ));
                    }
                }
            }
        }
    }
    let total: u64 = topics.values().map(|t| t.messages).sum();
    let start = topics.values().filter_map(|t| t.first_ns).min();
    let end = topics.values().map(|t| t.last_ns).max();
    let span_s = match (start, end) {
        (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
        _ => 0.0,
    };
    println!(
        "{shown}: profile {}, {total} messages on {} topics over {span_s:.1} s",
        if profile.is_empty() {
            "(none)"
        } else {
            &profile
        },
        topics.len()
    );
    println!("| topic | type | encoding | messages | Hz | bytes | checked |");
    println!("|---|---|---|---|---|---|---|");
    for (name, t) in &topics {
        let span = t.first_ns.map_or(0.0, |f| (t.last_ns - f) as f64 * 1e-9);
        let hz = if span > 0.0 && t.messages > 1 {
            format!("{:.1}", (t.messages - 1) as f64 / span)
        } else {
            "-".into()
        };
        let checked = match (&t.unchecked, t.refused) {
            (Some(why), _) => format!("skipped: {why}"),
            (None, 0) => "every message fits its definition".into(),
            (None, n) => format!("{n} did not fit"),
        };
        println!(
            "| {name} | {} | {} | {} | {hz} | {} | {checked} |",
            if t.ty.is_empty() { "-" } else { &t.ty },
            t.encoding,
            t.messages,
            t.bytes
        );
    }
    let refused: u64 = topics.values().map(|t| t.refused).sum();
    for line in topics.values().flat_map(|t| &t.listed) {
        println!("refused: {line}");
    }
    if let Some(d) = &damage {
        println!("damaged after {total} messages: {d}");
    }
    match (refused, damage) {
        (0, None) => Ok(()),
        (n, None) => anyhow::bail!("{shown}: {n} message(s) did not fit their definition"),
        (_, Some(d)) => anyhow::bail!("{shown}: the file is damaged after {total} messages: {d}"),
    }
}

/// The bytes of an MCAP file, checked to start as one, with its compressed chunks
/// uncompressed (`crate::mcap_chunks`).
pub fn read_mcap(file: &std::path::Path) -> Result<Vec<u8>> {
    let shown = file.display();
    let bytes = std::fs::read(file).with_context(|| format!("{shown}: cannot read the file"))?;
    if !bytes.starts_with(mcap::MAGIC) {
        anyhow::bail!("{shown}: not an MCAP file: it does not start with the MCAP magic bytes");
    }
    crate::mcap_chunks::uncompressed(bytes).with_context(|| shown.to_string())
}

/// Nanoseconds since the epoch as seconds, for a log line.
fn seconds(ns: u64) -> String {
    format!("{:.3} s", ns as f64 * 1e-9)
}
