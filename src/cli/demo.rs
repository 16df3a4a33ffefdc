//! `catchds demo`: the flags of the main job, checked and named in errors; the trials run in
//! [`catchds::demo::run`]; the table, the files and the JSON written here.

use catchds_robot::Robot;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, bail};
use catchds::demo::{self, DemoConfig, Services};
use catchds_controller::catching::CatcherConfig;
use catchds_schemas::keys::RobotName;

use super::ZenohArgs;

/// `catchds demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// Scene: throw, slope, wire, all, a comma-separated list of them, or a scenario TOML
    /// file.
    #[arg(long, default_value = "all")]
    scenario: String,
    /// Seeded trials per scene.
    #[arg(long, default_value_t = 20, allow_negative_numbers = true)]
    trials: usize,
    /// Seed of the first trial (trial i uses seed + i).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Directory for per-trial CSV, summary JSON and PNG plots (without it, no files are
    /// written).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Record every trial in 3-D for Rerun (`rerun FILE.rrd` opens it; cargo feature
    /// `rerun`): one entity tree per trial, written by a thread of its own while the
    /// trials run.
    #[arg(long, value_name = "FILE.rrd")]
    record: Option<PathBuf>,
    /// With `--record`: log at most this many joint states, ball positions, plans and
    /// predictions a second (default: every one, 50 Hz, the ball at 100 Hz); events and
    /// phase changes are always logged.
    #[arg(long, value_name = "HZ", requires = "record", allow_negative_numbers = true)]
    record_rate: Option<f64>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Run against services already running elsewhere, found through the Zenoh flags
    /// (`--connect`, `--listen`, `--zenoh-config`, `--mode`; without `--attach` they are
    /// ignored: the demo runs on its own in-process session).
    #[arg(long)]
    attach: bool,
    /// With `--attach`: when a trial fails because a service went away, wait this long for
    /// the physics and the controller to come back, then run the trial again from its seed
    /// (twice at most); failing that, write the trials completed so far and exit non-zero.
    #[arg(
        long = "recover-s",
        default_value_t = 30.0,
        value_name = "SECONDS",
        allow_negative_numbers = true
    )]
    recover_s: f64,
    /// Pace the trials at the wall clock (the physics runs its realtime clock).
    #[arg(long)]
    realtime: bool,
    /// Model directory, relative to the working directory (default: target/models; missing
    /// models are trained from the shipped data/ and written there).
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    /// The `{robot}` key segment.
    #[arg(long, default_value = "icubSim")]
    robot: String,
    /// Consecutive "catchable" verdicts before the arm moves: 1 starts at once (a plan
    /// with the palm tilted beyond 11° waits for 10 anyway); more leaves more uncatchable
    /// balls alone but starts later and catches fewer (controller/CATCHER.md).
    #[arg(long, default_value_t = 1, value_name = "N", value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    accept_ticks: usize,
    #[command(flatten)]
    uncertified: super::UncertifiedArgs,
}

/// The writer of `--record`: the hook the trials call, and its thread.
type Recording = (demo::TrialHook, std::thread::JoinHandle<anyhow::Result<u64>>);

#[cfg(feature = "rerun")]
fn record(
    path: Option<&std::path::Path>,
    rate_hz: Option<f64>,
    arm: &Robot,
    scenes: &[catchds_physics::Scenario],
) -> anyhow::Result<Option<Recording>> {
    let Some(path) = path else { return Ok(None) };
    let world = scenes.first().map(|s| s.world).unwrap_or_default();
    let recorder = catchds::viz::recorder(&catchds::viz::Sink::File(path.to_path_buf()), false, arm, &world)?
        .with_rate(rate_hz);
    Ok(Some(demo::recording::writer(recorder)))
}

#[cfg(not(feature = "rerun"))]
fn record(
    path: Option<&std::path::Path>,
    _rate_hz: Option<f64>,
    _arm: &Robot,
    _scenes: &[catchds_physics::Scenario],
) -> anyhow::Result<Option<Recording>> {
    match path {
        Some(_) => Err(super::rerun_unavailable("demo --record")),
        None => Ok(None),
    }
}

