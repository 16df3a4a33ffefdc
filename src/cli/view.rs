//! `catchds view`: a running system's keys, live, in Rerun ([`catchds::viz::live`], cargo
//! feature `rerun`). `demo --record` and `sim --record` are flags of their commands.

use std::path::PathBuf;

use catchds_robot::Robot;

use super::ZenohArgs;

/// `catchds view`.
#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// The `{robot}` key segment: icubSim (the simulation) or icub (the real robot).
    #[arg(long, default_value = "icubSim")]
    robot: String,
    /// Write the recording to this .rrd file (open it with `rerun FILE.rrd`).
    #[arg(long, value_name = "FILE.rrd", conflicts_with_all = ["spawn", "connect_viewer"])]
    record: Option<PathBuf>,
    /// Start a Rerun viewer and stream to it (`rerun` on PATH: pip install rerun-sdk==0.36.3).
    #[arg(long, conflicts_with = "connect_viewer")]
    spawn: bool,
    /// Stream to a running Rerun viewer at this URL (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL")]
    connect_viewer: Option<String>,
    /// Stop after this many seconds (default: until Ctrl-C or SIGTERM).
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    duration: Option<f64>,
}

/// Runs `catchds view`.
#[cfg(feature = "rerun")]
pub fn view(args: ViewArgs, arm: &Robot) -> anyhow::Result<()> {
    use anyhow::{Context as _, bail};
    use catchds::viz::{self, Sink};
    use catchds_schemas::keys::RobotName;

    let robot = RobotName::new(&args.robot).map_err(anyhow::Error::from)?;
    let sink = match (&args.record, args.spawn, &args.connect_viewer) {
        (Some(path), _, _) => {
            catchds::outputs::file("--record", path)?;
            Sink::File(path.clone())
        }
        (None, true, _) => Sink::Spawn,
        (None, false, Some(url)) => Sink::Connect(url.clone()),
        (None, false, None) => {
            bail!("give where the view goes: --record FILE.rrd, --spawn or --connect-viewer URL")
        }
    };
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0 && d <= 7.0 * 86_400.0)
    {
        bail!("--duration {d}: give seconds, more than 0 and at most a week");
    }
    let world = catchds_physics::WorldConfig::default();
    let recorder = viz::recorder(&sink, true, arm, &world)?;
    let rt = catchds::net::runtime()?;
    let stats = rt.block_on(async {
        let session = args.zenoh.open().await?;
        let stop = async {
            match args.duration {
                Some(d) => tokio::select! {
                    _ = tokio::time::sleep(std::time::Duration::from_secs_f64(d)) => {}
                    _ = catchds::net::shutdown_signal() => {}
                },
                None => catchds::net::shutdown_signal().await,
            }
        };
        tracing::info!("view: watching catchds/{robot}/… (Ctrl-C to stop)");
        let stats = viz::live::run(&session, &robot, recorder, stop).await?;
        session.close().await.map_err(catchds::net::zenoh_error)?;
        anyhow::Ok(stats)
    })?;
    let [state, command, ball, plan, prediction, event] = stats.received;
    eprintln!(
        "view: {state} states, {command} commands, {ball} ball observations, {plan} plans, {prediction} predictions, \
         {event} events in {} episodes; {} dropped, {} undecodable",
        stats.episodes, stats.dropped, stats.undecodable
    );
    if let Some(path) = &args.record {
        let bytes = std::fs::metadata(path)
            .with_context(|| format!("{}", path.display()))?
            .len();
        eprintln!("view: wrote {} ({:.2} MB)", path.display(), bytes as f64 / 1e6);
    }
    println!("{}", serde_json::to_string(&stats)?);
    Ok(())
}

/// Runs `catchds view`: refused, this binary has no Rerun.
#[cfg(not(feature = "rerun"))]
pub fn view(_args: ViewArgs, _arm: &Robot) -> anyhow::Result<()> {
    Err(super::rerun_unavailable("catchds view"))
}
