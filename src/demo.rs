//! `catchds demo`, the main job: the iCub catching balls in the
//! paper's three scenes, over real Zenoh pub/sub.
//!
//! Without `--attach` the physics service (lockstep clock) and the controller service run
//! as tasks of this process on one in-process Zenoh session with no listener and no
//! scouting: nothing to start, nothing on the network. With `--attach` the same trials run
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
//! test the catcher applies to its prediction, [`CatchPlanner`], on the true path).

use catchds_robot::stats::{quantile_of, wilson_95};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context as _, bail};
use catchds_controller::arm::{IkConfig, IkSolver};
use catchds_controller::arm::{ReachConfig, ReachModel};
use catchds_controller::catching::CatcherConfig;
use catchds_controller::catching::{CatchConfig, CatchPlanner};
use catchds_controller::object::PathPoint;
use catchds_physics::scenario::Scenario;
use catchds_physics::service::{Clock, ServiceConfig};
use catchds_physics::sim::Sim;
use catchds_robot::ArmVersion;
use catchds_robot::kinematics::ArmKinematics;
use catchds_schemas::codec::{self, Message};
use catchds_schemas::keys::{self, RobotName, ServiceName};
use catchds_schemas::messages::{
    BallPrediction, CatchPlan, EpisodeEvent, JointCommand, JointState, Outcome, Phase, ResetReply,
    ResetRequest, ServiceError, StepReply, StepRequest,
};
use serde::Serialize;
use zenoh::Session;

use crate::controller_service::{self, ControllerConfig, ControllerStats};
use crate::net::ZenohArgs;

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
    uncertified: crate::models::UncertifiedArgs,
}

/// One trial's result.
#[derive(Debug, Clone, Serialize)]
pub struct Trial {
    /// Scene.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Ground truth: the true path was catchable from rest.
    pub catchable: bool,
    /// The controller moved to catch (entered `reach`).
    pub attempted: bool,
    /// Outcome reported by the physics.
    pub outcome: Outcome,
    /// Why, from the physics.
    pub reason: String,
    /// First ball–hand contact − planned catch time \[s\].
    pub timing_error_s: Option<f64>,
    /// Distance from the first contact's ball position to the planned catch point \[m\].
    pub position_error_m: Option<f64>,
    /// Planned catch time (onset + T) \[s\].
    pub planned_catch_s: Option<f64>,
    /// First ball–hand contact \[s\].
    pub contact_s: Option<f64>,
    /// Episode length \[s\].
    pub end_s: f64,
    /// Lockstep, and every step had the controller's answer: the same seed gives this
    /// trial again. False when the physics had to step without the answer (a slow or
    /// lost controller) or the clock was the wall's (`--realtime`).
    pub reproducible: bool,
}

/// A scene's summary (the JSON of `--json`).
#[derive(Debug, Clone, Serialize)]
pub struct SceneSummary {
    /// Trials run.
    pub trials: usize,
    /// Catchable by the ground truth.
    pub catchable: usize,
    /// Caught (any trial).
    pub caught: usize,
    /// Caught among the catchable trials (the numerator of `success_rate`).
    pub caught_catchable: usize,
    /// Caught among the catchable / catchable.
    pub success_rate: f64,
    /// 95 % Wilson score interval of `success_rate` (NaNs when nothing is catchable).
    pub success_ci95: [f64; 2],
    /// Not catchable and not attempted.
    pub rejected_correctly: usize,
    /// `rejected_correctly` / not catchable.
    pub rejection_rate: f64,
    /// 95 % Wilson score interval of `rejection_rate`.
    pub rejection_ci95: [f64; 2],
    /// |timing error| p50 over caught-or-touched attempts \[ms\].
    pub timing_error_ms_p50: f64,
    /// |timing error| p95 \[ms\].
    pub timing_error_ms_p95: f64,
    /// Catch position error p50 \[mm\].
    pub position_error_mm_p50: f64,
    /// Controller tick p50 over the ticks that tracked, reached or closed (prediction,
    /// planning, timing, IK) \[µs\] (in-process only; NaN with `--attach`).
    pub tick_us_p50: f64,
    /// Controller tick p99 \[µs\].
    pub tick_us_p99: f64,
    /// The catchable trials that were not caught, by where they were lost.
    pub missed: Misses,
    /// Trials that are not reproducible ([`Trial::reproducible`]).
    pub not_reproducible: usize,
}

