//! The gym bridge's wire messages (`catchds/gym/{env}/{reset,step,spec}` and
//! `catchds/gym/batch/step`): MessagePack with named fields through
//! [`crate::codec`], versioned with [`PROTOCOL_VERSION`], checked on decoding
//! (lengths, finiteness, names) so that a bad request is a typed error, never a panic.
//!
//! | key | request | reply |
//! |---|---|---|
//! | `catchds/gym/{env}/reset` | [`GymReset`] | [`Transition`] (reward 0), or [`Released`] |
//! | `catchds/gym/{env}/step` | [`GymStep`] | [`Transition`] |
//! | `catchds/gym/{env}/spec` | empty payload | [`GymSpec`] |
//! | `catchds/gym/batch/step` | [`BatchStep`] | [`BatchReply`] |
//!
//! Errors are Zenoh `reply_err`s carrying a [`crate::ServiceError`].

use crate::PROTOCOL_VERSION;
use crate::codec::{CodecError, message};
use crate::keys::EnvId;
use crate::messages::{Outcome, Phase};
use serde::{Deserialize, Serialize};

mod batch;
pub use batch::*;

/// Most entries of any action vector (the `joint` and `residual` modes: 16).
pub const MAX_ACTION_DIM: usize = 16;
/// Most items in one [`BatchStep`].
pub const MAX_BATCH: usize = 1024;
/// Longest scenario name accepted in a reset.
pub const MAX_SCENARIO_NAME: usize = crate::messages::MAX_SCENARIO_NAME;

/// How an action vector is turned into the 16 joint targets (the bridge's `action` module).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionMode {
    /// 16 position targets normalised to \[-1, 1\] over the joint limits.
    #[default]
    Joint,
    /// Palm position offset (3), palm direction (3), grasp ρ (1), solved by the IK.
    Task,
    /// 16 offsets added to the catcher's own command.
    Residual,
}

impl ActionMode {
    /// Every mode, in the order of [`GymSpec::actions`].
    pub const ALL: [ActionMode; 3] = [ActionMode::Joint, ActionMode::Task, ActionMode::Residual];

    /// The mode's name on the wire and in Python (`joint`, `task`, `residual`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Joint => "joint",
            Self::Task => "task",
            Self::Residual => "residual",
        }
    }

    /// Entries of an action in this mode.
    pub fn dim(self) -> usize {
        match self {
            Self::Joint | Self::Residual => MAX_ACTION_DIM,
            Self::Task => 7,
        }
    }
}

fn invalid(message: &'static str, field: &'static str, reason: String) -> CodecError {
    CodecError::Invalid {
        message,
        field,
        reason,
    }
}

fn check_scenario(message: &'static str, scenario: &Option<String>) -> Result<(), CodecError> {
    let Some(s) = scenario else { return Ok(()) };
    let ok = !s.is_empty()
        && s.len() <= MAX_SCENARIO_NAME
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(invalid(
            message,
            "scenario",
            format!(
                "{s:?} is not a scenario name: use 1..={MAX_SCENARIO_NAME} characters from [A-Za-z0-9_-]"
            ),
        ))
    }
}

fn check_action(message: &'static str, action: &[f64]) -> Result<(), CodecError> {
    if action.len() > MAX_ACTION_DIM {
        return Err(invalid(
            message,
            "action",
            format!(
                "{} entries; no action mode takes more than {MAX_ACTION_DIM}",
                action.len()
            ),
        ));
    }
    match action.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(CodecError::NonFinite {
            message,
            field: format!("action[{i}]"),
            value: action[i],
        }),
    }
}

/// What a reset asks for (the fields shared by [`GymReset`] and [`BatchItem::reset`]).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResetParams {
    /// Seed of the episode; `None` takes the env's next seed (the last seed + 1, or one
    /// derived from the server's `--seed` and the env index before any seeded reset).
    pub seed: Option<u64>,
    /// Scenario to load (`throw`, `slope`, `wire` or one the server was given); `None`
    /// keeps the env's current one (the server's `--scenario` at first).
    pub scenario: Option<String>,
    /// Action mode of the episode's steps (default `joint`).
    pub action_mode: ActionMode,
    /// Tick the catcher every step and put its action in `info.expert_action` (always on
    /// in `residual` mode, which needs it).
    pub expert: bool,
}

/// `catchds/gym/{env}/reset`: claim the env for `client` and start an episode (or, with
/// `release`, give the env back).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GymReset {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// The client's id (any number, the same for all its requests; the Python package draws
    /// one per process). An env serves one client at a time.
    pub client: u64,
    /// What to start.
    pub params: ResetParams,
    /// End the episode and release the env instead of starting one; the reply is then a
    /// [`Released`].
    pub release: bool,
}

