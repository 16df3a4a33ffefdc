//! The messages of DESIGN.md's key table. Every message carries `version`
//! ([`PROTOCOL_VERSION`]) and a `stamp_s` (seconds on the publisher's clock: simulated time
//! in simulation, the robot's clock on hardware). Positions are in the iCub root frame
//! (origin on the torso-pitch axis, x backward, y to the robot's right, z up), metres;
//! joint values in radians, in the right_arm control-board order (7 arm + 9 hand).

use serde::{Deserialize, Serialize};

use crate::codec::{CodecError, PROTOCOL_VERSION, all_finite, finite, length, message};

/// Number of joints on the iCub right_arm control board: 7 arm + 9 hand.
pub const RIGHT_ARM_JOINTS: usize = 16;
/// Dimension of the catching state ξ = [x; o; ρ]: position (3), palm direction (3), grasp (1).
pub const XI_DIM: usize = 7;

/// `catchds/{robot}/right_arm/state`: measured joint positions and velocities.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointState {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Time of the measurement \[s\].
    pub stamp_s: f64,
    /// Joint positions \[rad\], 16, control-board order.
    pub q: Vec<f64>,
    /// Joint velocities [rad/s], 16, control-board order.
    pub qdot: Vec<f64>,
}

impl JointState {
    /// A state at `stamp_s` with the given positions and velocities.
    pub fn new(stamp_s: f64, q: [f64; RIGHT_ARM_JOINTS], qdot: [f64; RIGHT_ARM_JOINTS]) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            stamp_s,
            q: q.to_vec(),
            qdot: qdot.to_vec(),
        }
    }
}

message!(JointState, self => {
        finite(Self::NAME, "stamp_s", self.stamp_s)?;
        length(Self::NAME, "q", &self.q, RIGHT_ARM_JOINTS)?;
        length(Self::NAME, "qdot", &self.qdot, RIGHT_ARM_JOINTS)?;
        all_finite(Self::NAME, "q", &self.q)?;
        all_finite(Self::NAME, "qdot", &self.qdot)
});

/// `catchds/{robot}/right_arm/command`: position-direct targets for the 16 joints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointCommand {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// The stamp of the joint state the command answers, on the robot's clock \[s\]. The
    /// physics service refuses a command stamped after its simulated time (sent before a
    /// reset, or on another clock, such as the wall clock), before the newest command it
    /// accepted (out of order) or, on its realtime clock, more than its watchdog (0.1 s)
    /// before its simulated time (an answer to a stale state).
    pub stamp_s: f64,
    /// Sequence number, increasing by one per command from one publisher.
    pub seq: u64,
    /// Joint position targets \[rad\], 16, control-board order.
    pub q: Vec<f64>,
}

impl JointCommand {
    /// A command with the given targets.
    pub fn new(stamp_s: f64, seq: u64, q: [f64; RIGHT_ARM_JOINTS]) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            stamp_s,
            seq,
            q: q.to_vec(),
        }
    }
}

message!(JointCommand, self => {
        finite(Self::NAME, "stamp_s", self.stamp_s)?;
        length(Self::NAME, "q", &self.q, RIGHT_ARM_JOINTS)?;
        all_finite(Self::NAME, "q", &self.q)
});

/// `catchds/{robot}/ball/observation`: one measured ball position. Nothing is published
/// while the ball is not detected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BallObservation {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Time the position was measured (not when it was published) \[s\].
    pub stamp_s: f64,
    /// Ball centre in the root frame \[m\].
    pub position_m: [f64; 3],
}

impl BallObservation {
    /// An observation of the ball at `position_m` measured at `stamp_s`.
    pub fn new(stamp_s: f64, position_m: [f64; 3]) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            stamp_s,
            position_m,
        }
    }
}

message!(BallObservation, self => {
        finite(Self::NAME, "stamp_s", self.stamp_s)?;
        all_finite(Self::NAME, "position_m", &self.position_m)
});

/// Phase of the catcher (Algorithm 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// No ball seen yet.
    Wait,
    /// Ball seen; gathering observations before a prediction is trusted.
    Track,
    /// Moving the hand toward the catch point with the timed DS.
    Reach,
    /// Closing the fingers around the ball.
    Close,
    /// Holding a caught ball.
    Hold,
    /// Ball judged not catchable: returning to (or staying at) rest.
    Return,
}

/// `catchds/{robot}/catch/plan`: what the catcher currently intends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CatchPlan {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Controller time of this plan \[s\].
    pub stamp_s: f64,
    /// Whether the predicted path crosses the reachable workspace in time.
    pub catchable: bool,
    /// Target ξᵍ = [x; o; ρ]: catch position \[m\], palm direction (unit), grasp (0 = closed).
    pub target: [f64; XI_DIM],
    /// Wanted total duration T from motion onset \[s\].
    pub duration_s: f64,
    /// Predicted total duration T̂ at the current λ \[s\].
    pub predicted_s: f64,
    /// Current velocity multiplier λ.
    pub lambda: f64,
    /// Phase of the catcher.
    pub phase: Phase,
}

