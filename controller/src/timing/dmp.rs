//! Discrete dynamic movement primitives (Ijspeert, Nakanishi, Hoffmann, Pastor & Schaal,
//! Neural Computation 2013), the paper's Eq. 7–8, timed by the controller of Eq. 2–6
//! through τ̃ = λτ (Eq. 9).
//!
//! τ is a *speed* (1 / duration) multiplying the whole system, as in Kim et al. (2010):
//!
//! ```text
//! canonical system:      ż = −τ α_z z,                                  z(0) = 1
//! transformation system: v̇ = τ (K (g − x) − D v + (g − x₀) ⊙ f_m(z)),   v(0) = 0
//!                        ẋ = τ v                                         x(0) = x₀
//! forcing term:          f_m(z) = Σᵢ ψᵢ(z) wᵢ z / Σᵢ ψᵢ(z),   ψᵢ(z) = exp(−hᵢ (z − cᵢ)²)
//! ```
//! `v = ẋ / τ` is the velocity in normalised time s = τ t, so K and D are dimensionless:
//! the defaults K = 25 · 25/4 and D = 2√K = 25 (critically damped) are Ijspeert's α_y, β_y.
//! The M centres cᵢ = exp(−α_z i / (M − 1)) are evenly spaced in time over one natural
//! duration 1/τ; neighbours cross at half height (hᵢ = 4 ln 2 / (cᵢ₊₁ − cᵢ)², the last
//! width repeats the one before).
//!
//! **Learning** ([`DmpParams::fit`]): every demonstration k is normalised by its own
//! duration Tₖ (τₖ = 1/Tₖ), start x₀ₖ (first sample) and goal gₖ (last sample). Its
//! samples give the forcing needed, in normalised time, Fₖ = dv/ds − K (gₖ − x) + D v with
//! v = Tₖ ẋ and dv/ds = Tₖ² ẍ (finite differences as [`Demo::velocities`]). The samples of
//! all demonstrations are pooled, and each weight solves its locally weighted regression
//! minᵢ Σ ψᵢ(z) (F − Aₖ z wᵢ)², with Aₖ = gₖ − x₀ₖ per dimension:
//! wᵢ = Σ ψᵢ Aₖ z F / (Σ ψᵢ Aₖ² z² + r Σ ψᵢ) (r = `regularization`). This is Ijspeert's
//! Eq. 2.14 for one demonstration; for many it weighs each by its amplitude, so no division
//! by g − x₀ happens. A demonstration whose |Aₖ| < `min_amplitude` in a dimension is left
//! out of that dimension; a dimension left with none gets zero weights (a critically damped
//! spring to the goal, see [`Dmp::shaped`]). The model's τ is 1 / (mean Tₖ).
//!
//! **Goal changes.** The goal is an argument of every [`Dmp::step`], so it can change
//! between any two steps. x₀ is part of the [`DmpState`] and stays the start of the
//! current motion: after a goal change the forcing term is rescaled by g_new − x₀ and the
//! spring pulls toward g_new at once (Ijspeert's formulation; a new motion from the current
//! point is [`Dmp::start`] again).
//!
//! **Integration** ([`Dmp::step`]): semi-implicit (symplectic) Euler with τ̃ = λτ, velocity
//! first, then position with the new velocity; the phase decays exactly,
//! z ← z exp(−τ̃ α_z Δt), so the phase and hence the timing do not drift with Δt. It is
//! stable while τ̃ √K Δt < 2 (≈ 0.25 at τ̃ = 1.6 /s, Δt = 0.01 s). A step allocates
//! nothing: the state is `Copy` and the model's basis is read in place.
//!
//! ```
//! use catchds_controller::timing::{DmpParams, minimum_jerk_demo};
//! use catchds_controller::learning::Demos;
//! use catchds_controller::timing::TimedModel;
//! let demos = Demos { columns: vec!["x".into()],
//!                     demos: vec![minimum_jerk_demo(&[0.0], &[0.3], 0.8, 200)] };
//! let dmp = DmpParams::default().fit::<1>(&demos).unwrap();
//! assert!((dmp.natural_duration() - 0.8).abs() < 1e-9);
//! let goal = dmp.learned_goal();
//! let mut s = dmp.start(dmp.learned_start());
//! for _ in 0..1600 { dmp.step(&mut s, &goal, 1.0, 0.001); }
//! assert!((dmp.position(&s)[0] - 0.3).abs() < 1e-3);
//! ```

