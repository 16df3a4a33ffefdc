//! The physics service: a [`Sim`] behind DESIGN.md's keys.
//!
//! | key | role |
//! |---|---|
//! | `catchds/{robot}/right_arm/state` | publishes [`JointState`] at 100 Hz |
//! | `catchds/{robot}/ball/observation` | publishes [`BallObservation`]s (100 Hz, noisy, delayed, only inside the measuring region) |
//! | `catchds/{robot}/sim/events` | publishes one [`EpisodeEvent`] when an episode ends |
//! | `catchds/{robot}/right_arm/command` | subscribes [`JointCommand`]s |
//! | `catchds/{robot}/sim/reset` | answers [`ResetRequest`] → [`ResetReply`] |
//! | `catchds/{robot}/sim/step` | lockstep only: answers [`StepRequest`] → [`StepReply`] |
//! | `catchds/@alive/{robot}/physics` | liveliness token while the service runs |
//!
//! Errors are answered with Zenoh's `reply_err` carrying a [`ServiceError`] (a typed kind
//! and a message); nothing a client sends can stop the service or change an accepted
//! command.
//!
//! # Clocks
//! - [`Clock::Realtime`]: one 20 ms control period per 20 ms of wall time (a tokio
//!   interval; if the machine falls behind, periods are delayed, never skipped, and the lag
//!   is logged). The 100 Hz samples of a period are published together at its end, so a
//!   subscriber sees them in pairs 20 ms apart. After an episode ends the next one starts
//!   `auto_reset_s` later with the next seed (a stand-in for "wait for the next ball").
//! - [`Clock::Lockstep`]: nothing moves until a `sim/step` query asks for N periods. With
//!   `after_command_stamp_s` the step first waits (up to `command_wait_s`) for a command
//!   stamped at or after that time, so a controller's answer to the last state is the one
//!   the physics uses: the same seeds and the same commands give the same trajectory as an
//!   in-process [`Sim`], bit for bit.
//!
//! # The command watchdog
//! Time is simulated time in both clocks. The arm never follows a command for more than
//! `watchdog_s` (100 ms) after it arrived: a period that would end later than that starts
//! with the arm holding the position it has at that moment (the command in force becomes the
//! measured joint angles) until a command arrives again. On the realtime clock a period is
//! simulated at its start, so a command arriving between two ticks counts from the start of
//! the period just simulated: the arm holds at most `watchdog_s` after the controller's last
//! command left, whenever in the period the controller stopped. Malformed, non-finite and
//! wrong-length commands never reach the arm: they are counted ([`ServiceStats`]), logged
//! (the first ten, then every hundredth) and refused; the last good command stays in force.
//! So are commands whose stamp is not on the episode's clock. A command is stamped with the
//! joint state it answers, so its stamp is at most the simulated time: one stamped later
//! comes from before a reset (in flight while the episode ended, its stamp on the old
//! episode's clock) or from a publisher on another clock, and one stamped before the
//! newest accepted command arrived out of order. On the realtime clock, so is one answering
//! a state more than `watchdog_s` old (a controller catching up after a stall). None of
//! these moves the arm, and none counts as the command a lockstep step waits for. Commands carry no episode number: an old
//! episode's command stamped at or before the new episode's time (a reset soon after
//! another) passes these checks, so a client waits for the answer to an episode's last
//! state before it resets (as `catchds demo` does).
//! Commands outside the joint limits are clamped into them by the world.
//!
//! # Faults
//! If Rapier faults ([`PhysicsError::Fault`]) the episode ends with a `missed` event whose
//! reason starts with `physics fault`, steps are answered with [`ErrorKind::Fault`], and the
//! next reset rebuilds the world. The service keeps running.

use std::collections::BTreeMap;
use std::future::Future;
use std::time::Duration;

use catchds_robot::{BOARD_DOF, Robot};
use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::codec::{self, ENCODING, Message};
use catchds_schemas::keys::{self, RobotName, ServiceName};
use catchds_schemas::messages::{
    BallObservation, EpisodeEvent, ErrorKind, JointCommand, JointState, Outcome, ResetReply, ResetRequest,
    ServiceError, StepReply, StepRequest,
};
use zenoh::Session;
use zenoh::query::Query;

