//! Damped-least-squares inverse kinematics of the iCub palm for a position and a palm
//! direction (the IK step of Kim, Gribovskaya & Billard 2010, which
//! turns the DS output [x; o] into joint angles).
//!
//! # Task
//! Five rows: the palm position error e_p = x* − x (3) and the palm direction error (2). The
//! direction error is the rotation vector that turns the palm normal o onto the wanted o*,
//! e_o = θ · (o × o*)/‖o × o*‖ with θ = atan2(‖o × o*‖, o·o*), expressed on the palm frame's
//! x and y axes: [x·e_o, y·e_o]. A rotation about o itself (the palm normal) changes neither
//! o nor the task, so it is left free, as the catch needs. The direction rows are weighted by
//! a length ℓ ([`IkConfig::direction_weight_m`], 0.1 m: 1 rad counts as 10 cm), so that the
//! task is homogeneous in metres.
//!
//! # Finger hint (secondary task)
//! A target may carry a finger hint h ([`IkTarget::with_finger_hint`]): turn the finger axis
//! x towards h projected on the palm plane, as far as the primary task leaves free. Each
//! step adds dq₂ = N v (r − v·dq₁)/(vᵀ N v) to the primary step dq₁, with v the roll row
//! (each joint's angular velocity about the palm normal o), N = I − J⁺J the projector onto
//! the primary task's null space (J⁺ the damped pseudo-inverse above, joints stopped at a
//! limit left out) and r the signed roll angle to the projected hint, weighted by that
//! projection's length (a hint along o asks nothing) and clamped to
//! [`IkConfig::roll_step_rad`] (task priority: Nakamura, Hanafusa & Yoshikawa 1987). Once the
//! primary task is met, a solve goes on while the roll error shrinks, to
//! [`IkConfig::roll_tolerance_rad`]; solutions are ranked by the primary error first.
//!
//! # Step
//! Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e (Nakamura & Hanafusa 1986; Wampler 1986), J the 5×10 task
//! Jacobian with the columns of blocked torso links zeroed. The damping grows as the arm
//! nears a singularity (Maciejewski & Klein 1988): λ² = λ_min² + λ_max² (1 − (σ_min/ε)²)
//! when σ_min, the smallest singular value of J, is below ε, else λ_min². The step is
//! solved by a Cholesky factor of J Jᵀ + λ² I. Whether σ_min ≥ ε is itself a Cholesky
//! test (of J Jᵀ − ε² I); only when it is not are J Jᵀ's eigenvalues computed for σ_min.
//! The error fed to a step
//! is clamped (position to [`IkConfig::max_position_step_m`], direction to
//! [`IkConfig::max_direction_step_rad`]; Buss & Kim 2005), so far targets are approached in
//! bounded steps and the linearisation stays valid.
//!
//! # Joint limits
//! Respected by **clamping with an active set** (Baerlocher & Boulic 2004): if a step would
//! take a joint past a limit, that joint is moved exactly to the limit, its contribution is
//! removed from the task error, its column is taken out of J and the step is solved again
//! for the remaining joints (at most three passes); the final q is also projected into the
//! limits. Every configuration the solver returns is inside the limits.
//!
//! # Warm start, cap, restarts, residual
//! A solve starts from the given q0 (the current configuration; it is projected into the
//! limits first), runs at most [`IkConfig::max_iterations`] steps and stops early once within
//! [`IkConfig::position_tolerance_m`] and [`IkConfig::direction_tolerance_rad`], or when the
//! error has stopped decreasing. If the result is not within the reach tolerance (1 mm, 2°)
//! it restarts, at most [`IkConfig::max_restarts`] times, from a fixed pool of postures
//! (drawn once at construction from [`IkConfig::restart_seed`]), trying first the ones whose
//! palm pose is closest to the target. Restarts matter when starting far away, e.g. from the
//! rest posture, where joint limits can trap DLS in a local minimum; their iterations are
//! counted in [`IkSolution::iterations`] and their number in [`IkSolution::restarts`]. The
//! best configuration of all attempts is returned with its residual (position error \[m\],
//! direction error \[rad\]) and `reachable` set when it is within the reach tolerance; an
//! out-of-reach target therefore yields the closest pose found, flagged unreachable, after a
//! bounded number of iterations, and never NaN.
//!
//! # Input
//! [`IkTarget::new`] rejects NaN/∞, a zero palm direction and one whose norm differs from 1
//! by more than [`UNIT_TOLERANCE`] (typed [`IkError`]s): a non-unit o is usually a bug
//! upstream. [`IkTarget::normalised`] accepts any finite nonzero direction and normalises it,
//! for callers (like a DS integrating o) that know their vector drifts off the sphere.
//!
//! Per-call work is allocation-free: fixed-size nalgebra types on the stack (the 5×5
//! Cholesky factors and eigenvalues included); the restart pool is drawn once in
//! [`IkSolver::new`].
//!
//! # Measured
//! `catchds bench ik --targets 10000 --seed 1` (FK targets of random in-limit
//! configurations, torso blocked): from a warm start 0.3 rad away 100% success (≤ 1 mm,
//! ≤ 2°), 3 iterations median, 4 at p95, no restart in practice; from the rest posture 100%,
//! 7 iterations median, 34 at p95, with restarts in ~12% of the solves; 1.35 µs (warm) and
//! 2.14 µs (rest) per DLS iteration on one core of the 2-core dev machine, against 2.33 and
//! 3.31 µs with an eigen decomposition for every step, in the same run.
//!
//! ```
//! use catchds_controller::arm::{IkConfig, IkSolver, IkTarget};
//! use catchds_robot::kinematics::ArmKinematics;
//! use catchds_robot::ArmVersion;
//! let kin = ArmKinematics::icub(ArmVersion::V2);
//! let solver = IkSolver::new(kin.clone(), IkConfig::default()).unwrap();
//! // In front of the chest, the palm facing forward and inward (towards a ball thrown at
//! // the robot); `normalised` accepts the non-unit (−1, −1, 0).
//! let target = IkTarget::normalised([-0.30, 0.15, 0.05], [-1.0, -1.0, 0.0]).unwrap();
//! let sol = solver.solve(&target, &kin.rest());
//! assert!(sol.reachable && sol.position_error_m < 1e-3);
//! assert!(kin.fk(&sol.q).palm_direction().dot(target.palm_direction()) > 0.999);
//! // Palm up at the same point is out of the wrist's range: flagged, never NaN.
//! let up = IkTarget::new([-0.30, 0.15, 0.05], [0.0, 0.0, 1.0]).unwrap();
//! let sol = solver.solve(&up, &kin.rest());
//! assert!(!sol.reachable && sol.q.iter().all(|v| v.is_finite()));
//! ```

