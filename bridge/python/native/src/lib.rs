//! `catchds._native`: the gym envs of `catchds gym` inside the Python process.
//!
//! [`Host`] wraps the bridge's [`EnvHost`], the same value the Zenoh server answers from, so
//! a request gets the same reply bytes here as over the network: the Python package decodes
//! both with one code path (`catchds._client`), and an in-process env gives the spec,
//! observations, rewards and infos of a server's, bit for bit. Every call releases the GIL
//! while the envs work; a batch spreads over the host's threads.
//!
//! Requests and replies are the MessagePack messages of `catchds_schemas::gym`. A refused
//! request comes back as `(False, ServiceError bytes)`, an answered one as `(True, reply
//! bytes)`, as a Zenoh reply is either `ok` or `err`.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use catchds_bridge::env::EnvContext;
use catchds_bridge::host::{EnvHost, ServerConfig, check_envs};
use catchds_controller::catching::{Catcher, CatcherConfig};
use catchds_physics::scenario::Scenario;
use catchds_robot::Robot;
use catchds_schemas::codec;
use catchds_schemas::messages::{ErrorKind, ServiceError};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::pybacked::PyBackedBytes;
use pyo3::types::PyBytes;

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

    /// Answers a `BatchStep`.
    fn batch<'py>(&self, py: Python<'py>, request: PyBackedBytes) -> Reply<'py> {
        let started = Instant::now();
        let r = py.detach(|| self.host.batch(&request, started));
        reply(py, r)
    }

    /// Reclaims the envs whose clients were idle past the idle timeout.
    fn sweep(&self, py: Python<'_>) {
        py.detach(|| self.host.sweep());
    }
}

/// The module: [`Host`] and the version of the crate it was built from.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Host>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("PROTOCOL_VERSION", catchds_schemas::PROTOCOL_VERSION)?;
    Ok(())
}