use crate::scenario::Scenario;
use crate::sim::{SettledWorlds, Sim};
use crate::world::PhysicsError;

/// How simulated time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Clock {
    /// Against the wall clock, one control period per 20 ms.
    #[default]
    Realtime,
    /// Only when a `sim/step` query asks.
    Lockstep,
}

/// What the service runs.
#[derive(Debug, Clone)]
pub struct ServiceConfig {
    /// The `{robot}` key segment (default `icubSim`).
    pub robot: RobotName,
    /// The arm and hand the world simulates.
    pub arm: Robot,
    /// The clock (default realtime).
    pub clock: Clock,
    /// The scenario the service starts with and resets to when a reset names it.
    pub scenario: Scenario,
    /// More scenarios a reset may name (the built-ins are always known).
    pub extra_scenarios: Vec<Scenario>,
    /// Seed of the first episode (default 0).
    pub seed: u64,
    /// Command watchdog \[s\] of simulated time (default 0.1).
    pub watchdog_s: f64,
    /// Longest wait of a lockstep step for its command \[s\] of wall time (default 1.0).
    pub command_wait_s: f64,
    /// Realtime only: start the next episode (seed + 1) this long after one ends \[s\];
    /// `None` waits for a reset (default `Some(1.0)`).
    pub auto_reset_s: Option<f64>,
    /// Every episode's world faults once its time reaches this \[s\] (feature
    /// `fault-injection`, for tests of the fault path; default `None`).
    #[cfg(feature = "fault-injection")]
    pub fault_at_s: Option<f64>,
}

/// Longest [`ServiceConfig::auto_reset_s`] and [`ServiceConfig::command_wait_s`] \[s\].
pub const MAX_WAIT_S: f64 = 1e6;

impl ServiceConfig {
    /// Checks the durations: [`ServiceConfig::watchdog_s`] at least two control periods, the others at least 0,
    /// all finite and at most [`MAX_WAIT_S`].
    pub fn check(&self) -> Result<(), StartError> {
        let within = |s: f64| s.is_finite() && s <= MAX_WAIT_S;
        let bad = |name: &str, s: f64, low: &str| {
            Err(StartError::Config(format!(
                "{name} {s}: give a finite number of seconds, {low} and at most {MAX_WAIT_S:e}"
            )))
        };
        // A command counts from the start of the period it arrived in (realtime), so a
        // watchdog under two periods would hold the arm before any command drives it.
        if !(within(self.watchdog_s) && self.watchdog_s >= 2.0 * crate::CONTROL_DT_S - 1e-12) {
            return bad(
                "watchdog_s",
                self.watchdog_s,
                "at least two control periods (0.04)",
            );
        }
        if !(within(self.command_wait_s) && self.command_wait_s >= 0.0) {
            return bad("command_wait_s", self.command_wait_s, "0 or more");
        }
        if let Some(s) = self.auto_reset_s
            && !(within(s) && s >= 0.0)
        {
            return bad("auto_reset_s", s, "0 or more");
        }
        Ok(())
    }

    /// A configuration for `arm` in `scenario` with the defaults above.
    pub fn new(arm: Robot, scenario: Scenario) -> Self {
        Self {
            robot: RobotName::sim(),
            arm,
            clock: Clock::Realtime,
            scenario,
            extra_scenarios: Vec::new(),
            seed: 0,
            watchdog_s: 0.1,
            command_wait_s: 1.0,
            auto_reset_s: Some(1.0),
            #[cfg(feature = "fault-injection")]
            fault_at_s: None,
        }
    }
}

/// Counters of one service run, returned by [`run`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServiceStats {
    /// Commands accepted.
    pub commands_accepted: u64,
    /// Commands refused (malformed, non-finite, wrong length, stamped after the robot's
    /// clock, before the newest accepted command, or, on the realtime clock, answering a
    /// state older than the watchdog).
    pub commands_refused: u64,
    /// Episodes started (resets, including the first and automatic ones).
    pub episodes: u64,
    /// Control periods simulated.
    pub periods: u64,
    /// Times the watchdog made the arm hold.
    pub watchdog_trips: u64,
    /// Requests answered with an error.
    pub requests_refused: u64,
    /// Physics faults.
    pub faults: u64,
}

