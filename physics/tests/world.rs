#![allow(clippy::unwrap_used, clippy::expect_used)]
//! World behaviour through the public API: free flight, drag, tracking, holding, limits,
//! determinism, refused commands, long randomised runs, palm pose against FK, the palm's
//! material. (CCD over 1,000 throws: `ccd.rs`; fingers: `hand.rs`.)

use catchds_physics::ball::{BallState, rk4_flight};
use catchds_physics::{PhysicsError, World, WorldConfig};
use catchds_robot::Robot;
use catchds_robot::kinematics::{ArmKinematics, JointVector};
use catchds_robot::rng::Rng;
use catchds_robot::{ARM_DOF, ArmVersion, BOARD_DOF, RobotDescription, TORSO_DOF};
use nalgebra::{Vector3, vector};

const DEG: f64 = std::f64::consts::PI / 180.0;

fn limits() -> [catchds_robot::JointLimit; BOARD_DOF] {
    RobotDescription::icub(ArmVersion::V2).board_limits()
}

fn assert_within_limits(q: &[f64; BOARD_DOF], tol: f64, when: &str) {
    for (i, (v, l)) in q.iter().zip(limits()).enumerate() {
        assert!(
            *v >= l.min_rad - tol && *v <= l.max_rad + tol,
            "{when}: joint {i} at {:.3}° outside [{:.2}, {:.2}]°",
            v / DEG,
            l.min_rad / DEG,
            l.max_rad / DEG
        );
    }
}

#[test]
fn drag_free_flight_matches_the_parabola_to_1mm_over_1s() {
    let mut cfg = WorldConfig::default();
    cfg.ball.drag_coefficient = 0.0;
    let mut w = World::new(&Robot::default(), cfg).unwrap();
    let hold = w.joint_state().q_rad;
    let (p0, v0) = (vector![-3.0, 1.5, 1.5], vector![1.0, -0.5, 3.0]);
    w.set_ball(p0, v0).unwrap();
    let g = vector![0.0, 0.0, -9.81];
    let mut worst_p: f64 = 0.0;
    let mut worst_v: f64 = 0.0;
    for k in 1..=50 {
        w.step_control(&hold).unwrap();
        let t = k as f64 * 0.02;
        let s = w.ball_state();
        worst_p = worst_p.max((s.position_m - (p0 + v0 * t + g * (0.5 * t * t))).norm());
        worst_v = worst_v.max((s.velocity_m_s - (v0 + g * t)).norm());
    }
    println!(
        "drag-free flight: worst position error {:.3e} m, velocity error {:.3e} m/s",
        worst_p, worst_v
    );
    assert!(worst_p < 1e-3, "position error {worst_p} m");
    assert!(worst_v < 1e-3, "velocity error {worst_v} m/s");
}

#[test]
fn drag_slows_the_ball_as_the_quadratic_law_says() {
    let cfg = WorldConfig::default();
    let k = cfg.ball.drag_per_mass();
    let mut w = World::new(&Robot::default(), cfg).unwrap();
    let hold = w.joint_state().q_rad;
    let start = BallState {
        position_m: vector![-3.0, 1.5, 0.5],
        velocity_m_s: vector![8.0, 0.0, 4.0],
    };
    w.set_ball(start.position_m, start.velocity_m_s).unwrap();
    for _ in 0..50 {
        w.step_control(&hold).unwrap();
    }
    let sim = w.ball_state();
    let g = vector![0.0, 0.0, -9.81];
    let reference = rk4_flight(start, &g, k, 1e-4, 10_000);
    let no_drag = rk4_flight(start, &g, 0.0, 1e-4, 10_000);
    let err_p = (sim.position_m - reference.position_m).norm();
    let err_v = (sim.velocity_m_s - reference.velocity_m_s).norm();
    let drag_effect = (no_drag.position_m - reference.position_m).norm();
    println!("drag: |sim − RK4| = {err_p:.3e} m, {err_v:.3e} m/s; drag moved the ball by {drag_effect:.3} m");
    assert!(
        drag_effect > 0.05,
        "the drag must matter in this test ({drag_effect} m)"
    );
    assert!(err_p < 1e-3, "position off RK4 by {err_p} m");
    assert!(err_v < 2e-3, "velocity off RK4 by {err_v} m/s");
    assert!(sim.velocity_m_s.x < 8.0 * 0.9, "horizontal speed must drop");
}

fn step_targets(w: &World) -> [f64; BOARD_DOF] {
    let lim = limits();
    let mut target = w.joint_state().q_rad;
    for i in 0..ARM_DOF {
        let up = target[i] + 20.0 * DEG;
        target[i] = if up <= lim[i].max_rad - 1.0 * DEG {
            up
        } else {
            target[i] - 20.0 * DEG
        };
    }
    target
}

