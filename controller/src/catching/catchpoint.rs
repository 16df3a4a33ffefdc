//! The catch point (Sec. III-B of Kim, Gribovskaya & Billard 2010):
//! where and when the predicted ball path meets the arm's workspace at a time the arm can
//! make, chosen to minimise hand motion, with the palm facing the incoming ball. Its time
//! to go is the wanted duration T of the timing controller; the catcher sets ρ = 0 (closed)
//! at the target.
//!
//! # Catchability
//! A point `path[i]` (ball centre at time tᵢ) is a **candidate** when
//! 1. it is ahead: T = tᵢ − now ≤ [`CatchConfig::max_catch_time_s`];
//! 2. it is in reach: the [`ReachModel`] margin there is ≥ [`CatchConfig::min_margin_m`];
//! 3. the arm can make it: T ≥ t_react + ‖pᵢ − x_hand‖ / v_max
//!    ([`CatchConfig::reaction_time_s`], [`CatchConfig::max_hand_speed_m_s`]), a bound on
//!    how fast the palm can travel that far from where it is now.
//!
//! # Choice
//! Candidates are ranked by the hand motion they need, ‖pᵢ − x_hand‖, less a small bonus
//! for a larger reach margin (`margin_weight · min(margin, 5 cm)`). The best is refined
//! along its two path segments (the point of the polyline nearest the hand, if it is a
//! candidate too). Then, in rank order:
//! - **Palm direction.** Wanted: o = −v̂, the palm normal against the ball's predicted
//!   velocity. If the reach model has no sampled palm direction within its tolerance of o
//!   near the point, o may be tilted by at most [`CatchConfig::max_tilt_rad`] toward the
//!   closest sampled direction (a ball arriving up to that angle off the palm normal still
//!   lands in the palm); beyond that the candidate is skipped. At most
//!   [`CatchConfig::direction_checks`] candidates are examined.
//! - **IK.** Damped least squares ([`CatchConfig::ik`], no restarts) from the reach
//!   model's sample for that point and direction (a configuration within a voxel of it).
//!   The first candidate whose solution is reachable is the catch. When the solve misses
//!   the wanted direction but the direction it reached is within `max_tilt_rad` of −v̂, the
//!   solution is accepted with that direction if it holds the position within
//!   [`CatchConfig::ik_position_tolerance_m`], else solved once more for that direction
//!   from there. At most [`CatchConfig::ik_attempts`] solves are run in all.
//!
//! When nothing qualifies, [`NotCatchable`] says why: never in reach, in reach only before
//! the arm can get there (too soon) or only after the horizon (too late), no workable palm
//! direction, or IK failure.
//!
//! # Cost
//! One reach margin per path point (~50 ns), a sort of the candidates, then a few direction
//! checks (~1.5 µs each) and at most `ik_attempts` IK solves of at most 25 iterations
//! (~1.5–2 µs each; a reachable target takes 2–4 from the seed). [`CatchPlanner`] keeps its
//! own planning solver and its candidate buffer between calls: after the first call no
//! allocation, unless a path longer than every earlier one arrives.
//!
//! ```
//! use catchds_controller::object::PathPoint;
//! use catchds_controller::catching::{CatchConfig, CatchPlanner};
//! use catchds_controller::arm::{IkConfig, IkSolver};
//! use catchds_robot::kinematics::ArmKinematics;
//! use catchds_controller::arm::{ReachConfig, ReachModel};
//! use catchds_robot::ArmVersion;
//! use nalgebra::vector;
//! let kin = ArmKinematics::icub(ArmVersion::V2);
//! let reach = ReachModel::build(&kin, &ReachConfig { samples: 20_000, ..Default::default() }).unwrap();
//! let ik = IkSolver::new(kin.clone(), IkConfig::default()).unwrap();
//! // A ball flying backwards (+x) through the space in front of the right shoulder.
//! let path: Vec<PathPoint> = (0..100)
//!     .map(|i| {
//!         let t = 0.01 * i as f64;
//!         PathPoint { t_s: t, position_m: vector![-1.2 + 2.0 * t, 0.2, 0.05], velocity_m_s: vector![2.0, 0.0, 0.0] }
//!     })
//!     .collect();
//! let q = kin.rest();
//! let hand = kin.fk(&q).position_m;
//! let mut planner = CatchPlanner::new(CatchConfig::default()).unwrap();
//! let c = planner.plan(&path, 0.0, &hand, &q, &reach, &ik).unwrap();
//! assert!(c.duration_s > 0.1 && (c.position_m.y - 0.2).abs() < 1e-9);
//! assert!(c.palm_direction.dot(&vector![-1.0, 0.0, 0.0]) > 0.9); // facing the ball
//! ```

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::arm::ReachModel;
use crate::arm::{IkConfig, IkError, IkSolution, IkSolver, IkTarget};
use crate::object::PathPoint;
use catchds_robot::kinematics::ArmKinematics;
use catchds_robot::kinematics::JointVector;

