//! The catcher: Algorithm 1 of Kim, Gribovskaya & Billard (2010) as a pure state machine
//! ticked at 50 Hz.
//!
//! Every tick, from the ball observations and joint states it has been given:
//! 1. **predict**: the [`BallFilter`] estimate (latency-compensated, extrapolated to now)
//!    integrated forward by the learned ball model (Eq. 10) over the planning horizon; a
//!    ball rolling on a learned surface ([`SurfaceBall`], [`CatcherModels::surfaces`]) is
//!    predicted to roll to the surface's edge and fall from there. A ball the flight
//!    dynamics do not explain (more than [`CatcherConfig::free_fit_factor`] noise levels of
//!    residual, away from the surfaces: a ball jerked by a wire) is estimated by a free
//!    quadratic fit instead, and a path is cut where it falls below the floor the ball
//!    has been seen to turn round at in the air ([`CatcherConfig::floor_memory_s`]);
//! 2. **plan**: the [`CatchPlanner`] picks the catch point ξᵍ = [x; o; ρ = 0] and its time,
//!    so T (the wanted duration from the motion's onset) is re-estimated every tick as the
//!    prediction improves;
//! 3. **move**: the timing controller (Eq. 5–6, [`TimingLaw::Scaled`] with the onset
//!    feed-forward by default, catchds's extension; the paper's law is a setting away)
//!    scales the SEDS DS ξ̇ = λ f(ξ − ξᵍ + ξ*) so that ξ reaches ξᵍ at T;
//! 4. **IK**: damped least squares from the last solution to the DS's palm position and
//!    direction;
//! 5. **hand**: Eq. 11 maps ρ to the 9 finger joints;
//! 6. the 16-joint command, clamped into the board limits; a non-finite value (which
//!    nothing above should produce) keeps the last command instead.
//!
//! # Phases ([`Phase`])
//! - A new or reset catcher starts in `wait` at rest; if the first posture it is given is
//!   more than [`SETTLE_RAD`] from rest, it starts in `return` from that posture instead.
//! - `wait`: no recent ball. → `track` when the filter has
//!   [`CatcherConfig::min_observations`] observations.
//! - `track`: predicting and planning from rest. [`CatcherConfig::accept_ticks`]
//!   consecutive catches (or [`CatcherConfig::tilted_accept_ticks`] when the plan's palm
//!   is tilted beyond [`CatcherConfig::onset_tilt_rad`]), the last with its catch point at
//!   least [`CatcherConfig::onset_margin_m`] inside the workspace → `reach` (motion onset: ξ starts
//!   at the measured palm pose with ρ = 1). [`CatcherConfig::reject_ticks`] consecutive
//!   "not catchable" verdicts → `return`, and the episode counts as a rejection (the paper:
//!   "if the object is not catchable, the robot does not move").
//! - Planning looks first for a catch point where the palm can face the ball within
//!   [`CatcherConfig::facing_tilt_rad`] (3°), with up to
//!   [`CatcherConfig::facing_ik_attempts`] IK solves, and only then allows the planner's
//!   tilt (20°): a ball arriving off the palm normal keeps its sideways speed and rolls out.
//! - `reach`: the timed DS toward ξᵍ; the IK turns the hand about the palm normal so the
//!   fingers point where the ball would roll after landing
//!   ([`CatcherConfig::roll_horizon_s`]), and turns it about the finger axis to lift the
//!   little-finger edge where gravity would roll the ball off it
//!   ([`CatcherConfig::edge_lift_rad`]). A tick whose plan fails (the ball lost for a moment,
//!   or a bad prediction) keeps the last plan; [`CatcherConfig::abort_ticks`] failures in a
//!   row → `return`, and so does a kept plan the newest prediction no longer passes near
//!   when the hand is due to close ([`CatcherConfig::stale_plan_m`]); a reach given up
//!   either way holds its pose for [`CatcherConfig::abort_pause_s`] before the arm
//!   returns, so a re-plan can start from near the ball. While reaching the
//!   hand is held cupped at [`CatcherConfig::cup_rho`] (see below).
//! - `close`: when the ball is [`CatcherConfig::close_lead_m`] from the catch point (at
//!   its predicted speed; between [`CatcherConfig::close_lead_s`] and
//!   [`CatcherConfig::close_lead_max_s`] before the planned catch), the hand
//!   follows the learned ρ: the DS's ρ row is integrated on from the cup's ρ at the goal's
//!   position and direction, at max(λ, 1) (at least the demonstrated closing speed).
//! - `hold`: the catch pose and the closed hand, for [`CatcherConfig::hold_s`]; then
//!   `return` unless the ball is still in the hand (its estimate within 10 cm of the palm).
//! - `return`: joints move to the rest posture at [`CatcherConfig::return_speed_rad_s`],
//!   hand open; → `wait` once the ball is gone for [`CatcherConfig::lost_s`]. Prediction
//!   and planning go on ([`CatcherConfig::replan_after_reject`]): `accept_ticks` catches in
//!   a row → `reach` again, from the arm's current pose (the episode then no longer counts
//!   as a rejection).
//!
//! # Deviation from the paper
//! The paper's DS state includes ρ and closes the hand as ξ converges. With the timing
//! controller the hand would then be (nearly) closed when the ball arrives and would knock
//! it away, and an open hand is too slow to close around a ball that bounces off the palm
//! (the iCub's fingers move at about 80°/s), so the fingers are cupped from the motion's
//! onset and follow the learned ρ from `close_lead_m` before the catch.
//!
//! # Allocation
//! [`Catcher::tick`] allocates nothing: the path buffer, the planner's scratch and the
//! filter's window are sized at construction.

