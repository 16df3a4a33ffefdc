//! The env server: `catchds gym`'s envs behind Zenoh queryables.
//!
//! | key | role |
//! |---|---|
//! | `catchds/gym/{env}/reset` | [`GymReset`] → [`Transition`] (or [`Released`] with `release`) |
//! | `catchds/gym/{env}/step` | [`GymStep`] → [`Transition`] |
//! | `catchds/gym/{env}/spec` | any payload → [`GymSpec`] (spaces, reward, limits, the env's status) |
//! | `catchds/gym/batch/step` | [`BatchStep`] → [`BatchReply`]: many envs in one query |
//! | `catchds/@alive/{robot}/gym-{env}` | liveliness token per env |
//!
//! Errors are answered with `reply_err` carrying a [`ServiceError`]: `bad_request` (the
//! payload does not decode, an action of the wrong shape or with NaN/∞, a seed that is not
//! an unsigned 64-bit integer, an env id the server does not have in a batch),
//! `unknown_scenario`, `wrong_mode` (a step before a reset, after the episode ended, or on
//! an env the client has not reset; `expert`/`residual` on a server without models),
//! `unavailable` (the env is held by another client), `fault` (the physics failed; reset).
//! A refused request changes nothing and the server keeps serving.
//!
//! # Claims and the idle reclaim
//! An env serves one client at a time: a reset claims it for the request's `client` id,
//! and requests from other clients are refused (`unavailable`) until the holder releases it
//! (a reset with `release`, which the Python client sends on `close()`) or sends nothing for
//! [`ServerConfig::idle_timeout_s`] (default 60 s): then the env is reclaimed (its world is
//! dropped) and any client may reset it. A client that vanishes mid-episode therefore holds
//! its env for at most the idle timeout.
//!
//! # Concurrency
//! Each env has its own task and lock: requests on different envs run in parallel on the
//! runtime's worker threads (two by default), requests on one env in arrival order. A
//! batch locks its envs (in env order, so two batches cannot deadlock), checks every item,
//! and only then runs them on up to [`ServerConfig::threads`] scoped OS threads (the
//! receiving thread is one of them; one per 4 envs at most) that take the items from a
//! shared queue, resets first, so a 64-env batch keeps both cores busy.
//!
//! # Faults
//! A step the physics faults on ends its env's episode, and so does a step that panics (a
//! bug; the env catches it). A single step is answered `fault`; in a batch, whose other
//! envs have moved on, the item comes back as a truncated transition whose `info.reason`
//! starts with "physics fault: " ("internal error: " for a panic; reward 0, the last
//! observation), so that the other items' transitions are not lost with it. Either way the
//! next reset rebuilds the env's world.

use std::collections::HashMap;
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::codec::{self, ENCODING};
use catchds_schemas::keys::{self, EnvId, RobotName, ServiceName};
use catchds_schemas::messages::{ErrorKind, ServiceError};
use zenoh::Session;
use zenoh::query::Query;

use crate::env::{CatchEnv, EnvContext, EnvError};
use crate::spec::action_spec;
use catchds_schemas::gym::{
    ActionMode, BatchItem, BatchReply, BatchStep, EnvStatus, GymReset, GymSpec, GymStep, Released, Transition,
};

/// What the server runs.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Number of envs; their ids are `0`, `1`, … (default 1).
    pub envs: usize,
    /// The `{robot}` segment of the liveliness tokens (default `icubSim`).
    pub robot: RobotName,
    /// An env whose client sent nothing for this long is reclaimed \[s\] (default 60).
    pub idle_timeout_s: f64,
    /// OS threads a batch is spread over (default 2, the cores of the reference machine).
    pub threads: usize,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            envs: 1,
            robot: RobotName::sim(),
            idle_timeout_s: 60.0,
            threads: 2,
        }
    }
}

/// Counters of one server run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServerStats {
    /// Resets run (single and batch).
    pub resets: u64,
    /// Steps run (single and batch).
    pub steps: u64,
    /// Batch queries answered.
    pub batches: u64,
    /// Requests refused.
    pub refused: u64,
    /// Envs taken back from idle clients.
    pub reclaimed: u64,
    /// Batch items answered truncated after a physics fault or a panic in their env.
    pub faults: u64,
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// A bad setting.
    #[error("{0}")]
    Config(String),
    /// A Zenoh declaration failed.
    #[error("zenoh: {what}: {reason}")]
    Zenoh {
        /// What was being declared.
        what: String,
        /// Zenoh's error.
        reason: String,
    },
}