use std::path::Path;

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::model::ModelError;

use crate::learning::{Demo, Demos, Table};
use crate::timing::TimedModel;

/// Version of the DMP file layout.
pub const FORMAT_VERSION: u32 = 1;
/// Value of the `kind` field of DMP files.
pub const KIND_DMP: &str = "dmp";
/// Fewest samples a demonstration needs (accelerations are second differences).
pub const MIN_SAMPLES: usize = 3;

/// Why a DMP could not be learned, loaded or saved.
#[derive(Debug, thiserror::Error)]
pub enum DmpError {
    /// A parameter is out of its range.
    #[error("DMP parameter `{name}` = {value}: must be {expected}")]
    Param {
        /// Field of [`DmpParams`].
        name: &'static str,
        /// Value given.
        value: f64,
        /// The allowed range.
        expected: &'static str,
    },
    /// `basis` = 0.
    #[error("basis = 0: the forcing term needs at least one basis function (30 is a good start)")]
    NoBasis,
    /// No demonstration to learn from.
    #[error("no demonstrations: give at least one demo to learn a DMP from")]
    NoDemos,
    /// The demonstrations' state dimension is not the model's.
    #[error(
        "the DMP is {expected}-dimensional but the demonstrations have {got} state columns; \
         learn a Dmp::<{got}> or select {expected} columns"
    )]
    Dimension {
        /// The model's D.
        expected: usize,
        /// The demonstrations'.
        got: usize,
    },
    /// A demonstration is too short.
    #[error(
        "demo {demo} has {got} samples; a DMP needs at least {min} per demo \
         (accelerations are finite differences): drop it or record it longer"
    )]
    TooFewSamples {
        /// Index of the demo.
        demo: usize,
        /// Samples it has.
        got: usize,
        /// [`MIN_SAMPLES`].
        min: usize,
    },
    /// Times are not finite and strictly increasing.
    #[error("demo {demo}, sample {sample}: times must be finite and strictly increasing; sort the demo by t")]
    Time {
        /// Index of the demo.
        demo: usize,
        /// Index of the sample.
        sample: usize,
    },
    /// A state value is NaN or infinite.
    #[error("demo {demo}, sample {sample}: the state is not finite; repair or remove the sample")]
    NonFinite {
        /// Index of the demo.
        demo: usize,
        /// Index of the sample.
        sample: usize,
    },
    /// A demonstration's table does not match its times.
    #[error("demo {demo}: {what}")]
    Shape {
        /// Index of the demo.
        demo: usize,
        /// What is wrong.
        what: String,
    },
    /// A model file could not be read, written or accepted (shared with the DS files).
    #[error(transparent)]
    File(#[from] crate::model::ModelError),
}

/// How a DMP is learned. Build with the setters, then [`DmpParams::fit`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DmpParams {
    /// Number M of Gaussian basis functions of the forcing term (default: `30`).
    pub basis: usize,
    /// Phase decay α_z: the phase is exp(−α_z) at the end of one natural duration
    /// (default: `4.605170185988092` = ln 100, so z = 0.01 there).
    pub alpha_z: f64,
    /// Spring constant K of the transformation system, dimensionless (default: `156.25`
    /// = Ijspeert's α_y β_y = 25 · 25/4).
    pub stiffness: f64,
    /// Damping D; `None` is critical damping 2√K (default: `None`, i.e. 25 at the default K).
    pub damping: Option<f64>,
    /// Ridge r of each basis function's regression, relative to its total activation, in
    /// (state units)² (default: `1e-10`).
    pub regularization: f64,
    /// A demonstration whose |g − x₀| is below this in a dimension is left out of that
    /// dimension's regression, in state units (default: `1e-6`).
    pub min_amplitude: f64,
}

