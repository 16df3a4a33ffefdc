//! Forward kinematics and the geometric Jacobian of the iCub right-arm palm frame: the iKin `iCubArm` chain `H0 · H_0 ⋯ H_9` of standard DH links
//! `H_i = Rz(q_i + offset_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)` (robotology/icub-main
//! `iKinFwd.cpp`; tables in [`catchds_robot`] and `shared/ICUB.md`), 3 torso + 7 arm
//! joints, in the iCub root frame (origin on the torso-pitch axis, x backward, y to the
//! robot's right, z up; metres, radians).
//!
//! # The palm direction o
//! The end-effector is iKin's palm frame (the official URDF calls it `r_hand_dh_frame`): its
//! origin is the centre of the palm, x runs along the fingers (towards the finger tips) and
//! **z leaves the palm**. The palm direction o of the DS state ξ = [x; o; ρ] is therefore the
//! third column of the palm rotation, o = R·e_z ([`PalmPose::palm_direction`]). Why +z and
//! not −z:
//! - at q = 0 the arm hangs along the body and R = [0,1,0; 0,0,−1; −1,0,0] (ICUB.md): x points
//!   down (fingers down) and z = (0, −1, 0) points to the robot's left, i.e. from the right
//!   hand towards the thigh, which is where the palm of a hanging iCub arm faces;
//! - in the official URDF (icub-models, iCubGazeboV2_5) the whole right-hand mesh
//!   (`sim_sea_2-5_r_hand_prt`) near the palm centre lies at z ∈ [−0.039, +0.0005] m of
//!   `r_hand_dh_frame`, and the hand's centre of mass is at z = −11 mm: the hand is behind
//!   the plane z = 0 and +z points out of the palm.
//!
//! (The common "palm normal is −z" holds for iKin's *left* hand, where the cartesian
//! tutorial's "palm turned down" pose has the hand's z axis pointing up.) "Palm facing the
//! ball" then means o points from the palm towards the incoming ball, o ≈ −v̂_ball, so the
//! ball hits the palm and the fingers close around it.
//!
//! # Validation against the official model
//! `tests/icub_urdf.rs` composes `root_link → r_hand_dh_frame` of the iCubGazeboV2_5 URDF
//! (icub-models) and compares it with [`ArmKinematics::fk`] (v2 table) over 1,000 random
//! in-limit configurations of the 10 joints (torso free). Measured: rotations agree to
//! 1.7e-7 (largest |ΔR| entry) and positions differ by 6.8 mm on average, 10.3 mm at most
//! (the test prints both; it allows 1e-6 and 12 mm). The position gap is not a bug of either
//! chain: the URDF is generated from the CAD model, while iKin's DH table holds the nominal
//! link lengths; the joint axes, hence the orientations, agree, but link origins differ by
//! millimetres (ICUB.md: e.g. the URDF forearm frame sits ~8 mm lower than the DH one).
//!
//! [`ArmKinematics::fk`] and [`ArmKinematics::fk_jacobian`] work on fixed-size nalgebra
//! types on the stack and allocate nothing.
//!
//! ```
//! use catchds_robot::kinematics::{ArmKinematics, JointVector};
//! use catchds_robot::ArmVersion;
//! let kin = ArmKinematics::icub(ArmVersion::V2);
//! let pose = kin.fk(&JointVector::zeros());
//! assert!((pose.position_m - nalgebra::vector![-0.010817, 0.084136, -0.180780]).norm() < 1e-6);
//! // Arm hanging: the palm faces the body (the robot's left, −y).
//! assert!((pose.palm_direction() - nalgebra::vector![0.0, -1.0, 0.0]).norm() < 1e-9);
//! ```

use crate::description::{
    ARM_DOF, ArmDescription, ArmVersion, BOARD_DOF, CHAIN_DOF, HAND_DOF, RobotError, TORSO_DOF,
};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use crate::rng::Rng;

/// Number of chain joints: 3 torso + 7 arm.
pub const DOF: usize = CHAIN_DOF;

/// A configuration of the 10 chain joints \[rad\]: torso (pitch, roll, yaw for v1/v2), then
/// the 7 arm joints in board order.
pub type JointVector = SVector<f64, DOF>;

// The right_arm control board against the chain: board joints 0–6 are chain links 3–9
// (the torso, links 0–2, is a board of its own), board joints 7–15 are the hand. These three
// functions are the one place that mapping is written.