use catchds_robot::{BOARD_DOF, JointLimit, Robot};
use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::messages::{BallObservation, CatchPlan, JointState, Phase, XI_DIM};
use nalgebra::{SVector, Vector3};

use crate::arm::{IkConfig, IkSolver, IkTarget};
use crate::arm::{ReachConfig, ReachModel};
use crate::catching::{Catch, CatchConfig, CatchPlanner, NotCatchable};
use crate::object::{
    BallDynamics, BallEstimate, BallFilter, BallModel, FilterConfig, GRAVITY_M_S2, Observation,
    ObservationError, PathPoint, SurfaceBall, Surfaces,
};
use crate::timing::{TimedDs, TimingController, TimingLaw, TimingParams};
use catchds_robot::hand::Hand;
use catchds_robot::kinematics::{ArmKinematics, JointVector};

mod config;
mod motion;
mod phases;
mod prediction;

pub use config::{CatcherConfig, CatcherError, KEEP_WINDOW_S};

/// The catching state ξ = [x; o; ρ].
pub type Xi = SVector<f64, XI_DIM>;

/// Largest [`CatcherConfig::edge_lift_rad`] \[rad\] (29°, beyond the planner's 20° tilt).
pub const MAX_EDGE_LIFT_RAD: f64 = 0.5;

/// A ball estimated falling faster than this \[m/s\] and then rising faster than
/// [`FLOOR_RISE_M_S`] turned around (see [`CatcherConfig::floor_memory_s`]).
pub const FLOOR_FALL_M_S: f64 = 0.3;
/// See [`FLOOR_FALL_M_S`] \[m/s\].
pub const FLOOR_RISE_M_S: f64 = 0.1;
/// A turnaround this close to the palm (ball centre to palm centre) may be the hand's
/// doing and teaches no floor \[m\].
pub const FLOOR_CLEARANCE_M: f64 = 0.06;

/// Longest predicted path \[points\].
pub const MAX_PATH: usize = 256;

/// After [`Catcher::new`] or [`Catcher::reset`], a measured arm further than this from rest
/// on any joint returns to rest from where it is \[rad\] (nearer, it is commanded at rest).
pub const SETTLE_RAD: f64 = 1e-3;

