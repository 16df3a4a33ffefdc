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
use catchds_robot::{ARM_DOF, ArmVersion, BOARD_DOF};
use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::codec::{self, ENCODING};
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
use crate::server::{ServerStats, SpecParts, StartError, build_spec, payload};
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

/// Runs the keys backend on `session` until `shutdown` completes.
pub async fn run(
    session: &Session,
    ctx: EnvContext,
    cfg: KeysConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<ServerStats, StartError> {
    crate::server::check_idle_timeout(cfg.idle_timeout_s)?;
    let robot = cfg.robot.clone();
    let id = EnvId::index(0);
    tokio::pin!(shutdown);
    let states = session
        .declare_subscriber(keys::joint_state(&robot))
        .await
        .map_err(zerr("subscriber right_arm/state"))?;
    let balls = session
        .declare_subscriber(keys::ball_observation(&robot))
        .await
        .map_err(zerr("subscriber ball/observation"))?;
    let events = session
        .declare_subscriber(keys::sim_events(&robot))
        .await
        .map_err(zerr("subscriber sim/events"))?;
    let commands = session
        .declare_publisher(keys::joint_command(&robot))
        .encoding(ENCODING)
        .await
        .map_err(zerr("publisher right_arm/command"))?;
    // Serve only once the robot is there: its first joint state.
    tracing::info!(
        robot = robot.as_str(),
        "waiting for {}",
        keys::joint_state(&robot)
    );
    let first = loop {
        tokio::select! {
            () = &mut shutdown => return Ok(ServerStats::default()),
            s = states.recv_async() => {
                let Ok(s) = s else { return Ok(ServerStats::default()) };
                if let Ok(js) = codec::decode::<JointState>(&s.payload().to_bytes()) {
                    break js;
                }
            }
        }
    };
    let resets = session
        .declare_queryable(keys::gym_reset(&id))
        .await
        .map_err(zerr("queryable gym reset"))?;
    let steps = session
        .declare_queryable(keys::gym_step(&id))
        .await
        .map_err(zerr("queryable gym step"))?;
    let specs = session
        .declare_queryable(keys::gym_spec(&id))
        .await
        .map_err(zerr("queryable gym spec"))?;
    let batches = session
        .declare_queryable(keys::gym_batch_step())
        .await
        .map_err(zerr("queryable gym batch"))?;
    let name = ServiceName::new("gym-0").map_err(|e| StartError::Config(e.to_string()))?;
    let _token = session
        .liveliness()
        .declare_token(keys::alive(&robot, &name))
        .await
        .map_err(zerr("liveliness token"))?;
    let ctx = Arc::new(ctx);
    let mut env = KeysEnv {
        mapper: ctx.mapper().clone(),
        kin: ArmKinematics::icub(ArmVersion::V2),
        expert: None,
        claim: None,
        last_used: Instant::now(),
        episode: None,
        episodes: 0,
        next_seed: ctx.base_seed,
        scenario: ctx.default_scenario.clone(),
        state: Some(first),
        ball: None,
        balls: Vec::new(),
        states: Vec::new(),
        event: None,
        seq: 0,
        stats: ServerStats::default(),
        env_us: 0.0,
        cfg,
        ctx,
    };
    tracing::info!(robot = robot.as_str(), "gym server up (keys backend, 1 env)");
    let mut pending: Option<Pending> = None;
    let far = || TokioInstant::now() + Duration::from_secs(3600);
    let mut buf = Vec::with_capacity(256);
    let state_wait = Duration::from_secs_f64(env.cfg.state_timeout_s.max(0.05));
    let envs = vec!["0".to_string()];
    let mut sweep = tokio::time::interval(Duration::from_millis(500));
    loop {
        let deadline = match &pending {
            Some(
                Pending::Step { deadline, .. }
                | Pending::Reset { deadline, .. }
                | Pending::Home { deadline, .. },
            ) => *deadline,
            None => far(),
        };
        tokio::select! {
            biased;
            () = &mut shutdown => break,
            s = balls.recv_async() => {
                let Ok(s) = s else { break };
                if let Ok(b) = codec::decode::<BallObservation>(&s.payload().to_bytes()) {
                    env.ball = Some(b.clone());
                    env.balls.push(b);
                }
                if let Some(Pending::Home { at_rest: true, .. }) = &pending
                    && let Some(Pending::Home { query, started, params, .. }) = pending.take()
                {
                    let t0 = env.state.as_ref().map_or(0.0, |s| s.stamp_s);
                    let seed = params.seed.unwrap_or(env.next_seed);
                    env.start_episode(&params, None, seed, t0);
                    let ep = env.episode.take();
                    if let Some(ep) = ep {
                        let t = env.transition(&ep, env.info(&ep), 0.0, (false, false), started);
                        env.episode = Some(ep);
                        reply(&query, Ok(codec::encode(&t)), &mut env.stats).await;
                    }
                    env.clear_messages();
                }
            },
            s = events.recv_async() => {
                let Ok(s) = s else { break };
                if let Ok(e) = codec::decode::<EpisodeEvent>(&s.payload().to_bytes()) {
                    env.event = Some(e);
                }
            },
            s = states.recv_async() => {
                let Ok(s) = s else { break };
                let Ok(js) = codec::decode::<JointState>(&s.payload().to_bytes()) else { continue };
                env.state = Some(js.clone());
                env.states.push(js.clone());
                match pending.take() {
                    Some(Pending::Step { query, target_s, deadline, started, clipped, effort }) => {
                        if js.stamp_s >= target_s - 1e-6 {
                            let r = env.finish_step(started, clipped, effort).map(|t| codec::encode(&t));
                            reply(&query, r, &mut env.stats).await;
                        } else {
                            pending = Some(Pending::Step { query, target_s, deadline, started, clipped, effort });
                        }
                    }
                    Some(Pending::Reset { query, started, .. }) => {
                        if let Some(ep) = env.episode.as_mut() {
                            ep.t0_s = js.stamp_s.min(ep.t0_s);
                            ep.last_step_stamp_s = js.stamp_s;
                        }
                        env.take_messages();
                        if let Some(ep) = env.episode.take() {
                            let t = env.transition(&ep, env.info(&ep), 0.0, (false, false), started);
                            env.episode = Some(ep);
                            reply(&query, Ok(codec::encode(&t)), &mut env.stats).await;
                        }
                        env.clear_messages();
                    }
                    Some(Pending::Home { query, deadline, started, at_rest, params }) => {
                        let rest = env.mapper.rest_command();
                        let near = js.q[..ARM_DOF].iter().zip(&rest).all(|(q, r)| (q - r).abs() < 0.1);
                        env.seq += 1;
                        codec::encode_into(&JointCommand::new(js.stamp_s, env.seq, rest), &mut buf);
                        let _ = commands.put(buf.as_slice()).await;
                        let deadline = if near && !at_rest {
                            TokioInstant::now() + Duration::from_secs_f64(env.cfg.ball_wait_s)
                        } else {
                            deadline
                        };
                        env.balls.clear();
                        pending = Some(Pending::Home { query, deadline, started, at_rest: at_rest || near, params });
                    }
                    None => {}
                }
            },
            q = steps.recv_async(), if pending.is_none() => {
                let Ok(q) = q else { break };
                let started = Instant::now();
                let req = match codec::decode::<GymStep>(&payload(&q)) {
                    Ok(r) => r,
                    Err(e) => { reply(&q, Err(err(ErrorKind::BadRequest, e.to_string())), &mut env.stats).await; continue; }
                };
                // An env an idle client holds is not this client's episode either: refused,
                // and left to the sweep.
                if let Err(e) = env.admissible(req.client) { reply(&q, Err(e), &mut env.stats).await; continue; }
                if env.claim != Some(req.client) {
                    reply(&q, Err(err(ErrorKind::WrongMode, "env 0 has no episode of this client: send a reset first")), &mut env.stats).await;
                    continue;
                }
                env.last_used = Instant::now();
                let Some(ep) = env.episode.as_ref() else {
                    reply(&q, Err(err(ErrorKind::WrongMode, "env 0 has no episode: send a reset first")), &mut env.stats).await;
                    continue;
                };
                if let Some(how) = &ep.ended {
                    let m = format!("env 0: the episode ended ({how}); send a reset");
                    reply(&q, Err(err(ErrorKind::WrongMode, m)), &mut env.stats).await;
                    continue;
                }
                let (mode, expert_on, last) = (ep.mode, ep.expert_on, ep.last_step_stamp_s);
                let expert = expert_on.then(|| env.expert_command());
                match env.mapper.command(mode, &req.action, expert.as_ref()) {
                    Ok((command, clipped)) => {
                        let stamp = env.state.as_ref().map_or(0.0, |s| s.stamp_s);
                        env.seq += 1;
                        codec::encode_into(&JointCommand::new(stamp, env.seq, command), &mut buf);
                        if let Err(e) = commands.put(buf.as_slice()).await {
                            tracing::warn!("publishing a command: {e}");
                        }
                        let mut effort = 0.0;
                        if let Some(ep) = env.episode.as_mut() {
                            let d2: f64 = command.iter().zip(&ep.command).map(|(a, b)| (a - b) * (a - b)).sum();
                            effort = -env.ctx.reward.effort_per_rad2 * d2;
                            ep.command = command;
                        }
                        let target_s = last + catchds_physics::world::CONTROL_DT_S;
                        pending = Some(Pending::Step { query: q, target_s, deadline: TokioInstant::now() + state_wait, started, clipped, effort });
                    }
                    Err(e) => {
                        let e = EnvError::from(e);
                        reply(&q, Err(err(e.kind(), e.to_string())), &mut env.stats).await;
                    }
                }
            },
            q = resets.recv_async(), if pending.is_none() => {
                let Ok(q) = q else { break };
                let started = Instant::now();
                let req = match codec::decode::<GymReset>(&payload(&q)) {
                    Ok(r) => r,
                    Err(e) => { reply(&q, Err(err(ErrorKind::BadRequest, e.to_string())), &mut env.stats).await; continue; }
                };
                let reclaim = match env.admissible(req.client) {
                    Ok(r) => r,
                    Err(e) => { reply(&q, Err(e), &mut env.stats).await; continue; }
                };
                if req.release {
                    if env.claim == Some(req.client) {
                        env.claim = None;
                        env.episode = None;
                    }
                    let r = Released { version: PROTOCOL_VERSION, env: "0".into(), episodes: env.episodes };
                    reply(&q, Ok(codec::encode(&r)), &mut env.stats).await;
                    continue;
                }
                if let Err(e) = env.check_reset(&req.params) { reply(&q, Err(e), &mut env.stats).await; continue; }
                let seed = req.params.seed.unwrap_or(env.next_seed);
                let scenario = req.params.scenario.clone().unwrap_or_else(|| env.scenario.clone());
                // Simulation (the physics service's token is alive): ask it for the episode.
                let physics = ServiceName::new("physics").map_err(|e| StartError::Config(e.to_string()))?;
                let sim = match session.liveliness().get(keys::alive(&robot, &physics)).timeout(Duration::from_millis(300)).await {
                    Ok(r) => r.recv_async().await.is_ok(),
                    Err(_) => false,
                };
                let ask = session
                    .get(keys::sim_reset(&robot))
                    .payload(codec::encode(&ResetRequest::new(scenario, seed)))
                    .timeout(state_wait)
                    .await;
                let answer = match ask {
                    Ok(replies) if sim => replies.recv_async().await.ok(),
                    _ => None,
                };
                match answer.map(|r| r.into_result()) {
                    Some(Ok(sample)) => match codec::decode::<ResetReply>(&sample.payload().to_bytes()) {
                        Ok(r) => {
                            // The physics has reset: the env is now this client's (an idle
                            // client's is taken only by a reset that goes ahead).
                            env.take_for(req.client, reclaim);
                            // Everything received before the reply belongs to the old episode.
                            while states.try_recv().ok().flatten().is_some() {}
                            while balls.try_recv().ok().flatten().is_some() {}
                            env.clear_messages();
                            env.ball = None;
                            env.start_episode(&req.params, Some(r.episode), seed, r.stamp_s);
                            pending = Some(Pending::Reset { query: q, deadline: TokioInstant::now() + state_wait, started });
                        }
                        Err(e) => reply(&q, Err(err(ErrorKind::Fault, format!("the physics service's reset reply: {e}"))), &mut env.stats).await,
                    },
                    Some(Err(e)) => {
                        // The physics service's own error, kind and message, as it said it.
                        let se = codec::decode::<ServiceError>(&e.payload().to_bytes()).unwrap_or_else(|d| {
                            err(ErrorKind::Fault, format!("the physics service refused the reset, in a reply that does not decode: {d}"))
                        });
                        reply(&q, Err(se), &mut env.stats).await;
                    }
                    None if sim => {
                        let m = format!("the physics service of {robot} did not answer sim/reset within {} s", env.cfg.state_timeout_s);
                        reply(&q, Err(err(ErrorKind::Fault, m)), &mut env.stats).await;
                    }
                    None => {
                        // Hardware: move to rest, then wait for the next ball.
                        env.take_for(req.client, reclaim);
                        env.next_seed = seed;
                        let params = ResetParams { seed: Some(seed), ..req.params.clone() };
                        pending = Some(Pending::Home { query: q, deadline: TokioInstant::now() + Duration::from_secs(5), started, at_rest: false, params });
                    }
                }
            },
            q = specs.recv_async() => {
                let Ok(q) = q else { break };
                let n = env.stats.steps.max(1) as f64;
                let status = EnvStatus {
                    claimed: env.claim.is_some(),
                    idle_s: if env.claim.is_some() { env.last_used.elapsed().as_secs_f64() } else { 0.0 },
                    episodes: env.episodes,
                    steps: env.stats.steps,
                    reclaimed: env.stats.reclaimed,
                    refused: env.stats.refused,
                    step_us_mean: env.env_us / n,
                    physics_us_mean: 0.0,
                };
                let max = env.ctx.scenarios.get(&env.scenario).map_or(0, EnvContext::max_steps);
                let spec = build_spec(
                    &SpecParts { env: "0", envs: &envs, backend: "keys", robot: &robot, scenario: &env.scenario, max_episode_steps: max, idle_timeout_s: env.cfg.idle_timeout_s },
                    &env.ctx,
                    status,
                );
                reply(&q, Ok(codec::encode(&spec)), &mut env.stats).await;
            },
            q = batches.recv_async() => {
                let Ok(q) = q else { break };
                let e = err(ErrorKind::WrongMode, "the keys backend runs one env in real time: use catchds/gym/0/step, not the batch step");
                reply(&q, Err(e), &mut env.stats).await;
            },
            () = tokio::time::sleep_until(deadline), if pending.is_some() => {
                match pending.take() {
                    Some(Pending::Step { query, .. } | Pending::Reset { query, .. }) => {
                        let m = format!("no joint state from {robot} for {} s: is the physics service (realtime clock) or the robot running?", env.cfg.state_timeout_s);
                        reply(&query, Err(err(ErrorKind::Fault, m)), &mut env.stats).await;
                    }
                    Some(Pending::Home { query, at_rest, .. }) => {
                        let m = if at_rest {
                            format!("the arm is at rest but no ball was seen within {} s", env.cfg.ball_wait_s)
                        } else {
                            "the arm did not reach rest within 5 s".to_string()
                        };
                        reply(&query, Err(err(ErrorKind::Unavailable, m)), &mut env.stats).await;
                    }
                    None => {}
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
