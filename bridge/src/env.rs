//! One gym env on the `embedded` backend: an in-process [`Sim`] stepped in lockstep, one
//! step = one 20 ms control period. No I/O; deterministic for a seed and an action
//! sequence (the wall clock is read only to report [`Timing`], never to decide anything).
//!
//! ```
//! use catchds_bridge::env::{CatchEnv, EnvContext};
//! use catchds_schemas::gym::{ActionMode, ResetParams};
//! use catchds_physics::scenario::Scenario;
//! use std::sync::Arc;
//!
//! let robot = catchds_robot::Robot::default();
//! let ctx = Arc::new(EnvContext::new(&robot, Scenario::builtin("throw").unwrap(), vec![], None, 0).unwrap());
//! let mut env = CatchEnv::new(ctx, 0);
//! let first = env.reset(&ResetParams { seed: Some(3), ..ResetParams::default() }).unwrap();
//! assert_eq!(first.obs.len(), catchds_bridge::spec::OBS_DIM);
//! let t = env.step(&[0.0; 16]).unwrap();
//! assert!((t.info.time_s - 0.02).abs() < 1e-12);
//! assert!(!t.terminated && !t.truncated);
//! ```

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::time::Instant;

use catchds_controller::catching::Catcher;
use catchds_physics::scenario::Scenario;
use catchds_physics::sim::{SettledWorlds, Sim};
use catchds_physics::world::{CONTROL_DT_S, PhysicsError, panic_message};
use catchds_robot::{BOARD_DOF, Robot};
use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::messages::{BallObservation, ErrorKind, JointState, Outcome};

use crate::action::{ActionError, ActionMapper};
use crate::expert::Expert;
use crate::spec::{OBS_AGE, OBS_BALL, OBS_DETECTED, OBS_DIM, OBS_QD, OBS_TIME, ObsSpace, RewardConfig};
use catchds_schemas::gym::{ActionMode, GymInfo, ResetParams, Timing, Transition};

/// How the `ended` text (and a faulted item's `info.reason`) of an episode that a physics
/// fault stopped begins.
pub const FAULT_PREFIX: &str = "physics fault: ";

/// Why a reset or a step was refused. A refused request leaves the env unchanged, except
/// that a physics fault or a panic while stepping ends the episode, and a panic while
/// resetting leaves no episode.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The action does not fit the episode's mode.
    #[error("{0}")]
    Action(#[from] ActionError),
    /// The reset named a scenario the server does not know.
    #[error("no scenario {name:?}: this server knows {known}")]
    UnknownScenario {
        /// Name asked for.
        name: String,
        /// Names known.
        known: String,
    },
    /// A step before any reset (or after a release).
    #[error("env {env} has no episode: send a reset first")]
    NotReset {
        /// Env id.
        env: String,
    },
    /// A step after the episode ended.
    #[error("env {env}: the episode ended ({how}); send a reset")]
    Ended {
        /// Env id.
        env: String,
        /// Terminated or truncated, and why.
        how: String,
    },
    /// `expert` or `residual` asked of a server without models.
    #[error(
        "this server runs without the catcher's models (--no-expert): `expert` and the `residual` mode are unavailable"
    )]
    NoExpert,
    /// The physics failed; the next reset rebuilds the world.
    #[error("{0}")]
    Physics(#[from] PhysicsError),
    /// The env panicked (a bug in catchds): the episode was ended (a step) or dropped (a
    /// reset); the next reset starts afresh.
    #[error(
        "env {env}: internal error while {during}: {message}; no episode runs now, send a reset (this is a bug in catchds: please report it)"
    )]
    Internal {
        /// Env id.
        env: String,
        /// `stepping` or `resetting`.
        during: &'static str,
        /// The panic's message.
        message: String,
    },
}

impl EnvError {
    /// The [`ErrorKind`] a service answers this error with.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Self::Action(_) => ErrorKind::BadRequest,
            Self::UnknownScenario { .. } => ErrorKind::UnknownScenario,
            Self::NotReset { .. } | Self::Ended { .. } | Self::NoExpert => ErrorKind::WrongMode,
            Self::Physics(_) | Self::Internal { .. } => ErrorKind::Fault,
        }
    }
}

