//! The controller service (issue 6, deliverable 5): the [`Catcher`] behind the robot's keys.
//!
//! Subscribes `catchds/{robot}/ball/observation` and `catchds/{robot}/right_arm/state`,
//! publishes `catchds/{robot}/right_arm/command` (50 Hz) and `catchds/{robot}/catch/plan`,
//! and holds the liveliness token `catchds/@alive/{robot}/controller`. It is driven by the
//! joint-state stream alone: it ticks on the first state at or after each 20 ms boundary of
//! the states' own clock and stamps its command with that state's stamp, so it runs the
//! same against the realtime physics, the lockstep physics (which waits for that stamp) and
//! the real robot. Nothing in it knows whether `{robot}` is simulated.
//!
//! A state stamped earlier than the one before, or a ball observation stamped more than
//! 0.25 s before the one before, means the other side restarted (a new episode, or the
//! physics service restarted): the catcher is reset. A state stamped the same as the one
//! the last command answered is answered again, with the same targets and plan (a lockstep
//! physics whose clock restarted at that stamp, e.g. a new physics process reset at t = 0
//! after publishing its first state at t = 0, waits for that answer). Malformed payloads and
//! refused observations are counted and logged (the first ten, then every hundredth) and
//! change nothing.

use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use catchds_controller::catcher::{Catcher, CatcherConfig, CatcherModels};
use catchds_schemas::codec::{self, ENCODING};
use catchds_schemas::keys::{self, RobotName, ServiceName};
use catchds_schemas::messages::{BallObservation, JointCommand, JointState, Phase};
use catchds_schemas::robot::BOARD_DOF;
use zenoh::Session;

/// A ball-observation clock that jumps back by more than this means the other side
/// restarted \[s\].
const RESTART_JUMP_S: f64 = 0.25;

/// What the controller service runs.
pub struct ControllerConfig {
    /// The `{robot}` key segment.
    pub robot: RobotName,
    /// Its models.
    pub models: CatcherModels,
    /// Catcher settings.
    pub catcher: CatcherConfig,
}

/// Counters and tick timings, shared with whoever started the service.
#[derive(Debug, Clone, Default)]
pub struct ControllerStats {
    /// Ticks run.
    pub ticks: u64,
    /// Episodes seen (the state clock went back).
    pub episodes: u64,
    /// Ball observations refused (malformed, NaN, out of order, stale).
    pub observations_refused: u64,
    /// Joint states refused.
    pub states_refused: u64,
    /// Wall time of each tick that had a ball to work on \[µs\]: the catcher ended the
    /// tick tracking, reaching or closing, so it predicted, planned, stepped the timed DS and
    /// solved the IK (a waiting or resting tick does none of that and is only counted in
    /// `ticks`).
    pub tick_us: Vec<f64>,
}

/// Shared handle on the counters.
pub type SharedStats = Arc<Mutex<ControllerStats>>;

/// Counts a refused message in the field of `stats` that `counter` picks, and logs it (the
/// first ten, then every hundredth).
fn refuse(
    stats: &SharedStats,
    counter: fn(&mut ControllerStats) -> &mut u64,
    what: &str,
    e: &dyn std::fmt::Display,
) {
    let n = {
        let mut s = stats.lock().unwrap_or_else(|p| p.into_inner());
        let c = counter(&mut s);
        *c += 1;
        *c
    };
    if n <= 10 || n.is_multiple_of(100) {
        tracing::warn!(refused = n, "refused a {what}: {e}");
    }
}

