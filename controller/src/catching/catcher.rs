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

use catchds_robot::{ArmVersion, BOARD_DOF, JointLimit, RobotDescription};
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
use catchds_robot::hand::{ClosedPreset, Hand};
use catchds_robot::kinematics::{ArmKinematics, JointVector};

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

/// Settings of the catcher.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CatcherConfig {
    /// Control period \[s\] (default: `0.02`, 50 Hz).
    pub dt_s: f64,
    /// Timing controller (default: the paper's gains with [`TimingLaw::Scaled`], onset
    /// feed-forward, λ ∈ [0.1, 8], horizon 2 s).
    pub timing: TimingParams,
    /// Ball state filter (default: see [`FilterConfig`]).
    pub filter: FilterConfig,
    /// Catch-point selection (default: see [`CatchConfig`]).
    pub catch: CatchConfig,
    /// Observations before a prediction is trusted (default: `6`, 60 ms at 100 Hz).
    pub min_observations: usize,
    /// Predicted path step \[s\] (default: `0.01`).
    pub path_dt_s: f64,
    /// Consecutive "not catchable" verdicts in `track` before rejecting (default: `5`).
    pub reject_ticks: usize,
    /// Consecutive "catchable" verdicts in `track` or `return` before the motion starts
    /// (default: `1`; a plan with a tilted palm waits longer, see
    /// [`Self::onset_tilt_rad`]).
    /// The first predictions, from a few noisy observations, call some balls catchable that
    /// are not; waiting for more verdicts trades catches for correct rejections.
    pub accept_ticks: usize,
    /// A plan whose palm is tilted more than this from −v̂ starts the motion only after
    /// [`Self::tilted_accept_ticks`] catchable verdicts in a row \[rad\] (default: `0.2`,
    /// 11°). A throw that the palm can face only at the edge of the planner's tilt bound
    /// ([`CatchConfig::max_tilt_rad`], 20°) is often one the palm cannot face at all on the
    /// true path: the early prediction's direction is a few degrees off. Waiting lets the
    /// prediction settle: within a few ticks it finds a catch that needs less tilt, or none.
    /// Measured with `catchds demo --trials 200 --seed 1` (judged on the thorough truth,
    /// see `catchds demo`): with `0.2` the catcher leaves 58 of 60 uncatchable throws
    /// alone and catches 72 of 140 catchable; with no such wait (`π`) 54 of 60 and 73 (seed
    /// 500: 63 / 67 and 79 against 59 / 67 and 80). It costs the wire scene catches of a
    /// falling ball (24 against 30 of 200), which is far from its target either way.
    pub onset_tilt_rad: f64,
    /// Least reach margin of the catch point ([`Catch::margin_m`]) for the first motion
    /// onset, from `track` \[m\]. The planner accepts points [`CatchConfig::min_margin_m`]
    /// (1 cm) inside the workspace, and the first verdicts, on the least data, are the ones
    /// a few millimetres of prediction error turn: a throw that grazes the workspace's edge
    /// on its true path is reached for on a prediction that puts it 1 cm inside. Re-plans in
    /// `reach` and onsets from `return` keep the planner's margin. Measured with
    /// `catchds demo --scenario throw --trials 200` (`0.01`, no extra margin, → `0.015`), seeds
    /// 1, 500 and 1000: 98 → 100, 96 → 95 and 105 → 105 catches, 58 → 58 of 60, 63 → 64 of 67
    /// and 70 → 71 of 74 uncatchable throws left alone; with `0.02` 98, 92 and 103 caught,
    /// 58, 67 and 71 left alone (default: `0.015`).
    pub onset_margin_m: f64,
    /// Catchable verdicts in a row before a plan tilted beyond [`Self::onset_tilt_rad`]
    /// starts the motion (default: `10`, 0.2 s; [`Self::accept_ticks`] if that is more).
    pub tilted_accept_ticks: usize,
    /// Consecutive failed plans in `reach` before giving up (default: `15`, 0.3 s).
    pub abort_ticks: usize,
    /// After a reach is given up (its re-plans failed [`Self::abort_ticks`] times in a row,
    /// or its plan went stale, see [`Self::stale_plan_m`]) the arm holds its pose, hand
    /// cupped, this long before it returns to rest, and plans on from there \[s\]. Why: a
    /// slope ball an obstacle turned is plannable again a few ticks later, but by then it
    /// is due sooner than the arm can get there from rest; from the held pose, near where
    /// the ball was going, it often can. Measured with the in-process harness (`Expert`),
    /// `0` (straight back to rest) → `0.6`: slope seeds 1–200 83 → 86 caught, 201–400 94 →
    /// 100, 2001–2400 173 → 189, 5001–5400 180 → 190; throw 1–200 100 → 101, 2001–2400 209
    /// → 210; wire 2001–2200 88 → 87, 2201–2400 82 → 84. `0.3` caught 187 of slope
    /// 2001–2400, `1` and `2` 189 (default: `0.6`).
    pub abort_pause_s: f64,
    /// When the hand is due to close on a kept plan (this tick's plan failed), the newest
    /// predicted ball path must pass within this distance of the catch point, or the plan
    /// is stale and the catcher goes to `return` (and re-plans from there) instead of
    /// closing on nothing \[m\]. Why: near the catch the planner fails as a rule (the time
    /// left is shorter than the arm's reaction time), so a kept plan is normal there; but a
    /// ball a slope obstacle deflected, or a wire ball that turned, goes elsewhere, and
    /// the old plan closed the hand where it no longer comes. `0` turns the check off
    /// (default: `0.2`). In-process harness (`Expert`), seeds 1–200 / 201–400, off → `0.2`:
    /// slope 78 → 83 / 88 → 94 caught, wire 93 → 95, throw 100 → 100; 0.1 caught 59 of the
    /// slope's first 200 (on-time closes whose path the floor or the workspace cut short
    /// were stopped too), 0.15–0.3 all 83, 0.4 81.
    pub stale_plan_m: f64,
    /// The ball unseen this long ends tracking (`track` → `wait`, `return` → `wait`) \[s\]
    /// (default: `0.5`).
    pub lost_s: f64,
    /// An estimate older than this is not used to re-plan; the last plan is kept \[s\]
    /// (default: `0.15`).
    pub stale_s: f64,
    /// The hand starts to close when the ball is [`Self::close_lead_m`] from the catch
    /// point at its predicted speed there, but no less than this long before the planned
    /// catch \[s\] (default: `0.04`).
    pub close_lead_s: f64,
    /// Distance the ball still has to fly when the hand starts to close \[m\] (default:
    /// `0.5`: 0.1 s for a 5 m/s throw, [`Self::close_lead_max_s`] for a ball off the
    /// slope). Measured with `catchds demo --scenario all --trials 200 --seed 1`: with a
    /// fixed 0.04 s lead, throw 49.2 %, slope 30.0 %, wire 7.5 %; with 0.35 m, 54.6 %,
    /// 60.0 %, 15.0 % (an earlier catcher). With [`Self::edge_lift_rad`], 0.35 → 0.5 m
    /// took the throw from 94 to 98 catches of 140 (seed 500: 93 → 96 of 133), slope and
    /// wire unchanged. Closing earlier gets the fingers round the ball before it rolls off
    /// the palm.
    pub close_lead_m: f64,
    /// Longest lead \[s\] (default: `0.12`; a slow ball would have the hand closed before it
    /// arrives).
    pub close_lead_max_s: f64,
    /// Grasp ρ of the cupped hand held while reaching (1 open, 0 closed; default: `0.45`):
    /// fingers half curled over the palm so the arriving ball meets palm and fingers.
    pub cup_rho: f64,
    /// Time in `hold` before checking whether the ball is still in the hand \[s\]
    /// (default: `0.3`: a ball that escaped is gone from the hand by then, and a
    /// [`Self::replan_after_reject`] retry has the rest of the episode).
    pub hold_s: f64,
    /// Joint speed of the return to rest [rad/s] (default: `1.0`).
    pub return_speed_rad_s: f64,
    /// While reaching, the hand turns about the palm normal so that the fingers point where
    /// a ball landing on the palm would roll in this time: along d = v τ + ½ g τ², v the
    /// ball's predicted velocity at the catch, g gravity (an IK finger hint, in the null
    /// space of the palm position and direction). The ball then rolls into the curled
    /// fingers instead of off the open little-finger side or the heel. `0` leaves the roll
    /// to the IK \[s\] (default: `0.15`).
    pub roll_horizon_s: f64,
    /// While reaching, the palm direction the IK is given is turned about the palm's finger
    /// axis x by `edge_lift_rad · max(0, ĝ·y)` (ĝ the unit gravity direction, y the palm's y
    /// axis, towards the little finger, both from the previous tick's command), lifting
    /// the little-finger edge when the palm slopes down towards it. The fingers curl along
    /// x, so nothing walls that edge: a ball landing on such a palm rolls off it before
    /// they close, where the roll of [`Self::roll_horizon_s`] cannot turn the fingers
    /// downhill within the wrist's limits. The ball then arrives up to that angle off the
    /// palm normal. Measured with `catchds demo --trials 200 --seed 1` (`0` → `0.3`, with
    /// a 0.35 m [`Self::close_lead_m`]):
    /// throw 72 → 94 of 140 catchable throws caught, slope 63 → 78, wire 24 → 24
    /// \[rad\] (default: `0.3`; `0` leaves the palm direction as planned).
    pub edge_lift_rad: f64,
    /// Catch points are searched first with the palm within this angle of −v̂, and only
    /// if none is found with the planner's [`CatchConfig::max_tilt_rad`]: a ball arriving
    /// along the palm normal keeps no sideways speed to roll out with \[rad\] (default:
    /// `0.05`, 3°).
    pub facing_tilt_rad: f64,
    /// IK solves the first, facing search ([`Self::facing_tilt_rad`]) may run, at most (the
    /// tilted search keeps [`CatchConfig::ik_attempts`]). A solve that ends with the palm
    /// more than the facing tilt off −v̂ moves the search on to the next candidate point,
    /// so more solves look further along the path for a point the palm can face. Before
    /// the free fit ([`Self::free_fit_factor`]) six solves caught more of the wire's slow
    /// balls than three (`catchds demo --trials 200`, seeds 1 and 500: 36 and 34 against
    /// 24 and 28); with it they catch no more (in-process harness, seeds 1–400 of each
    /// scene, `6` against `3`: wire 170 against 175, throw 217 against 216, slope 78
    /// against 78 of seeds 1–200), so the default is back to the cheaper three
    /// (default: `3`).
    pub facing_ik_attempts: usize,
    /// Whether the catcher keeps predicting in `return` (after it judged the ball not
    /// catchable, gave up a reach, or the ball left the hand) and starts a new reach from
    /// wherever the arm is once [`Self::accept_ticks`] predictions in a row find a catch.
    /// Algorithm 1 decides catchability every tick: a ball jerked by a wire or rolling off
    /// a slope may become catchable only after its motion changes, and a ball that escaped
    /// the fingers may be caught again. Measured with `catchds demo --trials 200 --seed 1`
    /// (with [`Self::hold_s`] 0.3 s): wire 2 → 15 catches, throw 64 → 64 of the catchable
    /// throws (default: `true`).
    pub replan_after_reject: bool,
    /// When the ball model's fit leaves an RMS residual of more than this many
    /// [`FilterConfig::noise_m`] (the dynamics do not explain the last observations: a
    /// ball pulled by a wire, or just deflected), the ball's state is taken from a free
    /// quadratic fit of the same window ([`BallFilter::estimate_free`]) if that fits
    /// better; not near a learned surface, whose model knows the ball there. The
    /// dynamics-aware fit of a ball jerked by a wire is centimetres off: it bends the
    /// window's path into free fall. `0` never (default: `2.0`). Measured with
    /// `catchds demo --trials 200 --seed 1`: see [`Self::floor_margin_m`].
    pub free_fit_factor: f64,
    /// How long a learned floor is kept \[s\]: a ball that turns from falling to rising in
    /// the air, away from the palm, was stopped by something the flight model does not
    /// know (the wire); predicted paths are cut where they fall below the lowest such
    /// turnaround of this long plus [`Self::floor_margin_m`], so the catch is planned
    /// where the ball will still be. `0` learns no floor (default: `2.0`).
    pub floor_memory_s: f64,
    /// How far above the floor the ball must still be at the catch \[m\]: the palm meets
    /// it while it is still falling, with its wire slack (default: `0.03`). Measured with
    /// `catchds demo --trials 200 --seed 1` against the catcher before the free fit and
    /// the floor (which ran six facing solves, [`Self::facing_ik_attempts`]): wire 36 → 94
    /// catches of 200, throw 97 → 98 of 140, slope 78 → 78. Over wire seeds 1–60
    /// (in-process harness): neither 8, the free fit only 9, the floor only 9, both 33;
    /// margin 0 / 0.06 m: 26 / 22.
    pub floor_margin_m: f64,
}

