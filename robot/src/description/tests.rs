use super::*;

#[test]
fn builtin_descriptions_validate() {
    for v in [ArmVersion::V1, ArmVersion::V2, ArmVersion::V3] {
        RobotDescription::icub(v).validate().expect("built-in is valid");
        ArmDescription::icub(v)
            .with_ikin_limits(v)
            .validate()
            .expect("iKin limits are valid");
    }
}

#[test]
fn v1_and_v2_differ_only_in_d7_and_d9() {
    let a = dh_table(ArmVersion::V1);
    let b = dh_table(ArmVersion::V2);
    for i in 0..CHAIN_DOF {
        if i == 7 || i == 9 {
            assert_ne!(a[i].d_m, b[i].d_m, "link {i}");
        } else {
            assert_eq!(a[i], b[i], "link {i}");
        }
    }
    assert_eq!(b[7].d_m, -0.1413);
    assert_eq!(b[9].d_m, 0.02598);
}

#[test]
fn board_limits_are_the_erzelli02_values() {
    let l = control_board_limits();
    assert!((l[3].max_rad - 8.0 * DEG).abs() < 1e-15);
    assert!((l[6].min_rad - 15.0 * DEG).abs() < 1e-15);
    assert!((l[9].max_rad - 35.0 * DEG).abs() < 1e-15);
    assert_eq!(ArmDescription::default().limits, l);
}

#[test]
fn board_order_is_seven_arm_then_nine_hand() {
    let r = RobotDescription::default();
    let names = r.board_joint_names();
    assert_eq!(names, RIGHT_ARM_BOARD_ORDER);
    assert_eq!(names[3], "r_elbow");
    assert_eq!(names[15], "r_pinky");
    assert_eq!(r.board_limits()[7], r.hand.limits[0]);
}

#[test]
fn json_round_trip_and_unknown_fields_rejected() {
    let r = RobotDescription::icub(ArmVersion::V1);
    let text = serde_json::to_string(&r).expect("serialises");
    let back: RobotDescription = serde_json::from_str(&text).expect("parses");
    assert_eq!(back, r);
    let bad = r#"{"arm": {"limitz": []}}"#;
    assert!(serde_json::from_str::<RobotDescription>(bad).is_err());
    let partial: RobotDescription =
        serde_json::from_str(r#"{"arm": {"torso": {"blocked": [false, false, true]}}}"#)
            .expect("partial file");
    assert_eq!(partial.arm.torso.blocked, [false, false, true]);
    assert_eq!(partial.arm.links, dh_table(ArmVersion::V2));
}

#[test]
fn validation_names_the_problem() {
    let mut r = RobotDescription::default();
    r.arm.limits[4] = JointLimit {
        min_rad: 1.0,
        max_rad: 0.0,
    };
    assert!(matches!(
        r.validate(),
        Err(RobotError::InvertedLimit { ref joint, .. }) if joint == "r_shoulder_roll"
    ));

    let mut r = RobotDescription::default();
    r.arm.links[2].d_m = f64::NAN;
    let e = r.validate().expect_err("NaN must be rejected");
    assert!(e.to_string().contains("arm.links[2].d_m"), "{e}");

    let mut r = RobotDescription::default();
    r.arm.base[0][1] = 1.0; // reflection
    assert!(matches!(r.validate(), Err(RobotError::BadBase { .. })));

    let mut r = RobotDescription::default();
    r.arm.torso.blocked_at_rad[0] = 2.0;
    assert!(matches!(
        r.validate(),
        Err(RobotError::BlockedOutsideLimits { .. })
    ));

    let mut r = RobotDescription::default();
    r.hand.joint_names[0] = "r_elbow".into();
    assert!(matches!(r.validate(), Err(RobotError::DuplicateName { .. })));
}

#[test]
fn version_parses() {
    assert_eq!("v1".parse::<ArmVersion>(), Ok(ArmVersion::V1));
    assert_eq!("V2".parse::<ArmVersion>(), Ok(ArmVersion::V2));
    assert!("v9".parse::<ArmVersion>().is_err());
}
