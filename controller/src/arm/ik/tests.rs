use super::*;
use catchds_robot::{ArmDescription, ArmVersion, JointLimit, TorsoLock};

fn solver() -> IkSolver {
    IkSolver::new(ArmKinematics::icub(ArmVersion::V2), IkConfig::default()).expect("valid")
}

#[test]
fn reaches_fk_targets_inside_limits_from_warm_and_rest_starts() {
    let s = solver();
    let kin = s.kinematics().clone();
    let mut rng = Rng::new(5);
    let (mut ok_warm, mut ok_rest) = (0, 0);
    let n = 200;
    for _ in 0..n {
        let qt = kin.random_configuration(&mut rng);
        let target = IkTarget::from_pose(&kin.fk(&qt));
        let mut q0 = qt;
        for i in 3..DOF {
            q0[i] += rng.range(-0.15, 0.15);
        }
        for start in [q0, kin.rest()] {
            let sol = s.solve(&target, &start);
            assert!(kin.is_admissible(&sol.q, 1e-12), "outside limits: {}", sol.q);
            assert!(sol.position_error_m.is_finite() && sol.direction_error_rad.is_finite());
            // The reported residual is the true one.
            let (pe, de) = s.residual(&target, &sol.q);
            assert!((pe - sol.position_error_m).abs() < 1e-12);
            assert!((de - sol.direction_error_rad).abs() < 1e-12);
            assert_eq!(sol.reachable, pe <= 1e-3 && de <= 2f64.to_radians());
        }
        ok_warm += s.solve(&target, &q0).reachable as usize;
        ok_rest += s.solve(&target, &kin.rest()).reachable as usize;
    }
    assert!(ok_warm >= n * 99 / 100, "warm: {ok_warm}/{n}");
    assert!(ok_rest >= n * 95 / 100, "rest: {ok_rest}/{n}");
}

#[test]
fn palm_direction_is_reached_from_rest() {
    let s = solver();
    let kin = s.kinematics();
    // Palm turned forward-down in front of the chest (FK of a known configuration, so
    // reachable), solved from the rest posture.
    let qt = kin
        .joint_vector(&[-0.9, 0.5, 0.4, 1.2, -0.4, -0.3, 0.1])
        .expect("7 joints");
    let target = IkTarget::from_pose(&kin.fk(&qt));
    let sol = s.solve(&target, &kin.rest());
    assert!(sol.reachable, "{sol:?}");
    let pose = kin.fk(&sol.q);
    let cos = pose.palm_direction().dot(target.palm_direction());
    assert!(cos > 2f64.to_radians().cos(), "{cos}");
    assert!((pose.position_m - target.position_m()).norm() < 1e-3);
}

#[test]
fn rotation_about_the_palm_normal_is_not_an_error() {
    let kin = ArmKinematics::icub(ArmVersion::V2);
    let pose = kin.fk(&kin.rest());
    let target = IkTarget::from_pose(&pose);
    // The same palm, turned 90° about its own normal: zero direction error.
    let rz = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 1.2);
    let rolled = PalmPose {
        rotation: pose.rotation * rz.matrix(),
        ..pose
    };
    let (_, eo, _, derr) = errors(&rolled, &target);
    assert!(derr < 1e-12 && eo.norm() < 1e-12, "{derr}");
    // Turned 30° about the finger axis: 30° of direction error, about that axis.
    let rx = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), 30f64.to_radians());
    let tilted = PalmPose {
        rotation: pose.rotation * rx.matrix(),
        ..pose
    };
    let (_, eo, _, derr) = errors(&tilted, &target);
    assert!((derr - 30f64.to_radians()).abs() < 1e-12);
    let finger = tilted.finger_direction();
    assert!((eo.normalize().dot(&finger).abs() - 1.0).abs() < 1e-9);
    // Opposite directions still give a finite, π-long error.
    let flipped = PalmPose {
        rotation: pose.rotation
            * nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI).matrix(),
        ..pose
    };
    let (_, eo, _, derr) = errors(&flipped, &target);
    assert!((derr - std::f64::consts::PI).abs() < 1e-9 && (eo.norm() - std::f64::consts::PI).abs() < 1e-9);
}

