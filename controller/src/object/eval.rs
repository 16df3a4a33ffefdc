//! Prediction accuracy on held-out throws (`catchds bench ball`).
//!
//! For every held-out throw the observations are fed to a [`BallFilter`] in time order, as
//! the controller would receive them. At prediction start times t₀ (every
//! [`BallEvalConfig::start_every_s`], once [`BallEvalConfig::min_observed_s`] of the throw
//! has been observed), the filter sees the observations stamped up to t₀ −
//! [`BallEvalConfig::latency_s`] and both predictors start from its estimate at t₀:
//! - **learned**: the filter fitted under the learned dynamics, then the model integrated;
//! - **parabola**: the filter fitted under gravity-only dynamics — the gravity-fixed
//!   least-squares parabola of the literature ([`Parabola::gravity`]) — extrapolated in
//!   closed form.
//!
//! Each prediction at t₀ + H, for every horizon H, is compared with the reference position
//! at that time: the `truth` throws if given (noise-free positions, e.g. the simulator's),
//! else the held-out throws' own observations (whose noise then adds to the error). A
//! reference is linearly interpolated between two samples at most
//! [`BallEvalConfig::max_reference_step_s`] apart; predictions whose reference time falls
//! after the throw's end or inside a dropout are not counted. Both predictors are scored on
//! exactly the same (throw, t₀, H) set.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::{
    BallDynamics, BallError, BallFilter, BallModel, BallModelConfig, FilterConfig, Parabola, Throws,
};

/// Evaluation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BallEvalConfig {
    /// Training (default: [`BallModelConfig::default`]).
    pub model: BallModelConfig,
    /// The state filter both predictors start from (default: [`FilterConfig::default`]).
    pub filter: FilterConfig,
    /// Prediction horizons \[s\] (default: `[0.2, 0.4, 0.6]`).
    pub horizons_s: Vec<f64>,
    /// Observed time before the first prediction of a throw \[s\] (default: `0.15`).
    pub min_observed_s: f64,
    /// Spacing of prediction start times \[s\] (default: `0.02`, the control period).
    pub start_every_s: f64,
    /// Observations reach the predictor this late \[s\]: at t₀ it has seen only those
    /// measured by t₀ − latency. Give the sensor's latency (the throws store measurement
    /// times, not arrival times); 0 scores an impossible, latency-free sensor (default:
    /// `0.02`, the simulated tracker's and the scenarios' default).
    pub latency_s: f64,
    /// Largest spacing of reference samples to interpolate between \[s\] (default: `0.025`).
    pub max_reference_step_s: f64,
}

impl Default for BallEvalConfig {
    fn default() -> Self {
        Self {
            model: BallModelConfig::default(),
            filter: FilterConfig::default(),
            horizons_s: vec![0.2, 0.4, 0.6],
            min_observed_s: 0.15,
            start_every_s: 0.02,
            latency_s: 0.02,
            max_reference_step_s: 0.025,
        }
    }
}

/// Errors of one predictor at one horizon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HorizonErrors {
    /// Horizon \[s\].
    pub horizon_s: f64,
    /// Predictions scored.
    pub count: usize,
    /// Mean position error \[m\] (NaN if none was scored).
    pub mean_m: f64,
    /// 95th percentile \[m\].
    pub p95_m: f64,
    /// Largest \[m\].
    pub max_m: f64,
}

/// One predictor's errors, one entry per horizon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictorEval {
    /// Per horizon, in the order of [`BallEvalConfig::horizons_s`].
    pub horizons: Vec<HorizonErrors>,
}

impl PredictorEval {
    /// The entry for `horizon_s` (within 1 µs).
    pub fn at(&self, horizon_s: f64) -> Option<&HorizonErrors> {
        self.horizons
            .iter()
            .find(|h| (h.horizon_s - horizon_s).abs() < 1e-6)
    }
}

/// Both predictors' errors on the held-out throws.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BallEval {
    /// The learned model (Eq. 10).
    pub learned: PredictorEval,
    /// The gravity-fixed parabola.
    pub parabola: PredictorEval,
    /// Components of the learned model.
    pub model_k: usize,
    /// Its training rows (0 when evaluating a given model).
    pub training_samples: usize,
    /// Held-out throws.
    pub test_throws: usize,
    /// Whether the reference was the truth (else the observations).
    pub against_truth: bool,
}

