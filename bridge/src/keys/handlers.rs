//! What the keys env does with each message and query.

use super::io::{Commands, Inputs};
use super::*;

impl Pending {
    pub(super) fn deadline(&self) -> TokioInstant {
        match self {
            Pending::Step { deadline, .. }
            | Pending::Reset { deadline, .. }
            | Pending::Home { deadline, .. } => *deadline,
        }
    }
}

impl KeysEnv {
    pub(super) fn new(ctx: EnvContext, cfg: KeysConfig, first: JointState) -> Self {
        let ctx = Arc::new(ctx);
        Self {
            mapper: ctx.mapper().clone(),
            kin: ctx.robot().kinematics().clone(),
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
        }
    }

    /// Replies to `query` with the episode's first transition.
    pub(super) async fn reply_first(&mut self, query: &Query, started: Instant) {
        if let Some(ep) = self.episode.take() {
            let t = self.transition(&ep, self.info(&ep), 0.0, (false, false), started);
            self.episode = Some(ep);
            reply(query, Ok(codec::encode(&t)), &mut self.stats).await;
        }
    }

    /// A ball observation (`None`: it did not decode); on hardware, any sample on the
    /// ball's key is the ball a reset at rest waits for.
    pub(super) async fn on_ball(&mut self, b: Option<BallObservation>, pending: &mut Option<Pending>) {
        if let Some(b) = b {
            self.ball = Some(b.clone());
            self.balls.push(b);
        }
        if let Some(Pending::Home { at_rest: true, .. }) = pending
            && let Some(Pending::Home {
                query,
                started,
                params,
                ..
            }) = pending.take()
        {
            let t0 = self.state.as_ref().map_or(0.0, |s| s.stamp_s);
            let seed = params.seed.unwrap_or(self.next_seed);
            self.start_episode(&params, None, seed, t0);
            self.reply_first(&query, started).await;
            self.clear_messages();
        }
    }

    /// A joint state: it ends a step that waits for it, or a reset; on hardware it drives
    /// the arm home.
    pub(super) async fn on_state(
        &mut self,
        js: JointState,
        pending: &mut Option<Pending>,
        out: &mut Commands,
    ) {
        self.state = Some(js.clone());
        self.states.push(js.clone());
        match pending.take() {
            // Not yet the state 20 ms on: the step waits on.
            Some(step @ Pending::Step { target_s, .. }) if js.stamp_s < target_s - 1e-6 => {
                *pending = Some(step);
            }
            Some(Pending::Step {
                query,
                started,
                clipped,
                effort,
                ..
            }) => {
                let r = self
                    .finish_step(started, clipped, effort)
                    .map(|t| codec::encode(&t));
                reply(&query, r, &mut self.stats).await;
            }
            Some(Pending::Reset { query, started, .. }) => {
                if let Some(ep) = self.episode.as_mut() {
                    ep.t0_s = js.stamp_s.min(ep.t0_s);
                    ep.last_step_stamp_s = js.stamp_s;
                }
                self.take_messages();
                self.reply_first(&query, started).await;
                self.clear_messages();
            }
            Some(Pending::Home {
                query,
                deadline,
                started,
                at_rest,
                params,
            }) => {
                let rest = self.mapper.rest_command();
                let near = js.q[..ARM_DOF]
                    .iter()
                    .zip(&rest)
                    .all(|(q, r)| (q - r).abs() < 0.1);
                self.seq += 1;
                out.send(js.stamp_s, self.seq, rest).await;
                let deadline = if near && !at_rest {
                    TokioInstant::now() + Duration::from_secs_f64(self.cfg.ball_wait_s)
                } else {
                    deadline
                };
                self.balls.clear();
                *pending = Some(Pending::Home {
                    query,
                    deadline,
                    started,
                    at_rest: at_rest || near,
                    params,
                });
            }
            None => {}
        }
    }

    /// The request `q` carries, or `None` once it is refused as a bad request.
    pub(super) async fn request<M: Message>(&mut self, q: &Query) -> Option<M> {
        match codec::decode::<M>(&payload(q)) {
            Ok(r) => Some(r),
            Err(e) => {
                reply(q, Err(err(ErrorKind::BadRequest, e.to_string())), &mut self.stats).await;
                None
            }
        }
    }