impl Default for DmpParams {
    fn default() -> Self {
        Self {
            basis: 30,
            alpha_z: 100f64.ln(),
            stiffness: 156.25,
            damping: None,
            regularization: 1e-10,
            min_amplitude: 1e-6,
        }
    }
}

/// [`DmpParams`] checked, damping resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Checked {
    basis: usize,
    alpha_z: f64,
    stiffness: f64,
    damping: f64,
    regularization: f64,
    min_amplitude: f64,
}

impl DmpParams {
    /// Sets [`DmpParams::basis`].
    #[must_use]
    pub fn basis(mut self, m: usize) -> Self {
        self.basis = m;
        self
    }
    /// Sets [`DmpParams::alpha_z`].
    #[must_use]
    pub fn alpha_z(mut self, a: f64) -> Self {
        self.alpha_z = a;
        self
    }
    /// Sets [`DmpParams::stiffness`].
    #[must_use]
    pub fn stiffness(mut self, k: f64) -> Self {
        self.stiffness = k;
        self
    }
    /// Sets [`DmpParams::damping`].
    #[must_use]
    pub fn damping(mut self, d: Option<f64>) -> Self {
        self.damping = d;
        self
    }
    /// Sets [`DmpParams::regularization`].
    #[must_use]
    pub fn regularization(mut self, r: f64) -> Self {
        self.regularization = r;
        self
    }
    /// Sets [`DmpParams::min_amplitude`].
    #[must_use]
    pub fn min_amplitude(mut self, a: f64) -> Self {
        self.min_amplitude = a;
        self
    }

    fn check(&self) -> Result<Checked, DmpError> {
        let param = |name, value, expected| {
            Err(DmpError::Param {
                name,
                value,
                expected,
            })
        };
        if self.basis == 0 {
            return Err(DmpError::NoBasis);
        }
        if !(self.alpha_z.is_finite() && self.alpha_z > 0.0) {
            return param(
                "alpha_z",
                self.alpha_z,
                "positive and finite (ln 100 ≈ 4.6 is usual)",
            );
        }
        if !(self.stiffness.is_finite() && self.stiffness > 0.0) {
            return param(
                "stiffness",
                self.stiffness,
                "positive and finite (156.25 is usual)",
            );
        }
        let damping = self.damping.unwrap_or(2.0 * self.stiffness.sqrt());
        if !(damping.is_finite() && damping > 0.0) {
            return param("damping", damping, "positive and finite, or None for 2√K");
        }
        if !(self.regularization.is_finite() && self.regularization >= 0.0) {
            return param("regularization", self.regularization, "≥ 0 and finite");
        }
        if !(self.min_amplitude.is_finite() && self.min_amplitude >= 0.0) {
            return param("min_amplitude", self.min_amplitude, "≥ 0 and finite");
        }
        Ok(Checked {
            basis: self.basis,
            alpha_z: self.alpha_z,
            stiffness: self.stiffness,
            damping,
            regularization: self.regularization,
            min_amplitude: self.min_amplitude,
        })
    }

    /// Learns a `D`-dimensional DMP from `demos` (see the module docs).
    pub fn fit<const D: usize>(&self, demos: &Demos) -> Result<Dmp<D>, DmpError> {
        Dmp::learn(demos, self)
    }
}

/// One Gaussian basis function of the forcing term with its weights.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Basis<const D: usize> {
    center: f64,
    width: f64,
    weight: SVector<f64, D>,
}

