//! The batch step (`catchds/gym/batch/step`): many envs stepped in one query, with the
//! observations as packed `f32` arrays.

use super::*;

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
