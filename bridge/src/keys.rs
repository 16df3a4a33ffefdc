//! The `keys` backend: one env that drives `{robot}`'s keys in real time (50 Hz wall
//! clock): the physics service on its realtime clock (`catchds physics`) or the real robot,
//! through the same code.
//!
//! - **step**: the action's command is published on `catchds/{robot}/right_arm/command`
//!   (stamped with the latest joint state's stamp, like the controller service), then the
//!   step waits until a `right_arm/state` stamped at least 20 ms after the previous step's
//!   arrives (up to [`KeysConfig::state_timeout_s`], else `fault`). The observation is made
//!   from the states and ball observations received meanwhile; the outcome from
//!   `sim/events` of the current episode.
//! - The server declares its queryables once `{robot}`'s first joint state has arrived.
//! - **reset**: if the physics service's token `catchds/@alive/{robot}/physics` is alive
//!   (simulation), its `catchds/{robot}/sim/reset` is asked
//!   for the scenario and seed, and the reset returns on the new episode's first state.
//!   Otherwise (hardware) the arm is commanded to rest until its 7 arm joints are within
//!   0.1 rad of it, then
//!   the reset waits for the next ball observation (up to [`KeysConfig::ball_wait_s`]).
//! - The reward's approach term uses the forward kinematics of the measured joints and the
//!   latest ball *observation* (the true ball is not known on keys); the catch bonus needs
//!   `sim/events` (simulation only). Episodes truncate at the scenario's time limit.
//! - Only one env (`0`); a batch is answered `wrong_mode`. Claims and the idle reclaim work
//!   as on the embedded backend ([`crate::server`]).

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use catchds_robot::kinematics::ArmKinematics;
use catchds_robot::{ARM_DOF, BOARD_DOF};
use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::codec::{self, ENCODING, Message};
use catchds_schemas::keys::{self, EnvId, RobotName, ServiceName};
use catchds_schemas::messages::{
    BallObservation, EpisodeEvent, ErrorKind, JointCommand, JointState, Outcome, ResetReply, ResetRequest,
    ServiceError,
};
use tokio::time::Instant as TokioInstant;
use zenoh::Session;
use zenoh::query::Query;

use crate::action::ActionMapper;
use crate::env::{EnvContext, EnvError};
use crate::expert::Expert;
use crate::host::{ServerStats, SpecParts, StartError, build_spec};
use crate::server::payload;
use catchds_schemas::gym::{
    ActionMode, EnvStatus, GymInfo, GymReset, GymStep, Released, ResetParams, Timing, Transition,
};

/// Settings of the keys backend.
#[derive(Debug, Clone)]
pub struct KeysConfig {
    /// The robot whose keys are driven (default `icubSim`).
    pub robot: RobotName,
    /// An env whose client sent nothing for this long is released \[s\] (default 60).
    pub idle_timeout_s: f64,
    /// Longest wait for the next joint state in a step or a reset \[s\] (default 1).
    pub state_timeout_s: f64,
    /// Hardware reset: longest wait for the next ball after reaching rest \[s\] (default 30).
    pub ball_wait_s: f64,
}

impl Default for KeysConfig {
    fn default() -> Self {
        Self {
            robot: RobotName::sim(),
            idle_timeout_s: 60.0,
            state_timeout_s: 1.0,
            ball_wait_s: 30.0,
        }
    }
}

struct Episode {
    physics_episode: Option<u64>,
    seed: u64,
    scenario: String,
    mode: ActionMode,
    expert_on: bool,
    steps: u64,
    max_steps: u64,
    max_duration_s: f64,
    t0_s: f64,
    last_step_stamp_s: f64,
    command: [f64; BOARD_DOF],
    distance_m: Option<f64>,
    ended: Option<String>,
}

enum Pending {
    Step {
        query: Query,
        target_s: f64,
        deadline: TokioInstant,
        started: Instant,
        clipped: bool,
        effort: f64,
    },
    /// Waiting for the new episode's first state (simulation).
    Reset {
        query: Query,
        deadline: TokioInstant,
        started: Instant,
    },
    /// Hardware: at rest yet? Then a ball?
    Home {
        query: Query,
        deadline: TokioInstant,
        started: Instant,
        at_rest: bool,
        params: ResetParams,
    },
}

