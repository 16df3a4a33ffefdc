//! A generator of human-like catching demonstrations of ξ = [x; o; ρ] (Kim, Gribovskaya &
//! Billard 2010, Sec. IV: 40 motion-capture demonstrations of a human catching). These are
//! **synthetic**: no motion capture was recorded for catchds; the generator is built to have
//! the properties the paper's demonstrations have:
//!
//! - start postures beside the body: the right arm hanging with the elbow a little bent
//!   (shoulder pitch −15…0°, roll 10…40°, yaw −10…30°, elbow 15…40°, wrist near 0), the
//!   palm no more than 12 cm in front of the torso-pitch axis and below it;
//! - catch points in front of the robot within the arm's reach: the palm position of a
//!   random arm configuration with the hand in front of the torso (x < −0.17 m, z > −0.05 m),
//!   kept only if the IK reaches it with the wanted palm direction (≤ 1 mm, ≤ 2°);
//! - a palm that turns to face the incoming ball: the ball arrives from the front (+x in the
//!   root frame, x backward) with a random spread, and the final palm direction is
//!   o = −v̂_ball;
//! - bell-shaped speed profiles: position follows a minimum-jerk progress
//!   s(u) = 10u³ − 15u⁴ + 6u⁵ (Flash & Hogan 1985), u = t/T;
//! - curved paths: a lateral bump b·sin(πs) of 3–8 cm, perpendicular to the straight line,
//!   mostly upward and outward;
//! - durations T uniform in 0.5–1.2 s;
//! - the palm turning during the first 80 % of the motion (spherical interpolation with its
//!   own minimum-jerk progress), the hand open (ρ = 1) until 60 % and closing to ρ = 0 over
//!   the last 40 % (minimum-jerk).
//!
//! Samples every 10 ms (100 Hz, as a motion-capture stream would be resampled), with a last
//! sample exactly at T; no noise is added. Same seed → same demonstrations.

use nalgebra::Vector3;

use crate::arm::{IkConfig, IkSolver, IkTarget};
use crate::learning::{Demo, Demos, Table};
use catchds_robot::kinematics::{ArmKinematics, JointVector};
use catchds_robot::rng::Rng;

/// Column names of catching demonstrations.
pub const COLUMNS: [&str; 7] = ["x", "y", "z", "ox", "oy", "oz", "rho"];

/// Sampling period of generated demonstrations \[s\].
pub const DT_S: f64 = 0.01;

/// Why demonstrations could not be generated.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The IK could not be built.
    #[error(transparent)]
    Ik(#[from] crate::arm::IkError),
    /// No reachable catch point was found.
    #[error("no reachable catch point found after {0} tries; check the arm description")]
    NoCatchPoint(usize),
    /// Count out of range.
    #[error("--count must be between 1 and 10000, got {0}")]
    Count(usize),
}

fn min_jerk(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
}

fn slerp(a: &Vector3<f64>, b: &Vector3<f64>, s: f64) -> Vector3<f64> {
    let dot = a.dot(b).clamp(-1.0, 1.0);
    let theta = dot.acos();
    if theta < 1e-9 {
        return *b;
    }
    let st = theta.sin();
    if st.abs() < 1e-9 {
        // Opposite vectors: turn about any perpendicular axis.
        let perp = a
            .cross(&Vector3::z())
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::x);
        let angle = std::f64::consts::PI * s;
        return (a * angle.cos() + perp * angle.sin()).normalize();
    }
    ((a * ((1.0 - s) * theta).sin() + b * (s * theta).sin()) / st).normalize()
}

fn deg(v: f64) -> f64 {
    v.to_radians()
}