#[test]
fn the_arm_tracks_a_20_degree_step_in_every_joint_within_1_degree_in_300ms() {
    let mut w = World::new(&Robot::default(), WorldConfig::default()).unwrap();
    let target = step_targets(&w);
    let mut settled_at = None;
    for period in 1..=50 {
        w.step_control(&target).unwrap();
        let q = w.joint_state().q_rad;
        assert_within_limits(&q, 1e-3, "step response");
        let worst = (0..ARM_DOF).map(|i| (q[i] - target[i]).abs()).fold(0.0, f64::max);
        if worst < 1.0 * DEG && settled_at.is_none() {
            settled_at = Some(period as f64 * 0.02);
        }
        if settled_at.is_some() {
            assert!(
                worst < 1.0 * DEG,
                "left the 1° band again at t = {} s ({}°)",
                period as f64 * 0.02,
                worst / DEG
            );
        }
    }
    let q = w.joint_state().q_rad;
    let final_err = (0..ARM_DOF).map(|i| (q[i] - target[i]).abs()).fold(0.0, f64::max);
    println!(
        "20° step: within 1° after {settled_at:?} s; error after 1 s {:.4}°",
        final_err / DEG
    );
    let t = settled_at.expect("never within 1°");
    assert!(t <= 0.3 + 1e-9, "took {t} s");
}

#[test]
fn a_held_posture_stays_held_under_gravity() {
    let mut w = World::new(&Robot::default(), WorldConfig::default()).unwrap();
    let hold = w.joint_state().q_rad;
    let palm0 = w.palm_pose().position_m;
    let mut worst: f64 = 0.0;
    for _ in 0..100 {
        w.step_control(&hold).unwrap();
        let q = w.joint_state().q_rad;
        worst = (0..ARM_DOF).map(|i| (q[i] - hold[i]).abs()).fold(worst, f64::max);
    }
    let drift = (w.palm_pose().position_m - palm0).norm();
    println!(
        "hold 2 s: worst joint error {:.4}°, palm drift {:.3} mm",
        worst / DEG,
        drift * 1e3
    );
    assert!(worst < 0.5 * DEG, "sagged {}°", worst / DEG);
    assert!(drift < 3e-3, "palm moved {drift} m");
    // Gravity acts: with the motors made weak, the same posture does not hold.
    let mut weak = WorldConfig::default();
    weak.motor.max_torque_nm = [0.2; ARM_DOF];
    let mut w = World::new(&Robot::default(), weak).unwrap();
    for _ in 0..50 {
        w.step_control(&hold).unwrap();
    }
    let q = w.joint_state().q_rad;
    let sag = (0..ARM_DOF).map(|i| (q[i] - hold[i]).abs()).fold(0.0, f64::max);
    assert!(sag > 5.0 * DEG, "weak motors should sag ({}°)", sag / DEG);
}

#[test]
fn the_palm_pose_is_the_fk_of_the_simulated_joint_angles() {
    let kin = ArmKinematics::icub(ArmVersion::V2);
    let mut w = World::new(&Robot::default(), WorldConfig::default()).unwrap();
    let target = step_targets(&w);
    for _ in 0..10 {
        w.step_control(&target).unwrap();
        let q = w.joint_state().q_rad;
        let mut jv = JointVector::zeros();
        jv.rows_mut(TORSO_DOF, ARM_DOF).copy_from_slice(&q[..ARM_DOF]);
        let fk = kin.fk(&jv);
        let sim = w.palm_pose();
        assert!(
            (fk.position_m - sim.position_m).norm() < 2e-4,
            "{} vs {}",
            fk.position_m,
            sim.position_m
        );
        assert!((fk.rotation - sim.rotation).abs().max() < 2e-4);
    }
}

#[test]
fn commands_are_clamped_into_the_limits() {
    let mut w = World::new(&Robot::default(), WorldConfig::default()).unwrap();
    let mut cmd = w.joint_state().q_rad;
    cmd[3] = 10.0; // elbow far beyond 106°
    cmd[1] = -10.0; // shoulder roll far below 0°
    w.step_control(&cmd).unwrap();
    let lim = limits();
    assert_eq!(w.command()[3], lim[3].max_rad);
    assert_eq!(w.command()[1], lim[1].min_rad);
    for _ in 0..50 {
        w.step_control(&cmd).unwrap();
        assert_within_limits(&w.joint_state().q_rad, 1e-3, "clamped command");
    }
    let q = w.joint_state().q_rad;
    assert!((q[3] - lim[3].max_rad).abs() < 1.0 * DEG);
}

