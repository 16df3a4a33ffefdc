//! One simulated episode: a fresh [`World`], the
//! scenario's scene, the sensors and the catch detector, advanced one 20 ms control period
//! at a time.
//!
//! # Every 1 ms step
//! 1. the scene moves its kinematic parts (the wire's anchor) to where they are at the end
//!    of the step;
//! 2. the catch detector reads the contacts Rapier's narrow phase found in the previous step;
//! 3. the world steps 1 ms;
//! 4. the sensors sample the state at the step's end (100 Hz by default; the state at t = 0
//!    is sampled when the episode is built).
//!
//! # Catch detection, from contacts
//! - **First contact**: the first step with a ball–palm or ball–finger contact that touches
//!   (gap ≤ [`crate::TOUCH_DISTANCE_M`]) records its time, the ball's position, and the
//!   ball's speed at the last step before Rapier had any contact for it, speculative ones
//!   included (the speed it arrived with: speculative contacts already slow it).
//! - **Grasp**: while the hand is closed at least [`EpisodeConfig::grasp_min_closure`]
//!   (closure 1 − ρ, ρ from [`Hand::grasp_of`]) and the parts that touch the ball (palm,
//!   finger and thumb segments) hold it in force closure with the ball–hand friction μ
//!   ([`crate::grasp`]: their friction cones can resist any force on the ball; μ is the
//!   larger of [`crate::HandConfig::friction`] and the ball's, the combine rule of the hand
//!   colliders), the ball is held: [`World::grasp_ball`] fixes it to the palm body
//!   with an impulse joint at its current pose and switches ball–hand contacts off. The
//!   joint is made only from those real contacts; it is a stand-in for the finger forces a
//!   kinematic hand cannot apply. A wire scene lets go of the wire at that moment. If the
//!   closure falls below [`EpisodeConfig::release_closure`] the joint is removed and the
//!   ball falls out of the opening hand.
//! - **Caught**: the ball has been held for [`EpisodeConfig::hold_s`] (0.5 s), all the time
//!   within [`EpisodeConfig::hold_radius_m`] of the palm origin and moving with the hand
//!   (speed relative to the hand-fixed point at the ball ≤ [`EpisodeConfig::hold_speed_m_s`]).
//! - **Missed**: the ball touches the ground or sinks below ground + radius (`"ball hit the
//!   ground"`), leaves the scene box (`"ball left the scene"`), or the time limit passes
//!   (`"time limit of … s reached"`).
//!
//! The outcome is set once and stays; later steps still simulate.
//!
//! # Determinism
//! A `Sim` is a pure function of its scenario, its seed and the commands it is given: the
//! world is built fresh, the scene draws from stream 1 of `Rng::new(seed)`
//! ([`SCENE_STREAM`]) and the sensors from stream 2 ([`SENSOR_STREAM`]).
//!
//! # Resets without a rebuild
//! Most of a fresh world's cost is its settle (the arm holding its rest posture for
//! [`crate::WorldConfig::settle_s`], 500 steps by default), and the settled world does not
//! depend on the seed or the scene. [`SettledWorlds`] keeps one settled world per world
//! configuration and [`Sim::from_settled`] starts each episode from a copy of it: the same
//! episode, bit for bit, as [`Sim::new`]'s (a test compares their traces), for the cost of a
//! copy and the scene's set-up.
//! [`Sim::write_trace_row`] prints floats with Rust's shortest round-trip `{}`, so identical
//! bits give identical bytes.

use std::fmt::Write as _;

use catchds_robot::hand::Hand;
use catchds_robot::rng::Rng;
use catchds_robot::{BOARD_DOF, Robot};
use catchds_schemas::PROTOCOL_VERSION;
use catchds_schemas::messages::{BallObservation, EpisodeEvent, JointState, Outcome};
use nalgebra::Vector3;

use crate::ball::BallState;
use crate::grasp::{MAX_CONTACTS, force_closure};
use crate::scenario::{EpisodeConfig, Scenario};
use crate::scene::{SceneInit, SceneRuntime};
use crate::sensors::Sensors;
use crate::world::{HandContact, PHYSICS_DT_S, PhysicsError, STEPS_PER_CONTROL, World};

/// The [`Rng::fork`] stream of the seed the scene draws from.
pub const SCENE_STREAM: u64 = 1;
/// The [`Rng::fork`] stream of the seed the sensors draw from.
pub const SENSOR_STREAM: u64 = 2;

