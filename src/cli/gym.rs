//! `catchds gym`: the gymnasium env server. See `catchds_bridge::server` for the
//! keys, the claims and the idle reclaim, `catchds_bridge::spec` for the spaces and the
//! reward, and `bridge/python` for the Python client (`import catchds`).

use catchds_robot::Robot;
use std::path::PathBuf;

use anyhow::{Context as _, bail};
use catchds_bridge::env::EnvContext;
use catchds_bridge::keys::{self, KeysConfig};
use catchds_bridge::server::{self, ServerConfig};
use catchds_controller::catching::CatcherConfig;
use catchds_schemas::keys::RobotName;

use super::ZenohArgs;
use catchds::{net::shutdown_signal, scenes::load as load_scenario};

/// Where an env's physics comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// Each env owns an in-process physics world stepped in lockstep (deterministic, fast).
    Embedded,
    /// One env drives `{robot}`'s keys at 50 Hz wall clock (the physics service with
    /// `--clock realtime`, or the robot); a reset asks `sim/reset` if it answers, else moves
    /// to rest and waits for the next ball.
    Keys,
}

/// `catchds gym`.
#[derive(Debug, clap::Args)]
pub struct GymArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// Number of envs (ids 0 .. N-1).
    #[arg(long, default_value_t = 1)]
    envs: usize,
    /// Where the physics comes from.
    #[arg(long, value_enum, default_value_t = Backend::Embedded)]
    backend: Backend,
    /// The `{robot}` key segment (liveliness tokens; the robot the `keys` backend drives).
    #[arg(long, default_value = "icubSim")]
    robot: String,
    /// Scenario of a reset that names none: throw, slope, wire or a TOML file.
    #[arg(long, default_value = "throw")]
    scenario: String,
    /// Seed from which unseeded resets derive theirs (env i starts from a mix of it and i).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Release an env whose client sent nothing for this many seconds.
    #[arg(
        long,
        default_value_t = 60.0,
        value_name = "SECONDS",
        allow_negative_numbers = true
    )]
    idle_timeout: f64,
    /// OS threads a batch step is spread over.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Model directory, relative to the working directory (default: target/models; missing
    /// models are trained from the shipped data/ and written there).
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    /// Run without the catcher: no `expert` info, no `residual` mode (starts at once).
    #[arg(long)]
    no_expert: bool,
    #[command(flatten)]
    uncertified: crate::cli::UncertifiedArgs,
}

/// Runs `catchds gym`.
pub fn gym(args: GymArgs, arm: &Robot) -> anyhow::Result<()> {
    if args.backend == Backend::Keys && args.envs != 1 {
        bail!("--backend keys drives one robot: it serves exactly one env (--envs 1)");
    }
    catchds_bridge::server::check_idle_timeout(args.idle_timeout)?;
    catchds_bridge::server::check_envs(args.envs)?;
    let robot = RobotName::new(&args.robot).map_err(anyhow::Error::from)?;
    let scenario = load_scenario(&args.scenario)?;
    let uncertified = args.uncertified.policy(&robot)?;
    let expert = if args.no_expert {
        None
    } else {
        let models = catchds::models::load_or_train(&catchds::models::dir(&args.models), uncertified)?;
        Some(catchds::models::catcher(
            arm,
            models,
            CatcherConfig::default(),
            uncertified,
        )?)
    };
    let ctx = EnvContext::new(arm, scenario, Vec::new(), expert, args.seed)
        .map_err(anyhow::Error::msg)
        .context("building the envs")?;
    let cfg = ServerConfig {
        envs: args.envs,
        robot: robot.clone(),
        idle_timeout_s: args.idle_timeout,
        threads: args.threads.max(1),
    };
    let keys_cfg = KeysConfig {
        robot,
        idle_timeout_s: args.idle_timeout,
        ..KeysConfig::default()
    };
    let backend = args.backend;
    let rt = catchds::net::runtime()?;
    rt.block_on(async move {
        let session = args.zenoh.open().await?;
        let stats = match backend {
            Backend::Embedded => server::run(&session, ctx, cfg, shutdown_signal()).await?,
            Backend::Keys => keys::run(&session, ctx, keys_cfg, shutdown_signal()).await?,
        };
        eprintln!(
            "gym: {} resets, {} steps, {} batches, {} requests refused, {} envs reclaimed",
            stats.resets, stats.steps, stats.batches, stats.refused, stats.reclaimed
        );
        session.close().await.map_err(catchds::net::zenoh_error)?;
        Ok(())
    })
}
