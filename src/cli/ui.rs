//! `conav ui`: the web UI alone, against a remote chair or a router.

use anyhow::Result;
use clap::Args;
use conav_bus::open_session;

use super::{client_options, print_urls, start_ui, HttpArgs};

#[derive(Args)]
pub struct UiArgs {
    /// Zenoh endpoint of the chair or router (repeatable; default tcp/127.0.0.1:7447).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Enable multicast scouting.
    #[arg(long)]
    scout: bool,
    #[command(flatten)]
    http: HttpArgs,
}

pub async fn run(args: UiArgs) -> Result<()> {
    let session = open_session(&client_options(&args.connect, args.scout)).await?;
    let ui = start_ui(session.clone(), &args.http).await?;
    print_urls(&ui);
    tokio::signal::ctrl_c().await?;
    ui.abort();
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))?;
    Ok(())
}