/// How and when an episode ended.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeEnd {
    /// Caught or missed.
    pub outcome: Outcome,
    /// Episode time of the end \[s\].
    pub time_s: f64,
    /// Episode time of the first ball–hand contact \[s\], if any.
    pub contact_time_s: Option<f64>,
    /// Ball centre at the first ball–hand contact \[m\], root frame, if any.
    pub catch_position_m: Option<[f64; 3]>,
    /// Ball speed just before the first ball–hand contact \[m/s\], if any.
    pub ball_speed_at_contact_mps: Option<f64>,
    /// Why, in words.
    pub reason: String,
}

impl EpisodeEnd {
    /// The `sim/events` message for episode number `episode`.
    pub fn to_event(&self, episode: u64) -> EpisodeEvent {
        EpisodeEvent {
            version: PROTOCOL_VERSION,
            episode,
            stamp_s: self.time_s,
            outcome: self.outcome,
            contact_time_s: self.contact_time_s,
            catch_position_m: self.catch_position_m,
            ball_speed_at_contact_mps: self.ball_speed_at_contact_mps,
            reason: self.reason.clone(),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct FirstContact {
    time_s: f64,
    position_m: [f64; 3],
    speed_m_s: f64,
}

#[derive(Debug)]
struct Detector {
    config: EpisodeConfig,
    hand: Hand,
    contacts: Vec<HandContact>,
    first: Option<FirstContact>,
    approach_speed_m_s: f64,
    /// Step since which the ball has been held (within the hand, moving with it).
    held_since: Option<u64>,
    hold_steps: u64,
    max_steps: u64,
    ground_z_m: f64,
    radius_m: f64,
    /// Ball–hand friction μ of the grasp test.
    friction: f64,
}

/// Whether the touching contacts hold the ball in force closure with friction `mu`.
fn holds(contacts: &[HandContact], mu: f64) -> bool {
    let mut normals = [Vector3::zeros(); MAX_CONTACTS];
    let mut n = 0;
    for c in contacts.iter().filter(|c| c.touching()).take(MAX_CONTACTS) {
        normals[n] = c.normal;
        n += 1;
    }
    n >= 2 && force_closure(&normals[..n], mu)
}

/// One episode: world, scene, sensors and catch detector.
///
/// ```
/// use catchds_physics::{Scenario, Sim};
/// let robot = catchds_robot::Robot::default();
/// let mut sim = Sim::new(&robot, &Scenario::builtin("throw").unwrap(), 7).unwrap();
/// let hold = sim.hold_command();
/// for _ in 0..5 {
///     sim.step_control(&hold).unwrap();
/// }
/// assert!((sim.time_s() - 0.1).abs() < 1e-12);
/// let mut obs = Vec::new();
/// sim.drain_ball_observations(&mut obs);
/// assert_eq!(obs.len(), 9); // 100 Hz, measured at 0…80 ms, delivered 20 ms later
/// assert!(sim.outcome().is_none());
/// ```
pub struct Sim {
    scenario: Scenario,
    seed: u64,
    world: World,
    scene: SceneRuntime,
    sensors: Sensors,
    detector: Detector,
    outcome: Option<EpisodeEnd>,
}

/// Settled worlds of one robot, one per world configuration (at most [`SettledWorlds::KEPT`],
/// the oldest dropped first), from which [`Sim::from_settled`] copies each episode's world.
///
/// ```
/// use catchds_physics::{Scenario, SettledWorlds, Sim};
/// let robot = catchds_robot::Robot::default();
/// let throw = Scenario::builtin("throw").unwrap();
/// let mut worlds = SettledWorlds::new(&robot);
/// let fresh = Sim::new(&robot, &throw, 7).unwrap();
/// let copied = Sim::from_settled(&mut worlds, &throw, 7).unwrap();
/// assert_eq!(fresh.true_ball(), copied.true_ball());
/// ```
#[derive(Clone)]
pub struct SettledWorlds {
    robot: Robot,
    worlds: Vec<World>,
}

impl SettledWorlds {
    /// How many world configurations are kept.
    pub const KEPT: usize = 8;

    /// None yet, for `robot`.
    pub fn new(robot: &Robot) -> Self {
        SettledWorlds {
            robot: robot.clone(),
            worlds: Vec::new(),
        }
    }

    /// The robot of the worlds.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// A copy of the settled world for `config`, built with [`World::new`] on first use.
    pub fn world(&mut self, config: crate::WorldConfig) -> Result<World, PhysicsError> {
        if let Some(w) = self.worlds.iter().find(|w| *w.config() == config) {
            return Ok(w.clone());
        }
        let world = World::new(&self.robot, config)?;
        if self.worlds.len() == Self::KEPT {
            self.worlds.remove(0);
        }
        self.worlds.push(world.clone());
        Ok(world)
    }
}

impl Sim {
    /// Validates `scenario`, builds a fresh world for `robot` from it, draws the scene from
    /// `seed` and places the ball; the episode clock starts at 0.
    pub fn new(robot: &Robot, scenario: &Scenario, seed: u64) -> Result<Sim, PhysicsError> {
        scenario.validate()?;
        Self::in_world(World::new(robot, scenario.world)?, scenario, seed)
    }

    /// [`Sim::new`] for `worlds`' robot, in a copy of the settled world `worlds` keeps for
    /// the scenario's world configuration (built on its first use): the same episode, without
    /// the settle.
    pub fn from_settled(
        worlds: &mut SettledWorlds,
        scenario: &Scenario,
        seed: u64,
    ) -> Result<Sim, PhysicsError> {
        scenario.validate()?;
        Self::in_world(worlds.world(scenario.world)?, scenario, seed)
    }

    /// The episode of `scenario` and `seed` in `world`, a settled world at t = 0.
    fn in_world(mut world: World, scenario: &Scenario, seed: u64) -> Result<Sim, PhysicsError> {
        let robot = world.robot().clone();
        let root = Rng::new(seed);
        let mut scene_rng = root.fork(SCENE_STREAM);
        let scene = SceneRuntime::build(&scenario.scene, &mut world, &mut scene_rng)?;
        let mut sensors = Sensors::new(scenario.sensors, root.fork(SENSOR_STREAM));
        // The state at t = 0 is measured before anything moves.
        sensors.sample(world.steps(), &world);
        let e = &scenario.episode;
        let detector = Detector {
            config: e.clone(),
            hand: robot.hand().clone(),
            contacts: Vec::with_capacity(16),
            first: None,
            approach_speed_m_s: world.ball_state().velocity_m_s.norm(),
            held_since: None,
            hold_steps: (e.hold_s / PHYSICS_DT_S).round() as u64,
            max_steps: (scenario.max_duration_s() / PHYSICS_DT_S).round() as u64,
            ground_z_m: scenario.world.ground_z_m,
            radius_m: scenario.world.ball.radius_m,
            friction: scenario.world.hand.friction.max(scenario.world.ball.friction),
        };
        Ok(Sim {
            scenario: scenario.clone(),
            seed,
            world,
            scene,
            sensors,
            detector,
            outcome: None,
        })
    }

    /// The scenario this episode runs.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The episode's seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Episode time \[s\] (0 at the start).
    pub fn time_s(&self) -> f64 {
        self.world.time_s()
    }

    /// The world (joint state, palm pose, ball, contacts).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// [`World::inject_fault`] (feature `fault-injection`, for tests).
    #[cfg(feature = "fault-injection")]
    pub fn inject_fault(&mut self, reason: &str) {
        self.world.inject_fault(reason);
    }

    /// What the scene drew for this episode (throw, slope layout, wire motion).
    pub fn scene_init(&self) -> &SceneInit {
        &self.scene.init
    }

    /// Advances one 20 ms control period: 20 × (scene update, detector, 1 ms step,
    /// sensors). A non-finite command is refused with `Err(NonFiniteCommand)` *after* the
    /// period has been simulated with the last good command, like
    /// [`World::step_control`]; a [`PhysicsError::Fault`] stops the period where it
    /// happened and freezes the world.
    pub fn step_control(&mut self, command: &[f64; BOARD_DOF]) -> Result<(), PhysicsError> {
        let accepted = self.world.set_command(command);
        for _ in 0..STEPS_PER_CONTROL {
            let k = self.world.steps();
            self.scene.update(&mut self.world, k);
            self.detect(k);
            self.world.advance(1)?;
            // Measured at the end of the step, so a period from t to t + 20 ms delivers the
            // joint states of t + 10 and t + 20 ms: a controller answering the newest state
            // answers the state the next period starts from.
            self.sensors.sample(k + 1, &self.world);
        }
        accepted
    }

    /// The command in force (clamped into the limits): what a watchdog holds.
    pub fn hold_command(&self) -> [f64; BOARD_DOF] {
        *self.world.command()
    }

    /// Moves the ball observations delivered so far (measured, and their latency elapsed)
    /// into `out`, oldest first; stamps are measurement times (episode time).
    pub fn drain_ball_observations(&mut self, out: &mut Vec<BallObservation>) {
        self.sensors.drain_ball(self.world.steps(), out);
    }

    /// Moves the joint states sampled so far (100 Hz by default, stamped) into `out`.
    pub fn drain_joint_states(&mut self, out: &mut Vec<JointState>) {
        self.sensors.drain_joints(out);
    }

    /// How the episode ended, once it has.
    pub fn outcome(&self) -> Option<&EpisodeEnd> {
        self.outcome.as_ref()
    }

    /// The true ball state (no noise, no latency).
    pub fn true_ball(&self) -> BallState {
        self.world.ball_state()
    }

    /// Puts the ball somewhere else (tests, tools). A grasp is let go; a wire scene's rope
    /// stays attached; the outcome, if any, stays.
    pub fn set_ball(
        &mut self,
        position_m: Vector3<f64>,
        velocity_m_s: Vector3<f64>,
    ) -> Result<(), PhysicsError> {
        self.world.set_ball(position_m, velocity_m_s)?;
        self.detector.held_since = None;
        self.detector.approach_speed_m_s = velocity_m_s.norm();
        Ok(())
    }

    /// Whether the ball is held by the hand (the grasp joint exists).
    pub fn grasped(&self) -> bool {
        self.world.ball_grasped()
    }

    /// Whether a wire scene's ball still hangs on the wire.
    pub fn on_wire(&self) -> bool {
        self.scene.rope_attached()
    }

    /// Where the wire's anchor is (wire scenes) \[m\].
    pub fn anchor_position(&self) -> Option<Vector3<f64>> {
        self.scene.anchor_position(&self.world)
    }

    /// The header of [`Sim::write_trace_row`]'s CSV (no trailing newline): `t_s`, `q_<joint>`
    /// and `qd_<joint>` for the 16 board joints (the robot description's names), `ball_x..z`,
    /// `ball_vx..vz`, `palm_x..z`.
    pub fn trace_header(&self) -> String {
        let names = self.world.robot().description().board_joint_names();
        let mut h = String::from("t_s");
        for prefix in [",q_", ",qd_"] {
            for n in names {
                h.push_str(prefix);
                h.push_str(n);
            }
        }
        h.push_str(",ball_x,ball_y,ball_z,ball_vx,ball_vy,ball_vz,palm_x,palm_y,palm_z");
        h
    }

    /// Appends one CSV row for the current state, newline included: t, 16 q, 16 q̇, ball
    /// position and velocity, palm position (columns of [`Sim::trace_header`]). Floats use
    /// Rust's `{}` (shortest round trip), so identical bits give identical bytes.
    pub fn write_trace_row(&self, out: &mut String) {
        let js = self.world.joint_state();
        let b = self.world.ball_state();
        let palm = self.world.palm_pose().position_m;
        let _ = write!(out, "{}", self.time_s());
        let values = js
            .q_rad
            .iter()
            .chain(&js.qd_rad_s)
            .chain(b.position_m.iter())
            .chain(b.velocity_m_s.iter())
            .chain(palm.iter());
        for v in values {
            let _ = write!(out, ",{v}");
        }
        out.push('\n');
    }

    fn end(&mut self, outcome: Outcome, time_s: f64, reason: String) {
        let first = self.detector.first;
        self.outcome = Some(EpisodeEnd {
            outcome,
            time_s,
            contact_time_s: first.map(|f| f.time_s),
            catch_position_m: first.map(|f| f.position_m),
            ball_speed_at_contact_mps: first.map(|f| f.speed_m_s),
            reason,
        });
    }

    /// The catch detector at step `k` (contacts of the previous step, state at k ms).
    fn detect(&mut self, k: u64) {
        let t = k as f64 * PHYSICS_DT_S;
        let ball = self.world.ball_state();
        let d = &mut self.detector;
        d.contacts.clear();
        self.world.hand_contacts(&mut d.contacts);
        if d.first.is_none() {
            if d.contacts.iter().any(HandContact::touching) {
                let p = ball.position_m;
                d.first = Some(FirstContact {
                    time_s: t,
                    position_m: [p.x, p.y, p.z],
                    speed_m_s: d.approach_speed_m_s,
                });
            } else if d.contacts.is_empty() {
                // Not even a speculative contact yet: the solver has not slowed the ball.
                d.approach_speed_m_s = ball.velocity_m_s.norm();
            }
        }
        let closure = 1.0 - d.hand.grasp_of(self.world.hand_q()).unwrap_or(1.0);
        let c = &d.config;
        if !self.world.ball_grasped() {
            if closure >= c.grasp_min_closure && holds(&d.contacts, d.friction) {
                self.world.grasp_ball();
                self.scene.on_grasp(&mut self.world);
                self.detector.held_since = Some(k);
            }
        } else if closure < c.release_closure {
            self.world.release_ball();
            d.held_since = None;
        } else {
            let palm = self.world.palm_pose().position_m;
            let rel_v = ball.velocity_m_s - self.world.palm_point_velocity(&ball.position_m);
            let with_hand =
                (ball.position_m - palm).norm() <= c.hold_radius_m && rel_v.norm() <= c.hold_speed_m_s;
            if !with_hand {
                d.held_since = Some(k);
            } else if self.outcome.is_none()
                && let Some(since) = d.held_since
                && k - since >= d.hold_steps
            {
                let reason = format!("ball held in the closed hand for {} s", c.hold_s);
                self.end(Outcome::Caught, t, reason);
            }
        }
        if self.outcome.is_some() {
            return;
        }
        let d = &self.detector;
        let (lo, hi) = (&d.config.bounds_min_m, &d.config.bounds_max_m);
        let p = ball.position_m;
        // A contact only counts near the ground: after a `set_ball` the narrow phase still
        // holds the previous step's pairs.
        let on_ground = self.world.ball_touches_ground() && p.z < d.ground_z_m + d.radius_m + 0.01;
        if on_ground || p.z < d.ground_z_m + d.radius_m - 0.005 {
            self.end(Outcome::Missed, t, "ball hit the ground".into());
        } else if (0..3).any(|i| p[i] < lo[i] || p[i] > hi[i]) {
            self.end(Outcome::Missed, t, "ball left the scene".into());
        } else if k >= d.max_steps {
            let reason = format!("time limit of {} s reached", self.scenario.max_duration_s());
            self.end(Outcome::Missed, t, reason);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::HandPart;

    fn contact(part: HandPart, n: [f64; 3], gap_m: f64) -> HandContact {
        HandContact {
            part,
            normal: Vector3::from(n).normalize(),
            gap_m,
        }
    }

    #[test]
    fn a_grasp_needs_touching_contacts_in_force_closure() {
        let palm = contact(HandPart::Palm, [0.0, 0.0, 1.0], 0.0);
        let over = contact(HandPart::Finger(3), [-0.9, 0.0, -0.2], -0.0002);
        let beside = contact(HandPart::Finger(3), [-0.9, 0.0, 0.3], 0.0);
        let other_side = contact(HandPart::Finger(9), [-0.9, -0.4, 0.3], 0.0);
        let this_side = contact(HandPart::Finger(5), [-0.9, 0.4, 0.1], 0.0);
        assert!(holds(&[palm, over], 1.0));
        assert!(
            !holds(&[palm, beside], 1.0),
            "a finger pushing up with the palm is no grasp"
        );
        assert!(
            !holds(&[palm, this_side, other_side], 1.0),
            "all push it back: it rolls out"
        );
        let thumb = contact(HandPart::Finger(1), [0.3, -0.9, 0.1], 0.0);
        assert!(
            holds(&[palm, this_side, beside, thumb], 1.0),
            "the thumb from the side closes it"
        );
        assert!(!holds(&[over], 1.0), "one contact");
        assert!(!holds(&[palm, over], 0.05), "slippery");
        let speculative = contact(HandPart::Finger(3), [-0.9, 0.0, -0.2], 0.0015);
        assert!(
            !holds(&[palm, speculative], 1.0),
            "a finger 1.5 mm away does not touch"
        );
    }
}