/// What every env of a server shares: scenarios, spaces, reward, and the prototypes of the
/// expensive parts (the catcher, the IK).
#[derive(Debug)]
pub struct EnvContext {
    /// Scenarios a reset may name.
    pub scenarios: BTreeMap<String, Scenario>,
    /// The scenario of a reset that names none, until one does.
    pub default_scenario: String,
    /// Observation bounds.
    pub obs: ObsSpace,
    /// Reward weights.
    pub reward: RewardConfig,
    /// Seed from which unseeded resets derive theirs (the server's `--seed`).
    pub base_seed: u64,
    expert: Option<Catcher>,
    mapper: ActionMapper,
    robot: Robot,
}

impl EnvContext {
    /// A context for `scenario` (plus the built-ins and `extra`); with an `expert` catcher
    /// (built by [`Catcher::new`], which refuses an uncertified DS) the expert is available.
    pub fn new(
        robot: &Robot,
        scenario: Scenario,
        extra: Vec<Scenario>,
        expert: Option<Catcher>,
        base_seed: u64,
    ) -> Result<Self, String> {
        let mut scenarios = BTreeMap::new();
        for name in Scenario::builtin_names() {
            if let Ok(s) = Scenario::builtin(name) {
                scenarios.insert(s.name.clone(), s);
            }
        }
        for s in extra {
            scenarios.insert(s.name.clone(), s);
        }
        scenario.validate().map_err(|e| e.to_string())?;
        let default_scenario = scenario.name.clone();
        scenarios.insert(scenario.name.clone(), scenario);
        Ok(Self {
            obs: ObsSpace::new(robot, scenarios.values()),
            scenarios,
            default_scenario,
            reward: RewardConfig::default(),
            base_seed,
            expert,
            mapper: ActionMapper::new(robot)?,
            robot: robot.clone(),
        })
    }

    /// The robot every env simulates or drives.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The catcher every env's expert copies (the `keys` backend's).
    #[cfg(feature = "zenoh")]
    pub(crate) fn expert_prototype(&self) -> Option<&Catcher> {
        self.expert.as_ref()
    }

    /// The action mapper every env copies (the `keys` backend's).
    #[cfg(feature = "zenoh")]
    pub(crate) fn mapper(&self) -> &ActionMapper {
        &self.mapper
    }

    /// The observation of a state, the latest ball observation, whether one arrived in the
    /// last step, and the episode time, clipped into the bounds.
    pub(crate) fn observe(
        &self,
        q: &[f64; BOARD_DOF],
        qd: &[f64; BOARD_DOF],
        ball: Option<&BallObservation>,
        detected: bool,
        time_s: f64,
        stamp_s: f64,
    ) -> Vec<f64> {
        let mut o = [0.0; OBS_DIM];
        o[..BOARD_DOF].copy_from_slice(q);
        o[OBS_QD..OBS_QD + BOARD_DOF].copy_from_slice(qd);
        match ball {
            Some(b) => {
                o[OBS_BALL..OBS_BALL + 3].copy_from_slice(&b.position_m);
                o[OBS_AGE] = stamp_s - b.stamp_s;
            }
            None => o[OBS_AGE] = self.obs.t_max_s,
        }
        o[OBS_DETECTED] = if detected { 1.0 } else { 0.0 };
        o[OBS_TIME] = time_s;
        self.obs.clip(&mut o);
        o.to_vec()
    }

    /// Whether the expert is available.
    pub fn expert_available(&self) -> bool {
        self.expert.is_some()
    }

    /// Steps of an episode of `scenario` before it is truncated: its time limit in periods.
    pub fn max_steps(scenario: &Scenario) -> u64 {
        (scenario.max_duration_s() / CONTROL_DT_S).round() as u64
    }

    fn known(&self) -> String {
        self.scenarios.keys().cloned().collect::<Vec<_>>().join(", ")
    }
}

/// SplitMix64: the seed of env `index` before any seeded reset.
fn mix(seed: u64, index: u64) -> u64 {
    catchds_robot::rng::mix64(seed ^ index.wrapping_mul(catchds_robot::rng::GOLDEN_GAMMA))
}

struct Episode {
    sim: Sim,
    scenario: String,
    seed: u64,
    mode: ActionMode,
    expert_on: bool,
    steps: u64,
    max_steps: u64,
    max_duration_s: f64,
    q: [f64; BOARD_DOF],
    qd: [f64; BOARD_DOF],
    ball: Option<BallObservation>,
    detected: bool,
    distance_m: f64,
    command: [f64; BOARD_DOF],
    ended: Option<String>,
    /// Ended by a physics fault or a panic, not by the task ([`CatchEnv::fault_transition`]).
    faulted: bool,
}