/// The models a catcher runs.
#[derive(Debug, Clone)]
pub struct CatcherModels {
    /// The SEDS DS of ξ = [x; o; ρ], as a timed model.
    pub ds: TimedDs<XI_DIM>,
    /// The learned ball model (Eq. 10).
    pub ball: BallModel,
    /// The learned surfaces the ball can roll on ([`Surfaces::none`] where it only flies).
    pub surfaces: Surfaces,
}

/// One tick's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutput {
    /// The 16-joint position command, board order, inside the limits \[rad\].
    pub command: [f64; BOARD_DOF],
    /// Phase after the tick.
    pub phase: Phase,
    /// Whether the latest plan found a catch.
    pub catchable: bool,
    /// Target ξᵍ of the latest plan (zeros before the first).
    pub target: [f64; XI_DIM],
    /// Wanted duration T from onset \[s\] (0 before reach).
    pub duration_s: f64,
    /// Predicted duration T̂ at the current λ \[s\] (0 before reach).
    pub predicted_s: f64,
    /// λ.
    pub lambda: f64,
    /// Planned catch time \[s\] (on the caller's clock), once a catch is planned.
    pub planned_catch_s: Option<f64>,
    /// Whether this episode was rejected as not catchable.
    pub rejected: bool,
}

impl TickOutput {
    /// The `catch/plan` message of this tick.
    pub fn plan(&self, stamp_s: f64) -> CatchPlan {
        CatchPlan {
            version: PROTOCOL_VERSION,
            stamp_s,
            catchable: self.catchable,
            target: self.target,
            duration_s: self.duration_s,
            predicted_s: self.predicted_s,
            lambda: self.lambda,
            phase: self.phase,
        }
    }
}

/// Algorithm 1 (see the module docs).
#[derive(Debug, Clone)]
pub struct Catcher {
    cfg: CatcherConfig,
    ds: TimedDs<XI_DIM>,
    ball: SurfaceBall,
    kin: ArmKinematics,
    ik: IkSolver,
    reach: ReachModel,
    hand: Hand,
    limits: [JointLimit; BOARD_DOF],
    rest: JointVector,
    timing: TimingController,
    planner: CatchPlanner,
    /// The same planner with the palm tilt bound [`CatcherConfig::facing_tilt_rad`].
    facing: CatchPlanner,
    /// And with [`CatcherConfig::keep_faced_tilt_rad`], near a faced plan's time.
    keep: CatchPlanner,
    /// The plan in force came from the facing search, or kept to one.
    faced: bool,
    /// The last plan found came from the facing search, or kept to one.
    planned_faced: bool,
    filter: BallFilter,
    path: Box<[PathPoint; MAX_PATH]>,
    path_len: usize,
    /// The ball's true path, given for the upper-bound diagnostic in place of the
    /// prediction ([`Catcher::set_true_path`]).
    true_path: Option<std::sync::Arc<[PathPoint]>>,
    // State.
    phase: Phase,
    measured_q: Option<JointVector>,
    /// The first tick with a measured posture is still to come (after `new` or `reset`).
    settle: bool,
    q_cmd: JointVector,
    hand_cmd: [f64; 9],
    command: [f64; BOARD_DOF],
    xi: Xi,
    goal: Xi,
    onset_s: f64,
    /// A given-up reach holds its pose in `return` until then ([`CatcherConfig::abort_pause_s`]).
    pause_until_s: f64,
    wanted_s: f64,
    predicted_s: f64,
    planned_catch_s: Option<f64>,
    /// The ball's predicted velocity at the planned catch \[m/s\].
    ball_v_catch: Vector3<f64>,
    catchable: bool,
    misses: usize,
    /// Consecutive "catchable" verdicts in `track`.
    hits: usize,
    phase_since_s: f64,
    rho: f64,
    rejected: bool,
    observations_seen: u64,
    now_s: f64,
    /// This tick's ball estimate and whether the ball rolls ([`Catcher::estimate_ball`]).
    estimate: Option<(BallEstimate, bool)>,
    /// The floor: the lowest recent turnaround in the air (z \[m\], time \[s\]).
    floor: Option<(f64, f64)>,
    /// Whether the ball has been falling since the last turnaround.
    falling: bool,
}

