//! The Rapier world: the iCub right arm as a 7-joint multibody with
//! position motors, the palm and ten finger segments driven by the 9 hand joints, static
//! torso colliders, the ground and the ball, stepped at 1 kHz.
//!
//! # Frame and geometry
//! The world frame is the iCub root frame (origin on the torso-pitch axis, x backward, y to
//! the robot's right, z up; metres). The ground is the plane z = `ground_z_m` (default
//! −0.6 m). Each arm joint's body carries the DH frame after its link (the iKin chain of
//! [`catchds_robot`], torso links fixed at their blocking values, so the torso is
//! the multibody's fixed root). The wrist-yaw body's frame *is* the palm frame (x along the
//! fingers, z out of the palm), so [`World::palm_pose`] reads a simulated body, not FK.
//!
//! # Arm: multibody, not impulse joints
//! Reduced coordinates give exact joint angles (no drift, no joint error to correct), the
//! motor and the limit act on the generalized coordinate itself, and the chain is solved as
//! one articulated body, which stays stable with a 7-link chain at 1 kHz where impulse
//! joints need many iterations. Each link gets explicit mass and inertia (colliders have
//! density 0), never tiny values: zero-length DH links (shoulder pitch/roll, wrist pitch)
//! weigh 0.1–0.3 kg with ≥ 1e-4 kg·m² inertia, which keeps the joint-space mass matrix well
//! conditioned (tiny links gave NaN and panics when this world was first built).
//!
//! # Motors
//! See [`crate::MotorConfig`]: implicit PD on each joint's angle (acceleration form,
//! ω = 200 rad/s, ζ = 1.5 by default) plus a small integral term against gravity, torque
//! bounded per joint (40/40/20/20/5/5/5 N·m), and a target that ramps towards the clamped
//! command at ≤ 4 rad/s with the ramp speed as velocity feed-forward. The joint limits are
//! also set as Rapier limits, as a hard stop.
//!
//! # Colliders
//! Capsules between successive joint origins (upper arm r = 35 mm, elbow/forearm r = 30 mm;
//! links shorter than 5 mm get none; shoulder: a 45 mm sphere; the hand link gets the palm
//! box instead, since a capsule from the wrist to the palm centre would bulge 25 mm out of
//! the palm face), a palm box 70 × 60 × 20 mm ([`crate::hand`])
//! whose outer face is the palm plane z = 0 of the palm frame; static torso (chest box,
//! head sphere, pelvis/legs box); a thick ground slab. Robot colliders touch only the ball
//! (no self-collision, no arm–torso contact: the commands come from IK that keeps the arm
//! clear); the ball touches the robot and the ground. Palm and fingers have restitution 0
//! (combined by `Min`) and friction 1 (combined by `Max`), see [`crate::HandConfig`].
//!
//! # Hand: kinematic finger segments
//! The 9 hand joints are simulated as the iCub's position-controlled hand: each moves
//! towards its clamped command at the hand's preset speed (80°/s, pinky 100°/s). The ten
//! finger segments of [`crate::hand`] (capsules, geometry there) are *kinematic,
//! position-based* rigid bodies: before every 1 ms step their poses are computed from the
//! palm body's pose and the hand angles, and set with `set_next_kinematic_position`, so
//! Rapier moves them during the step with the matching velocity and they push the ball, but
//! nothing pushes them (a squeezed ball yields, the fingers do not). They are not multibody
//! links on purpose: building this world showed Rapier's multibody motor constraint produce NaN or panic
//! with tiny, light finger links, and kinematic segments cannot. The palm pose used is the
//! one at the start of the step extrapolated by the palm body's velocity over the step
//! (x + v·dt, exp(ω·dt)·R), so the fingers follow the palm to O(a·dt²) (measured ≤ 0.3 mm
//! with the arm swinging through a moving command, `tests/hand.rs`) instead of lagging it
//! by a full step (v·dt, ~1 mm at 1 m/s); the hand angles are those reached at the end of
//! the step.
//! Finger colliders collide with the ball only (no pairs with the palm, each other, the arm
//! or the scene), so they add no contact pairs while the ball is away. Still, ten moving
//! kinematic bodies cost Rapier about 4 µs per step (pose-to-velocity conversion, bounding
//! volume updates; measured with [`crate::bench_breakdown`]), a third of the arm's cost. So
//! they *sleep* (disabled: out of the broad phase and the solver) while the ball is farther
//! than [`crate::HandConfig::finger_wake_distance_m`] (0.4 m) from the palm origin and not
//! grasped, and wake, placed at the current hand pose, as soon as it comes closer: at 8 m/s
//! that is 50 steps before the ball can reach them.
//!
//! # Ball
//! A dynamic sphere with CCD. Quadratic drag −½ ρ C_d A |v| v is applied as an external
//! force before every 1 ms step. Rapier integrates with symplectic Euler, whose velocity
//! lives half a step ahead of the position; [`World::set_ball`] and [`World::ball_state`]
//! convert between that and the velocity at the position's instant (see
//! `velocity_lead_steps`), which makes drag-free flight exact up to f32 rounding.

