//! `conav lidar dump | info`: a VLP-16 capture file decoded by the chair's own driver, point
//! by point (to compare with any other decoder) or summarised.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::{Args, Subcommand, ValueEnum};
use conav_drivers::pcap::Reader;
use conav_drivers::velodyne::{product_name, Model};
use conav_drivers::{LidarSetup, Vlp16};

#[derive(Args)]
pub struct LidarArgs {
    #[command(subcommand)]
    command: LidarCommand,
}

#[derive(Subcommand)]
enum LidarCommand {
    /// Every decoded point, one CSV line each: revolution, x, y, z (m, the sensor's frame:
    /// x forward, y left, z up), intensity, ring (0 = the lowest beam), time (s after the
    /// revolution's first firing), return (strongest or last).
    Dump(DumpArgs),
    /// Packets, revolutions, return mode, product, rates and gaps of a capture.
    Info(CaptureArgs),
}

#[derive(Args)]
struct CaptureArgs {
    /// A capture file (libpcap or pcapng) of the sensor's UDP packets.
    #[arg(value_name = "FILE.pcap")]
    file: PathBuf,
    /// The sensor, named: its packets are then taken whatever product byte its firmware
    /// reports (without it, a packet that says it is not a VLP-16 is refused).
    #[arg(long, value_enum, value_name = "MODEL")]
    model: Option<LidarModel>,
    /// Where each revolution begins (degrees clockwise from forward).
    #[arg(long, default_value_t = 0.0, value_name = "DEG")]
    cut_azimuth: f64,
}

#[derive(Args)]
struct DumpArgs {
    #[command(flatten)]
    capture: CaptureArgs,
    /// The output format.
    #[arg(long, value_enum, default_value = "csv")]
    format: DumpFormat,
}

#[derive(Clone, Copy, ValueEnum)]
enum LidarModel {
    Vlp16,
}

#[derive(Clone, Copy, ValueEnum)]
enum DumpFormat {
    Csv,
}

pub fn run(args: &LidarArgs) -> Result<()> {
    match &args.command {
        LidarCommand::Dump(a) => dump(a),
        LidarCommand::Info(a) => info(a),
    }
}

fn setup(args: &CaptureArgs) -> Result<LidarSetup> {
    if !args.cut_azimuth.is_finite() {
        bail!(
            "--cut-azimuth must be a number of degrees, got {}",
            args.cut_azimuth
        );
    }
    Ok(LidarSetup {
        model: match args.model {
            Some(LidarModel::Vlp16) => Model::Vlp16AnyProduct,
            None => Model::Vlp16,
        },
        cut_azimuth_deg: args.cut_azimuth,
        ..LidarSetup::default()
    })
}

/// A capture read through: the driver after it, the frames that were not UDP, and the
/// first and last capture times.
struct Replayed {
    driver: Vlp16,
    skipped: u64,
    span: Option<(f64, f64)>,
}

/// Feeds every datagram of the capture to a driver; `each` sees the driver after each
/// datagram. The first refusal is reported on stderr, once.
fn replay(args: &CaptureArgs, mut each: impl FnMut(&mut Vlp16) -> Result<()>) -> Result<Replayed> {
    let setup = setup(args)?;
    let mut reader = Reader::open(&args.file)?;
    let mut driver = Vlp16::new(setup);
    let mut span: Option<(f64, f64)> = None;
    while let Some(d) = reader.next_datagram()? {
        let t = d.time;
        span = Some(span.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
        let t0 = span.map_or(0.0, |(a, _)| a);
        let arrival = if t.is_finite() { t - t0 } else { 0.0 };
        // A refusal is counted by the driver and reported below, once.
        let _ = driver.datagram(d.dst_port, &d.payload, arrival);
        if let Some(e) = driver.take_first_refusal() {
            eprintln!(
                "conav lidar: {}: a packet refused (counted, and the rest read on): {e}",
                args.file.display()
            );
        }
        each(&mut driver)?;
    }
    driver.finish();
    Ok(Replayed {
        driver,
        skipped: reader.skipped,
        span,
    })
}

fn dump(args: &DumpArgs) -> Result<()> {
    match write_dump(args) {
        // The reader went away (`| head`): nothing is wrong.
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            Ok(())
        }
        other => other,
    }
}

fn write_dump(args: &DumpArgs) -> Result<()> {
    let DumpFormat::Csv = args.format;
    // A file that cannot be read is said before any output.
    Reader::open(&args.capture.file)?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    writeln!(out, "revolution,x,y,z,intensity,ring,time,return")?;
    let mut revolution = 0usize;
    let mut write_ready = |driver: &mut Vlp16, out: &mut dyn Write| -> Result<()> {
        while let Some(r) = driver.take_revolution() {
            for (p, kind) in r.cloud.points.iter().zip(&r.returns) {
                writeln!(
                    out,
                    "{revolution},{:.4},{:.4},{:.4},{},{},{:.6},{}",
                    p.x,
                    p.y,
                    p.z,
                    p.intensity,
                    p.ring,
                    p.t,
                    kind.name()
                )?;
            }
            revolution += 1;
        }
        Ok(())
    };
    let mut done = replay(&args.capture, |driver| write_ready(driver, &mut out))?;
    write_ready(&mut done.driver, &mut out)?;
    out.flush()?;
    Ok(())
}

fn info(args: &CaptureArgs) -> Result<()> {
    let mut modes = std::collections::BTreeSet::new();
    let mut products = std::collections::BTreeSet::new();
    let Replayed {
        mut driver,
        skipped,
        span,
    } = replay(args, |driver| {
        modes.extend(driver.stats.mode.map(|m| m.name()));
        products.extend(driver.stats.product);
        Ok(())
    })?;
    let (mut whole, mut partial, mut points) = (0, 0, 0);
    let mut stamps = Vec::new();
    while let Some(r) = driver.take_revolution() {
        points += r.cloud.points.len();
        if r.complete {
            whole += 1;
            stamps.push(r.cloud.stamp);
        } else {
            partial += 1;
        }
    }
    let s = &driver.stats;
    let seconds = span.map_or(0.0, |(a, b)| b - a);
    println!("file:        {}", args.file.display());
    println!(
        "packets:     {} data, {} position, {} on other ports, {} frames not UDP, {} refused",
        s.data_packets, s.position_packets, s.other, skipped, s.refused
    );
    println!("revolutions: {whole} whole, {partial} partial (the capture's ends), {points} points");
    // A list, or a dash when the capture held no data packet.
    let listed = |items: Vec<String>| {
        if items.is_empty() {
            "—".to_owned()
        } else {
            items.join(", ")
        }
    };
    println!(
        "return mode: {}",
        listed(modes.into_iter().map(str::to_owned).collect())
    );
    println!(
        "product:     {}",
        listed(
            products
                .into_iter()
                .map(|b| format!("{b:#04x} ({})", product_name(b)))
                .collect()
        )
    );
    if seconds > 0.0 {
        let rate = if stamps.len() > 1 {
            (stamps.len() - 1) as f64 / (stamps[stamps.len() - 1] - stamps[0])
        } else {
            f64::NAN
        };
        println!(
            "rate:        {:.0} data packets/s, {:.2} revolutions/s over {seconds:.2} s",
            s.data_packets as f64 / seconds,
            rate
        );
    }
    println!(
        "gaps:        {} data packets missing from the sensor's stamps",
        s.lost
    );
    if let Some(p) = &s.position {
        println!(
            "position:    PPS {:?}, {}",
            p.pps,
            p.nmea.as_deref().unwrap_or("no NMEA sentence")
        );
    }
    Ok(())
}