impl Catcher {
    /// Builds a catcher for `robot`'s right arm (reach model: 200k FK samples, ~65 ms).
    ///
    /// Refuses a DS whose stability certificate fails ([`CatcherError::Uncertified`]),
    /// whatever its file's `method` says: every path that commands an arm builds its catcher
    /// here. [`Catcher::new_uncertified`] is the way round it, for experiments.
    pub fn new(robot: &Robot, models: CatcherModels, cfg: CatcherConfig) -> Result<Self, CatcherError> {
        models
            .ds
            .certified()
            .map_err(|e| CatcherError::Uncertified(e.clone()))?;
        Self::new_uncertified(robot, models, cfg)
    }

    /// As [`Catcher::new`], but runs a DS without a stability certificate (an unconstrained
    /// `gmr` model, say). For experiments in simulation only: such a DS can drive the arm
    /// anywhere, and never on the real robot.
    pub fn new_uncertified(
        robot: &Robot,
        models: CatcherModels,
        cfg: CatcherConfig,
    ) -> Result<Self, CatcherError> {
        cfg.validate()?;
        let kin = robot.kinematics().clone();
        let reach = ReachModel::build(&kin, &ReachConfig::default())
            .map_err(|e| CatcherError::Build(e.to_string()))?;
        // The tracking solver: warm-started from the last command, no restarts. A restart
        // could jump to another posture (a discontinuous command), and a target the DS puts
        // just out of reach would cost ~1 ms of restarts every tick; the best warm-started
        // attempt is the command instead. (The planner verifies catch points with its own
        // solver.)
        let tracking = IkConfig {
            max_restarts: 0,
            ..IkConfig::default()
        };
        let ik = IkSolver::new(kin.clone(), tracking).map_err(|e| CatcherError::Build(e.to_string()))?;
        let limits = *robot.board_limits();
        let hand = robot.hand().clone();
        let rest = kin.rest();
        let timing = TimingController::new(cfg.timing).map_err(|e| CatcherError::Build(e.to_string()))?;
        let planner = CatchPlanner::new(cfg.catch).map_err(|e| CatcherError::Build(e.to_string()))?;
        let facing = CatchPlanner::new(CatchConfig {
            max_tilt_rad: cfg.facing_tilt_rad.min(cfg.catch.max_tilt_rad),
            ik_attempts: cfg.facing_ik_attempts,
            ..cfg.catch
        })
        .map_err(|e| CatcherError::Build(e.to_string()))?;
        let keep_tilt = if cfg.keep_faced_tilt_rad > 0.0 {
            cfg.keep_faced_tilt_rad
        } else {
            cfg.facing_tilt_rad
        };
        let keep = CatchPlanner::new(CatchConfig {
            max_tilt_rad: keep_tilt.min(cfg.catch.max_tilt_rad),
            ik_attempts: cfg.facing_ik_attempts,
            ..cfg.catch
        })
        .map_err(|e| CatcherError::Build(e.to_string()))?;
        let filter = BallFilter::new(cfg.filter).map_err(|e| CatcherError::Build(e.to_string()))?;
        let hand_cmd = *hand.open();
        let command = catchds_robot::kinematics::board_vector(&rest, &hand_cmd);
        Ok(Self {
            cfg,
            ds: models.ds,
            ball: SurfaceBall::new(models.ball, models.surfaces),
            kin,
            ik,
            reach,
            hand,
            limits,
            rest,
            timing,
            planner,
            facing,
            keep,
            faced: false,
            planned_faced: false,
            filter,
            path: Box::new([PathPoint::default(); MAX_PATH]),
            path_len: 0,
            true_path: None,
            phase: Phase::Wait,
            measured_q: None,
            settle: true,
            q_cmd: rest,
            hand_cmd,
            command,
            xi: Xi::zeros(),
            goal: Xi::zeros(),
            onset_s: 0.0,
            pause_until_s: f64::NEG_INFINITY,
            wanted_s: 0.0,
            predicted_s: 0.0,
            planned_catch_s: None,
            ball_v_catch: Vector3::zeros(),
            catchable: false,
            misses: 0,
            hits: 0,
            phase_since_s: 0.0,
            rho: 1.0,
            rejected: false,
            observations_seen: 0,
            now_s: f64::NEG_INFINITY,
            estimate: None,
            floor: None,
            falling: false,
        })
    }

