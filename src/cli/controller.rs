//! `catchds controller`: the controller service ([`catchds::controller_service`]) on the
//! session the Zenoh flags open, until SIGINT or SIGTERM.

use catchds_robot::Robot;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use catchds::controller_service::{self, ControllerConfig, ControllerStats};
use catchds::net::shutdown_signal;
use catchds_controller::catching::CatcherConfig;
use catchds_schemas::keys::RobotName;

use super::{UncertifiedArgs, ZenohArgs};

/// `catchds controller`: the catcher as a Zenoh service.
#[derive(Debug, clap::Args)]
pub struct ControllerArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// The `{robot}` key segment: `icubSim` (simulation) or `icub` (hardware).
    #[arg(long, default_value = "icubSim")]
    robot: String,
    /// Model directory (`ds.json`, `ball.json`, `surfaces.json`), relative to the working
    /// directory (default: target/models); missing models are trained from the shipped
    /// data/ and written there.
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    /// Consecutive "catchable" verdicts before the arm moves: 1 starts at once (a plan
    /// with the palm tilted beyond 11° waits for 10 anyway); more leaves more uncatchable
    /// balls alone but starts later and catches fewer (controller/CATCHER.md).
    #[arg(long, default_value_t = 1, value_name = "N", value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    accept_ticks: usize,
    #[command(flatten)]
    uncertified: UncertifiedArgs,
}

/// Runs `catchds controller`.
pub fn run(args: ControllerArgs, arm: &Robot) -> anyhow::Result<()> {
    let catcher = CatcherConfig {
        accept_ticks: args.accept_ticks,
        ..CatcherConfig::default()
    };
    let robot = RobotName::new(&args.robot).map_err(anyhow::Error::from)?;
    let uncertified = args.uncertified.policy(&robot)?;
    let models = catchds::models::load_or_train(&catchds::models::dir(&args.models), uncertified)?;
    let rt = catchds::net::runtime()?;
    rt.block_on(async move {
        let session = args.zenoh.open().await?;
        let stats = Arc::new(Mutex::new(ControllerStats::default()));
        let cfg = ControllerConfig {
            robot,
            arm: arm.clone(),
            models,
            catcher,
            uncertified,
        };
        controller_service::run(&session, cfg, stats.clone(), shutdown_signal()).await?;
        let s = stats.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let (p50, p99) = catchds::demo::percentiles(&s.tick_us);
        eprintln!(
            "controller: {} ticks (p50 {p50:.0} µs, p99 {p99:.0} µs), {} episodes, {} observations and {} states refused",
            s.ticks, s.episodes, s.observations_refused, s.states_refused
        );
        session.close().await.map_err(catchds::net::zenoh_error)?;
        Ok(())
    })
}
