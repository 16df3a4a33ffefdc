//! The world's solid parts as they are simulated, for drawing ([`World::parts`]): each
//! collider but the ball's, its shape, its pose on the body it rides, and which body that is.
//! A viewer poses the arm's and the fingers' parts from a joint state alone
//! ([`Attach::frame`]), so a remote system, whose world it cannot see, is drawn as the
//! physics builds it.

use super::*;
use catchds_robot::kinematics::ArmKinematics;

/// A collider's shape, in its own frame \[m\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box of these half extents, centred.
    Cuboid {
        /// Half extents along x, y, z.
        half_m: [f64; 3],
    },
    /// A capsule between two points.
    Capsule {
        /// One end of the axis.
        a_m: [f64; 3],
        /// The other end.
        b_m: [f64; 3],
        /// Radius.
        radius_m: f64,
    },
    /// A sphere, centred.
    Sphere {
        /// Radius.
        radius_m: f64,
    },
    /// A cylinder along its local y, centred.
    Cylinder {
        /// Half its height.
        half_height_m: f64,
        /// Radius.
        radius_m: f64,
    },
}

/// The body a part rides on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Attach {
    /// Fixed in the root frame: the torso, the ground, a scene's slope, rails and obstacles.
    Fixed,
    /// Arm link `i` (0 = shoulder pitch … 6 = wrist yaw, whose body carries the palm).
    ArmLink(usize),
    /// Finger segment `k` ([`hand::SEGMENT_NAMES`] order), whose frame is the palm's
    /// composed with [`hand::segment_poses`].
    Finger(usize),
}

impl Attach {
    /// The body's pose (root frame) for the board joint values `q` (7 arm joints, then the
    /// 9 hand joints \[rad\]), with the torso at `kin`'s blocking values: the physics places
    /// the arm links at these frames (joint angle plus DH offset) and the fingers on the
    /// palm by the hand model.
    pub fn frame(self, kin: &ArmKinematics, q: &[f64; BOARD_DOF]) -> Isometry3<f64> {
        match self {
            Attach::Fixed => Isometry3::identity(),
            Attach::ArmLink(i) => frame_after(kin, q, TORSO_DOF + i),
            Attach::Finger(k) => {
                let palm = frame_after(kin, q, TORSO_DOF + ARM_DOF - 1);
                let mut hand_q = [0.0; HAND_DOF];
                hand_q.copy_from_slice(&q[ARM_DOF..]);
                palm * hand::segment_poses(&hand_q)[k]
            }
        }
    }
}

/// The frame after chain link `k` for the arm joints of `q` and the torso at its blocking
/// values.
fn frame_after(kin: &ArmKinematics, q: &[f64; BOARD_DOF], k: usize) -> Isometry3<f64> {
    let mut chain = kin.rest();
    for i in 0..ARM_DOF {
        chain[TORSO_DOF + i] = q[i];
    }
    let f = &kin.link_frames(&chain)[k + 1];
    Isometry3::from_parts(
        Translation3::from(f.position_m),
        UnitQuaternion::from_matrix(&f.rotation),
    )
}

/// One collider of the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    /// A name for it: `torso/0`, `link3`, `palm`, `index_distal`, `ground`, `scene/0`, ….
    pub name: String,
    /// The body it rides on.
    pub attach: Attach,
    /// Its pose in that body's frame (root frame when [`Attach::Fixed`]).
    pub local: Isometry3<f64>,
    /// Its shape.
    pub shape: Shape,
}

fn shape_of(c: &rapier3d::geometry::Collider) -> Option<Shape> {
    let s = c.shape();
    let arr = |v: Vector| [v.x as f64, v.y as f64, v.z as f64];
    if let Some(b) = s.as_cuboid() {
        return Some(Shape::Cuboid {
            half_m: arr(b.half_extents),
        });
    }
    if let Some(cap) = s.as_capsule() {
        return Some(Shape::Capsule {
            a_m: arr(cap.segment.a),
            b_m: arr(cap.segment.b),
            radius_m: cap.radius as f64,
        });
    }
    if let Some(b) = s.as_ball() {
        return Some(Shape::Sphere {
            radius_m: b.radius as f64,
        });
    }
    s.as_cylinder().map(|cyl| Shape::Cylinder {
        half_height_m: cyl.half_height as f64,
        radius_m: cyl.radius as f64,
    })
}