/// Centres and widths of `m` basis functions (module docs).
fn basis_layout(m: usize, alpha_z: f64) -> Vec<(f64, f64)> {
    if m == 1 {
        // One basis: the normalised forcing term is w z whatever the width.
        return vec![((-0.5 * alpha_z).exp(), 1.0)];
    }
    let c: Vec<f64> = (0..m)
        .map(|i| (-alpha_z * i as f64 / (m - 1) as f64).exp())
        .collect();
    (0..m)
        .map(|i| {
            let gap = if i + 1 < m {
                c[i] - c[i + 1]
            } else {
                c[i - 1] - c[i]
            };
            (c[i], 4.0 * std::f64::consts::LN_2 / (gap * gap))
        })
        .collect()
}

/// Integration state of a [`Dmp`]: position, scaled velocity, phase and motion start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DmpState<const D: usize> {
    /// Position x.
    pub x: SVector<f64, D>,
    /// Velocity in normalised time, v = ẋ / τ̃.
    pub v: SVector<f64, D>,
    /// Phase z, 1 at the start, decaying to 0.
    pub z: f64,
    /// Start x₀ of the current motion (kept on goal changes).
    pub x0: SVector<f64, D>,
}

/// A learned discrete DMP of dimension `D` (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Dmp<const D: usize> {
    params: DmpParams,
    checked: Checked,
    tau: f64,
    start: SVector<f64, D>,
    goal: SVector<f64, D>,
    columns: Vec<String>,
    basis: Vec<Basis<D>>,
}

fn check_demos<const D: usize>(demos: &Demos) -> Result<(), DmpError> {
    if demos.demos.is_empty() {
        return Err(DmpError::NoDemos);
    }
    if demos.dim() != D {
        return Err(DmpError::Dimension {
            expected: D,
            got: demos.dim(),
        });
    }
    for (k, demo) in demos.demos.iter().enumerate() {
        if demo.x.d != D {
            return Err(DmpError::Dimension {
                expected: D,
                got: demo.x.d,
            });
        }
        if demo.x.values.len() != demo.t.len() * D {
            return Err(DmpError::Shape {
                demo: k,
                what: format!(
                    "{} times but {} state values (dimension {D})",
                    demo.t.len(),
                    demo.x.values.len()
                ),
            });
        }
        if demo.len() < MIN_SAMPLES {
            return Err(DmpError::TooFewSamples {
                demo: k,
                got: demo.len(),
                min: MIN_SAMPLES,
            });
        }
        for (i, &t) in demo.t.iter().enumerate() {
            if !t.is_finite() || (i > 0 && !(t > demo.t[i - 1])) {
                return Err(DmpError::Time { demo: k, sample: i });
            }
        }
        if let Some(i) = demo.x.rows().position(|r| r.iter().any(|v| !v.is_finite())) {
            return Err(DmpError::NonFinite { demo: k, sample: i });
        }
    }
    Ok(())
}

fn row<const D: usize>(t: &Table, i: usize) -> SVector<f64, D> {
    SVector::from_column_slice(t.row(i))
}

