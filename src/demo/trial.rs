//! One trial over the robot's keys: `sim/reset`, then `sim/step` one control period at a
//! time, each waiting for the controller's answer to the last state (the lockstep
//! handshake, see the [module](super) doc), until `sim/events` reports the end; what crossed
//! the network ([`Seen`]) and what it measures ([`Trial`]).

use std::time::Duration;

use anyhow::bail;
use catchds_physics::scenario::Scenario;
use catchds_schemas::codec::{self, Message};
use catchds_schemas::keys::{self, RobotName, ServiceName};
use catchds_schemas::messages::{
    BallObservation, BallPrediction, CatchPlan, EpisodeEvent, JointCommand, JointState, Outcome, Phase,
    ResetReply, ResetRequest, ServiceError, StepReply, StepRequest,
};
use zenoh::Session;

use super::{Trial, Truth};

pub(crate) async fn ask<M: Message>(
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

pub(crate) async fn wait_alive(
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
    /// the plots draw ([`super::plot::SHOWN`] per scene, with `--out`), else empty.
    pub predictions: Vec<BallPrediction>,
    /// The end-of-episode event.
    pub event: Option<EpisodeEvent>,
    /// The joint states.
    pub states: Vec<JointState>,
    /// The ball observations, kept for a recording ([`super::DemoConfig::on_trial`]), else
    /// empty.
    pub balls: Vec<BallObservation>,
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

pub(crate) fn trial_metrics(scenario: &str, seed: u64, truth: &Truth, seen: &Seen, end_s: f64) -> Trial {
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

pub(crate) type Fifo = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

pub(crate) struct Wire {
    pub(crate) events: Fifo,
    pub(crate) plans: Fifo,
    pub(crate) predictions: Fifo,
    pub(crate) states: Fifo,
    pub(crate) commands: Fifo,
    /// `ball/observation`, declared for a recording only.
    pub(crate) balls: Option<Fifo>,
}

impl Wire {
    /// Subscribes to what a trial watches on `robot`'s keys. Deep queues: they are drained
    /// once per trial, and a full FIFO would block the publisher (the physics service)
    /// until it is drained.
    pub(crate) async fn declare(session: &Session, robot: &RobotName, balls: bool) -> anyhow::Result<Self> {
        let sub = |key: String| async move {
            session
                .declare_subscriber(key)
                .with(zenoh::handlers::FifoChannel::new(1 << 16))
                .await
                .map_err(crate::net::zenoh_error)
        };
        Ok(Self {
            events: sub(keys::sim_events(robot)).await?,
            plans: sub(keys::catch_plan(robot)).await?,
            predictions: sub(keys::catch_prediction(robot)).await?,
            states: sub(keys::joint_state(robot)).await?,
            commands: sub(keys::joint_command(robot)).await?,
            balls: match balls {
                true => Some(sub(keys::ball_observation(robot)).await?),
                false => None,
            },
        })
    }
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
pub(crate) async fn run_trial(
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
    if let Some(balls) = &wire.balls {
        discard(balls);
    }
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
    let balls = wire
        .balls
        .as_ref()
        .map_or_else(Vec::new, drain::<BallObservation>);
    Ok((
        Seen {
            plans,
            predictions,
            event,
            states,
            balls,
            reproducible: !realtime && late == 0,
        },
        end,
    ))
}
