#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Determinism: the same scenario, seed and commands give
//! byte-identical traces, over 10 seeds of every built-in scene.

use catchds_physics::{Scenario, Sim};
use catchds_robot::Robot;

/// 1.5 s of `scenario` from `seed` with the hold command, the CSV trace of every period,
/// plus the observations and the outcome, as text.
fn trace(scenario: &Scenario, seed: u64) -> String {
    let mut sim = Sim::new(&Robot::default(), scenario, seed).unwrap();
    let hold = sim.hold_command();
    let mut out = sim.trace_header();
    out.push('\n');
    let mut obs = Vec::new();
    for _ in 0..75 {
        sim.step_control(&hold).unwrap();
        sim.write_trace_row(&mut out);
        sim.drain_ball_observations(&mut obs);
    }
    for o in &obs {
        out.push_str(&format!(
            "obs,{},{},{},{}\n",
            o.stamp_s, o.position_m[0], o.position_m[1], o.position_m[2]
        ));
    }
    out.push_str(&format!("{:?}\n", sim.outcome()));
    out
}

#[test]
fn ten_seeds_of_every_scene_give_byte_identical_traces() {
    for name in Scenario::builtin_names() {
        let s = Scenario::builtin(name).unwrap();
        let mut first = Vec::new();
        for seed in 0..10 {
            let a = trace(&s, seed);
            let b = trace(&s, seed);
            assert!(a == b, "{name}, seed {seed}: the traces differ");
            first.push(a);
        }
        for seed in 1..10 {
            assert_ne!(
                first[0], first[seed],
                "{name}: seeds 0 and {seed} give the same trace"
            );
        }
    }
}

#[test]
fn the_trace_row_matches_its_header() {
    let s = Scenario::builtin("throw").unwrap();
    let mut sim = Sim::new(&Robot::default(), &s, 3).unwrap();
    let header = sim.trace_header();
    assert!(!header.ends_with('\n'));
    let cols = header.split(',').count();
    assert_eq!(cols, 1 + 16 + 16 + 3 + 3 + 3);
    assert!(header.starts_with("t_s,q_r_shoulder_pitch,"), "{header}");
    let mut row = String::new();
    sim.step_control(&sim.hold_command()).unwrap();
    sim.write_trace_row(&mut row);
    assert!(row.ends_with('\n') && row.matches('\n').count() == 1);
    let values: Vec<f64> = row.trim_end().split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!(values.len(), cols);
    assert_eq!(values[0], 0.02);
    // Shortest round-trip formatting: the text parses back to the very same bits.
    let b = sim.true_ball();
    assert_eq!(values[33].to_bits(), b.position_m.x.to_bits());
    assert_eq!(values[38].to_bits(), b.velocity_m_s.z.to_bits());
}

#[test]
fn the_trace_header_names_the_described_robots_joints() {
    let mut description = catchds_robot::RobotDescription::icub(catchds_robot::ArmVersion::V2);
    description.arm.joint_names[catchds_robot::TORSO_DOF + 3] = "elbow".into();
    description.hand.joint_names[8] = "little_finger".into();
    let robot = Robot::new(description).unwrap();
    let sim = Sim::new(&robot, &Scenario::builtin("throw").unwrap(), 1).unwrap();
    let header = sim.trace_header();
    let cols: Vec<&str> = header.split(',').collect();
    assert_eq!(cols[1 + 3], "q_elbow", "{header}");
    assert_eq!(cols[1 + 15], "q_little_finger", "{header}");
    assert_eq!(cols[1 + 16 + 3], "qd_elbow", "{header}");
    let default = Sim::new(&Robot::default(), &Scenario::builtin("throw").unwrap(), 1).unwrap();
    assert_eq!(
        default
            .trace_header()
            .replace("r_elbow", "elbow")
            .replace("r_pinky", "little_finger"),
        header
    );
}