struct KeysEnv {
    ctx: Arc<EnvContext>,
    cfg: KeysConfig,
    kin: ArmKinematics,
    mapper: ActionMapper,
    expert: Option<Expert>,
    claim: Option<u64>,
    last_used: Instant,
    episode: Option<Episode>,
    episodes: u64,
    next_seed: u64,
    scenario: String,
    state: Option<JointState>,
    ball: Option<BallObservation>,
    balls: Vec<BallObservation>,
    states: Vec<JointState>,
    event: Option<EpisodeEvent>,
    seq: u64,
    stats: ServerStats,
    env_us: f64,
}

fn err(kind: ErrorKind, message: impl Into<String>) -> ServiceError {
    ServiceError::new(kind, message)
}

impl KeysEnv {
    fn palm_distance(&self) -> Option<f64> {
        let (s, b) = (self.state.as_ref()?, self.ball.as_ref()?);
        let q = catchds_robot::kinematics::with_arm(&self.kin.rest(), &s.q);
        let palm = self.kin.fk(&q).position_m;
        Some((palm - nalgebra::Vector3::from(b.position_m)).norm())
    }

    /// Whether `client` may use the env, changing nothing: `Ok(false)` if it is free or the
    /// client's own, `Ok(true)` if another client holds it but was idle past the timeout (to
    /// be reclaimed before a reset), an `unavailable` error if another client holds it.
    fn admissible(&self, client: u64) -> Result<bool, ServiceError> {
        match self.claim {
            Some(c) if c != client => {
                let idle = self.last_used.elapsed().as_secs_f64();
                if idle > self.cfg.idle_timeout_s {
                    Ok(true)
                } else {
                    Err(err(
                        ErrorKind::Unavailable,
                        format!(
                            "env 0 is in use by another client (idle {idle:.1} s); it is freed when that client closes it or after {} s without requests; use another env_id",
                            self.cfg.idle_timeout_s
                        ),
                    ))
                }
            }
            _ => Ok(false),
        }
    }

    /// Claims the env for `client` for a reset that goes ahead, first reclaiming it from an
    /// idle client if [`Self::admissible`] said so.
    fn take_for(&mut self, client: u64, reclaim: bool) {
        if reclaim {
            self.reclaim();
        }
        self.claim = Some(client);
        self.last_used = Instant::now();
    }

    fn reclaim(&mut self) {
        if self.claim.take().is_some() {
            self.episode = None;
            self.stats.reclaimed += 1;
            tracing::info!("env 0 reclaimed: its client was idle past the timeout");
        }
    }

    fn info(&self, ep: &Episode) -> GymInfo {
        GymInfo::running(
            ep.seed,
            ep.scenario.clone(),
            ep.steps,
            self.time_s(ep),
            ep.distance_m.unwrap_or(0.0),
        )
    }

    fn time_s(&self, ep: &Episode) -> f64 {
        self.state.as_ref().map_or(0.0, |s| s.stamp_s - ep.t0_s)
    }

    fn expert_command(&self) -> [f64; BOARD_DOF] {
        self.expert
            .as_ref()
            .and_then(|e| e.last().map(|t| t.command))
            .unwrap_or_else(|| self.mapper.rest_command())
    }

    fn transition(
        &self,
        ep: &Episode,
        mut info: GymInfo,
        reward: f64,
        done: (bool, bool),
        started: Instant,
    ) -> Transition {
        if ep.expert_on {
            let c = self.expert_command();
            info.expert_action = Some(self.mapper.action_of(ep.mode, &c));
            info.expert_command = Some(c.to_vec());
            info.expert_phase = self.expert.as_ref().and_then(|e| e.last()).map(|t| t.phase);
        }
        let (q, qd) = match &self.state {
            Some(s) => {
                let mut q = [0.0; BOARD_DOF];
                let mut qd = [0.0; BOARD_DOF];
                q.copy_from_slice(&s.q);
                qd.copy_from_slice(&s.qdot);
                (q, qd)
            }
            None => ([0.0; BOARD_DOF], [0.0; BOARD_DOF]),
        };
        let stamp = self.state.as_ref().map_or(0.0, |s| s.stamp_s);
        let obs = self.ctx.observe(
            &q,
            &qd,
            self.ball.as_ref().filter(|b| b.stamp_s >= ep.t0_s - 1e-9),
            !self.balls.is_empty(),
            self.time_s(ep),
            stamp,
        );
        let us = started.elapsed().as_secs_f64() * 1e6;
        Transition {
            version: PROTOCOL_VERSION,
            env: "0".into(),
            episode: self.episodes,
            obs,
            reward,
            terminated: done.0,
            truncated: done.1,
            info,
            timing: Timing {
                physics_us: 0.0,
                env_us: us,
                server_us: us,
            },
        }
    }