/// One env (see the module docs).
pub struct CatchEnv {
    ctx: Arc<EnvContext>,
    id: String,
    episode: Option<Episode>,
    episodes: u64,
    next_seed: u64,
    scenario: String,
    mapper: ActionMapper,
    expert: Option<Expert>,
    balls: Vec<BallObservation>,
    states: Vec<JointState>,
    /// The settled worlds each reset copies (a reset builds no world but the first of its
    /// world configuration).
    worlds: SettledWorlds,
    /// The next step panics (tests of the panic paths).
    #[cfg(test)]
    panic_next_step: bool,
}

impl CatchEnv {
    /// Env number `index` (its id is the index) of a server with context `ctx`.
    pub fn new(ctx: Arc<EnvContext>, index: usize) -> Self {
        let next_seed = mix(ctx.base_seed, index as u64);
        Self {
            id: index.to_string(),
            scenario: ctx.default_scenario.clone(),
            mapper: ctx.mapper.clone(),
            expert: None,
            episode: None,
            episodes: 0,
            next_seed,
            balls: Vec::with_capacity(16),
            states: Vec::with_capacity(16),
            worlds: SettledWorlds::new(&ctx.robot),
            ctx,

            #[cfg(test)]
            panic_next_step: false,
        }
    }

    /// The env id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Episodes started.
    pub fn episodes(&self) -> u64 {
        self.episodes
    }

    /// Ends the episode (the env keeps its seed sequence and counters).
    pub fn release(&mut self) {
        self.episode = None;
        self.expert = None;
    }

    /// The scenario name a reset with `params` loads, if it can start (scenario known,
    /// expert available when asked); changes nothing.
    pub fn check_reset(&self, params: &ResetParams) -> Result<(), EnvError> {
        let name = params.scenario.as_ref().unwrap_or(&self.scenario);
        if !self.ctx.scenarios.contains_key(name) {
            return Err(EnvError::UnknownScenario {
                name: name.clone(),
                known: self.ctx.known(),
            });
        }
        if (params.expert || params.action_mode == ActionMode::Residual) && !self.ctx.expert_available() {
            return Err(EnvError::NoExpert);
        }
        Ok(())
    }

    /// Whether a step with `action` would be accepted (episode running, shape, finiteness);
    /// changes nothing.
    pub fn check_step(&self, action: &[f64]) -> Result<(), EnvError> {
        let Some(ep) = &self.episode else {
            return Err(EnvError::NotReset { env: self.id.clone() });
        };
        if let Some(how) = &ep.ended {
            return Err(EnvError::Ended {
                env: self.id.clone(),
                how: how.clone(),
            });
        }
        let mode = ep.mode;
        if action.len() != mode.dim() {
            return Err(ActionError::Shape {
                mode: mode.as_str(),
                expected: mode.dim(),
                got: action.len(),
            }
            .into());
        }
        if let Some(index) = action.iter().position(|v| !v.is_finite()) {
            return Err(ActionError::NonFinite {
                index,
                value: action[index],
            }
            .into());
        }
        Ok(())
    }

    /// Whether an episode is running (reset, not released).
    pub fn has_episode(&self) -> bool {
        self.episode.is_some()
    }

    /// The time limit in steps of the episode's scenario (or of the next reset's).
    pub fn max_steps(&self) -> u64 {
        match &self.episode {
            Some(ep) => ep.max_steps,
            None => self
                .ctx
                .scenarios
                .get(&self.scenario)
                .map_or(0, EnvContext::max_steps),
        }
    }

    /// The scenario of the episode (or of the next reset without one).
    pub fn scenario(&self) -> &str {
        &self.scenario
    }

    /// The shared context.
    pub fn context(&self) -> &Arc<EnvContext> {
        &self.ctx
    }

    /// Starts an episode. A panic while resetting (a bug) drops the episode and is answered
    /// [`EnvError::Internal`].
    pub fn reset(&mut self, params: &ResetParams) -> Result<Transition, EnvError> {
        match catch_unwind(AssertUnwindSafe(|| self.start_episode(params))) {
            Ok(r) => r,
            Err(panic) => {
                self.episode = None;
                Err(EnvError::Internal {
                    env: self.id.clone(),
                    during: "resetting",
                    message: panic_message(panic.as_ref()),
                })
            }
        }
    }

