//! Geometry of the simulated hand: the palm box and ten finger segments whose poses follow
//! the 9 hand joints of the iCub right_arm board (joints 7–15, see
//! [`catchds_robot::HAND_JOINT_NAMES`]).
//!
//! # Frame
//! Everything here is in the palm frame (iKin's end-effector frame, the wrist-yaw body of
//! the arm): origin at the palm centre, x along the fingers, z out of the palm, y = z × x, so
//! for the right hand the thumb is on the −y side (at q = 0 the arm hangs, the palm faces the
//! thigh, palm y is the root's +x, backward, and the thumb points forward).
//!
//! # Sizes
//! Roughly iCub-sized. The iCub simulator (robotology/icub-main,
//! `src/simulators/iCubSimulation/odesdl/iCub.cpp`, right hand with fingers on) models the
//! palm as a 22 × 69 × 65 mm box and every phalanx as a cylinder of radius 6.5 mm and
//! 12–28 mm length (finger chains of about 60 mm, thumb 26 + 22 + 16 mm). Here:
//! - palm: a box of 70 × 60 × 20 mm (x ∈ \[−40, 30\] mm, |y| ≤ 30 mm, z ∈ \[−20, 0\] mm: its
//!   outer face is the palm plane z = 0);
//! - four fingers (capsules of radius 8 mm, slightly fatter than the simulator's cylinders
//!   so the four cover the 60 mm palm width) with their knuckles on the palm's front edge
//!   (x = 30 mm, 8 mm below the palm plane, so an extended finger is flush with the palm)
//!   at y = −22.5 (index), −7.5 (middle), 7.5 (ring), 22.5 mm (little); two segments each,
//!   a proximal phalanx and one straight capsule standing for the two distal phalanges:
//!   index 25 + 35 mm, middle 27 + 38 mm, ring 25 + 35 mm, little 20 + 30 mm;
//! - the thumb (radius 9 mm, 28 + 30 mm) from (−10, −45, −5) mm, just outside the palm's
//!   −y edge.
//!
//! # Joints → segments
//! Closing curls the fingers towards +z, over the palm face (a flexion θ rotates a segment
//! about its own y axis, taking its x axis towards +z):
//! - index / middle: proximal θ₁ = q(`*_proximal`); the distal capsule turns a further
//!   θ₂ = ¾ q(`*_distal`) (the distal joint drives the middle and distal phalanges, 0–180°,
//!   half each; the chord of two equal phalanges bent by q/2 and q sits at ¾ q);
//! - ring and little, both driven by `r_pinky` (0–270° over three phalanges, a third each):
//!   θ₁ = q/3, θ₂ = q/2 (chord of the last two);
//! - `r_hand_finger` (abduction) spreads the fingers about the palm normal at the knuckles:
//!   index −½ q, middle 0, ring +¼ q, little +½ q;
//! - thumb: `r_thumb_oppose` (a) lifts the thumb out of the palm plane about the palm's x axis,
//!   from d = (cos 70°, −sin 70°, 0) (beside the palm, pointing forward and out) at a = 0
//!   to (cos 70°, 0, sin 70°) (standing up from the palm's edge) at a = 90°; flexion turns
//!   it towards +y, across the palm: θ₁ = ½ q(`r_thumb_proximal`), the distal segment a
//!   further ½ q(`r_thumb_distal`). The halves are a modelling choice, not iCub data: with
//!   full angles the closed presets would sweep the thumb under a ball lying in the palm
//!   instead of against its side.
//!
//! With a tennis ball (r = 33 mm) resting on the palm centre, the closed presets bring the
//! distal finger capsules against the front of the ball above its equator (contact normals
//! pointing down towards the palm) and the thumb against its −y side; the open preset
//! leaves at least 4 mm of clearance everywhere (unit-tested below).
//!
//! The world moves the segments as kinematic bodies (see [`crate::world`]): they push the
//! ball but feel no force, and never touch the palm, each other or the arm.

use catchds_robot::HAND_DOF;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Number of finger segments (thumb, index, middle, ring, little; two each).
pub const SEGMENTS: usize = 10;

/// Palm box half-extents \[m\] (x along the fingers, y, z out of the palm).
pub const PALM_HALF_M: [f64; 3] = [0.035, 0.03, 0.01];
/// Palm box centre in the palm frame \[m\]: the box spans x ∈ \[−0.04, 0.03\] and its outer face
/// is the palm plane z = 0.
pub const PALM_CENTRE_M: [f64; 3] = [-0.005, 0.0, -0.01];

