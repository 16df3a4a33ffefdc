//! The main job (`catchds demo`): the iCub catching balls in the paper's three scenes, over
//! real Zenoh pub/sub; [`run`] runs the trials on a session, the CLI parses the flags and
//! prints.
//!
//! With [`Services::InProcess`] (the CLI's default) the physics service (lockstep clock) and the controller service run
//! as tasks of this process on one in-process Zenoh session with no listener and no
//! scouting: nothing to start, nothing on the network. With [`Services::Attached`] (`--attach`) the same trials run
//! against services found through the Zenoh configuration (`--connect`, `--zenoh-config`,
//! `ZENOH_CONFIG`); the physics service must run with `--clock lockstep` unless `--realtime`
//! is given here too.
//!
//! Each trial: `sim/reset` (scene, seed), then `sim/step` one control period at a time,
//! each step waiting for the controller's command stamped at the previous step's time, until
//! `sim/events` reports the end; then the trial waits until it has seen the controller's
//! answer to the last state, so that answer reaches the physics before the next reset
//! (arriving after it, a command of the old episode would be refused as stamped after the
//! new episode's clock, or, after a shorter episode, pass for the answer to the new
//! episode's first steps, and the physics would run ahead of the controller). Seeing it
//! here means the physics has it when both share this session or a router's link order; on
//! a direct peer link between them it is all but certain. With both handshakes,
//! the same seeds give the same trials in-process, across processes and across machines.
//! A step the physics had to take without the controller's answer is logged as a warning:
//! such a trial is not reproducible, and says so (`reproducible` in `trials.csv`,
//! `not_reproducible` in the summary). With `--attach`, a trial that fails because a
//! service went away (a crash, a restart) waits up to `--recover-s` (30 s) for the physics
//! and the controller to be alive again and runs again from its seed, twice at most;
//! failing that, the demo prints and writes the trials it completed and exits non-zero
//! with the reason. The trial's metrics come from what crossed the network
//! (the plans on `catch/plan`, the event), and its ground truth from an in-process replay
//! of the same scene and seed with the arm at rest: a trial is **catchable** when the true
//! ball path crosses the reachable workspace at a time the arm can make from rest (the same

mod judge;
mod output;
pub mod plot;
mod summary;
mod trial;

pub use judge::{Judge, Truth};
pub use output::{SummaryReport, TrialView, views, write};
pub use summary::{Misses, SceneSummary, Trial, percentiles, summarise, table};
pub use trial::Seen;

#[cfg(feature = "rerun")]
pub mod recording;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context as _;
use catchds_controller::catching::{CatcherConfig, CatcherModels};
use catchds_physics::scenario::Scenario;
use catchds_physics::service::{Clock, ServiceConfig};
use catchds_robot::Robot;
use catchds_schemas::keys::RobotName;
use zenoh::Session;

use crate::controller_service::{self, ControllerConfig, ControllerStats, SharedStats};
use crate::models::Uncertified;
use trial::{Wire, run_trial, trial_metrics, wait_alive};

/// Where the physics and the controller services of a demo run.
pub enum Services {
    /// As tasks of this process, on the demo's session; the controller with these models.
    InProcess {
        /// The catcher's models.
        models: Box<CatcherModels>,
        /// Whether a DS without a stability certificate may run.
        uncertified: Uncertified,
    },
    /// Elsewhere, found on the session's network. A trial that fails because one of them
    /// went away waits up to `recover` for both to be back, then runs again from its seed
    /// (twice at most).
    Attached {
        /// How long to wait for a lost service.
        recover: Duration,
    },
}

/// What a demo runs.
pub struct DemoConfig {
    /// The scenes, in order.
    pub scenes: Vec<Scenario>,
    /// Trials per scene (seeds `seed..seed + trials`).
    pub trials: usize,
    /// Seed of the first trial.
    pub seed: u64,
    /// The `{robot}` key segment.
    pub robot: RobotName,
    /// The arm and hand: the in-process services' and the judge's.
    pub arm: Robot,
    /// The in-process controller's settings; its catch settings are also the judge's.
    pub catcher: CatcherConfig,
    /// Pace the trials at the wall clock (the physics runs its realtime clock).
    pub realtime: bool,
    /// Keep what the plots draw (the predictions of the first [`plot::SHOWN`] trials of
    /// each scene).
    pub keep_for_plots: bool,
    /// Called with each trial as it completes, its predictions and ball observations kept
    /// (a recording's writer, `demo --record`); they are dropped after the call unless the
    /// plots draw them.
    pub on_trial: Option<TrialHook>,
}

/// What [`DemoConfig::on_trial`] is called with: the scene and the trial.
pub type TrialHook = Box<dyn Fn(&Scenario, &TrialRecord) + Send + Sync>;

/// A trial, its ground truth, and what crossed the network during it.
pub type TrialRecord = (Trial, Truth, Seen);

