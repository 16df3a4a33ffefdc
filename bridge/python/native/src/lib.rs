//! `catchds._native`: the gym envs of `catchds gym` inside the Python process.
//!
//! [`Host`] wraps the bridge's [`EnvHost`], the same value the Zenoh server answers from, so
//! a request gets the same reply bytes here as over the network: the Python package decodes
//! both with one code path (`catchds._client`), and an in-process env gives the spec,
//! observations, rewards and infos of a server's, bit for bit. The hot calls skip the
//! bytes: `step_into` (one env) and `batch_into` (a vector env) run the decoded request
//! and write their results into NumPy arrays, with the values the client would have
//! decoded. Every call that runs envs releases the GIL while they work; a batch spreads
//! over the host's threads.
//!
//! Requests and replies are the MessagePack messages of `catchds_schemas::gym`. A refused
//! request comes back as `(False, ServiceError bytes)`, an answered one as `(True, reply
//! bytes)` (or, for the `_into` calls, `(True, results)`), as a Zenoh reply is either `ok`
//! or `err`.

use std::path::Path;
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

mod pool;

use pool::{Job, Pool};

use catchds_bridge::env::EnvContext;
use catchds_bridge::host::{EnvHost, ServerConfig, check_envs};
use catchds_controller::catching::{Catcher, CatcherConfig};
use catchds_physics::scenario::Scenario;
use catchds_robot::Robot;
use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::codec;
use catchds_schemas::gym::{ActionMode, BatchItem, BatchStep, GymInfo, GymStep, ResetParams, Transition};
use catchds_schemas::messages::{ErrorKind, ServiceError};
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray1, PyReadwriteArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::pybacked::PyBackedBytes;
use pyo3::types::{PyBytes, PyDict};

/// The reply to one request: `(True, reply)` or `(False, ServiceError)`, both encoded.
type Reply<'py> = (bool, Bound<'py, PyBytes>);

fn reply<'py>(py: Python<'py>, r: Result<Vec<u8>, ServiceError>) -> Reply<'py> {
    match r {
        Ok(bytes) => (true, PyBytes::new(py, &bytes)),
        Err(e) => (false, PyBytes::new(py, &codec::encode(&e))),
    }
}

/// A scenario by built-in name (`throw`, `slope`, `wire`) or TOML file path.
fn scenario(name: &str) -> PyResult<Scenario> {
    if Scenario::builtin_names().contains(&name) {
        Scenario::builtin(name).map_err(|e| PyValueError::new_err(e.to_string()))
    } else {
        Scenario::load(name).map_err(|e| PyValueError::new_err(format!("scenario {name:?}: {e}")))
    }
}

/// The catcher of the models in `dir` (`ds.json`, `ball.json`, `surfaces.json`), for the
/// envs' `expert` info and `residual` mode.
fn expert(robot: &Robot, dir: &str) -> PyResult<Catcher> {
    let models = catchds_bridge::models::load(Path::new(dir))
        .map_err(|e| PyValueError::new_err(format!("models {dir}: {e}")))?;
    Catcher::new(robot, models, CatcherConfig::default())
        .map_err(|e| PyValueError::new_err(format!("models {dir}: {e}")))
}

/// The envs of one in-process gym server (see the module docs).
///
/// `Host(envs=1, scenario="throw", seed=0, threads=2, models=None, idle_timeout_s=60.0)`:
/// `envs` envs with ids `"0"` … `"N-1"` on the iCub, resets that name no scenario run
/// `scenario` (a built-in name or a TOML file), unseeded resets derive their seeds from
/// `seed`, a batch spreads over `threads` OS threads, and `models` (a model directory,
/// as `catchds gym --models`) gives the envs the catcher as their expert.
#[pyclass(frozen, module = "catchds._native")]
struct Host {
    host: Arc<EnvHost>,
    /// The workers of `send`/`recv`, started by the first `send`.
    pool: OnceLock<Arc<Pool>>,
}

impl Drop for Host {
    fn drop(&mut self) {
        if let Some(p) = self.pool.get() {
            pool::shut_down(p);
        }
    }
}

/// How the rows of a batch or a `send` are reset.
struct ResetWith {
    scenario: Option<String>,
    mode: ActionMode,
    expert: bool,
}

