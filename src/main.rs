//! `conav`: run the simulated chair, watch its keys, send it commands.

mod cli;
mod log;
mod mcap_chunks;
mod mcap_log;
mod plots;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "conav",
    version,
    about = "CoNav shared-control wheelchair stack"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the simulated CoNav chair on an embedded Zenoh peer.
    Sim(Box<cli::sim::SimArgs>),
    /// Print every sample on a key expression as one JSON line.
    Echo(cli::echo::EchoArgs),
    /// Publish a JSON message on a key (once, or at a rate).
    Pub(cli::publish::PubArgs),
    /// Serve the web UI alone, bridging a remote chair or a router.
    Ui(cli::ui::UiArgs),
    /// Record Zenoh samples to an MCAP file (Foxglove Studio opens it).
    Record(cli::record::RecordArgs),
    /// Describe an MCAP recording (a ROS 2 bag from any robot, or CoNav's own): its topics,
    /// and whether every ROS 2 message fits its definition.
    Bag(cli::bag::BagArgs),
    /// Publish a recording on Zenoh again, or (`--verify`) re-run the node on a recorded
    /// run and check every output is reproduced.
    Replay(cli::replay::ReplayArgs),
    /// Measure the pose estimate against the simulator's truth on autonomous runs.
    Accuracy(cli::accuracy::AccuracyArgs),
    /// Rerun the usability study with simulated participants, or score recorded trials.
    Study(cli::study::StudyArgs),
    /// Build a map by a mapping drive, or describe a map file.
    Map(cli::map::MapArgs),
    /// Decode a VLP-16 capture file with the chair's driver: every point, or a summary.
    Lidar(cli::lidar::LidarArgs),
    /// Run the chair itself: its devices (chair.toml), the node on the wall clock, Zenoh,
    /// and optionally the web UI.
    Robot(cli::robot::RobotArgs),
    /// Run a Zenoh router for several chairs (authentication and access control from
    /// its configuration file).
    Router(cli::router::RouterArgs),
}

fn main() -> std::process::ExitCode {
    log::init();
    // This process's own password (from the environment or its file) never reaches a log.
    if let Ok(Some((_, password))) = conav_bus::credentials() {
        log::hide(&password);
    }
    let cli = Cli::parse();
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("conav: cannot start the async runtime: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    let result = runtime.block_on(async {
        match cli.command {
            Command::Sim(args) => cli::sim::run(*args).await,
            Command::Echo(args) => cli::echo::run(args).await,
            Command::Pub(args) => cli::publish::run(args).await,
            Command::Ui(args) => cli::ui::run(args).await,
            Command::Record(args) => cli::record::run(args).await,
            Command::Replay(args) => cli::replay::run(args).await,
            Command::Bag(args) => cli::bag::run(&args),
            Command::Accuracy(args) => cli::accuracy::run_all(&args),
            Command::Map(args) => cli::map::run(&args),
            Command::Study(args) => cli::study::run(&args),
            Command::Router(args) => cli::router::run(args).await,
            Command::Lidar(args) => cli::lidar::run(&args),
            Command::Robot(args) => cli::robot::run(args).await,
        }
    });
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("conav: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