    /// A step query: its action's command goes out, and the step waits for the state 20 ms
    /// on (the returned pending step), or it is refused.
    pub(super) async fn on_step(
        &mut self,
        q: Query,
        out: &mut Commands,
        state_wait: Duration,
    ) -> Option<Pending> {
        let started = Instant::now();
        let req = self.request::<GymStep>(&q).await?;
        // An env an idle client holds is not this client's episode either: refused, and
        // left to the sweep.
        if let Err(e) = self.admissible(req.client) {
            reply(&q, Err(e), &mut self.stats).await;
            return None;
        }
        if self.claim != Some(req.client) {
            let e = err(
                ErrorKind::WrongMode,
                "env 0 has no episode of this client: send a reset first",
            );
            reply(&q, Err(e), &mut self.stats).await;
            return None;
        }
        self.last_used = Instant::now();
        let Some(ep) = self.episode.as_ref() else {
            let e = err(ErrorKind::WrongMode, "env 0 has no episode: send a reset first");
            reply(&q, Err(e), &mut self.stats).await;
            return None;
        };
        if let Some(how) = &ep.ended {
            let m = format!("env 0: the episode ended ({how}); send a reset");
            reply(&q, Err(err(ErrorKind::WrongMode, m)), &mut self.stats).await;
            return None;
        }
        let (mode, expert_on, last) = (ep.mode, ep.expert_on, ep.last_step_stamp_s);
        let expert = expert_on.then(|| self.expert_command());
        match self.mapper.command(mode, &req.action, expert.as_ref()) {
            Ok((command, clipped)) => {
                let stamp = self.state.as_ref().map_or(0.0, |s| s.stamp_s);
                self.seq += 1;
                out.send(stamp, self.seq, command).await;
                let mut effort = 0.0;
                if let Some(ep) = self.episode.as_mut() {
                    let d2: f64 = command
                        .iter()
                        .zip(&ep.command)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum();
                    effort = -self.ctx.reward.effort_per_rad2 * d2;
                    ep.command = command;
                }
                let target_s = last + catchds_physics::world::CONTROL_DT_S;
                let deadline = TokioInstant::now() + state_wait;
                Some(Pending::Step {
                    query: q,
                    target_s,
                    deadline,
                    started,
                    clipped,
                    effort,
                })
            }
            Err(e) => {
                let e = EnvError::from(e);
                reply(&q, Err(err(e.kind(), e.to_string())), &mut self.stats).await;
                None
            }
        }
    }

