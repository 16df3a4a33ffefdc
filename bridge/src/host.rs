//! The envs of one server without the network: claims, the idle reclaim, single and batch
//! requests as encoded bytes in, encoded replies or a [`ServiceError`] out. [`crate::server`]
//! puts it behind Zenoh queryables; the Python package's in-process env calls it directly,
//! so both answer a request with the same bytes.
//!
//! # Claims and the idle reclaim
//! An env serves one client at a time: a reset claims it for the request's `client` id,
//! and requests from other clients are refused (`unavailable`) until the holder releases it
//! (a reset with `release`, which the Python client sends on `close()`) or sends nothing for
//! [`ServerConfig::idle_timeout_s`] (default 60 s): then the env is reclaimed (its episode is
//! dropped) and any client may reset it. A client that vanishes mid-episode therefore holds
//! its env for at most the idle timeout.
//!
//! # Concurrency
//! Each env has its own lock: requests on different envs run in parallel, requests on one
//! env in arrival order. A batch locks its envs (in env order, so two batches cannot
//! deadlock), checks every item, and only then runs them on up to [`ServerConfig::threads`]
//! scoped OS threads (the calling thread is one of them; one per 4 envs at most) that take
//! the items from a shared queue, resets first, so a 64-env batch keeps both cores busy.
//!
//! # Faults
//! A step the physics faults on ends its env's episode, and so does a step that panics (a
//! bug; the env catches it). A single step is answered `fault`; in a batch, whose other
//! envs have moved on, the item comes back as a truncated transition whose `info.reason`
//! starts with "physics fault: " ("internal error: " for a panic; reward 0, the last
//! observation), so that the other items' transitions are not lost with it. Either way the
//! next reset starts afresh from a copy of the settled world (`catchds_physics::SettledWorlds`).

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::codec;
use catchds_schemas::keys::{EnvId, RobotName};
use catchds_schemas::messages::{ErrorKind, ServiceError};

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

/// The envs of one server, their claims and counters (see the module docs). Shared by the
/// threads that answer requests.
pub struct EnvHost {
    cfg: ServerConfig,
    ctx: Arc<EnvContext>,
    slots: Vec<Slot>,
    index: HashMap<String, usize>,
    counters: Counters,
    env_ids: Vec<String>,
}

fn env_error(e: EnvError) -> ServiceError {
    ServiceError::new(e.kind(), e.to_string())
}

fn bad_request(e: impl std::fmt::Display) -> ServiceError {
    ServiceError::new(ErrorKind::BadRequest, e.to_string())
}

impl EnvHost {
    /// `cfg.envs` fresh envs on `ctx`, none claimed.
    pub fn new(ctx: Arc<EnvContext>, cfg: ServerConfig) -> Self {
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
        EnvHost {
            cfg,
            ctx,
            slots,
            index,
            counters: Counters::default(),
            env_ids,
        }
    }

    /// The configuration it runs.
    pub fn config(&self) -> &ServerConfig {
        &self.cfg
    }

    /// The context its envs share.
    pub fn context(&self) -> &EnvContext {
        &self.ctx
    }

    /// Its env ids, `0` … `N-1`, in index order.
    pub fn env_ids(&self) -> &[String] {
        &self.env_ids
    }

    /// The index of env `id`, if it has one of that id.
    pub fn index_of(&self, id: &str) -> Option<usize> {
        self.index.get(id).copied()
    }

    /// How long a claim survives without requests.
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

    /// Answers a [`GymReset`] (encoded in `bytes`) for env index `i`: the encoded
    /// [`Transition`] of the new episode, or [`Released`] for a release. `started` is when
    /// the request arrived (for `timing.server_us`).
    pub fn reset(&self, i: usize, bytes: &[u8], started: Instant) -> Result<Vec<u8>, ServiceError> {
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

    /// Answers a [`GymStep`] (encoded in `bytes`) for env index `i`: the encoded
    /// [`Transition`], or why it was refused (nothing changed then).
    pub fn step(&self, i: usize, bytes: &[u8], started: Instant) -> Result<Vec<u8>, ServiceError> {
        let req = match codec::decode::<GymStep>(bytes) {
            Ok(req) => req,
            Err(e) => return Err(self.refuse(&mut self.slots[i].lock(), bad_request(e))),
        };
        self.step_request(i, &req, started).map(|t| codec::encode(&t))
    }

    /// [`EnvHost::step`] of a decoded request: its transition, not encoded (what the
    /// in-process env writes into its arrays). The request is checked as decoding checks
    /// it (a finite action of at most the protocol's width).
    pub fn step_request(
        &self,
        i: usize,
        req: &GymStep,
        started: Instant,
    ) -> Result<Transition, ServiceError> {
        let slot = &self.slots[i];
        let mut st = slot.lock();
        if let Err(e) = codec::Message::validate(req) {
            return Err(self.refuse(&mut st, bad_request(e)));
        }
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
                Ok(t)
            }
            Err(e) => Err(self.refuse(&mut st, env_error(e))),
        }
    }

    /// The encoded [`GymSpec`] of env index `i`, with its live status.
    pub fn spec(&self, i: usize) -> Vec<u8> {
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

    /// Reclaims the envs whose clients were idle past the timeout.
    pub fn sweep(&self) {
        let now = Instant::now();
        for slot in &self.slots {
            let mut st = slot.lock();
            if st.claim.is_some() && now.saturating_duration_since(st.last_used) > self.timeout() {
                self.reclaim(slot, &mut st, "its client was idle past the timeout");
            }
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> ServerStats {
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

mod batch;
#[cfg(test)]
mod tests;