/// What a demo came to.
pub struct DemoRun {
    /// The trials of each scene, in seed order.
    pub results: BTreeMap<String, Vec<TrialRecord>>,
    /// Each scene's summary.
    pub summaries: BTreeMap<String, SceneSummary>,
    /// Why the run stopped before its last trial (a service that did not come back), if it
    /// did: the trials above are those completed.
    pub aborted: Option<anyhow::Error>,
}

impl DemoRun {
    /// Trials completed, over all scenes.
    pub fn completed(&self) -> usize {
        self.results.values().map(Vec::len).sum()
    }
}

/// The tasks of the in-process services, stopped by a `true` on the watch channel.
type Tasks = Vec<tokio::task::JoinHandle<anyhow::Result<()>>>;

/// Starts the physics and the controller services on `session` as tasks, if `services`
/// says they run in-process; returns the tasks and, for attached services, how long to wait
/// for a lost one.
fn start_services(
    session: &Session,
    cfg: &DemoConfig,
    services: Services,
    stats: &SharedStats,
    stop: &tokio::sync::watch::Receiver<bool>,
) -> (Tasks, Option<Duration>) {
    let (models, uncertified) = match services {
        Services::Attached { recover } => return (Vec::new(), Some(recover)),
        Services::InProcess { models, uncertified } => (models, uncertified),
    };
    let mut pcfg = ServiceConfig::new(cfg.arm.clone(), cfg.scenes[0].clone());
    pcfg.robot = cfg.robot.clone();
    pcfg.clock = if cfg.realtime {
        Clock::Realtime
    } else {
        Clock::Lockstep
    };
    pcfg.extra_scenarios = cfg.scenes.clone();
    pcfg.auto_reset_s = None;
    pcfg.seed = cfg.seed;
    let mut tasks: Tasks = Vec::new();
    let s = session.clone();
    let mut rx = stop.clone();
    tasks.push(tokio::spawn(async move {
        catchds_physics::service::run(&s, pcfg, async move {
            let _ = rx.wait_for(|v| *v).await;
        })
        .await
        .map(|_| ())
        .map_err(anyhow::Error::from)
    }));
    let ccfg = ControllerConfig {
        robot: cfg.robot.clone(),
        arm: cfg.arm.clone(),
        models: *models,
        catcher: cfg.catcher,
        uncertified,
    };
    let s = session.clone();
    let st = stats.clone();
    let mut rx = stop.clone();
    tasks.push(tokio::spawn(async move {
        controller_service::run(&s, ccfg, st, async move {
            let _ = rx.wait_for(|v| *v).await;
        })
        .await
    }));
    (tasks, None)
}

/// Waits up to `wait` for the physics and the controller services' liveliness tokens.
async fn wait_for_services(session: &Session, robot: &RobotName, wait: Duration) -> anyhow::Result<()> {
    wait_alive(session, robot, "physics", wait).await?;
    wait_alive(session, robot, "controller", wait).await
}

/// Runs the trials of `cfg` on `session` against `services`. An error before the first
/// trial (a service that never came up) is returned; one during the trials ends the run,
/// which is returned with what it completed and [`DemoRun::aborted`] set.
pub async fn run(session: &Session, cfg: &DemoConfig, services: Services) -> anyhow::Result<DemoRun> {
    let judge = Judge::new(&cfg.arm, cfg.catcher.catch)?;
    let stats = Arc::new(Mutex::new(ControllerStats::default()));
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let (mut tasks, recover) = start_services(session, cfg, services, &stats, &stop_rx);
    let wait = Duration::from_secs(if recover.is_some() { 10 } else { 30 });
    if let Err(e) = wait_for_services(session, &cfg.robot, wait).await {
        // An in-process service that stopped says why better than its silence does.
        for task in tasks.iter_mut().filter(|t| t.is_finished()) {
            if let Ok(Err(why)) = task.await {
                return Err(why.context("an in-process service stopped before it came up"));
            }
        }
        return Err(e);
    }
    let wire = Wire::declare(session, &cfg.robot, cfg.on_trial.is_some()).await?;
    let mut results: BTreeMap<String, Vec<TrialRecord>> = BTreeMap::new();
    let mut summaries = BTreeMap::new();
    // A trial that could not be run, even after waiting for the services (`--attach`):
    // the run stops there, and what was completed is still reported.
    let mut aborted: Option<anyhow::Error> = None;
    for scenario in &cfg.scenes {
        let ticks_before = stats.lock().unwrap_or_else(|p| p.into_inner()).tick_us.len();
        let scene = Scene {
            session,
            cfg,
            wire: &wire,
            judge: &judge,
            recover,
        };
        let rows = scene.run(scenario, &mut aborted).await?;
        let ticks: Vec<f64> = if recover.is_some() {
            Vec::new()
        } else {
            stats.lock().unwrap_or_else(|p| p.into_inner()).tick_us[ticks_before..].to_vec()
        };
        if !rows.is_empty() {
            let trials: Vec<Trial> = rows.iter().map(|r| r.0.clone()).collect();
            summaries.insert(scenario.name.clone(), summarise(&trials, &ticks));
            results.insert(scenario.name.clone(), rows);
        }
        if aborted.is_some() {
            break;
        }
    }
    let _ = stop_tx.send(true);
    for t in tasks {
        match t.await {
            Ok(Ok(())) => {}
            // The run's own error says more; keep the trials it completed.
            Ok(Err(e)) if aborted.is_some() => tracing::warn!("an in-process service: {e:#}"),
            Ok(Err(e)) => return Err(e),
            Err(e) => return Err(e.into()),
        }
    }
    Ok(DemoRun {
        results,
        summaries,
        aborted,
    })
}

