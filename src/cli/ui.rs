//! `conav ui`: the web UI alone, against a remote chair or a router.

use anyhow::Result;
use clap::Args;
use conav_bus::open_session;

use super::{client_options, print_urls, start_ui, ClientArgs, HttpArgs};

#[derive(Args)]
pub struct UiArgs {
    #[command(flatten)]
    zenoh: ClientArgs,
    #[command(flatten)]
    http: HttpArgs,
}

pub async fn run(args: UiArgs) -> Result<()> {
    let session = open_session(&client_options(&args.zenoh)).await?;
    let ui = start_ui(session.clone(), &args.http).await?;
    print_urls(&ui, &args.http)?;
    tokio::signal::ctrl_c().await?;
    ui.abort();
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the Zenoh session: {e}"))?;
    Ok(())
}
