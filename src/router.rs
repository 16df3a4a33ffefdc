//! `catchds router`: a Zenoh router from a configuration (deploy/router.json5), for
//! deployments across machines. It routes; it runs no catchds service.

use crate::net::ZenohArgs;

/// `catchds router`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("mode", |a| a.hide(true)))]
pub struct RouterArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Runs the router until SIGINT/SIGTERM.
pub fn router(mut args: RouterArgs) -> anyhow::Result<()> {
    if args.zenoh.mode.is_none() {
        args.zenoh.mode = Some(crate::net::Mode::Router);
    }
    if args.zenoh.mode != Some(crate::net::Mode::Router) {
        anyhow::bail!("catchds router runs a zenoh router: leave --mode out or give --mode router");
    }
    let rt = crate::net::runtime()?;
    rt.block_on(async move {
        let session = args.zenoh.open().await?;
        tracing::info!(zid = %session.zid(), "zenoh router up; Ctrl-C or SIGTERM stops it");
        crate::physics_cmd::shutdown_signal().await;
        session.close().await.map_err(crate::net::zenoh_error)?;
        Ok(())
    })
}