impl ResetWith {
    fn new(scenario: Option<String>, action_mode: &str, expert: bool) -> PyResult<Self> {
        let mode = ActionMode::ALL
            .into_iter()
            .find(|m| m.as_str() == action_mode)
            .ok_or_else(|| PyValueError::new_err(format!("action_mode {action_mode:?}")))?;
        Ok(ResetWith {
            scenario,
            mode,
            expert,
        })
    }

    /// Env `env`'s item: a reset with `seed`, or a step with `action`.
    fn item(&self, env: &str, reset: bool, action: &[f64], seed: u64) -> BatchItem {
        BatchItem {
            env: env.to_string(),
            action: (!reset).then(|| action.to_vec()),
            reset: reset.then(|| ResetParams {
                seed: Some(seed),
                scenario: self.scenario.clone(),
                action_mode: self.mode,
                expert: self.expert,
            }),
        }
    }
}

impl Host {
    fn index(&self, env: &str) -> Result<usize, ServiceError> {
        self.host.index_of(env).ok_or_else(|| {
            ServiceError::new(
                ErrorKind::BadRequest,
                format!(
                    "no env {env:?}: this in-process host has envs {}",
                    self.host.env_ids().join(", ")
                ),
            )
        })
    }
}

impl Host {
    /// `request(host, index of env, when it arrived)`, run with the GIL released.
    fn answer<'py>(
        &self,
        py: Python<'py>,
        env: &str,
        request: impl FnOnce(&EnvHost, usize, Instant) -> Result<Vec<u8>, ServiceError> + Send,
    ) -> Reply<'py> {
        let started = Instant::now();
        let r = self
            .index(env)
            .and_then(|i| py.detach(|| request(&self.host, i, started)));
        reply(py, r)
    }
}

#[pymethods]
impl Host {
    #[new]
    #[pyo3(signature = (envs = 1, scenario = "throw", seed = 0, threads = 2, models = None, idle_timeout_s = 60.0))]
    fn new(
        envs: usize,
        scenario: &str,
        seed: u64,
        threads: usize,
        models: Option<&str>,
        idle_timeout_s: f64,
    ) -> PyResult<Self> {
        check_envs(envs).map_err(|e| PyValueError::new_err(e.to_string()))?;
        catchds_bridge::host::check_idle_timeout(idle_timeout_s)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let robot = Robot::default();
        let expert = models.map(|dir| expert(&robot, dir)).transpose()?;
        let ctx = EnvContext::new(&robot, self::scenario(scenario)?, Vec::new(), expert, seed)
            .map_err(PyValueError::new_err)?;
        let cfg = ServerConfig {
            envs,
            idle_timeout_s,
            threads: threads.max(1),
            ..ServerConfig::default()
        };
        Ok(Host {
            host: Arc::new(EnvHost::new(Arc::new(ctx), cfg)),
            pool: OnceLock::new(),
        })
    }

    /// The env ids, `["0", …, "N-1"]`.
    fn env_ids(&self) -> Vec<String> {
        self.host.env_ids().to_vec()
    }

