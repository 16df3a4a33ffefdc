//! The learned object dynamics ẍ = f_b(ẋ) (Eq. 10) and its file.
//!
//! Training: every throw is smoothed ([`super::smoother`]: an RTS smoother over the whole
//! throw, gaps bridged, its smoothing level chosen by maximum likelihood), and the interior
//! smoothed estimates give rows [ẋ; ẍ] (6-D); a GMM with full covariances is fitted by EM,
//! K given or chosen by BIC over 1..=[`BallModelConfig::k_max`]; GMR conditions it on ẋ.
//! Nothing pulls the prediction to an attractor: the ball is free to fly on. Evaluation uses
//! [`FixedGmr`]`<3, 3>` (no heap).
//!
//! The BIC counts **effective** samples: neighbouring rows are smoothed from nearly the same
//! observations, so the likelihood and n are divided by the rows per effective sample m,
//! the number of rows over the smoother's summed leverages
//! ([`super::Smoothing::effective_samples`]): BIC = −2 ln L / m + p ln(n / m). The plain BIC
//! treats the ~400 rows of 6 throws as independent and picks the largest K offered, fitting
//! noise. On 6 physics throws the effective BIC picks K = 1 for a tennis ball (its drag,
//! 0.2–0.5 m/s², is close to linear in the velocity over the throws' range; K = 2–5 were no
//! better on held-out throws) and K = 2 for a beach ball (whose quadratic drag a single
//! linear regression misses by decimetres at 0.4 s).
//!
//! File (JSON, [`BallFile`]):
//! ```json
//! { "format_version": 1, "kind": "ball_dynamics", "k": 3,
//!   "columns": ["vx", "vy", "vz", "ax", "ay", "az"],
//!   "priors": [...], "means": [[6 numbers]], "covariances": [[[6×6]]], "training": {...} }
//! ```
//! Loading checks the version, the kind, every shape, finiteness, the priors and that every
//! covariance is symmetric positive definite, and names the field that fails.

use std::path::Path;

use nalgebra::{SVector, Vector3};
use serde::{Deserialize, Serialize};

use super::smoother::{self, SmootherConfig};
use super::{BallDynamics, BallError, Throws};
use crate::learning::Table;
use crate::learning::{FixedGmr, Gmr};
use crate::learning::{Gmm, GmmParams};
use crate::model::{FORMAT_VERSION, MixtureFields, ModelError};

/// Value of the `kind` field of ball model files.
pub const KIND_BALL: &str = "ball_dynamics";

const COLUMNS: [&str; 6] = ["vx", "vy", "vz", "ax", "ay", "az"];

/// How a [`BallModel`] is trained.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BallModelConfig {
    /// Number of components; `None` chooses it by the effective-sample BIC of the module
    /// docs (default: `None`).
    pub k: Option<usize>,
    /// Largest K tried by BIC (default: `5`).
    pub k_max: usize,
    /// Seed of the EM initialisation (default: `0`).
    pub seed: u64,
    /// Added to every covariance diagonal (default: `0.01`). On the velocity inputs
    /// (m²/s²) it is a ridge on each component's regression Σʸˣ (Σˣˣ)⁻¹: the throws'
    /// velocities lie near a 2-D sheet, and without it the regressions extrapolate wildly
    /// off it (K ≥ 3 models were 3–10× worse at 0.4 s on held-out synthetic throws with
    /// 1e-4). On the acceleration outputs (m²/s⁴) it is negligible next to their noise.
    pub reg_covar: f64,
    /// How velocity and acceleration are estimated (default: [`SmootherConfig::default`]).
    pub smoother: SmootherConfig,
}

impl Default for BallModelConfig {
    fn default() -> Self {
        Self {
            k: None,
            k_max: 5,
            seed: 0,
            reg_covar: 1e-2,
            smoother: SmootherConfig::default(),
        }
    }
}

/// What training saw and chose (stored in the file, informative).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BallTrainReport {
    /// Throws used.
    pub throws: usize,
    /// Training rows [ẋ; ẍ].
    pub samples: usize,
    /// Components (chosen by BIC or given).
    pub k: usize,
    /// Whether K was chosen by BIC.
    pub k_by_bic: bool,
    /// Mean log-likelihood per sample.
    pub loglik_per_sample: f64,
    /// Root-mean-square difference between the model's and the estimated accelerations on
    /// the training rows \[m/s²\] (mostly the estimates' noise).
    pub residual_rms_m_s2: f64,
    /// Measurement noise per axis the smoother estimated \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_m: Option<f64>,
    /// The smoother's λ = q/σ² \[1/s⁵\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jerk_to_noise_per_s5: Option<f64>,
    /// Independent samples per axis the training rows are worth (the BIC's n).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_samples: Option<f64>,
}