#[test]
fn a_finger_hint_turns_the_hand_about_the_palm_normal_only() {
    let s = solver();
    let kin = s.kinematics();
    // A reachable palm pose in front of the chest, tilted 45° off vertical.
    let target = IkTarget::normalised([-0.28, 0.12, 0.05], [-1.0, -0.2, 1.0]).expect("finite");
    let plain = s.solve(&target, &kin.rest());
    assert!(plain.reachable, "{plain:?}");
    let pose = kin.fk(&plain.q);
    // Hint: the finger axis downhill (gravity projected on the palm plane).
    let hinted_target = target.with_finger_hint([0.0, 0.0, -1.0]).expect("finite");
    let mut q = plain.q;
    // Tracking: a few warm-started solves, as the catcher does tick after tick.
    for _ in 0..10 {
        q = s.solve(&hinted_target, &q).q;
    }
    let hinted = kin.fk(&q);
    // The angle between the finger axis and gravity projected on the palm plane.
    let off_downhill = |p: &PalmPose| {
        let o = p.palm_direction();
        let g = -Vector3::z();
        let along = (g - o * o.dot(&g)).normalize();
        p.finger_direction().dot(&along).clamp(-1.0, 1.0).acos()
    };
    assert!(
        off_downhill(&pose) > 0.3,
        "the plain solution is not downhill already"
    );
    assert!(
        off_downhill(&hinted) < 0.1,
        "{} rad off downhill",
        off_downhill(&hinted)
    );
    // The primary task is still met.
    let (perr, derr) = s.residual(&hinted_target, &q);
    assert!(perr < 1e-3 && derr < 2f64.to_radians(), "{perr} {derr}");
    // A hint along the palm normal asks nothing; bad hints are typed errors.
    let along = target
        .with_finger_hint(pose.palm_direction().into())
        .expect("finite");
    let sol = s.solve(&along, &plain.q);
    assert!((sol.q - plain.q).amax() < 1e-9, "no roll wanted, no motion");
    assert!(matches!(
        target.with_finger_hint([f64::NAN, 0.0, 0.0]),
        Err(IkError::NonFinite {
            what: "finger_hint",
            ..
        })
    ));
    assert!(matches!(
        target.with_finger_hint([0.0; 3]),
        Err(IkError::ZeroDirection { .. })
    ));
}

