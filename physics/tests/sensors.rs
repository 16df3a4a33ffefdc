#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The sensors: 100 Hz ball observations with Gaussian noise, a
//! latency, a measuring region and drop-outs; joint states at 100 Hz.

use catchds_robot::Robot;
use std::collections::BTreeMap;

use catchds_physics::{Scenario, Sim};
use nalgebra::Vector3;

/// Runs `periods` control periods with the hold command; returns the true ball position
/// at the end of every period (keyed by time in ms) and all drained observations, checking
/// latency on the way.
fn run(
    s: &Scenario,
    seed: u64,
    periods: usize,
) -> (
    BTreeMap<u64, Vector3<f64>>,
    Vec<catchds_schemas::messages::BallObservation>,
) {
    let mut sim = Sim::new(&Robot::default(), s, seed).unwrap();
    let hold = sim.hold_command();
    let mut truth = BTreeMap::new();
    truth.insert(0, sim.true_ball().position_m);
    let mut all = Vec::new();
    let mut batch = Vec::new();
    let latency = s.sensors.latency_s;
    for _ in 0..periods {
        sim.step_control(&hold).unwrap();
        let now = sim.time_s();
        truth.insert((now * 1000.0).round() as u64, sim.true_ball().position_m);
        batch.clear();
        sim.drain_ball_observations(&mut batch);
        for o in &batch {
            assert!(
                o.stamp_s <= now - latency + 1e-9,
                "observation of {} s delivered at {now} s",
                o.stamp_s
            );
            assert!(
                o.stamp_s > now - latency - 0.02 - 1e-9,
                "observation of {} s delivered late, at {now} s",
                o.stamp_s
            );
        }
        all.extend_from_slice(&batch);
    }
    (truth, all)
}

#[test]
fn the_noise_has_the_configured_standard_deviation() {
    let s = Scenario::builtin("wire").unwrap();
    let sigma = s.sensors.noise_std_m;
    let (truth, obs) = run(&s, 11, 250);
    let mut errs = Vec::new();
    for o in &obs {
        let ms = (o.stamp_s * 1000.0).round() as u64;
        if let Some(p) = truth.get(&ms) {
            errs.extend((0..3).map(|i| o.position_m[i] - p[i]));
        }
    }
    let n = errs.len() as f64;
    let mean = errs.iter().sum::<f64>() / n;
    let std = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    println!(
        "noise: {} samples, mean {mean:.5} m, std {std:.5} m (σ = {sigma})",
        errs.len()
    );
    assert!(errs.len() >= 600);
    assert!((std - sigma).abs() < 0.1 * sigma, "std {std} vs σ {sigma}");
    assert!(mean.abs() < 4.0 * sigma / n.sqrt(), "biased noise: mean {mean}");
}

#[test]
fn observations_come_at_100_hz_with_their_measurement_stamp_after_the_latency() {
    for latency in [0.02, 0.05] {
        let mut s = Scenario::builtin("wire").unwrap();
        s.sensors.latency_s = latency;
        s.sensors.noise_std_m = 0.0;
        let (truth, obs) = run(&s, 2, 50);
        // Measured every 10 ms from 0 and delivered once `latency` has passed: by t = 1 s,
        // the samples of 0 … 1 s − latency.
        let expected = ((1.0 - latency) / 0.01).round() as usize + 1;
        assert_eq!(obs.len(), expected, "latency {latency}");
        for (k, o) in obs.iter().enumerate() {
            assert!(
                (o.stamp_s - k as f64 * 0.01).abs() < 1e-12,
                "stamp {k}: {}",
                o.stamp_s
            );
            let ms = (k as u64) * 10;
            if let Some(p) = truth.get(&ms) {
                // No noise: exactly the true position at the stamp.
                assert_eq!(Vector3::from(o.position_m), *p);
            }
        }
    }
}

#[test]
fn nothing_is_observed_outside_the_measuring_region() {
    // Region ends 1.5 m in front of the robot: the thrown ball is seen only before it
    // crosses x = −1.5 m.
    let mut s = Scenario::builtin("throw").unwrap();
    s.sensors.region_max_m[0] = -1.5;
    let (truth, obs) = run(&s, 4, 50);
    assert!(!obs.is_empty());
    let crossed_ms = truth
        .iter()
        .find(|(_, p)| p.x > -1.5)
        .map(|(t, _)| *t)
        .expect("the ball crosses x = -1.5 m");
    for o in &obs {
        assert!(
            o.position_m[0] < -1.5 + 0.02,
            "observed at x = {}",
            o.position_m[0]
        );
        assert!(
            ((o.stamp_s * 1000.0).round() as u64) < crossed_ms,
            "observed at {} s",
            o.stamp_s
        );
    }
    // And a region the ball never enters gives no observation at all.
    s.sensors.region_min_m = [5.0, 5.0, 5.0];
    s.sensors.region_max_m = [6.0, 6.0, 6.0];
    let (_, obs) = run(&s, 4, 50);
    assert!(obs.is_empty());
}

#[test]
fn drop_outs_lose_the_configured_fraction() {
    let mut s = Scenario::builtin("wire").unwrap();
    s.sensors.dropout_probability = 0.5;
    let (_, obs) = run(&s, 8, 200);
    let sampled = (4.0f64 - 0.02) / 0.01 + 1.0;
    let kept = obs.len() as f64 / sampled;
    println!("drop-outs: kept {kept:.3}");
    assert!((kept - 0.5).abs() < 0.08, "kept {kept}");
}

#[test]
fn changing_the_sensors_does_not_change_the_scene() {
    let a = Scenario::builtin("throw").unwrap();
    let mut b = a.clone();
    b.sensors.noise_std_m = 0.02;
    b.sensors.dropout_probability = 0.3;
    let (sa, sb) = (
        Sim::new(&Robot::default(), &a, 5).unwrap(),
        Sim::new(&Robot::default(), &b, 5).unwrap(),
    );
    assert_eq!(sa.scene_init(), sb.scene_init());
    let (ta, _) = run(&a, 5, 30);
    let (tb, _) = run(&b, 5, 30);
    assert_eq!(ta, tb, "the sensors must not change the simulation");
}

#[test]
fn joint_states_come_at_100_hz_stamped() {
    let s = Scenario::builtin("throw").unwrap();
    let mut sim = Sim::new(&Robot::default(), &s, 1).unwrap();
    let hold = sim.hold_command();
    let mut states = Vec::new();
    for _ in 0..10 {
        sim.step_control(&hold).unwrap();
        sim.drain_joint_states(&mut states);
        let last = states.last().expect("a state");
        // The newest sample is the state at the period's end (sampled at each step's end,
        // the state at t = 0 when the episode was built).
        assert!(
            (last.stamp_s - sim.time_s()).abs() < 1e-9,
            "{} at {}",
            last.stamp_s,
            sim.time_s()
        );
    }
    assert_eq!(states.len(), 21);
    for (k, js) in states.iter().enumerate() {
        assert!((js.stamp_s - k as f64 * 0.01).abs() < 1e-9);
        assert_eq!((js.q.len(), js.qdot.len()), (16, 16));
    }
    let mut more = Vec::new();
    sim.drain_joint_states(&mut more);
    assert!(more.is_empty(), "drained twice");
}
