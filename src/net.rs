//! Zenoh session flags shared by every subcommand that opens a session (the same as
//! zenoh's own examples), and `catchds status`.
//!
//! With no flag the session is zenoh's default peer: it listens on an ephemeral TCP port and
//! finds other catchds processes on this host or LAN by multicast scouting, so nothing has
//! to be started by hand. `--connect`/`--listen` add explicit endpoints (repeatable),
//! `--mode` picks peer, client or router, and `--zenoh-config FILE` (or `ZENOH_CONFIG`)
//! loads a full zenoh json5 configuration first; flags given beside it override it.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, bail};
use catchds_schemas::keys;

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
}

impl ZenohArgs {
    /// Whether any flag (or `ZENOH_CONFIG`) was given.
    pub fn is_set(&self) -> bool {
        !self.connect.is_empty()
            || !self.listen.is_empty()
            || self.zenoh_config.is_some()
            || self.mode.is_some()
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

/// A zenoh error as a user should read it: its message without the ` at …/file.rs:N.`
/// with which zenoh ends it (the source line of the crate that raised it).
pub fn zenoh_error<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{}", without_source_location(&e.to_string()))
}

fn without_source_location(text: &str) -> &str {
    let Some(at) = text.rfind(" at ") else {
        return text;
    };
    let tail = text[at + 4..].trim_end_matches('.');
    let is_location = tail.rsplit_once(':').is_some_and(|(file, line)| {
        file.ends_with(".rs") && !line.is_empty() && line.bytes().all(|b| b.is_ascii_digit())
    });
    if is_location {
        text[..at].trim_end_matches('.')
    } else {
        text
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

/// `catchds status`: which catchds services are alive.
#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// How long to wait for answers, in seconds.
    #[arg(
        long,
        default_value_t = 1.0,
        value_name = "SECONDS",
        allow_negative_numbers = true
    )]
    timeout: f64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `catchds status`.
pub fn status(args: StatusArgs) -> anyhow::Result<()> {
    if !(args.timeout.is_finite() && args.timeout > 0.0 && args.timeout <= 3600.0) {
        anyhow::bail!(
            "--timeout {}: give a number of seconds above 0, at most 3600",
            args.timeout
        );
    }
    let rt = runtime()?;
    rt.block_on(async move {
        let session = args.zenoh.open().await?;
        let replies = session
            .liveliness()
            .get(keys::alive_all())
            .timeout(Duration::from_secs_f64(args.timeout))
            .await
            .map_err(zenoh_error)?;
        let mut alive = Vec::new();
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.result() {
                alive.push(sample.key_expr().as_str().to_string());
            }
        }
        alive.sort();
        if args.json {
            println!("{}", serde_json::json!({ "alive": alive }));
        } else if alive.is_empty() {
            println!("no catchds service answered within {} s", args.timeout);
        } else {
            for a in &alive {
                println!("{a}");
            }
        }
        session.close().await.map_err(zenoh_error)?;
        Ok(())
    })
}

/// The tokio runtime of every subcommand that opens a Zenoh session: two worker threads
/// (this project's machines have two cores; Zenoh runs its own threads beside them).
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

#[cfg(test)]
mod tests {
    use super::without_source_location;

    #[test]
    fn zenoh_s_source_location_is_cut_and_nothing_else() {
        let cases = [
            (
                "No such file (os error 2) at /root/.cargo/registry/src/x/zenoh-config/src/lib.rs:1507.",
                "No such file (os error 2)",
            ),
            ("bad endpoint at src/api/config.rs:86", "bad endpoint"),
            ("meet at noon", "meet at noon"),
            ("listen at tcp/127.0.0.1:7447", "listen at tcp/127.0.0.1:7447"),
            ("odd at lib.rs:", "odd at lib.rs:"),
            ("", ""),
        ];
        for (text, want) in cases {
            assert_eq!(without_source_location(text), want, "{text:?}");
        }
    }
}
