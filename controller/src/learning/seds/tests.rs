use super::*;
use crate::learning::Demo;
use crate::learning::rollout;

/// Demos of a curved 2-D motion into the origin: x(t) = R(ωt) x0 e^(−t).
fn spiral_demos() -> Demos {
    let mut demos = Vec::new();
    for (k, x0) in [[4.0, 1.0], [3.5, 2.0], [4.5, 0.0]].iter().enumerate() {
        let mut t = Vec::new();
        let mut x = Table::new(2);
        for i in 0..300 {
            let ti = i as f64 * 0.02;
            let (s, c) = (1.5 * ti).sin_cos();
            let decay = (-0.8 * ti).exp() * (1.0 - ti / 6.0);
            t.push(ti);
            x.push(&[decay * (c * x0[0] - s * x0[1]), decay * (s * x0[0] + c * x0[1])]);
        }
        let _ = k;
        demos.push(Demo { t, x, v: None });
    }
    Demos {
        columns: vec!["x".into(), "y".into()],
        demos,
    }
}

#[test]
fn learned_ds_is_certified_and_converges_from_anywhere() {
    let demos = spiral_demos();
    let (ds, rep) = fit(&demos, &SedsParams::default()).unwrap();
    let cert = ds.stability_certificate(0.0).unwrap();
    assert!(cert.max_sym_eigenvalue.iter().all(|&e| e < 0.0));
    assert!(rep.vrmse < 0.5, "vrmse {}", rep.vrmse);
    for x0 in [[20.0, -30.0], [-5.0, 5.0], [0.1, 0.0], [100.0, 100.0]] {
        let path = rollout(&ds, &x0, 0.02, 3000);
        let end = path.row(path.n() - 1);
        assert!(end[0].hypot(end[1]) < 1e-3, "from {x0:?} ended at {end:?}");
    }
}

#[test]
fn unconstrained_gmr_is_not_certified_on_divergent_data() {
    // Demos that move *away* from their end point first: the unconstrained fit has a
    // component with a positive eigenvalue; the stable fit cannot.
    let mut demos = spiral_demos();
    for demo in &mut demos.demos {
        for v in demo.x.values.iter_mut() {
            *v = -*v;
        }
    }
    let mut demos_out = demos.clone();
    for demo in &mut demos_out.demos {
        let n = demo.len();
        let mut x = Table::new(2);
        for i in 0..n {
            let r = demo.x.row(n - 1 - i).to_vec();
            x.push(&r);
        }
        demo.x = x;
    }
    let p = SedsParams {
        method: Method::Gmr,
        components: Components::Fixed(3),
        ..SedsParams::default()
    };
    let (gmr, _) = fit(&demos_out, &p).unwrap();
    assert!(gmr.stability_certificate(0.0).is_err());
    let (seds, _) = fit(&demos_out, &SedsParams::default()).unwrap();
    assert!(seds.stability_certificate(0.0).is_ok());
}

#[test]
fn auto_k_and_bad_parameters() {
    let demos = spiral_demos();
    let p = SedsParams {
        components: "auto".parse().unwrap(),
        ..SedsParams::default()
    };
    let (ds, _) = fit(&demos, &p).unwrap();
    assert!(ds.k() >= 2);
    assert!("0".parse::<Components>().is_err());
    let p = SedsParams {
        min_rate: Some(-1.0),
        ..SedsParams::default()
    };
    assert!(matches!(
        fit(&demos, &p),
        Err(SedsError::InvalidParam { name: "min_rate", .. })
    ));
}