/// Margins above this earn no further bonus in the ranking \[m\].
const MARGIN_CAP_M: f64 = 0.05;
/// Below this speed the ball has no direction; the palm keeps its current one \[m/s\].
const MIN_SPEED_M_S: f64 = 0.05;

/// Catch-point settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CatchConfig {
    /// Time before the hand starts to move \[s\] (default: `0.1`).
    pub reaction_time_s: f64,
    /// Average palm speed the arm can sustain toward a catch point \[m/s\] (default: `1.5`).
    pub max_hand_speed_m_s: f64,
    /// Least reach margin of a catch point \[m\] (default: `0.01`, half a voxel of the
    /// reach model inside its boundary).
    pub min_margin_m: f64,
    /// Weight of the reach margin against hand motion in the ranking (default: `0.1`).
    pub margin_weight: f64,
    /// Largest tilt of the palm away from −v̂ \[rad\] (default: `0.35`, 20°).
    pub max_tilt_rad: f64,
    /// Latest catch, counted from now \[s\] (default: `1.5`).
    pub max_catch_time_s: f64,
    /// Candidates whose palm direction is examined, at most (default: `24`).
    pub direction_checks: usize,
    /// IK solves, at most (default: `3`).
    pub ik_attempts: usize,
    /// Position error of an IK solution accepted with a tilted palm \[m\] (default: `0.01`:
    /// the ball still lands in the palm; solves at the workspace's edge often stall a few
    /// millimetres short).
    pub ik_position_tolerance_m: f64,
    /// The palm centre is put this far behind the ball centre, along the palm direction
    /// (default: `0`: the palm centre on the ball's path; the ball radius puts the palm
    /// surface there instead) \[m\].
    pub palm_offset_m: f64,
    /// The planner's own IK solver (default: [`CatchConfig::planning_ik`]).
    pub ik: IkConfig,
}

impl Default for CatchConfig {
    fn default() -> Self {
        Self {
            reaction_time_s: 0.1,
            max_hand_speed_m_s: 1.5,
            min_margin_m: 0.01,
            margin_weight: 0.1,
            max_tilt_rad: 0.35,
            max_catch_time_s: 1.5,
            direction_checks: 24,
            ik_attempts: 3,
            ik_position_tolerance_m: 0.01,
            palm_offset_m: 0.0,
            ik: Self::planning_ik(),
        }
    }
}