use nalgebra::{Cholesky, Matrix5, SMatrix, SVector, U5, Vector3};
use serde::{Deserialize, Serialize};

use catchds_robot::kinematics::{ArmKinematics, DOF, Jacobian, JointVector, KinematicsError, PalmPose};
use catchds_robot::rng::Rng;

/// Task dimension: 3 position + 2 palm direction.
pub const TASK_DIM: usize = 5;
/// Largest restart pool.
pub const MAX_RESTART_POOL: usize = 64;
/// Allowed deviation of ‖o‖ from 1 in [`IkTarget::new`].
pub const UNIT_TOLERANCE: f64 = 1e-4;
/// Below this norm a palm direction counts as zero.
const ZERO_NORM: f64 = 1e-9;

type TaskVector = SVector<f64, TASK_DIM>;
type TaskJacobian = SMatrix<f64, TASK_DIM, DOF>;

/// Solver settings. Lengths in metres, angles in radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkConfig {
    /// Iteration cap of the first attempt, from q0 (default: `60`).
    pub max_iterations: usize,
    /// Restarts allowed when the first attempt misses the reach tolerance (default: `8`).
    pub max_restarts: usize,
    /// Iteration cap of each restart (default: `40`).
    pub restart_iterations: usize,
    /// Postures in the restart pool, at most [`MAX_RESTART_POOL`] (default: `64`).
    pub restart_pool: usize,
    /// Seed of the restart pool (default: `1`).
    pub restart_seed: u64,
    /// An attempt stops when the position error is below this \[m\] (default: `1e-4`) …
    pub position_tolerance_m: f64,
    /// … and the direction error below this \[rad\] (default: `2e-3`).
    pub direction_tolerance_rad: f64,
    /// A solution is `reachable` within this position error \[m\] (default: `1e-3`) …
    pub reach_position_m: f64,
    /// … and this direction error \[rad\] (default: 2° = `0.0349`).
    pub reach_direction_rad: f64,
    /// Length ℓ weighing direction rows against position rows [m/rad] (default: `0.1`).
    pub direction_weight_m: f64,
    /// Damping floor λ_min, weighted-task units \[m\] (default: `1e-3`).
    pub min_damping: f64,
    /// Largest damping λ_max near a singularity \[m\] (default: `0.02`).
    pub max_damping: f64,
    /// σ_min below which the damping grows, ε \[m\] (default: `0.01`).
    pub singular_threshold: f64,
    /// Position error fed to one step at most \[m\] (default: `0.1`).
    pub max_position_step_m: f64,
    /// Direction error fed to one step at most \[rad\] (default: `0.6`).
    pub max_direction_step_rad: f64,
    /// An attempt stops when its error has not decreased for this many steps (default: `6`).
    pub stall_iterations: usize,
    /// Roll about the palm normal fed to one step at most, towards a target's finger hint
    /// \[rad\] (default: `0.1`).
    pub roll_step_rad: f64,
    /// A finger hint counts as met within this roll error \[rad\] (default: `0.05`).
    pub roll_tolerance_rad: f64,
}

