//! The starting point of EM: k-means++ seeding, a few Lloyd iterations, then each
//! cluster's share, mean and regularised covariance.

use super::*;

pub(super) struct Init {
    pub(super) weights: Vec<f64>,
    pub(super) means: Vec<DVector<f64>>,
    pub(super) covs: Vec<DMatrix<f64>>,
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

pub(super) fn kmeans_init(
    data: &Table,
    k: usize,
    iters: usize,
    reg: f64,
    rng: &mut Rng,
) -> Result<Init, GmmError> {
    let (n, d) = (data.n(), data.d);
    // k-means++ seeding.
    let mut centers: Vec<f64> = Vec::with_capacity(k * d);
    centers.extend_from_slice(data.row(rng.below(n)));
    let mut d2: Vec<f64> = data.rows().map(|x| sq_dist(x, &centers[..d])).collect();
    for _ in 1..k {
        let total: f64 = d2.iter().sum();
        let pick = if total > 0.0 {
            let mut u = rng.uniform() * total;
            let mut idx = n - 1;
            for (i, &w) in d2.iter().enumerate() {
                if u < w {
                    idx = i;
                    break;
                }
                u -= w;
            }
            idx
        } else {
            rng.below(n)
        };
        let c0 = centers.len();
        centers.extend_from_slice(data.row(pick));
        for (i, x) in data.rows().enumerate() {
            d2[i] = d2[i].min(sq_dist(x, &centers[c0..c0 + d]));
        }
    }
    // Lloyd iterations.
    let mut label = vec![0usize; n];
    for it in 0..=iters {
        let mut changed = false;
        for (i, x) in data.rows().enumerate() {
            let mut best = (f64::INFINITY, 0);
            for c in 0..k {
                let dist = sq_dist(x, &centers[c * d..(c + 1) * d]);
                if dist < best.0 {
                    best = (dist, c);
                }
            }
            if label[i] != best.1 || it == 0 {
                changed |= label[i] != best.1;
                label[i] = best.1;
            }
        }
        if it > 0 && !changed {
            break;
        }
        let mut sums = vec![0.0; k * d];
        let mut counts = vec![0usize; k];
        for (i, x) in data.rows().enumerate() {
            counts[label[i]] += 1;
            for j in 0..d {
                sums[label[i] * d + j] += x[j];
            }
        }
        for c in 0..k {
            if counts[c] > 0 {
                for j in 0..d {
                    centers[c * d + j] = sums[c * d + j] / counts[c] as f64;
                }
            }
        }
    }
    // Hard-assignment statistics. Clusters too small for a full covariance borrow the
    // global diagonal variance shrunk by k.
    let mut global_var = vec![0.0; d];
    let gmean: Vec<f64> = (0..d)
        .map(|j| data.rows().map(|x| x[j]).sum::<f64>() / n as f64)
        .collect();
    for x in data.rows() {
        for j in 0..d {
            global_var[j] += (x[j] - gmean[j]).powi(2) / n as f64;
        }
    }
    let mut weights = Vec::with_capacity(k);
    let mut means = Vec::with_capacity(k);
    let mut covs = Vec::with_capacity(k);
    for c in 0..k {
        let members: Vec<usize> = (0..n).filter(|&i| label[i] == c).collect();
        let cnt = members.len();
        weights.push(cnt.max(1) as f64 / n as f64);
        let mu = DVector::from_column_slice(&centers[c * d..(c + 1) * d]);
        let mut cov = DMatrix::zeros(d, d);
        if cnt > d {
            for &i in &members {
                let x = data.row(i);
                for a in 0..d {
                    for b in 0..d {
                        cov[(a, b)] += (x[a] - mu[a]) * (x[b] - mu[b]);
                    }
                }
            }
            cov /= cnt as f64;
        } else {
            for j in 0..d {
                cov[(j, j)] = global_var[j] / k as f64;
            }
        }
        for j in 0..d {
            cov[(j, j)] += reg;
        }
        means.push(mu);
        covs.push(cov);
    }
    let s: f64 = weights.iter().sum();
    weights.iter_mut().for_each(|w| *w /= s);
    Ok(Init { weights, means, covs })
}