impl Default for CatcherConfig {
    fn default() -> Self {
        Self {
            dt_s: 0.02,
            timing: TimingParams {
                law: TimingLaw::Scaled,
                onset_feedforward: true,
                horizon_s: 2.0,
                ..TimingParams::default()
            },
            filter: FilterConfig::default(),
            catch: CatchConfig::default(),
            min_observations: 6,
            path_dt_s: 0.01,
            reject_ticks: 5,
            accept_ticks: 1,
            onset_tilt_rad: 0.2,
            onset_margin_m: 0.015,
            tilted_accept_ticks: 10,
            abort_ticks: 15,
            abort_pause_s: 0.6,
            stale_plan_m: 0.2,
            lost_s: 0.5,
            stale_s: 0.15,
            close_lead_s: 0.04,
            close_lead_m: 0.5,
            close_lead_max_s: 0.12,
            cup_rho: 0.45,
            hold_s: 0.3,
            return_speed_rad_s: 1.0,
            roll_horizon_s: 0.15,
            edge_lift_rad: 0.3,
            facing_tilt_rad: 0.05,
            facing_ik_attempts: 3,
            replan_after_reject: true,
            free_fit_factor: 2.0,
            floor_memory_s: 2.0,
            floor_margin_m: 0.03,
        }
    }
}