/// A bad [`CatchConfig`].
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum CatchConfigError {
    /// A field out of range.
    #[error("CatchConfig.{field} = {value}: {reason}")]
    Field {
        /// Field.
        field: &'static str,
        /// Value found.
        value: f64,
        /// What is allowed.
        reason: &'static str,
    },
    /// The IK settings.
    #[error("CatchConfig.ik: {0}")]
    Ik(#[from] IkError),
}

impl CatchConfig {
    /// The IK settings for planning: the defaults without restarts, at most 25 iterations.
    /// Every solve starts from the reach model's sample for the point, which converges in
    /// 2–4 iterations when the target is reachable; restarts from random postures do not
    /// help there and made a failing solve cost 150–300 iterations (~0.5–1 ms).
    pub fn planning_ik() -> IkConfig {
        IkConfig {
            max_iterations: 25,
            max_restarts: 0,
            restart_pool: 0,
            stall_iterations: 6,
            ..IkConfig::default()
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), CatchConfigError> {
        let bad = |field, value, reason| Err(CatchConfigError::Field { field, value, reason });
        for (field, v) in [
            ("reaction_time_s", self.reaction_time_s),
            ("margin_weight", self.margin_weight),
            ("max_tilt_rad", self.max_tilt_rad),
            ("ik_position_tolerance_m", self.ik_position_tolerance_m),
            ("palm_offset_m", self.palm_offset_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v, "must be a finite number ≥ 0");
            }
        }
        for (field, v) in [
            ("max_hand_speed_m_s", self.max_hand_speed_m_s),
            ("max_catch_time_s", self.max_catch_time_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, "must be a finite number > 0");
            }
        }
        if !self.min_margin_m.is_finite() {
            return bad("min_margin_m", self.min_margin_m, "must be finite");
        }
        if self.direction_checks == 0 {
            return bad("direction_checks", 0.0, "must be ≥ 1");
        }
        if self.ik_attempts == 0 {
            return bad("ik_attempts", 0.0, "must be ≥ 1");
        }
        self.ik.validate()?;
        Ok(())
    }
}

/// A planned catch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Catch {
    /// When the ball reaches the catch point \[s\].
    pub t_catch_s: f64,
    /// T = t_catch − now: the wanted duration for the timing controller \[s\].
    pub duration_s: f64,
    /// Palm target \[m\], root frame (the ball's predicted centre, less
    /// [`CatchConfig::palm_offset_m`] along the palm direction).
    pub position_m: Vector3<f64>,
    /// The ball's predicted velocity there \[m/s\].
    pub ball_velocity_m_s: Vector3<f64>,
    /// Palm direction o at the target (unit, root frame): −v̂, tilted by `tilt_rad`.
    pub palm_direction: Vector3<f64>,
    /// Angle between `palm_direction` and −v̂ \[rad\].
    pub tilt_rad: f64,
    /// A joint configuration reaching the target (from IK).
    pub q: JointVector,
    /// Its palm position error \[m\].
    pub ik_position_error_m: f64,
    /// Reach margin of the target \[m\].
    pub margin_m: f64,
    /// How far the hand must travel, ‖target − x_hand‖ \[m\].
    pub hand_distance_m: f64,
    /// Index of the path point chosen (the refined point lies next to it).
    pub path_index: usize,
}

/// Why no catch was planned.
#[derive(Debug, thiserror::Error, Clone, Copy, PartialEq)]
pub enum NotCatchable {
    /// No path to plan on.
    #[error("the predicted path is empty")]
    EmptyPath,
    /// A path point is not finite or not later than the one before.
    #[error("path point {index} is not finite or not later than the one before")]
    InvalidPath {
        /// Its index.
        index: usize,
    },
    /// The path never enters the reachable workspace (within the horizon).
    #[error("the ball never comes within reach (closest: {closest_margin_m:.3} m from the workspace)")]
    NeverInReach {
        /// Largest reach margin along the path \[m\] (negative: outside).
        closest_margin_m: f64,
    },
    /// In reach only before the arm can get there.
    #[error(
        "the ball is in reach only from {in_reach_from_s:.3} s to {in_reach_until_s:.3} s, before the arm can get there"
    )]
    TooSoon {
        /// First in-reach time \[s\].
        in_reach_from_s: f64,
        /// Last in-reach time \[s\].
        in_reach_until_s: f64,
    },
    /// In reach only after [`CatchConfig::max_catch_time_s`].
    #[error("the ball comes within reach only at {in_reach_from_s:.3} s, beyond the planning horizon")]
    TooLate {
        /// First in-reach time \[s\].
        in_reach_from_s: f64,
    },
    /// In reach and in time, but the palm cannot face the ball there (by the reach model,
    /// or because every IK solve ended with the palm more than the allowed tilt off −v̂).
    #[error("no catch point lets the palm face the ball (smallest gap {best_gap_rad:.2} rad)")]
    PalmDirection {
        /// Smallest angle between −v̂ and a palm direction found reachable \[rad\].
        best_gap_rad: f64,
    },
    /// IK found no configuration for the best candidates (position not held).
    #[error("IK failed on the {attempts} best catch points (smallest position error {best_error_m:.4} m)")]
    IkFailed {
        /// Solves run.
        attempts: usize,
        /// Smallest position error among them \[m\].
        best_error_m: f64,
    },
}

