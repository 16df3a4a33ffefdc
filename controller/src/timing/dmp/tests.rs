use super::*;
use nalgebra::{Vector1, Vector3};

fn demos(list: Vec<Demo>) -> Demos {
    let d = list[0].x.d;
    Demos {
        columns: (0..d).map(|j| format!("q{j}")).collect(),
        demos: list,
    }
}

/// A curved 3-D demonstration: minimum jerk plus a bump (s(1 − s))² per dimension.
fn curved(x0: [f64; 3], g: [f64; 3], bump: [f64; 3], dur: f64, n: usize) -> Demo {
    let mut demo = minimum_jerk_demo(&x0, &g, dur, n);
    for i in 0..n {
        let s = demo.t[i] / dur;
        for j in 0..3 {
            demo.x.values[i * 3 + j] += 16.0 * bump[j] * (s * (1.0 - s)).powi(2);
        }
    }
    demo
}

/// Runs from `x0` toward `goal` at `lambda` with step `dt`, sampling at `times`.
fn rollout<const D: usize>(
    dmp: &Dmp<D>,
    x0: SVector<f64, D>,
    goal: SVector<f64, D>,
    lambda: f64,
    dt: f64,
    times: &[f64],
) -> Vec<SVector<f64, D>> {
    let mut s = dmp.start(x0);
    let mut t = 0.0;
    let mut out = Vec::new();
    for &tk in times {
        while t + 0.5 * dt < tk {
            dmp.step(&mut s, &goal, lambda, dt);
            t += dt;
        }
        out.push(s.x);
    }
    out
}

fn rms<const D: usize>(a: &[SVector<f64, D>], demo: &Demo) -> f64 {
    let e: f64 = a
        .iter()
        .enumerate()
        .map(|(i, x)| (x - row::<D>(&demo.x, i)).norm_squared())
        .sum();
    (e / a.len() as f64).sqrt()
}

fn arrival<const D: usize>(dmp: &Dmp<D>, x0: SVector<f64, D>, g: SVector<f64, D>, lambda: f64) -> f64 {
    let (dt, mut t) = (1e-4, 0.0);
    let mut s = dmp.start(x0);
    while (s.x - g).norm() > 1e-3 * (g - x0).norm() && t < 20.0 {
        dmp.step(&mut s, &g, lambda, dt);
        t += dt;
    }
    t
}

#[test]
fn reproduces_a_minimum_jerk_demo_in_1d() {
    let demo = minimum_jerk_demo(&[0.1], &[0.4], 0.8, 401);
    let dmp = DmpParams::default().fit::<1>(&demos(vec![demo.clone()])).unwrap();
    assert!((dmp.tau() - 1.25).abs() < 1e-12);
    let got = rollout(&dmp, Vector1::new(0.1), dmp.learned_goal(), 1.0, 1e-4, &demo.t);
    let e = rms(&got, &demo);
    assert!(e < 0.003 * 0.3, "rms {e}");
    // Without the forcing term the spring alone is far off the demonstration.
    let spring = DmpParams::default()
        .min_amplitude(1.0)
        .fit::<1>(&demos(vec![demo.clone()]))
        .unwrap();
    assert_eq!(spring.shaped(), [false]);
    let e0 = rms(
        &rollout(
            &spring,
            Vector1::new(0.1),
            spring.learned_goal(),
            1.0,
            1e-4,
            &demo.t,
        ),
        &demo,
    );
    assert!(e0 > 10.0 * e, "spring {e0} vs dmp {e}");
}

#[test]
fn reproduces_a_curved_3d_demo_and_scales_with_the_goal() {
    let demo = curved([0.0, 0.2, -0.1], [0.3, -0.1, 0.2], [0.05, 0.08, -0.04], 1.0, 501);
    let dmp = DmpParams::default().fit::<3>(&demos(vec![demo.clone()])).unwrap();
    let x0 = Vector3::new(0.0, 0.2, -0.1);
    let g = dmp.learned_goal();
    let got = rollout(&dmp, x0, g, 1.0, 1e-3, &demo.t);
    let e = rms(&got, &demo);
    assert!(e < 0.005 * (g - x0).norm(), "rms {e}");
    // Doubling g − x₀ doubles the motion about x₀ (the forcing term scales with it).
    let g2 = x0 + (g - x0) * 2.0;
    let got2 = rollout(&dmp, x0, g2, 1.0, 1e-3, &demo.t);
    for (a, b) in got.iter().zip(&got2) {
        assert!(((b - x0) - (a - x0) * 2.0).norm() < 1e-9, "{a} {b}");
    }
}

