//! The catcher's settings ([`CatcherConfig`], each with its default and why) and the errors
//! it refuses with ([`CatcherError`]).

use super::*;

/// How far in time from a faced plan's catch [`CatcherConfig::keep_faced_tilt_rad`] looks
/// \[s\].
pub const KEEP_WINDOW_S: f64 = 0.05;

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
    /// Once a reach follows a plan from the facing search, each re-plan first looks for a
    /// catch within this angle of −v̂ within [`KEEP_WINDOW_S`] of the plan's catch time,
    /// the nearest in time first, before the facing and the tilted searches: the reach
    /// keeps to a catch the palm faces while it stays faceable, instead of moving to a
    /// more tilted one nearer the hand. Not while the catcher knows a floor (the wire's
    /// rope moves the ball away from an earlier plan). 0 turns it off \[rad\]
    /// (default: `0.0`; `controller/CATCHER.md` has the counts).
    pub keep_faced_tilt_rad: f64,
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
            keep_faced_tilt_rad: 0.0,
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
            "keep_faced_tilt_rad",
            self.keep_faced_tilt_rad,
            self.keep_faced_tilt_rad >= 0.0 && self.keep_faced_tilt_rad.is_finite(),
            "must be a finite angle ≥ 0",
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
