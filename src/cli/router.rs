//! `conav router`: a Zenoh router from the zenoh library, for a network of several chairs,
//! the UI bridge and caregivers' screens: the same router as `zenohd`, configured by a
//! standard Zenoh JSON5 file (deploy/router.json5: user/password authentication and an
//! access-control list that denies by default).

use anyhow::{Context, Result};
use clap::Args;
use conav_bus::{open_session, zenoh_error, SessionOptions};

#[derive(Args)]
pub struct RouterArgs {
    /// A standard Zenoh JSON5 configuration (e.g. deploy/router.json5).
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<std::path::PathBuf>,
    /// Endpoint to listen on (repeatable; replaces the file's; tcp/127.0.0.1:0 picks a
    /// free port). Default without a file: tcp/127.0.0.1:7447.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// The user/password dictionary for authentication (`user:password` per line), kept
    /// outside the repository; replaces the file's `transport/auth/usrpwd/dictionary_file`.
    #[arg(long, value_name = "FILE")]
    users: Option<std::path::PathBuf>,
}

pub async fn run(args: RouterArgs) -> Result<()> {
    let listen = if args.listen.is_empty() && args.zenoh_config.is_none() {
        vec![super::DEFAULT_ENDPOINT.to_owned()]
    } else {
        args.listen
    };
    let config_file = match (&args.zenoh_config, &args.users) {
        (file, Some(users)) => Some(with_users(file.as_deref(), users)?),
        (file, None) => file.clone(),
    };
    let session = open_session(&SessionOptions {
        mode: "router",
        listen,
        config_file: config_file.clone(),
        ..SessionOptions::default()
    })
    .await?;
    if let (Some(tmp), true) = (&config_file, args.users.is_some()) {
        // The merged copy held the dictionary's path only; the router has read it.
        let _ = std::fs::remove_file(tmp);
    }
    let locators = conav_bus::locators(&session).await;
    // One line on stdout that scripts (and the tests) read to find the router.
    println!("conav router: listening on {}", locators.join(" "));
    super::wait_for_shutdown().await;
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the router: {}", zenoh_error(&e)))
}

/// A copy of `file` (or of an empty configuration) whose dictionary is `users`.
fn with_users(
    file: Option<&std::path::Path>,
    users: &std::path::Path,
) -> Result<std::path::PathBuf> {
    let users = std::fs::canonicalize(users)
        .with_context(|| format!("--users {}: cannot read it", users.display()))?;
    let mut config = match file {
        Some(f) => zenoh::Config::from_file(f)
            .map_err(|e| anyhow::anyhow!("--zenoh-config {}: {}", f.display(), zenoh_error(&e)))?,
        None => zenoh::Config::default(),
    };
    let path = serde_json::to_string(&users.display().to_string())?;
    config
        .insert_json5("transport/auth/usrpwd/dictionary_file", &path)
        .map_err(|e| anyhow::anyhow!("--users: {}", zenoh_error(&e)))?;
    let merged = std::env::temp_dir().join(format!("conav-router-{}.json5", std::process::id()));
    std::fs::write(&merged, config.to_string())
        .with_context(|| format!("cannot write {}", merged.display()))?;
    Ok(merged)
}
