#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The finger segments: kinematic capsules that follow the palm
//! and the 9 hand joints, touch only the ball, sleep while it is away, and survive long
//! randomised runs with balls thrown into the moving hand.

#[path = "physics_support/mod.rs"]
mod common;

use catchds_physics::{Scenario, Sim, World, WorldConfig, hand};
use catchds_robot::Robot;
use catchds_robot::rng::Rng;
use catchds_robot::{ARM_DOF, BOARD_DOF, HandDescription};
use common::{DEG, limit_excess, limits};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3, vector};

fn awake_config() -> WorldConfig {
    let mut c = WorldConfig::default();
    c.hand.finger_wake_distance_m = 0.0;
    c
}

fn moving_command(start: &[f64; BOARD_DOF], t: f64) -> [f64; BOARD_DOF] {
    let hand = HandDescription::icub();
    let rho = 0.5 + 0.5 * (std::f64::consts::TAU * 0.7 * t).cos();
    std::array::from_fn(|i| {
        if i < ARM_DOF {
            start[i] + 0.3 * (std::f64::consts::TAU * 0.5 * t + i as f64).sin()
        } else {
            let j = i - ARM_DOF;
            rho * hand.open_rad[j] + (1.0 - rho) * hand.close_real_rad[j]
        }
    })
}

#[test]
fn the_fingers_follow_the_palm_and_the_hand_joints() {
    let mut w = World::new(&Robot::default(), awake_config()).unwrap();
    let start = w.joint_state().q_rad;
    let mut worst: f64 = 0.0;
    let mut moved: f64 = 0.0;
    let first = w.finger_segments();
    for p in 0..60 {
        w.step_control(&moving_command(&start, p as f64 * 0.02)).unwrap();
        let palm = w.palm_pose();
        let iso = Isometry3::from_parts(
            Translation3::from(palm.position_m),
            UnitQuaternion::from_matrix(&palm.rotation),
        );
        let expected = hand::segment_poses(w.hand_q());
        let segs = w.finger_segments();
        assert_eq!(segs.len(), hand::SEGMENTS);
        for (k, (a, b)) in segs.iter().enumerate() {
            let ea = (iso * expected[k]).translation.vector;
            let eb = iso * Point3::from(hand::segment_tip(&expected, k));
            worst = worst.max((a - ea).norm()).max((b - eb.coords).norm());
            moved = moved.max((b - first[k].1).norm());
        }
    }
    println!(
        "fingers vs palm ∘ hand geometry: worst {:.3} mm; tips moved up to {:.0} mm",
        worst * 1e3,
        moved * 1e3
    );
    assert!(
        moved > 0.05,
        "the fingers should move with the arm and hand ({moved} m)"
    );
    // Velocity extrapolation over the step leaves O(a·dt²) (measured 0.27 mm at this
    // command's peak accelerations), not a step's lag (v·dt, about 1 mm here).
    assert!(worst < 5e-4, "a finger is {worst} m off its place on the hand");
}

#[test]
fn the_fingers_touch_nothing_but_the_ball() {
    // Closing and moving hand, ball lying on the ground 1 m away: the only collider pair
    // the narrow phase tracks is ball–ground (no finger–palm, finger–finger or finger–arm
    // pairs).
    let mut w = World::new(&Robot::default(), awake_config()).unwrap();
    let start = w.joint_state().q_rad;
    let mut pairs = 0;
    for p in 0..50 {
        w.step_control(&moving_command(&start, p as f64 * 0.02)).unwrap();
        pairs = pairs.max(w.contact_pair_count());
    }
    assert_eq!(pairs, 1, "unexpected collider pairs");
}

#[test]
fn the_fingers_sleep_while_the_ball_is_away_and_wake_when_it_comes() {
    let mut w = World::new(&Robot::default(), WorldConfig::default()).unwrap();
    let hold = w.joint_state().q_rad;
    w.step_control(&hold).unwrap();
    assert!(!w.fingers_awake(), "the ball lies 1 m away");
    let palm = w.palm_pose();
    // Asleep, the segments are still reported where the hand puts them.
    let before = w.finger_segments();
    w.set_ball(palm.position_m + palm.palm_direction() * 0.2, Vector3::zeros())
        .unwrap();
    w.advance(1).unwrap();
    assert!(w.fingers_awake());
    let after = w.finger_segments();
    for (a, b) in before.iter().zip(&after) {
        assert!((a.0 - b.0).norm() < 1e-3 && (a.1 - b.1).norm() < 1e-3);
    }
    // Away again: they sleep again.
    w.set_ball(vector![-3.0, -1.0, 0.5], Vector3::zeros()).unwrap();
    w.advance(1).unwrap();
    assert!(!w.fingers_awake());
}

#[test]
fn a_closing_finger_pushes_the_ball() {
    // The ball hangs still (gravity off) just above the open index finger: closing the
    // hand must push it away (kinematic fingers move the ball, the ball never moves them).
    let mut cfg = awake_config();
    cfg.gravity_m_s2 = 0.0;
    cfg.ball.drag_coefficient = 0.0;
    let mut w = World::new(&Robot::default(), cfg).unwrap();
    let mut cmd = w.joint_state().q_rad;
    let palm = w.palm_pose();
    let iso = Isometry3::from_parts(
        Translation3::from(palm.position_m),
        UnitQuaternion::from_matrix(&palm.rotation),
    );
    let segs = hand::segment_poses(w.hand_q());
    // Over the middle of the index distal segment, 2 mm clear of it.
    let mid = (segs[3].translation.vector + hand::segment_tip(&segs, 3)) * 0.5;
    let p = iso * Point3::from(mid + Vector3::z() * (hand::FINGER_RADIUS_M + 0.033 + 0.002));
    w.set_ball(p.coords, Vector3::zeros()).unwrap();
    cmd[ARM_DOF..].copy_from_slice(&HandDescription::icub().close_real_rad);
    for _ in 0..25 {
        w.step_control(&cmd).unwrap();
    }
    let moved = (w.ball_state().position_m - p.coords).norm();
    println!("closing finger moved the ball {:.1} mm", moved * 1e3);
    assert!(moved > 0.01, "the ball did not move ({moved} m)");
}

