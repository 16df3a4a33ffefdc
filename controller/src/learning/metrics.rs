//! Reproduction metrics of the DS-learning literature (as reported on the LASA handwriting
//! set, e.g. Khansari-Zadeh & Billard 2011; Figueroa & Billard 2018):
//! velocity RMSE, swept error area (SEA) and dynamic-time-warping distance (DTWD).

use crate::learning::velocity_rmse;
use crate::learning::{Demos, Table};
use crate::learning::{Ds, rollout};

/// Within this distance of the target a rollout counts as converged (data units; mm on
/// LASA).
pub const CONVERGED_TOL: f64 = 1.0;

/// How well a DS reproduces its demonstrations (the LASA benchmark's metrics).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Scores {
    /// RMS over every demo sample of ‖f(xᵢ) − ẋᵢ‖, ẋ by finite differences (data units/s).
    pub vrmse: f64,
    /// Fraction of rollouts from the demos' starts (explicit Euler at the demo's mean dt,
    /// 2× its length) ending within [`CONVERGED_TOL`] of the target.
    pub demo_converged: f64,
    /// The same from a 10×10 grid spanning the demos' bounding box scaled 1.2× about its
    /// centre (first two axes), for 10× the mean demo length at the mean dt.
    pub grid_converged: f64,
    /// Per demo, DTW between the rollout from its start (as many samples, same dt) and the
    /// demo, total cost / aligned pairs; averaged over demos.
    pub dtwd: f64,
    /// Per demo, the swept error area between that rollout and the demo at equal time
    /// indices; averaged over demos.
    pub sea: f64,
}

fn ends_at(ds: &Ds, x0: &[f64], dt: f64, steps: usize) -> bool {
    let path = rollout(ds, x0, dt, steps);
    let end = path.row(path.n() - 1);
    dist(end, &ds.attractor) < CONVERGED_TOL
}

/// Scores `ds` on `demos` (see [`Scores`]).
pub fn lasa_scores(ds: &Ds, demos: &Demos) -> Scores {
    let joint = demos.state_velocity_table();
    let vrmse = velocity_rmse(ds, &joint);
    let d = demos.dim();
    let mut conv = 0usize;
    let mut dtwd = 0.0;
    let mut sea = 0.0;
    for demo in &demos.demos {
        let dt = demo.mean_dt();
        let x0 = demo.x.row(0);
        if ends_at(ds, x0, dt, 2 * (demo.len() - 1)) {
            conv += 1;
        }
        let path = rollout(ds, x0, dt, demo.len() - 1);
        let (cost, pairs) = dtw(&path, &demo.x);
        dtwd += cost / pairs.max(1) as f64;
        sea += swept_error_area(&path, &demo.x);
    }
    let nd = demos.demos.len() as f64;
    let mut lo = vec![f64::INFINITY; d];
    let mut hi = vec![f64::NEG_INFINITY; d];
    for demo in &demos.demos {
        for r in demo.x.rows() {
            for j in 0..d {
                lo[j] = lo[j].min(r[j]);
                hi[j] = hi[j].max(r[j]);
            }
        }
    }
    let dt = demos.demos.iter().map(|m| m.mean_dt()).sum::<f64>() / nd;
    let len = demos.demos.iter().map(|m| m.len()).sum::<usize>() as f64 / nd;
    let steps = (10.0 * (len - 1.0)).round() as usize;
    let grid = grid_points(&lo, &hi, 10, 1.2);
    let gconv = grid.rows().filter(|x0| ends_at(ds, x0, dt, steps)).count();
    Scores {
        vrmse,
        demo_converged: conv as f64 / nd,
        grid_converged: gconv as f64 / grid.n() as f64,
        dtwd: dtwd / nd,
        sea: sea / nd,
    }
}

/// A regular grid of `per_axis` points per axis over [lo, hi] scaled by `scale` about its
/// centre, endpoints included. Only the first two axes are gridded; others sit at the
/// centre.
pub fn grid_points(lo: &[f64], hi: &[f64], per_axis: usize, scale: f64) -> Table {
    let d = lo.len();
    let c: Vec<f64> = (0..d).map(|j| 0.5 * (lo[j] + hi[j])).collect();
    let h: Vec<f64> = (0..d).map(|j| 0.5 * scale * (hi[j] - lo[j])).collect();
    let axis = |j: usize, i: usize| c[j] - h[j] + 2.0 * h[j] * i as f64 / (per_axis.max(2) - 1) as f64;
    let mut t = Table::new(d);
    let mut row = c.clone();
    let gy = if d > 1 { per_axis } else { 1 };
    for i in 0..per_axis {
        for k in 0..gy {
            row[0] = axis(0, i);
            if d > 1 {
                row[1] = axis(1, k);
            }
            t.push(&row);
        }
    }
    t
}

