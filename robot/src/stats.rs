//! Statistics of samples, with one convention for every figure catchds reports and every
//! robust estimate it learns with.
//!
//! **Quantiles are nearest-rank**: the q-quantile of n sorted samples is the sample at index
//! round((n − 1) q) (Hyndman & Fan's "type 3"-like rule on the 0-based index, rounding half
//! away from zero). So the median of an even number of samples is the upper of the two
//! middle ones, and every quantile is a sample that was measured. An empty sample has no
//! quantile (NaN). It lives in this crate, beside [`crate::rng`], because it is the lowest
//! one with numerics: the physics, the controller and the CLI all use it.

/// The index of the q-quantile among `n` sorted samples (`n` ≥ 1, q in [0, 1]).
pub fn nearest_rank(n: usize, q: f64) -> usize {
    debug_assert!(n > 0);
    let i = ((n.saturating_sub(1)) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    i.min(n.saturating_sub(1))
}

/// The q-quantile of `sorted` (ascending), NaN when it is empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[nearest_rank(sorted.len(), q)]
}

/// The q-quantile of `samples` in any order (sorted in a copy), NaN when empty.
pub fn quantile_of(samples: &[f64], q: f64) -> f64 {
    let mut s = samples.to_vec();
    s.sort_by(f64::total_cmp);
    quantile(&s, q)
}

/// The median of `sorted` (the upper middle sample for an even count), NaN when empty.
pub fn median(sorted: &[f64]) -> f64 {
    quantile(sorted, 0.5)
}

/// The median absolute deviation from the median of `sorted`, unscaled; 0 for fewer than
/// two samples.
pub fn mad(sorted: &[f64]) -> f64 {
    if sorted.len() < 2 {
        return 0.0;
    }
    let m = median(sorted);
    let mut d: Vec<f64> = sorted.iter().map(|v| (v - m).abs()).collect();
    d.sort_by(f64::total_cmp);
    median(&d)
}

/// The 95 % Wilson score interval of a proportion of `k` successes in `n` trials
/// (Wilson 1927; unlike p ± 1.96 √(p(1 − p)/n) it stays inside \[0, 1\] and keeps its
/// coverage near 0 and 1 and for small n, Brown, Cai & DasGupta, Statistical Science
/// 16(2), 2001). NaNs when `n` is 0.
pub fn wilson_95(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [f64::NAN; 2];
    }
    // The 97.5th percentile of the standard normal.
    const Z: f64 = 1.959_963_984_540_054;
    let n = n as f64;
    let p = (k as f64 / n).min(1.0);
    let z2 = Z * Z;
    let denominator = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denominator;
    let half = Z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denominator;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_measured_samples_by_nearest_rank() {
        let s = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(median(&s), 3.0, "the upper middle sample of an even count");
        assert_eq!(quantile(&s, 0.0), 1.0);
        assert_eq!(quantile(&s, 1.0), 4.0);
        assert_eq!(quantile(&[1.0, 2.0, 3.0], 0.5), 2.0);
        assert_eq!(quantile(&s, 0.95), 4.0);
        assert!(quantile(&[], 0.5).is_nan());
        assert_eq!(quantile_of(&[4.0, 1.0, 3.0, 2.0], 0.25), 2.0);
        // The upper median is what `x[n / 2]` gives, for every n.
        for n in 1..50 {
            assert_eq!(nearest_rank(n, 0.5), n / 2, "n = {n}");
        }
    }

    #[test]
    fn mad_of_a_spread_sample() {
        assert_eq!(mad(&[1.0, 2.0, 3.0, 4.0, 100.0]), 1.0);
        assert_eq!(mad(&[5.0]), 0.0);
    }

    #[test]
    fn wilson_intervals_match_published_values_and_stay_in_range() {
        // Brown, Cai & DasGupta (2001) and Newcombe (1998, Stat. Med. 17, Table I: 81 of
        // 263 → 0.2553–0.3662; 15 of 148 → 0.0624–0.1605; 0 of 20 → 0–0.1611).
        let close = |got: [f64; 2], want: [f64; 2]| {
            assert!(
                (got[0] - want[0]).abs() < 5e-5 && (got[1] - want[1]).abs() < 5e-5,
                "{got:?} vs {want:?}"
            );
        };
        close(wilson_95(81, 263), [0.2553, 0.3662]);
        close(wilson_95(15, 148), [0.0624, 0.1605]);
        close(wilson_95(0, 20), [0.0, 0.1611]);
        close(wilson_95(20, 20), [0.8389, 1.0]);
        // Symmetric about 1/2 and nested: more trials at the same rate, a narrower interval.
        let [lo, hi] = wilson_95(50, 100);
        assert!((lo + hi - 1.0).abs() < 1e-12, "{lo} {hi}");
        let [lo4, hi4] = wilson_95(200, 400);
        assert!(lo < lo4 && hi4 < hi, "{lo} {hi} {lo4} {hi4}");
        assert!(wilson_95(0, 0).iter().all(|v| v.is_nan()));
    }
}