use std::panic::{AssertUnwindSafe, catch_unwind};

use catchds_robot::kinematics::PalmPose;
use catchds_robot::{ARM_DOF, BOARD_DOF, HAND_DOF, JointLimit, Robot, TORSO_DOF};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rapier3d::dynamics::{
    CCDSolver, CoefficientCombineRule, GenericJointBuilder, ImpulseJointHandle, ImpulseJointSet,
    IntegrationParameters, IslandManager, JointAxesMask, JointAxis, MultibodyJointHandle, MultibodyJointSet,
    RigidBodyBuilder, RigidBodyHandle, RigidBodySet, SoftBodySet,
};
use rapier3d::geometry::{
    BroadPhaseBvh, ColliderBuilder, ColliderHandle, ColliderSet, Group, InteractionGroups,
    InteractionTestMode, NarrowPhase,
};
use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::parry::mass_properties::MassProperties;
use rapier3d::pipeline::PhysicsPipeline;

mod build;
mod contacts;
mod parts;
pub use parts::{Attach, Part, Shape};
mod skin;

use crate::ball::{BallState, drag_acceleration};
use crate::config::{ConfigError, WorldConfig};
use crate::hand;

/// Physics time step \[s\] (1 kHz).
pub const PHYSICS_DT_S: f64 = 0.001;
/// Physics steps per 20 ms control period.
pub const STEPS_PER_CONTROL: usize = 20;
/// Control period \[s\] (50 Hz).
pub const CONTROL_DT_S: f64 = PHYSICS_DT_S * STEPS_PER_CONTROL as f64;

/// An arm joint's limits take part in Rapier's solve only while the joint is this close to
/// one of them \[rad\], or closer than twice what it can move in one step at its speed plus
/// its ramp's (whichever is larger). Rapier builds a limit constraint in every substep for
/// every joint that has one, with an LU solve each; one that is not violated can apply no
/// impulse (its bounds are 0) and does nothing but clamp the motor's target velocity to
/// what reaches the limit within the substep. That target is the ramp's, at most
/// `MotorConfig::max_speed_rad_s` (4 rad/s by default). So, a joint that can neither reach
/// its limit nor be clamped within the step is solved the same without it: checked, not
/// only argued, by the seed-1 demo and the traces staying byte-identical. The limits then
/// cost nothing while the arm is clear of them, 7 % of a throw's step.
const LIMIT_WATCH_RAD: f64 = 0.1;

/// How far (in steps) Rapier's stored ball velocity must lead the velocity at the position's
/// instant under constant acceleration a: v_stored = v − a·dt·lead with lead = 1/(2n), n the
/// solver iterations. Rapier runs n substeps of dt/n, each symplectic Euler (v += a·dt/n,
/// then x += v·dt/n), which is exact for constant a when v is stored half a *substep* ahead.
/// Measured: with lead ½ (one substep assumed) the drag-free flight was off by 3.7 mm after
/// 1 s, exactly 3/8·g·dt·t for n = 4; with 1/(2n) it is at f32 rounding.
fn velocity_lead_steps(solver_iterations: usize) -> f64 {
    0.5 / solver_iterations as f64
}