impl Default for IkConfig {
    fn default() -> Self {
        Self {
            max_iterations: 60,
            max_restarts: 8,
            restart_iterations: 40,
            restart_pool: 64,
            restart_seed: 1,
            position_tolerance_m: 1e-4,
            direction_tolerance_rad: 2e-3,
            reach_position_m: 1e-3,
            reach_direction_rad: 2f64.to_radians(),
            direction_weight_m: 0.1,
            min_damping: 1e-3,
            max_damping: 0.02,
            singular_threshold: 0.01,
            max_position_step_m: 0.1,
            max_direction_step_rad: 0.6,
            stall_iterations: 6,
            roll_step_rad: 0.1,
            roll_tolerance_rad: 0.05,
        }
    }
}

impl IkConfig {
    /// Checks the tolerances, gains and counts (they do not depend on the chain).
    pub fn validate(&self) -> Result<(), IkError> {
        let bad = |field, reason| Err(IkError::Config { field, reason });
        let positive = [
            ("position_tolerance_m", self.position_tolerance_m),
            ("direction_tolerance_rad", self.direction_tolerance_rad),
            ("reach_position_m", self.reach_position_m),
            ("reach_direction_rad", self.reach_direction_rad),
            ("direction_weight_m", self.direction_weight_m),
            ("min_damping", self.min_damping),
            ("singular_threshold", self.singular_threshold),
            ("max_position_step_m", self.max_position_step_m),
            ("max_direction_step_rad", self.max_direction_step_rad),
            ("roll_step_rad", self.roll_step_rad),
            ("roll_tolerance_rad", self.roll_tolerance_rad),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, "must be a finite number > 0");
            }
        }
        if !(self.max_damping.is_finite() && self.max_damping >= 0.0) {
            return bad("max_damping", "must be a finite number ≥ 0");
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be ≥ 1");
        }
        if self.max_restarts > 0 && self.restart_iterations == 0 {
            return bad("restart_iterations", "must be ≥ 1 when restarts are allowed");
        }
        if self.restart_pool > MAX_RESTART_POOL {
            return bad("restart_pool", "must be ≤ 64 (MAX_RESTART_POOL)");
        }
        if self.max_restarts > 0 && self.restart_pool == 0 {
            return bad("restart_pool", "must be ≥ 1 when restarts are allowed");
        }
        if self.stall_iterations == 0 {
            return bad("stall_iterations", "must be ≥ 1");
        }
        Ok(())
    }
}

