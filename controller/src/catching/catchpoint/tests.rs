use super::*;
use crate::arm::ReachConfig;
use crate::object::{BallDynamics, DragLaw, GRAVITY_M_S2};
use catchds_robot::ArmVersion;
use std::sync::OnceLock;

struct Fixture {
    kin: ArmKinematics,
    reach: ReachModel,
    ik: IkSolver,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let kin = ArmKinematics::icub(ArmVersion::V2);
        let reach = ReachModel::build(
            &kin,
            &ReachConfig {
                samples: 60_000,
                ..Default::default()
            },
        )
        .expect("valid config");
        // The catcher's tracking solver (restarts on): the planner must not use its settings.
        let ik = IkSolver::new(kin.clone(), IkConfig::default()).expect("valid config");
        Fixture { kin, reach, ik }
    })
}

/// Samples a path every 10 ms from `t0` for `n` points.
fn sampled(n: usize, f: impl Fn(f64) -> (Vector3<f64>, Vector3<f64>)) -> Vec<PathPoint> {
    (0..n)
        .map(|i| {
            let t = 0.01 * i as f64;
            let (p, v) = f(t);
            PathPoint {
                t_s: t,
                position_m: p,
                velocity_m_s: v,
            }
        })
        .collect()
}

/// A point where the palm can face `o` with a comfortable margin (checked).
fn reachable(fx: &Fixture, p: Vector3<f64>, o: &Vector3<f64>) -> Vector3<f64> {
    let r = fx.reach.query(&p, Some(o));
    assert!(r.reachable && r.margin_m > 0.03, "{p}: {r:?}");
    p
}

#[test]
fn a_crossing_throw_is_caught_inside_reach_facing_the_ball() {
    let fx = fixture();
    // A tennis-ball throw through a point in front of the right shoulder: the true drag
    // law integrated backwards from there, then predicted forwards.
    let law = DragLaw {
        gravity_m_s2: GRAVITY_M_S2,
        drag_per_m: 0.0195,
    };
    let v_there = Vector3::new(4.0, 0.1, -1.5);
    let o = -v_there.normalize();
    let through = reachable(fx, Vector3::new(-0.28, 0.18, 0.05), &o);
    let there = PathPoint {
        t_s: 0.6,
        position_m: through,
        velocity_m_s: v_there,
    };
    let start = law.propagate(&there, 0.0);
    let mut path = vec![PathPoint::default(); 101];
    law.predict_into(&start, 0.01, &mut path).unwrap();
    let q = fx.kin.rest();
    let hand = fx.kin.fk(&q).position_m;
    let mut planner = CatchPlanner::new(CatchConfig::default()).unwrap();
    let c = planner.plan(&path, 0.0, &hand, &q, &fx.reach, &fx.ik).unwrap();
    // Inside reach, on the path, in time.
    assert!(
        c.margin_m >= 0.01 && fx.reach.margin(&c.position_m) >= 0.01,
        "{c:?}"
    );
    let on_path = path
        .iter()
        .map(|p| (p.position_m - c.position_m).norm())
        .fold(f64::INFINITY, f64::min);
    assert!(on_path < 0.05, "{on_path}");
    assert!(c.duration_s >= planner.time_needed(c.hand_distance_m) - 1e-12);
    assert!((c.t_catch_s - c.duration_s).abs() < 1e-12);
    // Facing the ball: o = −v̂ (up to the allowed tilt), and the IK pose matches it.
    let against = -c.ball_velocity_m_s.normalize();
    assert!(c.palm_direction.dot(&against) >= (0.35f64 + 1e-9).cos(), "{c:?}");
    assert!((c.palm_direction.norm() - 1.0).abs() < 1e-9);
    let pose = fx.kin.fk(&c.q);
    assert!(
        (pose.position_m - c.position_m).norm() < 0.01,
        "{}",
        (pose.position_m - c.position_m).norm()
    );
    assert!(pose.palm_direction().dot(&c.palm_direction) > 3f64.to_radians().cos());
    assert!(fx.kin.is_admissible(&c.q, 1e-9));
    // The least hand motion: no point of the path that is a candidate is nearer.
    for p in &path {
        let d = (p.position_m - hand).norm();
        let ok = fx.reach.margin(&p.position_m) >= 0.01 && p.t_s >= planner.time_needed(d);
        assert!(
            !ok || d >= c.hand_distance_m - 0.1 * 0.05 - 1e-9,
            "{p:?} is nearer"
        );
    }
}