impl<const D: usize> Dmp<D> {
    /// Learns from `demos` with `params` (module docs): their dimension must be `D`, each
    /// demo needs [`MIN_SAMPLES`] finite samples at strictly increasing times.
    pub fn learn(demos: &Demos, params: &DmpParams) -> Result<Self, DmpError> {
        let p = params.check()?;
        check_demos::<D>(demos)?;
        let layout = basis_layout(p.basis, p.alpha_z);
        let zero = SVector::<f64, D>::zeros();
        let (mut num, mut den, mut mass) = (vec![zero; p.basis], vec![zero; p.basis], vec![zero; p.basis]);
        let n = demos.demos.len() as f64;
        let (mut start, mut goal, mut mean_duration) = (zero, zero, 0.0);
        let mut psi = vec![0.0; p.basis];
        for demo in &demos.demos {
            let dur = demo.duration();
            let x0 = row::<D>(&demo.x, 0);
            let g = row::<D>(&demo.x, demo.len() - 1);
            start += x0 / n;
            goal += g / n;
            mean_duration += dur / n;
            let amp = g - x0;
            let used = amp.map(|a| {
                if a.abs() >= p.min_amplitude && a != 0.0 {
                    1.0
                } else {
                    0.0
                }
            });
            let vel = demo.velocities();
            let acc = Demo {
                t: demo.t.clone(),
                x: vel.clone(),
                v: None,
            }
            .velocities();
            for i in 0..demo.len() {
                let z = (-p.alpha_z * (demo.t[i] - demo.t[0]) / dur).exp();
                let x = row::<D>(&demo.x, i);
                let v = row::<D>(&vel, i) * dur;
                let dv = row::<D>(&acc, i) * (dur * dur);
                let f = dv - (g - x) * p.stiffness + v * p.damping;
                for (b, &(c, h)) in layout.iter().enumerate() {
                    psi[b] = (-h * (z - c) * (z - c)).exp();
                }
                let s = amp.component_mul(&used) * z;
                for b in 0..p.basis {
                    num[b] += s.component_mul(&f) * psi[b];
                    den[b] += s.component_mul(&s) * psi[b];
                    mass[b] += used * psi[b];
                }
            }
        }
        let basis = layout
            .iter()
            .enumerate()
            .map(|(b, &(center, width))| {
                let weight = SVector::from_fn(|j, _| {
                    let d = den[b][j] + p.regularization * mass[b][j];
                    if d > 0.0 { num[b][j] / d } else { 0.0 }
                });
                Basis {
                    center,
                    width,
                    weight,
                }
            })
            .collect();
        Ok(Self {
            params: *params,
            checked: p,
            tau: 1.0 / mean_duration,
            start,
            goal,
            columns: demos.columns.clone(),
            basis,
        })
    }

    /// The speed τ learned (1 / mean demonstration duration) [1/s].
    pub fn tau(&self) -> f64 {
        self.tau
    }
    /// The duration 1/τ of a motion at λ = 1 \[s\]: the mean demonstration duration.
    pub fn natural_duration(&self) -> f64 {
        1.0 / self.tau
    }
    /// The parameters it was learned with.
    pub fn params(&self) -> &DmpParams {
        &self.params
    }
    /// Damping D in use (2√K unless given).
    pub fn damping(&self) -> f64 {
        self.checked.damping
    }
    /// Number of basis functions M.
    pub fn basis_count(&self) -> usize {
        self.basis.len()
    }
    /// Names of the state dimensions.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }
    /// Mean start of the demonstrations.
    pub fn learned_start(&self) -> SVector<f64, D> {
        self.start
    }
    /// Mean goal (end point) of the demonstrations.
    pub fn learned_goal(&self) -> SVector<f64, D> {
        self.goal
    }
    /// Whether each dimension has a learned shape (false: no demonstration moved in it by at
    /// least `min_amplitude`, so it is a plain critically damped spring to the goal).
    pub fn shaped(&self) -> [bool; D] {
        std::array::from_fn(|j| self.basis.iter().any(|b| b.weight[j] != 0.0))
    }
    /// Weights of basis function `i`, one per dimension.
    pub fn weights(&self, i: usize) -> SVector<f64, D> {
        self.basis[i].weight
    }

    /// A new motion from `x0`: at rest, phase 1.
    pub fn start(&self, x0: SVector<f64, D>) -> DmpState<D> {
        DmpState {
            x: x0,
            v: SVector::zeros(),
            z: 1.0,
            x0,
        }
    }

    /// The normalised forcing term f_m(z) (before scaling by g − x₀); allocation-free.
    #[inline]
    pub fn forcing(&self, z: f64) -> SVector<f64, D> {
        let mut acc = SVector::<f64, D>::zeros();
        let mut sum = 0.0;
        for b in &self.basis {
            let d = z - b.center;
            let psi = (-b.width * d * d).exp();
            sum += psi;
            acc.axpy(psi, &b.weight, 1.0);
        }
        if sum > f64::MIN_POSITIVE {
            acc * (z / sum)
        } else {
            SVector::zeros()
        }
    }