/// Why the service could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// A Zenoh declaration failed.
    #[error("zenoh: {what}: {reason}")]
    Zenoh {
        /// What was being declared.
        what: String,
        /// Zenoh's error.
        reason: String,
    },
    /// The first episode could not be built.
    #[error("building the first episode: {0}")]
    Physics(#[from] PhysicsError),
    /// A setting of [`ServiceConfig`] is out of range.
    #[error("{0}")]
    Config(String),
}

fn zenoh_err(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> StartError {
    let what = what.into();
    move |e| StartError::Zenoh {
        what,
        reason: e.to_string(),
    }
}

/// Slack of the command stamp checks \[s\]: stamps are copies of the states' stamps, so
/// any slack above rounding would do.
const STAMP_TOLERANCE_S: f64 = 1e-6;

/// Why a `right_arm/command` was refused.
#[derive(Debug, thiserror::Error)]
enum CommandRefused {
    #[error("{0}")]
    Malformed(#[from] catchds_schemas::codec::CodecError),
    #[error(
        "stamped {stamp_s} s, after the robot's clock ({now_s} s): a command from before a reset, or stamped on another clock (stamp commands with the joint state they answer)"
    )]
    Future { stamp_s: f64, now_s: f64 },
    #[error("stamped {stamp_s} s, before the newest accepted command ({newest_s} s): out of order")]
    OutOfOrder { stamp_s: f64, newest_s: f64 },
    #[error(
        "stamped {stamp_s} s, more than the watchdog's {watchdog_s} s before the robot's clock ({now_s} s): it answers a stale state (a controller catching up after a stall)"
    )]
    Stale {
        stamp_s: f64,
        now_s: f64,
        watchdog_s: f64,
    },
}

/// A step query waiting for its command.
struct PendingStep {
    query: Query,
    request: StepRequest,
    deadline: tokio::time::Instant,
}

struct Node {
    cfg: ServiceConfig,
    scenarios: BTreeMap<String, Scenario>,
    /// The settled worlds each reset copies.
    worlds: SettledWorlds,
    sim: Sim,
    episode: u64,
    /// The command in force (what the arm is driven to).
    command: [f64; BOARD_DOF],
    /// Simulated time at which the last valid command arrived (or of the reset); see
    /// [`Node::arrival_s`].
    last_command_at_s: f64,
    /// Stamp of the newest valid command since the reset.
    last_command_stamp_s: Option<f64>,
    holding: bool,
    event_sent: bool,
    faulted: bool,
    /// Wall time at which a realtime episode restarts.
    restart_at: Option<tokio::time::Instant>,
    stats: ServiceStats,
    obs_buf: Vec<BallObservation>,
    state_buf: Vec<JointState>,
    bytes: Vec<u8>,
}

impl Node {
    fn new(cfg: ServiceConfig) -> Result<Self, PhysicsError> {
        let mut scenarios = BTreeMap::new();
        for name in Scenario::builtin_names() {
            if let Ok(s) = Scenario::builtin(name) {
                scenarios.insert(s.name.clone(), s);
            }
        }
        for s in &cfg.extra_scenarios {
            scenarios.insert(s.name.clone(), s.clone());
        }
        scenarios.insert(cfg.scenario.name.clone(), cfg.scenario.clone());
        let mut worlds = SettledWorlds::new(&cfg.arm);
        let sim = Sim::from_settled(&mut worlds, &cfg.scenario, cfg.seed)?;
        let command = sim.hold_command();
        Ok(Self {
            cfg,
            scenarios,
            worlds,
            sim,
            episode: 1,
            command,
            last_command_at_s: 0.0,
            last_command_stamp_s: None,
            holding: false,
            event_sent: false,
            faulted: false,
            restart_at: None,
            stats: ServiceStats {
                episodes: 1,
                ..ServiceStats::default()
            },
            obs_buf: Vec::with_capacity(64),
            state_buf: Vec::with_capacity(64),
            bytes: Vec::with_capacity(512),
        })
    }

