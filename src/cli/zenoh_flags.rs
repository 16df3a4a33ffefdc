//! Zenoh session flags shared by every subcommand that opens a session (the same as
//! zenoh's own examples).
//!
//! With no flag the session is zenoh's default peer: it listens on an ephemeral TCP port and
//! finds other catchds processes on this host or LAN by multicast scouting, so nothing has
//! to be started by hand. `--connect`/`--listen` add explicit endpoints (repeatable),
//! `--mode` picks peer, client or router, and `--zenoh-config FILE` (or `ZENOH_CONFIG`)
//! loads a full zenoh json5 configuration first; flags given beside it override it.

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use catchds::net::zenoh_error;

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Peer-to-peer (the default).
    Peer,
    /// Client of a router.
    Client,
    /// Router.
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Self::Peer => "peer",
            Self::Client => "client",
            Self::Router => "router",
        }
    }
}

/// How to reach the Zenoh network.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// Endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable).
    #[arg(long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh json5 configuration file.
    #[arg(long = "zenoh-config", value_name = "FILE", env = "ZENOH_CONFIG")]
    pub zenoh_config: Option<PathBuf>,
    /// Session mode (default: peer, or what the configuration file says).
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Mutual TLS on `tls/` endpoints: the certificate authority (PEM) that signs every
    /// certificate of the deployment; peers without a certificate it signed get no link
    /// (deploy/secured/tls/make_certs.sh makes a test one). Needs --tls-cert and --tls-key.
    #[arg(long = "tls-ca", value_name = "FILE", requires_all = ["tls_cert", "tls_key"])]
    pub tls_ca: Option<PathBuf>,
    /// This process's certificate (PEM), signed by --tls-ca.
    #[arg(long = "tls-cert", value_name = "FILE", requires = "tls_ca")]
    pub tls_cert: Option<PathBuf>,
    /// This process's private key (PEM).
    #[arg(long = "tls-key", value_name = "FILE", requires = "tls_ca")]
    pub tls_key: Option<PathBuf>,
}

impl ZenohArgs {
    /// Whether any flag (or `ZENOH_CONFIG`) was given.
    pub fn is_set(&self) -> bool {
        !self.connect.is_empty()
            || !self.listen.is_empty()
            || self.zenoh_config.is_some()
            || self.mode.is_some()
            || self.tls_ca.is_some()
    }

    /// The zenoh configuration these flags describe.
    pub fn config(&self) -> anyhow::Result<zenoh::Config> {
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(zenoh_error)
                .with_context(|| format!("reading zenoh configuration {}", path.display()))?,
            None => zenoh::Config::default(),
        };
        if let Some(mode) = self.mode {
            insert(&mut config, "mode", &format!("{:?}", mode.as_str()))?;
        }
        for (flag, endpoints) in [("--connect", &self.connect), ("--listen", &self.listen)] {
            for e in endpoints {
                if let Err(why) = e.parse::<zenoh::config::EndPoint>() {
                    bail!(
                        "{flag} {e}: not a zenoh endpoint ({}); give PROTOCOL/ADDRESS:PORT, such as tcp/192.168.1.10:7447",
                        zenoh_error(why)
                    );
                }
            }
        }
        if !self.connect.is_empty() {
            insert(&mut config, "connect/endpoints", &json_list(&self.connect))?;
        }
        if !self.listen.is_empty() {
            insert(&mut config, "listen/endpoints", &json_list(&self.listen))?;
        }
        if let (Some(ca), Some(cert), Some(key)) = (&self.tls_ca, &self.tls_cert, &self.tls_key) {
            for (flag, file) in [("--tls-ca", ca), ("--tls-cert", cert), ("--tls-key", key)] {
                if !file.is_file() {
                    bail!("{flag} {}: no such file", file.display());
                }
            }
            let path = |p: &PathBuf| serde_json::to_string(&p.display().to_string()).unwrap_or_default();
            // The same certificate on both sides of every link: a router both accepts and
            // opens links, a peer too, a client only opens them.
            for (k, v) in [
                ("root_ca_certificate", path(ca)),
                ("listen_certificate", path(cert)),
                ("listen_private_key", path(key)),
                ("connect_certificate", path(cert)),
                ("connect_private_key", path(key)),
                ("enable_mtls", "true".to_string()),
                ("verify_name_on_connect", "true".to_string()),
            ] {
                insert(&mut config, &format!("transport/link/tls/{k}"), &v)?;
            }
        }
        // Zenoh's own message for a missing password file does not name it.
        let key = "transport/auth/usrpwd/dictionary_file";
        let dictionary = config
            .get_json(key)
            .ok()
            .and_then(|v| serde_json::from_str::<Option<String>>(&v).ok());
        if let Some(file) = dictionary.flatten()
            && !std::path::Path::new(&file).is_file()
        {
            bail!(
                "the zenoh configuration's {key} {file:?} does not exist (a relative path is taken from the working directory, {})",
                std::env::current_dir().map_or_else(|_| "unknown".into(), |d| d.display().to_string())
            );
        }
        Ok(config)
    }

    /// Opens a session with this configuration.
    pub async fn open(&self) -> anyhow::Result<zenoh::Session> {
        let config = self.config()?;
        zenoh::open(config)
            .await
            .map_err(zenoh_error)
            .context("opening the zenoh session (check the --connect/--listen endpoints, --zenoh-config, and for a secured router the user name and password)")
    }
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".to_string())
}

fn insert(config: &mut zenoh::Config, key: &str, json5: &str) -> anyhow::Result<()> {
    config
        .insert_json5(key, json5)
        .map_err(zenoh_error)
        .with_context(|| format!("setting zenoh config `{key}` to {json5}"))
}