/// Runs the controller on `session` until `shutdown` completes.
pub async fn run(
    session: &Session,
    cfg: ControllerConfig,
    stats: SharedStats,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<()> {
    let robot = cfg.robot.clone();
    let mut catcher = Catcher::new(cfg.models, cfg.catcher)?;
    let z = |e: zenoh::Error| anyhow::anyhow!("{e}");
    let commands = session
        .declare_publisher(keys::joint_command(&robot))
        .encoding(ENCODING)
        .await
        .map_err(z)?;
    let plans = session
        .declare_publisher(keys::catch_plan(&robot))
        .encoding(ENCODING)
        .await
        .map_err(z)?;
    let balls = session
        .declare_subscriber(keys::ball_observation(&robot))
        .await
        .map_err(z)?;
    let states = session
        .declare_subscriber(keys::joint_state(&robot))
        .await
        .map_err(z)?;
    let token = session
        .liveliness()
        .declare_token(keys::alive(&robot, &ServiceName::new("controller")?))
        .await
        .map_err(z)?;
    tracing::info!(robot = robot.as_str(), "controller service up");
    let period = catcher.config().dt_s;
    let mut last_stamp = f64::NEG_INFINITY;
    let mut last_ball_stamp = f64::NEG_INFINITY;
    let mut next_tick = f64::NEG_INFINITY;
    let mut seq = 0u64;
    let mut buf = Vec::with_capacity(512);
    // The last answer: the state stamp it answered, its targets, and its encoded plan.
    let mut answered_s = f64::NAN;
    let mut answered_q = [0.0; BOARD_DOF];
    let mut answered_plan = Vec::with_capacity(512);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            biased;
            () = &mut shutdown => break,
            sample = balls.recv_async() => {
                let Ok(sample) = sample else { break };
                let result = codec::decode::<BallObservation>(&sample.payload().to_bytes())
                    .map_err(|e| e.to_string())
                    .and_then(|obs| {
                        // A clock that jumps back by more than a restart's worth is a new
                        // episode (hardware clocks never do); smaller steps back are
                        // out-of-order samples and are refused by the catcher.
                        if obs.stamp_s < last_ball_stamp - RESTART_JUMP_S {
                            catcher.reset();
                            next_tick = f64::NEG_INFINITY;
                            last_stamp = f64::NEG_INFINITY;
                            stats.lock().unwrap_or_else(|p| p.into_inner()).episodes += 1;
                        }
                        last_ball_stamp = obs.stamp_s;
                        let now = last_stamp.max(obs.stamp_s);
                        catcher.observe_ball(&obs, now).map_err(|e| e.to_string())
                    });
                if let Err(e) = result {
                    refuse(&stats, |s| &mut s.observations_refused, "ball observation", &e);
                }
            },
            sample = states.recv_async() => {
                let Ok(sample) = sample else { break };
                let js = match codec::decode::<JointState>(&sample.payload().to_bytes()) {
                    Ok(js) => js,
                    Err(e) => {
                        refuse(&stats, |s| &mut s.states_refused, "joint state", &e);
                        continue;
                    }
                };
                if js.stamp_s < last_stamp - 1e-9 {
                    last_ball_stamp = f64::NEG_INFINITY;
                    catcher.reset();
                    next_tick = f64::NEG_INFINITY;
                    stats.lock().unwrap_or_else(|p| p.into_inner()).episodes += 1;
                    tracing::debug!(stamp = js.stamp_s, "state clock went back: new episode");
                }
                last_stamp = js.stamp_s;
                if let Err(e) = catcher.observe_joints(&js) {
                    refuse(&stats, |s| &mut s.states_refused, "joint state", &e);
                    continue;
                }
                if js.stamp_s + 1e-6 < next_tick {
                    if (js.stamp_s - answered_s).abs() <= 1e-9 {
                        // The answered state again: the same answer, under a new seq.
                        seq += 1;
                        codec::encode_into(&JointCommand::new(js.stamp_s, seq, answered_q), &mut buf);
                        if let Err(e) = commands.put(buf.as_slice()).await {
                            tracing::warn!("publishing a command: {e}");
                        }
                        if let Err(e) = plans.put(answered_plan.as_slice()).await {
                            tracing::warn!("publishing a plan: {e}");
                        }
                        tracing::debug!(stamp = js.stamp_s, "state repeated: answered again");
                    }
                    continue;
                }
                next_tick = js.stamp_s + period - 0.25 * period;
                let started = Instant::now();
                let out = catcher.tick(js.stamp_s);
                let us = started.elapsed().as_secs_f64() * 1e6;
                seq += 1;
                codec::encode_into(&JointCommand::new(js.stamp_s, seq, out.command), &mut buf);
                if let Err(e) = commands.put(buf.as_slice()).await {
                    tracing::warn!("publishing a command: {e}");
                }
                codec::encode_into(&out.plan(js.stamp_s), &mut answered_plan);
                if let Err(e) = plans.put(answered_plan.as_slice()).await {
                    tracing::warn!("publishing a plan: {e}");
                }
                answered_s = js.stamp_s;
                answered_q = out.command;
                let mut s = stats.lock().unwrap_or_else(|p| p.into_inner());
                s.ticks += 1;
                let busy = matches!(out.phase, Phase::Track | Phase::Reach | Phase::Close);
                if busy && s.tick_us.len() < 10_000_000 {
                    s.tick_us.push(us);
                }
            },
        }
    }
    drop(token);
    tracing::info!("controller service stopped");
    Ok(())
}
