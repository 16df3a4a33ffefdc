//! The tactile skin's rolling resistance (see [`crate::SkinConfig`] and `physics/CONTACT.md`).

use super::*;

/// Farther than this from the palm origin the ball cannot touch the hand (the palm box and
/// the longest finger reach about 0.12 m from it, the ball's radius adds 0.033 m) \[m\].
const SKIN_REACH_M: f64 = 0.2;

impl World {
    /// The skin's rolling resistance for the coming step: a couple on the ball, added as a
    /// torque to Rapier's step (which the contacts then share out between the ball's spin
    /// and its speed), from each hand part the ball pressed on in the step just taken.
    /// Nothing while the ball is grasped, far from the hand, or with a rigid skin.
    pub(super) fn skin_before_step(&mut self) {
        let skin = self.config.hand.skin;
        if skin.rolling_resistance <= 0.0 || !self.ball_near_hand() {
            self.skin_impulses.clear();
            return;
        }
        let r = self.config.ball.radius_m;
        let m = self.config.ball.mass_kg;
        let m_eff = 1.4 * m;
        let dt = PHYSICS_DT_S;
        // The force on the ball other than its contacts: gravity and drag.
        let v = from_vec(self.bodies[self.ball].linvel());
        let force = (from_vec(self.gravity) + drag_acceleration(self.drag_k, &v)) * m;
        let mut couple = Vector3::zeros();
        let mut pressed = Vec::with_capacity(self.skin_impulses.capacity());
        for (part, body) in self.skin_parts(skin.on_fingers) {
            if part == self.palm_collider && skin.no_roll_bound {
                continue;
            }
            let Some((n, impulse)) = self.pressing(part) else {
                continue;
            };
            pressed.push((part, impulse));
            // N: the smaller of the last two steps' impulses, so that a landing's impact
            // does not stand for the contact after it (which may be lifting off). (Rapier
            // reports the last substep's impulse: with more than one solver iteration N
            // is underestimated by their number.) Each part asks for the whole of the
            // tangential pull; each is bounded by its own N.
            let earlier = self
                .skin_impulses
                .iter()
                .find(|(p, _)| *p == part)
                .map_or(0.0, |(_, i)| *i);
            let bound = skin.rolling_resistance * r * impulse.min(earlier);
            if bound <= 0.0 {
                continue;
            }
            // The rolling motion relative to the part, u = r n × (ω − ω_part): the centre's
            // speed along the surface this spin rolls it at; and what the other forces
            // would add to it in this step, F_t dt / m_eff (m_eff = m + I/r² = 7/5 m, a
            // solid sphere as Rapier's ball is).
            let spin = from_vec(self.bodies[self.ball].angvel()) - from_vec(self.bodies[body].angvel());
            let along = force - n * n.dot(&force);
            let du = -(n.cross(&spin) * r + along * (dt / m_eff));
            // The angular impulse that makes that change under the rolling contact, at
            // most μ_r r N dt.
            let wanted = du.cross(&n) * (r * m_eff);
            let size = wanted.norm();
            if size > 0.0 {
                couple += wanted * (size.min(bound) / size / dt);
            }
        }
        self.skin_impulses = pressed;
        if couple != Vector3::zeros() {
            self.bodies[self.ball].add_torque(to_vec(&couple), true);
        }
    }

    /// The upper bound of [`crate::SkinConfig::no_roll_bound`]: after the step, the ball's
    /// spin is the palm's wherever it touches the palm.
    pub(super) fn skin_after_step(&mut self) {
        if !self.config.hand.skin.no_roll_bound || !self.ball_near_hand() {
            return;
        }
        if self.pressing(self.palm_collider).is_some() {
            let spin = self.bodies[self.palm_body].angvel();
            self.bodies[self.ball].set_angvel(spin, true);
        }
    }

    /// Whether the ball is free and close enough to touch the hand.
    fn ball_near_hand(&self) -> bool {
        let ball_at = from_vec(self.bodies[self.ball].translation());
        let palm_at = from_vec(self.bodies[self.palm_body].translation());
        self.grasp.is_none() && (ball_at - palm_at).norm() <= SKIN_REACH_M
    }

    /// The hand's skinned colliders and their bodies: the palm, then the awake finger
    /// segments if `fingers`.
    fn skin_parts(&self, fingers: bool) -> Vec<(ColliderHandle, RigidBodyHandle)> {
        let mut parts = vec![(self.palm_collider, self.palm_body)];
        if fingers && self.fingers_awake {
            parts.extend(
                self.finger_colliders
                    .iter()
                    .copied()
                    .zip(self.finger_bodies.iter().copied()),
            );
        }
        parts
    }

    /// The unit normal from the ball's centre towards `part` and the summed normal impulse
    /// \[N·s\] of their touching contacts in the last step, if they pressed on each other.
    fn pressing(&self, part: ColliderHandle) -> Option<(Vector3<f64>, f64)> {
        let pair = self.narrow_phase.contact_pair(self.ball_collider, part)?;
        // Rapier's manifold normal points from collider1 to collider2.
        let sign = if pair.collider1 == self.ball_collider {
            1.0
        } else {
            -1.0
        };
        let mut normal = Vector3::zeros();
        let mut impulse = 0.0;
        for m in pair.manifolds() {
            let pressed: f64 = m
                .points
                .iter()
                .filter(|p| (p.dist as f64) <= TOUCH_DISTANCE_M)
                .map(|p| p.data.impulse as f64)
                .sum();
            if pressed > 0.0 {
                normal += from_vec(m.data.normal) * (sign * pressed);
                impulse += pressed;
            }
        }
        let n = normal.try_normalize(1e-9)?;
        (impulse > 0.0).then_some((n, impulse))
    }
}