    /// A reset query: a release, a refusal, or a reset that waits for the physics' new
    /// episode (simulation) or for the arm at rest and a ball (hardware).
    pub(super) async fn on_reset(
        &mut self,
        q: Query,
        session: &Session,
        robot: &RobotName,
        inputs: &Inputs,
        state_wait: Duration,
    ) -> Result<Option<Pending>, StartError> {
        let started = Instant::now();
        let Some(req) = self.request::<GymReset>(&q).await else {
            return Ok(None);
        };
        let reclaim = match self.admissible(req.client) {
            Ok(r) => r,
            Err(e) => {
                reply(&q, Err(e), &mut self.stats).await;
                return Ok(None);
            }
        };
        if req.release {
            if self.claim == Some(req.client) {
                self.claim = None;
                self.episode = None;
            }
            let r = Released {
                version: PROTOCOL_VERSION,
                env: "0".into(),
                episodes: self.episodes,
            };
            reply(&q, Ok(codec::encode(&r)), &mut self.stats).await;
            return Ok(None);
        }
        if let Err(e) = self.check_reset(&req.params) {
            reply(&q, Err(e), &mut self.stats).await;
            return Ok(None);
        }
        let seed = req.params.seed.unwrap_or(self.next_seed);
        let scenario = req
            .params
            .scenario
            .clone()
            .unwrap_or_else(|| self.scenario.clone());
        // Simulation (the physics service's token is alive): ask it for the episode.
        let physics = ServiceName::new("physics").map_err(|e| StartError::Config(e.to_string()))?;
        let sim = match session
            .liveliness()
            .get(keys::alive(robot, &physics))
            .timeout(Duration::from_millis(300))
            .await
        {
            Ok(r) => r.recv_async().await.is_ok(),
            Err(_) => false,
        };
        let ask = session
            .get(keys::sim_reset(robot))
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
                    // The physics has reset: the env is now this client's (an idle client's
                    // is taken only by a reset that goes ahead).
                    self.take_for(req.client, reclaim);
                    // Everything received before the reply belongs to the old episode.
                    while inputs.states.try_recv().ok().flatten().is_some() {}
                    while inputs.balls.try_recv().ok().flatten().is_some() {}
                    self.clear_messages();
                    self.ball = None;
                    self.start_episode(&req.params, Some(r.episode), seed, r.stamp_s);
                    return Ok(Some(Pending::Reset {
                        query: q,
                        deadline: TokioInstant::now() + state_wait,
                        started,
                    }));
                }
                Err(e) => {
                    let e = err(
                        ErrorKind::Fault,
                        format!("the physics service's reset reply: {e}"),
                    );
                    reply(&q, Err(e), &mut self.stats).await;
                }
            },
            Some(Err(e)) => {
                // The physics service's own error, kind and message, as it said it.
                let se = codec::decode::<ServiceError>(&e.payload().to_bytes()).unwrap_or_else(|d| {
                    err(
                        ErrorKind::Fault,
                        format!(
                            "the physics service refused the reset, in a reply that does not decode: {d}"
                        ),
                    )
                });
                reply(&q, Err(se), &mut self.stats).await;
            }
            None if sim => {
                let m = format!(
                    "the physics service of {robot} did not answer sim/reset within {} s",
                    self.cfg.state_timeout_s
                );
                reply(&q, Err(err(ErrorKind::Fault, m)), &mut self.stats).await;
            }
            None => {
                // Hardware: move to rest, then wait for the next ball.
                self.take_for(req.client, reclaim);
                self.next_seed = seed;
                let params = ResetParams {
                    seed: Some(seed),
                    ..req.params.clone()
                };
                let deadline = TokioInstant::now() + Duration::from_secs(5);
                return Ok(Some(Pending::Home {
                    query: q,
                    deadline,
                    started,
                    at_rest: false,
                    params,
                }));
            }
        }
        Ok(None)
    }

    /// The env's spec and live status.
    pub(super) fn spec(&self, robot: &RobotName, envs: &[String]) -> catchds_schemas::gym::GymSpec {
        let n = self.stats.steps.max(1) as f64;
        let status = EnvStatus {
            claimed: self.claim.is_some(),
            idle_s: if self.claim.is_some() {
                self.last_used.elapsed().as_secs_f64()
            } else {
                0.0
            },
            episodes: self.episodes,
            steps: self.stats.steps,
            reclaimed: self.stats.reclaimed,
            refused: self.stats.refused,
            step_us_mean: self.env_us / n,
            physics_us_mean: 0.0,
        };
        let max = self
            .ctx
            .scenarios
            .get(&self.scenario)
            .map_or(0, EnvContext::max_steps);
        let parts = SpecParts {
            env: "0",
            envs,
            backend: "keys",
            robot,
            scenario: &self.scenario,
            max_episode_steps: max,
            idle_timeout_s: self.cfg.idle_timeout_s,
        };
        build_spec(&parts, &self.ctx, status)
    }

    /// A pending step or reset whose state, rest or ball did not come in time.
    pub(super) async fn on_deadline(&mut self, pending: Pending, robot: &RobotName) {
        match pending {
            Pending::Step { query, .. } | Pending::Reset { query, .. } => {
                let m = format!(
                    "no joint state from {robot} for {} s: is the physics service (realtime clock) or the robot running?",
                    self.cfg.state_timeout_s
                );
                reply(&query, Err(err(ErrorKind::Fault, m)), &mut self.stats).await;
            }
            Pending::Home { query, at_rest, .. } => {
                let m = if at_rest {
                    format!(
                        "the arm is at rest but no ball was seen within {} s",
                        self.cfg.ball_wait_s
                    )
                } else {
                    "the arm did not reach rest within 5 s".to_string()
                };
                reply(&query, Err(err(ErrorKind::Unavailable, m)), &mut self.stats).await;
            }
        }
    }
}