/// Envs per worker thread below which a batch does not start another thread.
const MIN_ENVS_PER_THREAD: usize = 4;

#[derive(Default)]
struct Counters {
    resets: AtomicU64,
    steps: AtomicU64,
    batches: AtomicU64,
    refused: AtomicU64,
    reclaimed: AtomicU64,
    faults: AtomicU64,
}

#[derive(Default)]
struct SlotStats {
    steps: u64,
    reclaimed: u64,
    refused: u64,
    env_us: f64,
    physics_us: f64,
}

struct SlotState {
    env: CatchEnv,
    claim: Option<u64>,
    last_used: Instant,
    stats: SlotStats,
}

struct Slot {
    id: EnvId,
    state: Mutex<SlotState>,
}

impl Slot {
    fn lock(&self) -> MutexGuard<'_, SlotState> {
        // The envs catch their own panics (`CatchEnv::step`, `reset`), so a poisoned lock
        // means a panic elsewhere under it, which leaves the env usable.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

struct Shared {
    cfg: ServerConfig,
    ctx: Arc<EnvContext>,
    slots: Vec<Slot>,
    index: HashMap<String, usize>,
    counters: Counters,
    env_ids: Vec<String>,
}

fn zerr(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> StartError {
    let what = what.into();
    move |e| StartError::Zenoh {
        what,
        reason: e.to_string(),
    }
}

fn env_error(e: EnvError) -> ServiceError {
    ServiceError::new(e.kind(), e.to_string())
}

fn bad_request(e: impl std::fmt::Display) -> ServiceError {
    ServiceError::new(ErrorKind::BadRequest, e.to_string())
}

impl Shared {
    /// `cfg.envs` fresh envs on `ctx`, none claimed.
    fn new(ctx: Arc<EnvContext>, cfg: ServerConfig) -> Self {
        let now = Instant::now();
        let slots: Vec<Slot> = (0..cfg.envs)
            .map(|i| Slot {
                id: EnvId::index(i),
                state: Mutex::new(SlotState {
                    env: CatchEnv::new(ctx.clone(), i),
                    claim: None,
                    last_used: now,
                    stats: SlotStats::default(),
                }),
            })
            .collect();
        let env_ids: Vec<String> = slots.iter().map(|s| s.id.to_string()).collect();
        let index = env_ids
            .iter()
            .enumerate()
            .map(|(i, id)| (id.clone(), i))
            .collect();
        Shared {
            cfg,
            ctx,
            slots,
            index,
            counters: Counters::default(),
            env_ids,
        }
    }

    fn timeout(&self) -> Duration {
        Duration::from_secs_f64(self.cfg.idle_timeout_s.max(0.0))
    }

    fn reclaim(&self, slot: &Slot, st: &mut SlotState, why: &str) {
        if let Some(client) = st.claim.take() {
            st.env.release();
            st.stats.reclaimed += 1;
            self.counters.reclaimed.fetch_add(1, Ordering::Relaxed);
            tracing::info!(env = slot.id.as_str(), client, "env reclaimed: {why}");
        }
    }

    /// Whether `client` may use the env, changing nothing: `Ok(false)` if it is free or the
    /// client's own, `Ok(true)` if another client holds it but was idle past the timeout (so
    /// it is to be reclaimed first), an `unavailable` error if another client holds it.
    fn admissible(
        &self,
        slot: &Slot,
        st: &SlotState,
        client: u64,
        now: Instant,
    ) -> Result<bool, ServiceError> {
        match st.claim {
            Some(c) if c != client => {
                let idle = now.saturating_duration_since(st.last_used);
                if idle > self.timeout() {
                    Ok(true)
                } else {
                    Err(ServiceError::new(
                        ErrorKind::Unavailable,
                        format!(
                            "env {} is in use by another client (idle {:.1} s); it is freed when that client closes it or after {} s without requests; use another env_id",
                            slot.id,
                            idle.as_secs_f64(),
                            self.cfg.idle_timeout_s
                        ),
                    ))
                }
            }
            _ => Ok(false),
        }
    }

    fn own(&self, slot: &Slot, st: &SlotState, client: u64) -> Result<(), ServiceError> {
        if st.claim == Some(client) {
            Ok(())
        } else {
            Err(ServiceError::new(
                ErrorKind::WrongMode,
                format!(
                    "env {} has no episode of this client: send a reset first (an env idle for {} s is released)",
                    slot.id, self.cfg.idle_timeout_s
                ),
            ))
        }
    }

    fn refuse(&self, st: &mut SlotState, err: ServiceError) -> ServiceError {
        st.stats.refused += 1;
        self.refused(err)
    }

    fn refused(&self, err: ServiceError) -> ServiceError {
        let n = self.counters.refused.fetch_add(1, Ordering::Relaxed) + 1;
        if catchds_schemas::throttle::logged(n) {
            tracing::warn!(refused = n, "refused a gym request: {err}");
        }
        err
    }

    fn record(&self, st: &mut SlotState, t: &Transition, step: bool) {
        if step {
            st.stats.steps += 1;
            st.stats.env_us += t.timing.env_us;
            st.stats.physics_us += t.timing.physics_us;
            self.counters.steps.fetch_add(1, Ordering::Relaxed);
        } else {
            self.counters.resets.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn reset(&self, i: usize, bytes: &[u8], started: Instant) -> Result<Vec<u8>, ServiceError> {
        let slot = &self.slots[i];
        let mut st = slot.lock();
        let req = codec::decode::<GymReset>(bytes).map_err(|e| self.refuse(&mut st, bad_request(e)))?;
        let now = Instant::now();
        let reclaim = self
            .admissible(slot, &st, req.client, now)
            .map_err(|e| self.refuse(&mut st, e))?;
        if req.release {
            if st.claim == Some(req.client) {
                st.claim = None;
                st.env.release();
                tracing::debug!(env = slot.id.as_str(), client = req.client, "env released");
            }
            return Ok(codec::encode(&Released {
                version: PROTOCOL_VERSION,
                env: slot.id.to_string(),
                episodes: st.env.episodes(),
            }));
        }
        // A reset that will be refused leaves an idle client's env to the sweep.
        if let Err(e) = st.env.check_reset(&req.params) {
            return Err(self.refuse(&mut st, env_error(e)));
        }
        if reclaim {
            self.reclaim(slot, &mut st, "its client was idle past the timeout");
        }
        match st.env.reset(&req.params) {
            Ok(mut t) => {
                st.claim = Some(req.client);
                st.last_used = now;
                self.record(&mut st, &t, false);
                drop(st);
                t.timing.server_us = started.elapsed().as_secs_f64() * 1e6;
                Ok(codec::encode(&t))
            }
            Err(e) => Err(self.refuse(&mut st, env_error(e))),
        }
    }

    fn step(&self, i: usize, bytes: &[u8], started: Instant) -> Result<Vec<u8>, ServiceError> {
        let slot = &self.slots[i];
        let mut st = slot.lock();
        let req = codec::decode::<GymStep>(bytes).map_err(|e| self.refuse(&mut st, bad_request(e)))?;
        let now = Instant::now();
        // An env an idle client holds is not this client's episode either: refused, and
        // left to the sweep.
        if let Err(e) = self
            .admissible(slot, &st, req.client, now)
            .and_then(|_| self.own(slot, &st, req.client))
        {
            return Err(self.refuse(&mut st, e));
        }
        st.last_used = now;
        match st.env.step(&req.action) {
            Ok(mut t) => {
                self.record(&mut st, &t, true);
                drop(st);
                t.timing.server_us = started.elapsed().as_secs_f64() * 1e6;
                Ok(codec::encode(&t))
            }
            Err(e) => Err(self.refuse(&mut st, env_error(e))),
        }
    }

    fn spec(&self, i: usize) -> Vec<u8> {
        let slot = &self.slots[i];
        let st = slot.lock();
        let n = st.stats.steps.max(1) as f64;
        let status = EnvStatus {
            claimed: st.claim.is_some(),
            idle_s: if st.claim.is_some() {
                st.last_used.elapsed().as_secs_f64()
            } else {
                0.0
            },
            episodes: st.env.episodes(),
            steps: st.stats.steps,
            reclaimed: st.stats.reclaimed,
            refused: st.stats.refused,
            step_us_mean: st.stats.env_us / n,
            physics_us_mean: st.stats.physics_us / n,
        };
        let spec = build_spec(
            &SpecParts {
                env: slot.id.as_str(),
                envs: &self.env_ids,
                backend: "embedded",
                robot: &self.cfg.robot,
                scenario: st.env.scenario(),
                max_episode_steps: st.env.max_steps(),
                idle_timeout_s: self.cfg.idle_timeout_s,
            },
            &self.ctx,
            status,
        );
        drop(st);
        codec::encode(&spec)
    }

    fn sweep(&self) {
        let now = Instant::now();
        for slot in &self.slots {
            let mut st = slot.lock();
            if st.claim.is_some() && now.saturating_duration_since(st.last_used) > self.timeout() {
                self.reclaim(slot, &mut st, "its client was idle past the timeout");
            }
        }
    }

    fn stats(&self) -> ServerStats {
        let c = &self.counters;
        ServerStats {
            resets: c.resets.load(Ordering::Relaxed),
            steps: c.steps.load(Ordering::Relaxed),
            batches: c.batches.load(Ordering::Relaxed),
            refused: c.refused.load(Ordering::Relaxed),
            reclaimed: c.reclaimed.load(Ordering::Relaxed),
            faults: c.faults.load(Ordering::Relaxed),
        }
    }
}

/// What a [`GymSpec`] needs besides the context and the status.
pub(crate) struct SpecParts<'a> {
    pub(crate) env: &'a str,
    pub(crate) envs: &'a [String],
    pub(crate) backend: &'a str,
    pub(crate) robot: &'a RobotName,
    pub(crate) scenario: &'a str,
    pub(crate) max_episode_steps: u64,
    pub(crate) idle_timeout_s: f64,
}

/// The spec of one env.
pub(crate) fn build_spec(p: &SpecParts<'_>, ctx: &EnvContext, status: EnvStatus) -> GymSpec {
    GymSpec {
        version: PROTOCOL_VERSION,
        env: p.env.to_string(),
        envs: p.envs.to_vec(),
        backend: p.backend.into(),
        robot: p.robot.to_string(),
        scenario: p.scenario.to_string(),
        scenarios: ctx.scenarios.keys().cloned().collect(),
        control_dt_s: catchds_physics::world::CONTROL_DT_S,
        max_episode_steps: p.max_episode_steps,
        observation: ctx.obs.spec(),
        actions: ActionMode::ALL
            .iter()
            .map(|&m| action_spec(ctx.robot(), m))
            .collect(),
        reward: ctx.reward.spec(),
        expert_available: ctx.expert_available(),
        idle_timeout_s: p.idle_timeout_s,
        status,
    }
}

pub(crate) fn payload(query: &Query) -> Vec<u8> {
    query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default()
}

/// Declares a queryable on `key` whose queries `answer` replies to in the callback.
async fn answering(
    session: &Session,
    key: String,
    what: &'static str,
    answer: impl Fn(&Query) + Send + Sync + 'static,
) -> Result<zenoh::query::Queryable<()>, StartError> {
    session
        .declare_queryable(key)
        .callback(move |q| answer(&q))
        .await
        .map_err(zerr(what))
}

fn answer_now(query: &Query, result: Result<Vec<u8>, ServiceError>) {
    use zenoh::Wait as _;
    let sent = match result {
        Ok(bytes) => query
            .reply(query.key_expr().clone(), bytes)
            .encoding(ENCODING)
            .wait(),
        Err(err) => query.reply_err(codec::encode(&err)).encoding(ENCODING).wait(),
    };
    if let Err(e) = sent {
        tracing::warn!("replying on {}: {e}", query.key_expr());
    }
}

/// Serves one env's three queryables. The requests are answered in Zenoh's callback, on
/// the thread that received them: no hop to another thread on the way, which is most of a
/// loopback round trip. Requests from one session arrive on one link and are answered in
/// order; different client sessions are served on different threads.
async fn serve_env(
    shared: Arc<Shared>,
    i: usize,
    session: Session,
    ready: tokio::sync::mpsc::Sender<Result<(), StartError>>,
) -> Result<(), StartError> {
    let id = shared.slots[i].id.clone();
    let s = shared.clone();
    let _resets = answering(&session, keys::gym_reset(&id), "queryable gym reset", move |q| {
        let started = Instant::now();
        answer_now(q, s.reset(i, &payload(q), started));
    })
    .await?;
    let s = shared.clone();
    let _steps = answering(&session, keys::gym_step(&id), "queryable gym step", move |q| {
        let started = Instant::now();
        answer_now(q, s.step(i, &payload(q), started));
    })
    .await?;
    let s = shared.clone();
    let _specs = answering(&session, keys::gym_spec(&id), "queryable gym spec", move |q| {
        answer_now(q, Ok(s.spec(i)));
    })
    .await?;
    let name = ServiceName::new(&format!("gym-{id}")).map_err(|e| StartError::Config(e.to_string()))?;
    let _token = session
        .liveliness()
        .declare_token(keys::alive(&shared.cfg.robot, &name))
        .await
        .map_err(zerr("liveliness token"))?;
    let _ = ready.send(Ok(())).await;
    std::future::pending::<()>().await;
    Ok(())
}

async fn serve_batch(
    shared: Arc<Shared>,
    session: Session,
    ready: tokio::sync::mpsc::Sender<Result<(), StartError>>,
) -> Result<(), StartError> {
    // Answered in the callback like the per-env queries; the batch itself spreads over
    // scoped threads, so the receiving thread is one of its workers.
    let _batches = session
        .declare_queryable(keys::gym_batch_step())
        .callback(move |q| {
            let started = Instant::now();
            let r = shared.batch(&payload(&q), started);
            answer_now(&q, r);
        })
        .await
        .map_err(zerr("queryable gym/batch/step"))?;
    let _ = ready.send(Ok(())).await;
    std::future::pending::<()>().await;
    Ok(())
}

/// Most envs one server holds.
pub const MAX_ENVS: usize = 4096;

/// `--envs`: 1 to [`MAX_ENVS`].
pub fn check_envs(n: usize) -> Result<(), StartError> {
    if (1..=MAX_ENVS).contains(&n) {
        Ok(())
    } else {
        Err(StartError::Config(format!("--envs {n}: give 1..={MAX_ENVS}")))
    }
}

/// Longest idle timeout \[s\] (about 11.6 days; a longer one overflows the clock's sums).
pub const MAX_IDLE_TIMEOUT_S: f64 = 1e6;

/// `--idle-timeout`: a positive, finite number of seconds, at most [`MAX_IDLE_TIMEOUT_S`].
pub fn check_idle_timeout(s: f64) -> Result<(), StartError> {
    if s.is_finite() && s > 0.0 && s <= MAX_IDLE_TIMEOUT_S {
        Ok(())
    } else {
        Err(StartError::Config(format!(
            "--idle-timeout {s}: give a positive number of seconds, at most {MAX_IDLE_TIMEOUT_S:e}"
        )))
    }
}

/// Runs the env server on `session` until `shutdown` completes; returns its counters.
///
/// Declares every env's queryables, then its liveliness token (a client that sees an env's
/// token can query it), logs "gym server up" once all are declared, then serves.
pub async fn run(
    session: &Session,
    ctx: EnvContext,
    cfg: ServerConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<ServerStats, StartError> {
    check_envs(cfg.envs)?;
    check_idle_timeout(cfg.idle_timeout_s)?;
    let shared = Arc::new(Shared::new(Arc::new(ctx), cfg));
    let mut tasks = tokio::task::JoinSet::new();
    // Every declaring task reports Ok once its queryables (and token) are declared, or its
    // error; the server is up when all have.
    let (ready_tx, mut ready_rx) = tokio::sync::mpsc::channel::<Result<(), StartError>>(8);
    for i in 0..shared.slots.len() {
        let (s, z) = (shared.clone(), session.clone());
        let tx = ready_tx.clone();
        tasks.spawn(async move {
            if let Err(e) = serve_env(s, i, z, tx.clone()).await {
                let _ = tx.send(Err(e)).await;
            }
        });
    }
    {
        let (s, z) = (shared.clone(), session.clone());
        let tx = ready_tx.clone();
        tasks.spawn(async move {
            if let Err(e) = serve_batch(s, z, tx.clone()).await {
                let _ = tx.send(Err(e)).await;
            }
        });
    }
    drop(ready_tx);
    for _ in 0..=shared.slots.len() {
        match ready_rx.recv().await {
            Some(Ok(())) => {}
            Some(Err(e)) => {
                tasks.abort_all();
                return Err(e);
            }
            None => break,
        }
    }
    {
        let s = shared.clone();
        let every = Duration::from_secs_f64((s.cfg.idle_timeout_s / 4.0).clamp(0.05, 1.0));
        tasks.spawn(async move {
            let mut tick = tokio::time::interval(every);
            loop {
                tick.tick().await;
                s.sweep();
            }
        });
    }
    tracing::info!(
        envs = shared.slots.len(),
        robot = shared.cfg.robot.as_str(),
        scenario = shared.ctx.default_scenario.as_str(),
        expert = shared.ctx.expert_available(),
        idle_timeout_s = shared.cfg.idle_timeout_s,
        "gym server up (embedded backend)"
    );
    tokio::pin!(shutdown);
    let result = tokio::select! {
        () = &mut shutdown => Ok(()),
        Some(Err(e)) = ready_rx.recv() => Err(e),
    };

    tasks.abort_all();
    while tasks.join_next().await.is_some() {}
    let stats = shared.stats();
    tracing::info!(?stats, "gym server stopped");
    result.map(|()| stats)
}

mod batch;
#[cfg(test)]
mod tests;
