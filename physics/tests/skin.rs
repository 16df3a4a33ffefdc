#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The palm's skin (`SkinConfig`, `physics/CONTACT.md`): a ball on a tilted palm, a ball
//! dropped on the palm, and the skin's effect on the rolling ball.

use catchds_physics::{World, WorldConfig};
use catchds_robot::kinematics::{ArmKinematics, JointVector, arm_joints};
use catchds_robot::rng::Rng;
use catchds_robot::{ARM_DOF, ArmVersion, BOARD_DOF, Robot};
use nalgebra::Vector3;

const DEG: f64 = std::f64::consts::PI / 180.0;

/// Arm angles (found by a seeded random search over the joint limits) that turn the palm up,
/// tilted `tilt` from the vertical, sloping down towards the little-finger edge (palm +y,
/// where nothing of the open hand stops a ball), in front of the chest.
fn palm_tilted(tilt: f64) -> [f64; ARM_DOF] {
    let kin = ArmKinematics::icub(ArmVersion::V2);
    let mut rng = Rng::new(15);
    let mut best: Option<(f64, JointVector)> = None;
    for _ in 0..200_000 {
        let q = kin.random_configuration(&mut rng);
        let p = kin.fk(&q);
        let n = p.palm_direction();
        let up = Vector3::z();
        if p.position_m.x > -0.2 || p.position_m.z < -0.1 {
            continue;
        }
        // Downhill along the palm, towards the little-finger edge (no term for a level palm).
        let y = p.rotation.column(1).into_owned();
        let downhill = (-up + n * n.dot(&up))
            .try_normalize(1e-9)
            .map_or(0.0, |d| if tilt > 0.0 { 1.0 - d.dot(&y) } else { 0.0 });
        let cost = (n.dot(&up).clamp(-1.0, 1.0).acos() - tilt).abs() + 0.2 * downhill;
        if best.as_ref().is_none_or(|(c, _)| cost < *c) {
            best = Some((cost, q));
        }
    }
    let (cost, q) = best.unwrap();
    assert!(cost < 0.02, "no palm pose found near {tilt} rad (cost {cost})");
    arm_joints(&q)
}

fn command(w: &World, arm: &[f64; ARM_DOF]) -> [f64; BOARD_DOF] {
    let mut c = *w.command();
    c[..ARM_DOF].copy_from_slice(arm);
    c
}

/// Holds the palm `tilt` from the vertical, sets the ball on its centre rolling down the
/// slope at `speed` m/s, and returns the palm and the ball's positions every 20 ms for `s`.
fn roll_on_palm(config: WorldConfig, tilt: f64, speed: f64, s: f64) -> (Vector3<f64>, Vec<Vector3<f64>>) {
    let mut w = World::new(&Robot::default(), config).unwrap();
    let hold = command(&w, &palm_tilted(tilt));
    for _ in 0..50 {
        w.step_control(&hold).unwrap();
    }
    let palm = w.palm_pose();
    let n = palm.palm_direction();
    let downhill = (-Vector3::z() + n * n.dot(&Vector3::z())).normalize();
    let r = config.ball.radius_m;
    let start = palm.position_m + n * (r + 0.0005);
    w.set_ball(start, downhill * speed).unwrap();
    let mut path = Vec::new();
    for _ in 0..(s / 0.02) as usize {
        w.step_control(&hold).unwrap();
        path.push(w.ball_state().position_m);
    }
    (start, path)
}

fn rigid() -> WorldConfig {
    let mut c = WorldConfig::default();
    c.hand.skin.rolling_resistance = 0.0;
    c
}

#[test]
fn a_ball_on_a_palm_tilted_15_degrees_stops_on_the_skin_and_rolls_off_without_it() {
    let tilt = 15.0 * DEG;
    let skin = WorldConfig::default();
    let mu = skin.hand.skin.rolling_resistance;
    let v0 = 0.05;
    // Rolling down a slope θ against the couple μ_r r N: a = 5/7 g (μ_r cos θ − sin θ),
    // so a ball rolling at v0 stops within v0² / 2a.
    let decel = 5.0 / 7.0 * 9.81 * (mu * tilt.cos() - tilt.sin());
    assert!(decel > 0.0, "μ_r = {mu} cannot hold a ball on a 15° palm");
    let stop = v0 * v0 / (2.0 * decel);
    let (start, path) = roll_on_palm(skin, tilt, v0, 1.0);
    let moved: Vec<f64> = path.iter().map(|p| (p - start).norm()).collect();
    let last = moved.len() - 1;
    eprintln!(
        "skin: stops within {:.1} mm predicted; moved {:.1} mm at 0.2 s, {:.1} mm at 1 s",
        stop * 1e3,
        moved[9] * 1e3,
        moved[last] * 1e3
    );
    assert!(
        (moved[last] - moved[last - 10]).abs() < 0.5e-3,
        "the ball still moves on the skin"
    );
    assert!(
        moved[last] < 1.5 * stop,
        "the ball rolled {} m on the skin",
        moved[last]
    );
    let (start, path) = roll_on_palm(rigid(), tilt, v0, 1.0);
    let gone = (path.last().unwrap() - start).norm();
    eprintln!("rigid: {:.1} mm from where it was set after 1 s", gone * 1e3);
    assert!(gone > 0.1, "without the skin the ball should roll off ({gone} m)");
}

/// Holds the palm level, drops the ball from `height` m above it (centre over the palm's
/// centre) and returns the highest the ball's bottom rises above the palm after its first
/// touch \[m\].
fn rebound(config: WorldConfig, height: f64) -> f64 {
    let mut w = World::new(&Robot::default(), config).unwrap();
    let hold = command(&w, &palm_tilted(0.0));
    for _ in 0..50 {
        w.step_control(&hold).unwrap();
    }
    let palm = w.palm_pose();
    let n = palm.palm_direction();
    let r = config.ball.radius_m;
    w.set_ball(palm.position_m + n * (r + height), Vector3::zeros())
        .unwrap();
    let (mut touched, mut top) = (false, 0.0_f64);
    for _ in 0..800 {
        w.advance(1).unwrap();
        let gap = (w.ball_state().position_m - w.palm_pose().position_m).dot(&n) - r;
        touched |= gap < 1e-3;
        if touched {
            top = top.max(gap);
        }
    }
    assert!(touched, "the ball never reached the palm");
    top
}

#[test]
fn a_ball_dropped_on_the_palm_rebounds_as_the_skins_restitution_says() {
    let h = 0.3;
    // The skin's restitution is 0 (`HandConfig::restitution`): the ball lands plastically.
    let plastic = rebound(WorldConfig::default(), h);
    eprintln!("default skin (e = 0): rebound {:.2} mm", plastic * 1e3);
    assert!(
        plastic < 1e-3,
        "the skin's e = 0 contact bounced the ball {plastic} m"
    );
    // A springier surface bounces it more, but under e² h: the palm is the end of an arm
    // held by position motors, which gives under the impact and keeps part of the energy
    // (measured: e = 1 returns the ball 19 mm of 300).
    let mut last = plastic;
    for e in [0.3, 0.6, 1.0] {
        let mut c = WorldConfig::default();
        c.hand.restitution = e;
        let top = rebound(c, h);
        eprintln!(
            "e = {e}: rebound {:.1} mm, e² h = {:.1} mm",
            top * 1e3,
            e * e * h * 1e3
        );
        assert!(
            top > last && top < e * e * h,
            "e = {e}: rebound {top} m after {last} m"
        );
        last = top;
    }
}