impl GymReset {
    /// A reset of `client` with `params`.
    pub fn new(client: u64, params: ResetParams) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            client,
            params,
            release: false,
        }
    }
}

message!(GymReset, self => {
        check_scenario(Self::NAME, &self.params.scenario)
});

/// `catchds/gym/{env}/step`: one 20 ms control period with `action`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GymStep {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// The client's id (see [`GymReset::client`]).
    pub client: u64,
    /// The action, in the mode of the last reset: `joint`/`residual` 16 entries, `task` 7;
    /// every entry finite; entries outside \[-1, 1\] are clipped.
    pub action: Vec<f64>,
}

impl GymStep {
    /// A step of `client` with `action`.
    pub fn new(client: u64, action: Vec<f64>) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            client,
            action,
        }
    }
}

message!(GymStep, self => {
        check_action(Self::NAME, &self.action)
});

/// The `info` of a [`Transition`]: deterministic for a seed and an action sequence (no
/// wall-clock figures here; those are in [`Transition::timing`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GymInfo {
    /// Seed of the episode.
    pub seed: u64,
    /// Scenario of the episode.
    pub scenario: String,
    /// Control periods stepped in this episode.
    pub steps: u64,
    /// Episode time \[s\].
    pub time_s: f64,
    /// How the episode ended, once it has (`caught`/`missed`; `None` while running and on
    /// truncation).
    pub outcome: Option<Outcome>,
    /// Why it ended, in words, once it has (also set on truncation).
    pub reason: Option<String>,
    /// True distance from the palm to the ball centre \[m\] (the shaping term's input).
    pub distance_m: f64,
    /// The reward's shaped approach term.
    pub reward_approach: f64,
    /// The reward's catch bonus term.
    pub reward_catch: f64,
    /// The reward's effort term (≤ 0).
    pub reward_effort: f64,
    /// Whether any action entry was outside \[-1, 1\] and was clipped.
    pub action_clipped: bool,
    /// With `expert`: the catcher's action for the next step in the episode's action mode
    /// (in `residual` mode all zeros: the catcher's command is already applied).
    pub expert_action: Option<Vec<f64>>,
    /// With `expert`: the catcher's 16-joint command for the next step \[rad\].
    pub expert_command: Option<Vec<f64>>,
    /// With `expert`: the catcher's phase after its tick.
    pub expert_phase: Option<Phase>,
}

impl GymInfo {
    /// The info of an episode in progress, before the step's outcome and reward terms are
    /// filled in: no outcome, zero reward terms, nothing clipped, no expert.
    pub fn running(seed: u64, scenario: String, steps: u64, time_s: f64, distance_m: f64) -> Self {
        Self {
            seed,
            scenario,
            steps,
            time_s,
            outcome: None,
            reason: None,
            distance_m,
            reward_approach: 0.0,
            reward_catch: 0.0,
            reward_effort: 0.0,
            action_clipped: false,
            expert_action: None,
            expert_command: None,
            expert_phase: None,
        }
    }
}

/// Server-side wall-clock figures of one request (not part of `info`, so that `info` stays
/// deterministic).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    /// Time spent in the physics (the 20 × 1 ms steps, or building the world on a reset)
    /// \[µs\].
    pub physics_us: f64,
    /// Time spent on this env in total: physics, action mapping, expert, observation,
    /// reward \[µs\].
    pub env_us: f64,
    /// Time from the query's arrival at the server to its reply, decode and encode
    /// included; for a batch, the whole batch \[µs\].
    pub server_us: f64,
}

/// The reply of a reset or step: gymnasium's `(obs, reward, terminated, truncated, info)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transition {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Env id.
    pub env: String,
    /// Episode number of this env (counts up from 1 per server run; not in `info`, which
    /// must be the same for the same seed).
    pub episode: u64,
    /// Observation, laid out as [`GymSpec::observation`] (38 entries, inside its bounds).
    pub obs: Vec<f64>,
    /// Reward of the step (0 on a reset).
    pub reward: f64,
    /// The episode ended: caught or missed.
    pub terminated: bool,
    /// The episode hit the time limit without an outcome.
    pub truncated: bool,
    /// What else happened.
    pub info: GymInfo,
    /// How long it took on the server.
    pub timing: Timing,
}

