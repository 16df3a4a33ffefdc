//! The controller service: the [`Catcher`] behind the robot's keys.
//!
//! Subscribes `catchds/{robot}/ball/observation` and `catchds/{robot}/right_arm/state`,
//! publishes `catchds/{robot}/right_arm/command` (50 Hz), `catchds/{robot}/catch/plan` and,
//! while the catcher tracks or reaches, the ball path it planned on,
//! `catchds/{robot}/catch/prediction` ([`BallPrediction`]), and holds the liveliness token
//! `catchds/@alive/{robot}/controller`. It is driven by the joint-state stream alone: it
//! ticks on the first state at or after each 20 ms boundary of the states' own clock and
//! stamps its command with that state's stamp, so it runs the same against the realtime
//! physics, the lockstep physics (which waits for that stamp) and the real robot. Nothing
//! in it knows whether `{robot}` is simulated.
//!
//! The joint states' stamps are the robot's clock, and the ball observations are checked
//! against it: an observation before the first state is refused (its time cannot be
//! checked), and one stamped more than [`MAX_BALL_LEAD_S`] after the newest state is refused
//! as from the future. So an observation with a wrong stamp, far ahead or far behind, is
//! refused and changes nothing, instead of clearing the ball's history. One that may belong
//! to an episode whose first state is still on the way (older than the ball the catcher
//! holds, or than the robot's clock allows) is held and judged when the next state comes. A state stamped
//! earlier than the one before means the other side restarted (a new episode, or the
//! physics service restarted): the catcher is reset, and leaves from the posture that state
//! measures (see [`Catcher::reset`]). A state stamped the same as the one the last command
//! answered is answered again, with the same targets and plan (a lockstep physics whose
//! clock restarted at that stamp, e.g. a new physics process reset at t = 0 after publishing
//! its first state at t = 0, waits for that answer). Malformed payloads and refused
//! observations are counted and logged (the first ten, then every hundredth) and change
//! nothing.

use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use catchds_controller::catching::{Catcher, CatcherConfig, CatcherError, CatcherModels};
use catchds_controller::object::PathPoint;
use catchds_robot::{BOARD_DOF, Robot};
use catchds_schemas::codec::{self, ENCODING};
use catchds_schemas::keys::{self, RobotName, ServiceName};
use catchds_schemas::messages::{
    BallObservation, BallPrediction, JointCommand, JointState, MAX_PREDICTION_POINTS, Phase,
};
use zenoh::Session;

/// A ball observation stamped more than this after the newest joint state is refused as
/// from the future \[s\]. The sensors stamp an observation when the ball was seen, which is
/// before it is published, so a correct one is never ahead of the robot's clock by more
/// than the two streams' jitter.
pub const MAX_BALL_LEAD_S: f64 = 0.1;

/// What the controller service runs.
pub struct ControllerConfig {
    /// The `{robot}` key segment.
    pub robot: RobotName,
    /// The arm and hand it drives.
    pub arm: Robot,
    /// Its models.
    pub models: CatcherModels,
    /// Catcher settings.
    pub catcher: CatcherConfig,
    /// Whether a DS without a stability certificate may run (`--allow-uncertified`).
    pub uncertified: crate::models::Uncertified,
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

/// Ball observations held for the next joint state at most (the first 80 ms of an episode
/// at the physics service's 100 Hz, if the state of its first step is that late).
const PENDING_OBSERVATIONS: usize = 8;

/// Why an observation held for a joint state that never came is refused.
const NO_STATE: &str = "no joint state yet: its time cannot be checked against the robot's clock";

/// Gives `obs` to the catcher as received at the robot's time `last_stamp`, or up to the
/// lead after it: one stamped further ahead is refused as from the future, one stamped
/// behind as stale or out of order.
fn observe_at(catcher: &mut Catcher, obs: &BallObservation, last_stamp: f64) -> Result<(), String> {
    if !last_stamp.is_finite() {
        return Err(NO_STATE.to_string());
    }
    let now = obs.stamp_s.clamp(last_stamp, last_stamp + MAX_BALL_LEAD_S);
    catcher.observe_ball(obs, now).map_err(|e| match e {
        // "refused a ball observation: " already says what the catcher's error would.
        CatcherError::Observation(why) => why.to_string(),
        other => other.to_string(),
    })
}

fn refuse_observation(stats: &SharedStats, e: &dyn std::fmt::Display) {
    refuse(stats, |s| &mut s.observations_refused, "ball observation", e);
}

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
    if catchds_schemas::throttle::logged(n) {
        tracing::warn!(refused = n, "refused a {what}: {e}");
    }
}

/// Fills `out` with `path`, the catcher's prediction, if it was made at `stamp_s` (its
/// first point is then): every k-th point, k as small as keeps it within
/// [`MAX_PREDICTION_POINTS`]. False, `out` unchanged, for an older or a non-finite path.
fn fill_prediction(path: &[PathPoint], stamp_s: f64, out: &mut BallPrediction) -> bool {
    let (Some(first), Some(second)) = (path.first(), path.get(1)) else {
        return false;
    };
    let stride = path.len().div_ceil(MAX_PREDICTION_POINTS);
    let dt_s = (second.t_s - first.t_s) * stride as f64;
    if (first.t_s - stamp_s).abs() > 1e-6
        || !(dt_s.is_finite() && dt_s > 0.0)
        || path.iter().any(|p| !p.position_m.iter().all(|v| v.is_finite()))
    {
        return false;
    }
    out.stamp_s = first.t_s;
    out.dt_s = dt_s;
    out.positions_m.clear();
    out.positions_m.extend(
        path.iter()
            .step_by(stride)
            .map(|p| <[f64; 3]>::from(p.position_m)),
    );
    true
}