/// Bad input to the solver.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum IkError {
    /// A number is NaN or infinite.
    #[error("{what}[{index}] is {value}: IK inputs must be finite (metres, radians)")]
    NonFinite {
        /// Which input: `position`, `palm_direction` or `q0`.
        what: &'static str,
        /// Component.
        index: usize,
        /// Value found.
        value: f64,
    },
    /// The palm direction is (close to) the zero vector.
    #[error(
        "the palm direction has norm {norm:e}: give a nonzero unit vector (the palm normal, pointing at the ball)"
    )]
    ZeroDirection {
        /// Its norm.
        norm: f64,
    },
    /// The palm direction is not a unit vector.
    #[error(
        "the palm direction has norm {norm}, not 1 (±1e-4): normalise it, or build the target with IkTarget::normalised"
    )]
    NotUnit {
        /// Its norm.
        norm: f64,
    },
    /// A vector of the wrong length.
    #[error("{what} has {got} values; it needs {expected}")]
    Length {
        /// Which input.
        what: &'static str,
        /// What is accepted.
        expected: &'static str,
        /// Number of values given.
        got: usize,
    },
    /// A bad start configuration (wrong joint count or NaN).
    #[error("q0: {0}")]
    Joints(#[from] KinematicsError),
    /// A bad solver setting.
    #[error("IkConfig.{field} {reason}")]
    Config {
        /// Field name.
        field: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
}

/// A palm target: position and unit palm direction in the root frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkTarget {
    position_m: Vector3<f64>,
    palm_direction: Vector3<f64>,
    finger_hint: Option<Vector3<f64>>,
}

impl IkTarget {
    /// A target; the direction must be a unit vector (± [`UNIT_TOLERANCE`]).
    pub fn new(position_m: [f64; 3], palm_direction: [f64; 3]) -> Result<Self, IkError> {
        let (p, o, norm) = check_target(position_m, palm_direction)?;
        if (norm - 1.0).abs() > UNIT_TOLERANCE {
            return Err(IkError::NotUnit { norm });
        }
        Ok(Self {
            position_m: p,
            palm_direction: o / norm,
            finger_hint: None,
        })
    }

    /// A target whose direction may have any nonzero length; it is normalised.
    pub fn normalised(position_m: [f64; 3], palm_direction: [f64; 3]) -> Result<Self, IkError> {
        let (p, o, norm) = check_target(position_m, palm_direction)?;
        Ok(Self {
            position_m: p,
            palm_direction: o / norm,
            finger_hint: None,
        })
    }

    /// The same target with a secondary wish for the roll about the palm normal, which the
    /// primary task leaves free: turn the finger axis (palm x) towards `direction` (any
    /// finite nonzero vector, root frame; normalised), in the primary task's null space
    /// (see the module docs). The catcher passes gravity, −z: fingers pointing downhill, so
    /// a ball on a tilted palm rolls into the fingers instead of off an open edge.
    pub fn with_finger_hint(mut self, direction: [f64; 3]) -> Result<Self, IkError> {
        for (index, value) in direction.iter().enumerate() {
            if !value.is_finite() {
                return Err(IkError::NonFinite {
                    what: "finger_hint",
                    index,
                    value: *value,
                });
            }
        }
        let d = Vector3::from(direction);
        let norm = d.norm();
        if norm < ZERO_NORM {
            return Err(IkError::ZeroDirection { norm });
        }
        self.finger_hint = Some(d / norm);
        Ok(self)
    }

    /// From slices of length 3 (for wire/CLI input).
    pub fn from_slices(position_m: &[f64], palm_direction: &[f64]) -> Result<Self, IkError> {
        Self::new(
            three("position", position_m)?,
            three("palm_direction", palm_direction)?,
        )
    }

    /// The pose a configuration reaches, as a target (position and palm direction).
    pub fn from_pose(pose: &PalmPose) -> Self {
        let o = pose.palm_direction();
        Self {
            position_m: pose.position_m,
            palm_direction: o / o.norm(),
            finger_hint: None,
        }
    }

    /// Wanted palm position \[m\], root frame.
    pub fn position_m(&self) -> &Vector3<f64> {
        &self.position_m
    }