/// Training rows, the rows per effective sample, and the smoother's noise and λ.
fn training_rows(
    throws: &Throws,
    cfg: &SmootherConfig,
) -> Result<(Table, f64, smoother::Smoothing), BallError> {
    let sm = smoother::smooth(throws, cfg)?;
    let mut t = Table::new(6);
    for d in sm.interior() {
        let v = d.velocity_m_s;
        let a = d.acceleration_m_s2;
        t.push(&[v.x, v.y, v.z, a.x, a.y, a.z]);
    }
    let overlap = (t.n() as f64 / sm.effective_samples.max(1e-9)).max(1.0);
    Ok((t, overlap, sm))
}

/// BIC over K = 1..=`k_max` with the likelihood and the sample count divided by `overlap`:
/// neighbouring smoothed estimates share most of their observations, so the rows are far from
/// independent and the plain BIC (which counts each as new evidence) keeps adding
/// components that fit noise.
fn select_k_effective_bic(
    params: &GmmParams,
    table: &Table,
    k_max: usize,
    overlap: f64,
) -> Result<Gmm, BallError> {
    let n_eff = table.n() as f64 / overlap;
    let mut best: Option<(f64, Gmm)> = None;
    for k in 1..=k_max {
        let mut p = params.clone();
        p.k = k;
        let g = match p.fit(table) {
            Ok(g) => g,
            // Too few rows for more components: keep the best so far.
            Err(_) if k > 1 => break,
            Err(e) => return Err(e.into()),
        };
        let bic = -2.0 * g.log_likelihood(table) / overlap + g.n_parameters() as f64 * n_eff.ln();
        if best.as_ref().is_none_or(|(b, _)| bic < *b) {
            best = Some((bic, g));
        }
    }
    best.map(|(_, g)| g).ok_or_else(|| BallError::NotEnoughData {
        what: "no mixture could be fitted".into(),
    })
}

/// The learned ball dynamics.
#[derive(Debug, Clone)]
pub struct BallModel {
    gmm: Gmm,
    gmr: FixedGmr<3, 3>,
    report: Option<BallTrainReport>,
}

impl BallModel {
    /// The training rows [ẋ; ẍ] of `throws`: interior smoothed estimates only.
    pub fn training_table(throws: &Throws, cfg: &SmootherConfig) -> Result<Table, BallError> {
        training_rows(throws, cfg).map(|(t, _, _)| t)
    }

    /// Learns the model from `throws` (see the module docs).
    pub fn fit(throws: &Throws, cfg: &BallModelConfig) -> Result<Self, BallError> {
        if cfg.k == Some(0) || cfg.k_max == 0 {
            return Err(BallError::InvalidParam {
                name: "BallModelConfig.k",
                value: 0.0,
                reason: "need at least one component",
            });
        }
        let (table, overlap, sm) = training_rows(throws, &cfg.smoother)?;
        if table.n() < 30 {
            return Err(BallError::NotEnoughData {
                what: format!(
                    "{} usable samples in {} throws (each needs at least {} observations without a gap longer than {} s, more than {} s from the ends); record more or longer throws",
                    table.n(),
                    throws.len(),
                    cfg.smoother.min_samples,
                    cfg.smoother.max_gap_s,
                    cfg.smoother.edge_s
                ),
            });
        }
        let mut model = Self::fit_rows(&table, overlap, cfg)?;
        let mut s2 = 0.0;
        for r in table.rows() {
            let a = model.acceleration(&Vector3::new(r[0], r[1], r[2]));
            s2 += (a - Vector3::new(r[3], r[4], r[5])).norm_squared();
        }
        model.report = Some(BallTrainReport {
            throws: throws.len(),
            samples: table.n(),
            k: model.k(),
            k_by_bic: cfg.k.is_none(),
            loglik_per_sample: model.gmm.mean_log_likelihood(&table),
            residual_rms_m_s2: (s2 / table.n() as f64).sqrt(),
            noise_m: Some(sm.noise_m),
            jerk_to_noise_per_s5: Some(sm.jerk_to_noise_per_s5),
            effective_samples: Some(sm.effective_samples),
        });
        Ok(model)
    }

