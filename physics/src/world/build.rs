//! Building the world: the torso, the arm multibody from the robot's link frames, the palm,
//! the finger segments, the ground and the ball, in that order (Rapier's handles, and so
//! every step after, depend on the order of insertion), then the settle.

use super::*;
use crate::config::HandConfig;
use catchds_robot::ArmDescription;
use catchds_robot::kinematics::JointVector;
use rapier3d::geometry::BvhOptimizationStrategy;

/// The sets a world is built into.
struct Sets {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    multibody_joints: MultibodyJointSet,
}

/// What [`Sets::insert_arm`] built.
struct Arm {
    joints: [MultibodyJointHandle; ARM_DOF],
    /// Each arm joint's DH offset (multibody angle = joint angle + offset).
    offsets: [f64; ARM_DOF],
    /// The last link: the hand.
    palm_body: RigidBodyHandle,
}

/// Frame before chain link k (k = 0..=10) with the torso at its blocking values and the arm
/// at `rest`, and each link's constant DH transform.
fn link_frames(arm: &ArmDescription, rest: &JointVector) -> (Vec<Isometry3<f64>>, Vec<Isometry3<f64>>) {
    let b = &arm.base;
    let base_rot = Matrix3::new(
        b[0][0], b[0][1], b[0][2], b[1][0], b[1][1], b[1][2], b[2][0], b[2][1], b[2][2],
    );
    let base = Isometry3::from_parts(
        Translation3::new(b[0][3], b[1][3], b[2][3]),
        UnitQuaternion::from_matrix(&base_rot),
    );
    let consts: Vec<Isometry3<f64>> = arm
        .links
        .iter()
        .map(|l| dh_constant(l.a_m, l.d_m, l.alpha_rad))
        .collect();
    let mut frames = vec![base];
    for (k, link) in arm.links.iter().enumerate() {
        let theta = rest[k] + link.offset_rad;
        let next = frames[k] * rz(theta) * consts[k];
        frames.push(next);
    }
    (consts, frames)
}

/// The palm's and the fingers' contact material.
fn hand_material(hc: &HandConfig, b: ColliderBuilder) -> ColliderBuilder {
    b.density(0.0)
        .friction(hc.friction as f32)
        .friction_combine_rule(CoefficientCombineRule::Max)
        .restitution(hc.restitution as f32)
        .restitution_combine_rule(CoefficientCombineRule::Min)
}

/// A massless box of the robot's body, half extents `h` at `at`.
fn body_box(h: [f32; 3], at: [f32; 3]) -> ColliderBuilder {
    ColliderBuilder::cuboid(h[0], h[1], h[2])
        .translation(Vector::new(at[0], at[1], at[2]))
        .collision_groups(groups(G_ROBOT, G_BALL))
        .density(0.0)
}

fn fault(reason: String) -> PhysicsError {
    PhysicsError::Fault { time_s: 0.0, reason }
}

impl Sets {
    /// The torso as the multibody's fixed root at `frame` (after the torso links), with the
    /// chest, head, pelvis and legs as static shapes down to the ground at `ground_z_m`.
    fn insert_torso(&mut self, frame: &Isometry3<f64>, ground_z_m: f64) -> RigidBodyHandle {
        let root = self.bodies.insert(RigidBodyBuilder::fixed().pose(to_pose(frame)));
        // Chest (shoulders at y = ±0.11, z ≈ 0.175), head, pelvis and legs.
        self.colliders
            .insert(body_box([0.06, 0.07, 0.12], [-0.02, 0.0, 0.14]));
        self.colliders.insert(
            ColliderBuilder::ball(0.07)
                .translation(Vector::new(-0.02, 0.0, 0.36))
                .collision_groups(groups(G_ROBOT, G_BALL)),
        );
        let legs_half_z = ((-ground_z_m - 0.02) * 0.5).max(0.01) as f32;
        self.colliders.insert(body_box(
            [0.05, 0.08, legs_half_z],
            [-0.01, 0.0, -0.02 - legs_half_z],
        ));
        root
    }