#[test]
fn a_nan_command_is_refused_and_the_last_good_one_stays_in_force() {
    let mut w = World::new(&Robot::default(), WorldConfig::default()).unwrap();
    let good = step_targets(&w);
    w.step_control(&good).unwrap();
    let in_force = *w.command();
    let mut bad = good;
    bad[3] = f64::NAN;
    bad[0] = 0.1;
    let err = w.step_control(&bad).unwrap_err();
    assert!(
        matches!(
            &err,
            PhysicsError::NonFiniteCommand { index: 3, name, .. } if name == "r_elbow"
        ),
        "{err:?}"
    );
    assert_eq!(*w.command(), in_force);
    assert!((w.time_s() - 0.04).abs() < 1e-12, "time still advances");
    let mut inf = good;
    inf[12] = f64::INFINITY;
    assert!(w.step_control(&inf).is_err());
    for _ in 0..20 {
        w.step_control(&good).unwrap();
    }
    let q = w.joint_state().q_rad;
    assert!((0..ARM_DOF).all(|i| (q[i] - good[i]).abs() < 1.0 * DEG));
    assert!(w.set_ball(vector![f64::NAN, 0.0, 0.0], Vector3::zeros()).is_err());
}

fn random_command(rng: &mut Rng) -> [f64; BOARD_DOF] {
    let lim = limits();
    std::array::from_fn(|i| rng.range(lim[i].min_rad, lim[i].max_rad))
}

/// A trace of every 20 ms: all joint q, q̇, the palm and ball states, as raw bits.
fn run_trace(seed: u64, periods: usize) -> Vec<u64> {
    let mut rng = Rng::new(seed);
    let mut w = World::new(&Robot::default(), WorldConfig::default()).expect("default world");
    let palm = w.palm_pose().position_m;
    w.set_ball(palm + vector![-1.2, 0.0, 0.1], vector![6.0, 0.0, 1.2])
        .expect("finite ball");
    let mut cmd = w.joint_state().q_rad;
    let mut trace = Vec::new();
    for p in 0..periods {
        if p % 10 == 0 {
            cmd = random_command(&mut rng);
        }
        w.step_control(&cmd).expect("in-limit command");
        let js = w.joint_state();
        let b = w.ball_state();
        let palm = w.palm_pose().position_m;
        trace.extend(js.q_rad.iter().chain(&js.qd_rad_s).map(|v| v.to_bits()));
        trace.extend(
            b.position_m
                .iter()
                .chain(b.velocity_m_s.iter())
                .chain(palm.iter())
                .map(|v| v.to_bits()),
        );
    }
    trace
}

#[test]
fn two_runs_with_the_same_inputs_are_bit_identical() {
    for seed in [7, 11, 2010] {
        let a = run_trace(seed, 150);
        let b = run_trace(seed, 150);
        assert_eq!(a.len(), b.len());
        assert!(a == b, "seed {seed}: traces differ");
    }
    let a = run_trace(7, 150);
    let c = run_trace(8, 150);
    assert!(a != c, "a different command stream must give a different trace");
}

#[test]
fn twenty_seconds_of_random_targets_stay_finite_and_inside_the_limits() {
    let mut rng = Rng::new(2010);
    let mut w = World::new(&Robot::default(), WorldConfig::default()).unwrap();
    let mut cmd = w.joint_state().q_rad;
    let mut worst_excess: f64 = 0.0;
    for p in 0..1000 {
        // New random targets every 20–200 ms, sometimes a ball thrown at the palm.
        if rng.below(10) == 0 || p == 0 {
            cmd = random_command(&mut rng);
        }
        if p % 40 == 0 {
            let palm = w.palm_pose().position_m;
            let from = palm + vector![-1.5, rng.range(-0.2, 0.2), rng.range(-0.2, 0.2)];
            let v = (palm - from) / 0.25 + vector![0.0, 0.0, 9.81 * 0.125];
            w.set_ball(from, v).unwrap();
        }
        w.step_control(&cmd).unwrap();
        let js = w.joint_state();
        assert!(
            js.q_rad.iter().chain(&js.qd_rad_s).all(|v| v.is_finite()),
            "non-finite at period {p}"
        );
        let b = w.ball_state();
        assert!(
            b.position_m
                .iter()
                .chain(b.velocity_m_s.iter())
                .all(|v| v.is_finite())
        );
        for (i, l) in limits().iter().enumerate() {
            worst_excess = worst_excess
                .max(l.min_rad - js.q_rad[i])
                .max(js.q_rad[i] - l.max_rad);
        }
    }
    println!("20 s random: worst limit excess {:.4}°", worst_excess / DEG);
    assert!(
        worst_excess < 0.5 * DEG,
        "left the limits by {}°",
        worst_excess / DEG
    );
}