    fn known_scenarios(&self) -> String {
        self.scenarios.keys().cloned().collect::<Vec<_>>().join(", ")
    }

    fn reset(&mut self, scenario: &str, seed: u64) -> Result<ResetReply, ServiceError> {
        let Some(s) = self.scenarios.get(scenario) else {
            return Err(ServiceError::new(
                ErrorKind::UnknownScenario,
                format!(
                    "no scenario {scenario:?}: this service knows {}",
                    self.known_scenarios()
                ),
            ));
        };
        let sim = Sim::from_settled(&mut self.worlds, s, seed)
            .map_err(|e| ServiceError::new(ErrorKind::Fault, e.to_string()))?;
        self.sim = sim;
        self.episode += 1;
        self.stats.episodes += 1;
        self.command = self.sim.hold_command();
        self.last_command_at_s = 0.0;
        self.last_command_stamp_s = None;
        self.holding = false;
        self.event_sent = false;
        self.faulted = false;
        self.restart_at = None;
        Ok(ResetReply {
            version: PROTOCOL_VERSION,
            episode: self.episode,
            scenario: scenario.to_string(),
            seed,
            stamp_s: self.sim.time_s(),
        })
    }

    /// Checks a command: it decodes (the codec checks the version, the length 16 and
    /// finiteness), and its stamp, the stamp of the joint state it answers, is on this
    /// episode's clock: not after the current time (a command from before a reset, or from
    /// a controller on another clock) and not before the newest accepted command (out of
    /// order). On the realtime clock it also answers a state at most `watchdog_s` old: a
    /// controller that stalled (stopped, swapped out) and then works through the states
    /// queued meanwhile must not drive the arm with answers to the past. (In lockstep the
    /// client owns the clock, and a state is as fresh as the client makes it.)
    fn check_command(&self, bytes: &[u8]) -> Result<JointCommand, CommandRefused> {
        let cmd = codec::decode::<JointCommand>(bytes)?;
        let now_s = self.sim.time_s();
        if cmd.stamp_s > now_s + STAMP_TOLERANCE_S {
            return Err(CommandRefused::Future {
                stamp_s: cmd.stamp_s,
                now_s,
            });
        }
        if self.cfg.clock == Clock::Realtime && cmd.stamp_s < now_s - self.cfg.watchdog_s - STAMP_TOLERANCE_S
        {
            return Err(CommandRefused::Stale {
                stamp_s: cmd.stamp_s,
                now_s,
                watchdog_s: self.cfg.watchdog_s,
            });
        }
        if let Some(newest_s) = self.last_command_stamp_s
            && cmd.stamp_s < newest_s - STAMP_TOLERANCE_S
        {
            return Err(CommandRefused::OutOfOrder {
                stamp_s: cmd.stamp_s,
                newest_s,
            });
        }
        Ok(cmd)
    }

    fn accept_command(&mut self, bytes: &[u8]) {
        match self.check_command(bytes) {
            Ok(cmd) => {
                for (c, v) in self.command.iter_mut().zip(&cmd.q) {
                    *c = *v;
                }
                self.last_command_at_s = self.arrival_s();
                self.last_command_stamp_s = Some(cmd.stamp_s);
                if self.holding {
                    tracing::info!("command stream is back; watchdog released");
                }
                self.holding = false;
                self.stats.commands_accepted += 1;
            }
            Err(e) => {
                self.stats.commands_refused += 1;
                let n = self.stats.commands_refused;
                if catchds_schemas::throttle::logged(n) {
                    tracing::warn!(
                        refused = n,
                        "refused a right_arm/command ({e}); the last good command stays in force"
                    );
                }
            }
        }
    }

    /// The simulated time a command arriving now arrived at. Lockstep: the world's clock
    /// (nothing moves between steps). Realtime: the start of the period simulated last (it
    /// was simulated at its start, so the world's clock is a period ahead of the wall's).
    fn arrival_s(&self) -> f64 {
        let now = self.sim.time_s();
        match self.cfg.clock {
            Clock::Lockstep => now,
            // Right after a reset the period from 0 is not simulated yet: −DT is the same
            // lower bound (the command arrived before that period started).
            Clock::Realtime => now - crate::CONTROL_DT_S,
        }
    }