    /// Wanted palm direction (unit), root frame.
    pub fn palm_direction(&self) -> &Vector3<f64> {
        &self.palm_direction
    }

    /// The direction the finger axis should turn towards, if any (unit, root frame).
    pub fn finger_hint(&self) -> Option<&Vector3<f64>> {
        self.finger_hint.as_ref()
    }
}

fn three(what: &'static str, v: &[f64]) -> Result<[f64; 3], IkError> {
    v.try_into().map_err(|_| IkError::Length {
        what,
        expected: "3 (x, y, z)",
        got: v.len(),
    })
}

fn check_target(p: [f64; 3], o: [f64; 3]) -> Result<(Vector3<f64>, Vector3<f64>, f64), IkError> {
    for (what, v) in [("position", &p), ("palm_direction", &o)] {
        if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(IkError::NonFinite { what, index, value });
        }
    }
    let o = Vector3::from(o);
    let norm = o.norm();
    if norm < ZERO_NORM {
        return Err(IkError::ZeroDirection { norm });
    }
    Ok((Vector3::from(p), o, norm))
}

/// What a solve returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Joint configuration (10 chain joints), inside the limits, blocked torso links at
    /// their blocking values.
    pub q: JointVector,
    /// Residual palm position error ‖x* − x(q)‖ \[m\].
    pub position_error_m: f64,
    /// Residual angle between the wanted and the reached palm direction \[rad\].
    pub direction_error_rad: f64,
    /// DLS iterations over all attempts (each one FK + Jacobian + one step).
    pub iterations: usize,
    /// Restarts used (0 when the first attempt succeeded).
    pub restarts: usize,
    /// Within the reach tolerance (1 mm and 2° by default).
    pub reachable: bool,
}

#[derive(Debug, Clone, Copy)]
struct Attempt {
    q: JointVector,
    perr: f64,
    derr: f64,
    cost: f64,
    /// Weighted roll error towards the finger hint (0 without one).
    roll: f64,
    iterations: usize,
}

/// A DLS solver for one arm; build once, solve many times.
#[derive(Debug, Clone)]
pub struct IkSolver {
    kin: ArmKinematics,
    cfg: IkConfig,
    pool: Vec<(JointVector, Vector3<f64>, Vector3<f64>)>,
}

impl IkSolver {
    /// Validates `cfg` and draws the restart pool.
    pub fn new(kin: ArmKinematics, cfg: IkConfig) -> Result<Self, IkError> {
        cfg.validate()?;
        let mut rng = Rng::new(cfg.restart_seed);
        let pool = (0..cfg.restart_pool)
            .map(|_| {
                let q = kin.random_configuration(&mut rng);
                let pose = kin.fk(&q);
                (q, pose.position_m, pose.palm_direction())
            })
            .collect();
        Ok(Self { kin, cfg, pool })
    }

    /// The chain this solver works on.
    pub fn kinematics(&self) -> &ArmKinematics {
        &self.kin
    }

    /// The settings.
    pub fn config(&self) -> &IkConfig {
        &self.cfg
    }

    /// Solves for `target` starting from `q0` (warm start), with restarts if needed.
    /// `q0` is projected into the limits first (a NaN entry lands on its lower limit);
    /// untrusted input should go through [`IkSolver::solve_slices`], which rejects it.
    pub fn solve(&self, target: &IkTarget, q0: &JointVector) -> IkSolution {
        let mut best = self.attempt(target, &self.kin.project(q0), self.cfg.max_iterations);
        let mut iterations = best.iterations;
        let mut restarts = 0;
        let mut used = [false; MAX_RESTART_POOL];
        while !self.within_reach(&best) && restarts < self.cfg.max_restarts {
            let Some(k) = self.nearest_unused(target, &used) else {
                break;
            };
            used[k] = true;
            restarts += 1;
            let a = self.attempt(target, &self.pool[k].0, self.cfg.restart_iterations);
            iterations += a.iterations;
            if a.cost < best.cost {
                best = a;
            }
        }
        IkSolution {
            q: best.q,
            position_error_m: best.perr,
            direction_error_rad: best.derr,
            iterations,
            restarts,
            reachable: self.within_reach(&best),
        }
    }

