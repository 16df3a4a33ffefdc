//! `catchds status`: which catchds services are alive on the Zenoh network.

use std::time::Duration;

use catchds::net::{runtime, zenoh_error};
use catchds_schemas::keys;

use super::ZenohArgs;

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
            #[derive(serde::Serialize)]
            struct StatusReport<'a> {
                /// The liveliness tokens seen, sorted.
                alive: &'a [String],
            }
            println!("{}", catchds::outputs::json(&StatusReport { alive: &alive })?);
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