/// `base` (usually the rest posture, which holds the torso) with its 7 arm joints set from
/// `arm`, board joints 0–6 (a longer slice, such as a whole board, gives its first 7).
pub fn with_arm(base: &JointVector, arm: &[f64]) -> JointVector {
    let mut q = *base;
    for (i, v) in arm.iter().take(ARM_DOF).enumerate() {
        q[TORSO_DOF + i] = *v;
    }
    q
}

/// The 7 arm joints of a chain configuration, in board order (board joints 0–6).
pub fn arm_joints(q: &JointVector) -> [f64; ARM_DOF] {
    std::array::from_fn(|i| q[TORSO_DOF + i])
}

/// The 16-joint `right_arm` board vector: the arm joints of `q`, then the 9 hand joints.
pub fn board_vector(q: &JointVector, hand: &[f64; HAND_DOF]) -> [f64; BOARD_DOF] {
    let mut c = [0.0; BOARD_DOF];
    c[..ARM_DOF].copy_from_slice(&arm_joints(q));
    c[ARM_DOF..].copy_from_slice(hand);
    c
}

/// Geometric Jacobian of the palm frame: rows 0–2 map q̇ to the palm origin's linear
/// velocity [m/s], rows 3–5 to the palm frame's angular velocity [rad/s], both in the root
/// frame.
pub type Jacobian = SMatrix<f64, 6, DOF>;

/// The palm frame in the root frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PalmPose {
    /// Palm centre \[m\], root frame.
    pub position_m: Vector3<f64>,
    /// Palm frame axes as columns (x along the fingers, z out of the palm), root frame.
    pub rotation: Matrix3<f64>,
}

impl PalmPose {
    /// The palm direction o = R·e_z: the unit normal leaving the palm (see the module doc).
    pub fn palm_direction(&self) -> Vector3<f64> {
        self.rotation.column(2).into_owned()
    }

    /// The finger direction R·e_x (from the palm centre towards the finger tips).
    pub fn finger_direction(&self) -> Vector3<f64> {
        self.rotation.column(0).into_owned()
    }
}

/// Why a chain or a configuration was rejected.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum KinematicsError {
    /// The robot description is invalid.
    #[error("invalid arm description: {0}")]
    Robot(#[from] RobotError),
    /// A joint vector of the wrong length.
    #[error(
        "got {got} joint values; give the {ARM_DOF} arm joints (shoulder pitch … wrist yaw) or all {DOF} chain joints (torso pitch, roll, yaw first)"
    )]
    JointCount {
        /// Number of values given.
        got: usize,
    },
    /// A joint value that is NaN or infinite.
    #[error("joint {name} (chain index {index}) is {value}: joint values must be finite radians")]
    NonFinite {
        /// Chain index of the joint.
        index: usize,
        /// Joint name.
        name: String,
        /// Value found.
        value: f64,
    },
}

#[derive(Debug, Clone, Copy)]
struct Link {
    a: f64,
    d: f64,
    ca: f64,
    sa: f64,
    offset: f64,
}

/// A validated arm chain ready for FK/Jacobian (built from an [`ArmDescription`]).
#[derive(Debug, Clone)]
pub struct ArmKinematics {
    base_rot: Matrix3<f64>,
    base_pos: Vector3<f64>,
    links: [Link; DOF],
    lower: JointVector,
    upper: JointVector,
    free: [bool; DOF],
    blocked_at: JointVector,
    names: [String; DOF],
}

impl ArmKinematics {
    /// Validates `desc` and precomputes the link constants.
    pub fn new(desc: &ArmDescription) -> Result<Self, KinematicsError> {
        desc.validate()?;
        let b = &desc.base;
        let base_rot = Matrix3::new(
            b[0][0], b[0][1], b[0][2], b[1][0], b[1][1], b[1][2], b[2][0], b[2][1], b[2][2],
        );
        let base_pos = Vector3::new(b[0][3], b[1][3], b[2][3]);
        let links = desc.links.map(|l| Link {
            a: l.a_m,
            d: l.d_m,
            ca: l.alpha_rad.cos(),
            sa: l.alpha_rad.sin(),
            offset: l.offset_rad,
        });
        let lower = JointVector::from_fn(|i, _| desc.limits[i].min_rad);
        let upper = JointVector::from_fn(|i, _| desc.limits[i].max_rad);
        let mut free = [true; DOF];
        let mut blocked_at = JointVector::zeros();
        for i in 0..TORSO_DOF {
            if desc.torso.blocked[i] {
                free[i] = false;
                blocked_at[i] = desc.torso.blocked_at_rad[i];
            }
        }
        Ok(Self {
            base_rot,
            base_pos,
            links,
            lower,
            upper,
            free,
            blocked_at,
            names: desc.joint_names.clone(),
        })
    }

