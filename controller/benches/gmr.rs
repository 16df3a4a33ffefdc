//! GMR evaluation speed: 7-D input → 7-D output, K = 6 (the catching DS of Eq. 1), on the
//! fixed-size path used by the control loop and on the run-time-dimension path.
//! Target: ≤ 0.5 µs per evaluation on one core, no allocation.

use catchds_controller::learning::Gmm;
use catchds_controller::learning::{FixedGmr, Gmr};
use catchds_robot::rng::Rng;
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector, SVector};
use std::hint::black_box;

fn mixture(seed: u64) -> Gmm {
    let mut rng = Rng::new(seed);
    let k = 6;
    Gmm {
        weights: vec![1.0 / k as f64; k],
        means: (0..k)
            .map(|_| DVector::from_fn(14, |_, _| rng.normal()))
            .collect(),
        covariances: (0..k)
            .map(|_| {
                let m = DMatrix::from_fn(14, 14, |_, _| rng.normal());
                &m * m.transpose() + DMatrix::identity(14, 14)
            })
            .collect(),
        report: Default::default(),
    }
}

fn bench(c: &mut Criterion) {
    let g = mixture(1);
    let input: Vec<usize> = (0..7).collect();
    let output: Vec<usize> = (7..14).collect();
    let gmr = Gmr::new(&g, &input, &output).expect("valid split");
    let fixed = FixedGmr::<7, 7>::from_gmr(&gmr).expect("7 → 7");
    let x = SVector::<f64, 7>::from_fn(|i, _| 0.1 * i as f64);
    c.bench_function("gmr_fixed_7to7_k6", |b| b.iter(|| fixed.predict(black_box(&x))));
    let xs: Vec<f64> = x.iter().copied().collect();
    let mut ws = gmr.workspace();
    let mut out = vec![0.0; 7];
    c.bench_function("gmr_dyn_7to7_k6", |b| {
        b.iter(|| {
            gmr.predict_into(black_box(&xs), &mut ws, &mut out);
            black_box(out[0])
        })
    });
}

#[allow(missing_docs)]
mod group {
    use super::*;
    criterion_group!(benches, bench);
}
use group::benches;
criterion_main!(benches);