/// Why a command or a step was refused.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum PhysicsError {
    /// A command value is NaN or infinite; the previous command stays in force.
    #[error(
        "command for joint {name} (board index {index}) is {value}: send finite radians; the last good command stays in force"
    )]
    NonFiniteCommand {
        /// Board index of the joint (0–15).
        index: usize,
        /// Joint name (the robot description's).
        name: String,
        /// Value found.
        value: f64,
    },
    /// A ball state with NaN or infinite numbers.
    #[error("ball {what} is not finite: give finite metres and metres per second")]
    NonFiniteBall {
        /// `position` or `velocity`.
        what: &'static str,
    },
    /// The simulation produced a non-finite state or Rapier panicked. The world is frozen
    /// from then on; rebuild it.
    #[error("physics fault at t = {time_s} s: {reason}; rebuild the world (World::new)")]
    Fault {
        /// Simulated time when it happened \[s\].
        time_s: f64,
        /// What went wrong.
        reason: String,
    },
    /// The configuration is invalid.
    #[error("invalid world configuration: {0}")]
    Config(#[from] ConfigError),
    /// The scenario is invalid.
    #[error("invalid scenario: {0}")]
    Scenario(#[from] crate::scenario::ScenarioError),
}

/// Joint state of the 16 board joints (7 arm + 9 hand), board order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointReading {
    /// Angles \[rad\].
    pub q_rad: [f64; BOARD_DOF],
    /// Angular velocities [rad/s].
    pub qd_rad_s: [f64; BOARD_DOF],
}

// Collision groups: robot (arm, palm, torso), ball, environment (ground, scene), fingers.
const G_ROBOT: Group = Group::GROUP_1;
const G_BALL: Group = Group::GROUP_2;
const G_ENV: Group = Group::GROUP_3;
const G_HAND: Group = Group::GROUP_4;

const fn groups(member: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(member, filter, InteractionTestMode::And)
}

/// The ball touches the robot, the fingers and the environment.
const BALL_GROUPS: InteractionGroups = groups(G_BALL, G_ROBOT.union(G_ENV).union(G_HAND));
/// A grasped ball (held by a joint) touches only the environment.
const GRASPED_BALL_GROUPS: InteractionGroups = groups(G_BALL, G_ENV);

/// Per arm link: mass \[kg\], capsule radius \[m\] (links of ≥ 5 mm get a capsule).
const LINK_MASS_KG: [f64; ARM_DOF] = [0.3, 0.3, 1.0, 0.2, 0.6, 0.1, 0.25];
const LINK_RADIUS_M: [f64; ARM_DOF] = [0.045, 0.04, 0.035, 0.03, 0.03, 0.025, 0.025];

/// Rapier's length unit \[m\]: the scale of the things that touch (a 66 mm ball, 16 mm
/// fingers), not Rapier's default of 1 m. It scales the contact tolerances: 0.5 mm allowed
/// penetration (default 5 mm, more than half a finger's radius), 2 mm speculative contact
/// margin (default 20 mm), 0.3 m/s penetration-correction speed, 40 m/s speed cap.
const LENGTH_UNIT: f32 = 0.1;

/// Largest gap between two surfaces that counts as touching \[m\]. Rapier also hands its
/// solver *speculative* contacts between surfaces that are still apart (up to the 2 mm
/// prediction margin); those are not touches. Contact recycling (reusing a pair's contacts
/// while it moves less than a threshold, which leaves their distances stale) is off, so the
/// distances are the current step's.
pub const TOUCH_DISTANCE_M: f64 = 0.001;

fn touching(m: &rapier3d::geometry::ContactManifold) -> bool {
    m.data
        .solver_contacts
        .iter()
        .any(|c| (c.dist as f64) <= TOUCH_DISTANCE_M)
}

/// Which part of the hand touches the ball.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandPart {
    /// The palm box.
    Palm,
    /// Finger segment `k` (index into [`crate::hand::SEGMENT_NAMES`]).
    Finger(usize),
}

/// One ball–hand contact manifold read from Rapier's narrow phase after the last step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandContact {
    /// What the ball touches.
    pub part: HandPart,
    /// Unit contact normal pointing from the hand into the ball (the direction the hand
    /// pushes the ball), root frame.
    pub normal: Vector3<f64>,
    /// Smallest gap between the surfaces over the manifold's contacts \[m\] (negative:
    /// penetration).
    pub gap_m: f64,
}

impl HandContact {
    /// Whether the surfaces touch (gap ≤ [`TOUCH_DISTANCE_M`]), as opposed to a
    /// speculative contact between surfaces still apart.
    pub fn touching(&self) -> bool {
        self.gap_m <= TOUCH_DISTANCE_M
    }
}