    /// iKin's right arm for `version`, control-board limits, torso blocked at 0.
    pub fn icub(version: ArmVersion) -> Self {
        Self::new(&ArmDescription::icub(version))
            .expect("the built-in iCub description passes validation (unit-tested)")
    }

    /// Forward kinematics of the palm frame. All 10 joints are used as given (blocking and
    /// limits are the IK's business, not FK's).
    pub fn fk(&self, q: &JointVector) -> PalmPose {
        let mut r = self.base_rot;
        let mut p = self.base_pos;
        for (link, &qi) in self.links.iter().zip(q.iter()) {
            let (st, ct) = (qi + link.offset).sin_cos();
            let t = Vector3::new(link.a * ct, link.a * st, link.d);
            p += r * t;
            r *= link_rotation(link, ct, st);
        }
        PalmPose {
            position_m: p,
            rotation: r,
        }
    }

    /// The frame before each chain link and after the last (root frame): frame 0 is the
    /// base, frame k + 1 the frame after link k, frame [`DOF`] the palm's ([`Self::fk`]).
    /// What a drawing of the arm poses its links with.
    pub fn link_frames(&self, q: &JointVector) -> [PalmPose; DOF + 1] {
        let mut r = self.base_rot;
        let mut p = self.base_pos;
        let mut frames = [PalmPose {
            position_m: p,
            rotation: r,
        }; DOF + 1];
        for (k, (link, &qi)) in self.links.iter().zip(q.iter()).enumerate() {
            let (st, ct) = (qi + link.offset).sin_cos();
            p += r * Vector3::new(link.a * ct, link.a * st, link.d);
            r *= link_rotation(link, ct, st);
            frames[k + 1] = PalmPose {
                position_m: p,
                rotation: r,
            };
        }
        frames
    }

    /// Forward kinematics plus the geometric Jacobian of the palm frame (all 10 columns,
    /// blocked joints included): column i is [z_{i−1} × (p − p_{i−1}); z_{i−1}] where z_{i−1},
    /// p_{i−1} are the axis and origin of the frame before link i.
    pub fn fk_jacobian(&self, q: &JointVector, jac: &mut Jacobian) -> PalmPose {
        let mut axes = [Vector3::zeros(); DOF];
        let mut origins = [Vector3::zeros(); DOF];
        let mut r = self.base_rot;
        let mut p = self.base_pos;
        for (i, (link, &qi)) in self.links.iter().zip(q.iter()).enumerate() {
            axes[i] = r.column(2).into_owned();
            origins[i] = p;
            let (st, ct) = (qi + link.offset).sin_cos();
            let t = Vector3::new(link.a * ct, link.a * st, link.d);
            p += r * t;
            r *= link_rotation(link, ct, st);
        }
        for i in 0..DOF {
            let z = axes[i];
            let v = z.cross(&(p - origins[i]));
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        PalmPose {
            position_m: p,
            rotation: r,
        }
    }

    /// Lower joint limits \[rad\].
    pub fn lower(&self) -> &JointVector {
        &self.lower
    }

    /// Upper joint limits \[rad\].
    pub fn upper(&self) -> &JointVector {
        &self.upper
    }

    /// Whether chain joint `i` is free (not a blocked torso link).
    pub fn is_free(&self, i: usize) -> bool {
        self.free[i]
    }

    /// Number of free joints.
    pub fn free_count(&self) -> usize {
        self.free.iter().filter(|f| **f).count()
    }

    /// Joint names in chain order.
    pub fn joint_names(&self) -> &[String; DOF] {
        &self.names
    }

    /// `q` projected onto what the robot can do: blocked joints at their blocking value,
    /// free joints clamped into their limits.
    pub fn project(&self, q: &JointVector) -> JointVector {
        JointVector::from_fn(|i, _| {
            if self.free[i] {
                q[i].max(self.lower[i]).min(self.upper[i])
            } else {
                self.blocked_at[i]
            }
        })
    }

    /// Whether every free joint is within its limits (± `tol_rad`) and every blocked one at
    /// its blocking value (± `tol_rad`).
    pub fn is_admissible(&self, q: &JointVector, tol_rad: f64) -> bool {
        (0..DOF).all(|i| {
            if self.free[i] {
                q[i] >= self.lower[i] - tol_rad && q[i] <= self.upper[i] + tol_rad
            } else {
                (q[i] - self.blocked_at[i]).abs() <= tol_rad
            }
        })
    }

    /// A chain configuration from user input: the 7 arm joints (torso at its blocking
    /// values, 0 unless configured) or all 10. Values must be finite; they are not clamped.
    pub fn joint_vector(&self, q: &[f64]) -> Result<JointVector, KinematicsError> {
        let mut out = self.blocked_at;
        match q.len() {
            ARM_DOF => out.rows_mut(TORSO_DOF, ARM_DOF).copy_from_slice(q),
            DOF => out.copy_from_slice(q),
            got => return Err(KinematicsError::JointCount { got }),
        }
        if let Some((index, &value)) = out.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(KinematicsError::NonFinite {
                index,
                name: self.names[index].clone(),
                value,
            });
        }
        Ok(out)
    }