    /// Solves from user/wire input: `position_m` and `palm_direction` of length 3 (the
    /// direction must be unit), `q0` of 7 arm joints or all 10 chain joints.
    pub fn solve_slices(
        &self,
        position_m: &[f64],
        palm_direction: &[f64],
        q0: &[f64],
    ) -> Result<IkSolution, IkError> {
        let target = IkTarget::from_slices(position_m, palm_direction)?;
        let q0 = self.kin.joint_vector(q0)?;
        Ok(self.solve(&target, &q0))
    }

    /// Residual position \[m\] and direction \[rad\] error of `q` for `target`.
    pub fn residual(&self, target: &IkTarget, q: &JointVector) -> (f64, f64) {
        let pose = self.kin.fk(q);
        let (_, _, perr, derr) = errors(&pose, target);
        (perr, derr)
    }

    fn within_reach(&self, a: &Attempt) -> bool {
        a.perr <= self.cfg.reach_position_m && a.derr <= self.cfg.reach_direction_rad
    }

    fn nearest_unused(&self, target: &IkTarget, used: &[bool; MAX_RESTART_POOL]) -> Option<usize> {
        let l = self.cfg.direction_weight_m;
        let mut best: Option<(usize, f64)> = None;
        for (k, (_, p, o)) in self.pool.iter().enumerate() {
            if used[k] {
                continue;
            }
            let ang = o.dot(target.palm_direction()).clamp(-1.0, 1.0).acos();
            let score = (p - target.position_m()).norm() + l * ang;
            if best.is_none_or(|(_, s)| score < s) {
                best = Some((k, score));
            }
        }
        best.map(|(k, _)| k)
    }

    /// One DLS run from `q_start` (already admissible), at most `cap` steps.
    fn attempt(&self, target: &IkTarget, q_start: &JointVector, cap: usize) -> Attempt {
        let cfg = &self.cfg;
        let l = cfg.direction_weight_m;
        let mut q = *q_start;
        let mut j6 = Jacobian::zeros();
        let mut best = Attempt {
            q,
            perr: f64::INFINITY,
            derr: f64::INFINITY,
            cost: f64::INFINITY,
            roll: 0.0,
            iterations: 0,
        };
        let within =
            |perr: f64, derr: f64| perr <= cfg.position_tolerance_m && derr <= cfg.direction_tolerance_rad;
        let mut since_improved = 0;
        let mut iterations = 0;
        loop {
            let pose = self.kin.fk_jacobian(&q, &mut j6);
            let (ep, eo, perr, derr) = errors(&pose, target);
            let (roll_angle, roll_weight) = roll_error(&pose, target);
            let roll = roll_angle * roll_weight;
            let cost = perr * perr + (l * derr) * (l * derr);
            // Once the primary task is met, a smaller roll error is the improvement.
            let better = if within(perr, derr) && within(best.perr, best.derr) {
                roll.abs() < best.roll.abs() - 1e-6
            } else {
                cost < best.cost * (1.0 - 1e-9)
            };
            if better {
                best = Attempt {
                    q,
                    perr,
                    derr,
                    cost,
                    roll,
                    iterations,
                };
                since_improved = 0;
            } else {
                since_improved += 1;
            }
            let converged =
                within(perr, derr) && (roll.abs() <= cfg.roll_tolerance_rad || since_improved >= 2);
            if converged || iterations >= cap || since_improved >= cfg.stall_iterations {
                break;
            }
            iterations += 1;

            // Task error, clamped per step.
            let ep = clamp_norm(ep, cfg.max_position_step_m);
            let eo = clamp_norm(eo, cfg.max_direction_step_rad);
            let x = pose.rotation.column(0);
            let y = pose.rotation.column(1);
            let e = TaskVector::new(ep.x, ep.y, ep.z, l * x.dot(&eo), l * y.dot(&eo));

            // Task Jacobian: position rows, then ℓ·xᵀJω and ℓ·yᵀJω.
            let mut jt = TaskJacobian::zeros();
            for c in 0..DOF {
                if !self.kin.is_free(c) {
                    continue;
                }
                let w = Vector3::new(j6[(3, c)], j6[(4, c)], j6[(5, c)]);
                jt[(0, c)] = j6[(0, c)];
                jt[(1, c)] = j6[(1, c)];
                jt[(2, c)] = j6[(2, c)];
                jt[(3, c)] = l * x.dot(&w);
                jt[(4, c)] = l * y.dot(&w);
            }

            let (mut dq, inverse) = self.clamped_step(&q, &mut jt, e);
            if roll_weight > 0.0 {
                dq += self.roll_step(&jt, &inverse, &j6, &pose, &dq, roll_angle, roll_weight);
            }
            let next = self.kin.project(&(q + dq));
            if next.iter().any(|v| !v.is_finite()) {
                break; // cannot happen with finite input; never hand out NaN
            }
            q = next;
        }
        best.iterations = iterations;
        if best.cost.is_infinite() {
            // Only if the very first evaluation was non-finite: return the start.
            let (perr, derr) = self.residual(target, q_start);
            best = Attempt {
                q: *q_start,
                perr,
                derr,
                cost: f64::MAX,
                roll: 0.0,
                iterations,
            };
        }
        best
    }