#[test]
fn bad_input_is_a_typed_error() {
    let s = solver();
    let q0 = [0.0; 7];
    assert!(matches!(
        s.solve_slices(&[0.0, 0.1, 0.0], &[0.0, 0.0, 0.0], &q0),
        Err(IkError::ZeroDirection { .. })
    ));
    assert!(matches!(
        s.solve_slices(&[0.0, 0.1, 0.0], &[0.0, 0.0, 2.0], &q0),
        Err(IkError::NotUnit { norm }) if (norm - 2.0).abs() < 1e-12
    ));
    assert!(matches!(
        s.solve_slices(&[0.0, f64::NAN, 0.0], &[0.0, 0.0, 1.0], &q0),
        Err(IkError::NonFinite {
            what: "position",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        s.solve_slices(&[0.0, 0.1, 0.0], &[0.0, f64::INFINITY, 1.0], &q0),
        Err(IkError::NonFinite {
            what: "palm_direction",
            ..
        })
    ));
    assert!(matches!(
        s.solve_slices(&[0.0, 0.1, 0.0], &[0.0, 0.0, 1.0], &[0.0; 8]),
        Err(IkError::Joints(KinematicsError::JointCount { got: 8 }))
    ));
    let mut nan_q = [0.0; 7];
    nan_q[3] = f64::NAN;
    assert!(matches!(
        s.solve_slices(&[0.0, 0.1, 0.0], &[0.0, 0.0, 1.0], &nan_q),
        Err(IkError::Joints(KinematicsError::NonFinite { .. }))
    ));
    assert!(matches!(
        s.solve_slices(&[0.0, 0.1], &[0.0, 0.0, 1.0], &q0),
        Err(IkError::Length {
            what: "position",
            got: 2,
            ..
        })
    ));
    // Normalising is explicit.
    let t = IkTarget::normalised([0.0; 3], [0.0, 0.0, 2.0]).expect("nonzero");
    assert_eq!(t.palm_direction().z, 1.0);
    assert!(IkTarget::normalised([0.0; 3], [0.0; 3]).is_err());
}

#[test]
fn bad_config_is_rejected() {
    let kin = ArmKinematics::icub(ArmVersion::V2);
    let cfg = IkConfig {
        direction_weight_m: 0.0,
        ..IkConfig::default()
    };
    assert!(matches!(
        IkSolver::new(kin.clone(), cfg),
        Err(IkError::Config {
            field: "direction_weight_m",
            ..
        })
    ));
    let cfg = IkConfig {
        restart_pool: 65,
        ..IkConfig::default()
    };
    assert!(IkSolver::new(kin, cfg).is_err());
}

#[test]
fn the_step_is_the_damped_least_squares_step_of_the_module_docs() {
    let s = solver();
    let cfg = s.config();
    let mut rng = Rng::new(11);
    let (mut damped, mut undamped) = (0, 0);
    for trial in 0..200 {
        let mut jt = TaskJacobian::from_fn(|_, _| rng.normal() * 0.3);
        if trial % 4 == 0 {
            // Rank 4: a singular task, which must get the largest damping.
            let row = jt.row(0).clone_owned();
            jt.set_row(1, &row);
        }
        let e = TaskVector::from_fn(|_, _| rng.normal());
        // Reference: σ_min from a full eigen decomposition, an explicit inverse.
        let a: Matrix5<f64> = jt * jt.transpose();
        let sigma_min = a.symmetric_eigen().eigenvalues.min().max(0.0).sqrt();
        let mut lambda2 = cfg.min_damping.powi(2);
        if sigma_min < cfg.singular_threshold {
            let r = sigma_min / cfg.singular_threshold;
            lambda2 += cfg.max_damping.powi(2) * (1.0 - r * r);
            damped += 1;
        } else {
            undamped += 1;
        }
        let inverse = (a + Matrix5::identity() * lambda2).try_inverse().expect("SPD");
        let reference = jt.transpose() * (inverse * e);
        let step = s.damped_inverse(&jt).apply(&jt, &e);
        assert!(
            (step - reference).norm() <= 1e-8 * (1.0 + reference.norm()),
            "trial {trial}: {step} vs {reference}"
        );
    }
    // Both cases ran: the 50 singular tasks (and any badly conditioned one) damped.
    assert!(damped >= 50 && undamped > 100, "{damped} damped, {undamped} not");
    // A non-finite Jacobian gives no step rather than a non-finite one.
    let mut bad = TaskJacobian::zeros();
    bad[(0, 0)] = f64::NAN;
    let e = TaskVector::from_element(1.0);
    assert_eq!(s.damped_inverse(&bad).apply(&bad, &e), JointVector::zeros());
}

/// Arm with a fully stretchable elbow, so q = 0 (elbow 0) is exactly singular.
fn stretchable() -> IkSolver {
    let mut desc = ArmDescription::default();
    desc.limits[6] = JointLimit::from_deg(-5.0, 106.0);
    IkSolver::new(ArmKinematics::new(&desc).expect("valid"), IkConfig::default()).expect("valid")
}

#[test]
fn stretched_arm_singularity_does_not_blow_up() {
    let s = stretchable();
    let kin = s.kinematics();
    let q0 = kin.project(&JointVector::zeros()); // arm hanging straight down
    let pose = kin.fk(&q0);
    // A point 5 cm beyond the fingertips' line, straight down: out of reach, and the
    // Jacobian at q0 is rank-deficient along it.
    let beyond = pose.position_m + Vector3::new(0.0, 0.0, -0.05);
    let target = IkTarget::new(beyond.into(), pose.palm_direction().into()).expect("valid");
    let no_restart = IkSolver::new(
        kin.clone(),
        IkConfig {
            max_restarts: 0,
            ..IkConfig::default()
        },
    )
    .expect("valid");
    for solver in [&s, &no_restart] {
        let sol = solver.solve(&target, &q0);
        assert!(sol.q.iter().all(|v| v.is_finite()), "{sol:?}");
        assert!(kin.is_admissible(&sol.q, 1e-12));
        assert!(!sol.reachable);
        // Never farther than where it started, and the gap is about the 5 cm overshoot.
        assert!(sol.position_error_m <= 0.05 + 1e-9, "{sol:?}");
        assert!(sol.position_error_m > 0.04, "{sol:?}");
        // One step from the singular start stays small (damping works).
        assert!((sol.q - q0).norm() < 1.0, "{}", sol.q - q0);
    }
    // From the singular start, a reachable target nearby is still reached.
    let near = pose.position_m + Vector3::new(-0.03, 0.0, 0.02);
    let target = IkTarget::new(near.into(), pose.palm_direction().into()).expect("valid");
    let sol = s.solve(&target, &q0);
    assert!(sol.reachable, "{sol:?}");
}

#[test]
fn out_of_reach_target_is_flagged_in_bounded_iterations() {
    let s = solver();
    let kin = s.kinematics();
    let cfg = s.config();
    let cap = cfg.max_iterations + cfg.max_restarts * cfg.restart_iterations;
    let target = IkTarget::new([-2.0, 1.0, 1.5], [0.0, 0.0, 1.0]).expect("valid");
    let sol = s.solve(&target, &kin.rest());
    assert!(!sol.reachable);
    assert!(sol.iterations <= cap, "{} > {cap}", sol.iterations);
    assert!(sol.q.iter().all(|v| v.is_finite()));
    assert!(kin.is_admissible(&sol.q, 1e-12));
    // The closest pose: the palm is as far out towards the target as the arm goes, so
    // the error is the distance minus roughly the reach (shoulder ≈ 0.21 m from root,
    // reach ≈ 0.36 m): well under the distance from the rest pose.
    let rest_err = s.residual(&target, &kin.rest()).0;
    assert!(
        sol.position_error_m < rest_err - 0.1,
        "{} vs {rest_err}",
        sol.position_error_m
    );
}

#[test]
fn torso_unblocked_solver_moves_the_torso_when_needed() {
    let desc = ArmDescription::default().with_torso(TorsoLock::free());
    let kin = ArmKinematics::new(&desc).expect("valid");
    let s = IkSolver::new(kin.clone(), IkConfig::default()).expect("valid");
    // Far in front: beyond the arm alone, within reach with the torso leaning.
    let mut qt = kin.rest();
    qt[0] = 0.6;
    let target = IkTarget::from_pose(&kin.fk(&qt));
    let sol = s.solve(&target, &kin.rest());
    assert!(sol.reachable, "{sol:?}");
    assert!(sol.q[0].abs() > 0.05);
    let blocked = solver();
    let sol = blocked.solve(&target, &blocked.kinematics().rest());
    assert_eq!(sol.q[0], 0.0);
}
