use super::*;

fn sample_mixture(n: usize, seed: u64) -> Table {
    // Two well-separated correlated 2-D Gaussians, weights 0.3 / 0.7.
    let mut rng = Rng::new(seed);
    let mut t = Table::new(2);
    for _ in 0..n {
        let (z1, z2) = (rng.normal(), rng.normal());
        if rng.uniform() < 0.3 {
            // Σ = [[1, 0.8], [0.8, 1]]: L = [[1, 0], [0.8, 0.6]].
            t.push(&[-4.0 + z1, 2.0 + 0.8 * z1 + 0.6 * z2]);
        } else {
            // Σ = diag(0.25, 4).
            t.push(&[3.0 + 0.5 * z1, -1.0 + 2.0 * z2]);
        }
    }
    t
}

#[test]
fn recovers_a_known_mixture() {
    let data = sample_mixture(20_000, 11);
    let g = GmmParams::new(2).seed(5).fit(&data).unwrap();
    let (a, b) = if g.means[0][0] < g.means[1][0] {
        (0, 1)
    } else {
        (1, 0)
    };
    assert!((g.weights[a] - 0.3).abs() < 0.02, "{:?}", g.weights);
    assert!((g.means[a][0] + 4.0).abs() < 0.05 && (g.means[a][1] - 2.0).abs() < 0.05);
    assert!((g.means[b][0] - 3.0).abs() < 0.05 && (g.means[b][1] + 1.0).abs() < 0.08);
    assert!(
        (g.covariances[a][(0, 1)] - 0.8).abs() < 0.06,
        "{}",
        g.covariances[a]
    );
    assert!(
        (g.covariances[b][(1, 1)] - 4.0).abs() < 0.2,
        "{}",
        g.covariances[b]
    );
    assert!(g.covariances[b][(0, 1)].abs() < 0.06);
}

#[test]
fn results_do_not_depend_on_threads_and_repeat_for_a_seed() {
    let data = sample_mixture(3000, 2);
    let a = GmmParams::new(3)
        .seed(9)
        .max_iter(20)
        .tol(0.0)
        .fit(&data)
        .unwrap();
    let b = GmmParams::new(3)
        .seed(9)
        .max_iter(20)
        .tol(0.0)
        .threads(2)
        .fit(&data)
        .unwrap();
    assert_eq!(a, b);
    assert_eq!(a.report.iterations, 20);
}

#[test]
fn em_never_decreases_the_likelihood() {
    let data = sample_mixture(2000, 4);
    let mut last = f64::NEG_INFINITY;
    for iters in [1, 2, 5, 10, 30] {
        let g = GmmParams::new(4)
            .seed(1)
            .max_iter(iters)
            .tol(0.0)
            .fit(&data)
            .unwrap();
        assert!(g.report.loglik_per_sample >= last - 1e-9, "{iters}");
        last = g.report.loglik_per_sample;
    }
}

#[test]
fn bic_picks_the_true_order() {
    let data = sample_mixture(4000, 8);
    let g = select_k_bic(&GmmParams::new(1).seed(2), &data, 5).unwrap();
    assert_eq!(g.k(), 2);
}

#[test]
fn degenerate_input_is_a_typed_error_that_says_what_to_do() {
    let p = GmmParams::new(2);
    let few = Table::from_rows(3, vec![1.0, 2.0, 3.0, 4.0, 5.0, 7.0]).unwrap();
    assert!(matches!(
        p.fit(&few),
        Err(GmmError::FewerPointsThanDims { n: 2, d: 3 })
    ));
    let nan = Table::from_rows(1, vec![1.0, f64::NAN, 2.0, 3.0]).unwrap();
    assert!(matches!(
        p.fit(&nan),
        Err(GmmError::NonFinite {
            row: 1,
            column: 0,
            ..
        })
    ));
    let flat = Table::from_rows(2, vec![1.0, 5.0, 2.0, 5.0, 3.0, 5.0, 4.0, 5.0]).unwrap();
    let e = p.fit(&flat).unwrap_err();
    assert!(matches!(e, GmmError::ZeroVariance { column: 1, .. }));
    assert!(e.to_string().contains("drop the column"), "{e}");
    assert!(matches!(
        GmmParams::new(0).fit(&flat),
        Err(GmmError::InvalidParam { .. })
    ));
    let small = Table::from_rows(1, vec![1.0, 2.0, 3.0]).unwrap();
    assert!(matches!(
        GmmParams::new(5).fit(&small),
        Err(GmmError::TooFewPoints { .. })
    ));
    assert!(matches!(p.fit(&Table::new(2)), Err(GmmError::Empty)));
}