/// What the trials of one scene run with.
struct Scene<'a> {
    session: &'a Session,
    cfg: &'a DemoConfig,
    wire: &'a Wire,
    judge: &'a Judge,
    /// How long to wait for a lost service (attached services only).
    recover: Option<Duration>,
}

impl Scene<'_> {
    /// The trials of `scenario`, with a progress bar. A trial that fails is run again from
    /// its seed once the services are back (attached services, twice at most); failing
    /// that, `aborted` says why and the trials before it are returned.
    async fn run(
        &self,
        scenario: &Scenario,
        aborted: &mut Option<anyhow::Error>,
    ) -> anyhow::Result<Vec<TrialRecord>> {
        let (cfg, robot) = (self.cfg, &self.cfg.robot);
        let pb = crate::progress::show(indicatif::ProgressBar::new(cfg.trials as u64));
        pb.set_style(
            indicatif::ProgressStyle::with_template("{msg:>8} [{bar:30}] {pos}/{len} {elapsed_precise}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        pb.set_message(scenario.name.clone());
        let mut rows = Vec::with_capacity(cfg.trials);
        for i in 0..cfg.trials {
            let seed = cfg.seed + i as u64;
            let truth = self.judge.truth(scenario, seed)?;
            let plotted = cfg.keep_for_plots && i < plot::SHOWN;
            let keep = plotted || cfg.on_trial.is_some();
            let what = || format!("trial {} of `{}` (seed {seed})", i + 1, scenario.name);
            let mut attempt = 0;
            let ran = loop {
                match run_trial(self.session, robot, self.wire, scenario, seed, cfg.realtime, keep).await {
                    Ok(x) => break Some(x),
                    Err(e) => match self.recover {
                        Some(recover) if attempt < 2 => {
                            attempt += 1;
                            // (Logs are drawn above the bar by progress::LogWriter.)
                            tracing::warn!(
                                "{}: {e:#}; waiting up to {} s for the physics and the controller, then running it again from its seed",
                                what(),
                                recover.as_secs_f64()
                            );
                            if let Err(why) = wait_for_services(self.session, robot, recover).await {
                                *aborted = Some(e.context(what()).context(format!("{why:#}")));
                                break None;
                            }
                        }
                        _ => {
                            *aborted = Some(e.context(what()));
                            break None;
                        }
                    },
                }
            };
            let Some((seen, end)) = ran else { break };
            let trial = trial_metrics(&scenario.name, seed, &truth, &seen, end);
            let mut record = (trial, truth, seen);
            if let Some(hook) = &cfg.on_trial {
                hook(scenario, &record);
                record.2.balls = Vec::new();
                if !plotted {
                    record.2.predictions = Vec::new();
                }
            }
            rows.push(record);
            pb.inc(1);
        }
        pb.finish_and_clear();
        Ok(rows)
    }
}

/// The Zenoh configuration of the in-process session: a peer with no listener, no
/// connection and no scouting, so nothing it carries leaves the process.
pub fn embedded_config() -> anyhow::Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\""),
        ("listen/endpoints", "[]"),
        ("connect/endpoints", "[]"),
        ("scouting/multicast/enabled", "false"),
    ] {
        c.insert_json5(k, v)
            .map_err(crate::net::zenoh_error)
            .with_context(|| format!("embedded zenoh config {k}"))?;
    }
    Ok(c)
}

/// The scenes `spec` names: `all`, a built-in name, a scenario TOML file, or a
/// comma-separated list of them.
pub fn scenes(spec: &str) -> anyhow::Result<Vec<Scenario>> {
    if spec == "all" {
        return Scenario::builtin_names()
            .iter()
            .map(|n| Scenario::builtin(n).map_err(anyhow::Error::from))
            .collect();
    }
    spec.split(',')
        .map(|s| {
            crate::scenes::load(s.trim()).with_context(|| {
                format!("--scenario {spec}: give throw, slope, wire or all, a comma-separated list of them, or a scenario .toml file")
            })
        })
        .collect()
}
