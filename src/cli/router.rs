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
    /// One setting of the configuration, as zenohd's --cfg takes it: `PATH:VALUE`, the
    /// value in JSON5, e.g. `transport/link/tls/listen_certificate:"/etc/conav/router.pem"`
    /// (repeatable; applied after the file).
    #[arg(long, value_name = "PATH:VALUE")]
    cfg: Vec<String>,
}

pub async fn run(args: RouterArgs) -> Result<()> {
    let listen = if args.listen.is_empty() && args.zenoh_config.is_none() {
        vec![super::DEFAULT_ENDPOINT.to_owned()]
    } else {
        args.listen
    };
    let mut overrides = Vec::new();
    if let Some(users) = &args.users {
        let users = std::fs::canonicalize(users)
            .with_context(|| format!("--users {}: cannot read it", users.display()))?;
        let path = serde_json::to_string(&users.display().to_string())?;
        overrides.push((
            "--users".to_owned(),
            "transport/auth/usrpwd/dictionary_file".to_owned(),
            path,
        ));
    }
    for setting in &args.cfg {
        let (path, value) = setting.split_once(':').with_context(|| {
            format!("--cfg {setting}: expected PATH:VALUE, e.g. listen/endpoints:[\"tls/0.0.0.0:7447\"]")
        })?;
        overrides.push((format!("--cfg {path}"), path.to_owned(), value.to_owned()));
    }
    let merged = !overrides.is_empty();
    let config_file = if merged {
        Some(with_overrides(args.zenoh_config.as_deref(), &overrides)?)
    } else {
        args.zenoh_config.clone()
    };
    let session = open_session(&SessionOptions {
        mode: "router",
        listen,
        config_file: config_file.clone(),
        ..SessionOptions::default()
    })
    .await?;
    if let (Some(tmp), true) = (&config_file, merged) {
        // The merged copy held paths only (the dictionary's, the keys'); the router has
        // read it.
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

/// A copy of `file` (or of an empty configuration) with each (flag, path, JSON5 value) set.
fn with_overrides(
    file: Option<&std::path::Path>,
    overrides: &[(String, String, String)],
) -> Result<std::path::PathBuf> {
    let mut config = match file {
        Some(f) => zenoh::Config::from_file(f)
            .map_err(|e| anyhow::anyhow!("--zenoh-config {}: {}", f.display(), zenoh_error(&e)))?,
        None => zenoh::Config::default(),
    };
    for (flag, path, value) in overrides {
        config
            .insert_json5(path, value)
            .map_err(|e| anyhow::anyhow!("{flag}: {}", zenoh_error(&e)))?;
    }
    let merged = std::env::temp_dir().join(format!("conav-router-{}.json5", std::process::id()));
    std::fs::write(&merged, config.to_string())
        .with_context(|| format!("cannot write {}", merged.display()))?;
    Ok(merged)
}