    /// The seven arm links on `root`, each a body at its rest frame with a capsule from
    /// its joint to the next, and a motorised revolute joint within the board limits.
    fn insert_arm(
        &mut self,
        root: RigidBodyHandle,
        arm: &ArmDescription,
        (consts, frames): (&[Isometry3<f64>], &[Isometry3<f64>]),
        rest: &JointVector,
        limits: &[JointLimit],
        motor: &crate::config::MotorConfig,
    ) -> Result<Arm, PhysicsError> {
        let robot_groups = groups(G_ROBOT, G_BALL);
        let axis_to_z = Rotation::from_rotation_y(-std::f32::consts::FRAC_PI_2); // maps x → z
        let mut parent = root;
        let mut joints = Vec::with_capacity(ARM_DOF);
        let mut offsets = [0.0; ARM_DOF];
        let mut palm_body = root;
        for i in 0..ARM_DOF {
            let k = TORSO_DOF + i;
            let link = &arm.links[k];
            offsets[i] = link.offset_rad;
            // Joint origin in this body's frame: M⁻¹ · 0.
            let m_inv = consts[k].inverse();
            let joint_origin = m_inv.translation.vector;
            let len = joint_origin.norm();
            let com = joint_origin * 0.5;
            let mass = LINK_MASS_KG[i];
            let r = LINK_RADIUS_M[i];
            // Solid rod of length len and radius r, isotropic bound: sane and never tiny.
            let inertia = (mass * (0.4 * r * r + len * len / 12.0)).max(1e-4);
            let body = self.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(to_pose(&frames[k + 1]))
                    .can_sleep(false)
                    .additional_mass_properties(MassProperties::new(
                        to_vec(&com),
                        mass as f32,
                        Vector::splat(inertia as f32),
                    )),
            );
            if len >= 0.005 && i + 1 < ARM_DOF {
                self.colliders.insert_with_parent(
                    ColliderBuilder::capsule_from_endpoints(to_vec(&joint_origin), Vector::ZERO, r as f32)
                        .density(0.0)
                        .collision_groups(robot_groups),
                    body,
                    &mut self.bodies,
                );
            } else if i == 0 {
                self.colliders.insert_with_parent(
                    ColliderBuilder::ball(r as f32)
                        .density(0.0)
                        .collision_groups(robot_groups),
                    body,
                    &mut self.bodies,
                );
            }
            let lim = limits[i];
            let frame2 = to_pose(&m_inv) * Pose::from_rotation(axis_to_z);
            let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                .local_frame1(Pose::from_rotation(axis_to_z))
                .local_frame2(frame2)
                .limits(
                    JointAxis::AngX,
                    [
                        (lim.min_rad + link.offset_rad) as f32,
                        (lim.max_rad + link.offset_rad) as f32,
                    ],
                )
                .set_motor(
                    JointAxis::AngX,
                    (rest[k] + link.offset_rad) as f32,
                    0.0,
                    motor.stiffness as f32,
                    motor.damping as f32,
                )
                .motor_max_force(JointAxis::AngX, motor.max_torque_nm[i] as f32)
                .contacts_enabled(false)
                .build();
            let handle = self
                .multibody_joints
                .insert(parent, body, joint, true)
                .ok_or_else(|| fault(format!("Rapier refused the multibody joint of link {i}")))?;
            joints.push(handle);
            parent = body;
            palm_body = body;
        }
        let joints: [MultibodyJointHandle; ARM_DOF] =
            joints.try_into().map_err(|_| fault("arm joint count".into()))?;
        Ok(Arm {
            joints,
            offsets,
            palm_body,
        })
    }

    /// The palm box on the hand link, its outer face on the palm plane z = 0.
    fn insert_palm(&mut self, palm_body: RigidBodyHandle, hc: &HandConfig) -> ColliderHandle {
        self.colliders.insert_with_parent(
            hand_material(
                hc,
                ColliderBuilder::cuboid(
                    hand::PALM_HALF_M[0] as f32,
                    hand::PALM_HALF_M[1] as f32,
                    hand::PALM_HALF_M[2] as f32,
                ),
            )
            .translation(to_vec(&Vector3::from(hand::PALM_CENTRE_M)))
            .collision_groups(groups(G_ROBOT, G_BALL)),
            palm_body,
            &mut self.bodies,
        )
    }

    /// Multibody coordinates start at 0 (θ = 0); moves them to the rest posture. The first
    /// forward kinematics makes the multibody see its root as fixed (0 dofs, not 6).
    fn pose_at_rest(&mut self, arm: &Arm, rest: &JointVector) -> Result<(), PhysicsError> {
        let mut link_dofs = [(0usize, 0usize); ARM_DOF];
        for (i, h) in arm.joints.iter().enumerate() {
            let (mb, id) = self
                .multibody_joints
                .get(*h)
                .ok_or_else(|| fault(format!("arm joint {i} is not in a multibody")))?;
            link_dofs[i] = (id, mb.ndofs());
        }
        if let Some((mb, _)) = self.multibody_joints.get_mut(arm.joints[0]) {
            mb.forward_kinematics(&self.bodies, true);
            let mut disp = vec![0.0f32; mb.ndofs()];
            for (i, (id, _)) in link_dofs.iter().enumerate() {
                if let Some(link) = mb.link(*id) {
                    disp[link.assembly_id()] = (rest[TORSO_DOF + i] + arm.offsets[i]) as f32;
                }
            }
            mb.apply_displacements(&disp);
            mb.forward_kinematics(&self.bodies, false);
            mb.update_rigid_bodies(&mut self.bodies, true);
        }
        Ok(())
    }

    /// Finger segments: kinematic bodies at the palm pose composed with the segment poses
    /// of `hand_q`.
    fn insert_fingers(
        &mut self,
        palm_body: RigidBodyHandle,
        hc: &HandConfig,
        hand_q: &[f64; HAND_DOF],
    ) -> (Vec<RigidBodyHandle>, Vec<ColliderHandle>) {
        let palm = from_pose(self.bodies[palm_body].position());
        let segs = hand::segment_poses(hand_q);
        let mut bodies = Vec::new();
        let mut colliders = Vec::new();
        for k in 0..hand::SEGMENTS {
            let body = self.bodies.insert(
                RigidBodyBuilder::kinematic_position_based()
                    .pose(to_pose(&(palm * segs[k])))
                    .can_sleep(false),
            );
            let c = self.colliders.insert_with_parent(
                hand_material(
                    hc,
                    ColliderBuilder::capsule_from_endpoints(
                        Vector::ZERO,
                        Vector::new(hand::SEGMENT_LENGTH_M[k] as f32, 0.0, 0.0),
                        hand::SEGMENT_RADIUS_M[k] as f32,
                    ),
                )
                .collision_groups(groups(G_HAND, G_BALL)),
                body,
                &mut self.bodies,
            );
            bodies.push(body);
            colliders.push(c);
        }
        (bodies, colliders)
    }

    /// The ground: a slab whose top face is z = `ground_z_m`.
    fn insert_ground(&mut self, ground_z_m: f64) -> ColliderHandle {
        self.colliders.insert(
            ColliderBuilder::cuboid(20.0, 20.0, 0.5)
                .translation(Vector::new(0.0, 0.0, ground_z_m as f32 - 0.5))
                .friction(0.8)
                .restitution(0.6)
                .collision_groups(groups(G_ENV, G_BALL)),
        )
    }

    /// The ball, parked on the ground 1 m in front.
    fn insert_ball(&mut self, config: &WorldConfig) -> (RigidBodyHandle, ColliderHandle) {
        let bc = &config.ball;
        let ball = self.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(-1.0, 0.0, (config.ground_z_m + bc.radius_m) as f32))
                .ccd_enabled(true)
                .can_sleep(false),
        );
        let collider = self.colliders.insert_with_parent(
            ColliderBuilder::ball(bc.radius_m as f32)
                .mass(bc.mass_kg as f32)
                .restitution(bc.restitution as f32)
                .friction(bc.friction as f32)
                .collision_groups(BALL_GROUPS),
            ball,
            &mut self.bodies,
        );
        (ball, collider)
    }
}