#[test]
fn converges_to_a_goal_changed_mid_motion() {
    let demo = curved([0.0, 0.0, 0.0], [0.3, 0.2, 0.1], [0.05, -0.05, 0.02], 0.8, 201);
    let dmp = DmpParams::default().fit::<3>(&demos(vec![demo])).unwrap();
    let (g1, g2) = (dmp.learned_goal(), Vector3::new(0.1, 0.35, -0.15));
    let mut s = dmp.start(Vector3::zeros());
    let dt = 0.002;
    for _ in 0..200 {
        dmp.step(&mut s, &g1, 1.0, dt);
    }
    assert!((s.x - g1).norm() > 0.01 && (s.x - g2).norm() > 0.1, "{}", s.x);
    for _ in 0..1500 {
        dmp.step(&mut s, &g2, 1.0, dt);
    }
    assert_eq!(s.x0, Vector3::zeros(), "x0 is kept on a goal change");
    assert!((s.x - g2).norm() < 1e-4, "{}", s.x);
    assert!(s.v.norm() < 1e-3);
}

#[test]
fn lambda_two_arrives_in_half_the_time() {
    let demo = curved([0.0, 0.0, 0.0], [0.3, 0.2, 0.1], [0.05, -0.05, 0.02], 0.8, 201);
    let dmp = DmpParams::default().fit::<3>(&demos(vec![demo])).unwrap();
    let (x0, g) = (Vector3::zeros(), dmp.learned_goal());
    let t1 = arrival(&dmp, x0, g, 1.0);
    let t2 = arrival(&dmp, x0, g, 2.0);
    assert!(
        t1 > 0.5 * dmp.natural_duration() && t1 < 3.0 * dmp.natural_duration(),
        "{t1}"
    );
    assert!((t2 / t1 - 0.5).abs() < 0.005, "{t1} {t2}");
}

#[test]
fn learns_one_shape_from_demos_of_different_durations_and_amplitudes() {
    let a = curved([0.0, 0.0, 0.0], [0.2, 0.1, -0.1], [0.03, 0.02, 0.01], 0.6, 151);
    let b = curved(
        [0.1, -0.1, 0.0],
        [0.6, 0.15, -0.25],
        [0.075, 0.05, 0.025],
        1.0,
        301,
    );
    let set = demos(vec![a.clone(), b.clone()]);
    let dmp = DmpParams::default().fit::<3>(&set).unwrap();
    assert!((dmp.natural_duration() - 0.8).abs() < 1e-12);
    for (demo, x0, dur) in [(&a, [0.0, 0.0, 0.0], 0.6), (&b, [0.1, -0.1, 0.0], 1.0)] {
        let x0 = Vector3::from(x0);
        let g = row::<3>(&demo.x, demo.len() - 1);
        let lambda = dmp.natural_duration() / dur;
        let e = rms(&rollout(&dmp, x0, g, lambda, 1e-4, &demo.t), demo);
        assert!(e < 0.005 * (g - x0).norm(), "demo of {dur} s: rms {e}");
    }
    // A demo that does not move in a dimension neither breaks nor drives it.
    let mut flat = b.clone();
    for i in 0..flat.len() {
        flat.x.values[i * 3 + 2] = 0.0;
    }
    let dmp = DmpParams::default().fit::<3>(&demos(vec![flat])).unwrap();
    assert_eq!(dmp.shaped(), [true, true, false]);
    assert!((0..dmp.basis_count()).all(|i| dmp.weights(i).iter().all(|w| w.is_finite())));
}