message!(Transition, self => {
        all_finite(Self::NAME, "obs", &self.obs)?;
        // Every number, the info's and the timings' too: the fuzz harness (tests/fuzz.rs)
        // found a NaN distance decoded, which then did not survive re-encoding.
        let i = &self.info;
        let t = &self.timing;
        for (field, v) in [
            ("reward", self.reward),
            ("info.time_s", i.time_s),
            ("info.distance_m", i.distance_m),
            ("info.reward_approach", i.reward_approach),
            ("info.reward_catch", i.reward_catch),
            ("info.reward_effort", i.reward_effort),
            ("timing.physics_us", t.physics_us),
            ("timing.env_us", t.env_us),
            ("timing.server_us", t.server_us),
        ] {
            if !v.is_finite() {
                return Err(CodecError::NonFinite {
                    message: Self::NAME,
                    field: field.into(),
                    value: v,
                });
            }
        }
        all_finite(
            Self::NAME,
            "info.expert_action",
            i.expert_action.as_deref().unwrap_or(&[]),
        )?;
        all_finite(
            Self::NAME,
            "info.expert_command",
            i.expert_command.as_deref().unwrap_or(&[]),
        )
});

fn all_finite(message: &'static str, field: &'static str, v: &[f64]) -> Result<(), CodecError> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(CodecError::NonFinite {
            message,
            field: format!("{field}[{i}]"),
            value: v[i],
        }),
    }
}

/// The reply to a [`GymReset`] with `release`: the env is free again.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Released {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Env id.
    pub env: String,
    /// Episodes the env has run.
    pub episodes: u64,
}

message!(Released, self => {
        Ok(())
});

/// A `Box` space: one name, bound pair per entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Entry names (`q/r_shoulder_pitch`, `ball/x`, …).
    pub names: Vec<String>,
    /// Lower bounds.
    pub low: Vec<f64>,
    /// Upper bounds.
    pub high: Vec<f64>,
    /// numpy dtype of the Python space (`float32`).
    pub dtype: String,
    /// Units and meaning, in words.
    pub doc: String,
}

/// The action space of one mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionSpec {
    /// The mode.
    pub mode: ActionMode,
    /// The space (always \[-1, 1\] per entry).
    pub space: BoxSpec,
}

/// The reward's weights (the bridge's `spec` module).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardSpec {
    /// Approach shaping per metre the palm–ball distance shrinks in a step.
    pub approach_per_m: f64,
    /// Bonus on the step the ball is caught.
    pub catch_bonus: f64,
    /// Effort cost per rad² of command change in a step (summed over the 16 joints).
    pub effort_per_rad2: f64,
    /// The formula, in words.
    pub doc: String,
}

/// What the server knows about one env right now (in [`GymSpec::status`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvStatus {
    /// Whether a client holds the env.
    pub claimed: bool,
    /// Seconds since the holder's last request (0 when free).
    pub idle_s: f64,
    /// Episodes started on this env.
    pub episodes: u64,
    /// Steps taken on this env.
    pub steps: u64,
    /// Times the env was taken back from an idle client.
    pub reclaimed: u64,
    /// Requests refused on this env (bad input, wrong client, not reset).
    pub refused: u64,
    /// Mean server time of a step on this env \[µs\] (`env_us` of [`Timing`]; 0 before
    /// the first step).
    pub step_us_mean: f64,
    /// Mean physics time of a step on this env \[µs\].
    pub physics_us_mean: f64,
}

/// `catchds/gym/{env}/spec` reply: the env's spaces, reward, limits and status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GymSpec {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Env id.
    pub env: String,
    /// Every env id of this server.
    pub envs: Vec<String>,
    /// `embedded` or `keys`.
    pub backend: String,
    /// The `{robot}` key segment.
    pub robot: String,
    /// The scenario a reset without one loads.
    pub scenario: String,
    /// Scenarios a reset may name.
    pub scenarios: Vec<String>,
    /// One step \[s\] (0.02).
    pub control_dt_s: f64,
    /// Steps after which an episode is truncated (the time limit).
    pub max_episode_steps: u64,
    /// The observation space.
    pub observation: BoxSpec,
    /// One action space per mode ([`ActionMode::ALL`] order).
    pub actions: Vec<ActionSpec>,
    /// The reward.
    pub reward: RewardSpec,
    /// Whether the expert (the catcher) is available (`residual` mode and `expert` need it).
    pub expert_available: bool,
    /// An env whose client sent nothing for this long is released \[s\].
    pub idle_timeout_s: f64,
    /// The env's status.
    pub status: EnvStatus,
}

message!(GymSpec, self => {
        Ok(())
});

#[cfg(test)]
mod tests;