    /// Whether the period about to be simulated would run the command in force past
    /// `watchdog_s` after it arrived.
    fn command_expires(&self) -> bool {
        self.sim.time_s() + crate::CONTROL_DT_S - self.last_command_at_s > self.cfg.watchdog_s + 1e-9
    }

    /// Simulates one control period with the watchdog applied.
    fn period(&mut self) -> Result<(), PhysicsError> {
        if !self.holding && self.command_expires() {
            let q = self.sim.world().joint_state().q_rad;
            self.command = q;
            self.holding = true;
            self.stats.watchdog_trips += 1;
            tracing::warn!(
                t = self.sim.time_s(),
                "no valid command within {} s: the arm holds its position",
                self.cfg.watchdog_s
            );
        }
        #[cfg(feature = "fault-injection")]
        if self.cfg.fault_at_s.is_some_and(|t| self.sim.time_s() >= t - 1e-9) {
            self.sim.inject_fault("injected by a test");
        }
        let result = self.sim.step_control(&self.command);
        self.stats.periods += 1;
        match result {
            Ok(()) => Ok(()),
            // The command was checked on arrival; a world-side refusal is logged only.
            Err(PhysicsError::NonFiniteCommand { .. }) => Ok(()),
            Err(e) => Err(e),
        }
    }

    fn fault_event(&self, e: &PhysicsError) -> EpisodeEvent {
        EpisodeEvent {
            version: PROTOCOL_VERSION,
            episode: self.episode,
            stamp_s: self.sim.time_s(),
            outcome: Outcome::Missed,
            contact_time_s: None,
            catch_position_m: None,
            ball_speed_at_contact_mps: None,
            reason: format!("physics fault: {e}"),
        }
    }
}

struct Io {
    state: zenoh::pubsub::Publisher<'static>,
    ball: zenoh::pubsub::Publisher<'static>,
    events: zenoh::pubsub::Publisher<'static>,
}

async fn put<M: Message>(publisher: &zenoh::pubsub::Publisher<'static>, buf: &mut Vec<u8>, m: &M) {
    codec::encode_into(m, buf);
    if let Err(e) = publisher.put(buf.as_slice()).await {
        tracing::warn!("publishing {}: {e}", M::NAME);
    }
}

async fn reply_ok<M: Message>(query: &Query, m: &M) {
    let bytes = codec::encode(m);
    if let Err(e) = query
        .reply(query.key_expr().clone(), bytes)
        .encoding(ENCODING)
        .await
    {
        tracing::warn!("replying {}: {e}", M::NAME);
    }
}

async fn reply_error(query: &Query, stats: &mut ServiceStats, err: ServiceError) {
    stats.requests_refused += 1;
    tracing::warn!("refused a request on {}: {err}", query.key_expr());
    if let Err(e) = query.reply_err(codec::encode(&err)).encoding(ENCODING).await {
        tracing::warn!("replying an error: {e}");
    }
}

fn payload(query: &Query) -> Vec<u8> {
    query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default()
}

/// Publishes what the last period produced, and the end-of-episode event once.
async fn publish(node: &mut Node, io: &Io) {
    let mut obs = std::mem::take(&mut node.obs_buf);
    let mut states = std::mem::take(&mut node.state_buf);
    node.sim.drain_joint_states(&mut states);
    node.sim.drain_ball_observations(&mut obs);
    // Observations first: a controller ticks on joint states, and should have seen the
    // ball observations of the same period by then.
    for o in obs.drain(..) {
        put(&io.ball, &mut node.bytes, &o).await;
    }
    for s in states.drain(..) {
        put(&io.state, &mut node.bytes, &s).await;
    }
    node.obs_buf = obs;
    node.state_buf = states;
    if !node.event_sent
        && let Some(end) = node.sim.outcome()
    {
        let event = end.to_event(node.episode);
        tracing::info!(
            episode = node.episode,
            outcome = ?event.outcome,
            t = event.stamp_s,
            "{}",
            event.reason
        );
        put(&io.events, &mut node.bytes, &event).await;
        node.event_sent = true;
    }
}