    /// A model fitted to rows [ẋ; ẍ] worth `overlap` rows per effective sample (K given
    /// or by the effective-sample BIC), without a report.
    pub(crate) fn fit_rows(table: &Table, overlap: f64, cfg: &BallModelConfig) -> Result<Self, BallError> {
        let params = GmmParams::new(cfg.k.unwrap_or(1))
            .seed(cfg.seed)
            .reg_covar(cfg.reg_covar);
        let gmm = match cfg.k {
            Some(_) => params.fit(table)?,
            None => select_k_effective_bic(&params, table, cfg.k_max, overlap)?,
        };
        Self::from_gmm(gmm)
    }

    /// A model from a 6-D mixture over [ẋ; ẍ].
    pub fn from_gmm(gmm: Gmm) -> Result<Self, BallError> {
        let gmr = Gmr::new(&gmm, &[0, 1, 2], &[3, 4, 5])?;
        let gmr = FixedGmr::<3, 3>::from_gmr(&gmr)?;
        Ok(Self {
            gmm,
            gmr,
            report: None,
        })
    }

    /// The joint mixture.
    pub fn gmm(&self) -> &Gmm {
        &self.gmm
    }
    /// Number of components.
    pub fn k(&self) -> usize {
        self.gmm.k()
    }
    /// What training measured, if this model was trained (or loaded with a report).
    pub fn report(&self) -> Option<&BallTrainReport> {
        self.report.as_ref()
    }

    /// The file form.
    pub fn to_file(&self) -> BallFile {
        let MixtureFields {
            priors,
            means,
            covariances,
        } = MixtureFields::of(&self.gmm);
        BallFile {
            format_version: FORMAT_VERSION,
            kind: KIND_BALL.to_string(),
            k: self.k(),
            columns: COLUMNS.iter().map(|s| s.to_string()).collect(),
            priors,
            means,
            covariances,
            training: self.report.clone(),
        }
    }

    /// JSON text of the file form.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.to_file()).expect("a BallFile always serialises")
    }

    /// Writes the model to `path` as JSON.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        crate::model::write_text(path, &self.to_json())
    }

    /// Parses and checks a model from JSON text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ModelError> {
        crate::model::from_json::<BallFile>(text, origin, KIND_BALL)?.into_model(origin)
    }

    /// Reads, checks and builds a model from `path`.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        Self::parse(&crate::model::read_text(path)?, &path.display().to_string())
    }
}

impl BallDynamics for BallModel {
    #[inline]
    fn acceleration(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.gmr.predict(&SVector::<f64, 3>::new(v.x, v.y, v.z))
    }
}

/// The JSON layout of a ball model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BallFile {
    /// [`FORMAT_VERSION`].
    pub format_version: u32,
    /// [`KIND_BALL`].
    pub kind: String,
    /// Components.
    pub k: usize,
    /// `["vx", "vy", "vz", "ax", "ay", "az"]`.
    pub columns: Vec<String>,
    /// Mixture priors.
    pub priors: Vec<f64>,
    /// Means over [ẋ; ẍ], 6 each.
    pub means: Vec<Vec<f64>>,
    /// Covariances, 6×6 each, row-major nested.
    pub covariances: Vec<Vec<Vec<f64>>>,
    /// What training measured (informative; not checked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training: Option<BallTrainReport>,
}