/// Trains on `train` and evaluates on `test` (see the module docs).
pub fn evaluate(
    train: &Throws,
    test: &Throws,
    truth: Option<&Throws>,
    cfg: &BallEvalConfig,
) -> Result<BallEval, BallError> {
    let model = BallModel::fit(train, &cfg.model)?;
    let mut e = evaluate_model(&model, test, truth, cfg)?;
    e.training_samples = model.report().map_or(0, |r| r.samples);
    Ok(e)
}

/// Evaluates a trained `model` on `test` (see the module docs).
pub fn evaluate_model(
    model: &BallModel,
    test: &Throws,
    truth: Option<&Throws>,
    cfg: &BallEvalConfig,
) -> Result<BallEval, BallError> {
    check(cfg)?;
    if test.is_empty() {
        return Err(BallError::NotEnoughData {
            what: "no held-out throws to evaluate on".into(),
        });
    }
    if let Some(tr) = truth {
        if tr.len() != test.len() {
            return Err(BallError::TruthMismatch {
                what: format!("{} truth throws for {} test throws", tr.len(), test.len()),
            });
        }
        if let Some((a, b)) = test.throws.iter().zip(&tr.throws).find(|(a, b)| a.id != b.id) {
            return Err(BallError::TruthMismatch {
                what: format!("test throw {:?} faces truth throw {:?}", a.id, b.id),
            });
        }
    }
    let parabola = Parabola::gravity();
    let nh = cfg.horizons_s.len();
    let mut err_learned: Vec<Vec<f64>> = vec![Vec::new(); nh];
    let mut err_parabola: Vec<Vec<f64>> = vec![Vec::new(); nh];
    for (k, th) in test.throws.iter().enumerate() {
        let reference = truth.map_or(th, |t| &t.throws[k]);
        let Some(&t_first) = th.t_s.first() else {
            continue;
        };
        let mut filter = BallFilter::new(cfg.filter)?;
        let mut next_obs = 0;
        let t_end = th.t_s.last().copied().unwrap_or(t_first);
        let mut t0 = t_first + cfg.min_observed_s;
        while t0 <= t_end + 1e-9 {
            let seen = t0 - cfg.latency_s;
            while next_obs < th.len() && th.t_s[next_obs] <= seen + 1e-9 {
                let o = th.observation(next_obs);
                // Time-ordered and finite by construction; a refused one is simply skipped.
                let _ = filter.push(o, o.t_s + cfg.latency_s);
                next_obs += 1;
            }
            let (Some(el), Some(ep)) = (filter.estimate(t0, model), filter.estimate(t0, &parabola)) else {
                t0 += cfg.start_every_s;
                continue;
            };
            for (h, &hz) in cfg.horizons_s.iter().enumerate() {
                let Some(want) = reference.position_at(t0 + hz, cfg.max_reference_step_s) else {
                    continue;
                };
                let pl = model.propagate(&el.state, t0 + hz).position_m;
                let pp = parabola.propagate(&ep.state, t0 + hz).position_m;
                err_learned[h].push(dist(&pl, &want));
                err_parabola[h].push(dist(&pp, &want));
            }
            t0 += cfg.start_every_s;
        }
    }
    let summarise = |errs: &mut [Vec<f64>]| PredictorEval {
        horizons: errs
            .iter_mut()
            .zip(&cfg.horizons_s)
            .map(|(e, &horizon_s)| stats(e, horizon_s))
            .collect(),
    };
    Ok(BallEval {
        learned: summarise(&mut err_learned),
        parabola: summarise(&mut err_parabola),
        model_k: model.k(),
        training_samples: 0,
        test_throws: test.len(),
        against_truth: truth.is_some(),
    })
}

fn dist(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a - b).norm()
}

fn stats(e: &mut [f64], horizon_s: f64) -> HorizonErrors {
    e.sort_by(f64::total_cmp);
    let n = e.len();
    let pick = |q: f64| catchds_robot::stats::quantile(e, q);
    HorizonErrors {
        horizon_s,
        count: n,
        mean_m: if n == 0 {
            f64::NAN
        } else {
            e.iter().sum::<f64>() / n as f64
        },
        p95_m: pick(0.95),
        max_m: pick(1.0),
    }
}