    fn start_episode(&mut self, params: &ResetParams) -> Result<Transition, EnvError> {
        let started = Instant::now();
        let name = params.scenario.clone().unwrap_or_else(|| self.scenario.clone());
        let Some(scenario) = self.ctx.scenarios.get(&name) else {
            return Err(EnvError::UnknownScenario {
                name,
                known: self.ctx.known(),
            });
        };
        let expert_on = params.expert || params.action_mode == ActionMode::Residual;
        if expert_on && !self.ctx.expert_available() {
            return Err(EnvError::NoExpert);
        }
        let seed = params.seed.unwrap_or(self.next_seed);
        let sim = Sim::from_settled(&mut self.worlds, scenario, seed)?;
        let physics_us = started.elapsed().as_secs_f64() * 1e6;
        self.next_seed = seed.wrapping_add(1);
        self.scenario = name.clone();
        self.episodes += 1;
        self.mapper.reset();
        if expert_on {
            match (&mut self.expert, &self.ctx.expert) {
                (Some(e), _) => e.reset(),
                (None, Some(proto)) => self.expert = Some(Expert::new(proto)),
                (None, None) => return Err(EnvError::NoExpert),
            }
        }
        let js = sim.world().joint_state();
        let max_duration_s = scenario.max_duration_s();
        let mut ep = Episode {
            max_steps: EnvContext::max_steps(scenario),
            max_duration_s,
            sim,
            scenario: name,
            seed,
            mode: params.action_mode,
            expert_on,
            steps: 0,
            q: js.q_rad,
            qd: js.qd_rad_s,
            ball: None,
            detected: false,
            distance_m: 0.0,
            command: [0.0; BOARD_DOF],
            ended: None,
            faulted: false,
        };
        ep.command = ep.sim.hold_command();
        ep.distance_m = distance(&ep.sim);
        self.drain(&mut ep);
        let mut info = self.info(&ep);
        self.expert_info(&ep, &mut info);
        let obs = self.observe(&ep);
        self.episode = Some(ep);
        Ok(Transition {
            version: PROTOCOL_VERSION,
            env: self.id.clone(),
            episode: self.episodes,
            obs,
            reward: 0.0,
            terminated: false,
            truncated: false,
            info,
            timing: Timing {
                physics_us,
                env_us: started.elapsed().as_secs_f64() * 1e6,
                server_us: 0.0,
            },
        })
    }

    /// One control period with `action` in the episode's mode.
    pub fn step(&mut self, action: &[f64]) -> Result<Transition, EnvError> {
        let started = Instant::now();
        let Some(mut ep) = self.episode.take() else {
            return Err(EnvError::NotReset { env: self.id.clone() });
        };
        let result = match catch_unwind(AssertUnwindSafe(|| self.step_episode(&mut ep, action, started))) {
            Ok(r) => r,
            Err(panic) => {
                let message = panic_message(panic.as_ref());
                ep.ended = Some(format!("internal error: {message}"));
                ep.faulted = true;
                Err(EnvError::Internal {
                    env: self.id.clone(),
                    during: "stepping",
                    message,
                })
            }
        };
        self.episode = Some(ep);
        result
    }

    /// The transition that ends the episode a physics fault (or a panic) stopped: the last
    /// observation, reward 0, truncated, `info.reason` "physics fault: …" ("internal error:
    /// …"). `None` if the episode did not end that way (or there is none). A batch answers a
    /// faulted item with it, so that the other items' transitions reach the client (see
    /// [`crate::server`]).
    pub fn fault_transition(&self, started: Instant) -> Option<Transition> {
        // After a panic the same code may panic again: then there is no transition to give.
        catch_unwind(AssertUnwindSafe(|| self.build_fault_transition(started))).unwrap_or(None)
    }

    fn build_fault_transition(&self, started: Instant) -> Option<Transition> {
        let ep = self.episode.as_ref().filter(|ep| ep.faulted)?;
        let how = ep.ended.as_ref()?;
        let mut info = self.info(ep);
        info.reason = Some(how.clone());
        self.expert_info(ep, &mut info);
        Some(Transition {
            version: PROTOCOL_VERSION,
            env: self.id.clone(),
            episode: self.episodes,
            obs: self.observe(ep),
            reward: 0.0,
            terminated: false,
            truncated: true,
            info,
            timing: Timing {
                physics_us: 0.0,
                env_us: started.elapsed().as_secs_f64() * 1e6,
                server_us: 0.0,
            },
        })
    }

    /// Makes the episode's world fault on its next step (tests of the fault paths).
    #[cfg(test)]
    pub(crate) fn inject_fault(&mut self) {
        if let Some(ep) = self.episode.as_mut() {
            ep.sim.inject_fault("injected by a test");
        }
    }