impl World {
    /// Every collider of the world but the ball's, in insertion order: the torso, the arm
    /// links, the palm, the finger segments, the ground, then the scene's fixed parts.
    pub fn parts(&self) -> Vec<Part> {
        let link_bodies: Vec<Option<RigidBodyHandle>> = self
            .arm_joints
            .iter()
            .map(|h| {
                self.multibody_joints
                    .get(*h)
                    .and_then(|(mb, id)| mb.link(id).map(|l| l.rigid_body_handle()))
            })
            .collect();
        let (mut torso, mut scene) = (0, 0);
        let mut out = Vec::new();
        for (handle, c) in self.colliders.iter() {
            if handle == self.ball_collider {
                continue;
            }
            let Some(shape) = shape_of(c) else { continue };
            let world_pose = from_pose(c.position());
            let (name, attach, local) = match c.parent() {
                _ if handle == self.palm_collider => (
                    "palm".to_string(),
                    Attach::ArmLink(ARM_DOF - 1),
                    c.position_wrt_parent().map_or(Isometry3::identity(), from_pose),
                ),
                _ if handle == self.ground_collider => ("ground".to_string(), Attach::Fixed, world_pose),
                Some(body) => {
                    let local = c.position_wrt_parent().map_or(Isometry3::identity(), from_pose);
                    if let Some(i) = link_bodies.iter().position(|b| *b == Some(body)) {
                        (format!("link{i}"), Attach::ArmLink(i), local)
                    } else if let Some(k) = self.finger_bodies.iter().position(|b| *b == body) {
                        (hand::SEGMENT_NAMES[k].to_string(), Attach::Finger(k), local)
                    } else {
                        torso += 1;
                        (format!("torso/{}", torso - 1), Attach::Fixed, world_pose)
                    }
                }
                // The robot's fixed body (torso, head) is in the robot's collision group.
                None if c.collision_groups().memberships.contains(G_ROBOT) => {
                    torso += 1;
                    (format!("torso/{}", torso - 1), Attach::Fixed, world_pose)
                }
                None => {
                    scene += 1;
                    (format!("scene/{}", scene - 1), Attach::Fixed, world_pose)
                }
            };
            out.push(Part {
                name,
                attach,
                local,
                shape,
            });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use catchds_robot::ArmVersion;

    /// Distance between two poses: translation \[m\] plus rotation angle \[rad\].
    fn gap(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
        (a.translation.vector - b.translation.vector).norm() + a.rotation.angle_to(&b.rotation)
    }

    #[test]
    fn parts_posed_from_the_joint_state_are_where_the_world_has_them() {
        let robot = Robot::icub(ArmVersion::V2);
        let mut world = World::new(&robot, WorldConfig::default()).expect("world");
        let kin = robot.kinematics().clone();
        let mut command = world.joint_state().q_rad;
        command[0] -= 0.4;
        command[3] += 0.3;
        command[6] += 0.2;
        for k in ARM_DOF..BOARD_DOF {
            command[k] = 0.5;
        }
        for _ in 0..25 {
            world.step_control(&command).expect("step");
        }
        let q = world.joint_state().q_rad;
        let parts = world.parts();
        let names: Vec<&str> = parts.iter().map(|p| p.name.as_str()).collect();
        for want in [
            "palm",
            "torso/0",
            "link0",
            "link4",
            "ground",
            "thumb_distal",
            "little_distal",
        ] {
            assert!(names.contains(&want), "{want} missing from {names:?}");
        }
        assert!(!names.contains(&"ball"));
        let segments = world.finger_segments();
        let mut checked = 0;
        for part in &parts {
            let posed = part.attach.frame(&kin, &q) * part.local;
            match part.attach {
                Attach::ArmLink(_) => {
                    let handle = self::handle_of(&world, &part.name);
                    let real = from_pose(world.colliders[handle].position());
                    assert!(gap(&posed, &real) < 2e-3, "{}: {posed} against {real}", part.name);
                    checked += 1;
                }
                Attach::Finger(k) => {
                    let (a, _) = segments[k];
                    assert!((posed.translation.vector - a).norm() < 2e-3, "{}", part.name);
                    checked += 1;
                }
                Attach::Fixed => {}
            }
        }
        // Links shorter than 5 mm (1, 5) carry no collider; the palm rides on link 6.
        assert!(checked >= 5 + hand::SEGMENTS, "checked {checked}");
    }

    /// The collider whose part is called `name` (parts come in collider order).
    fn handle_of(world: &World, name: &str) -> ColliderHandle {
        let index = world
            .parts()
            .iter()
            .position(|p| p.name == name)
            .expect("named part");
        let mut skipped = 0;
        for (h, _) in world.colliders.iter() {
            if h == world.ball_collider {
                continue;
            }
            if skipped == index {
                return h;
            }
            skipped += 1;
        }
        panic!("no collider for {name}");
    }
}