    /// The `GymSpec` of env `env`.
    fn spec<'py>(&self, py: Python<'py>, env: &str) -> Reply<'py> {
        self.answer(py, env, |host, i, _| Ok(host.spec(i)))
    }

    /// The name of the scenario of resets that name none (a file's is its stem).
    fn scenario(&self) -> String {
        self.host.context().default_scenario.clone()
    }

    /// Answers a `GymReset` for env `env`.
    fn reset<'py>(&self, py: Python<'py>, env: &str, request: PyBackedBytes) -> Reply<'py> {
        self.answer(py, env, |host, i, started| host.reset(i, &request, started))
    }

    /// Answers a `GymStep` for env `env`.
    fn step<'py>(&self, py: Python<'py>, env: &str, request: PyBackedBytes) -> Reply<'py> {
        self.answer(py, env, |host, i, started| host.step(i, &request, started))
    }

    /// Steps env `env` for `client` with `action` as [`Host::step`] does, without a request
    /// or reply to encode and decode: the observation is written into `obs` (float32, the
    /// spec's width), and the rest comes back as `(True, (reward, terminated, truncated,
    /// info, timing))`, `info` the dict the Python client makes of a `GymInfo` (its `None`
    /// entries left out, the expert's arrays as float32 and float64 NumPy arrays) and
    /// `timing` a `Timing`'s; or `(False, ServiceError bytes)`.
    fn step_into<'py>(
        &self,
        py: Python<'py>,
        env: &str,
        client: u64,
        action: PyReadonlyArray1<'py, f64>,
        mut obs: PyReadwriteArray1<'py, f32>,
    ) -> PyResult<(bool, Py<PyAny>)> {
        let started = Instant::now();
        let req = GymStep {
            version: PROTOCOL_VERSION,
            client,
            action: action.as_array().iter().copied().collect(),
        };
        let out = slice_mut(&mut obs, "obs")?;
        if out.len() != catchds_bridge::spec::OBS_DIM {
            return Err(PyValueError::new_err(format!(
                "step_into: obs of {} entries, give {}",
                out.len(),
                catchds_bridge::spec::OBS_DIM
            )));
        }
        let r = self
            .index(env)
            .and_then(|i| py.detach(|| self.host.step_request(i, &req, started)));
        match r {
            Ok(t) => {
                if t.obs.len() != out.len() {
                    return Err(PyValueError::new_err(format!(
                        "step_into: the env gave {} observation entries, not {}",
                        t.obs.len(),
                        out.len()
                    )));
                }
                for (o, &x) in out.iter_mut().zip(&t.obs) {
                    *o = x as f32;
                }
                let info = info_dict(py, &t.info)?;
                let timing = PyDict::new(py);
                timing.set_item("physics_us", t.timing.physics_us)?;
                timing.set_item("env_us", t.timing.env_us)?;
                timing.set_item("server_us", t.timing.server_us)?;
                let rest = (t.reward, t.terminated, t.truncated, info, timing);
                Ok((true, rest.into_pyobject(py)?.into_any().unbind()))
            }
            Err(e) => Ok((false, PyBytes::new(py, &codec::encode(&e)).into_any().unbind())),
        }
    }

    /// Answers a `BatchStep`.
    fn batch<'py>(&self, py: Python<'py>, request: PyBackedBytes) -> Reply<'py> {
        let started = Instant::now();
        let r = py.detach(|| self.host.batch(&request, started));
        reply(py, r)
    }

    /// Runs one batch of the in-process vector env and writes its results into `out`'s
    /// NumPy arrays, row `i` for env `i` (the rows of envs not in `run` are left as they
    /// are): no reply to encode or decode, no per-env Python object but the info strings.
    /// Env `i` is reset with `seeds[i]` (and `scenario`, `action_mode`, `expert`) where
    /// `resets[i]`, else stepped with `actions[i]`. The same checks, threads, claims and
    /// fault handling as [`Host::batch`]. Returns `(True, (server_us, threads, physics_us,
    /// env_us, scenarios, strings))`, the scenario of each row run and, per row run, its
    /// `(outcome, reason, expert_phase)`; or `(False, ServiceError bytes)`.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (client, run, resets, actions, seeds, scenario, action_mode, expert, out))]
    fn batch_into<'py>(
        &self,
        py: Python<'py>,
        client: u64,
        run: PyReadonlyArray1<'py, bool>,
        resets: PyReadonlyArray1<'py, bool>,
        actions: PyReadonlyArray2<'py, f64>,
        seeds: PyReadonlyArray1<'py, u64>,
        scenario: Option<String>,
        action_mode: &str,
        expert: bool,
        out: &Bound<'py, PyDict>,
    ) -> PyResult<(bool, Py<PyAny>)> {
        let n = self.host.env_ids().len();
        let with = ResetWith::new(scenario, action_mode, expert)?;
        let (run, resets, seeds) = (run.as_slice()?, resets.as_slice()?, seeds.as_slice()?);
        let actions = actions.as_slice()?;
        if run.len() != n || resets.len() != n || seeds.len() != n || actions.len() % n.max(1) != 0 {
            return Err(PyValueError::new_err(format!("batch_into: give {n} rows")));
        }
        let width = actions.len() / n.max(1);
        let ids = self.host.env_ids();
        let mut rows = Vec::with_capacity(n);
        let mut items = Vec::with_capacity(n);
        for i in (0..n).filter(|&i| run[i]) {
            rows.push(i);
            items.push(with.item(&ids[i], resets[i], &actions[i * width..(i + 1) * width], seeds[i]));
        }
        let req = BatchStep {
            version: PROTOCOL_VERSION,
            client,
            items,
        };
        let mut o: BatchOut<'py> = out.extract()?;
        let mut slices = o.slices(n)?;
        let host = &self.host;
        let result = py.detach(|| {
            let started = Instant::now();
            host.batch_transitions_of(&req, started).map(|(ts, threads)| {
                let (physics_us, env_us, strings) = write_rows(&mut slices, &rows, &ts);
                (
                    started.elapsed().as_secs_f64() * 1e6,
                    threads,
                    physics_us,
                    env_us,
                    strings,
                )
            })
        });
        match result {
            Ok((server_us, threads, physics_us, env_us, strings)) => {
                let (scenarios, rest): (Vec<String>, Vec<[Option<String>; 3]>) = strings.into_iter().unzip();
                let extra = (server_us, threads, physics_us, env_us, scenarios, rest);
                Ok((true, extra.into_pyobject(py)?.into_any().unbind()))
            }
            Err(e) => Ok((false, PyBytes::new(py, &codec::encode(&e)).into_any().unbind())),
        }
    }

    /// Queues one job per row for the workers (started on first use, one per host thread)
    /// and returns at once: env `indices[j]` is reset with `seeds[j]` where `resets[j]`,
    /// else stepped with `actions[j]`. `recv` takes the answers as they come.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (client, indices, resets, actions, seeds, scenario, action_mode, expert))]
    fn send(
        &self,
        client: u64,
        indices: PyReadonlyArray1<'_, u64>,
        resets: PyReadonlyArray1<'_, bool>,
        actions: PyReadonlyArray2<'_, f64>,
        seeds: PyReadonlyArray1<'_, u64>,
        scenario: Option<String>,
        action_mode: &str,
        expert: bool,
    ) -> PyResult<()> {
        let with = ResetWith::new(scenario, action_mode, expert)?;
        let (indices, resets, seeds) = (indices.as_slice()?, resets.as_slice()?, seeds.as_slice()?);
        let actions = actions.as_slice()?;
        let k = indices.len();
        if resets.len() != k || seeds.len() != k || k == 0 || actions.len() % k != 0 {
            return Err(PyValueError::new_err(format!("send: give {k} rows")));
        }
        let width = actions.len() / k;
        let ids = self.host.env_ids();
        let mut jobs = Vec::with_capacity(k);
        for j in 0..k {
            let i = indices[j] as usize;
            let Some(env) = ids.get(i) else {
                return Err(PyValueError::new_err(format!(
                    "send: no env {i} (there are {})",
                    ids.len()
                )));
            };
            jobs.push(Job {
                index: i,
                item: with.item(env, resets[j], &actions[j * width..(j + 1) * width], seeds[j]),
                client,
            });
        }
        let threads = self.host.config().threads;
        self.pool
            .get_or_init(|| Pool::start(self.host.clone(), threads))
            .send(jobs);
        Ok(())
    }

    /// The first `batch_size` answers of `send` (fewer if fewer are pending), waiting at most
    /// `timeout_s`, written into rows 0.. of `out`: `(True, (indices, physics_us, env_us,
    /// scenarios, strings))`, or `(False, ServiceError bytes)` for the first refused one
    /// (the others stay for the next `recv`).
    fn recv<'py>(
        &self,
        py: Python<'py>,
        batch_size: usize,
        timeout_s: f64,
        out: &Bound<'py, PyDict>,
    ) -> PyResult<(bool, Py<PyAny>)> {
        let Some(pool) = self.pool.get() else {
            return Err(PyValueError::new_err("recv before any send"));
        };
        let n = self.host.env_ids().len();
        let mut o: BatchOut<'py> = out.extract()?;
        let mut slices = o.slices(n)?;
        let timeout = Duration::from_secs_f64(if timeout_s.is_finite() {
            timeout_s.clamp(0.0, 1e6)
        } else {
            0.0
        });
        let batch_size = batch_size.min(n);
        let result = py.detach(|| {
            let mut done = pool.recv(batch_size, timeout);
            if let Some(bad) = done.iter().position(|(_, r)| r.is_err()) {
                let (_, refused) = done.remove(bad);
                pool.put_back(done);
                return Err(match refused {
                    Err(e) => e,
                    Ok(_) => ServiceError::new(ErrorKind::Fault, "recv: the refused answer went missing"),
                });
            }
            let (indices, ts): (Vec<usize>, Vec<Transition>) = done
                .into_iter()
                .filter_map(|(i, r)| r.ok().map(|t| (i, t)))
                .unzip();
            let rows: Vec<usize> = (0..ts.len()).collect();
            let (physics_us, env_us, strings) = write_rows(&mut slices, &rows, &ts);
            Ok((indices, physics_us, env_us, strings))
        });
        match result {
            Ok((indices, physics_us, env_us, strings)) => {
                let (scenarios, rest): (Vec<String>, Vec<[Option<String>; 3]>) = strings.into_iter().unzip();
                let extra = (indices, physics_us, env_us, scenarios, rest);
                Ok((true, extra.into_pyobject(py)?.into_any().unbind()))
            }
            Err(e) => Ok((false, PyBytes::new(py, &codec::encode(&e)).into_any().unbind())),
        }
    }

    /// `(envs queued or running, answers not taken yet)` of `send`/`recv`.
    fn pending(&self) -> (usize, usize) {
        self.pool.get().map(|p| p.pending()).unwrap_or((0, 0))
    }

    /// Reclaims the envs whose clients were idle past the idle timeout.
    fn sweep(&self, py: Python<'_>) {
        py.detach(|| self.host.sweep());
    }
}