/// Why a catcher could not be built or an input was refused.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum CatcherError {
    /// A setting is out of range.
    #[error("CatcherConfig.{field} = {value}: {reason}")]
    Config {
        /// Field.
        field: &'static str,
        /// Value found.
        value: f64,
        /// What is allowed.
        reason: &'static str,
    },
    /// The DS is not 7-dimensional.
    #[error("the DS has dimension {0}; the catching state ξ = [x; o; ρ] has 7")]
    DsDimension(usize),
    /// A part could not be built.
    #[error("building the catcher: {0}")]
    Build(String),
    /// The DS has no stability certificate, so it may drive the arm away from any target.
    #[error(
        "the catching DS is not certified stable ({0}); only a certified DS drives the arm: learn one with `catchds train ds --method seds` (or, for an experiment in simulation, pass --allow-uncertified)"
    )]
    Uncertified(crate::learning::StabilityError),
    /// A ball observation was refused (the plan is not disturbed).
    #[error("ball observation refused: {0}")]
    Observation(#[from] ObservationError),
    /// A joint state was refused.
    #[error("joint state refused: {0}")]
    JointState(String),
}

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
    filter: BallFilter,
    path: Box<[PathPoint; MAX_PATH]>,
    path_len: usize,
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

fn check(field: &'static str, value: f64, ok: bool, reason: &'static str) -> Result<(), CatcherError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(CatcherError::Config { field, value, reason })
    }
}

