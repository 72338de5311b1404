//! `conav router`: a Zenoh router from the zenoh library, for a network of several chairs,
//! the UI bridge and caregivers' screens: the same router as `zenohd`, configured by a
//! standard Zenoh JSON5 file (deploy/router.json5: user/password authentication and an
//! access-control list that denies by default).

use anyhow::{bail, Context, Result};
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
    /// Start although the access list is on and no users dictionary is given: every client
    /// then opens a session without a password (the list's default decides what it may do).
    #[arg(long)]
    allow_anonymous: bool,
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
    let config = match &config_file {
        Some(f) => zenoh::Config::from_file(f)
            .map_err(|e| anyhow::anyhow!("--zenoh-config {}: {}", f.display(), zenoh_error(&e)))?,
        None => zenoh::Config::default(),
    };
    if let Err(e) = check_authentication(&config, args.allow_anonymous) {
        if let (Some(tmp), true) = (&config_file, merged) {
            let _ = std::fs::remove_file(tmp);
        }
        return Err(e);
    }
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

/// Refuses a router that would let anyone in: an access list but no users dictionary (a
/// client could then open a session with no password at all), or a dictionary that names
/// no user. Every password the dictionary holds is hidden from the log.
fn check_authentication(config: &zenoh::Config, allow_anonymous: bool) -> Result<()> {
    let setting = |path: &str| {
        config
            .get_json(path)
            .ok()
            .filter(|v| v != "null" && !v.is_empty())
    };
    let access_list = setting("access_control/enabled").is_some_and(|v| v == "true");
    let Some(dictionary) = setting("transport/auth/usrpwd/dictionary_file") else {
        if access_list && !allow_anonymous {
            bail!(
                "the configuration turns the access list on but gives no users dictionary, so any \
                 client could open a session without a password: give --users FILE (one \
                 user:password per line, e.g. from scripts/make-credentials.sh), or \
                 --allow-anonymous if that is what you mean"
            );
        }
        if allow_anonymous {
            tracing::warn!("no users dictionary: clients open sessions without a password");
        }
        return Ok(());
    };
    let path: String = serde_json::from_str(&dictionary).with_context(|| {
        format!("transport/auth/usrpwd/dictionary_file: not a path: {dictionary}")
    })?;
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("the users dictionary {path}: cannot read it"))?;
    let mut users = 0;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        match line.split_once(':') {
            Some((user, password)) if !user.is_empty() && !password.is_empty() => {
                crate::log::hide(password);
                users += 1;
            }
            // The line itself may be a password; never shown.
            _ => bail!("the users dictionary {path}: a line is not user:password"),
        }
    }
    if users == 0 {
        bail!("the users dictionary {path} names no user (one user:password per line)");
    }
    Ok(())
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