    /// Makes the next step panic (tests of the panic paths).
    #[cfg(test)]
    pub(crate) fn inject_panic(&mut self) {
        self.panic_next_step = true;
    }

    fn step_episode(
        &mut self,
        ep: &mut Episode,
        action: &[f64],
        started: Instant,
    ) -> Result<Transition, EnvError> {
        if let Some(how) = &ep.ended {
            return Err(EnvError::Ended {
                env: self.id.clone(),
                how: how.clone(),
            });
        }
        #[cfg(test)]
        if std::mem::take(&mut self.panic_next_step) {
            panic!("injected by a test");
        }
        let expert_cmd = if ep.expert_on {
            Some(
                self.expert
                    .as_ref()
                    .and_then(|e| e.last().map(|t| t.command))
                    .unwrap_or_else(|| self.mapper.rest_command()),
            )
        } else {
            None
        };
        let (command, clipped) = self.mapper.command(ep.mode, action, expert_cmd.as_ref())?;
        let t0 = Instant::now();
        let stepped = ep.sim.step_control(&command);
        let physics_us = t0.elapsed().as_secs_f64() * 1e6;
        if let Err(e) = stepped {
            ep.ended = Some(format!("{FAULT_PREFIX}{e}"));
            ep.faulted = true;
            return Err(e.into());
        }
        ep.steps += 1;
        self.drain(ep);
        let r = &self.ctx.reward;
        let d = distance(&ep.sim);
        let approach = r.approach_per_m * (ep.distance_m - d);
        let effort = -r.effort_per_rad2
            * command
                .iter()
                .zip(&ep.command)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>();
        ep.distance_m = d;
        ep.command = command;
        let (mut terminated, mut truncated, mut outcome, mut reason) = (false, false, None, None);
        if let Some(end) = ep.sim.outcome() {
            reason = Some(end.reason.clone());
            if end.outcome == Outcome::Missed && end.time_s >= ep.max_duration_s - 1e-9 {
                truncated = true;
            } else {
                terminated = true;
                outcome = Some(end.outcome);
            }
        } else if ep.steps >= ep.max_steps {
            truncated = true;
            reason = Some(format!("time limit of {} s reached", ep.max_duration_s));
        }
        let catch = if outcome == Some(Outcome::Caught) {
            r.catch_bonus
        } else {
            0.0
        };
        if terminated || truncated {
            let what = if terminated { "terminated" } else { "truncated" };
            ep.ended = Some(format!("{what}: {}", reason.clone().unwrap_or_default()));
        }
        let mut info = self.info(ep);
        info.outcome = outcome;
        info.reason = reason;
        info.reward_approach = approach;
        info.reward_catch = catch;
        info.reward_effort = effort;
        info.action_clipped = clipped;
        self.expert_info(ep, &mut info);
        Ok(Transition {
            version: PROTOCOL_VERSION,
            env: self.id.clone(),
            episode: self.episodes,
            obs: self.observe(ep),
            reward: approach + catch + effort,
            terminated,
            truncated,
            info,
            timing: Timing {
                physics_us,
                env_us: started.elapsed().as_secs_f64() * 1e6,
                server_us: 0.0,
            },
        })
    }

    /// Takes the sensors' messages of the last period into the observation and the expert.
    fn drain(&mut self, ep: &mut Episode) {
        self.balls.clear();
        self.states.clear();
        ep.sim.drain_ball_observations(&mut self.balls);
        ep.sim.drain_joint_states(&mut self.states);
        ep.detected = !self.balls.is_empty();
        if let Some(b) = self.balls.last() {
            ep.ball = Some(b.clone());
        }
        if let Some(s) = self.states.last() {
            ep.q.copy_from_slice(&s.q);
            ep.qd.copy_from_slice(&s.qdot);
        }
        if ep.expert_on
            && let Some(e) = &mut self.expert
        {
            e.feed(&self.balls, &self.states);
        }
    }

    fn observe(&self, ep: &Episode) -> Vec<f64> {
        let t = ep.sim.time_s();
        self.ctx
            .observe(&ep.q, &ep.qd, ep.ball.as_ref(), ep.detected, t, t)
    }

    fn info(&self, ep: &Episode) -> GymInfo {
        GymInfo::running(
            ep.seed,
            ep.scenario.clone(),
            ep.steps,
            ep.sim.time_s(),
            ep.distance_m,
        )
    }

