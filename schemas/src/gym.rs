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

/// One env of a [`BatchStep`]: exactly one of `action` and `reset`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchItem {
    /// Env id.
    pub env: String,
    /// Step with this action (see [`GymStep::action`]).
    pub action: Option<Vec<f64>>,
    /// Reset with these parameters instead of stepping (how a vector env autoresets).
    pub reset: Option<ResetParams>,
}

/// `catchds/gym/batch/step`: steps (or resets) many envs in one query, spread over the
/// server's worker threads. All items are checked first; if one is refused, none runs.
/// A physics fault while an item runs ends that env's episode: its item comes back
/// truncated, with `info.reason` "physics fault: …", and the other items as usual.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchStep {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// The client's id (see [`GymReset::client`]).
    pub client: u64,
    /// 1..=[`MAX_BATCH`] items, each env at most once.
    pub items: Vec<BatchItem>,
}

message!(BatchStep, self => {
        if self.items.is_empty() || self.items.len() > MAX_BATCH {
            return Err(invalid(
                Self::NAME,
                "items",
                format!("{} items: send 1..={MAX_BATCH}", self.items.len()),
            ));
        }
        let mut seen = std::collections::BTreeSet::new();
        for item in &self.items {
            if EnvId::new(&item.env).is_err() {
                return Err(invalid(
                    Self::NAME,
                    "items.env",
                    format!(
                        "{:?} is not an env id: use [A-Za-z0-9_-], 1 to 64 characters",
                        item.env
                    ),
                ));
            }
            if !seen.insert(item.env.as_str()) {
                return Err(invalid(
                    Self::NAME,
                    "items.env",
                    format!(
                        "env {:?} appears twice: each env at most once per batch",
                        item.env
                    ),
                ));
            }
            match (&item.action, &item.reset) {
                (Some(a), None) => check_action(Self::NAME, a)?,
                (None, Some(r)) => check_scenario(Self::NAME, &r.scenario)?,
                _ => {
                    return Err(invalid(
                        Self::NAME,
                        "items",
                        format!("env {:?}: give exactly one of `action` and `reset`", item.env),
                    ));
                }
            }
        }
        Ok(())
});

/// Float32 values sent as one MessagePack `bin` (little-endian), so that a client reads a
/// whole batch of observations with one copy (`numpy.frombuffer(data, "<f4")`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct F32Bin(pub Vec<f32>);

impl Serialize for F32Bin {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut bytes = Vec::with_capacity(4 * self.0.len());
        for x in &self.0 {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        s.serialize_bytes(&bytes)
    }
}

impl<'de> Deserialize<'de> for F32Bin {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Bin;
        impl serde::de::Visitor<'_> for Bin {
            type Value = F32Bin;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a bin of little-endian float32 values (length a multiple of 4)")
            }
            fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<F32Bin, E> {
                if !v.len().is_multiple_of(4) {
                    return Err(E::invalid_length(v.len(), &self));
                }
                Ok(F32Bin(
                    v.chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                        .collect(),
                ))
            }
        }
        d.deserialize_bytes(Bin)
    }
}

/// The `info` of a [`BatchReply`], column by column: entry `k` of every field belongs to
/// the batch's item `k` (the fields are those of [`GymInfo`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)] // each column is documented on the GymInfo field of the same name
pub struct BatchInfo {
    pub seed: Vec<u64>,
    pub scenario: Vec<String>,
    pub steps: Vec<u64>,
    pub time_s: Vec<f64>,
    pub outcome: Vec<Option<Outcome>>,
    pub reason: Vec<Option<String>>,
    pub distance_m: Vec<f64>,
    pub reward_approach: Vec<f64>,
    pub reward_catch: Vec<f64>,
    pub reward_effort: Vec<f64>,
    pub action_clipped: Vec<bool>,
    pub expert_action: Vec<Option<Vec<f64>>>,
    pub expert_command: Vec<Option<Vec<f64>>>,
    pub expert_phase: Vec<Option<Phase>>,
}