/// Where [`Host::batch_into`] writes a batch's results: one row per env of the vector env,
/// each a NumPy array the caller keeps (C-contiguous; checked).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct BatchOut<'py> {
    obs: PyReadwriteArray2<'py, f32>,
    reward: PyReadwriteArray1<'py, f64>,
    terminated: PyReadwriteArray1<'py, bool>,
    truncated: PyReadwriteArray1<'py, bool>,
    /// `time_s`, `distance_m`, `reward_approach`, `reward_catch`, `reward_effort`.
    floats: PyReadwriteArray2<'py, f64>,
    /// `seed`, `steps`.
    ints: PyReadwriteArray2<'py, u64>,
    action_clipped: PyReadwriteArray1<'py, bool>,
    expert_action: PyReadwriteArray2<'py, f32>,
    expert_command: PyReadwriteArray2<'py, f64>,
    has_expert_action: PyReadwriteArray1<'py, bool>,
    has_expert_command: PyReadwriteArray1<'py, bool>,
}

fn slice_mut<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &'a mut numpy::PyReadwriteArray<'_, T, D>,
    what: &str,
) -> PyResult<&'a mut [T]> {
    a.as_slice_mut()
        .map_err(|_| PyValueError::new_err(format!("{what}: give a C-contiguous array")))
}