/// The simulated world. Build with [`World::new`], drive with [`World::step_control`].
///
/// ```
/// use catchds_physics::{World, WorldConfig};
/// let robot = catchds_robot::Robot::default();
/// let mut world = World::new(&robot, WorldConfig::default()).unwrap();
/// let hold = world.joint_state().q_rad;
/// world.step_control(&hold).unwrap();
/// assert!((world.time_s() - 0.02).abs() < 1e-12);
/// let q = world.joint_state().q_rad;
/// assert!((q[3] - hold[3]).abs() < 0.01); // the elbow holds its angle under gravity
/// ```
#[derive(Clone)]
pub struct World {
    robot: Robot,
    config: WorldConfig,
    gravity: Vector,
    params: IntegrationParameters,
    pipeline: Workspace,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    arm_joints: [MultibodyJointHandle; ARM_DOF],
    palm_body: RigidBodyHandle,
    palm_collider: ColliderHandle,
    /// Finger segment bodies and colliders (empty if `hand.fingers` is off).
    finger_bodies: Vec<RigidBodyHandle>,
    finger_colliders: Vec<ColliderHandle>,
    fingers_awake: bool,
    ball: RigidBodyHandle,
    ball_collider: ColliderHandle,
    ground_collider: ColliderHandle,
    /// Fixed joint holding a grasped ball on the palm body.
    grasp: Option<ImpulseJointHandle>,
    /// The normal impulse of each hand part the ball pressed on in the step before the
    /// last (see [`crate::SkinConfig`]).
    skin_impulses: Vec<(ColliderHandle, f64)>,
    /// DH offsets of the arm links: the multibody coordinate is q + offset.
    offsets: [f64; ARM_DOF],
    limits: [JointLimit; BOARD_DOF],
    hand_speed_rad_s: [f64; HAND_DOF],
    command: [f64; BOARD_DOF],
    ramp: [f64; ARM_DOF],
    /// Integral terms of the arm motors \[rad\].
    bias: [f64; ARM_DOF],
    hand_q: [f64; HAND_DOF],
    hand_qd: [f64; HAND_DOF],
    drag_k: f64,
    steps: u64,
    fault: Option<PhysicsError>,
}

/// Rapier's pipeline: the buffers a step fills and reads within the step, and the record of
/// the bodies the last step quarantined. A copy of a world gets a fresh one: nothing of an
/// earlier step carries into the next through it (a test compares a copied world's steps with
/// the original's, bit for bit).
struct Workspace(PhysicsPipeline);

impl Clone for Workspace {
    fn clone(&self) -> Self {
        Workspace(PhysicsPipeline::new())
    }
}

/// The message of a caught panic (`catch_unwind`'s payload): its text, or "(no message)".
pub fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

fn to_vec(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn from_vec(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

fn from_pose(pose: &Pose) -> Isometry3<f64> {
    let r = pose.rotation;
    Isometry3::from_parts(
        Translation3::from(from_vec(pose.translation)),
        UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
            r.w as f64, r.x as f64, r.y as f64, r.z as f64,
        )),
    )
}

fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    let rot = Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize();
    Pose::from_parts(to_vec(&iso.translation.vector), rot)
}

/// Standard DH link H = Rz(θ) · Tz(d) · Tx(a) · Rx(α), split as Rz(θ) · M.
fn dh_constant(a: f64, d: f64, alpha: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(a, 0.0, d),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
    )
}

fn rz(theta: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
    )
}

impl World {
    /// The configuration the world was built from.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    /// The robot the world was built for.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// Makes the world fault as Rapier would: from the next step on, every step returns
    /// [`PhysicsError::Fault`] with `reason` (feature `fault-injection`, for tests).
    #[cfg(feature = "fault-injection")]
    pub fn inject_fault(&mut self, reason: &str) {
        self.fault = Some(PhysicsError::Fault {
            time_s: self.time_s(),
            reason: reason.to_string(),
        });
    }