#[derive(Debug, Clone, Copy)]
struct Candidate {
    index: usize,
    point: PathPoint,
    margin_m: f64,
    cost: f64,
}

/// Plans catches; keeps its IK solver and scratch between calls (see the module docs).
#[derive(Debug, Clone)]
pub struct CatchPlanner {
    cfg: CatchConfig,
    /// The planning solver and the fingerprint of the chain it was built for.
    ik: Option<(IkSolver, Fingerprint)>,
    candidates: Vec<Candidate>,
    /// Candidates only this near (\[s\]) a time, nearest first ([`CatchPlanner::plan_near`]).
    near: Option<(f64, f64)>,
}

/// FK of a fixed configuration: tells chains apart without comparing their tables.
type Fingerprint = [f64; 12];

fn fingerprint(kin: &ArmKinematics) -> Fingerprint {
    let q = JointVector::from_fn(|i, _| 0.1 + 0.05 * i as f64);
    let pose = kin.fk(&q);
    let mut f = [0.0; 12];
    f[..3].copy_from_slice(pose.position_m.as_slice());
    f[3..].copy_from_slice(pose.rotation.as_slice());
    f
}

impl CatchPlanner {
    /// A planner; paths up to 256 points need no allocation.
    pub fn new(cfg: CatchConfig) -> Result<Self, CatchConfigError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            ik: None,
            candidates: Vec::with_capacity(256),
            near: None,
        })
    }

    /// The planning solver, (re)built with [`CatchConfig::ik`] for the chain of `given`
    /// when it first appears (one FK per call to recognise it).
    fn solver(ik: &mut Option<(IkSolver, Fingerprint)>, cfg: &IkConfig, given: &IkSolver) -> Option<()> {
        let fp = fingerprint(given.kinematics());
        if ik.as_ref().is_none_or(|(_, f)| *f != fp) {
            *ik = Some((IkSolver::new(given.kinematics().clone(), *cfg).ok()?, fp));
        }
        Some(())
    }

    /// The settings.
    pub fn config(&self) -> &CatchConfig {
        &self.cfg
    }

    /// Plans a catch on the predicted `path` (time-ordered ball states, root frame) at time
    /// `now_s`, for a palm at `hand_position_m` with joints `q` (see the module docs).
    ///
    /// `ik` gives the arm: its kinematics are used, its settings are not. The planner
    /// solves with its own solver of [`CatchConfig::ik`] settings, built from `ik`'s chain
    /// on the first call (the one allocation), because a tracking solver's restarts would
    /// make every failed verification cost ~1 ms.
    pub fn plan(
        &mut self,
        path: &[PathPoint],
        now_s: f64,
        hand_position_m: &Vector3<f64>,
        q: &JointVector,
        reach: &ReachModel,
        ik: &IkSolver,
    ) -> Result<Catch, NotCatchable> {
        check_path(path)?;
        self.collect_candidates(path, now_s, hand_position_m, reach)?;
        // (Near a given time the candidates are ranked by time, which refining by hand
        // motion would undo.)
        if self.near.is_none()
            && let Some(better) = self.refine(path, &self.candidates[0], now_s, hand_position_m, reach)
        {
            self.candidates[0] = better;
        }
        let ik = match Self::solver(&mut self.ik, &self.cfg.ik, ik) {
            Some(()) => self.ik.as_ref().map_or(ik, |(s, _)| s),
            None => ik,
        };
        let arm = Arm {
            ik,
            q,
            hand_position_m,
        };
        verify(&self.cfg, &self.candidates, &arm, reach, now_s)
    }

    /// [`CatchPlanner::plan`] with only the candidates within `window_s` of `t_s`, the
    /// nearest in time first (to keep to an earlier catch).
    #[allow(clippy::too_many_arguments)]
    pub fn plan_near(
        &mut self,
        path: &[PathPoint],
        now_s: f64,
        hand_position_m: &Vector3<f64>,
        q: &JointVector,
        reach: &ReachModel,
        ik: &IkSolver,
        (t_s, window_s): (f64, f64),
    ) -> Result<Catch, NotCatchable> {
        self.near = Some((t_s, window_s));
        let planned = self.plan(path, now_s, hand_position_m, q, reach, ik);
        self.near = None;
        planned
    }

    /// The path points in reach, in time and far enough ahead for the hand, best first (or
    /// why there are none).
    fn collect_candidates(
        &mut self,
        path: &[PathPoint],
        now_s: f64,
        hand_position_m: &Vector3<f64>,
        reach: &ReachModel,
    ) -> Result<(), NotCatchable> {
        let cfg = self.cfg;
        self.candidates.clear();
        let mut closest_margin_m = f64::NEG_INFINITY;
        // In-reach times within the horizon, and the first one beyond it.
        let (mut in_from, mut in_until, mut late_from) = (f64::NAN, f64::NAN, f64::NAN);
        for (index, point) in path.iter().enumerate() {
            let duration = point.t_s - now_s;
            if duration < 0.0 {
                continue;
            }
            let margin_m = reach.margin(&point.position_m);
            closest_margin_m = closest_margin_m.max(margin_m);
            if margin_m < cfg.min_margin_m {
                continue;
            }
            if duration > cfg.max_catch_time_s {
                if late_from.is_nan() {
                    late_from = point.t_s;
                }
                continue;
            }
            if in_from.is_nan() {
                in_from = point.t_s;
            }
            in_until = point.t_s;
            let distance_m = (point.position_m - hand_position_m).norm();
            if duration < self.time_needed(distance_m) {
                continue;
            }
            self.candidates.push(Candidate {
                index,
                point: *point,
                margin_m,
                cost: distance_m - cfg.margin_weight * margin_m.min(MARGIN_CAP_M),
            });
        }
        if self.candidates.is_empty() {
            return Err(if !in_from.is_nan() {
                NotCatchable::TooSoon {
                    in_reach_from_s: in_from,
                    in_reach_until_s: in_until,
                }
            } else if !late_from.is_nan() {
                NotCatchable::TooLate {
                    in_reach_from_s: late_from,
                }
            } else {
                NotCatchable::NeverInReach { closest_margin_m }
            });
        }
        if let Some((t, window)) = self.near {
            self.candidates.retain(|c| (c.point.t_s - t).abs() <= window);
            if self.candidates.is_empty() {
                return Err(NotCatchable::TooLate { in_reach_from_s: t });
            }
            for c in &mut self.candidates {
                c.cost = (c.point.t_s - t).abs();
            }
        }
        self.candidates
            .sort_unstable_by(|a, b| a.cost.total_cmp(&b.cost).then(a.index.cmp(&b.index)));
        Ok(())
    }

    /// Least time for the palm to travel `distance_m` \[s\].
    pub fn time_needed(&self, distance_m: f64) -> f64 {
        self.cfg.reaction_time_s + distance_m / self.cfg.max_hand_speed_m_s
    }

    /// The point of the two path segments around `c` nearest the hand, if it is a
    /// candidate and better than `c`.
    fn refine(
        &self,
        path: &[PathPoint],
        c: &Candidate,
        now_s: f64,
        hand: &Vector3<f64>,
        reach: &ReachModel,
    ) -> Option<Candidate> {
        let mut best: Option<Candidate> = None;
        for (a, b) in [
            (c.index.checked_sub(1), Some(c.index)),
            (Some(c.index), Some(c.index + 1)),
        ] {
            let (Some(a), Some(b)) = (a, b) else {
                continue;
            };
            let (Some(pa), Some(pb)) = (path.get(a), path.get(b)) else {
                continue;
            };
            let d = pb.position_m - pa.position_m;
            let len2 = d.norm_squared();
            if len2 == 0.0 {
                continue;
            }
            let s = ((hand - pa.position_m).dot(&d) / len2).clamp(0.0, 1.0);
            let point = PathPoint {
                t_s: pa.t_s + s * (pb.t_s - pa.t_s),
                position_m: pa.position_m + d * s,
                velocity_m_s: pa.velocity_m_s * (1.0 - s) + pb.velocity_m_s * s,
            };
            let duration = point.t_s - now_s;
            let distance_m = (point.position_m - hand).norm();
            let margin_m = reach.margin(&point.position_m);
            let ok = duration >= self.time_needed(distance_m)
                && duration <= self.cfg.max_catch_time_s
                && margin_m >= self.cfg.min_margin_m;
            let cost = distance_m - self.cfg.margin_weight * margin_m.min(MARGIN_CAP_M);
            if ok && cost < best.map_or(c.cost, |b| b.cost) {
                best = Some(Candidate {
                    index: c.index,
                    point,
                    margin_m,
                    cost,
                });
            }
        }
        best
    }
}