fn check(cfg: &BallEvalConfig) -> Result<(), BallError> {
    let bad = |name, value, reason| Err(BallError::InvalidParam { name, value, reason });
    if cfg.horizons_s.is_empty() {
        return bad("BallEvalConfig.horizons_s", 0.0, "give at least one horizon");
    }
    if let Some(&h) = cfg.horizons_s.iter().find(|h| !(h.is_finite() && **h > 0.0)) {
        return bad(
            "BallEvalConfig.horizons_s",
            h,
            "horizons must be positive seconds",
        );
    }
    if !(cfg.start_every_s.is_finite() && cfg.start_every_s > 0.0) {
        return bad(
            "BallEvalConfig.start_every_s",
            cfg.start_every_s,
            "must be a positive number of seconds",
        );
    }
    for (name, v) in [
        ("BallEvalConfig.min_observed_s", cfg.min_observed_s),
        ("BallEvalConfig.latency_s", cfg.latency_s),
        ("BallEvalConfig.max_reference_step_s", cfg.max_reference_step_s),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(name, v, "must be a finite number ≥ 0");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::object::synthetic::{SyntheticConfig, throws};

    fn run(cfg: &SyntheticConfig, seed: u64) -> BallEval {
        let (_, train) = throws(cfg, 6, seed);
        let (truth, test) = throws(cfg, 6, seed + 1000);
        evaluate(&train, &test, Some(&truth), &BallEvalConfig::default()).unwrap()
    }

    #[test]
    fn tennis_ball_learned_model_is_within_2_cm_at_0_4_s() {
        let e = run(&SyntheticConfig::tennis(), 1);
        let l = e.learned.at(0.4).unwrap();
        let p = e.parabola.at(0.4).unwrap();
        assert!(l.count > 50, "{e:?}");
        assert_eq!(l.count, p.count);
        assert!(l.mean_m < 0.02, "learned 0.4 s: {l:?}");
        // Even a tennis ball's drag shows at 0.6 s.
        assert!(
            e.learned.at(0.6).unwrap().mean_m < e.parabola.at(0.6).unwrap().mean_m,
            "{e:?}"
        );
        // Errors grow with the horizon.
        assert!(e.learned.at(0.2).unwrap().mean_m < l.mean_m);
        assert!(e.against_truth && e.training_samples > 200 && e.test_throws == 6);
    }

    #[test]
    fn beach_ball_learned_model_beats_the_parabola_twice_at_0_4_s() {
        let e = run(&SyntheticConfig::beach_ball(), 2);
        let l = e.learned.at(0.4).unwrap();
        let p = e.parabola.at(0.4).unwrap();
        assert!(l.count > 50, "{e:?}");
        assert!(2.0 * l.mean_m <= p.mean_m, "learned {l:?} vs parabola {p:?}");
        assert!(2.0 * l.p95_m <= p.p95_m, "learned {l:?} vs parabola {p:?}");
    }

    #[test]
    fn mismatched_truth_and_bad_settings_are_refused() {
        let cfg = SyntheticConfig::tennis();
        let (_, train) = throws(&cfg, 6, 3);
        let (truth, test) = throws(&cfg, 3, 4);
        let model = BallModel::fit(&train, &BallModelConfig::default()).unwrap();
        let mut short = truth.clone();
        short.throws.pop();
        assert!(matches!(
            evaluate_model(&model, &test, Some(&short), &BallEvalConfig::default()),
            Err(BallError::TruthMismatch { .. })
        ));
        let mut renamed = truth.clone();
        renamed.throws[1].id = "x".into();
        assert!(matches!(
            evaluate_model(&model, &test, Some(&renamed), &BallEvalConfig::default()),
            Err(BallError::TruthMismatch { .. })
        ));
        let bad = BallEvalConfig {
            horizons_s: vec![0.2, -1.0],
            ..Default::default()
        };
        assert!(matches!(
            evaluate_model(&model, &test, None, &bad),
            Err(BallError::InvalidParam { .. })
        ));
        // Against the observations: the noise adds, so errors are larger than against truth.
        let obs = evaluate_model(&model, &test, None, &BallEvalConfig::default()).unwrap();
        let tru = evaluate_model(&model, &test, Some(&truth), &BallEvalConfig::default()).unwrap();
        assert!(!obs.against_truth);
        assert!(obs.learned.at(0.2).unwrap().mean_m > tru.learned.at(0.2).unwrap().mean_m);
    }
}