impl CatcherConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), CatcherError> {
        check("dt_s", self.dt_s, self.dt_s > 0.0, "must be > 0 s")?;
        check("path_dt_s", self.path_dt_s, self.path_dt_s > 0.0, "must be > 0 s")?;
        let points = self.catch.max_catch_time_s / self.path_dt_s;
        check(
            "catch.max_catch_time_s / path_dt_s",
            points,
            points < (MAX_PATH - 1) as f64,
            "the path would exceed MAX_PATH points: shorten the horizon or lengthen the step",
        )?;
        check(
            "min_observations",
            self.min_observations as f64,
            self.min_observations >= 3,
            "at least 3 observations are needed to fit a velocity",
        )?;
        check(
            "accept_ticks",
            self.accept_ticks as f64,
            self.accept_ticks >= 1,
            "must be at least 1 (1 starts the motion on the first catchable verdict)",
        )?;
        check("lost_s", self.lost_s, self.lost_s > 0.0, "must be > 0 s")?;
        check("stale_s", self.stale_s, self.stale_s > 0.0, "must be > 0 s")?;
        check(
            "close_lead_s",
            self.close_lead_s,
            self.close_lead_s >= 0.0,
            "must be ≥ 0 s",
        )?;
        check(
            "close_lead_m",
            self.close_lead_m,
            self.close_lead_m >= 0.0 && self.close_lead_m.is_finite(),
            "must be a finite distance ≥ 0",
        )?;
        check(
            "close_lead_max_s",
            self.close_lead_max_s,
            self.close_lead_max_s >= self.close_lead_s && self.close_lead_max_s.is_finite(),
            "must be finite and at least close_lead_s",
        )?;
        check("hold_s", self.hold_s, self.hold_s >= 0.0, "must be ≥ 0 s")?;
        check(
            "cup_rho",
            self.cup_rho,
            (0.0..=1.0).contains(&self.cup_rho),
            "must be in [0, 1]",
        )?;
        check(
            "return_speed_rad_s",
            self.return_speed_rad_s,
            self.return_speed_rad_s > 0.0,
            "must be > 0",
        )?;
        check(
            "facing_tilt_rad",
            self.facing_tilt_rad,
            self.facing_tilt_rad > 0.0 && self.facing_tilt_rad.is_finite(),
            "must be a finite angle > 0",
        )?;
        check(
            "facing_ik_attempts",
            self.facing_ik_attempts as f64,
            self.facing_ik_attempts >= 1,
            "must be ≥ 1",
        )?;
        check(
            "onset_margin_m",
            self.onset_margin_m,
            (0.0..=0.2).contains(&self.onset_margin_m),
            "must lie within [0, 0.2] m",
        )?;
        check(
            "onset_tilt_rad",
            self.onset_tilt_rad,
            self.onset_tilt_rad >= 0.0 && !self.onset_tilt_rad.is_nan(),
            "must be an angle ≥ 0 (π or more: no wait for tilted plans)",
        )?;
        check(
            "roll_horizon_s",
            self.roll_horizon_s,
            (0.0..=1.0).contains(&self.roll_horizon_s),
            "must lie within [0, 1] s",
        )?;
        check(
            "edge_lift_rad",
            self.edge_lift_rad,
            (0.0..=MAX_EDGE_LIFT_RAD).contains(&self.edge_lift_rad),
            "must lie within [0, 0.5] rad",
        )?;
        check(
            "free_fit_factor",
            self.free_fit_factor,
            self.free_fit_factor >= 0.0,
            "must be ≥ 0 (0: never)",
        )?;
        check(
            "floor_memory_s",
            self.floor_memory_s,
            self.floor_memory_s >= 0.0,
            "must be ≥ 0 s (0: no floor)",
        )?;
        check(
            "floor_margin_m",
            self.floor_margin_m,
            (-0.1..=0.3).contains(&self.floor_margin_m),
            "must lie within [-0.1, 0.3] m",
        )?;
        check(
            "abort_pause_s",
            self.abort_pause_s,
            self.abort_pause_s >= 0.0 && self.abort_pause_s.is_finite(),
            "must be a finite time ≥ 0 s (0: straight back to rest)",
        )?;
        check(
            "stale_plan_m",
            self.stale_plan_m,
            self.stale_plan_m >= 0.0,
            "must be a finite distance ≥ 0 (0: no check)",
        )?;
        self.timing
            .validate()
            .map_err(|e| CatcherError::Build(e.to_string()))?;
        self.catch
            .validate()
            .map_err(|e| CatcherError::Build(e.to_string()))?;
        Ok(())
    }
}