impl BatchInfo {
    fn push(&mut self, i: GymInfo) {
        self.seed.push(i.seed);
        self.scenario.push(i.scenario);
        self.steps.push(i.steps);
        self.time_s.push(i.time_s);
        self.outcome.push(i.outcome);
        self.reason.push(i.reason);
        self.distance_m.push(i.distance_m);
        self.reward_approach.push(i.reward_approach);
        self.reward_catch.push(i.reward_catch);
        self.reward_effort.push(i.reward_effort);
        self.action_clipped.push(i.action_clipped);
        self.expert_action.push(i.expert_action);
        self.expert_command.push(i.expert_command);
        self.expert_phase.push(i.expert_phase);
    }

    fn get(&self, k: usize) -> GymInfo {
        GymInfo {
            seed: self.seed[k],
            scenario: self.scenario[k].clone(),
            steps: self.steps[k],
            time_s: self.time_s[k],
            outcome: self.outcome[k],
            reason: self.reason[k].clone(),
            distance_m: self.distance_m[k],
            reward_approach: self.reward_approach[k],
            reward_catch: self.reward_catch[k],
            reward_effort: self.reward_effort[k],
            action_clipped: self.action_clipped[k],
            expert_action: self.expert_action[k].clone(),
            expert_command: self.expert_command[k].clone(),
            expert_phase: self.expert_phase[k],
        }
    }

    /// `(column name, its length)` of every column.
    fn lengths(&self) -> [(&'static str, usize); 14] {
        [
            ("info.seed", self.seed.len()),
            ("info.scenario", self.scenario.len()),
            ("info.steps", self.steps.len()),
            ("info.time_s", self.time_s.len()),
            ("info.outcome", self.outcome.len()),
            ("info.reason", self.reason.len()),
            ("info.distance_m", self.distance_m.len()),
            ("info.reward_approach", self.reward_approach.len()),
            ("info.reward_catch", self.reward_catch.len()),
            ("info.reward_effort", self.reward_effort.len()),
            ("info.action_clipped", self.action_clipped.len()),
            ("info.expert_action", self.expert_action.len()),
            ("info.expert_command", self.expert_command.len()),
            ("info.expert_phase", self.expert_phase.len()),
        ]
    }
}

/// The reply of a [`BatchStep`]: the items' transitions column by column, in the items'
/// order (entry `k` of every column is item `k`). Columns instead of a list of
/// [`Transition`]s because a client turns each into one array (the observations, a
/// float32 `bin`, with one copy) instead of decoding a map per env: at 64 envs that is
/// most of the client's time per step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchReply {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Env id of each item.
    pub env: Vec<String>,
    /// Episode number of each item's env (see [`Transition::episode`]).
    pub episode: Vec<u64>,
    /// Entries per observation ([`GymSpec::observation`]).
    pub obs_dim: u32,
    /// The observations, item after item (`env.len() × obs_dim` float32, the value of
    /// [`Transition::obs`] rounded to float32, which is the space's dtype).
    pub obs: F32Bin,
    /// Reward of each item (0 for a reset).
    pub reward: Vec<f64>,
    /// Each item's episode ended: caught or missed.
    pub terminated: Vec<bool>,
    /// Each item's episode hit the time limit.
    pub truncated: Vec<bool>,
    /// The `info` of each item.
    pub info: BatchInfo,
    /// Each item's physics time ([`Timing::physics_us`]) \[µs\].
    pub physics_us: Vec<f64>,
    /// Each item's env time ([`Timing::env_us`]) \[µs\].
    pub env_us: Vec<f64>,
    /// Wall time of the whole batch on the server, decode to encode \[µs\].
    pub server_us: f64,
    /// Worker threads the batch was spread over.
    pub threads: u32,
}