message!(CatchPlan, self => {
        finite(Self::NAME, "stamp_s", self.stamp_s)?;
        all_finite(Self::NAME, "target", &self.target)?;
        finite(Self::NAME, "duration_s", self.duration_s)?;
        finite(Self::NAME, "predicted_s", self.predicted_s)?;
        finite(Self::NAME, "lambda", self.lambda)
});

/// Most points a [`BallPrediction`] carries.
pub const MAX_PREDICTION_POINTS: usize = 64;

/// `catchds/{robot}/catch/prediction`: the ball path the catcher planned on this tick,
/// published beside `catch/plan` while it tracks or reaches (for plots and for clients;
/// nothing in catchds acts on it). Point k is the predicted ball centre at
/// `stamp_s + k · dt_s`, root frame \[m\].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BallPrediction {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Controller time of the first point \[s\].
    pub stamp_s: f64,
    /// Time between points \[s\], > 0.
    pub dt_s: f64,
    /// Predicted ball centres \[m\], at most [`MAX_PREDICTION_POINTS`].
    pub positions_m: Vec<[f64; 3]>,
}

impl BallPrediction {
    /// An empty prediction with room for [`MAX_PREDICTION_POINTS`] points.
    pub fn new(stamp_s: f64, dt_s: f64) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            stamp_s,
            dt_s,
            positions_m: Vec::with_capacity(MAX_PREDICTION_POINTS),
        }
    }
}

message!(BallPrediction, self => {
        finite(Self::NAME, "stamp_s", self.stamp_s)?;
        finite(Self::NAME, "dt_s", self.dt_s)?;
        if self.dt_s <= 0.0 {
            return Err(CodecError::Invalid {
                message: Self::NAME,
                field: "dt_s",
                reason: format!("{} s between points: must be > 0", self.dt_s),
            });
        }
        if self.positions_m.len() > MAX_PREDICTION_POINTS {
            return Err(CodecError::Invalid {
                message: Self::NAME,
                field: "positions_m",
                reason: format!(
                    "{} points: at most {MAX_PREDICTION_POINTS}",
                    self.positions_m.len()
                ),
            });
        }
        for (k, p) in self.positions_m.iter().enumerate() {
            if let Some(i) = p.iter().position(|v| !v.is_finite()) {
                return Err(CodecError::NonFinite {
                    message: Self::NAME,
                    field: format!("positions_m[{k}][{i}]"),
                    value: p[i],
                });
            }
        }
        Ok(())
});

/// Longest scenario name accepted in a [`ResetRequest`].
pub const MAX_SCENARIO_NAME: usize = 128;

/// `catchds/{robot}/sim/reset` request: start a new episode.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResetRequest {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Scenario name (`throw`, `slope`, `wire`, or a name the service was given).
    pub scenario: String,
    /// Seed of the episode's randomness.
    pub seed: u64,
}

impl ResetRequest {
    /// A request for `scenario` with `seed`.
    pub fn new(scenario: impl Into<String>, seed: u64) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            scenario: scenario.into(),
            seed,
        }
    }
}

message!(ResetRequest, self => {
        let ok = !self.scenario.is_empty()
            && self.scenario.len() <= MAX_SCENARIO_NAME
            && self
                .scenario
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if ok {
            Ok(())
        } else {
            Err(CodecError::Invalid {
                message: Self::NAME,
                field: "scenario",
                reason: format!(
                    "{:?} is not a scenario name: use 1..={MAX_SCENARIO_NAME} characters from [A-Za-z0-9_-]",
                    self.scenario
                ),
            })
        }
});

/// `catchds/{robot}/sim/reset` reply: the episode that started.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResetReply {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Number of the episode that started (counts up from 1 per service run).
    pub episode: u64,
    /// Scenario that was loaded.
    pub scenario: String,
    /// Seed it was loaded with.
    pub seed: u64,
    /// Simulated time at the start of the episode \[s\].
    pub stamp_s: f64,
}

message!(ResetReply, self => {
        finite(Self::NAME, "stamp_s", self.stamp_s)
});

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The ball stayed in the closed hand, moving with it, for the hold time.
    Caught,
    /// The ball reached the ground or left the scene.
    Missed,
    /// The ball was judged not catchable and no attempt was made.
    Rejected,
}