impl Catcher {
    /// Builds a catcher for the iCub v2 right arm (reach model: 200k FK samples, ~65 ms).
    ///
    /// Refuses a DS whose stability certificate fails ([`CatcherError::Uncertified`]),
    /// whatever its file's `method` says: every path that commands an arm builds its catcher
    /// here. [`Catcher::new_uncertified`] is the way round it, for experiments.
    pub fn new(models: CatcherModels, cfg: CatcherConfig) -> Result<Self, CatcherError> {
        models
            .ds
            .certified()
            .map_err(|e| CatcherError::Uncertified(e.clone()))?;
        Self::new_uncertified(models, cfg)
    }

    /// As [`Catcher::new`], but runs a DS without a stability certificate (an unconstrained
    /// `gmr` model, say). For experiments in simulation only: such a DS can drive the arm
    /// anywhere, and never on the real robot.
    pub fn new_uncertified(models: CatcherModels, cfg: CatcherConfig) -> Result<Self, CatcherError> {
        cfg.validate()?;
        let kin = ArmKinematics::icub(ArmVersion::V2);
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
        let robot = RobotDescription::icub(ArmVersion::V2);
        let limits = robot.board_limits();
        let hand = Hand::icub(ClosedPreset::Real);
        let rest = kin.rest();
        let timing = TimingController::new(cfg.timing).map_err(|e| CatcherError::Build(e.to_string()))?;
        let planner = CatchPlanner::new(cfg.catch).map_err(|e| CatcherError::Build(e.to_string()))?;
        let facing = CatchPlanner::new(CatchConfig {
            max_tilt_rad: cfg.facing_tilt_rad.min(cfg.catch.max_tilt_rad),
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
            filter,
            path: Box::new([PathPoint::default(); MAX_PATH]),
            path_len: 0,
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

    fn set_phase(&mut self, phase: Phase, now_s: f64) {
        if self.phase != phase {
            self.phase = phase;
            self.phase_since_s = now_s;
            self.misses = 0;
            self.hits = 0;
        }
    }

    /// Predicts the ball path from the filtered estimate; false if there is none fresh.
    fn predict(&mut self, now_s: f64) -> bool {
        if self.filter.len() < self.cfg.min_observations {
            return false;
        }
        let Some(last) = self.filter.last_observation_s() else {
            return false;
        };
        if now_s - last > self.cfg.stale_s {
            return false;
        }
        let Some((est, rolls)) = self.estimate else {
            return false;
        };
        let n = ((self.cfg.catch.max_catch_time_s / self.cfg.path_dt_s).ceil() as usize + 1).min(MAX_PATH);
        let out = &mut self.path[..n];
        let predicted = if rolls {
            self.ball.predict_into(&est.state, self.cfg.path_dt_s, out)
        } else {
            self.ball
                .flight()
                .predict_into(&est.state, self.cfg.path_dt_s, out)
        };
        match predicted {
            Ok(()) => {
                self.path_len = n;
                self.cut_at_floor(now_s);
                true
            }
            Err(_) => false,
        }
    }

    fn plan(&mut self, now_s: f64) -> Option<Result<Catch, NotCatchable>> {
        if !self.predict(now_s) {
            return None;
        }
        let q = self.measured_q.unwrap_or(self.q_cmd);
        // Plan from where the hand is being driven (the command), which is where the
        // DS state is; at rest both agree.
        let q_from = if self.phase == Phase::Reach { self.q_cmd } else { q };
        let hand = self.kin.fk(&q_from).position_m;
        let path = &self.path[..self.path_len];
        if self.cfg.facing_tilt_rad < self.cfg.catch.max_tilt_rad
            && let Ok(c) = self
                .facing
                .plan(path, now_s, &hand, &q_from, &self.reach, &self.ik)
        {
            return Some(Ok(c));
        }
        Some(
            self.planner
                .plan(path, now_s, &hand, &q_from, &self.reach, &self.ik),
        )
    }

    fn goal_of(c: &Catch) -> Xi {
        let mut g = Xi::zeros();
        g.fixed_rows_mut::<3>(0).copy_from(&c.position_m);
        g.fixed_rows_mut::<3>(3).copy_from(&c.palm_direction);
        g[6] = 0.0;
        g
    }

    /// Motion onset: ξ from the measured palm pose, the hand cupped, the plan accepted.
    fn start_reach(&mut self, c: &Catch, now_s: f64) {
        self.rho = self.cfg.cup_rho;
        self.hand_cmd = self.hand.joints(self.rho).unwrap_or(*self.hand.open());
        let q = self.measured_q.unwrap_or(self.q_cmd);
        let pose = self.kin.fk(&q);
        let mut xi = Xi::zeros();
        xi.fixed_rows_mut::<3>(0).copy_from(&pose.position_m);
        xi.fixed_rows_mut::<3>(3).copy_from(&pose.palm_direction());
        xi[6] = 1.0;
        self.xi = xi;
        self.q_cmd = q;
        self.onset_s = now_s;
        self.pause_until_s = f64::NEG_INFINITY;
        self.timing.reset();
        self.accept_plan(c, now_s);
        self.set_phase(Phase::Reach, now_s);
    }

    fn accept_plan(&mut self, c: &Catch, now_s: f64) {
        self.goal = Self::goal_of(c);
        self.ball_v_catch = c.ball_velocity_m_s;
        self.wanted_s = (c.t_catch_s - self.onset_s).max(self.cfg.dt_s);
        self.planned_catch_s = Some(c.t_catch_s);
        self.catchable = true;
        let _ = now_s;
    }

    /// Moves ξ one period with the timing controller and maps it to joints.
    fn step_ds(&mut self, now_s: f64) {
        let elapsed = now_s - self.onset_s;
        let wanted = self.wanted_s.max(elapsed + self.cfg.dt_s);
        match self
            .timing
            .step(&self.ds, &mut self.xi, &self.goal, elapsed, wanted)
        {
            Ok(tick) => self.predicted_s = tick.predicted_s,
            Err(_) => {
                // Only non-finite goals or durations fail, which the planner never gives.
            }
        }
        self.track_xi();
    }

    fn track_xi(&mut self) {
        let p = [self.xi[0], self.xi[1], self.xi[2]];
        let o = self.lift_little_finger_edge(Vector3::new(self.xi[3], self.xi[4], self.xi[5]));
        if let Ok(mut target) = IkTarget::normalised(p, o.into()) {
            let tau = self.cfg.roll_horizon_s;
            if tau > 0.0 {
                let d = self.ball_v_catch * tau + GRAVITY_M_S2 * (0.5 * tau * tau);
                target = target.with_finger_hint(d.into()).unwrap_or(target);
            }
            let sol = self.ik.solve(&target, &self.q_cmd);
            if sol.q.iter().all(|v| v.is_finite()) {
                self.q_cmd = sol.q;
            }
        }
    }

    /// The palm direction `o` turned about the commanded palm's finger axis to lift its
    /// little-finger edge ([`CatcherConfig::edge_lift_rad`]); `o` itself when that edge is
    /// not downhill or `o` is not a direction.
    fn lift_little_finger_edge(&self, o: Vector3<f64>) -> Vector3<f64> {
        let norm = o.norm();
        if self.cfg.edge_lift_rad <= 0.0 || !(norm.is_finite() && norm > 1e-9) {
            return o;
        }
        let palm = self.ik.kinematics().fk(&self.q_cmd);
        let down = GRAVITY_M_S2.normalize();
        let towards_edge = palm.rotation.column(1).dot(&down);
        if towards_edge <= 0.0 {
            return o;
        }
        let x = nalgebra::Unit::new_normalize(palm.rotation.column(0).into_owned());
        // A positive turn about x takes z towards −y: the +y (little-finger) edge rises.
        nalgebra::Rotation3::from_axis_angle(&x, self.cfg.edge_lift_rad * towards_edge) * (o / norm)
    }

    /// Integrates the learned ρ row at the goal pose: the closing motion of Eq. 11.
    fn step_rho(&mut self) {
        let mut xi = self.goal;
        xi[6] = self.rho;
        // At least the demonstrated speed: a λ < 1 slowed the reach to meet the ball, but the
        // ball is here now.
        let lambda = self.timing.lambda().max(1.0);
        let h = self.cfg.timing.sub_dt();
        for _ in 0..self.cfg.timing.substeps {
            let v = self.ds.velocity(&xi, &self.goal);
            xi[6] += v[6] * lambda * h;
        }
        self.rho = xi[6].clamp(0.0, 1.0);
        if !self.rho.is_finite() {
            self.rho = 0.0;
        }
    }

    /// The ball estimate at `now_s` and whether the ball rolls on a surface: the
    /// dynamics-aware fit, or the free quadratic fit when the dynamics leave a residual
    /// beyond [`CatcherConfig::free_fit_factor`] noise levels, the free fit explains the
    /// window better, and no observation in the window is near a learned surface (a ball
    /// just off a slope is the surface model's business).
    fn estimate_ball(&self, now_s: f64) -> Option<(BallEstimate, bool)> {
        let (est, rolls) = self.ball.estimate(&self.filter, now_s)?;
        let k = self.cfg.free_fit_factor;
        if k > 0.0
            && !rolls
            && est.residual_rms_m > k * self.cfg.filter.noise_m
            && !self
                .filter
                .window()
                .iter()
                .any(|o| self.ball.near_surface(&o.position_m))
            && let Some(free) = self.filter.estimate_free(now_s, self.cfg.filter.window_s)
            && free.residual_rms_m < est.residual_rms_m
        {
            return Some((free, false));
        }
        Some((est, rolls))
    }

    /// Learns the floor ([`CatcherConfig::floor_memory_s`]): a ball estimated falling
    /// faster than [`FLOOR_FALL_M_S`] that turns to rising faster than [`FLOOR_RISE_M_S`]
    /// in the air, more than [`FLOOR_CLEARANCE_M`] from the palm, was stopped by something
    /// the flight model does not know (a wire); the lowest such turnaround of the last
    /// `floor_memory_s` is the floor.
    fn track_floor(&mut self, now_s: f64) {
        if self.cfg.floor_memory_s <= 0.0 {
            return;
        }
        let Some((est, false)) = self.estimate else {
            return;
        };
        let vz = est.state.velocity_m_s.z;
        if vz < -FLOOR_FALL_M_S {
            self.falling = true;
        } else if self.falling && vz > FLOOR_RISE_M_S {
            self.falling = false;
            let palm = self.kin.fk(&self.q_cmd).position_m;
            if (est.state.position_m - palm).norm() > FLOOR_CLEARANCE_M {
                let z = est.state.position_m.z;
                let lower_fresh = self
                    .floor
                    .is_some_and(|(f, t)| now_s - t < self.cfg.floor_memory_s && f <= z);
                if !lower_fresh {
                    self.floor = Some((z, now_s));
                }
            }
        }
    }

    /// The ball is gone: its observations, and whether it was falling, go with it. (A
    /// fall left over from one flight, seen turning at the start of the next, once made
    /// the launch height the floor and every throw after the first uncatchable; a robot
    /// catches throw after throw with no reset between them.) The floor itself is kept,
    /// for [`CatcherConfig::floor_memory_s`].
    fn forget_flight(&mut self) {
        self.filter.clear();
        self.falling = false;
    }

    /// Cuts the predicted path where it falls below the floor plus
    /// [`CatcherConfig::floor_margin_m`] (at least one point is kept).
    fn cut_at_floor(&mut self, now_s: f64) {
        let Some((floor, t)) = self.floor else {
            return;
        };
        if now_s - t >= self.cfg.floor_memory_s {
            return;
        }
        let lowest = floor + self.cfg.floor_margin_m;
        if let Some(i) = self.path[..self.path_len]
            .iter()
            .position(|p| p.velocity_m_s.z < 0.0 && p.position_m.z < lowest)
        {
            self.path_len = i.max(1);
        }
    }

    /// How long before the planned catch the hand starts to close.
    fn close_lead_s(&self) -> f64 {
        let speed = self.ball_v_catch.norm();
        let lead = if speed > 1e-6 {
            self.cfg.close_lead_m / speed
        } else {
            self.cfg.close_lead_max_s
        };
        lead.clamp(
            self.cfg.close_lead_s,
            self.cfg.close_lead_max_s.max(self.cfg.close_lead_s),
        )
    }

    fn move_to_rest(&mut self) {
        let max = self.cfg.return_speed_rad_s * self.cfg.dt_s;
        for i in 0..self.q_cmd.len() {
            let d = (self.rest[i] - self.q_cmd[i]).clamp(-max, max);
            self.q_cmd[i] += d;
        }
        self.hand_cmd = *self.hand.open();
        self.rho = 1.0;
    }

    /// The first tick with a measured posture after `new` or `reset`: an arm away from
    /// rest is commanded from where it is, and returns to rest from there.
    fn settle(&mut self, now_s: f64) {
        if !self.settle {
            return;
        }
        if self.phase != Phase::Wait {
            self.settle = false;
            return;
        }
        let Some(q) = self.measured_q else { return };
        self.settle = false;
        if (q - self.rest).amax() > SETTLE_RAD {
            self.q_cmd = q;
            self.set_phase(Phase::Return, now_s);
        }
    }

    fn ball_gone(&self, now_s: f64) -> bool {
        self.filter
            .last_observation_s()
            .is_none_or(|t| now_s - t > self.cfg.lost_s)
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

    /// In `return`, one more prediction ([`CatcherConfig::replan_after_reject`]); true if a
    /// new reach started.
    fn replan_from_return(&mut self, now_s: f64) -> bool {
        if !self.cfg.replan_after_reject || self.ball_gone(now_s) {
            return false;
        }
        match self.plan(now_s) {
            Some(Ok(c)) => {
                self.hits += 1;
                if !self.onset_ready(&c) {
                    return false;
                }
                self.rejected = false;
                self.start_reach(&c, now_s);
                true
            }
            Some(Err(_)) | None => {
                self.hits = 0;
                false
            }
        }
    }

    /// Whether `c`, the latest of `hits` catchable verdicts in a row, starts the
    /// motion ([`CatcherConfig::accept_ticks`], [`CatcherConfig::onset_tilt_rad`], and
    /// from `track` [`CatcherConfig::onset_margin_m`]).
    fn onset_ready(&self, c: &Catch) -> bool {
        let needed = if c.tilt_rad > self.cfg.onset_tilt_rad {
            self.cfg.tilted_accept_ticks.max(self.cfg.accept_ticks)
        } else {
            self.cfg.accept_ticks
        };
        let margin_ok = self.phase != Phase::Track || c.margin_m >= self.cfg.onset_margin_m;
        margin_ok && self.hits >= needed
    }

    fn ball_in_hand(&self, now_s: f64) -> bool {
        if self.ball_gone(now_s) {
            return false;
        }
        let palm = self.kin.fk(&self.q_cmd).position_m;
        match self.filter.estimate(now_s, &self.ball) {
            Some(e) => (e.state.position_m - palm).norm() < 0.1,
            None => false,
        }
    }

    fn tick_track(&mut self, now_s: f64) {
        if self.ball_gone(now_s) {
            self.set_phase(Phase::Wait, now_s);
            self.forget_flight();
            return;
        }
        match self.plan(now_s) {
            Some(Ok(c)) => {
                self.hits += 1;
                self.catchable = true;
                if self.onset_ready(&c) {
                    self.start_reach(&c, now_s)
                }
            }
            Some(Err(_)) => {
                self.hits = 0;
                self.catchable = false;
                self.misses += 1;
                if self.misses >= self.cfg.reject_ticks {
                    self.rejected = true;
                    self.set_phase(Phase::Return, now_s);
                }
            }
            None => {}
        }
    }

    fn tick_reach(&mut self, now_s: f64) {
        match self.plan(now_s) {
            Some(Ok(c)) => {
                self.accept_plan(&c, now_s);
                self.misses = 0;
            }
            Some(Err(_)) | None => {
                // Keep the last plan (ball lost for a moment, or a bad prediction).
                self.misses += 1;
                if self.misses >= self.cfg.abort_ticks {
                    self.give_up_reach(now_s);
                    return;
                }
            }
        }
        self.step_ds(now_s);
        self.rho = self.cfg.cup_rho;
        self.hand_cmd = self.hand.joints(self.rho).unwrap_or(*self.hand.open());
        let catch_at = self.planned_catch_s.unwrap_or(now_s);
        if now_s + self.cfg.dt_s * 0.5 >= catch_at - self.close_lead_s() {
            if self.plan_is_stale() {
                self.give_up_reach(now_s);
                return;
            }
            self.set_phase(Phase::Close, now_s);
        }
    }

    /// Ends a reach without closing: `return`, where prediction and planning go on.
    fn give_up_reach(&mut self, now_s: f64) {
        self.catchable = false;
        self.set_phase(Phase::Return, now_s);
        self.pause_until_s = now_s + self.cfg.abort_pause_s;
        self.step_toward_rest(now_s);
    }

    /// `return`'s motion: one step toward rest, unless a given-up reach still holds its
    /// pose ([`CatcherConfig::abort_pause_s`]; with 0 the step is taken at once).
    fn step_toward_rest(&mut self, now_s: f64) {
        if now_s >= self.pause_until_s {
            self.move_to_rest();
        }
    }

    /// Whether the plan kept through this tick's failed plan no longer fits the newest
    /// prediction ([`CatcherConfig::stale_plan_m`]): the last path predicted, this tick's
    /// unless the ball has been unseen longer than [`CatcherConfig::stale_s`]. With no path
    /// since the reset the plan is kept.
    fn plan_is_stale(&self) -> bool {
        let limit = self.cfg.stale_plan_m;
        if limit <= 0.0 || self.misses == 0 || self.path_len == 0 {
            return false;
        }
        let goal = Vector3::new(self.goal[0], self.goal[1], self.goal[2]);
        self.path[..self.path_len]
            .iter()
            .all(|p| (p.position_m - goal).norm() > limit)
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
