#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Catch detection from contacts: a ball dropped into a palm-up
//! hand that closes is caught; dropped beside it, or left in an open hand, it is not.

#[path = "physics_support/mod.rs"]
mod common;

use catchds_physics::Sim;
use catchds_robot::{ARM_DOF, HandDescription};
use catchds_schemas::messages::Outcome;
use common::palm_up_sim;
use nalgebra::Vector3;

const R: f64 = 0.033;
const DROP_M: f64 = 0.10;

/// Drops the ball from 10 cm above the palm point offset by `dx` along the fingers and
/// `dy` across, closes the hand after 0.3 s (`close`), and runs until the episode ends or
/// `periods` pass. Returns the sim and the ball's drop point.
fn drop_into_hand(dx: f64, dy: f64, close: bool, periods: usize) -> (Sim, Vector3<f64>) {
    let (mut sim, mut cmd) = palm_up_sim(6.0);
    let palm = sim.world().palm_pose();
    let p = palm.position_m
        + palm.finger_direction() * dx
        + palm.rotation.column(1) * dy
        + palm.palm_direction() * (R + DROP_M);
    sim.set_ball(p, Vector3::zeros()).unwrap();
    let hand = HandDescription::icub();
    for k in 0..periods {
        if close && k == 15 {
            cmd[ARM_DOF..].copy_from_slice(&hand.close_real_rad);
        }
        sim.step_control(&cmd).unwrap();
        if sim.outcome().is_some() {
            break;
        }
    }
    (sim, p)
}

#[test]
fn a_ball_dropped_into_a_palm_up_hand_that_closes_is_caught() {
    for (dx, dy) in [
        (0.0, 0.0),
        (0.015, 0.0),
        (-0.015, 0.0),
        (0.0, 0.012),
        (0.0, -0.012),
    ] {
        let t_drop = 1.0;
        let (sim, p) = drop_into_hand(dx, dy, true, 200);
        let end = sim
            .outcome()
            .unwrap_or_else(|| panic!("({dx}, {dy}): no outcome"));
        println!("drop at ({dx}, {dy}): {end:?}");
        assert_eq!(end.outcome, Outcome::Caught, "({dx}, {dy}): {}", end.reason);
        assert!(end.reason.contains("held"), "{}", end.reason);
        // The first contact is the palm, after the free fall of 10 cm.
        let fall_s = (2.0 * DROP_M / 9.81_f64).sqrt();
        let tc = end.contact_time_s.expect("contact time");
        assert!(
            (tc - (t_drop + fall_s)).abs() < 0.01,
            "contact at {tc} s, expected {}",
            t_drop + fall_s
        );
        let v = end.ball_speed_at_contact_mps.expect("speed");
        assert!(
            (v - (2.0 * 9.81 * DROP_M).sqrt()).abs() < 0.05,
            "speed at contact {v} m/s"
        );
        let c = Vector3::from(end.catch_position_m.expect("position"));
        assert!(
            (c - (p - Vector3::z() * DROP_M)).norm() < 0.005,
            "caught at {c}, dropped at {p}"
        );
        // Held for 0.5 s after the grasp, which needs the hand to close first.
        assert!(
            end.time_s >= tc + 0.5 + 0.3,
            "caught at {} s, contact at {tc} s",
            end.time_s
        );
        assert!(sim.grasped());
        // The ball is in the hand, resting on the palm.
        let palm = sim.world().palm_pose();
        let rel = sim.true_ball().position_m - palm.position_m;
        assert!(
            (rel.dot(&palm.palm_direction()) - R).abs() < 0.004,
            "ball off the palm: {rel}"
        );
        let ev = end.to_event(7);
        assert_eq!(
            (ev.episode, ev.outcome, ev.stamp_s),
            (7, Outcome::Caught, end.time_s)
        );
        assert_eq!(ev.contact_time_s, end.contact_time_s);
        assert_eq!(ev.reason, end.reason);
    }
}

#[test]
fn a_ball_dropped_beside_the_hand_is_missed() {
    // 9 cm to the side of the palm centre: the 66 mm ball clears the 60 mm palm and the
    // little finger.
    let (sim, _) = drop_into_hand(0.0, 0.09, true, 200);
    let end = sim.outcome().expect("outcome");
    assert_eq!(end.outcome, Outcome::Missed);
    assert_eq!(end.reason, "ball hit the ground");
    assert!(end.contact_time_s.is_none(), "{end:?}");
    // It fell the 10 cm and the 0.7 m down to the ground.
    assert!(end.time_s > 1.3 && end.time_s < 1.6, "{} s", end.time_s);
}

#[test]
fn a_ball_in_an_open_hand_is_not_caught() {
    let (sim, _) = drop_into_hand(0.0, 0.0, false, 400);
    let end = sim.outcome().expect("outcome");
    println!("open hand: {end:?}");
    assert_eq!(end.outcome, Outcome::Missed);
    assert!(!sim.grasped());
    assert!(end.contact_time_s.is_some());
}

#[test]
fn an_opening_hand_lets_the_ball_go_and_the_outcome_stays() {
    let (mut sim, _) = drop_into_hand(0.0, 0.0, true, 200);
    assert_eq!(sim.outcome().map(|e| e.outcome), Some(Outcome::Caught));
    let caught = sim.outcome().cloned();
    let mut cmd = sim.hold_command();
    cmd[ARM_DOF..].copy_from_slice(&HandDescription::icub().open_rad);
    // Tip the palm over (wrist pro-supination) so the released ball falls out.
    cmd[4] = 0.0;
    for _ in 0..100 {
        sim.step_control(&cmd).unwrap();
    }
    assert!(!sim.grasped(), "the open hand still holds the ball");
    assert_eq!(sim.outcome().cloned(), caught, "the outcome must stay set");
}