/// One period, with fault handling and publication.
async fn advance(node: &mut Node, io: &Io) -> Result<(), PhysicsError> {
    if node.faulted {
        return Err(PhysicsError::Fault {
            time_s: node.sim.time_s(),
            reason: "the world faulted earlier in this episode; send a reset".into(),
        });
    }
    match node.period() {
        Ok(()) => {
            publish(node, io).await;
            Ok(())
        }
        Err(e) => {
            node.faulted = true;
            node.stats.faults += 1;
            tracing::error!("{e}");
            if !node.event_sent {
                let event = node.fault_event(&e);
                put(&io.events, &mut node.bytes, &event).await;
                node.event_sent = true;
            }
            Err(e)
        }
    }
}

async fn do_step(node: &mut Node, io: &Io, pending: PendingStep, late: bool) {
    let mut fault = None;
    for _ in 0..pending.request.periods {
        if let Err(e) = advance(node, io).await {
            fault = Some(e);
            break;
        }
    }
    match fault {
        Some(e) => {
            reply_error(
                &pending.query,
                &mut node.stats,
                ServiceError::new(ErrorKind::Fault, e.to_string()),
            )
            .await
        }
        None => {
            let reply = StepReply {
                version: PROTOCOL_VERSION,
                episode: node.episode,
                stamp_s: node.sim.time_s(),
                outcome: node.sim.outcome().map(|e| e.outcome),
                commands_refused: node.stats.commands_refused,
                command_late: late,
            };
            reply_ok(&pending.query, &reply).await;
        }
    }
}

/// A step that waits for a command stamped after the world's clock can never be answered
/// by its command (a command is stamped with a state the physics published, never later):
/// it is refused at once instead of holding every other step for `command_wait_s`.
fn future_stamp(node: &Node, request: &StepRequest) -> Option<ServiceError> {
    let t = request.after_command_stamp_s?;
    let now = node.sim.time_s();
    (t > now + 1e-6).then(|| {
        ServiceError::new(
            ErrorKind::BadRequest,
            format!(
                "after_command_stamp_s {t} s is ahead of the world's clock ({now} s): no command can answer it; give the stamp of the last joint state"
            ),
        )
    })
}

fn command_arrived(node: &Node, request: &StepRequest) -> bool {
    match request.after_command_stamp_s {
        None => true,
        Some(t) => node.last_command_stamp_s.is_some_and(|s| s >= t - 1e-9),
    }
}

