#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Continuous collision detection: a ball thrown at 8 m/s never tunnels through
//! the palm, over 1,000 seeded throws aimed at it.

use catchds_physics::{World, WorldConfig, hand};
use catchds_robot::Robot;
use catchds_robot::rng::Rng;
use nalgebra::{Vector3, vector};

#[test]
fn a_thousand_seeded_8_m_s_throws_at_the_palm_never_tunnel_through_it() {
    // Aim points on the palm face (inside the box's footprint with a 5 mm margin), up to 20°
    // off the normal, from 0.4 m away; the ball's centre is checked every 1 ms for 80 ms and
    // must never be behind the palm plane inside the palm's footprint. Between throws the
    // ball is parked and the arm recovers for 20 ms.
    let mut rng = Rng::new(88);
    let mut w = World::new(&Robot::default(), WorldConfig::default()).unwrap();
    let hold = w.joint_state().q_rad;
    let g = vector![0.0, 0.0, -9.81];
    let (cx, hx, hy) = (hand::PALM_CENTRE_M[0], hand::PALM_HALF_M[0], hand::PALM_HALF_M[1]);
    let (mut stopped, mut worst) = (0, f64::INFINITY);
    for throw in 0..1000 {
        let palm = w.palm_pose();
        let (x, y, n) = (
            palm.finger_direction(),
            palm.rotation.column(1).into_owned(),
            palm.palm_direction(),
        );
        let aim = palm.position_m
            + x * (cx + rng.range(-(hx - 0.005), hx - 0.005))
            + y * rng.range(-(hy - 0.005), hy - 0.005);
        let tilt = rng.range(0.0, 20f64.to_radians());
        let phi = rng.range(0.0, std::f64::consts::TAU);
        let dir = (-n * tilt.cos() + (x * phi.cos() + y * phi.sin()) * tilt.sin()).normalize();
        let dist = 0.4;
        let flight = dist / 8.0;
        let from = aim - dir * dist - g * (0.5 * flight * flight);
        w.set_ball(from, dir * 8.0).unwrap();
        let mut min_side = f64::INFINITY;
        for _ in 0..80 {
            w.advance(1).unwrap();
            let rel = w.ball_state().position_m - palm.position_m;
            let (lx, ly, side) = (rel.dot(&x), rel.dot(&y), rel.dot(&n));
            if (lx - cx).abs() < hx && ly.abs() < hy {
                min_side = min_side.min(side);
            }
        }
        assert!(
            min_side > 0.0,
            "throw {throw}: the ball centre went {min_side} m behind the palm"
        );
        worst = worst.min(min_side);
        if w.ball_state().velocity_m_s.dot(&n).abs() < 1.0 {
            stopped += 1;
        }
        w.set_ball(vector![-2.0, -1.0, 1.0], Vector3::zeros()).unwrap();
        w.set_command(&hold).unwrap();
        w.advance(20).unwrap();
    }
    println!(
        "CCD: 1000 throws, closest ball centre {worst:.4} m in front of the palm plane, {stopped} stopped at the hand"
    );
    // The palm takes the ball's speed (restitution 0): almost all throws end at the hand.
    assert!(stopped >= 900, "only {stopped}/1000 throws stopped at the hand");
}