fn check_path(path: &[PathPoint]) -> Result<(), NotCatchable> {
    if path.is_empty() {
        return Err(NotCatchable::EmptyPath);
    }
    let mut prev = f64::NEG_INFINITY;
    for (index, p) in path.iter().enumerate() {
        let finite = p.t_s.is_finite()
            && p.position_m.iter().all(|v| v.is_finite())
            && p.velocity_m_s.iter().all(|v| v.is_finite());
        if !finite || !(p.t_s > prev) {
            return Err(NotCatchable::InvalidPath { index });
        }
        prev = p.t_s;
    }
    Ok(())
}

fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// `from` rotated toward `to` by at most `max_rad` (both unit).
fn tilt_toward(from: &Vector3<f64>, to: &Vector3<f64>, max_rad: f64) -> Vector3<f64> {
    let theta = angle(from, to);
    if theta <= max_rad {
        return *to;
    }
    let axis = from.cross(to);
    let n = axis.norm();
    if n < 1e-12 {
        return *from;
    }
    let k = axis / n;
    // Rodrigues, with k ⟂ from.
    let (s, c) = max_rad.sin_cos();
    (from * c + k.cross(from) * s).normalize()
}

/// The arm a plan is verified for: the planning solver, the joints now, the palm now.
struct Arm<'a> {
    ik: &'a IkSolver,
    q: &'a JointVector,
    hand_position_m: &'a Vector3<f64>,
}

