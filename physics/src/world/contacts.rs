//! The ball and the hand: contacts, ground contact, the grasp joint.

use super::*;

impl World {
    /// Appends every ball–hand contact manifold the solver used in the last step to `out`
    /// (palm first, then the finger segments in order), speculative ones included: those
    /// with [`HandContact::gap_m`] ≤ [`TOUCH_DISTANCE_M`] touch
    /// ([`HandContact::touching`]). Empty while the ball is held by the grasp joint
    /// (ball–hand contacts are off then, see [`World::grasp_ball`]).
    pub fn hand_contacts(&self, out: &mut Vec<HandContact>) {
        let parts = std::iter::once((HandPart::Palm, self.palm_collider)).chain(
            self.finger_colliders
                .iter()
                .enumerate()
                .map(|(k, c)| (HandPart::Finger(k), *c)),
        );
        for (part, c) in parts {
            let Some(pair) = self.narrow_phase.contact_pair(self.ball_collider, c) else {
                continue;
            };
            // Rapier's manifold normal points from collider1 to collider2.
            let sign = if pair.collider1 == self.ball_collider {
                -1.0
            } else {
                1.0
            };
            for m in pair.manifolds() {
                let Some(gap) = m
                    .data
                    .solver_contacts
                    .iter()
                    .map(|c| c.dist as f64)
                    .reduce(f64::min)
                else {
                    continue;
                };
                let n = from_vec(m.data.normal) * sign;
                if n.norm() > 0.5 {
                    out.push(HandContact {
                        part,
                        normal: n.normalize(),
                        gap_m: gap,
                    });
                }
            }
        }
    }

    /// Whether the ball touched the ground in the last step (a contact within
    /// [`TOUCH_DISTANCE_M`]).
    pub fn ball_touches_ground(&self) -> bool {
        self.narrow_phase
            .contact_pair(self.ball_collider, self.ground_collider)
            .is_some_and(|p| p.manifolds().iter().any(touching))
    }

    /// Whether the ball is held by the grasp joint.
    pub fn ball_grasped(&self) -> bool {
        self.grasp.is_some()
    }

    /// Holds the ball in the hand: a fixed impulse joint between the palm body and the ball
    /// at their current relative pose, and ball–hand contacts switched off (the joint is the
    /// grasp; the kinematic fingers would otherwise keep squeezing the ball out). Only
    /// [`crate::Sim`]'s catch detector calls this, when the touching hand contacts hold the ball in
    /// force closure ([`crate::grasp`]). No-op if already held.
    pub fn grasp_ball(&mut self) {
        if self.grasp.is_some() {
            return;
        }
        let palm = from_pose(self.bodies[self.palm_body].position());
        let ball = from_pose(self.bodies[self.ball].position());
        let joint = rapier3d::dynamics::FixedJointBuilder::new()
            .local_frame1(to_pose(&(palm.inverse() * ball)))
            .local_frame2(Pose::IDENTITY)
            .contacts_enabled(false)
            .build();
        self.grasp = Some(self.impulse_joints.insert(self.palm_body, self.ball, joint, true));
        self.colliders[self.ball_collider].set_collision_groups(GRASPED_BALL_GROUPS);
    }

    /// Lets a grasped ball go: removes the grasp joint and switches ball–hand contacts back
    /// on. No-op if the ball is not held.
    pub fn release_ball(&mut self) {
        if let Some(h) = self.grasp.take() {
            self.impulse_joints.remove(h, true);
            self.colliders[self.ball_collider].set_collision_groups(BALL_GROUPS);
        }
    }

    /// Disables (or re-enables) the ball body: a disabled ball neither moves nor collides
    /// (for benchmarks that measure the arm alone).
    pub(crate) fn set_ball_enabled(&mut self, enabled: bool) {
        self.bodies[self.ball].set_enabled(enabled);
    }

    /// Adds a static box of half-extents `half_m` at `pose` (root frame) that the ball
    /// touches (scene geometry: slopes, rails, obstacles).
    pub(crate) fn add_fixed_cuboid(
        &mut self,
        pose: &Isometry3<f64>,
        half_m: &Vector3<f64>,
        friction: f64,
        restitution: f64,
    ) -> ColliderHandle {
        self.colliders.insert(
            ColliderBuilder::cuboid(half_m.x as f32, half_m.y as f32, half_m.z as f32)
                .position(to_pose(pose))
                .friction(friction as f32)
                .restitution(restitution as f32)
                .collision_groups(groups(G_ENV, G_BALL)),
        )
    }

    /// Adds a static cylinder (axis along the pose's local y) that the ball touches.
    pub(crate) fn add_fixed_cylinder(
        &mut self,
        pose: &Isometry3<f64>,
        half_height_m: f64,
        radius_m: f64,
        friction: f64,
        restitution: f64,
    ) -> ColliderHandle {
        self.colliders.insert(
            ColliderBuilder::cylinder(half_height_m as f32, radius_m as f32)
                .position(to_pose(pose))
                .friction(friction as f32)
                .restitution(restitution as f32)
                .collision_groups(groups(G_ENV, G_BALL)),
        )
    }

    /// Adds a kinematic body without collider at `position_m` (a rope anchor).
    pub(crate) fn add_anchor(&mut self, position_m: &Vector3<f64>) -> RigidBodyHandle {
        self.bodies.insert(
            RigidBodyBuilder::kinematic_position_based()
                .translation(to_vec(position_m))
                .can_sleep(false),
        )
    }

    /// Where the anchor `h` is to be at the end of the next step.
    pub(crate) fn move_anchor(&mut self, h: RigidBodyHandle, position_m: &Vector3<f64>) {
        self.bodies[h].set_next_kinematic_translation(to_vec(position_m));
    }

    /// Position of a body \[m\], root frame.
    pub(crate) fn body_position(&self, h: RigidBodyHandle) -> Vector3<f64> {
        from_vec(self.bodies[h].translation())
    }

    /// Ties the ball's centre to `anchor` with a rope of `length_m` (a Rapier rope joint:
    /// at most `length_m` apart, slack allowed).
    pub(crate) fn attach_rope(&mut self, anchor: RigidBodyHandle, length_m: f64) -> ImpulseJointHandle {
        let rope = rapier3d::dynamics::RopeJointBuilder::new(length_m as f32)
            .contacts_enabled(false)
            .build();
        self.impulse_joints.insert(anchor, self.ball, rope, true)
    }

    /// Removes an impulse joint (e.g. the rope when the ball is grasped).
    pub(crate) fn remove_joint(&mut self, h: ImpulseJointHandle) {
        self.impulse_joints.remove(h, true);
    }

    /// Number of collider pairs the narrow phase tracks (bounding boxes overlapping, touching
    /// or not). Robot parts never pair with each other, so this counts pairs with the ball.
    pub fn contact_pair_count(&self) -> usize {
        self.narrow_phase.contact_pairs().count()
    }

    /// Number of contact pairs with at least one active contact after the last step.
    pub fn active_contacts(&self) -> usize {
        self.narrow_phase
            .contact_pairs()
            .filter(|p| p.has_any_active_contact())
            .count()
    }
}