/// `catchds/{robot}/sim/events`: the end of an episode, with its metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeEvent {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Episode number (see [`ResetReply::episode`]).
    pub episode: u64,
    /// Simulated time of the event \[s\].
    pub stamp_s: f64,
    /// How the episode ended.
    pub outcome: Outcome,
    /// Time from the episode start to the first ball–hand contact \[s\], if there was one.
    pub contact_time_s: Option<f64>,
    /// Ball position at the first ball–hand contact \[m\], if there was one.
    pub catch_position_m: Option<[f64; 3]>,
    /// Ball speed at the first ball–hand contact [m/s], if there was one.
    pub ball_speed_at_contact_mps: Option<f64>,
    /// Why the episode ended, in words (`"ball held 0.5 s"`, `"ball hit the ground"`).
    pub reason: String,
}

message!(EpisodeEvent, self => {
        finite(Self::NAME, "stamp_s", self.stamp_s)?;
        if let Some(t) = self.contact_time_s {
            finite(Self::NAME, "contact_time_s", t)?;
        }
        if let Some(p) = &self.catch_position_m {
            all_finite(Self::NAME, "catch_position_m", p)?;
        }
        if let Some(v) = self.ball_speed_at_contact_mps {
            finite(Self::NAME, "ball_speed_at_contact_mps", v)?;
        }
        Ok(())
});

/// Longest lockstep step accepted in one [`StepRequest`]: 500 control periods (10 s).
pub const MAX_STEP_PERIODS: u32 = 500;

/// `catchds/{robot}/sim/step` request (lockstep clock only): advance the simulation by
/// `periods` control periods of 20 ms with the command in force.
///
/// In lockstep nothing moves between two steps, so a client that wants the physics to use
/// a command it has just published sets `after_command_stamp_s` to that command's stamp:
/// the service then waits (up to its command wait, 1 s by default) until a command stamped
/// at or after it has arrived before it steps. Pub/sub and queries travel on different
/// keys, so without it a command and the following step could be seen in either order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepRequest {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Control periods to advance, 1..=[`MAX_STEP_PERIODS`].
    pub periods: u32,
    /// Step only once a command stamped at or after this time has arrived \[s\].
    pub after_command_stamp_s: Option<f64>,
}

impl StepRequest {
    /// A request for `periods` control periods, not waiting for any command.
    pub fn new(periods: u32) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            periods,
            after_command_stamp_s: None,
        }
    }

    /// The same request, waiting for a command stamped at or after `stamp_s`.
    pub fn after_command(mut self, stamp_s: f64) -> Self {
        self.after_command_stamp_s = Some(stamp_s);
        self
    }
}

message!(StepRequest, self => {
        if self.periods == 0 || self.periods > MAX_STEP_PERIODS {
            return Err(CodecError::Invalid {
                message: Self::NAME,
                field: "periods",
                reason: format!(
                    "{} control periods: ask for 1..={MAX_STEP_PERIODS} per step",
                    self.periods
                ),
            });
        }
        if let Some(t) = self.after_command_stamp_s {
            finite(Self::NAME, "after_command_stamp_s", t)?;
        }
        Ok(())
});

/// `catchds/{robot}/sim/step` reply: where the simulation is after the step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepReply {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// Episode being simulated (see [`ResetReply::episode`]).
    pub episode: u64,
    /// Simulated time after the step \[s\].
    pub stamp_s: f64,
    /// How the episode ended, once it has (the simulation keeps stepping after that).
    pub outcome: Option<Outcome>,
    /// Commands refused since the service started (malformed, non-finite, wrong length).
    pub commands_refused: u64,
    /// True if the step waited the full command wait without seeing the requested command
    /// and stepped with the command in force.
    pub command_late: bool,
}

message!(StepReply, self => {
        finite(Self::NAME, "stamp_s", self.stamp_s)
});

/// What kind of request a service refused (the `kind` of a [`ServiceError`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// The payload did not decode (bad MessagePack, version, field, length or number).
    BadRequest,
    /// The scenario name or file is not known to the service.
    UnknownScenario,
    /// The request does not apply in the service's mode (e.g. a step on a realtime clock).
    WrongMode,
    /// The simulation faulted; the service rebuilds it on the next reset.
    Fault,
    /// The service is shutting down or busy with another request of the same kind.
    Unavailable,
}

/// The error reply of any catchds queryable (sent with Zenoh's `reply_err`): a typed kind
/// and a message that says what was wrong and what to send instead.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceError {
    /// Protocol version ([`PROTOCOL_VERSION`]).
    pub version: u16,
    /// What kind of error.
    pub kind: ErrorKind,
    /// In words.
    pub message: String,
}

impl ServiceError {
    /// An error of `kind` saying `message`.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            kind,
            message: message.into(),
        }
    }
}

impl std::fmt::Display for ServiceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}: {}", self.kind, self.message)
    }
}

impl std::error::Error for ServiceError {}

message!(ServiceError, self => {
        Ok(())
});