#[test]
fn bad_input_is_a_typed_error() {
    let good = minimum_jerk_demo(&[0.0, 0.0], &[1.0, 1.0], 1.0, 50);
    let e = DmpParams::default()
        .fit::<3>(&demos(vec![good.clone()]))
        .unwrap_err();
    assert!(matches!(e, DmpError::Dimension { expected: 3, got: 2 }), "{e}");
    assert!(e.to_string().contains("Dmp::<2>"), "{e}");
    let short = minimum_jerk_demo(&[0.0, 0.0], &[1.0, 1.0], 1.0, 2);
    let e = DmpParams::default()
        .fit::<2>(&demos(vec![good.clone(), short]))
        .unwrap_err();
    assert!(
        matches!(
            e,
            DmpError::TooFewSamples {
                demo: 1,
                got: 2,
                min: 3
            }
        ),
        "{e}"
    );
    let mut nan = good.clone();
    nan.x.values[21] = f64::NAN;
    let e = DmpParams::default().fit::<2>(&demos(vec![nan])).unwrap_err();
    assert!(matches!(e, DmpError::NonFinite { demo: 0, sample: 10 }), "{e}");
    let mut back = good.clone();
    back.t[5] = back.t[4];
    let e = DmpParams::default().fit::<2>(&demos(vec![back])).unwrap_err();
    assert!(matches!(e, DmpError::Time { demo: 0, sample: 5 }), "{e}");
    let e = DmpParams::default()
        .basis(0)
        .fit::<2>(&demos(vec![good.clone()]))
        .unwrap_err();
    assert!(matches!(e, DmpError::NoBasis), "{e}");
    let e = DmpParams::default()
        .stiffness(-1.0)
        .fit::<2>(&demos(vec![good.clone()]))
        .unwrap_err();
    assert!(
        matches!(
            e,
            DmpError::Param {
                name: "stiffness",
                ..
            }
        ),
        "{e}"
    );
    let e = DmpParams::default()
        .damping(Some(f64::NAN))
        .fit::<2>(&demos(vec![good]))
        .unwrap_err();
    assert!(matches!(e, DmpError::Param { name: "damping", .. }), "{e}");
    let none = Demos {
        columns: vec!["x".into(), "y".into()],
        demos: vec![],
    };
    assert!(matches!(
        DmpParams::default().fit::<2>(&none),
        Err(DmpError::NoDemos)
    ));
}

#[test]
fn a_step_touches_no_heap() {
    // `unsafe_code = "forbid"` rules out a counting allocator, so this is by
    // construction: the state is Copy and holds exactly its numbers, no pointer.
    fn copy<T: Copy>() {}
    copy::<DmpState<7>>();
    assert_eq!(std::mem::size_of::<DmpState<7>>(), (3 * 7 + 1) * 8);
    let demo = minimum_jerk_demo(&[0.0; 7], &[0.3; 7], 1.0, 100);
    let dmp = DmpParams::default().fit::<7>(&demos(vec![demo])).unwrap();
    let (x0, g) = (dmp.learned_start(), dmp.learned_goal());
    let mut s = dmp.start(x0);
    for _ in 0..600 {
        dmp.step(&mut s, &g, 1.0, 0.002);
    }
    assert_eq!(dmp.repeat_motions(x0, &g, 1.0, 0.002, 600), s);
    assert!(s.z < 0.01 && (s.x - g).amax() < 1e-3, "{s:?}");
    // Long runs restart every 1.5 natural durations: the phase stays above exp(−1.5 α_z).
    let long = dmp.repeat_motions(x0, &g, 1.0, 0.002, 100_000);
    assert!(long.z >= (-1.5 * dmp.params().alpha_z).exp() * 0.99, "{}", long.z);
}

#[test]
fn file_round_trip_and_refusals() {
    let demo = curved([0.0, 0.0, 0.0], [0.3, 0.2, 0.1], [0.05, -0.05, 0.02], 0.8, 201);
    let dmp = DmpParams::default()
        .basis(12)
        .fit::<3>(&demos(vec![demo]))
        .unwrap();
    let dir = std::env::temp_dir().join(format!("catchds-dmp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("dmp.json");
    dmp.save(&path).unwrap();
    let back = Dmp::<3>::load(&path).unwrap();
    assert_eq!(back, dmp);
    let e = Dmp::<2>::load(&path).unwrap_err();
    assert!(
        matches!(&e, DmpError::File(ModelError::Field { field, .. }) if field == "dim"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();

    let file = dmp.to_file();
    let mut f = file.clone();
    f.weights[3].pop();
    let e = f.into_dmp::<3>("m.json").unwrap_err();
    assert!(
        matches!(&e, DmpError::File(ModelError::Field { field, .. }) if field == "weights[3]"),
        "{e}"
    );
    let mut f = file.clone();
    f.weights.pop();
    assert!(f.into_dmp::<3>("m.json").is_err());
    let mut f = file.clone();
    f.goal[1] = f64::INFINITY;
    let e = f.into_dmp::<3>("m.json").unwrap_err();
    assert!(
        matches!(&e, DmpError::File(ModelError::Field { field, .. }) if field == "goal[1]"),
        "{e}"
    );
    let mut f = file.clone();
    f.tau = 0.0;
    assert!(f.into_dmp::<3>("m.json").is_err());
    let mut f = file;
    f.format_version = 9;
    assert!(matches!(
        f.into_dmp::<3>("m.json"),
        Err(DmpError::File(ModelError::Version { got: 9, .. }))
    ));
    let e = DmpFile::parse("{\"format_version\": 1}", "m.json").unwrap_err();
    assert!(matches!(e, DmpError::File(ModelError::Json { .. })), "{e}");
}