#[test]
fn a_path_a_metre_outside_reach_is_never_in_reach() {
    let fx = fixture();
    // Across in front of the robot, 1.3 m ahead of the root (≈ 1 m beyond the hand).
    let path = sampled(100, |t| {
        (
            Vector3::new(-1.4, -1.0 + 2.0 * t, 0.1),
            Vector3::new(0.0, 2.0, 0.0),
        )
    });
    assert!(path.iter().all(|p| fx.reach.margin(&p.position_m) < -0.9));
    let q = fx.kin.rest();
    let hand = fx.kin.fk(&q).position_m;
    let mut planner = CatchPlanner::new(CatchConfig::default()).unwrap();
    let e = planner
        .plan(&path, 0.0, &hand, &q, &fx.reach, &fx.ik)
        .unwrap_err();
    let NotCatchable::NeverInReach { closest_margin_m } = e else {
        panic!("{e:?}");
    };
    assert!(closest_margin_m < -0.9);
}

#[test]
fn too_soon_for_a_far_hand_unless_a_later_point_exists() {
    let fx = fixture();
    let v = Vector3::new(4.0, 0.0, 0.0);
    let o = -v.normalize();
    let p_in = reachable(fx, Vector3::new(-0.27, 0.2, 0.05), &o);
    // Fast ball: in reach from about 70 ms on, for less than 0.1 s.
    let fast = sampled(60, |t| (p_in + v * (t - 0.08), v));
    let in_reach: Vec<f64> = fast
        .iter()
        .filter(|p| fx.reach.margin(&p.position_m) >= 0.01)
        .map(|p| p.t_s)
        .collect();
    assert!(
        in_reach[0] <= 0.08 && *in_reach.last().unwrap() < 0.15,
        "{in_reach:?}"
    );
    // A hand far away: the palm of an arm stretched down and back.
    let q_far = fx.kin.joint_vector(&[0.0, 0.3, 0.0, 0.3, 0.0, 0.0, 0.0]).unwrap();
    let hand = fx.kin.fk(&q_far).position_m;
    let distance = (hand - p_in).norm();
    assert!(distance > 0.2 && distance < 0.5, "{distance}");
    let mut planner = CatchPlanner::new(CatchConfig::default()).unwrap();
    let e = planner
        .plan(&fast, 0.0, &hand, &q_far, &fx.reach, &fx.ik)
        .unwrap_err();
    assert!(matches!(e, NotCatchable::TooSoon { .. }), "{e:?}");
    // A slow ball in reach from ≈ 0.48 s to ≈ 0.72 s: the arm needs ≈ 0.3 s, so a
    // point is chosen, in time.
    let slow_v = v * 0.125;
    let slow = sampled(150, |t| (p_in + slow_v * (t - 0.6), slow_v));
    let c = planner
        .plan(&slow, 0.0, &hand, &q_far, &fx.reach, &fx.ik)
        .unwrap();
    assert!(
        c.duration_s >= planner.time_needed(c.hand_distance_m) - 1e-12,
        "{c:?}"
    );
    assert!(c.duration_s > 0.4, "{c:?}");
}