/// Knuckle line x \[m\] (front edge of the palm box).
pub const KNUCKLE_X_M: f64 = 0.03;
/// Radius of the four finger capsules \[m\].
pub const FINGER_RADIUS_M: f64 = 0.008;
/// Radius of the thumb capsules \[m\].
pub const THUMB_RADIUS_M: f64 = 0.009;

/// Names of the segments, in [`segment_poses`] order.
pub const SEGMENT_NAMES: [&str; SEGMENTS] = [
    "thumb_proximal",
    "thumb_distal",
    "index_proximal",
    "index_distal",
    "middle_proximal",
    "middle_distal",
    "ring_proximal",
    "ring_distal",
    "little_proximal",
    "little_distal",
];

/// Segment lengths \[m\], [`segment_poses`] order.
pub const SEGMENT_LENGTH_M: [f64; SEGMENTS] = [
    0.028, 0.030, 0.025, 0.035, 0.027, 0.038, 0.025, 0.035, 0.020, 0.030,
];

/// Segment radii \[m\], [`segment_poses`] order.
pub const SEGMENT_RADIUS_M: [f64; SEGMENTS] = [
    THUMB_RADIUS_M,
    THUMB_RADIUS_M,
    FINGER_RADIUS_M,
    FINGER_RADIUS_M,
    FINGER_RADIUS_M,
    FINGER_RADIUS_M,
    FINGER_RADIUS_M,
    FINGER_RADIUS_M,
    FINGER_RADIUS_M,
    FINGER_RADIUS_M,
];

/// The four long fingers: knuckle y \[m\], abduction gain (× `r_hand_finger`).
const FINGERS: [(f64, f64); 4] = [(-0.0225, -0.5), (-0.0075, 0.0), (0.0075, 0.25), (0.0225, 0.5)];
const THUMB_BASE_M: [f64; 3] = [-0.01, -0.045, -0.005];
const THUMB_SPLAY_RAD: f64 = 70.0 * std::f64::consts::PI / 180.0;
const THUMB_FLEX_GAIN: f64 = 0.5;

// Hand joint indices (0 = r_hand_finger … 8 = r_pinky).
const J_SPREAD: usize = 0;
const J_OPPOSE: usize = 1;
const J_THUMB_PROX: usize = 2;
const J_THUMB_DIST: usize = 3;
const J_INDEX_PROX: usize = 4;
const J_INDEX_DIST: usize = 5;
const J_MIDDLE_PROX: usize = 6;
const J_MIDDLE_DIST: usize = 7;
const J_PINKY: usize = 8;

fn rot_y(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle)
}

/// Poses of the ten segments in the palm frame for the hand joints `hand_q` \[rad\]
/// (board joints 7–15). Each pose is the segment's base; its capsule runs from the origin
/// along +x for [`SEGMENT_LENGTH_M`] with radius [`SEGMENT_RADIUS_M`]. Pure and
/// allocation-free.
pub fn segment_poses(hand_q: &[f64; HAND_DOF]) -> [Isometry3<f64>; SEGMENTS] {
    let mut out = [Isometry3::identity(); SEGMENTS];
    // Long fingers.
    for (f, &(y, spread_gain)) in FINGERS.iter().enumerate() {
        let (t1, t2) = match f {
            0 => (hand_q[J_INDEX_PROX], 0.75 * hand_q[J_INDEX_DIST]),
            1 => (hand_q[J_MIDDLE_PROX], 0.75 * hand_q[J_MIDDLE_DIST]),
            _ => (hand_q[J_PINKY] / 3.0, hand_q[J_PINKY] / 2.0),
        };
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), spread_gain * hand_q[J_SPREAD]);
        // Flexion about y by −θ takes x towards +z.
        let r1 = yaw * rot_y(-t1);
        let base = Vector3::new(KNUCKLE_X_M, y, -FINGER_RADIUS_M);
        let k = 2 + 2 * f;
        out[k] = Isometry3::from_parts(Translation3::from(base), r1);
        let r2 = r1 * rot_y(-t2);
        let mid = base + r1 * Vector3::new(SEGMENT_LENGTH_M[k], 0.0, 0.0);
        out[k + 1] = Isometry3::from_parts(Translation3::from(mid), r2);
    }
    // Thumb: opposition lifts d0 about the palm x axis; flexion turns it towards +y.
    let a = hand_q[J_OPPOSE];
    let (s, c) = THUMB_SPLAY_RAD.sin_cos();
    let d0 = Vector3::new(c, -s * a.cos(), s * a.sin());
    let y = Vector3::y();
    let u = (y - d0 * y.dot(&d0)).normalize();
    let t1 = THUMB_FLEX_GAIN * hand_q[J_THUMB_PROX];
    let t2 = t1 + THUMB_FLEX_GAIN * hand_q[J_THUMB_DIST];
    let d1 = d0 * t1.cos() + u * t1.sin();
    let d2 = d0 * t2.cos() + u * t2.sin();
    let base = Vector3::from(THUMB_BASE_M);
    out[0] = Isometry3::from_parts(Translation3::from(base), along(&d1));
    let mid = base + d1 * SEGMENT_LENGTH_M[0];
    out[1] = Isometry3::from_parts(Translation3::from(mid), along(&d2));
    out
}

