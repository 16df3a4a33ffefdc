#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Determinism: the same scenario, seed and commands give
//! byte-identical traces, over 10 seeds of every built-in scene.

use catchds_physics::{Scenario, SettledWorlds, Sim};
use catchds_robot::Robot;

/// 1.5 s of `scenario` from `seed` with the hold command, the CSV trace of every period,
/// plus the observations and the outcome, as text.
fn trace(scenario: &Scenario, seed: u64) -> String {
    let sim = Sim::new(&Robot::default(), scenario, seed).unwrap();
    let hold = sim.hold_command();
    run(sim, 75, |_| hold)
}

/// `periods` control periods of `sim` with `command(period)`: the CSV trace of every period,
/// the joint states and ball observations, and the outcome, as text.
fn run(mut sim: Sim, periods: usize, command: impl Fn(usize) -> [f64; 16]) -> String {
    let mut out = sim.trace_header();
    out.push('\n');
    let mut obs = Vec::new();
    let mut states = Vec::new();
    for k in 0..periods {
        sim.step_control(&command(k)).unwrap();
        sim.write_trace_row(&mut out);
        sim.drain_ball_observations(&mut obs);
        sim.drain_joint_states(&mut states);
    }
    for j in &states {
        out.push_str(&format!("state,{},{:?},{:?}\n", j.stamp_s, j.q, j.qdot));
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

/// The arm swinging through ±0.3 rad on four joints around the hold posture, the hand
/// closing from 1 s on: contacts, a moving multibody and waking fingers, not a still arm.
fn swing(hold: [f64; 16]) -> impl Fn(usize) -> [f64; 16] {
    move |k| {
        let t = k as f64 * 0.02;
        let mut c = hold;
        for (i, phase) in [(0, 0.0), (1, 1.0), (3, 2.0), (4, 3.0)] {
            c[i] += 0.3 * (2.0 * t + phase).sin();
        }
        if t >= 1.0 {
            for q in &mut c[8..] {
                *q += 0.8;
            }
        }
        c
    }
}

#[test]
fn an_episode_in_a_copied_settled_world_is_the_fresh_worlds_bit_for_bit() {
    let robot = Robot::default();
    // One cache across scenes and seeds: the copies must not change what is kept.
    let mut worlds = SettledWorlds::new(&robot);
    for round in 0..2 {
        for name in Scenario::builtin_names() {
            let s = Scenario::builtin(name).unwrap();
            for seed in [0, 1, 7] {
                let fresh = Sim::new(&robot, &s, seed).unwrap();
                let hold = fresh.hold_command();
                let want = run(fresh, 150, swing(hold));
                let copied = Sim::from_settled(&mut worlds, &s, seed).unwrap();
                let got = run(copied, 150, swing(hold));
                assert!(
                    got == want,
                    "{name}, seed {seed}, round {round}: the copied world's episode differs"
                );
            }
        }
    }
    // A scenario with another world configuration gets its own settled world.
    let mut heavy = Scenario::builtin("throw").unwrap();
    heavy.world.gravity_m_s2 = 12.0;
    let fresh = Sim::new(&robot, &heavy, 3).unwrap();
    let hold = fresh.hold_command();
    let want = run(fresh, 50, swing(hold));
    assert_eq!(
        run(
            Sim::from_settled(&mut worlds, &heavy, 3).unwrap(),
            50,
            swing(hold)
        ),
        want
    );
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