    /// The settings.
    pub fn config(&self) -> &CatcherConfig {
        &self.cfg
    }

    /// The reach model (shared with whoever judges catchability from outside).
    pub fn reach(&self) -> &ReachModel {
        &self.reach
    }

    /// The IK solver.
    pub fn ik(&self) -> &IkSolver {
        &self.ik
    }

    /// The rest posture (10 chain joints).
    pub fn rest(&self) -> &JointVector {
        &self.rest
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The last path predicted (empty before the first prediction).
    pub fn predicted_path(&self) -> &[PathPoint] {
        &self.path[..self.path_len]
    }

    /// An upper-bound diagnostic, not for a robot: plans on `path` (the ball's true states,
    /// time-ordered, at most 20 ms apart) instead of the prediction, interpolated at
    /// [`CatcherConfig::path_dt_s`] from each tick on, while the filter still needs its
    /// [`CatcherConfig::min_observations`] fresh observations before the first plan. `None`
    /// goes back to the prediction, as [`Catcher::reset`] does. `catch_trace --bound true-path` uses it
    /// (`controller/CATCHER.md`).
    pub fn set_true_path(&mut self, path: Option<std::sync::Arc<[PathPoint]>>) {
        self.true_path = path;
    }

    /// Back to `wait` at rest with no ball history: a new episode. As after [`Catcher::new`],
    /// the first tick that has a measured posture ([`Catcher::observe_joints`]) starts from
    /// it: an arm more than [`SETTLE_RAD`] from rest on any joint goes back to rest in
    /// `return`, at [`CatcherConfig::return_speed_rad_s`], instead of being commanded there in
    /// one step (a robot that was not reset with the catcher, or a catcher started beside a
    /// robot that is not at rest).
    pub fn reset(&mut self) {
        self.filter.clear();
        self.timing.reset();
        self.phase = Phase::Wait;
        self.measured_q = None;
        self.settle = true;
        self.q_cmd = self.rest;
        self.hand_cmd = *self.hand.open();
        self.command = catchds_robot::kinematics::board_vector(&self.rest, &self.hand_cmd);
        self.path_len = 0;
        self.planned_catch_s = None;
        self.faced = false;
        self.planned_faced = false;
        self.true_path = None;
        self.catchable = false;
        self.misses = 0;
        self.hits = 0;
        self.wanted_s = 0.0;
        self.predicted_s = 0.0;
        self.goal = Xi::zeros();
        self.rho = 1.0;
        self.rejected = false;
        self.observations_seen = 0;
        self.now_s = f64::NEG_INFINITY;
        self.estimate = None;
        self.floor = None;
        self.falling = false;
        self.pause_until_s = f64::NEG_INFINITY;
    }

    /// Gives the catcher a ball observation. NaN, out-of-order and stale observations are
    /// refused with a typed error and change nothing.
    pub fn observe_ball(&mut self, obs: &BallObservation, now_s: f64) -> Result<(), CatcherError> {
        let o = Observation {
            t_s: obs.stamp_s,
            position_m: Vector3::from(obs.position_m),
        };
        self.filter.push(o, now_s)?;
        self.observations_seen += 1;
        Ok(())
    }

    /// The stamp of the newest ball observation it holds \[s\], if any: one stamped at or
    /// before it is refused as out of order by [`Catcher::observe_ball`].
    pub fn last_observation_s(&self) -> Option<f64> {
        self.filter.last_observation_s()
    }

    /// Gives the catcher the measured joint state (16 board joints).
    pub fn observe_joints(&mut self, js: &JointState) -> Result<(), CatcherError> {
        if js.q.len() != BOARD_DOF || js.q.iter().any(|v| !v.is_finite()) {
            return Err(CatcherError::JointState(format!(
                "{} positions, all finite, are needed; got {} (finite: {})",
                BOARD_DOF,
                js.q.len(),
                js.q.iter().all(|v| v.is_finite())
            )));
        }
        self.measured_q = Some(catchds_robot::kinematics::with_arm(&self.rest, &js.q));
        Ok(())
    }

    /// One 50 Hz tick at time `now_s` (the clock of the observations' stamps).
    pub fn tick(&mut self, now_s: f64) -> TickOutput {
        let now_s = if now_s.is_finite() { now_s } else { self.now_s };
        self.now_s = now_s;
        self.settle(now_s);
        // One estimate a tick, for the floor and the prediction.
        self.estimate = if self.ball_gone(now_s) {
            None
        } else {
            self.estimate_ball(now_s)
        };
        self.track_floor(now_s);
        match self.phase {
            Phase::Wait => {
                if self.filter.len() >= self.cfg.min_observations && !self.ball_gone(now_s) {
                    self.set_phase(Phase::Track, now_s);
                }
                if self.phase == Phase::Track {
                    self.tick_track(now_s);
                }
            }
            Phase::Track => self.tick_track(now_s),
            Phase::Reach => self.tick_reach(now_s),
            Phase::Close => {
                self.step_rho();
                self.hand_cmd = self.hand.joints(self.rho).unwrap_or(*self.hand.closed());
                if self.rho <= 0.02 || now_s - self.phase_since_s > 1.0 {
                    self.set_phase(Phase::Hold, now_s);
                }
            }
            Phase::Hold => {
                self.hand_cmd = self
                    .hand
                    .joints(self.rho.min(0.02))
                    .unwrap_or(*self.hand.closed());
                if now_s - self.phase_since_s > self.cfg.hold_s && !self.ball_in_hand(now_s) {
                    self.set_phase(Phase::Return, now_s);
                }
            }
            Phase::Return => {
                if self.replan_from_return(now_s) {
                    return self.emit();
                }
                self.step_toward_rest(now_s);
                if self.ball_gone(now_s) && (self.q_cmd - self.rest).amax() < 1e-6 {
                    self.set_phase(Phase::Wait, now_s);
                    self.forget_flight();
                }
            }
        }
        self.emit()
    }

    fn emit(&mut self) -> TickOutput {
        let candidate = catchds_robot::kinematics::board_vector(&self.q_cmd, &self.hand_cmd);
        if candidate.iter().all(|v| v.is_finite()) {
            for i in 0..BOARD_DOF {
                self.command[i] = self.limits[i].clamp(candidate[i]);
            }
        }
        let in_motion = matches!(self.phase, Phase::Reach | Phase::Close | Phase::Hold);
        TickOutput {
            command: self.command,
            phase: self.phase,
            catchable: self.catchable,
            target: self.goal.into(),
            duration_s: if in_motion { self.wanted_s } else { 0.0 },
            predicted_s: if in_motion { self.predicted_s } else { 0.0 },
            lambda: self.timing.lambda(),
            planned_catch_s: self.planned_catch_s,
            rejected: self.rejected,
        }
    }

    /// Ball observations accepted since the last reset.
    pub fn observations_seen(&self) -> u64 {
        self.observations_seen
    }

    /// Where the DS state ξ is (meaningful in `reach`).
    pub fn xi(&self) -> &Xi {
        &self.xi
    }

    /// The model the DS is integrated with.
    pub fn ds(&self) -> &TimedDs<XI_DIM> {
        &self.ds
    }

    /// The learned flight model.
    pub fn ball_model(&self) -> &BallModel {
        self.ball.flight()
    }

    /// FK of the commanded arm: where the palm is being driven.
    pub fn commanded_palm(&self) -> Vector3<f64> {
        self.kin.fk(&self.q_cmd).position_m
    }
}