impl World {
    /// Builds the world for `robot`'s arm, arm at the rest posture
    /// (−30°, 30°, 0, 45°, 0, 0, 0), hand open, ball parked on the ground 1 m in front, then
    /// holds that posture for `settle_s` (motors switched on before the clock starts) and
    /// sets the clock to 0.
    pub fn new(robot: &Robot, config: WorldConfig) -> Result<Self, PhysicsError> {
        config.validate()?;
        let rest = robot.kinematics().rest();
        let limits = *robot.board_limits();
        let description = robot.description();
        let (consts, frames) = link_frames(&description.arm, &rest);
        let mut sets = Sets {
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            multibody_joints: MultibodyJointSet::new(),
        };
        let root = sets.insert_torso(&frames[TORSO_DOF], config.ground_z_m);
        let arm = sets.insert_arm(
            root,
            &description.arm,
            (&consts, &frames),
            &rest,
            &limits,
            &config.motor,
        )?;
        let hc = &config.hand;
        let palm_collider = sets.insert_palm(arm.palm_body, hc);
        sets.pose_at_rest(&arm, &rest)?;
        let hand = &description.hand;
        let hand_q: [f64; HAND_DOF] = std::array::from_fn(|j| limits[ARM_DOF + j].clamp(hand.open_rad[j]));
        let (finger_bodies, finger_colliders) = if hc.fingers {
            sets.insert_fingers(arm.palm_body, hc, &hand_q)
        } else {
            (Vec::new(), Vec::new())
        };
        let ground_collider = sets.insert_ground(config.ground_z_m);
        let (ball, ball_collider) = sets.insert_ball(&config);

        let params = IntegrationParameters {
            dt: PHYSICS_DT_S as f32,
            num_solver_iterations: config.solver_iterations,
            length_unit: LENGTH_UNIT,
            contact_recycling: false,
            contact_softness: rapier3d::dynamics::SpringCoefficients::new(
                hc.skin.contact_frequency_hz as f32,
                hc.skin.contact_damping_ratio as f32,
            ),
            ..IntegrationParameters::default()
        };
        let command = catchds_robot::kinematics::board_vector(&rest, &hand_q);
        let ramp = catchds_robot::kinematics::arm_joints(&rest);
        let mut world = Self {
            robot: robot.clone(),
            gravity: Vector::new(0.0, 0.0, -config.gravity_m_s2 as f32),
            drag_k: config.ball.drag_per_mass(),
            config,
            params,
            pipeline: super::Workspace(PhysicsPipeline::new()),
            islands: IslandManager::new(),
            // About 20 colliders, nearly all on the arm: the tree's incremental
            // re-optimisation each step (for large scenes) cost 1.5 % of a throw's step and
            // changes no result here (seed-1 demo and traces byte-identical).
            broad_phase: BroadPhaseBvh::with_optimization_strategy(BvhOptimizationStrategy::None),
            narrow_phase: NarrowPhase::new(),
            bodies: sets.bodies,
            colliders: sets.colliders,
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: sets.multibody_joints,
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            arm_joints: arm.joints,
            palm_body: arm.palm_body,
            palm_collider,
            finger_bodies,
            finger_colliders,
            fingers_awake: true,
            ball,
            ball_collider,
            ground_collider,
            grasp: None,
            skin_impulses: Vec::new(),
            offsets: arm.offsets,
            limits,
            hand_speed_rad_s: hand.speed_rad_s,
            command,
            ramp,
            bias: [0.0; ARM_DOF],
            hand_q,
            hand_qd: [0.0; HAND_DOF],
            steps: 0,
            fault: None,
        };
        // Motors on, holding the rest posture until the integral terms carry the gravity
        // load; the clock starts after that.
        let settle_steps = (world.config.settle_s / PHYSICS_DT_S).round() as usize;
        world.advance(settle_steps)?;
        world.steps = 0;
        Ok(world)
    }
}