/// `count` demonstrations, deterministic for `seed`, for the iCub right arm `kin`.
pub fn generate(count: usize, seed: u64, kin: &ArmKinematics) -> Result<Demos, DemoError> {
    if count == 0 || count > 10_000 {
        return Err(DemoError::Count(count));
    }
    let ik = IkSolver::new(kin.clone(), IkConfig::default())?;
    let mut rng = Rng::new(seed);
    let mut demos = Vec::with_capacity(count);
    for _ in 0..count {
        // Start: arm beside the body (redrawn until the hand is beside or behind the torso
        // front and below the shoulder).
        let q0 = loop {
            let mut q = kin.rest();
            let arm = [
                rng.range(deg(-15.0), 0.0),
                rng.range(deg(10.0), deg(40.0)),
                rng.range(deg(-10.0), deg(30.0)),
                rng.range(deg(15.0), deg(40.0)),
                rng.range(deg(-20.0), deg(20.0)),
                rng.range(deg(-20.0), deg(0.0)),
                rng.range(deg(-5.0), deg(5.0)),
            ];
            for (i, a) in arm.iter().enumerate() {
                q[3 + i] = *a;
            }
            let q = kin.project(&q);
            let p = kin.fk(&q).position_m;
            if p.x > -0.12 && p.z < 0.0 {
                break q;
            }
        };
        let start = kin.fk(&q0);
        // Catch point in front, reachable with the palm facing the ball.
        let mut tries = 0;
        let (p1, o1) = loop {
            tries += 1;
            if tries > 10_000 {
                return Err(DemoError::NoCatchPoint(tries));
            }
            let q: JointVector = kin.random_configuration(&mut rng);
            let p = kin.fk(&q).position_m;
            if !(p.x < -0.17 && p.z > -0.05 && p.y > 0.0) {
                continue;
            }
            let v_ball = Vector3::new(1.0, rng.range(-0.35, 0.35), rng.range(-0.45, 0.25)).normalize();
            let o = -v_ball;
            let Ok(target) = IkTarget::new([p.x, p.y, p.z], [o.x, o.y, o.z]) else {
                continue;
            };
            if ik.solve(&target, &q).reachable {
                break (p, o);
            }
        };
        let p0 = start.position_m;
        let o0 = start.palm_direction();
        let duration = rng.range(0.5, 1.2);
        let line = p1 - p0;
        // Bump direction: perpendicular to the path, mostly upward and outward (+y).
        let up = Vector3::new(0.0, 0.4, 1.0);
        let perp = (up - line * (up.dot(&line) / line.norm_squared().max(1e-12)))
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::z);
        let bump = rng.range(0.03, 0.08);
        let n = (duration / DT_S).floor() as usize;
        let mut t = Vec::with_capacity(n + 2);
        let mut x = Table::new(7);
        for i in 0..=n + 1 {
            let ti = if i <= n { i as f64 * DT_S } else { duration };
            if i == n + 1 && (duration - n as f64 * DT_S) < 1e-6 {
                break;
            }
            let u = ti / duration;
            let s = min_jerk(u);
            let p = p0 + line * s + perp * (bump * (std::f64::consts::PI * s).sin());
            let o = slerp(&o0, &o1, min_jerk(u / 0.8));
            let rho = 1.0 - min_jerk((u - 0.6) / 0.4);
            t.push(ti);
            x.push(&[p.x, p.y, p.z, o.x, o.y, o.z, rho]);
        }
        demos.push(Demo { t, x, v: None });
    }
    Ok(Demos {
        columns: COLUMNS.iter().map(|s| s.to_string()).collect(),
        demos,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use catchds_robot::ArmVersion;

    #[test]
    fn deterministic_for_a_seed_and_different_across_seeds() {
        let kin = ArmKinematics::icub(ArmVersion::V2);
        let a = generate(5, 3, &kin).unwrap();
        let b = generate(5, 3, &kin).unwrap();
        let c = generate(5, 4, &kin).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.to_csv(), b.to_csv());
    }

    #[test]
    fn demonstrations_have_the_papers_properties() {
        let kin = ArmKinematics::icub(ArmVersion::V2);
        let d = generate(40, 1, &kin).unwrap();
        assert_eq!(d.demos.len(), 40);
        assert_eq!(d.dim(), 7);
        for demo in &d.demos {
            let dur = demo.duration();
            assert!((0.5..=1.2).contains(&dur), "duration {dur}");
            let first = demo.x.row(0);
            let last = demo.x.row(demo.len() - 1);
            // Start beside the body (not in front), end in front.
            assert!(first[0] > -0.12 && first[2] < 0.0, "start x {}", first[0]);
            assert!(last[0] < -0.17, "end x {}", last[0]);
            // Unit palm direction throughout; open at start, closed at the end.
            for r in demo.x.rows() {
                let n = (r[3] * r[3] + r[4] * r[4] + r[5] * r[5]).sqrt();
                assert!((n - 1.0).abs() < 1e-9);
                assert!((0.0..=1.0).contains(&r[6]));
            }
            assert_eq!(first[6], 1.0);
            assert!(last[6].abs() < 1e-12);
            // Palm faces the front at the catch (against a ball coming from −x).
            assert!(last[3] < -0.5, "final palm direction {:?}", &last[3..6]);
            // Bell-shaped speed: the peak is in the middle third, the ends are slow.
            let v = demo.velocities();
            let speed: Vec<f64> = v
                .rows()
                .map(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt())
                .collect();
            let (imax, vmax) = speed
                .iter()
                .enumerate()
                .fold((0, 0.0), |b, (i, &s)| if s > b.1 { (i, s) } else { b });
            let frac = imax as f64 / speed.len() as f64;
            assert!((0.3..0.7).contains(&frac), "peak speed at {frac}");
            assert!(speed[0] < 0.05 * vmax && speed[speed.len() - 1] < 0.05 * vmax);
            // Curved: the middle of the path leaves the straight line by centimetres.
            let mid = demo.x.row(demo.len() / 2);
            let (a, b) = (
                Vector3::new(first[0], first[1], first[2]),
                Vector3::new(last[0], last[1], last[2]),
            );
            let m = Vector3::new(mid[0], mid[1], mid[2]);
            let off = ((m - a).cross(&(b - a))).norm() / (b - a).norm();
            assert!(off > 0.02, "path offset {off}");
        }
    }

    #[test]
    fn bad_count_is_an_error() {
        let kin = ArmKinematics::icub(ArmVersion::V2);
        assert!(matches!(generate(0, 1, &kin), Err(DemoError::Count(0))));
    }
}