/// What the IK verification of the candidates found so far.
struct Tally {
    attempts: usize,
    direction_failures: usize,
    best_gap_rad: f64,
    best_error_m: f64,
}

impl Tally {
    /// Why no candidate held: the palm direction if every solve failed on it, else IK.
    fn verdict(&self) -> NotCatchable {
        if self.attempts == self.direction_failures {
            NotCatchable::PalmDirection {
                best_gap_rad: self.best_gap_rad,
            }
        } else {
            NotCatchable::IkFailed {
                attempts: self.attempts,
                best_error_m: self.best_error_m,
            }
        }
    }
}

/// The first of the best [`CatchConfig::direction_checks`] candidates the palm can face
/// (by the reach model) and IK reaches, as a catch.
fn verify(
    cfg: &CatchConfig,
    candidates: &[Candidate],
    arm: &Arm<'_>,
    reach: &ReachModel,
    now_s: f64,
) -> Result<Catch, NotCatchable> {
    let kin = arm.ik.kinematics();
    let current_palm = kin.fk(arm.q).palm_direction();
    let tol = reach.config().direction_tolerance_rad;
    let mut tally = Tally {
        attempts: 0,
        direction_failures: 0,
        best_gap_rad: f64::INFINITY,
        best_error_m: f64::INFINITY,
    };
    for c in candidates.iter().take(cfg.direction_checks) {
        let speed = c.point.velocity_m_s.norm();
        let against = if speed > MIN_SPEED_M_S {
            -c.point.velocity_m_s / speed
        } else {
            current_palm
        };
        let p = c.point.position_m;
        let Some(gap) = reach.query(&p, Some(&against)).direction_gap_rad else {
            continue;
        };
        tally.best_gap_rad = tally.best_gap_rad.min(gap);
        if gap > tol + cfg.max_tilt_rad {
            continue;
        }
        let Some(seed) = reach.seed(&p, &against) else {
            continue;
        };
        let wanted = if gap <= tol {
            against
        } else {
            tilt_toward(&against, &kin.fk(&seed).palm_direction(), cfg.max_tilt_rad)
        };
        if let Some((sol, palm_direction, palm_target)) =
            solve_facing(cfg, arm.ik, &p, &against, wanted, seed, &mut tally)
        {
            return Ok(Catch {
                t_catch_s: c.point.t_s,
                duration_s: c.point.t_s - now_s,
                position_m: palm_target,
                ball_velocity_m_s: c.point.velocity_m_s,
                palm_direction,
                tilt_rad: angle(&palm_direction, &against),
                q: sol.q,
                ik_position_error_m: sol.position_error_m,
                margin_m: c.margin_m,
                hand_distance_m: (palm_target - arm.hand_position_m).norm(),
                path_index: c.index,
            });
        }
        if tally.attempts >= cfg.ik_attempts {
            break;
        }
    }
    Err(tally.verdict())
}