impl BallFile {
    /// Checks the file and builds the model (see the module docs for what is checked).
    pub fn into_model(self, path: &str) -> Result<BallModel, ModelError> {
        let field = |field: String, reason: String| ModelError::Field {
            path: path.to_string(),
            field,
            reason,
        };
        crate::model::check_header(path, self.format_version, &self.kind, KIND_BALL)?;
        if self.columns != COLUMNS {
            return Err(field(
                "columns".into(),
                format!("{:?}, expected {COLUMNS:?}", self.columns),
            ));
        }
        let k = self.k;
        if k == 0 {
            return Err(field("k".into(), "must be at least 1".into()));
        }
        if k > crate::learning::MAX_COMPONENTS {
            return Err(field(
                "k".into(),
                format!("{k}, at most {} are supported", crate::learning::MAX_COMPONENTS),
            ));
        }
        let gmm = MixtureFields {
            priors: self.priors,
            means: self.means,
            covariances: self.covariances,
        }
        .into_gmm(path, k, COLUMNS.len(), "6")?;
        let mut model = BallModel::from_gmm(gmm).map_err(|e| field("covariances".into(), e.to_string()))?;
        model.report = self.training;
        Ok(model)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::object::synthetic::{SyntheticConfig, throws};

    fn trained() -> BallModel {
        let (_, obs) = throws(&SyntheticConfig::tennis(), 6, 1);
        BallModel::fit(&obs, &BallModelConfig::default()).unwrap()
    }

    #[test]
    fn learns_gravity_and_drag() {
        let m = trained();
        let cfg = SyntheticConfig::tennis();
        let law = cfg.law();
        let rep = m.report().unwrap();
        assert!(rep.samples > 200, "{rep:?}");
        // Along held-out throws, the learned acceleration is within a fraction of the drag
        // (0.3–0.5 m/s² here) of the truth; gravity alone is off by the whole drag.
        let (truth, _) = throws(&cfg, 3, 77);
        let (mut e_model, mut e_gravity, mut n) = (0.0, 0.0, 0);
        for th in &truth.throws {
            let d =
                crate::object::derivative::estimate(&th.t_s, &th.position_m, &Default::default()).unwrap();
            for di in d.into_iter().flatten().filter(|d| d.centred) {
                let a = law.acceleration(&di.velocity_m_s);
                e_model += (m.acceleration(&di.velocity_m_s) - a).norm_squared();
                e_gravity += (crate::object::GRAVITY_M_S2 - a).norm_squared();
                n += 1;
            }
        }
        let (e_model, e_gravity) = ((e_model / n as f64).sqrt(), (e_gravity / n as f64).sqrt());
        assert!(
            e_model < 0.12 && e_model < e_gravity / 3.0,
            "model {e_model} gravity {e_gravity}"
        );
    }

    #[test]
    fn file_round_trips_bit_for_bit() {
        let m = trained();
        let back = BallModel::parse(&m.to_json(), "mem").unwrap();
        for v in [Vector3::new(4.0, 0.3, 2.5), Vector3::new(-1.0, 2.0, 0.0)] {
            assert_eq!(m.acceleration(&v), back.acceleration(&v));
        }
        assert_eq!(back.report(), m.report());
        let path = std::env::temp_dir().join(format!("catchds-ball-{}.json", std::process::id()));
        m.save(&path).unwrap();
        let loaded = BallModel::load(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(loaded.to_file(), m.to_file());
    }

    fn edit(text: &str, f: impl FnOnce(&mut serde_json::Value)) -> String {
        let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
        f(&mut v);
        v.to_string()
    }

    #[test]
    fn corrupt_files_are_refused_naming_the_field() {
        let text = trained().to_json();
        let cases: Vec<(String, &str)> = vec![
            (text[..text.len() / 2].to_string(), "not a catchds model file"),
            (
                edit(&text, |v| v["format_version"] = 7.into()),
                "format_version 7",
            ),
            (
                edit(&text, |v| v["kind"] = "dynamical_system".into()),
                "field `kind`",
            ),
            (edit(&text, |v| v["columns"][0] = "x".into()), "field `columns`"),
            (edit(&text, |v| v["k"] = 0.into()), "field `k`"),
            (edit(&text, |v| v["k"] = 99.into()), "field `k`"),
            (
                edit(&text, |v| v["priors"][0] = (-0.5).into()),
                "field `priors[0]`",
            ),
            (edit(&text, |v| v["priors"][0] = 3.0.into()), "field `priors`"),
            (
                edit(&text, |v| v["means"][0] = serde_json::json!([1.0, 2.0])),
                "field `means[0]`",
            ),
            (
                edit(&text, |v| v["covariances"][0][1] = serde_json::json!([1.0])),
                "field `covariances[0]`",
            ),
            (
                edit(&text, |v| v["covariances"][0][0][1] = 1e3.into()),
                "not symmetric",
            ),
            (
                edit(&text, |v| {
                    v["covariances"][0][2][2] = (-1.0).into();
                }),
                "not positive definite",
            ),
            (edit(&text, |v| v["surprise"] = 1.into()), "unknown field"),
            (
                edit(&text, |v| v["means"][0][3] = "NaN".into()),
                "not a catchds model file",
            ),
        ];
        for (bad, want) in cases {
            let e = BallModel::parse(&bad, "ball.json").unwrap_err().to_string();
            assert!(e.contains(want), "expected {want:?} in {e:?}");
            assert!(e.starts_with("ball.json"), "{e}");
        }
    }
}