/// The snake_case wire name of `v` (an `Outcome`, a `Phase`).
fn wire_name<T: serde::Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        _ => String::new(),
    }
}

/// Writes `t` into row `i` of `out`'s arrays; returns its strings.
fn write_row(out: &mut OutSlices<'_>, i: usize, t: &Transition) -> (String, [Option<String>; 3]) {
    let dim = catchds_bridge::spec::OBS_DIM;
    for (o, &x) in out.obs[i * dim..(i + 1) * dim].iter_mut().zip(&t.obs) {
        *o = x as f32;
    }
    out.reward[i] = t.reward;
    out.terminated[i] = t.terminated;
    out.truncated[i] = t.truncated;
    let info = &t.info;
    out.floats[i * 5..(i + 1) * 5].copy_from_slice(&[
        info.time_s,
        info.distance_m,
        info.reward_approach,
        info.reward_catch,
        info.reward_effort,
    ]);
    out.ints[i * 2] = info.seed;
    out.ints[i * 2 + 1] = info.steps;
    out.action_clipped[i] = info.action_clipped;
    let board = catchds_robot::BOARD_DOF;
    // As wide as the episode's action mode's actions (16, or 7 in `task` mode).
    let width = out.expert_action.len() / out.reward.len().max(1);
    out.has_expert_action[i] = match &info.expert_action {
        Some(a) if a.len() == width => {
            for (o, &x) in out.expert_action[i * width..(i + 1) * width].iter_mut().zip(a) {
                *o = x as f32;
            }
            true
        }
        _ => false,
    };
    out.has_expert_command[i] = match &info.expert_command {
        Some(c) if c.len() == board => {
            out.expert_command[i * board..(i + 1) * board].copy_from_slice(c);
            true
        }
        _ => false,
    };
    (
        info.scenario.clone(),
        [
            info.outcome.as_ref().map(wire_name),
            info.reason.clone(),
            info.expert_phase.as_ref().map(wire_name),
        ],
    )
}