    /// Runs `steps` steps of [`Dmp::step`] toward `goal` at speed `lambda`, starting a new
    /// motion from `x0` every 1.5 natural durations: a steady workload for benchmarks (the
    /// phase never decays into subnormal numbers). Returns the last state.
    pub fn repeat_motions(
        &self,
        x0: SVector<f64, D>,
        goal: &SVector<f64, D>,
        lambda: f64,
        dt: f64,
        steps: usize,
    ) -> DmpState<D> {
        let per_motion = ((1.5 / (lambda * self.tau * dt)).ceil() as usize).max(1);
        let mut s = self.start(x0);
        for i in 0..steps {
            if i % per_motion == 0 {
                s = self.start(x0);
            }
            self.step(&mut s, goal, lambda, dt);
        }
        s
    }

    /// The file form of the model.
    pub fn to_file(&self) -> DmpFile {
        DmpFile {
            format_version: FORMAT_VERSION,
            kind: KIND_DMP.to_string(),
            dim: D,
            basis: self.basis.len(),
            columns: self.columns.clone(),
            params: self.params,
            tau: self.tau,
            start: self.start.iter().copied().collect(),
            goal: self.goal.iter().copied().collect(),
            weights: self
                .basis
                .iter()
                .map(|b| b.weight.iter().copied().collect())
                .collect(),
        }
    }

    /// Writes the model to `path` as JSON (through the model directory's writer: a reader
    /// sees the old file or the whole new one).
    pub fn save(&self, path: &Path) -> Result<(), DmpError> {
        let text = serde_json::to_string_pretty(&self.to_file()).map_err(|e| ModelError::Json {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Ok(crate::model::write_text(path, &text)?)
    }

    /// Reads and checks a model written by [`Dmp::save`].
    pub fn load(path: &Path) -> Result<Self, DmpError> {
        let p = path.display().to_string();
        let text = crate::model::read_text(path)?;
        DmpFile::parse(&text, &p)?.into_dmp(&p)
    }
}

impl<const D: usize> TimedModel<D> for Dmp<D> {
    type State = DmpState<D>;

    fn position(&self, state: &DmpState<D>) -> SVector<f64, D> {
        state.x
    }

    /// One semi-implicit Euler step of Eq. 7–8 with τ̃ = λτ (Eq. 9), toward `goal`; the
    /// phase decays exactly. `lambda` and `dt` are used as given (the timing controller
    /// bounds λ). Allocation-free.
    #[inline]
    fn step(&self, state: &mut DmpState<D>, goal: &SVector<f64, D>, lambda: f64, dt: f64) {
        let h = lambda * self.tau * dt;
        let f = self.forcing(state.z);
        let p = &self.checked;
        let acc = (goal - state.x) * p.stiffness - state.v * p.damping + (goal - state.x0).component_mul(&f);
        state.v += acc * h;
        state.x += state.v * h;
        state.z *= (-p.alpha_z * h).exp();
    }
}

/// The JSON layout of a DMP file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DmpFile {
    /// [`FORMAT_VERSION`].
    pub format_version: u32,
    /// [`KIND_DMP`].
    pub kind: String,
    /// State dimension D.
    pub dim: usize,
    /// Number of basis functions M (= `params.basis`).
    pub basis: usize,
    /// Names of the state dimensions.
    pub columns: Vec<String>,
    /// Learning parameters (α_z, K, D are used to run the model).
    pub params: DmpParams,
    /// Speed τ [1/s].
    pub tau: f64,
    /// Mean start of the demonstrations (dim entries).
    pub start: Vec<f64>,
    /// Mean goal of the demonstrations (dim entries).
    pub goal: Vec<f64>,
    /// Weights, `basis` rows of `dim`.
    pub weights: Vec<Vec<f64>>,
}

impl DmpFile {
    /// Parses the JSON text of a file; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, DmpError> {
        serde_json::from_str(text).map_err(|e| {
            ModelError::Json {
                path: origin.to_string(),
                reason: e.to_string(),
            }
            .into()
        })
    }