    /// Moves the messages received since the last step into the expert.
    fn take_messages(&mut self) {
        if let Some(e) = &mut self.expert
            && self.episode.as_ref().is_some_and(|ep| ep.expert_on)
        {
            e.feed(&self.balls, &self.states);
        }
    }

    fn clear_messages(&mut self) {
        self.balls.clear();
        self.states.clear();
    }

    fn finish_step(
        &mut self,
        started: Instant,
        clipped: bool,
        effort: f64,
    ) -> Result<Transition, ServiceError> {
        self.take_messages();
        let Some(mut ep) = self.episode.take() else {
            return Err(err(
                ErrorKind::WrongMode,
                "env 0 has no episode: send a reset first",
            ));
        };
        ep.steps += 1;
        ep.last_step_stamp_s = self.state.as_ref().map_or(ep.last_step_stamp_s, |s| s.stamp_s);
        let r = self.ctx.reward;
        let d = self.palm_distance();
        let approach = match (ep.distance_m, d) {
            (Some(a), Some(b)) => r.approach_per_m * (a - b),
            _ => 0.0,
        };
        ep.distance_m = d.or(ep.distance_m);
        let mut info = self.info(&ep);
        let (mut terminated, mut truncated) = (false, false);
        if let Some(ev) = self
            .event
            .as_ref()
            .filter(|e| ep.physics_episode.is_some_and(|n| n == e.episode))
        {
            info.reason = Some(ev.reason.clone());
            if ev.outcome == Outcome::Missed && ev.stamp_s >= ep.max_duration_s - 1e-9 {
                truncated = true;
            } else {
                terminated = true;
                info.outcome = Some(ev.outcome);
            }
        } else if ep.steps >= ep.max_steps {
            truncated = true;
            info.reason = Some(format!("time limit of {} s reached", ep.max_duration_s));
        }
        let catch = if info.outcome == Some(Outcome::Caught) {
            r.catch_bonus
        } else {
            0.0
        };
        info.reward_approach = approach;
        info.reward_catch = catch;
        info.reward_effort = effort;
        info.action_clipped = clipped;
        if terminated || truncated {
            ep.ended = Some(info.reason.clone().unwrap_or_default());
        }
        let reward = approach + catch + info.reward_effort;
        let t = self.transition(&ep, info, reward, (terminated, truncated), started);
        self.episode = Some(ep);
        self.clear_messages();
        self.stats.steps += 1;
        self.env_us += t.timing.env_us;
        Ok(t)
    }

    fn start_episode(&mut self, params: &ResetParams, physics_episode: Option<u64>, seed: u64, t0_s: f64) {
        let scenario = params.scenario.clone().unwrap_or_else(|| self.scenario.clone());
        let sc = &self.ctx.scenarios[&scenario];
        let expert_on = params.expert || params.action_mode == ActionMode::Residual;
        self.mapper.reset();
        if expert_on {
            match (&mut self.expert, self.ctx.expert_prototype()) {
                (Some(e), _) => e.reset(),
                (None, Some(p)) => self.expert = Some(Expert::new(p)),
                (None, None) => {}
            }
        }
        self.episodes += 1;
        self.next_seed = seed.wrapping_add(1);
        self.event = None;
        self.episode = Some(Episode {
            physics_episode,
            seed,
            max_steps: EnvContext::max_steps(sc),
            max_duration_s: sc.max_duration_s(),
            scenario: scenario.clone(),
            mode: params.action_mode,
            expert_on,
            steps: 0,
            t0_s,
            last_step_stamp_s: t0_s,
            command: self.mapper.rest_command(),
            distance_m: None,
            ended: None,
        });
        self.scenario = scenario;
        self.stats.resets += 1;
    }

    fn check_reset(&self, params: &ResetParams) -> Result<(), ServiceError> {
        let name = params.scenario.as_ref().unwrap_or(&self.scenario);
        if !self.ctx.scenarios.contains_key(name) {
            let known = self.ctx.scenarios.keys().cloned().collect::<Vec<_>>().join(", ");
            let e = EnvError::UnknownScenario {
                name: name.clone(),
                known,
            };
            return Err(err(e.kind(), e.to_string()));
        }
        if (params.expert || params.action_mode == ActionMode::Residual) && !self.ctx.expert_available() {
            let e = EnvError::NoExpert;
            return Err(err(e.kind(), e.to_string()));
        }
        Ok(())
    }
}