    /// Simulated time since construction \[s\].
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * PHYSICS_DT_S
    }

    /// Physics steps (1 ms) simulated since construction.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The command in force (clamped into the joint limits), board order \[rad\].
    pub fn command(&self) -> &[f64; BOARD_DOF] {
        &self.command
    }

    /// Checks `command` (16 board joints, rad) and, if every value is finite, clamps it into
    /// the joint limits and makes it the command in force. A non-finite value refuses the
    /// whole command and leaves the previous one in force.
    pub fn set_command(&mut self, command: &[f64; BOARD_DOF]) -> Result<(), PhysicsError> {
        if let Some((index, &value)) = command.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PhysicsError::NonFiniteCommand {
                index,
                name: self.robot.description().board_joint_names()[index].to_owned(),
                value,
            });
        }
        for (i, (c, lim)) in command.iter().zip(&self.limits).enumerate() {
            self.command[i] = lim.clamp(*c);
        }
        Ok(())
    }

    /// Advances one 20 ms control period (20 steps of 1 ms) towards `command`.
    ///
    /// A refused command (non-finite value) returns `Err(NonFiniteCommand)` *after* the
    /// period has been simulated with the last good command: time always advances, as on the
    /// robot. After a [`PhysicsError::Fault`] the world is frozen and every call returns it.
    pub fn step_control(&mut self, command: &[f64; BOARD_DOF]) -> Result<(), PhysicsError> {
        let accepted = self.set_command(command);
        self.advance(STEPS_PER_CONTROL)?;
        accepted
    }

    /// Advances `steps` physics steps of 1 ms with the command in force.
    pub fn advance(&mut self, steps: usize) -> Result<(), PhysicsError> {
        if let Some(f) = &self.fault {
            return Err(f.clone());
        }
        for _ in 0..steps {
            let stepped = catch_unwind(AssertUnwindSafe(|| self.step_once()));
            let reason = match stepped {
                Ok(()) => self.non_finite_state(),
                Err(panic) => Some(format!("Rapier panicked: {}", panic_message(panic.as_ref()))),
            };
            if let Some(reason) = reason {
                let fault = PhysicsError::Fault {
                    time_s: self.time_s(),
                    reason,
                };
                self.fault = Some(fault.clone());
                return Err(fault);
            }
        }
        Ok(())
    }

    fn non_finite_state(&self) -> Option<String> {
        // Rapier 0.36 contains non-finite state itself: the body is rolled back, zeroed and
        // disabled ("quarantined"). For us that is a fault all the same.
        let quarantine = self.pipeline.0.quarantine();
        if !quarantine.is_empty() {
            let names: Vec<String> = quarantine
                .bodies()
                .iter()
                .map(|h| {
                    if *h == self.ball {
                        "the ball".to_string()
                    } else {
                        format!("body {h:?}")
                    }
                })
                .collect();
            return Some(format!(
                "Rapier quarantined {} (non-finite pose or velocity) and {} collider(s)",
                if names.is_empty() {
                    "no body".to_string()
                } else {
                    names.join(", ")
                },
                quarantine.colliders().len()
            ));
        }
        let js = self.joint_state();
        if js.q_rad.iter().chain(&js.qd_rad_s).any(|v| !v.is_finite()) {
            return Some("a joint angle or velocity became non-finite".into());
        }
        let b = &self.bodies[self.ball];
        if !b.translation().is_finite() || !b.linvel().is_finite() {
            return Some("the ball's state became non-finite".into());
        }
        None
    }

    fn step_once(&mut self) {
        let dt = PHYSICS_DT_S;
        let m = &self.config.motor;
        for i in 0..ARM_DOF {
            let max_step = m.max_speed_rad_s[i] * dt;
            let delta = (self.command[i] - self.ramp[i]).clamp(-max_step, max_step);
            self.ramp[i] += delta;
            let q = self.arm_angle(i);
            if q.is_finite() {
                let b = self.bias[i] + m.integral_gain * (self.ramp[i] - q) * dt;
                self.bias[i] = b.clamp(-m.integral_limit_rad, m.integral_limit_rad);
            }
            let target = (self.ramp[i] + self.bias[i] + self.offsets[i]) as f32;
            let target_vel = (delta / dt) as f32;
            let lim = self.limits[i];
            let speed = self.arm_speed(i);
            let reach = LIMIT_WATCH_RAD.max(2.0 * (m.max_speed_rad_s[i] + speed.abs()) * dt);
            // A NaN angle or speed keeps the limits in.
            let clear = speed.is_finite() && q > lim.min_rad + reach && q < lim.max_rad - reach;
            if let Some((mb, id)) = self.multibody_joints.get_mut_internal(self.arm_joints[i])
                && let Some(link) = mb.link_mut(id)
            {
                link.joint.data.limit_axes.set(JointAxesMask::ANG_X, !clear);
                link.joint.data.set_motor(
                    JointAxis::AngX,
                    target,
                    target_vel,
                    m.stiffness as f32,
                    m.damping as f32,
                );
            }
        }
        for j in 0..HAND_DOF {
            let max_step = self.hand_speed_rad_s[j] * dt;
            let delta = (self.command[ARM_DOF + j] - self.hand_q[j]).clamp(-max_step, max_step);
            self.hand_q[j] += delta;
            self.hand_qd[j] = delta / dt;
        }
        if !self.finger_bodies.is_empty() {
            let palm = &self.bodies[self.palm_body];
            let now = from_pose(palm.position());
            let wake = self.config.hand.finger_wake_distance_m;
            let ball_gap = (from_vec(self.bodies[self.ball].translation()) - now.translation.vector).norm();
            let awake = wake <= 0.0 || self.grasp.is_some() || ball_gap < wake;
            // Asleep fingers that stay asleep (most of a throw's steps) need no poses.
            if awake || self.fingers_awake {
                // Palm pose at the end of this step, extrapolated by its velocity (module
                // doc). Rapier's linvel is the centre of mass's; the palm origin moves with
                // this.
                let v = from_vec(palm.velocity_at_point(palm.translation()));
                let w = from_vec(palm.angvel());
                let next = Isometry3::from_parts(
                    Translation3::from(now.translation.vector + v * dt),
                    UnitQuaternion::from_scaled_axis(w * dt) * now.rotation,
                );
                let segs = hand::segment_poses(&self.hand_q);
                if awake != self.fingers_awake {
                    for (k, h) in self.finger_bodies.iter().enumerate() {
                        let body = &mut self.bodies[*h];
                        body.set_enabled(awake);
                        if awake {
                            body.set_position(to_pose(&(now * segs[k])), true);
                        }
                    }
                    self.fingers_awake = awake;
                }
                if awake {
                    for (k, h) in self.finger_bodies.iter().enumerate() {
                        self.bodies[*h].set_next_kinematic_position(to_pose(&(next * segs[k])));
                    }
                }
            }
        }
        let ball = &mut self.bodies[self.ball];
        ball.reset_forces(false);
        ball.reset_torques(false);
        if self.drag_k > 0.0 {
            let v = from_vec(ball.linvel());
            let f = drag_acceleration(self.drag_k, &v) * self.config.ball.mass_kg;
            ball.add_force(to_vec(&f), true);
        }
        self.skin_before_step();
        self.pipeline.0.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
        self.skin_after_step();
        self.steps += 1;
    }

    fn arm_angle(&self, i: usize) -> f64 {
        match self.multibody_joints.get(self.arm_joints[i]) {
            Some((mb, id)) => mb
                .link(id)
                .map_or(f64::NAN, |l| l.joint.coords()[3] as f64 - self.offsets[i]),
            None => f64::NAN,
        }
    }

    fn arm_speed(&self, i: usize) -> f64 {
        match self.multibody_joints.get(self.arm_joints[i]) {
            Some((mb, id)) => mb.link(id).map_or(f64::NAN, |l| mb.joint_velocity(l)[0] as f64),
            None => f64::NAN,
        }
    }

    /// Joint angles and velocities of the 16 board joints, read back from the simulated
    /// multibody (arm) and the kinematic hand model (hand; see the module doc).
    pub fn joint_state(&self) -> JointReading {
        let mut q = [0.0; BOARD_DOF];
        let mut qd = [0.0; BOARD_DOF];
        for i in 0..ARM_DOF {
            if let Some((mb, id)) = self.multibody_joints.get(self.arm_joints[i])
                && let Some(link) = mb.link(id)
            {
                q[i] = link.joint.coords()[3] as f64 - self.offsets[i];
                qd[i] = mb.joint_velocity(link)[0] as f64;
            } else {
                q[i] = f64::NAN;
                qd[i] = f64::NAN;
            }
        }
        q[ARM_DOF..].copy_from_slice(&self.hand_q);
        qd[ARM_DOF..].copy_from_slice(&self.hand_qd);
        JointReading {
            q_rad: q,
            qd_rad_s: qd,
        }
    }

    /// The palm frame (root frame) read from the simulated wrist-yaw body.
    pub fn palm_pose(&self) -> PalmPose {
        let pose = self.bodies[self.palm_body].position();
        let r = rapier3d::math::Matrix::from_quat(pose.rotation);
        let c = r.to_cols_array();
        PalmPose {
            position_m: from_vec(pose.translation),
            rotation: Matrix3::from_column_slice(&c.map(f64::from)),
        }
    }

    /// Velocity \[m/s\] of the hand-fixed point at `point_m` (root frame), from the palm
    /// body's linear and angular velocity.
    pub fn palm_point_velocity(&self, point_m: &Vector3<f64>) -> Vector3<f64> {
        from_vec(self.bodies[self.palm_body].velocity_at_point(to_vec(point_m)))
    }

    fn acceleration_at(&self, v: &Vector3<f64>) -> Vector3<f64> {
        from_vec(self.gravity) + drag_acceleration(self.drag_k, v)
    }

    /// Puts the ball at `position_m` with velocity `velocity_m_s` (root frame), no spin. A
    /// grasped ball is let go first ([`World::release_ball`]): the grasp joint would drag the
    /// hand after it.
    pub fn set_ball(
        &mut self,
        position_m: Vector3<f64>,
        velocity_m_s: Vector3<f64>,
    ) -> Result<(), PhysicsError> {
        if !position_m.iter().all(|v| v.is_finite()) {
            return Err(PhysicsError::NonFiniteBall { what: "position" });
        }
        if !velocity_m_s.iter().all(|v| v.is_finite()) {
            return Err(PhysicsError::NonFiniteBall { what: "velocity" });
        }
        self.release_ball();
        self.skin_impulses.clear();
        let lead = self.acceleration_at(&velocity_m_s)
            * (velocity_lead_steps(self.config.solver_iterations) * PHYSICS_DT_S);
        let ball = &mut self.bodies[self.ball];
        ball.set_translation(to_vec(&position_m), true);
        ball.set_linvel(to_vec(&(velocity_m_s - lead)), true);
        ball.set_angvel(Vector::ZERO, true);
        Ok(())
    }

    /// The ball's position and velocity (root frame), the velocity taken at the position's
    /// instant (see the module doc).
    pub fn ball_state(&self) -> BallState {
        let ball = &self.bodies[self.ball];
        let stored = from_vec(ball.linvel());
        let lead = self.acceleration_at(&stored)
            * (velocity_lead_steps(self.config.solver_iterations) * PHYSICS_DT_S);
        BallState {
            position_m: from_vec(ball.translation()),
            velocity_m_s: stored + lead,
        }
    }

    /// Number of rigid bodies (torso root, arm links, finger segments, ball, scene bodies).
    pub fn body_count(&self) -> usize {
        self.bodies.len()
    }

    /// The hand joint angles of the kinematic hand model \[rad\] (board joints 7–15).
    pub fn hand_q(&self) -> &[f64; HAND_DOF] {
        &self.hand_q
    }

    /// End points of the finger segments' capsule axes (root frame, [`hand::SEGMENT_NAMES`]
    /// order), read from the simulated kinematic bodies while they are awake, computed from
    /// the palm pose and the hand angles while they sleep; empty without fingers.
    pub fn finger_segments(&self) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let palm = from_pose(self.bodies[self.palm_body].position());
        let segs = hand::segment_poses(&self.hand_q);
        self.finger_bodies
            .iter()
            .enumerate()
            .map(|(k, h)| {
                let pose = if self.fingers_awake {
                    from_pose(self.bodies[*h].position())
                } else {
                    palm * segs[k]
                };
                let a = pose.translation.vector;
                let b = pose.transform_point(&nalgebra::Point3::new(hand::SEGMENT_LENGTH_M[k], 0.0, 0.0));
                (a, b.coords)
            })
            .collect()
    }

    /// Whether the finger segments are being simulated (see
    /// [`crate::HandConfig::finger_wake_distance_m`]).
    pub fn fingers_awake(&self) -> bool {
        self.fingers_awake
    }
}