    /// Checks every field (version, kind, shapes against `D`, finite values, parameters)
    /// and builds the model; `origin` names the file in errors.
    pub fn into_dmp<const D: usize>(self, origin: &str) -> Result<Dmp<D>, DmpError> {
        let field = |field: String, reason: String| -> DmpError {
            ModelError::Field {
                path: origin.to_string(),
                field,
                reason,
            }
            .into()
        };
        if self.format_version != FORMAT_VERSION {
            return Err(ModelError::Version {
                path: origin.to_string(),
                got: self.format_version,
            }
            .into());
        }
        if self.kind != KIND_DMP {
            return Err(field(
                "kind".into(),
                format!("{:?}, expected {KIND_DMP:?}", self.kind),
            ));
        }
        if self.dim != D {
            return Err(field(
                "dim".into(),
                format!("{}, but a {D}-dimensional DMP was asked for", self.dim),
            ));
        }
        let checked = self
            .params
            .check()
            .map_err(|e| field("params".into(), e.to_string()))?;
        if self.basis != checked.basis {
            return Err(field(
                "basis".into(),
                format!("{}, but params.basis is {}", self.basis, checked.basis),
            ));
        }
        if self.columns.len() != D {
            return Err(field(
                "columns".into(),
                format!("{} names for dim {D}", self.columns.len()),
            ));
        }
        if !(self.tau.is_finite() && self.tau > 0.0) {
            return Err(field(
                "tau".into(),
                format!("{} must be positive and finite", self.tau),
            ));
        }
        let vector = |name: &str, v: &[f64]| -> Result<SVector<f64, D>, DmpError> {
            if v.len() != D {
                return Err(field(
                    name.into(),
                    format!("{} entries, expected dim = {D}", v.len()),
                ));
            }
            if let Some(j) = v.iter().position(|x| !x.is_finite()) {
                return Err(field(format!("{name}[{j}]"), "not finite".into()));
            }
            Ok(SVector::from_column_slice(v))
        };
        let start = vector("start", &self.start)?;
        let goal = vector("goal", &self.goal)?;
        if self.weights.len() != self.basis {
            return Err(field(
                "weights".into(),
                format!("{} rows, expected basis = {}", self.weights.len(), self.basis),
            ));
        }
        let layout = basis_layout(checked.basis, checked.alpha_z);
        let mut basis = Vec::with_capacity(self.basis);
        for (i, (w, &(center, width))) in self.weights.iter().zip(&layout).enumerate() {
            let weight = vector(&format!("weights[{i}]"), w)?;
            basis.push(Basis {
                center,
                width,
                weight,
            });
        }
        Ok(Dmp {
            params: self.params,
            checked,
            tau: self.tau,
            start,
            goal,
            columns: self.columns,
            basis,
        })
    }
}

/// A minimum-jerk demonstration from `x0` to `goal` (same length) over `duration_s`, with
/// `samples` evenly spaced samples: x(t) = x₀ + (g − x₀)(10 s³ − 15 s⁴ + 6 s⁵), s = t/T. A
/// synthetic motion for tests and benchmarks.
pub fn minimum_jerk_demo(x0: &[f64], goal: &[f64], duration_s: f64, samples: usize) -> Demo {
    let d = x0.len().min(goal.len());
    let n = samples.max(2);
    let mut x = Table::new(d);
    let mut t = Vec::with_capacity(n);
    let mut r = vec![0.0; d];
    for i in 0..n {
        let s = i as f64 / (n - 1) as f64;
        let shape = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        for j in 0..d {
            r[j] = x0[j] + (goal[j] - x0[j]) * shape;
        }
        t.push(s * duration_s);
        x.push(&r);
    }
    Demo { t, x, v: None }
}

#[cfg(test)]
mod tests;