/// Throws a ball at 8 m/s straight at the palm along its normal and returns the closest
/// signed distance of its centre to the palm plane and its speed along the normal 100 ms
/// later.
fn palm_hit(config: WorldConfig) -> (f64, f64) {
    let mut w = World::new(&Robot::default(), config).unwrap();
    let hold = w.joint_state().q_rad;
    let palm = w.palm_pose();
    let n = palm.palm_direction();
    let from = palm.position_m + n * 0.5;
    let g = vector![0.0, 0.0, -9.81];
    let flight = 0.5 / 8.0;
    let v = -n * 8.0 - g * (0.5 * flight);
    w.set_ball(from, v).unwrap();
    let mut min_side = f64::INFINITY;
    for _ in 0..5 {
        w.step_control(&hold).unwrap();
        let b = w.ball_state();
        let side = (b.position_m - w.palm_pose().position_m).dot(&w.palm_pose().palm_direction());
        min_side = min_side.min(side);
    }
    (min_side, w.ball_state().velocity_m_s.dot(&n))
}

#[test]
fn a_fast_ball_thrown_at_the_palm_stops_at_its_face_without_bouncing() {
    // Behaviour changed with the hand material (restitution 0 combined by Min): the ball
    // used to bounce off the palm; now the palm takes its speed, as a catching hand should.
    let (min_side, vn) = palm_hit(WorldConfig::default());
    println!(
        "palm hit: closest signed distance of the ball centre {min_side:.4} m, then {vn:.3} m/s along the normal"
    );
    assert!(min_side > 0.0, "the ball went through the palm ({min_side} m)");
    assert!(
        vn.abs() < 1.0,
        "the ball should stay at the palm, moves at {vn} m/s"
    );
    // The same throw at a bouncy hand does bounce back: the material is what stops it.
    let mut bouncy = WorldConfig::default();
    bouncy.hand.restitution = 0.7;
    let (_, vn) = palm_hit(bouncy);
    assert!(
        vn > 1.5,
        "a hand of restitution 0.7 should send the ball back ({vn} m/s)"
    );
}

#[test]
fn a_blown_up_state_is_reported_as_a_fault_and_the_world_stays_frozen() {
    let mut w = World::new(&Robot::default(), WorldConfig::default()).unwrap();
    let hold = w.joint_state().q_rad;
    // Finite, but the drag force of 1e37 m/s overflows: the state goes non-finite.
    w.set_ball(vector![-1.0, 0.5, 0.5], vector![1e37, 0.0, 0.0])
        .unwrap();
    let err = w.step_control(&hold).unwrap_err();
    assert!(matches!(err, PhysicsError::Fault { .. }), "{err:?}");
    let t = w.time_s();
    assert!(matches!(w.step_control(&hold), Err(PhysicsError::Fault { .. })));
    assert_eq!(w.time_s(), t, "a faulted world does not advance");
}

#[test]
fn the_hand_joints_move_towards_their_command_at_the_preset_speed() {
    let mut w = World::new(&Robot::default(), WorldConfig::default()).unwrap();
    let start = w.joint_state().q_rad;
    let mut cmd = start;
    let hand = catchds_robot::HandDescription::icub();
    cmd[ARM_DOF..].copy_from_slice(&hand.close_sim_rad);
    for _ in 0..10 {
        w.step_control(&cmd).unwrap();
    }
    let js = w.joint_state();
    let lim = limits();
    for j in 0..catchds_robot::HAND_DOF {
        let i = ARM_DOF + j;
        let goal = lim[i].clamp(cmd[i]);
        let reach = hand.speed_rad_s[j] * 0.2;
        let expected = start[i] + (goal - start[i]).clamp(-reach, reach);
        assert!(
            (js.q_rad[i] - expected).abs() < 1e-9,
            "hand joint {j}: {} vs {expected}",
            js.q_rad[i]
        );
        assert_within_limits(&js.q_rad, 1e-12, "hand");
    }
    // The pinky (100°/s, 90° to go) is still moving at its preset speed.
    assert!((js.qd_rad_s[15] - hand.speed_rad_s[8]).abs() < 1e-9);
}

#[test]
fn a_world_can_move_to_another_thread() {
    // The service will step the world on its own thread.
    fn is_send<T: Send>() {}
    is_send::<World>();
    let w = World::new(&Robot::default(), WorldConfig::default()).unwrap();
    let t = std::thread::spawn(move || {
        let mut w = w;
        let hold = w.joint_state().q_rad;
        w.step_control(&hold).map(|_| w.time_s())
    });
    assert_eq!(t.join().unwrap().unwrap(), 0.02);
}