/// Dynamic time warping between two paths of the same dimension with Euclidean local
/// cost: returns (total cost, number of aligned pairs on the optimal path). Steps are
/// (1,1), (1,0), (0,1); ties prefer the diagonal. O(n m) time, O(m) memory.
pub fn dtw(a: &Table, b: &Table) -> (f64, usize) {
    let (n, m) = (a.n(), b.n());
    if n == 0 || m == 0 {
        return (0.0, 0);
    }
    let inf = f64::INFINITY;
    let mut prev_c = vec![inf; m + 1];
    let mut prev_l = vec![0usize; m + 1];
    let mut cur_c = vec![inf; m + 1];
    let mut cur_l = vec![0usize; m + 1];
    prev_c[0] = 0.0;
    for i in 1..=n {
        cur_c[0] = inf;
        let ai = a.row(i - 1);
        for j in 1..=m {
            let cost = dist(ai, b.row(j - 1));
            let (d, l) = (prev_c[j - 1], prev_l[j - 1]);
            let (mut best, mut len) = (d, l);
            if prev_c[j] < best {
                best = prev_c[j];
                len = prev_l[j];
            }
            if cur_c[j - 1] < best {
                best = cur_c[j - 1];
                len = cur_l[j - 1];
            }
            cur_c[j] = best + cost;
            cur_l[j] = len + 1;
        }
        std::mem::swap(&mut prev_c, &mut cur_c);
        std::mem::swap(&mut prev_l, &mut cur_l);
    }
    (prev_c[m], prev_l[m])
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

fn triangle_area(p: &[f64], q: &[f64], r: &[f64]) -> f64 {
    // ½ ‖u × v‖ generalised to any dimension: ½ sqrt(|u|²|v|² − (u·v)²).
    let mut uu = 0.0;
    let mut vv = 0.0;
    let mut uv = 0.0;
    for j in 0..p.len() {
        let u = q[j] - p[j];
        let v = r[j] - p[j];
        uu += u * u;
        vv += v * v;
        uv += u * v;
    }
    0.5 * (uu * vv - uv * uv).max(0.0).sqrt()
}

/// Swept error area between two paths compared at equal time indices: the sum over i of the
/// area of the quadrilateral (aᵢ, aᵢ₊₁, bᵢ₊₁, bᵢ), split into the triangles
/// (aᵢ, aᵢ₊₁, bᵢ₊₁) and (aᵢ, bᵢ₊₁, bᵢ). Uses the first min(n, m) samples.
pub fn swept_error_area(a: &Table, b: &Table) -> f64 {
    let n = a.n().min(b.n());
    (0..n.saturating_sub(1))
        .map(|i| {
            triangle_area(a.row(i), a.row(i + 1), b.row(i + 1))
                + triangle_area(a.row(i), b.row(i + 1), b.row(i))
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(points: &[[f64; 2]]) -> Table {
        let mut t = Table::new(2);
        for p in points {
            t.push(p);
        }
        t
    }

    #[test]
    fn dtw_of_identical_paths_is_zero_and_of_shifted_is_the_shift() {
        let a = line(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]);
        assert_eq!(dtw(&a, &a), (0.0, 3));
        let b = line(&[[0.0, 1.0], [1.0, 1.0], [2.0, 1.0]]);
        assert_eq!(dtw(&a, &b), (3.0, 3));
        // A repeated sample is absorbed by warping at no cost.
        let c = line(&[[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 0.0]]);
        assert_eq!(dtw(&a, &c), (0.0, 4));
    }

    #[test]
    fn sea_of_parallel_segments_is_the_rectangle() {
        let a = line(&[[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]]);
        let b = line(&[[0.0, 2.0], [1.0, 2.0], [3.0, 2.0]]);
        assert!((swept_error_area(&a, &b) - 6.0).abs() < 1e-12);
        assert_eq!(swept_error_area(&a, &a), 0.0);
    }
}

/// Hausdorff distance between two paths taken as polylines: the largest distance from a
/// vertex of either path to the nearest point (on a segment, not only a vertex) of the
/// other. Sampling the same curve at different rates gives ≈ 0, as it should for "the same
/// path". Brute force, O(n m).
pub fn hausdorff(a: &Table, b: &Table) -> f64 {
    fn to_polyline(x: &[f64], q: &Table) -> f64 {
        if q.n() == 1 {
            return dist(x, q.row(0));
        }
        let mut best = f64::INFINITY;
        for i in 0..q.n() - 1 {
            let (p0, p1) = (q.row(i), q.row(i + 1));
            let mut dd = 0.0;
            let mut dx = 0.0;
            for j in 0..x.len() {
                let s = p1[j] - p0[j];
                dd += s * s;
                dx += (x[j] - p0[j]) * s;
            }
            let u = if dd > 0.0 { (dx / dd).clamp(0.0, 1.0) } else { 0.0 };
            let mut e = 0.0;
            for j in 0..x.len() {
                let c = p0[j] + u * (p1[j] - p0[j]);
                e += (x[j] - c) * (x[j] - c);
            }
            best = best.min(e.sqrt());
        }
        best
    }
    let directed = |p: &Table, q: &Table| p.rows().map(|x| to_polyline(x, q)).fold(0.0, f64::max);
    if a.n() == 0 || b.n() == 0 {
        return f64::INFINITY;
    }
    directed(a, b).max(directed(b, a))
}

#[cfg(test)]
mod hausdorff_tests {
    use super::*;

    #[test]
    fn hausdorff_of_paths_ignores_sampling_but_not_shape() {
        let a = Table::from_rows(2, vec![0.0, 0.0, 1.0, 0.0, 2.0, 0.0]).unwrap();
        // The same segment sampled differently: distance 0.
        let b = Table::from_rows(2, vec![0.0, 0.0, 0.3, 0.0, 2.0, 0.0]).unwrap();
        assert!(hausdorff(&a, &b) < 1e-12);
        // A path that goes further: its end is 3 away from a's end.
        let c = Table::from_rows(2, vec![0.0, 0.0, 2.0, 0.0, 5.0, 0.0]).unwrap();
        assert!((hausdorff(&a, &c) - 3.0).abs() < 1e-12);
        // A bump of height 0.5 in the middle.
        let d = Table::from_rows(2, vec![0.0, 0.0, 1.0, 0.5, 2.0, 0.0]).unwrap();
        assert!((hausdorff(&a, &d) - 0.5).abs() < 1e-12);
    }
}