#[test]
fn sixty_seconds_of_random_arm_and_hand_commands_with_throws_never_fault() {
    // Random in-limit targets for all 16 joints every ~400 ms (half of them with the hand
    // closing), a ball thrown onto the moving palm every 0.5 s, 60 s: grasps form and are
    // let go (a new throw releases a held ball).
    let scenario = Scenario::builtin("throw").unwrap();
    let mut sim = Sim::new(&Robot::default(), &scenario, 5).unwrap();
    let mut rng = Rng::new(60);
    let lim = limits();
    let mut cmd = sim.hold_command();
    let mut worst: f64 = 0.0;
    let (mut grasps, mut was_grasped, mut touched) = (0, false, 0);
    let mut contacts = Vec::new();
    for p in 0..3000 {
        if p == 0 || rng.below(20) == 0 {
            cmd = std::array::from_fn(|i| rng.range(lim[i].min_rad, lim[i].max_rad));
            if rng.below(2) == 0 {
                // Half the time the hand closes (the random hand is mostly half open).
                cmd[ARM_DOF..].copy_from_slice(&HandDescription::icub().close_real_rad);
            }
        }
        if p % 25 == 0 {
            // From 0.4–0.8 m out along the palm normal (a little off it), onto the palm.
            let palm = sim.world().palm_pose();
            let n = palm.palm_direction();
            let aim = palm.position_m + n * 0.034;
            let off = vector![
                rng.range(-0.05, 0.05),
                rng.range(-0.05, 0.05),
                rng.range(-0.05, 0.05)
            ];
            let from = aim + n * rng.range(0.4, 0.8) + off;
            let t = 0.15;
            let v = (aim - from) / t + vector![0.0, 0.0, 9.81 * 0.5 * t];
            sim.set_ball(from, v).unwrap();
        }
        sim.step_control(&cmd)
            .unwrap_or_else(|e| panic!("period {p}: {e}"));
        let js = sim.world().joint_state();
        assert!(
            js.q_rad.iter().chain(&js.qd_rad_s).all(|v| v.is_finite()),
            "period {p}"
        );
        worst = worst.max(limit_excess(&js.q_rad));
        if sim.grasped() && !was_grasped {
            grasps += 1;
        }
        was_grasped = sim.grasped();
        contacts.clear();
        sim.world().hand_contacts(&mut contacts);
        if contacts.iter().any(|c| c.touching()) {
            touched += 1;
        }
    }
    println!(
        "60 s random: worst limit excess {:.4}°, {grasps} grasps, hand touched in {touched} periods",
        worst / DEG
    );
    assert!(worst < 0.5 * DEG, "left the limits by {}°", worst / DEG);
    assert!(touched > 50, "the balls should hit the hand ({touched})");
}

#[test]
fn grasp_and_release_cycles_with_a_moving_arm_stay_inside_the_limits() {
    // Ten cycles: drop the ball onto the palm-up hand, close it, swing the arm with the
    // ball held (±0.15 rad in every joint), open the hand. The grasp joint must never drag
    // the arm out of its limits or blow up.
    let (mut sim, base) = common::palm_up_sim(1000.0);
    let hand = HandDescription::icub();
    let mut rng = Rng::new(9);
    let (mut grasps, mut worst) = (0, 0.0f64);
    for cycle in 0..10 {
        let palm = sim.world().palm_pose();
        sim.set_ball(palm.position_m + palm.palm_direction() * 0.06, Vector3::zeros())
            .unwrap();
        let mut cmd = base;
        cmd[ARM_DOF..].copy_from_slice(&hand.close_real_rad);
        let phase: [f64; ARM_DOF] = std::array::from_fn(|_| rng.range(0.0, std::f64::consts::TAU));
        let mut held = false;
        for p in 0..160 {
            if (50..100).contains(&p) {
                let t = (p - 50) as f64 * 0.02;
                for i in 0..ARM_DOF {
                    cmd[i] = base[i] + 0.15 * (std::f64::consts::TAU * 1.0 * t + phase[i]).sin();
                }
            } else if p >= 100 {
                cmd[..ARM_DOF].copy_from_slice(&base[..ARM_DOF]);
                cmd[ARM_DOF..].copy_from_slice(&hand.open_rad);
            }
            sim.step_control(&cmd)
                .unwrap_or_else(|e| panic!("cycle {cycle}, period {p}: {e}"));
            held |= sim.grasped();
            worst = worst.max(limit_excess(&sim.world().joint_state().q_rad));
        }
        if held {
            grasps += 1;
        }
        assert!(
            !sim.grasped(),
            "cycle {cycle}: the open hand still holds the ball"
        );
    }
    println!(
        "grasp cycles: {grasps}/10 grasped, worst limit excess {:.4}°",
        worst / DEG
    );
    assert!(grasps >= 8, "only {grasps}/10 drops were grasped");
    assert!(worst < 0.5 * DEG, "left the limits by {}°", worst / DEG);
}