    fn expert_info(&self, ep: &Episode, info: &mut GymInfo) {
        if !ep.expert_on {
            return;
        }
        let last = self.expert.as_ref().and_then(|e| e.last());
        let command = last.map_or_else(|| self.mapper.rest_command(), |t| t.command);
        info.expert_action = Some(self.mapper.action_of(ep.mode, &command));
        info.expert_command = Some(command.to_vec());
        info.expert_phase = last.map(|t| t.phase);
    }
}

fn distance(sim: &Sim) -> f64 {
    let palm = sim.world().palm_pose().position_m;
    let ball = sim.true_ball().position_m;
    (palm - ball).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctx() -> Arc<EnvContext> {
        Arc::new(
            EnvContext::new(
                &Robot::default(),
                Scenario::builtin("throw").unwrap(),
                vec![],
                None,
                5,
            )
            .unwrap(),
        )
    }

    fn run(env: &mut CatchEnv, seed: u64, n: usize) -> Vec<Transition> {
        let mut out = vec![
            env.reset(&ResetParams {
                seed: Some(seed),
                ..ResetParams::default()
            })
            .unwrap(),
        ];
        for k in 0..n {
            let a: Vec<f64> = (0..16).map(|i| ((i + k) as f64 * 0.37).sin()).collect();
            let t = env.step(&a).unwrap();
            let end = t.terminated || t.truncated;
            out.push(t);
            if end {
                break;
            }
        }
        out
    }

    #[test]
    fn the_same_seed_gives_the_same_episode_and_another_seed_another() {
        let c = ctx();
        let mut a = CatchEnv::new(c.clone(), 0);
        let mut b = CatchEnv::new(c, 1);
        let ra = run(&mut a, 11, 40);
        let rb = run(&mut b, 11, 40);
        assert_eq!(ra.len(), rb.len());
        assert!(ra.len() > 10);
        for (x, y) in ra.iter().zip(&rb) {
            assert_eq!(x.obs, y.obs);
            assert_eq!(x.reward, y.reward);
            assert_eq!(x.info, y.info);
        }
        let rc = run(&mut a, 12, 40);
        assert_ne!(ra.last().unwrap().obs, rc.last().unwrap().obs);
    }

    #[test]
    fn bad_actions_are_refused_and_change_nothing() {
        let c = ctx();
        let mut env = CatchEnv::new(c.clone(), 0);
        assert!(matches!(env.step(&[0.0; 16]), Err(EnvError::NotReset { .. })));
        env.reset(&ResetParams::default()).unwrap();
        let e = env.step(&[0.0; 7]).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::BadRequest);
        let mut nan = [0.0; 16];
        nan[3] = f64::NAN;
        assert!(matches!(
            env.step(&nan),
            Err(EnvError::Action(ActionError::NonFinite { index: 3, .. }))
        ));
        let t = env.step(&[0.0; 16]).unwrap();
        assert_eq!(t.info.steps, 1, "refused actions did not step");
        let e = env
            .reset(&ResetParams {
                scenario: Some("nowhere".into()),
                ..ResetParams::default()
            })
            .unwrap_err();
        assert_eq!(e.kind(), ErrorKind::UnknownScenario);
        assert!(e.to_string().contains("throw"), "{e}");
        let e = env
            .reset(&ResetParams {
                expert: true,
                ..ResetParams::default()
            })
            .unwrap_err();
        assert_eq!(e.kind(), ErrorKind::WrongMode);
    }

    #[test]
    fn episodes_end_by_termination_or_truncation_and_stay_inside_the_bounds() {
        let c = ctx();
        let mut env = CatchEnv::new(c.clone(), 0);
        let mut t = env.reset(&ResetParams::default()).unwrap();
        let max = EnvContext::max_steps(&c.scenarios["throw"]);
        let mut n = 0;
        while !t.terminated && !t.truncated {
            t = env.step(&[0.0; 16]).unwrap();
            n += 1;
            for (i, v) in t.obs.iter().enumerate() {
                assert!(*v >= c.obs.low[i] && *v <= c.obs.high[i], "obs[{i}] = {v}");
            }
            assert!(n <= max);
        }
        assert!(t.info.reason.is_some());
        assert!(matches!(env.step(&[0.0; 16]), Err(EnvError::Ended { .. })));
        // The seed sequence goes on from the last seed.
        let s = t.info.seed;
        let next = env.reset(&ResetParams::default()).unwrap();
        assert_eq!(next.info.seed, s + 1);
        assert_eq!(next.episode, 2);
    }
}