/// Runs the physics service on `session` until `shutdown` completes; returns its counters.
///
/// Declares everything first (so a caller that awaits the liveliness token can start
/// sending at once), then serves. Only a failed declaration or a first episode that cannot
/// be built is an error; everything after that is logged and answered.
pub async fn run(
    session: &Session,
    cfg: ServiceConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<ServiceStats, StartError> {
    cfg.check()?;
    let robot = cfg.robot.clone();
    let mut node = Node::new(cfg)?;
    let publisher = |key: String| {
        let session = session.clone();
        async move {
            session
                .declare_publisher(key.clone())
                .encoding(ENCODING)
                .await
                .map_err(zenoh_err(format!("publisher {key}")))
        }
    };
    let io = Io {
        state: publisher(keys::joint_state(&robot)).await?,
        ball: publisher(keys::ball_observation(&robot)).await?,
        events: publisher(keys::sim_events(&robot)).await?,
    };
    let commands = session
        .declare_subscriber(keys::joint_command(&robot))
        .await
        .map_err(zenoh_err("subscriber right_arm/command"))?;
    let resets = session
        .declare_queryable(keys::sim_reset(&robot))
        .await
        .map_err(zenoh_err("queryable sim/reset"))?;
    let steps = session
        .declare_queryable(keys::sim_step(&robot))
        .await
        .map_err(zenoh_err("queryable sim/step"))?;
    let service = ServiceName::new("physics").map_err(|e| StartError::Zenoh {
        what: "service name".into(),
        reason: e.to_string(),
    })?;
    let token = session
        .liveliness()
        .declare_token(keys::alive(&robot, &service))
        .await
        .map_err(zenoh_err("liveliness token"))?;
    tracing::info!(
        robot = robot.as_str(),
        clock = ?node.cfg.clock,
        scenario = node.sim.scenario().name.as_str(),
        "physics service up"
    );

    let realtime = node.cfg.clock == Clock::Realtime;
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(crate::CONTROL_DT_S));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut pending: Option<PendingStep> = None;
    let far = || tokio::time::Instant::now() + Duration::from_secs(3600);
    tokio::pin!(shutdown);
    publish(&mut node, &io).await;
    loop {
        if let Some(p) = pending.take() {
            if command_arrived(&node, &p.request) {
                do_step(&mut node, &io, p, false).await;
            } else {
                pending = Some(p);
            }
        }
        let deadline = pending.as_ref().map_or_else(far, |p| p.deadline);
        let restart = node.restart_at.unwrap_or_else(far);
        tokio::select! {
            biased;
            () = &mut shutdown => break,
            sample = commands.recv_async() => match sample {
                Ok(s) => node.accept_command(&s.payload().to_bytes()),
                Err(_) => break,
            },
            query = resets.recv_async() => match query {
                Ok(q) => {
                    let answer = codec::decode::<ResetRequest>(&payload(&q))
                        .map_err(|e| ServiceError::new(ErrorKind::BadRequest, e.to_string()))
                        .and_then(|r| node.reset(&r.scenario, r.seed));
                    match answer {
                        Ok(reply) => {
                            tracing::info!(episode = reply.episode, scenario = reply.scenario.as_str(), seed = reply.seed, "reset");
                            reply_ok(&q, &reply).await;
                            publish(&mut node, &io).await;
                        }
                        Err(e) => reply_error(&q, &mut node.stats, e).await,
                    }
                }
                Err(_) => break,
            },
            query = steps.recv_async(), if pending.is_none() => match query {
                Ok(q) => {
                    if realtime {
                        let e = ServiceError::new(ErrorKind::WrongMode, "this physics service runs on the realtime clock; start it with --clock lockstep to step it");
                        reply_error(&q, &mut node.stats, e).await;
                    } else {
                        match codec::decode::<StepRequest>(&payload(&q)) {
                            Ok(request) => match future_stamp(&node, &request) {
                                Some(e) => reply_error(&q, &mut node.stats, e).await,
                                None => {
                                    let wait = Duration::from_secs_f64(node.cfg.command_wait_s.max(0.0));
                                    pending = Some(PendingStep { query: q, request, deadline: tokio::time::Instant::now() + wait });
                                }
                            },
                            Err(e) => reply_error(&q, &mut node.stats, ServiceError::new(ErrorKind::BadRequest, e.to_string())).await,
                        }
                    }
                }
                Err(_) => break,
            },
            () = tokio::time::sleep_until(deadline), if pending.is_some() => {
                if let Some(p) = pending.take() {
                    tracing::warn!("lockstep step: no command stamped ≥ {:?} s within {} s; stepping with the command in force", p.request.after_command_stamp_s, node.cfg.command_wait_s);
                    do_step(&mut node, &io, p, true).await;
                }
            },
            _ = ticker.tick(), if realtime => {
                let _ = advance(&mut node, &io).await;
                if (node.sim.outcome().is_some() || node.faulted) && node.restart_at.is_none()
                    && let Some(after) = node.cfg.auto_reset_s
                {
                    node.restart_at = Some(tokio::time::Instant::now() + Duration::from_secs_f64(after.max(0.0)));
                }
            },
            () = tokio::time::sleep_until(restart), if node.restart_at.is_some() => {
                let name = node.sim.scenario().name.clone();
                let seed = node.sim.seed().wrapping_add(1);
                match node.reset(&name, seed) {
                    Ok(r) => tracing::info!(episode = r.episode, seed, "next episode"),
                    Err(e) => { tracing::error!("automatic reset: {e}"); node.restart_at = None; }
                }
            },
        }
    }
    if let Some(p) = pending.take() {
        reply_error(
            &p.query,
            &mut node.stats,
            ServiceError::new(ErrorKind::Unavailable, "the physics service is shutting down"),
        )
        .await;
    }
    drop(token);
    tracing::info!(stats = ?node.stats, "physics service stopped");
    Ok(node.stats)
}
