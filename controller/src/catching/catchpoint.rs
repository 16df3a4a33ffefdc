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
use crate::arm::{IkConfig, IkError, IkSolver, IkTarget};
use crate::object::PathPoint;
use catchds_robot::ArmVersion;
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
        // IkConfig's own checks (they do not depend on the chain).
        IkSolver::new(ArmKinematics::icub(ArmVersion::V2), self.ik)?;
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
        let cfg = self.cfg;
        check_path(path)?;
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
        self.candidates
            .sort_unstable_by(|a, b| a.cost.total_cmp(&b.cost).then(a.index.cmp(&b.index)));
        if let Some(better) = self.refine(path, &self.candidates[0], now_s, hand_position_m, reach) {
            self.candidates[0] = better;
        }

        let ik = match Self::solver(&mut self.ik, &cfg.ik, ik) {
            Some(()) => self.ik.as_ref().map_or(ik, |(s, _)| s),
            None => ik,
        };
        let kin = ik.kinematics();
        let current_palm = kin.fk(q).palm_direction();
        let tol = reach.config().direction_tolerance_rad;
        let mut best_gap = f64::INFINITY;
        let mut attempts = 0;
        let mut direction_failures = 0;
        let mut best_error = f64::INFINITY;
        for c in self.candidates.iter().take(cfg.direction_checks) {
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
            best_gap = best_gap.min(gap);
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
            // Solve for `wanted`; if that misses but the palm direction IK reached is
            // within the tilt bound, solve once more for that direction from there.
            let mut dir = wanted;
            let mut start = seed;
            let mut accepted = None;
            for _retry in 0..2 {
                if attempts >= cfg.ik_attempts {
                    break;
                }
                let palm_target = p - dir * cfg.palm_offset_m;
                let Ok(target) = IkTarget::normalised(palm_target.into(), dir.into()) else {
                    break;
                };
                attempts += 1;
                let sol = ik.solve(&target, &start);
                best_error = best_error.min(sol.position_error_m);
                if sol.reachable {
                    accepted = Some((sol, *target.palm_direction(), palm_target));
                    break;
                }
                let reached = kin.fk(&sol.q).palm_direction();
                let tilt = angle(&reached, &against);
                if tilt > cfg.max_tilt_rad {
                    // The palm cannot face the ball closely enough here.
                    best_gap = best_gap.min(tilt);
                    direction_failures += 1;
                    break;
                }
                if sol.position_error_m <= cfg.ik_position_tolerance_m {
                    accepted = Some((sol, reached, palm_target));
                    break;
                }
                dir = reached;
                start = sol.q;
            }
            if let Some((sol, palm_direction, palm_target)) = accepted {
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
                    hand_distance_m: (palm_target - hand_position_m).norm(),
                    path_index: c.index,
                });
            }
            if attempts >= cfg.ik_attempts {
                break;
            }
        }
        Err(if attempts == direction_failures {
            NotCatchable::PalmDirection {
                best_gap_rad: best_gap,
            }
        } else {
            NotCatchable::IkFailed {
                attempts,
                best_error_m: best_error,
            }
        })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ReachConfig;
    use crate::object::{BallDynamics, DragLaw, GRAVITY_M_S2};
    use catchds_robot::ArmVersion;
    use std::sync::OnceLock;

    struct Fixture {
        kin: ArmKinematics,
        reach: ReachModel,
        ik: IkSolver,
    }

    fn fixture() -> &'static Fixture {
        static F: OnceLock<Fixture> = OnceLock::new();
        F.get_or_init(|| {
            let kin = ArmKinematics::icub(ArmVersion::V2);
            let reach = ReachModel::build(
                &kin,
                &ReachConfig {
                    samples: 60_000,
                    ..Default::default()
                },
            )
            .expect("valid config");
            // The catcher's tracking solver (restarts on): the planner must not use its settings.
            let ik = IkSolver::new(kin.clone(), IkConfig::default()).expect("valid config");
            Fixture { kin, reach, ik }
        })
    }

    /// Samples a path every 10 ms from `t0` for `n` points.
    fn sampled(n: usize, f: impl Fn(f64) -> (Vector3<f64>, Vector3<f64>)) -> Vec<PathPoint> {
        (0..n)
            .map(|i| {
                let t = 0.01 * i as f64;
                let (p, v) = f(t);
                PathPoint {
                    t_s: t,
                    position_m: p,
                    velocity_m_s: v,
                }
            })
            .collect()
    }

    /// A point where the palm can face `o` with a comfortable margin (checked).
    fn reachable(fx: &Fixture, p: Vector3<f64>, o: &Vector3<f64>) -> Vector3<f64> {
        let r = fx.reach.query(&p, Some(o));
        assert!(r.reachable && r.margin_m > 0.03, "{p}: {r:?}");
        p
    }

    #[test]
    fn a_crossing_throw_is_caught_inside_reach_facing_the_ball() {
        let fx = fixture();
        // A tennis-ball throw through a point in front of the right shoulder: the true drag
        // law integrated backwards from there, then predicted forwards.
        let law = DragLaw {
            gravity_m_s2: GRAVITY_M_S2,
            drag_per_m: 0.0195,
        };
        let v_there = Vector3::new(4.0, 0.1, -1.5);
        let o = -v_there.normalize();
        let through = reachable(fx, Vector3::new(-0.28, 0.18, 0.05), &o);
        let there = PathPoint {
            t_s: 0.6,
            position_m: through,
            velocity_m_s: v_there,
        };
        let start = law.propagate(&there, 0.0);
        let mut path = vec![PathPoint::default(); 101];
        law.predict_into(&start, 0.01, &mut path).unwrap();
        let q = fx.kin.rest();
        let hand = fx.kin.fk(&q).position_m;
        let mut planner = CatchPlanner::new(CatchConfig::default()).unwrap();
        let c = planner.plan(&path, 0.0, &hand, &q, &fx.reach, &fx.ik).unwrap();
        // Inside reach, on the path, in time.
        assert!(
            c.margin_m >= 0.01 && fx.reach.margin(&c.position_m) >= 0.01,
            "{c:?}"
        );
        let on_path = path
            .iter()
            .map(|p| (p.position_m - c.position_m).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(on_path < 0.05, "{on_path}");
        assert!(c.duration_s >= planner.time_needed(c.hand_distance_m) - 1e-12);
        assert!((c.t_catch_s - c.duration_s).abs() < 1e-12);
        // Facing the ball: o = −v̂ (up to the allowed tilt), and the IK pose matches it.
        let against = -c.ball_velocity_m_s.normalize();
        assert!(c.palm_direction.dot(&against) >= (0.35f64 + 1e-9).cos(), "{c:?}");
        assert!((c.palm_direction.norm() - 1.0).abs() < 1e-9);
        let pose = fx.kin.fk(&c.q);
        assert!(
            (pose.position_m - c.position_m).norm() < 0.01,
            "{}",
            (pose.position_m - c.position_m).norm()
        );
        assert!(pose.palm_direction().dot(&c.palm_direction) > 3f64.to_radians().cos());
        assert!(fx.kin.is_admissible(&c.q, 1e-9));
        // The least hand motion: no point of the path that is a candidate is nearer.
        for p in &path {
            let d = (p.position_m - hand).norm();
            let ok = fx.reach.margin(&p.position_m) >= 0.01 && p.t_s >= planner.time_needed(d);
            assert!(
                !ok || d >= c.hand_distance_m - 0.1 * 0.05 - 1e-9,
                "{p:?} is nearer"
            );
        }
    }

    #[test]
    fn a_path_a_metre_outside_reach_is_never_in_reach() {
        let fx = fixture();
        // Across in front of the robot, 1.3 m ahead of the root (≈ 1 m beyond the hand).
        let path = sampled(100, |t| {
            (
                Vector3::new(-1.4, -1.0 + 2.0 * t, 0.1),
                Vector3::new(0.0, 2.0, 0.0),
            )
        });
        assert!(path.iter().all(|p| fx.reach.margin(&p.position_m) < -0.9));
        let q = fx.kin.rest();
        let hand = fx.kin.fk(&q).position_m;
        let mut planner = CatchPlanner::new(CatchConfig::default()).unwrap();
        let e = planner
            .plan(&path, 0.0, &hand, &q, &fx.reach, &fx.ik)
            .unwrap_err();
        let NotCatchable::NeverInReach { closest_margin_m } = e else {
            panic!("{e:?}");
        };
        assert!(closest_margin_m < -0.9);
    }

    #[test]
    fn too_soon_for_a_far_hand_unless_a_later_point_exists() {
        let fx = fixture();
        let v = Vector3::new(4.0, 0.0, 0.0);
        let o = -v.normalize();
        let p_in = reachable(fx, Vector3::new(-0.27, 0.2, 0.05), &o);
        // Fast ball: in reach from about 70 ms on, for less than 0.1 s.
        let fast = sampled(60, |t| (p_in + v * (t - 0.08), v));
        let in_reach: Vec<f64> = fast
            .iter()
            .filter(|p| fx.reach.margin(&p.position_m) >= 0.01)
            .map(|p| p.t_s)
            .collect();
        assert!(
            in_reach[0] <= 0.08 && *in_reach.last().unwrap() < 0.15,
            "{in_reach:?}"
        );
        // A hand far away: the palm of an arm stretched down and back.
        let q_far = fx.kin.joint_vector(&[0.0, 0.3, 0.0, 0.3, 0.0, 0.0, 0.0]).unwrap();
        let hand = fx.kin.fk(&q_far).position_m;
        let distance = (hand - p_in).norm();
        assert!(distance > 0.2 && distance < 0.5, "{distance}");
        let mut planner = CatchPlanner::new(CatchConfig::default()).unwrap();
        let e = planner
            .plan(&fast, 0.0, &hand, &q_far, &fx.reach, &fx.ik)
            .unwrap_err();
        assert!(matches!(e, NotCatchable::TooSoon { .. }), "{e:?}");
        // A slow ball in reach from ≈ 0.48 s to ≈ 0.72 s: the arm needs ≈ 0.3 s, so a
        // point is chosen, in time.
        let slow_v = v * 0.125;
        let slow = sampled(150, |t| (p_in + slow_v * (t - 0.6), slow_v));
        let c = planner
            .plan(&slow, 0.0, &hand, &q_far, &fx.reach, &fx.ik)
            .unwrap();
        assert!(
            c.duration_s >= planner.time_needed(c.hand_distance_m) - 1e-12,
            "{c:?}"
        );
        assert!(c.duration_s > 0.4, "{c:?}");
    }

    #[test]
    fn of_two_crossings_the_one_nearer_the_hand_is_chosen() {
        let fx = fixture();
        let v = Vector3::new(4.0, 0.0, -1.2);
        let o = -v.normalize();
        // The reachable shell in front of the shoulder is only ~12 cm deep (margins ≤ 6 cm).
        let a = reachable(fx, Vector3::new(-0.33, 0.15, 0.15), &o);
        let b = reachable(fx, Vector3::new(-0.21, 0.2, -0.05), &o);
        assert!((a - b).norm() > 0.2);
        // In at a (t = 0.4), out to the left of the body, in at b (t = 0.8): the velocity
        // field is kept along v so that the palm may face it at both.
        let out = Vector3::new(-0.3, -0.4, 0.0);
        let waypoints = [
            (0.0, a + Vector3::new(-1.0, 0.0, 0.0)),
            (0.4, a),
            (0.6, out),
            (0.8, b),
            (1.0, b + Vector3::new(0.0, 0.0, -0.8)),
        ];
        let path = sampled(101, |t| {
            let k = waypoints
                .windows(2)
                .position(|w| t <= w[1].0 + 1e-12)
                .unwrap_or(3);
            let (t0, p0) = waypoints[k];
            let (t1, p1) = waypoints[k + 1];
            (p0 + (p1 - p0) * ((t - t0) / (t1 - t0)), v)
        });
        assert!(fx.reach.margin(&out) < 0.0);
        let mut planner = CatchPlanner::new(CatchConfig::default()).unwrap();
        for (near, other) in [(a, b), (b, a)] {
            // A hand 5 cm beside the crossing it should take.
            let hand = near + Vector3::new(0.0, 0.05, 0.0);
            let q0 = fx.reach.seed(&hand, &o).unwrap();
            let c = planner.plan(&path, 0.0, &hand, &q0, &fx.reach, &fx.ik).unwrap();
            assert!((c.position_m - near).norm() < 0.06, "{c:?} for {near}");
            assert!((c.position_m - other).norm() > 0.2);
        }
    }

    #[test]
    fn bad_paths_and_settings_are_refused() {
        let fx = fixture();
        let q = fx.kin.rest();
        let hand = fx.kin.fk(&q).position_m;
        let mut planner = CatchPlanner::new(CatchConfig::default()).unwrap();
        assert_eq!(
            planner.plan(&[], 0.0, &hand, &q, &fx.reach, &fx.ik),
            Err(NotCatchable::EmptyPath)
        );
        let mut path = sampled(10, |t| (Vector3::new(-0.3, 0.2, t), Vector3::new(1.0, 0.0, 0.0)));
        path[4].position_m.x = f64::NAN;
        assert_eq!(
            planner.plan(&path, 0.0, &hand, &q, &fx.reach, &fx.ik),
            Err(NotCatchable::InvalidPath { index: 4 })
        );
        path[4].position_m.x = -0.3;
        path[6].t_s = path[5].t_s;
        assert_eq!(
            planner.plan(&path, 0.0, &hand, &q, &fx.reach, &fx.ik),
            Err(NotCatchable::InvalidPath { index: 6 })
        );
        // Beyond the horizon.
        let later = sampled(100, |_| {
            (Vector3::new(-0.3, 0.2, 0.05), Vector3::new(1.0, 0.0, 0.0))
        });
        let e = planner
            .plan(&later, -2.0, &hand, &q, &fx.reach, &fx.ik)
            .unwrap_err();
        assert!(matches!(e, NotCatchable::TooLate { .. }), "{e:?}");
        for cfg in [
            CatchConfig {
                max_hand_speed_m_s: 0.0,
                ..Default::default()
            },
            CatchConfig {
                reaction_time_s: f64::NAN,
                ..Default::default()
            },
            CatchConfig {
                ik_attempts: 0,
                ..Default::default()
            },
            CatchConfig {
                ik: IkConfig {
                    max_restarts: 1,
                    ..CatchConfig::planning_ik()
                },
                ..Default::default()
            },
        ] {
            assert!(CatchPlanner::new(cfg).is_err());
        }
    }

    #[test]
    fn tilt_is_bounded_and_goes_toward_the_target_direction() {
        let a = Vector3::new(1.0, 0.0, 0.0);
        let b = Vector3::new(0.0, 1.0, 0.0);
        let t = tilt_toward(&a, &b, 0.3);
        assert!((angle(&a, &t) - 0.3).abs() < 1e-12);
        assert!((angle(&t, &b) - (std::f64::consts::FRAC_PI_2 - 0.3)).abs() < 1e-12);
        assert_eq!(tilt_toward(&a, &b, 2.0), b);
    }
}