    /// DLS step with the active-set joint-limit clamping described in the module doc.
    /// `jt` is left with the columns of the joints it stopped at a limit zeroed; the damped
    /// inverse returned is that final `jt`'s.
    fn clamped_step(
        &self,
        q: &JointVector,
        jt: &mut TaskJacobian,
        mut e: TaskVector,
    ) -> (JointVector, DampedInverse) {
        let lo = self.kin.lower();
        let hi = self.kin.upper();
        let mut fixed = JointVector::zeros();
        let mut dq;
        let mut inverse;
        let mut pass = 0;
        loop {
            inverse = self.damped_inverse(jt);
            dq = inverse.apply(jt, &e);
            let mut clamped_any = false;
            for i in 0..DOF {
                if !self.kin.is_free(i) || jt.column(i).iter().all(|v| *v == 0.0) {
                    continue;
                }
                let target = q[i] + dq[i];
                let limit = if target > hi[i] {
                    hi[i]
                } else if target < lo[i] {
                    lo[i]
                } else {
                    continue;
                };
                if pass == 2 {
                    continue; // last pass: the projection clamps the rest
                }
                let step = limit - q[i];
                fixed[i] = step;
                e -= jt.column(i) * step;
                jt.column_mut(i).fill(0.0);
                clamped_any = true;
            }
            pass += 1;
            if !clamped_any || pass == 3 {
                break;
            }
        }
        for i in 0..DOF {
            if fixed[i] != 0.0 || (self.kin.is_free(i) && jt.column(i).iter().all(|v| *v == 0.0)) {
                dq[i] = fixed[i];
            }
        }
        (dq, inverse)
    }

    /// The secondary roll step: dq₂ = N v (r − v·dq₁) / (vᵀ N v), v the roll row (the
    /// palm normal's component of each joint's angular velocity), N = I − J⁺J the primary
    /// task's null-space projector (J⁺ the damped pseudo-inverse, joints stopped at a limit
    /// excluded), r the wanted roll this step (Nakamura, Hanafusa & Yoshikawa 1987).
    #[allow(clippy::too_many_arguments)]
    fn roll_step(
        &self,
        jt: &TaskJacobian,
        inverse: &DampedInverse,
        j6: &Jacobian,
        pose: &PalmPose,
        dq1: &JointVector,
        angle: f64,
        weight: f64,
    ) -> JointVector {
        let o = pose.palm_direction();
        let mut v = JointVector::zeros();
        for c in 0..DOF {
            if jt.column(c).iter().any(|x| *x != 0.0) {
                v[c] = o.dot(&Vector3::new(j6[(3, c)], j6[(4, c)], j6[(5, c)]));
            }
        }
        let nv = v - inverse.apply(jt, &(*jt * v));
        let denom = v.dot(&nv);
        // The roll is (nearly) fixed by the primary task here: nothing to gain.
        if denom < 1e-3 * v.norm_squared().max(1e-12) {
            return JointVector::zeros();
        }
        let step = self.cfg.roll_step_rad;
        let wanted = (angle * weight).clamp(-step, step);
        let alpha = (wanted - v.dot(dq1)) / denom;
        let dq2 = nv * alpha;
        let big = dq2.amax();
        if big > 2.0 * step {
            dq2 * (2.0 * step / big)
        } else {
            dq2
        }
    }