/// `info` as the Python client decodes a `GymInfo` (`catchds.env.info_of`): its fields in
/// order, the `None` ones left out, the expert's action as float32 and its command as
/// float64 arrays.
fn info_dict<'py>(py: Python<'py>, info: &GymInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("seed", info.seed)?;
    d.set_item("scenario", &info.scenario)?;
    d.set_item("steps", info.steps)?;
    d.set_item("time_s", info.time_s)?;
    if let Some(o) = &info.outcome {
        d.set_item("outcome", wire_name(o))?;
    }
    if let Some(r) = &info.reason {
        d.set_item("reason", r)?;
    }
    d.set_item("distance_m", info.distance_m)?;
    d.set_item("reward_approach", info.reward_approach)?;
    d.set_item("reward_catch", info.reward_catch)?;
    d.set_item("reward_effort", info.reward_effort)?;
    d.set_item("action_clipped", info.action_clipped)?;
    if let Some(a) = &info.expert_action {
        d.set_item(
            "expert_action",
            PyArray1::from_iter(py, a.iter().map(|&x| x as f32)),
        )?;
    }
    if let Some(c) = &info.expert_command {
        d.set_item("expert_command", PyArray1::from_slice(py, c))?;
    }
    if let Some(p) = &info.expert_phase {
        d.set_item("expert_phase", wire_name(p))?;
    }
    Ok(d)
}

/// The mutable slices of a [`BatchOut`].
struct OutSlices<'a> {
    obs: &'a mut [f32],
    reward: &'a mut [f64],
    terminated: &'a mut [bool],
    truncated: &'a mut [bool],
    floats: &'a mut [f64],
    ints: &'a mut [u64],
    action_clipped: &'a mut [bool],
    expert_action: &'a mut [f32],
    expert_command: &'a mut [f64],
    has_expert_action: &'a mut [bool],
    has_expert_command: &'a mut [bool],
}

impl<'py> BatchOut<'py> {
    /// Its arrays as slices, checked to hold `n` rows of the documented widths.
    fn slices(&mut self, n: usize) -> PyResult<OutSlices<'_>> {
        let s = OutSlices {
            obs: slice_mut(&mut self.obs, "obs")?,
            reward: slice_mut(&mut self.reward, "reward")?,
            terminated: slice_mut(&mut self.terminated, "terminated")?,
            truncated: slice_mut(&mut self.truncated, "truncated")?,
            floats: slice_mut(&mut self.floats, "floats")?,
            ints: slice_mut(&mut self.ints, "ints")?,
            action_clipped: slice_mut(&mut self.action_clipped, "action_clipped")?,
            expert_action: slice_mut(&mut self.expert_action, "expert_action")?,
            expert_command: slice_mut(&mut self.expert_command, "expert_command")?,
            has_expert_action: slice_mut(&mut self.has_expert_action, "has_expert_action")?,
            has_expert_command: slice_mut(&mut self.has_expert_command, "has_expert_command")?,
        };
        let (board, dim) = (catchds_robot::BOARD_DOF, catchds_bridge::spec::OBS_DIM);
        let ok = s.obs.len() == n * dim
            && s.reward.len() == n
            && s.terminated.len() == n
            && s.truncated.len() == n
            && s.floats.len() == n * 5
            && s.ints.len() == n * 2
            && s.action_clipped.len() == n
            && (s.expert_action.len() == n * board || s.expert_action.len() == n * ActionMode::Task.dim())
            && s.expert_command.len() == n * board
            && s.has_expert_action.len() == n
            && s.has_expert_command.len() == n;
        if ok {
            Ok(s)
        } else {
            Err(PyValueError::new_err(format!(
                "output arrays of {n} rows of the documented widths"
            )))
        }
    }
}

/// Writes each transition of `ts` into its row of `rows`; returns the physics and env
/// times summed, and each row's strings.
type Strings = Vec<(String, [Option<String>; 3])>;
fn write_rows(out: &mut OutSlices<'_>, rows: &[usize], ts: &[Transition]) -> (f64, f64, Strings) {
    let (mut physics_us, mut env_us) = (0.0, 0.0);
    let mut strings = Vec::with_capacity(ts.len());
    for (t, &i) in ts.iter().zip(rows) {
        physics_us += t.timing.physics_us;
        env_us += t.timing.env_us;
        strings.push(write_row(out, i, t));
    }
    (physics_us, env_us, strings)
}

/// The module: [`Host`] and the version of the crate it was built from.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Host>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("PROTOCOL_VERSION", catchds_schemas::PROTOCOL_VERSION)?;
    Ok(())
}