#[test]
fn of_two_crossings_the_one_nearer_the_hand_is_chosen() {
    let fx = fixture();
    let v = Vector3::new(4.0, 0.0, -1.2);
    let o = -v.normalize();
    // The reachable shell in front of the shoulder is only ~12 cm deep (margins ≤ 6 cm).
    let a = reachable(fx, Vector3::new(-0.33, 0.15, 0.15), &o);
    let b = reachable(fx, Vector3::new(-0.21, 0.2, -0.05), &o);
    assert!((a - b).norm() > 0.2);
    // In at a (t = 0.4), out to the left of the body, in at b (t = 0.8): the velocity
    // field is kept along v so that the palm may face it at both.
    let out = Vector3::new(-0.3, -0.4, 0.0);
    let waypoints = [
        (0.0, a + Vector3::new(-1.0, 0.0, 0.0)),
        (0.4, a),
        (0.6, out),
        (0.8, b),
        (1.0, b + Vector3::new(0.0, 0.0, -0.8)),
    ];
    let path = sampled(101, |t| {
        let k = waypoints
            .windows(2)
            .position(|w| t <= w[1].0 + 1e-12)
            .unwrap_or(3);
        let (t0, p0) = waypoints[k];
        let (t1, p1) = waypoints[k + 1];
        (p0 + (p1 - p0) * ((t - t0) / (t1 - t0)), v)
    });
    assert!(fx.reach.margin(&out) < 0.0);
    let mut planner = CatchPlanner::new(CatchConfig::default()).unwrap();
    for (near, other) in [(a, b), (b, a)] {
        // A hand 5 cm beside the crossing it should take.
        let hand = near + Vector3::new(0.0, 0.05, 0.0);
        let q0 = fx.reach.seed(&hand, &o).unwrap();
        let c = planner.plan(&path, 0.0, &hand, &q0, &fx.reach, &fx.ik).unwrap();
        assert!((c.position_m - near).norm() < 0.06, "{c:?} for {near}");
        assert!((c.position_m - other).norm() > 0.2);
    }
}

#[test]
fn bad_paths_and_settings_are_refused() {
    let fx = fixture();
    let q = fx.kin.rest();
    let hand = fx.kin.fk(&q).position_m;
    let mut planner = CatchPlanner::new(CatchConfig::default()).unwrap();
    assert_eq!(
        planner.plan(&[], 0.0, &hand, &q, &fx.reach, &fx.ik),
        Err(NotCatchable::EmptyPath)
    );
    let mut path = sampled(10, |t| (Vector3::new(-0.3, 0.2, t), Vector3::new(1.0, 0.0, 0.0)));
    path[4].position_m.x = f64::NAN;
    assert_eq!(
        planner.plan(&path, 0.0, &hand, &q, &fx.reach, &fx.ik),
        Err(NotCatchable::InvalidPath { index: 4 })
    );
    path[4].position_m.x = -0.3;
    path[6].t_s = path[5].t_s;
    assert_eq!(
        planner.plan(&path, 0.0, &hand, &q, &fx.reach, &fx.ik),
        Err(NotCatchable::InvalidPath { index: 6 })
    );
    // Beyond the horizon.
    let later = sampled(100, |_| {
        (Vector3::new(-0.3, 0.2, 0.05), Vector3::new(1.0, 0.0, 0.0))
    });
    let e = planner
        .plan(&later, -2.0, &hand, &q, &fx.reach, &fx.ik)
        .unwrap_err();
    assert!(matches!(e, NotCatchable::TooLate { .. }), "{e:?}");
    for cfg in [
        CatchConfig {
            max_hand_speed_m_s: 0.0,
            ..Default::default()
        },
        CatchConfig {
            reaction_time_s: f64::NAN,
            ..Default::default()
        },
        CatchConfig {
            ik_attempts: 0,
            ..Default::default()
        },
        CatchConfig {
            ik: IkConfig {
                max_restarts: 1,
                ..CatchConfig::planning_ik()
            },
            ..Default::default()
        },
    ] {
        assert!(CatchPlanner::new(cfg).is_err());
    }
}

#[test]
fn tilt_is_bounded_and_goes_toward_the_target_direction() {
    let a = Vector3::new(1.0, 0.0, 0.0);
    let b = Vector3::new(0.0, 1.0, 0.0);
    let t = tilt_toward(&a, &b, 0.3);
    assert!((angle(&a, &t) - 0.3).abs() < 1e-12);
    assert!((angle(&t, &b) - (std::f64::consts::FRAC_PI_2 - 0.3)).abs() < 1e-12);
    assert_eq!(tilt_toward(&a, &b, 2.0), b);
}
