use super::*;

#[test]
fn a_surfaces_file_with_no_surface_is_refused() {
    let text = format!(r#"{{"format_version": 1, "kind": "{KIND_SURFACES}", "surfaces": []}}"#);
    let e = Surfaces::parse(&text, "s.json").unwrap_err().to_string();
    assert!(e.contains("field `surfaces`: empty"), "{e}");
}
use crate::object::{DragLaw, Throw};
use catchds_robot::rng::Rng;

/// A ball rolling down a 20° plane (5/7 g sin θ, no noise in the law) from (−1.6, y, ·)
/// and flying off its edge at downhill coordinate `EDGE` under drag, observed at 100 Hz
/// with 3 mm noise.
const ANGLE: f64 = 20.0;
const EDGE: f64 = -0.2;

fn geometry() -> (Vector3<f64>, Vector3<f64>, f64) {
    let th = ANGLE.to_radians();
    let n = Vector3::new(th.sin(), 0.0, th.cos());
    let d = Vector3::new(th.cos(), 0.0, -th.sin());
    (n, d, 0.25)
}

fn law() -> DragLaw {
    DragLaw {
        gravity_m_s2: GRAVITY_M_S2,
        drag_per_m: 0.01,
    }
}

fn true_path(lateral: f64, speed: f64) -> Vec<(f64, Vector3<f64>)> {
    let (n, d, off) = geometry();
    let across = n.cross(&d);
    let a_roll = d * (5.0 / 7.0 * 9.81 * ANGLE.to_radians().sin());
    let mut p = n * off + d * (EDGE - 1.0) + across * lateral;
    let mut v = d * speed + across * (0.1 * lateral);
    let dt = 0.001;
    let mut out = Vec::new();
    for k in 0..2000 {
        if k % 10 == 0 {
            out.push((k as f64 * dt, p));
        }
        let a = if d.dot(&p) < EDGE {
            a_roll
        } else {
            law().acceleration(&v)
        };
        v += a * dt;
        p += v * dt;
        if p.z < -0.6 {
            break;
        }
    }
    out
}

fn recordings(n: usize, seed: u64) -> Throws {
    let mut rng = Rng::new(seed);
    let throws = (0..n)
        .map(|i| {
            let path = true_path(rng.range(-0.1, 0.1), rng.range(0.0, 0.4));
            Throw {
                id: format!("{i}"),
                t_s: path.iter().map(|(t, _)| *t).collect(),
                position_m: path
                    .iter()
                    .map(|(_, p)| p + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.003)
                    .collect(),
            }
        })
        .collect();
    Throws { throws }
}

fn flight() -> BallModel {
    let (train, _) =
        crate::object::synthetic::throws(&crate::object::synthetic::SyntheticConfig::tennis(), 6, 3);
    BallModel::fit(&train, &BallModelConfig::default()).unwrap()
}

#[test]
fn learns_the_plane_its_edge_and_the_roll_and_predicts_the_fall_off_the_edge() {
    let flight = flight();
    let s = Surfaces::fit(&recordings(6, 1), &flight, &SurfaceConfig::default()).unwrap();
    let surf = &s.as_slice()[0];
    let (n, d, off) = geometry();
    assert!(surf.normal().dot(&n) > 0.999, "{:?}", surf.normal());
    assert!((surf.offset_m() - off).abs() < 0.005, "{}", surf.offset_m());
    assert!(surf.downhill().dot(&d) > 0.999);
    assert!((surf.angle_deg() - ANGLE).abs() < 1.0, "{}", surf.angle_deg());
    assert!(
        (surf.downhill_m()[1] - EDGE).abs() < 0.02,
        "edge {:?}",
        surf.downhill_m()
    );
    let want = 5.0 / 7.0 * 9.81 * ANGLE.to_radians().sin();
    let a = surf.rolling(&(d * 1.0));
    assert!((a - d * want).norm() < 0.15, "{a:?} vs {want}");

    // A new roll, predicted from its true state 0.5 s before the edge, 0.8 s ahead.
    let ball = SurfaceBall::new(flight.clone(), s.clone());
    let path = true_path(0.05, 0.2);
    let edge_i = path.iter().position(|(_, p)| d.dot(p) >= EDGE).unwrap();
    let (i0, i1) = (edge_i - 50, edge_i - 49);
    let v0 = (path[i1].1 - path[i0].1) / 0.01;
    let start = PathPoint {
        t_s: path[i0].0,
        position_m: path[i0].1,
        velocity_m_s: v0,
    };
    let mut out = [PathPoint::default(); 81];
    ball.predict_into(&start, 0.01, &mut out).unwrap();
    let err = (out[80].position_m - path[i0 + 80].1).norm();
    assert!(err < 0.05, "0.8 s ahead the surface model is {err} m off");
    // The flight model alone drops it through the plane.
    let mut alone = [PathPoint::default(); 81];
    flight.predict_into(&start, 0.01, &mut alone).unwrap();
    assert!((alone[80].position_m - path[i0 + 80].1).norm() > 0.5);
}

#[test]
fn a_ball_off_the_surface_flies_as_before() {
    let flight = flight();
    let s = Surfaces::fit(&recordings(6, 2), &flight, &SurfaceConfig::default()).unwrap();
    let ball = SurfaceBall::new(flight.clone(), s);
    let start = PathPoint {
        t_s: 0.0,
        position_m: Vector3::new(-2.5, 0.0, 1.0),
        velocity_m_s: Vector3::new(4.0, 0.0, 2.0),
    };
    let (mut a, mut b) = ([PathPoint::default(); 51], [PathPoint::default(); 51]);
    ball.predict_into(&start, 0.01, &mut a).unwrap();
    flight.predict_into(&start, 0.01, &mut b).unwrap();
    assert_eq!(a, b);
    // Dropped from 5 cm above the middle of the plane, moving along it: it passes
    // through the plane as the flight model has it (landing is not predicted).
    let (n, d, off) = geometry();
    let start = PathPoint {
        t_s: 0.0,
        position_m: n * (off + 0.05) + d * (EDGE - 0.5),
        velocity_m_s: d * 1.0,
    };
    ball.predict_into(&start, 0.01, &mut a).unwrap();
    flight.predict_into(&start, 0.01, &mut b).unwrap();
    assert_eq!(a, b);
    assert!(
        n.dot(&a[50].position_m) - off < -0.5,
        "it fell through: {:?}",
        a[50]
    );
    assert_eq!(ball.propagate(&start, 0.37), flight.propagate(&start, 0.37));
}

#[test]
fn free_flight_recordings_have_no_surface_and_say_so() {
    let (throws, _) =
        crate::object::synthetic::throws(&crate::object::synthetic::SyntheticConfig::tennis(), 6, 9);
    let err = Surfaces::fit(&throws, &flight(), &SurfaceConfig::default()).unwrap_err();
    assert!(
        err.to_string().contains("record a scene where the ball rolls"),
        "{err}"
    );
}

#[test]
fn the_file_round_trips_and_a_corrupt_one_is_refused_by_field() {
    let s = Surfaces::fit(&recordings(6, 4), &flight(), &SurfaceConfig::default()).unwrap();
    let back = Surfaces::parse(&s.to_json(), "mem").unwrap();
    let (a, b) = (&s.as_slice()[0], &back.as_slice()[0]);
    assert_eq!(a.normal(), b.normal());
    assert_eq!(a.downhill_m(), b.downhill_m());
    let v = Vector3::new(1.0, 0.1, -0.3);
    assert_eq!(a.rolling(&v), b.rolling(&v));
    assert!(back.report().is_some());

    let mut f = s.to_file();
    f.surfaces[0].normal = [0.0, 0.0, 2.0];
    let e = f.into_surfaces("x.json").unwrap_err().to_string();
    assert!(e.contains("surfaces[0].normal") && e.contains("length 2"), "{e}");
    let mut f = s.to_file();
    f.surfaces[0].downhill_m = [0.3, 0.1];
    let e = f.into_surfaces("x.json").unwrap_err().to_string();
    assert!(e.contains("downhill_m") && e.contains("empty"), "{e}");
    let mut f = s.to_file();
    f.surfaces[0].roll.priors[0] = f64::NAN;
    let e = f.into_surfaces("x.json").unwrap_err().to_string();
    assert!(e.contains("surfaces[0].roll") && e.contains("priors"), "{e}");
    let mut f = s.to_file();
    f.kind = "ball_dynamics".into();
    assert!(
        f.into_surfaces("x.json")
            .unwrap_err()
            .to_string()
            .contains("kind")
    );
    assert!(Surfaces::parse("{ not json", "y.json").is_err());
}