    /// (J Jᵀ + λ² I)⁻¹ with singularity-dependent λ, as a Cholesky factor (module docs: J Jᵀ's
    /// eigenvalues are computed only near a singularity).
    fn damped_inverse(&self, jt: &TaskJacobian) -> DampedInverse {
        let a: Matrix5<f64> = jt * jt.transpose();
        if a.iter().any(|v| !v.is_finite()) {
            return DampedInverse(None); // never iterate an eigen-solver on NaN
        }
        let eps2 = self.cfg.singular_threshold * self.cfg.singular_threshold;
        // σ_min ≥ ε exactly when J Jᵀ − ε² I is positive definite; only below that does
        // the damping need σ_min itself (the eigenvalues alone, no eigenvectors).
        let lambda2 = if (a - Matrix5::identity() * eps2).cholesky().is_some() {
            self.damping(eps2)
        } else {
            self.damping(a.symmetric_eigenvalues().min())
        };
        // λ² ≥ λ_min² > 0 (validated), so the factor exists.
        DampedInverse((a + Matrix5::identity() * lambda2).cholesky())
    }

    /// λ² for J Jᵀ's smallest eigenvalue σ_min² (module docs).
    fn damping(&self, smallest_eigenvalue: f64) -> f64 {
        let cfg = &self.cfg;
        let sigma_min = smallest_eigenvalue.max(0.0).sqrt();
        let mut lambda2 = cfg.min_damping * cfg.min_damping;
        if sigma_min < cfg.singular_threshold {
            let r = sigma_min / cfg.singular_threshold;
            lambda2 += cfg.max_damping * cfg.max_damping * (1.0 - r * r);
        }
        lambda2
    }
}

/// (J Jᵀ + λ² I)⁻¹ as its Cholesky factor; `None` (no step) only for a non-finite J.
struct DampedInverse(Option<Cholesky<f64, U5>>);

impl DampedInverse {
    /// Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e.
    fn apply(&self, jt: &TaskJacobian, e: &TaskVector) -> JointVector {
        match &self.0 {
            Some(f) => jt.transpose() * f.solve(e),
            None => JointVector::zeros(),
        }
    }
}

/// Position error vector, direction rotation vector, and their magnitudes.
fn errors(pose: &PalmPose, target: &IkTarget) -> (Vector3<f64>, Vector3<f64>, f64, f64) {
    let ep = target.position_m() - pose.position_m;
    let o = pose.palm_direction();
    let od = target.palm_direction();
    let axis = o.cross(od);
    let s = axis.norm();
    let c = o.dot(od);
    let theta = s.atan2(c);
    let eo = if s > 1e-12 {
        axis * (theta / s)
    } else if c > 0.0 {
        Vector3::zeros()
    } else {
        // Opposite: any axis perpendicular to o works; the finger axis is one.
        pose.rotation.column(0) * std::f64::consts::PI
    };
    (ep, eo, ep.norm(), theta)
}

/// Signed angle about the palm normal from the finger axis to the target's finger hint
/// projected on the palm plane, and the length of that projection (0 without a hint, or
/// with the hint along the normal: then the roll does not matter).
fn roll_error(pose: &PalmPose, target: &IkTarget) -> (f64, f64) {
    let Some(h) = target.finger_hint() else {
        return (0.0, 0.0);
    };
    let o = pose.palm_direction();
    let proj = h - o * o.dot(h);
    let s = proj.norm();
    if s < 1e-6 {
        return (0.0, 0.0);
    }
    let x = pose.rotation.column(0);
    (x.cross(&proj).dot(&o).atan2(x.dot(&proj)), s)
}

fn clamp_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max { v * (max / n) } else { v }
}

#[cfg(test)]
mod tests;