/// Where the catchable trials that were not caught were lost (the three counts add up to
/// `catchable − caught among the catchable`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Misses {
    /// The arm never moved: the catcher judged the ball not catchable.
    pub not_attempted: usize,
    /// The arm moved, but the ball never touched the hand.
    pub never_touched: usize,
    /// The ball touched the hand and was not held.
    pub dropped: usize,
}

impl Misses {
    /// Counts the catchable, uncaught trials of `trials` by where they were lost.
    pub fn of(trials: &[Trial]) -> Self {
        let mut m = Self::default();
        for t in trials
            .iter()
            .filter(|t| t.catchable && t.outcome != Outcome::Caught)
        {
            if !t.attempted {
                m.not_attempted += 1;
            } else if t.contact_s.is_none() {
                m.never_touched += 1;
            } else {
                m.dropped += 1;
            }
        }
        m
    }
}

/// (p50, p99) of `v` (NaN when empty).
pub fn percentiles(v: &[f64]) -> (f64, f64) {
    (quantile_of(v, 0.5), quantile_of(v, 0.99))
}

/// Ground truth of one trial: the true ball path with the arm at rest, and whether it is
/// catchable from rest.
pub struct Truth {
    /// Ball path every 20 ms until it reaches the ground, leaves or the episode ends.
    pub path: Vec<PathPoint>,
    /// Catchable from rest.
    pub catchable: bool,
}

use crate::catching::{ARM_SPAN_M, SHOULDER_M};

/// Step of the true path the judge plans on \[s\] (the simulated path, every control
/// period, refined on the Hermite interpolant of each period's two states).
const JUDGE_PATH_STEP_S: f64 = 0.005;

/// IK solves the judge may spend on one path (the catcher's planner: 3).
const JUDGE_IK_ATTEMPTS: usize = 200;

/// Judges catchability on the true path.
pub struct Judge {
    kin: ArmKinematics,
    reach: ReachModel,
    ik: IkSolver,
    cfg: CatchConfig,
}

impl Judge {
    /// With the catcher's own catch settings.
    pub fn new(cfg: CatchConfig) -> anyhow::Result<Self> {
        let kin = ArmKinematics::icub(ArmVersion::V2);
        let reach = ReachModel::build(&kin, &ReachConfig::default())?;
        let ik = IkSolver::new(kin.clone(), IkConfig::default())?;
        Ok(Self { kin, reach, ik, cfg })
    }

    /// Replays `scenario` with `seed` at rest and judges the true path.
    pub fn truth(&self, scenario: &Scenario, seed: u64) -> anyhow::Result<Truth> {
        let mut sim = Sim::new(scenario, seed)?;
        let hold = sim.hold_command();
        let periods = (scenario.max_duration_s() / catchds_physics::CONTROL_DT_S).ceil() as usize;
        let ground = scenario.world.ground_z_m + scenario.world.ball.radius_m + 0.005;
        let gravity = nalgebra::Vector3::new(0.0, 0.0, -scenario.world.gravity_m_s2);
        let k = scenario.world.ball.drag_per_mass();
        let mut path = Vec::with_capacity(periods + 1);
        // The simulated path, until the ball first touches the robot at rest (which would
        // not be where it is during a trial); from there on, free flight by the flight law.
        // Scene contacts before that (slope, obstacles, wire) are part of the truth.
        let mut free: Option<catchds_physics::BallState> = None;
        let mut t = 0.0;
        for _ in 0..periods {
            let b = free.unwrap_or_else(|| sim.true_ball());
            path.push(PathPoint {
                t_s: t,
                position_m: b.position_m,
                velocity_m_s: b.velocity_m_s,
            });
            if b.position_m.z < ground || (free.is_none() && sim.outcome().is_some()) {
                break;
            }
            let steps = catchds_physics::STEPS_PER_CONTROL;
            match free {
                Some(state) => {
                    free = Some(catchds_physics::ball::rk4_flight(
                        state, &gravity, k, 0.001, steps,
                    ));
                }
                None => {
                    let before = sim.true_ball();
                    sim.step_control(&hold)?;
                    let flight = catchds_physics::ball::rk4_flight(before, &gravity, k, 0.001, steps);
                    let jump = (sim.true_ball().velocity_m_s - flight.velocity_m_s).norm() > 0.05;
                    let near_arm = (before.position_m - SHOULDER_M).norm() < ARM_SPAN_M;
                    if jump && near_arm && !sim.on_wire() {
                        free = Some(flight);
                    }
                }
            }
            t += catchds_physics::CONTROL_DT_S;
        }
        let rest = self.kin.rest();
        let hand = self.kin.fk(&rest).position_m;
        // The whole episode is the horizon: the question is whether the path is catchable
        // at all from rest, not within the catcher's planning window. And the truth is not
        // held to the catcher's real-time budget: every point of the path every 5 ms is a
        // candidate, with as many IK solves as it takes. A throw that crosses a corner of
        // the workspace is in reach for only 20–40 ms, and with the periods' points and the
        // catcher's three solves the judge called 10 of 200 throws (seed 1) uncatchable
        // that the catcher then reached and touched, two of them caught.
        let mut cfg = self.cfg;
        cfg.max_catch_time_s = scenario.max_duration_s() + 1.0;
        cfg.direction_checks = usize::MAX;
        cfg.ik_attempts = JUDGE_IK_ATTEMPTS;
        let mut planner = CatchPlanner::new(cfg)?;
        let catchable = planner
            .plan(
                &refined(&path, JUDGE_PATH_STEP_S),
                0.0,
                &hand,
                &rest,
                &self.reach,
                &self.ik,
            )
            .is_ok();
        Ok(Truth { path, catchable })
    }
}