    /// The rest posture: arm at (−30°, 30°, 0, 45°, 0, 0, 0), the usual iCub arm home (and
    /// the second FK test vector of ICUB.md), torso at its blocking values; projected into
    /// the limits.
    pub fn rest(&self) -> JointVector {
        let d = std::f64::consts::PI / 180.0;
        let mut q = self.blocked_at;
        let arm = [-30.0 * d, 30.0 * d, 0.0, 45.0 * d, 0.0, 0.0, 0.0];
        q.rows_mut(TORSO_DOF, ARM_DOF).copy_from_slice(&arm);
        self.project(&q)
    }

    /// A configuration drawn uniformly within the limits of the free joints (blocked joints
    /// at their blocking values).
    pub fn random_configuration(&self, rng: &mut Rng) -> JointVector {
        JointVector::from_fn(|i, _| {
            if self.free[i] {
                rng.range(self.lower[i], self.upper[i])
            } else {
                self.blocked_at[i]
            }
        })
    }
}

#[inline]
fn link_rotation(link: &Link, ct: f64, st: f64) -> Matrix3<f64> {
    Matrix3::new(
        ct,
        -st * link.ca,
        st * link.sa,
        st,
        ct * link.ca,
        -ct * link.sa,
        0.0,
        link.sa,
        link.ca,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::description::TorsoLock;
    use nalgebra::{matrix, vector};

    #[test]
    fn link_frames_end_at_the_palm_and_start_at_the_base() {
        let kin = ArmKinematics::icub(ArmVersion::V2);
        let q = deg_arm([-40.0, 35.0, 10.0, 60.0, -20.0, 10.0, 5.0]);
        let frames = kin.link_frames(&q);
        let palm = kin.fk(&q);
        assert!((frames[DOF].position_m - palm.position_m).norm() < 1e-12);
        assert!((frames[DOF].rotation - palm.rotation).norm() < 1e-12);
        assert!((frames[0].position_m - kin.base_pos).norm() < 1e-12);
        // Each frame moves with its own joint only: the elbow's frame ignores the wrist.
        let mut q2 = q;
        q2[DOF - 1] += 0.5;
        let moved = kin.link_frames(&q2);
        assert!((moved[DOF - 1].position_m - frames[DOF - 1].position_m).norm() < 1e-12);
        assert!((moved[DOF].rotation - frames[DOF].rotation).norm() > 0.1);
    }

    fn deg_arm(arm_deg: [f64; 7]) -> JointVector {
        let mut q = JointVector::zeros();
        for (i, v) in arm_deg.iter().enumerate() {
            q[TORSO_DOF + i] = v.to_radians();
        }
        q
    }

    #[test]
    fn icub_md_fk_vectors_are_reproduced() {
        let v1 = ArmKinematics::icub(ArmVersion::V1);
        let v2 = ArmKinematics::icub(ArmVersion::V2);
        let r0 = matrix![0.0, 1.0, 0.0; 0.0, 0.0, -1.0; -1.0, 0.0, 0.0];

        let p = v1.fk(&JointVector::zeros());
        assert!((p.position_m - vector![-0.010817, 0.094116, -0.176780]).norm() < 1e-6);
        assert!((p.rotation - r0).abs().max() < 1e-6);
        let p = v2.fk(&JointVector::zeros());
        assert!((p.position_m - vector![-0.010817, 0.084136, -0.180780]).norm() < 1e-6);
        assert!((p.rotation - r0).abs().max() < 1e-6);

        let home = deg_arm([-30.0, 30.0, 0.0, 45.0, 0.0, 0.0, 0.0]);
        let p = v1.fk(&home);
        assert!((p.position_m - vector![-0.298183, 0.210512, 0.029234]).norm() < 1e-6);
        let p = v2.fk(&home);
        assert!((p.position_m - vector![-0.304333, 0.202342, 0.025913]).norm() < 1e-6);
        let r = matrix![
            -0.955438, 0.180919, -0.233253;
            0.274101, 0.250418, -0.928525;
            -0.109577, -0.951083, -0.288849
        ];
        assert!((p.rotation - r).abs().max() < 1e-6, "{}", p.rotation);
    }

    /// The default arm with its three torso joints free.
    fn free_torso() -> ArmKinematics {
        ArmKinematics::new(&ArmDescription::default().with_torso(TorsoLock::free())).expect("valid")
    }

    #[test]
    fn fk_rotation_is_orthonormal_and_matches_jacobian_pose() {
        let kin = free_torso();
        let mut rng = Rng::new(3);
        let mut jac = Jacobian::zeros();
        for _ in 0..100 {
            let q = kin.random_configuration(&mut rng);
            let a = kin.fk(&q);
            let b = kin.fk_jacobian(&q, &mut jac);
            assert_eq!(a, b);
            assert!((a.rotation.transpose() * a.rotation - Matrix3::identity()).norm() < 1e-12);
            assert!((a.rotation.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let kin = free_torso();
        let mut rng = Rng::new(11);
        let mut jac = Jacobian::zeros();
        let h = 1e-6;
        for _ in 0..50 {
            let q = kin.random_configuration(&mut rng);
            let pose = kin.fk_jacobian(&q, &mut jac);
            for i in 0..DOF {
                let mut qp = q;
                let mut qm = q;
                qp[i] += h;
                qm[i] -= h;
                let (a, b) = (kin.fk(&qp), kin.fk(&qm));
                let dp = (a.position_m - b.position_m) / (2.0 * h);
                // Angular velocity from dR/dq · Rᵀ = [ω]×.
                let dr = (a.rotation - b.rotation) / (2.0 * h);
                let w = dr * pose.rotation.transpose();
                let omega = vector![w[(2, 1)], w[(0, 2)], w[(1, 0)]];
                let jp = jac.fixed_view::<3, 1>(0, i).into_owned();
                let jw = jac.fixed_view::<3, 1>(3, i).into_owned();
                assert!((dp - jp).norm() < 1e-7, "joint {i}: {dp} vs {jp}");
                assert!((omega - jw).norm() < 1e-7, "joint {i}: {omega} vs {jw}");
                // The palm direction moves as ω × o.
                let dob = (a.palm_direction() - b.palm_direction()) / (2.0 * h);
                assert!((dob - jw.cross(&pose.palm_direction())).norm() < 1e-7);
            }
        }
    }

    #[test]
    fn palm_direction_is_plus_z_and_faces_the_body_at_zero() {
        let kin = ArmKinematics::icub(ArmVersion::V2);
        let pose = kin.fk(&JointVector::zeros());
        // Hanging arm: fingers down, palm towards the thigh (robot's left).
        assert!((pose.finger_direction() - vector![0.0, 0.0, -1.0]).norm() < 1e-12);
        assert!((pose.palm_direction() - vector![0.0, -1.0, 0.0]).norm() < 1e-12);
    }

    #[test]
    fn joint_vector_checks_length_and_finiteness() {
        let kin = ArmKinematics::icub(ArmVersion::V2);
        let q = kin.joint_vector(&[0.1; 7]).expect("7 values");
        assert_eq!(q[0], 0.0);
        assert_eq!(q[3], 0.1);
        assert!(kin.joint_vector(&[0.2; 10]).is_ok());
        assert_eq!(
            kin.joint_vector(&[0.0; 6]),
            Err(KinematicsError::JointCount { got: 6 })
        );
        let mut bad = [0.0; 7];
        bad[2] = f64::NAN;
        assert!(matches!(
            kin.joint_vector(&bad),
            Err(KinematicsError::NonFinite { index: 5, .. })
        ));
    }

    #[test]
    fn projection_respects_limits_and_blocking() {
        let kin = ArmKinematics::icub(ArmVersion::V2);
        let q = kin.project(&JointVector::repeat(10.0));
        assert!(kin.is_admissible(&q, 0.0));
        assert_eq!(q[0], 0.0);
        assert_eq!(q[6], kin.upper()[6]);
        assert_eq!(kin.free_count(), 7);
        let rest = kin.rest();
        assert!(kin.is_admissible(&rest, 0.0));
    }
}