impl BatchReply {
    /// The reply of `items` (all with `obs_dim` entries per observation).
    pub fn from_transitions(items: Vec<Transition>, obs_dim: usize, server_us: f64, threads: u32) -> Self {
        let n = items.len();
        let mut r = Self {
            version: PROTOCOL_VERSION,
            env: Vec::with_capacity(n),
            episode: Vec::with_capacity(n),
            obs_dim: obs_dim as u32,
            obs: F32Bin(Vec::with_capacity(n * obs_dim)),
            reward: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            info: BatchInfo::default(),
            physics_us: Vec::with_capacity(n),
            env_us: Vec::with_capacity(n),
            server_us,
            threads,
        };
        for t in items {
            debug_assert_eq!(t.obs.len(), obs_dim);
            r.env.push(t.env);
            r.episode.push(t.episode);
            r.obs.0.extend(t.obs.iter().map(|&x| x as f32));
            r.reward.push(t.reward);
            r.terminated.push(t.terminated);
            r.truncated.push(t.truncated);
            r.info.push(t.info);
            r.physics_us.push(t.timing.physics_us);
            r.env_us.push(t.timing.env_us);
        }
        r
    }

    /// Items in the reply.
    pub fn len(&self) -> usize {
        self.env.len()
    }

    /// Whether the reply has no items.
    pub fn is_empty(&self) -> bool {
        self.env.is_empty()
    }

    /// Item `k`'s observation (float32).
    pub fn obs_row(&self, k: usize) -> &[f32] {
        let d = self.obs_dim as usize;
        &self.obs.0[k * d..(k + 1) * d]
    }

    /// Item `k` as a [`Transition`] (its observation widened back from float32).
    ///
    /// # Panics
    /// If `k >= self.len()`.
    pub fn transition(&self, k: usize) -> Transition {
        Transition {
            version: self.version,
            env: self.env[k].clone(),
            episode: self.episode[k],
            obs: self.obs_row(k).iter().map(|&x| f64::from(x)).collect(),
            reward: self.reward[k],
            terminated: self.terminated[k],
            truncated: self.truncated[k],
            info: self.info.get(k),
            timing: Timing {
                physics_us: self.physics_us[k],
                env_us: self.env_us[k],
                server_us: self.server_us,
            },
        }
    }
}

message!(BatchReply, self => {
        let n = self.env.len();
        let columns = [
            ("episode", self.episode.len()),
            ("reward", self.reward.len()),
            ("terminated", self.terminated.len()),
            ("truncated", self.truncated.len()),
            ("physics_us", self.physics_us.len()),
            ("env_us", self.env_us.len()),
        ];
        for (field, len) in columns.into_iter().chain(self.info.lengths()) {
            if len != n {
                return Err(invalid(Self::NAME, field, format!("{len} entries for {n} items")));
            }
        }
        let want = n * self.obs_dim as usize;
        if self.obs.0.len() != want {
            return Err(invalid(
                Self::NAME,
                "obs",
                format!(
                    "{} values for {n} items of {} entries",
                    self.obs.0.len(),
                    self.obs_dim
                ),
            ));
        }
        if let Some(i) = self.obs.0.iter().position(|x| !x.is_finite()) {
            return Err(CodecError::NonFinite {
                message: Self::NAME,
                field: format!("obs[{i}]"),
                value: f64::from(self.obs.0[i]),
            });
        }
        all_finite(Self::NAME, "reward", &self.reward)?;
        // Timings too: a NaN here decoded once, and then did not compare equal to itself
        // after re-encoding (found by the fuzz harness, tests/fuzz.rs).
        all_finite(Self::NAME, "physics_us", &self.physics_us)?;
        all_finite(Self::NAME, "env_us", &self.env_us)?;
        let i = &self.info;
        for (field, v) in [
            ("info.time_s", &i.time_s),
            ("info.distance_m", &i.distance_m),
            ("info.reward_approach", &i.reward_approach),
            ("info.reward_catch", &i.reward_catch),
            ("info.reward_effort", &i.reward_effort),
        ] {
            all_finite(Self::NAME, field, v)?;
        }
        for v in i.expert_action.iter().chain(&i.expert_command).flatten() {
            all_finite(Self::NAME, "info.expert", v)?;
        }
        if !self.server_us.is_finite() {
            return Err(CodecError::NonFinite {
                message: Self::NAME,
                field: "server_us".into(),
                value: self.server_us,
            });
        }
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