/// `path` with points every `step_s` in between its own, on the Hermite interpolant of
/// each pair (a contact inside a period shows as a smooth turn instead of a kink).
fn refined(path: &[PathPoint], step_s: f64) -> Vec<PathPoint> {
    let pieces = |a: &PathPoint, b: &PathPoint| ((b.t_s - a.t_s) / step_s).round().max(1.0) as usize;
    let len = path.windows(2).map(|p| pieces(&p[0], &p[1])).sum::<usize>() + 1;
    let mut out = Vec::with_capacity(len);
    for pair in path.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let n = pieces(a, b);
        out.extend((0..n).map(|i| a.hermite(b, a.t_s + (b.t_s - a.t_s) * i as f64 / n as f64)));
    }
    out.extend(path.last().copied());
    out
}

fn embedded_config() -> anyhow::Result<zenoh::Config> {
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

async fn ask<M: Message>(
    session: &Session,
    key: &str,
    payload: Vec<u8>,
    timeout: Duration,
) -> anyhow::Result<M> {
    let replies = session
        .get(key)
        .payload(payload)
        .timeout(timeout)
        .await
        .map_err(crate::net::zenoh_error)?;
    let reply = replies
        .recv_async()
        .await
        .map_err(|_| {
            anyhow::anyhow!(
                "no answer on {key} within {} s (the service is busy or gone, or a secured router's access control denies this user queries)",
                timeout.as_secs_f64()
            )
        })?;
    match reply.result() {
        Ok(sample) => Ok(codec::decode(&sample.payload().to_bytes())?),
        Err(err) => match codec::decode::<ServiceError>(&err.payload().to_bytes()) {
            Ok(e) => Err(anyhow::Error::new(e).context(format!("{key} refused the request"))),
            Err(_) => bail!("{key} answered an error: {:?}", err.payload().to_bytes()),
        },
    }
}

async fn wait_alive(
    session: &Session,
    robot: &RobotName,
    service: &str,
    timeout: Duration,
) -> anyhow::Result<()> {
    let key = keys::alive(robot, &ServiceName::new(service)?);
    let deadline = tokio::time::Instant::now() + timeout;
    while tokio::time::Instant::now() < deadline {
        let replies = session
            .liveliness()
            .get(&key)
            .timeout(Duration::from_millis(300))
            .await
            .map_err(crate::net::zenoh_error)?;
        if replies.recv_async().await.is_ok() {
            return Ok(());
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    bail!(
        "no {service} service answered on {key} within {} s: start `catchds {service}` (physics with --clock lockstep) or run without --attach",
        timeout.as_secs_f64()
    )
}

/// Drops whatever `sub` has queued, undecoded.
fn discard(sub: &Fifo) {
    while let Ok(Some(_)) = sub.try_recv() {}
}

fn drain<M: Message>(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
) -> Vec<M> {
    let mut out = Vec::new();
    while let Ok(Some(s)) = sub.try_recv() {
        if let Ok(m) = codec::decode::<M>(&s.payload().to_bytes()) {
            out.push(m);
        }
    }
    out
}

/// What crossed the network during one trial.
pub struct Seen {
    /// The controller's plans.
    pub plans: Vec<CatchPlan>,
    /// The ball paths the controller planned on (`catch/prediction`), kept for the trials
    /// the plots draw ([`crate::demo_plot::SHOWN`] per scene, with `--out`), else empty.
    pub predictions: Vec<BallPrediction>,
    /// The end-of-episode event.
    pub event: Option<EpisodeEvent>,
    /// The joint states.
    pub states: Vec<JointState>,
    /// Whether the trial can be had again from its seed ([`Trial::reproducible`]).
    pub reproducible: bool,
}

/// Index ranges (first, last) of the runs of consecutive `reach` plans.
fn reach_runs(plans: &[CatchPlan]) -> Vec<(usize, usize)> {
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for (i, p) in plans.iter().enumerate() {
        if p.phase != Phase::Reach {
            continue;
        }
        match runs.last_mut() {
            Some(r) if r.1 + 1 == i => r.1 = i,
            _ => runs.push((i, i)),
        }
    }
    runs
}

fn trial_metrics(scenario: &str, seed: u64, truth: &Truth, seen: &Seen, end_s: f64) -> Trial {
    // The plans of this episode: from its first stamp-0 plan on.
    let start = seen.plans.iter().rposition(|p| p.stamp_s <= 1e-9).unwrap_or(0);
    let plans = &seen.plans[start..];
    let moving = |p: &CatchPlan| matches!(p.phase, Phase::Reach | Phase::Close | Phase::Hold);
    let (outcome, reason, contact, at) = match &seen.event {
        Some(e) => (e.outcome, e.reason.clone(), e.contact_time_s, e.catch_position_m),
        None => (Outcome::Missed, "no event received".to_string(), None, None),
    };
    // The catcher may reach more than once (it re-plans after a rejection or a failed
    // grasp): time the reach that led to the first contact, the last one begun before it.
    let reaches = reach_runs(plans);
    let run = reaches
        .iter()
        .rev()
        .find(|r| contact.is_none_or(|c| plans[r.0].stamp_s <= c))
        .or(reaches.first());
    let onset = run.map(|r| plans[r.0].stamp_s);
    let last_reach = run.map(|r| &plans[r.1]);
    let planned = onset.zip(last_reach).map(|(o, p)| o + p.duration_s);
    let timing_error_s = planned.zip(contact).map(|(p, c)| c - p);
    let position_error_m = last_reach.zip(at).map(|(p, a)| {
        let d = [a[0] - p.target[0], a[1] - p.target[1], a[2] - p.target[2]];
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    });
    Trial {
        scenario: scenario.to_string(),
        seed,
        catchable: truth.catchable,
        attempted: plans.iter().any(moving),
        outcome,
        reason,
        timing_error_s,
        position_error_m,
        planned_catch_s: planned,
        contact_s: contact,
        end_s,
        reproducible: seen.reproducible,
    }
}

fn summarise(trials: &[Trial], tick_us: &[f64]) -> SceneSummary {
    let catchable = trials.iter().filter(|t| t.catchable).count();
    let caught = trials.iter().filter(|t| t.outcome == Outcome::Caught).count();
    let caught_catchable = trials
        .iter()
        .filter(|t| t.catchable && t.outcome == Outcome::Caught)
        .count();
    let uncatchable = trials.len() - catchable;
    let rejected = trials.iter().filter(|t| !t.catchable && !t.attempted).count();
    let timing: Vec<f64> = trials
        .iter()
        .filter(|t| t.attempted)
        .filter_map(|t| t.timing_error_s.map(|e| e.abs() * 1e3))
        .collect();
    let pos: Vec<f64> = trials
        .iter()
        .filter(|t| t.attempted)
        .filter_map(|t| t.position_error_m.map(|e| e * 1e3))
        .collect();
    let (t50, t99) = percentiles(tick_us);
    SceneSummary {
        trials: trials.len(),
        catchable,
        caught,
        caught_catchable,
        success_rate: if catchable > 0 {
            caught_catchable as f64 / catchable as f64
        } else {
            f64::NAN
        },
        success_ci95: wilson_95(caught_catchable, catchable),
        rejected_correctly: rejected,
        rejection_rate: if uncatchable > 0 {
            rejected as f64 / uncatchable as f64
        } else {
            f64::NAN
        },
        rejection_ci95: wilson_95(rejected, uncatchable),
        timing_error_ms_p50: quantile_of(&timing, 0.5),
        timing_error_ms_p95: quantile_of(&timing, 0.95),
        position_error_mm_p50: quantile_of(&pos, 0.5),
        tick_us_p50: t50,
        tick_us_p99: t99,
        missed: Misses::of(trials),
        not_reproducible: trials.iter().filter(|t| !t.reproducible).count(),
    }
}

fn scenes(spec: &str) -> anyhow::Result<Vec<Scenario>> {
    if spec == "all" {
        return Scenario::builtin_names()
            .iter()
            .map(|n| Scenario::builtin(n).map_err(anyhow::Error::from))
            .collect();
    }
    spec.split(',')
        .map(|s| {
            crate::physics_cmd::load_scenario(s.trim()).with_context(|| {
                format!("--scenario {spec}: give throw, slope, wire or all, a comma-separated list of them, or a scenario .toml file")
            })
        })
        .collect()
}

type Fifo = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

struct Wire {
    events: Fifo,
    plans: Fifo,
    predictions: Fifo,
    states: Fifo,
    commands: Fifo,
}

/// Waits until `sub` delivers a command stamped at or after `stamp_s`; false on timeout.
async fn command_seen(sub: &Fifo, stamp_s: f64, timeout: Duration) -> bool {
    let deadline = tokio::time::Instant::now() + timeout;
    while let Ok(Ok(sample)) = tokio::time::timeout_at(deadline, sub.recv_async()).await {
        if let Ok(c) = codec::decode::<JointCommand>(&sample.payload().to_bytes())
            && c.stamp_s >= stamp_s - 1e-9
        {
            return true;
        }
    }
    false
}

/// Runs one trial over the keys; returns what was seen (the predictions only if
/// `keep_predictions`) and the end time.
async fn run_trial(
    session: &Session,
    robot: &RobotName,
    wire: &Wire,
    scenario: &Scenario,
    seed: u64,
    realtime: bool,
    keep_predictions: bool,
) -> anyhow::Result<(Seen, f64)> {
    let timeout = Duration::from_secs(10);
    let _ = drain::<CatchPlan>(&wire.plans);
    discard(&wire.predictions);
    let _ = drain::<EpisodeEvent>(&wire.events);
    let _ = drain::<JointState>(&wire.states);
    let _ = drain::<JointCommand>(&wire.commands);
    let reset: ResetReply = ask(
        session,
        &keys::sim_reset(robot),
        codec::encode(&ResetRequest::new(scenario.name.clone(), seed)),
        timeout,
    )
    .await?;
    let episode = reset.episode;
    let limit = scenario.max_duration_s() + 1.0;
    let mut t = reset.stamp_s;
    let mut end = t;
    let mut event = None;
    let mut late = 0usize;
    if realtime {
        let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(limit + 2.0);
        while event.is_none() && tokio::time::Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(20)).await;
            event = drain::<EpisodeEvent>(&wire.events)
                .into_iter()
                .find(|e| e.episode == episode);
        }
        end = event.as_ref().map_or(limit, |e| e.stamp_s);
    } else {
        while t < limit {
            let reply: StepReply = ask(
                session,
                &keys::sim_step(robot),
                codec::encode(&StepRequest::new(1).after_command(t)),
                timeout,
            )
            .await?;
            late += usize::from(reply.command_late);
            t = reply.stamp_s;
            end = t;
            if reply.outcome.is_some() {
                break;
            }
        }
        if late > 0 {
            tracing::warn!(
                scenario = scenario.name.as_str(),
                seed,
                late,
                "the physics stepped {late} time(s) without the controller's answer; this trial is not reproducible"
            );
        }
        // The physics waits up to its command_wait_s (default 1 s) for an answer; so do we.
        if !command_seen(&wire.commands, t, Duration::from_secs(1)).await {
            tracing::warn!(
                scenario = scenario.name.as_str(),
                seed,
                "no controller answer to the last state (t = {t} s) within 1 s"
            );
        }
        // The event was published before the step's reply; give it a moment on a network.
        for _ in 0..50 {
            event = drain::<EpisodeEvent>(&wire.events)
                .into_iter()
                .find(|e| e.episode == episode);
            if event.is_some() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
    // Plans of the last tick may still be in flight.
    tokio::time::sleep(Duration::from_millis(5)).await;
    let plans = drain::<CatchPlan>(&wire.plans);
    let predictions = if keep_predictions {
        drain::<BallPrediction>(&wire.predictions)
    } else {
        discard(&wire.predictions);
        Vec::new()
    };
    let states = drain::<JointState>(&wire.states);
    Ok((
        Seen {
            plans,
            predictions,
            event,
            states,
            reproducible: !realtime && late == 0,
        },
        end,
    ))
}

/// Runs `catchds demo`.
pub fn demo(args: DemoArgs) -> anyhow::Result<()> {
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
    let scenes = scenes(&args.scenario)?;
    if let Some(dir) = &args.out {
        crate::outputs::dir("--out", dir)?;
    }
    if !(args.recover_s.is_finite() && (0.0..=3600.0).contains(&args.recover_s)) {
        bail!("--recover-s {}: give seconds, 0 to 3600", args.recover_s);
    }
    if !args.attach && args.zenoh.is_set() {
        tracing::warn!(
            "--connect, --listen, --zenoh-config (ZENOH_CONFIG) and --mode apply only with --attach; \
             this demo runs its own in-process session and ignores them"
        );
    }
    let robot = RobotName::new(&args.robot).map_err(anyhow::Error::from)?;
    let catcher_cfg = CatcherConfig {
        accept_ticks: args.accept_ticks,
        ..CatcherConfig::default()
    };
    let judge = Judge::new(catcher_cfg.catch)?;
    let uncertified = args.uncertified.policy(&robot)?;
    if args.attach && args.uncertified.allow_uncertified {
        tracing::warn!(
            "--allow-uncertified applies to the in-process controller; with --attach the attached controller has its own flags"
        );
    }
    let models = if args.attach {
        None
    } else {
        Some(crate::models::load_or_train(
            &crate::models::dir(&args.models),
            uncertified,
        )?)
    };
    let rt = crate::net::runtime()?;
    let stats = Arc::new(Mutex::new(ControllerStats::default()));
    let (results, summaries, aborted) = rt.block_on(async {
        let session = if args.attach {
            args.zenoh.open().await?
        } else {
            zenoh::open(embedded_config()?)
                .await
                .map_err(crate::net::zenoh_error)
                .context("opening the in-process zenoh session")?
        };
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let mut tasks = Vec::new();
        if let Some(models) = models {
            let mut pcfg = ServiceConfig::new(scenes[0].clone());
            pcfg.robot = robot.clone();
            pcfg.clock = if args.realtime {
                Clock::Realtime
            } else {
                Clock::Lockstep
            };
            pcfg.extra_scenarios = scenes.clone();
            pcfg.auto_reset_s = None;
            pcfg.seed = args.seed;
            let s = session.clone();
            let mut rx = stop_rx.clone();
            tasks.push(tokio::spawn(async move {
                catchds_physics::service::run(&s, pcfg, async move {
                    let _ = rx.wait_for(|v| *v).await;
                })
                .await
                .map(|_| ())
                .map_err(anyhow::Error::from)
            }));
            let ccfg = ControllerConfig {
                robot: robot.clone(),
                models,
                catcher: catcher_cfg,
                uncertified,
            };
            let s = session.clone();
            let st = stats.clone();
            let mut rx = stop_rx.clone();
            tasks.push(tokio::spawn(async move {
                controller_service::run(&s, ccfg, st, async move {
                    let _ = rx.wait_for(|v| *v).await;
                })
                .await
            }));
        }
        let wait = Duration::from_secs(if args.attach { 10 } else { 30 });
        let alive = async {
            wait_alive(&session, &robot, "physics", wait).await?;
            wait_alive(&session, &robot, "controller", wait).await
        };
        if let Err(e) = alive.await {
            // An in-process service that stopped says why better than its silence does.
            for task in tasks.iter_mut().filter(|t| t.is_finished()) {
                if let Ok(Err(why)) = task.await {
                    return Err(why.context("an in-process service stopped before it came up"));
                }
            }
            return Err(e);
        }
        let z = crate::net::zenoh_error::<zenoh::Error>;
        // Deep queues: they are drained once per trial, and a full FIFO would block the
        // publisher (the physics service) until it is drained.
        let fifo = || zenoh::handlers::FifoChannel::new(1 << 16);
        let wire = Wire {
            events: session
                .declare_subscriber(keys::sim_events(&robot))
                .with(fifo())
                .await
                .map_err(z)?,
            plans: session
                .declare_subscriber(keys::catch_plan(&robot))
                .with(fifo())
                .await
                .map_err(z)?,
            predictions: session
                .declare_subscriber(keys::catch_prediction(&robot))
                .with(fifo())
                .await
                .map_err(z)?,
            states: session
                .declare_subscriber(keys::joint_state(&robot))
                .with(fifo())
                .await
                .map_err(z)?,
            commands: session
                .declare_subscriber(keys::joint_command(&robot))
                .with(fifo())
                .await
                .map_err(z)?,
        };
        let mut results: BTreeMap<String, Vec<(Trial, Truth, Seen)>> = BTreeMap::new();
        let mut summaries = BTreeMap::new();
        // A trial that could not be run, even after waiting for the services (`--attach`):
        // the run stops there, and what was completed is still reported.
        let mut aborted: Option<anyhow::Error> = None;
        let recover = Duration::from_secs_f64(args.recover_s);
        for scenario in &scenes {
            let pb = crate::progress::show(indicatif::ProgressBar::new(args.trials as u64));
            pb.set_style(
                indicatif::ProgressStyle::with_template("{msg:>8} [{bar:30}] {pos}/{len} {elapsed_precise}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            pb.set_message(scenario.name.clone());
            let ticks_before = stats.lock().unwrap_or_else(|p| p.into_inner()).tick_us.len();
            let mut rows = Vec::with_capacity(args.trials);
            for i in 0..args.trials {
                let seed = args.seed + i as u64;
                let truth = judge.truth(scenario, seed)?;
                let keep = args.out.is_some() && i < crate::demo_plot::SHOWN;
                let what = || format!("trial {} of `{}` (seed {seed})", i + 1, scenario.name);
                let mut attempt = 0;
                let ran = loop {
                    match run_trial(&session, &robot, &wire, scenario, seed, args.realtime, keep).await {
                        Ok(x) => break Some(x),
                        Err(e) if args.attach && attempt < 2 => {
                            attempt += 1;
                            // (Logs are drawn above the bar by progress::LogWriter.)
                            tracing::warn!(
                                "{}: {e:#}; waiting up to {} s for the physics and the controller, then running it again from its seed",
                                what(),
                                args.recover_s
                            );
                            let back = async {
                                wait_alive(&session, &robot, "physics", recover).await?;
                                wait_alive(&session, &robot, "controller", recover).await
                            };
                            if let Err(why) = back.await {
                                aborted = Some(e.context(what()).context(format!("{why:#}")));
                                break None;
                            }
                        }
                        Err(e) => {
                            aborted = Some(e.context(what()));
                            break None;
                        }
                    }
                };
                let Some((seen, end)) = ran else { break };
                let trial = trial_metrics(&scenario.name, seed, &truth, &seen, end);
                rows.push((trial, truth, seen));
                pb.inc(1);
            }
            pb.finish_and_clear();
            let ticks: Vec<f64> = if args.attach {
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
        session.close().await.map_err(crate::net::zenoh_error)?;
        anyhow::Ok((results, summaries, aborted))
    })?;

    // The table on stdout, unless stdout carries the JSON.
    if args.json {
        eprint!("{}", table(&summaries));
    } else {
        print!("{}", table(&summaries));
    }
    if let Some(dir) = &args.out {
        write_outputs(dir, &results, &summaries)?;
        eprintln!("wrote {}", dir.display());
    }
    if args.json {
        println!("{}", serde_json::json!({ "scenarios": summaries }));
    }
    if let Some(e) = aborted {
        let done: usize = results.values().map(Vec::len).sum();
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

fn fmt(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "–".to_string()
    }
}

/// The summary table and the misses lines under it.
fn table(summaries: &BTreeMap<String, SceneSummary>) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<7} {:>6} {:>9} {:>6} {:>12} {:>8} {:>11} {:>9} {:>13} {:>13} {:>9} {:>13}",
        "scene",
        "trials",
        "catchable",
        "caught",
        "of catchable",
        "success",
        "95% CI",
        "rejected",
        "timing p50/95",
        "pos err p50",
        "tick p50",
        "tick p99"
    );
    for (name, s) in summaries {
        let _ = writeln!(
            out,
            "{:<7} {:>6} {:>9} {:>6} {:>12} {:>7}% {:>11} {:>4}/{:<4} {:>6}/{:<3} ms {:>10} mm {:>6} µs {:>10} µs",
            name,
            s.trials,
            s.catchable,
            s.caught,
            s.caught_catchable,
            fmt(s.success_rate * 100.0, 1),
            format!(
                "{}–{}%",
                fmt(s.success_ci95[0] * 100.0, 0),
                fmt(s.success_ci95[1] * 100.0, 0)
            ),
            s.rejected_correctly,
            s.trials - s.catchable,
            fmt(s.timing_error_ms_p50, 0),
            fmt(s.timing_error_ms_p95, 0),
            fmt(s.position_error_mm_p50, 0),
            fmt(s.tick_us_p50, 0),
            fmt(s.tick_us_p99, 0)
        );
    }
    for (name, s) in summaries {
        let m = &s.missed;
        let lost = m.not_attempted + m.never_touched + m.dropped;
        if lost > 0 {
            let _ = writeln!(
                out,
                "{name}: {lost} catchable missed: {} not attempted, {} reached for but never touched, {} touched and dropped",
                m.not_attempted, m.never_touched, m.dropped
            );
        }
    }
    out
}

fn write_outputs(
    dir: &Path,
    results: &BTreeMap<String, Vec<(Trial, Truth, Seen)>>,
    summaries: &BTreeMap<String, SceneSummary>,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut csv = String::from(
        "scenario,seed,catchable,attempted,outcome,timing_error_s,position_error_m,planned_catch_s,contact_s,end_s,reason,reproducible\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
    for rows in results.values() {
        for (t, _, _) in rows {
            csv.push_str(&format!(
                "{},{},{},{},{:?},{},{},{},{},{},\"{}\",{}\n",
                t.scenario,
                t.seed,
                t.catchable,
                t.attempted,
                t.outcome,
                opt(t.timing_error_s),
                opt(t.position_error_m),
                opt(t.planned_catch_s),
                opt(t.contact_s),
                t.end_s,
                t.reason.replace('"', "'"),
                t.reproducible
            ));
        }
    }
    std::fs::write(dir.join("trials.csv"), csv)?;
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&serde_json::json!({ "scenarios": summaries }))?,
    )?;
    crate::demo_plot::write(
        dir,
        results.iter().map(|(k, v)| (k.as_str(), v.as_slice())),
        summaries,
    )?;
    Ok(())
}

/// What the plots need of a trial.
pub struct TrialView<'a> {
    /// The trial.
    pub trial: &'a Trial,
    /// The true ball path.
    pub truth: &'a [PathPoint],
    /// Planned catch points over time: (stamp, target position).
    pub plans: Vec<(f64, [f64; 3])>,
    /// The ball paths the controller planned on, oldest first.
    pub predictions: &'a [BallPrediction],
    /// Joint states seen (for the hand's path by FK).
    pub states: &'a [JointState],
}

/// Views of the trials of one scene for plotting.
pub fn views(rows: &[(Trial, Truth, Seen)]) -> Vec<TrialView<'_>> {
    rows.iter()
        .map(|(t, truth, seen)| TrialView {
            trial: t,
            truth: &truth.path,
            plans: seen
                .plans
                .iter()
                .filter(|p| p.catchable)
                .map(|p| (p.stamp_s, [p.target[0], p.target[1], p.target[2]]))
                .collect(),
            predictions: &seen.predictions,
            states: &seen.states,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::Vector3;

    fn trial(catchable: bool, attempted: bool, outcome: Outcome, contact_s: Option<f64>) -> Trial {
        Trial {
            scenario: "throw".into(),
            seed: 1,
            catchable,
            attempted,
            outcome,
            reason: String::new(),
            timing_error_s: None,
            position_error_m: None,
            planned_catch_s: None,
            contact_s,
            end_s: 1.0,
            reproducible: true,
        }
    }

    #[test]
    fn misses_sort_the_uncaught_catchable_trials_by_where_they_were_lost() {
        let trials = [
            trial(true, true, Outcome::Caught, Some(0.5)),
            trial(true, false, Outcome::Missed, None),
            trial(true, false, Outcome::Missed, Some(0.7)),
            trial(true, true, Outcome::Missed, None),
            trial(true, true, Outcome::Missed, Some(0.6)),
            trial(true, true, Outcome::Missed, Some(0.6)),
            // Not catchable: no miss, whatever happened.
            trial(false, true, Outcome::Missed, Some(0.6)),
            trial(false, false, Outcome::Missed, None),
        ];
        let m = Misses::of(&trials);
        assert_eq!(
            m,
            Misses {
                not_attempted: 2,
                never_touched: 1,
                dropped: 2
            }
        );
        let s = summarise(&trials, &[]);
        assert_eq!(s.missed, m);
        let caught = trials
            .iter()
            .filter(|t| t.catchable && t.outcome == Outcome::Caught)
            .count();
        assert_eq!(
            m.not_attempted + m.never_touched + m.dropped,
            s.catchable - caught
        );
    }

    #[test]
    fn refined_puts_a_point_every_step_on_the_interpolant() {
        // Two 20 ms periods and one of 10 ms, refined to 5 ms: 4 + 4 + 2 pieces, 11 points.
        let at = |t: f64| PathPoint {
            t_s: t,
            position_m: Vector3::new(t, 0.0, -4.905 * t * t),
            velocity_m_s: Vector3::new(1.0, 0.0, -9.81 * t),
        };
        let path = [at(0.0), at(0.02), at(0.04), at(0.05)];
        let out = refined(&path, 0.005);
        assert_eq!(out.len(), 11);
        for (i, p) in out.iter().enumerate() {
            assert!((p.t_s - 0.005 * i as f64).abs() < 1e-12, "point {i} at {}", p.t_s);
            // A parabola is a cubic: the interpolant is exact.
            assert!((p.position_m - at(p.t_s).position_m).norm() < 1e-12, "point {i}");
        }
    }
}