/// Runs `catchds demo`.
pub fn run(args: DemoArgs, arm: &Robot) -> anyhow::Result<()> {
    if args.trials == 0 || args.trials > 100_000 {
        bail!("--trials {}: give 1..=100000", args.trials);
    }
    if args.seed.checked_add(args.trials as u64 - 1).is_none() {
        bail!(
            "--seed {} --trials {}: trial i uses seed + i, and the last seed would pass 2^64 - 1; give a seed of at most {}",
            args.seed,
            args.trials,
            u64::MAX - (args.trials as u64 - 1)
        );
    }
    let scenes = demo::scenes(&args.scenario)?;
    if let Some(dir) = &args.out {
        catchds::outputs::dir("--out", dir)?;
    }
    if let Some(path) = &args.record {
        catchds::outputs::file("--record", path)?;
    }
    if let Some(hz) = args.record_rate
        && !(hz.is_finite() && (0.1..=1000.0).contains(&hz))
    {
        bail!("--record-rate {hz}: give samples a second, 0.1 to 1000");
    }
    if !(args.recover_s.is_finite() && (0.0..=3600.0).contains(&args.recover_s)) {
        bail!("--recover-s {}: give seconds, 0 to 3600", args.recover_s);
    }
    if !args.attach && args.zenoh.is_set() {
        tracing::warn!(
            "--connect, --listen, --zenoh-config (ZENOH_CONFIG), --mode and --tls-* apply only with --attach; \
             this demo runs its own in-process session and ignores them"
        );
    }
    let robot = RobotName::new(&args.robot).map_err(anyhow::Error::from)?;
    let uncertified = args.uncertified.policy(&robot)?;
    if args.attach && args.uncertified.allow_uncertified {
        tracing::warn!(
            "--allow-uncertified applies to the in-process controller; with --attach the attached controller has its own flags"
        );
    }
    let services = if args.attach {
        Services::Attached {
            recover: Duration::from_secs_f64(args.recover_s),
        }
    } else {
        Services::InProcess {
            models: Box::new(catchds::models::load_or_train(
                &catchds::models::dir(&args.models),
                uncertified,
            )?),
            uncertified,
        }
    };
    // Opened once the models are in hand: a run refused before has written no file.
    let (on_trial, writer) = record(args.record.as_deref(), args.record_rate, arm, &scenes)?.unzip();
    let cfg = DemoConfig {
        scenes,
        trials: args.trials,
        seed: args.seed,
        robot,
        arm: arm.clone(),
        catcher: CatcherConfig {
            accept_ticks: args.accept_ticks,
            ..CatcherConfig::default()
        },
        realtime: args.realtime,
        keep_for_plots: args.out.is_some(),
        on_trial,
    };
    let rt = catchds::net::runtime()?;
    let run = rt.block_on(async {
        let session = if args.attach {
            args.zenoh.open().await?
        } else {
            zenoh::open(demo::embedded_config()?)
                .await
                .map_err(catchds::net::zenoh_error)
                .context("opening the in-process zenoh session")?
        };
        let run = demo::run(&session, &cfg, services).await?;
        session.close().await.map_err(catchds::net::zenoh_error)?;
        anyhow::Ok(run)
    });

    // The hook's sender goes with the config: the writer finishes the file and ends. A
    // recording that failed is said after the trials' own outputs are written.
    drop(cfg);
    let recorded = match (writer, &args.record) {
        (Some(writer), Some(path)) => Some(
            writer
                .join()
                .map_err(|_| anyhow::anyhow!("the recording thread panicked"))
                .and_then(|r| r)
                .map(|logged| {
                    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
                    eprintln!(
                        "recorded {} ({logged} messages, {:.2} MB)",
                        path.display(),
                        bytes as f64 / 1e6
                    );
                })
                .with_context(|| format!("--record {}", path.display())),
        ),
        _ => None,
    };
    let run = run?;

    // The table on stdout, unless stdout carries the JSON.
    if args.json {
        eprint!("{}", demo::table(&run.summaries));
    } else {
        print!("{}", demo::table(&run.summaries));
    }
    if let Some(dir) = &args.out {
        demo::write(arm, dir, &run)?;
        eprintln!("wrote {}", dir.display());
    }
    if args.json {
        println!(
            "{}",
            catchds::outputs::json(&demo::SummaryReport::new(&run.summaries))?
        );
    }
    if let Some(Err(e)) = recorded {
        return Err(e);
    }
    if let Some(e) = run.aborted {
        let done: usize = run.results.values().map(Vec::len).sum();
        let kept = args
            .out
            .as_ref()
            .map_or(String::new(), |d| format!(", written to {}", d.display()));
        return Err(e.context(format!(
            "the demo stopped after {done} completed trials (reported above{kept})"
        )));
    }
    Ok(())
}