async fn reply(query: &Query, result: Result<Vec<u8>, ServiceError>, stats: &mut ServerStats) {
    let sent = match result {
        Ok(bytes) => {
            query
                .reply(query.key_expr().clone(), bytes)
                .encoding(ENCODING)
                .await
        }
        Err(e) => {
            stats.refused += 1;
            tracing::warn!("refused a gym request: {e}");
            query.reply_err(codec::encode(&e)).encoding(ENCODING).await
        }
    };
    if let Err(e) = sent {
        tracing::warn!("replying on {}: {e}", query.key_expr());
    }
}

fn zerr(what: &str) -> impl FnOnce(zenoh::Error) -> StartError + '_ {
    move |e| StartError::Zenoh {
        what: what.to_string(),
        reason: e.to_string(),
    }
}

mod handlers;
mod io;

use io::{declare_gym_keys, declare_robot_keys, first_state};

/// Runs the keys backend on `session` until `shutdown` completes.
pub async fn run(
    session: &Session,
    ctx: EnvContext,
    cfg: KeysConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<ServerStats, StartError> {
    crate::host::check_idle_timeout(cfg.idle_timeout_s)?;
    let robot = cfg.robot.clone();
    tokio::pin!(shutdown);
    let (inputs, mut commands) = declare_robot_keys(session, &robot).await?;
    // Serve only once the robot is there: its first joint state.
    tracing::info!(
        robot = robot.as_str(),
        "waiting for {}",
        keys::joint_state(&robot)
    );
    let Some(first) = first_state(&inputs.states, &mut shutdown).await else {
        return Ok(ServerStats::default());
    };
    let gym = declare_gym_keys(session, &robot).await?;
    let mut env = KeysEnv::new(ctx, cfg, first);
    tracing::info!(robot = robot.as_str(), "gym server up (keys backend, 1 env)");
    let mut pending: Option<Pending> = None;
    let far = || TokioInstant::now() + Duration::from_secs(3600);
    let state_wait = Duration::from_secs_f64(env.cfg.state_timeout_s.max(0.05));
    let envs = vec!["0".to_string()];
    let mut sweep = tokio::time::interval(Duration::from_millis(500));
    loop {
        let deadline = pending.as_ref().map_or_else(far, Pending::deadline);
        tokio::select! {
            biased;
            () = &mut shutdown => break,
            s = inputs.balls.recv_async() => {
                let Ok(s) = s else { break };
                let b = codec::decode::<BallObservation>(&s.payload().to_bytes()).ok();
                env.on_ball(b, &mut pending).await;
            },
            s = inputs.events.recv_async() => {
                let Ok(s) = s else { break };
                if let Ok(e) = codec::decode::<EpisodeEvent>(&s.payload().to_bytes()) {
                    env.event = Some(e);
                }
            },
            s = inputs.states.recv_async() => {
                let Ok(s) = s else { break };
                let Ok(js) = codec::decode::<JointState>(&s.payload().to_bytes()) else { continue };
                env.on_state(js, &mut pending, &mut commands).await;
            },
            q = gym.steps.recv_async(), if pending.is_none() => {
                let Ok(q) = q else { break };
                pending = env.on_step(q, &mut commands, state_wait).await;
            },
            q = gym.resets.recv_async(), if pending.is_none() => {
                let Ok(q) = q else { break };
                pending = env.on_reset(q, session, &robot, &inputs, state_wait).await?;
            },
            q = gym.specs.recv_async() => {
                let Ok(q) = q else { break };
                let spec = env.spec(&robot, &envs);
                reply(&q, Ok(codec::encode(&spec)), &mut env.stats).await;
            },
            q = gym.batches.recv_async() => {
                let Ok(q) = q else { break };
                let e = err(ErrorKind::WrongMode, "the keys backend runs one env in real time: use catchds/gym/0/step, not the batch step");
                reply(&q, Err(e), &mut env.stats).await;
            },
            () = tokio::time::sleep_until(deadline), if pending.is_some() => {
                if let Some(p) = pending.take() {
                    env.on_deadline(p, &robot).await;
                }
            },
            _ = sweep.tick() => {
                if env.claim.is_some() && pending.is_none() && env.last_used.elapsed().as_secs_f64() > env.cfg.idle_timeout_s {
                    env.reclaim();
                }
            },
        }
    }
    tracing::info!(stats = ?env.stats, "gym server stopped (keys backend)");
    Ok(env.stats)
}
