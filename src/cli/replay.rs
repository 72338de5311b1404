//! `conav replay`: step a fresh node through a recorded run and check that it reproduces
//! every output, bit for bit.

use anyhow::{bail, Context, Result};
use clap::Args;
use conav_robot::record::Recording;

#[derive(Args)]
pub struct ReplayArgs {
    /// A recording made with `conav sim --record FILE`.
    #[arg(value_name = "FILE")]
    file: std::path::PathBuf,
}

pub fn run(args: &ReplayArgs) -> Result<()> {
    let shown = args.file.display();
    let file = std::fs::File::open(&args.file)
        .with_context(|| format!("{shown}: cannot open the recording"))?;
    let rec =
        Recording::read_from(std::io::BufReader::new(file)).with_context(|| format!("{shown}"))?;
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
        rec.replay().with_context(|| format!("{shown}"))?;
        println!("conav replay: {shown}: replayed {what}; it holds no outputs to compare");
        return Ok(());
    }
    match rec.verify().with_context(|| format!("{shown}"))? {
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