/// Solves for the palm at `p` facing `wanted` from `seed`; if that misses but the palm
/// direction IK reached is within the tilt bound of `against`, solves once more for that
/// direction from there. The solution, its palm direction and its palm target.
fn solve_facing(
    cfg: &CatchConfig,
    ik: &IkSolver,
    p: &Vector3<f64>,
    against: &Vector3<f64>,
    wanted: Vector3<f64>,
    seed: JointVector,
    tally: &mut Tally,
) -> Option<(IkSolution, Vector3<f64>, Vector3<f64>)> {
    let kin = ik.kinematics();
    let mut dir = wanted;
    let mut start = seed;
    for _retry in 0..2 {
        if tally.attempts >= cfg.ik_attempts {
            break;
        }
        let palm_target = p - dir * cfg.palm_offset_m;
        let Ok(target) = IkTarget::normalised(palm_target.into(), dir.into()) else {
            break;
        };
        tally.attempts += 1;
        let sol = ik.solve(&target, &start);
        tally.best_error_m = tally.best_error_m.min(sol.position_error_m);
        if sol.reachable {
            let palm = *target.palm_direction();
            return Some((sol, palm, palm_target));
        }
        let reached = kin.fk(&sol.q).palm_direction();
        let tilt = angle(&reached, against);
        if tilt > cfg.max_tilt_rad {
            // The palm cannot face the ball closely enough here.
            tally.best_gap_rad = tally.best_gap_rad.min(tilt);
            tally.direction_failures += 1;
            break;
        }
        if sol.position_error_m <= cfg.ik_position_tolerance_m {
            return Some((sol, reached, palm_target));
        }
        dir = reached;
        start = sol.q;
    }
    None
}

#[cfg(test)]
mod tests;