/// A rotation taking +x to the unit vector `d` (never antiparallel to +x here).
fn along(d: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), d).unwrap_or_else(UnitQuaternion::identity)
}

/// The far end of segment `k` of `poses` (same frame as the poses).
pub fn segment_tip(poses: &[Isometry3<f64>; SEGMENTS], k: usize) -> Vector3<f64> {
    poses[k]
        .transform_point(&nalgebra::Point3::new(SEGMENT_LENGTH_M[k], 0.0, 0.0))
        .coords
}

#[cfg(test)]
mod tests {
    use super::*;
    use catchds_robot::HandDescription;

    /// Distance from point `c` to segment `k`'s axis, and the unit direction from the axis
    /// to `c`.
    fn axis_distance(poses: &[Isometry3<f64>; SEGMENTS], k: usize, c: &Vector3<f64>) -> (f64, Vector3<f64>) {
        let a = poses[k].translation.vector;
        let b = poses[k]
            .transform_point(&nalgebra::Point3::new(SEGMENT_LENGTH_M[k], 0.0, 0.0))
            .coords;
        let ab = b - a;
        let t = ((c - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
        let d = c - (a + ab * t);
        (d.norm(), d / d.norm())
    }

    const BALL_R: f64 = 0.033;

    #[test]
    fn the_open_hand_leaves_a_ball_on_the_palm_free() {
        let hand = HandDescription::icub();
        let poses = segment_poses(&hand.open_rad);
        let c = Vector3::new(0.0, 0.0, BALL_R);
        for k in 0..SEGMENTS {
            let (d, _) = axis_distance(&poses, k, &c);
            let gap = d - BALL_R - SEGMENT_RADIUS_M[k];
            assert!(gap > 0.004, "{} gap {gap}", SEGMENT_NAMES[k]);
        }
    }

    #[test]
    fn closing_wraps_the_fingers_over_a_ball_in_the_palm() {
        let hand = HandDescription::icub();
        let c = Vector3::new(0.0, 0.0, BALL_R);
        for closed in [hand.close_real_rad, hand.close_sim_rad] {
            let q: [f64; HAND_DOF] = std::array::from_fn(|j| hand.limits[j].clamp(closed[j]));
            let poses = segment_poses(&q);
            // Some distal finger reaches the ball above its equator: the normal from the
            // finger into the ball points back towards the palm (−z).
            let over = (2..SEGMENTS).filter(|k| k % 2 == 1).any(|k| {
                let (d, n) = axis_distance(&poses, k, &c);
                d < BALL_R + SEGMENT_RADIUS_M[k] && n.z < 0.0
            });
            assert!(over, "no finger closes over the ball");
            // The closed fingers end in front of the palm face, above the palm plane.
            for k in [3, 5] {
                let tip = poses[k].transform_point(&nalgebra::Point3::new(SEGMENT_LENGTH_M[k], 0.0, 0.0));
                assert!(tip.z > 0.03 && tip.x < 0.05, "{} tip {tip}", SEGMENT_NAMES[k]);
            }
        }
    }

    #[test]
    fn segments_chain_and_the_thumb_is_on_the_minus_y_side() {
        let q = HandDescription::icub().open_rad;
        let poses = segment_poses(&q);
        for f in 0..5 {
            let k = 2 * f;
            let end = poses[k].transform_point(&nalgebra::Point3::new(SEGMENT_LENGTH_M[k], 0.0, 0.0));
            assert!((end.coords - poses[k + 1].translation.vector).norm() < 1e-12);
        }
        assert!(poses[1].translation.vector.y < -0.05);
        // Spread: the index turns towards −y, the little finger towards +y.
        let mut wide = q;
        wide[0] = 60f64.to_radians();
        let p = segment_poses(&wide);
        assert!((p[2].rotation * Vector3::x()).y < (poses[2].rotation * Vector3::x()).y);
        assert!((p[8].rotation * Vector3::x()).y > (poses[8].rotation * Vector3::x()).y);
    }
}