/// Runs the controller on `session` until `shutdown` completes.
pub async fn run(
    session: &Session,
    cfg: ControllerConfig,
    stats: SharedStats,
    shutdown: impl Future<Output = ()>,
) -> anyhow::Result<()> {
    let robot = cfg.robot.clone();
    let mut catcher = crate::models::catcher(&cfg.arm, cfg.models, cfg.catcher, cfg.uncertified)?;
    let z = crate::net::zenoh_error::<zenoh::Error>;
    let publisher = |key| session.declare_publisher(key).encoding(ENCODING);
    let commands = publisher(keys::joint_command(&robot)).await.map_err(z)?;
    let plans = publisher(keys::catch_plan(&robot)).await.map_err(z)?;
    let predictions = publisher(keys::catch_prediction(&robot)).await.map_err(z)?;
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
    let mut next_tick = f64::NEG_INFINITY;
    let mut seq = 0u64;
    let mut buf = Vec::with_capacity(512);
    // The last answer: the state stamp it answered, its targets, and its encoded plan.
    let mut answered_s = f64::NAN;
    let mut answered_q = [0.0; BOARD_DOF];
    let mut answered_plan = Vec::with_capacity(512);
    let mut prediction = BallPrediction::new(0.0, period);
    let mut prediction_buf = Vec::with_capacity(2048);
    // Ball observations waiting for the next joint state (see the ball arm below).
    let mut pending: Vec<BallObservation> = Vec::with_capacity(PENDING_OBSERVATIONS);
    let max_age_s = catcher.config().filter.max_age_s;
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            biased;
            () = &mut shutdown => break,
            sample = balls.recv_async() => {
                let Ok(sample) = sample else { break };
                match codec::decode::<BallObservation>(&sample.payload().to_bytes()) {
                    // Before the first joint state, too old for the robot's clock, or older
                    // than the ball the catcher holds though before the newest state: the
                    // clock may have restarted (a new episode) with its first state still
                    // on the way (the physics service publishes it first, but it may be
                    // read second). Judged when the next state arrives.
                    Ok(obs) if !last_stamp.is_finite()
                        || last_stamp - obs.stamp_s > max_age_s
                        || (obs.stamp_s < last_stamp
                            && catcher.last_observation_s().is_some_and(|t| obs.stamp_s <= t)) => {
                        if pending.len() == pending.capacity() {
                            let oldest = pending.remove(0);
                            if let Err(e) = observe_at(&mut catcher, &oldest, last_stamp) {
                                refuse_observation(&stats, &e);
                            }
                        }
                        pending.push(obs);
                    }
                    Ok(obs) => {
                        if let Err(e) = observe_at(&mut catcher, &obs, last_stamp) {
                            refuse_observation(&stats, &e);
                        }
                    }
                    Err(e) => refuse_observation(&stats, &e),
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
                for obs in pending.drain(..) {
                    if let Err(e) = observe_at(&mut catcher, &obs, last_stamp) {
                        refuse_observation(&stats, &e);
                    }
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
                if matches!(out.phase, Phase::Track | Phase::Reach)
                    && fill_prediction(catcher.predicted_path(), js.stamp_s, &mut prediction)
                {
                    codec::encode_into(&prediction, &mut prediction_buf);
                    if let Err(e) = predictions.put(prediction_buf.as_slice()).await {
                        tracing::warn!("publishing a prediction: {e}");
                    }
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::Vector3;

    fn path(t0: f64, n: usize) -> Vec<PathPoint> {
        (0..n)
            .map(|k| {
                let t = t0 + 0.01 * k as f64;
                PathPoint {
                    t_s: t,
                    position_m: Vector3::new(-1.0 + t, 0.2, 0.5 - 4.9 * t * t),
                    velocity_m_s: Vector3::new(1.0, 0.0, -9.8 * t),
                }
            })
            .collect()
    }

    #[test]
    fn a_prediction_is_the_path_of_this_tick_thinned_to_at_most_64_points() {
        let mut out = BallPrediction::new(0.0, 0.02);
        let p = path(0.4, 151);
        assert!(fill_prediction(&p, 0.4, &mut out));
        assert_eq!(out.positions_m.len(), 51);
        assert!((out.dt_s - 0.03).abs() < 1e-9, "{}", out.dt_s);
        assert_eq!(out.stamp_s, 0.4);
        assert_eq!(out.positions_m[50], <[f64; 3]>::from(p[150].position_m));
        assert!(codec::decode::<BallPrediction>(&codec::encode(&out)).is_ok());
        let short = path(0.4, 64);
        assert!(fill_prediction(&short, 0.4, &mut out));
        assert_eq!(out.positions_m.len(), 64);
        assert!((out.dt_s - 0.01).abs() < 1e-9);
    }

    #[test]
    fn an_older_path_or_a_non_finite_one_is_not_published() {
        let mut out = BallPrediction::new(0.0, 0.02);
        assert!(
            !fill_prediction(&path(0.4, 100), 0.42, &mut out),
            "made a tick earlier"
        );
        assert!(
            !fill_prediction(&path(0.4, 1), 0.4, &mut out),
            "one point has no step"
        );
        assert!(!fill_prediction(&[], 0.4, &mut out));
        let mut bad = path(0.4, 100);
        bad[7].position_m.y = f64::NAN;
        assert!(!fill_prediction(&bad, 0.4, &mut out));
        assert!(out.positions_m.is_empty(), "out is unchanged");
    }
}
