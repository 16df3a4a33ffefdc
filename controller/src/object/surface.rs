//! Learned support surfaces: where the ball rolls instead of flying (the slope scene).
//!
//! The flight model ẍ = f_b(ẋ) (Eq. 10) knows nothing of the position, so a ball rolling
//! down a slope is predicted to fall through it, and its fall off the edge is seen only
//! when it happens: 0.1–0.2 s before it crosses the arm's workspace, too late to reach.
//! A [`Surface`] is learned from recordings of the scene, with nothing told about it:
//!
//! 1. **Support.** Every recording is smoothed as for the flight model
//!    ([`super::smoother`]); a smoothed sample is *supported* when its acceleration differs
//!    from the flight model's at its velocity by more than
//!    [`SurfaceConfig::support_accel_m_s2`] (a rolling ball on a 20° slope accelerates at
//!    about 2.4 m/s², a flying one at about g).
//! 2. **Plane.** The supported positions' principal axes give the plane of the ball's
//!    centre (the normal is the axis of least spread, turned to point up); it is refitted
//!    three times to the supported samples within [`SurfaceConfig::tolerance_m`] of it.
//!    Downhill is gravity projected on the plane.
//! 3. **Edge.** Where a recording leaves the plane, the flight model is fitted to its first
//!    0.1 s of free flight ([`super::fit_state`]) and integrated back to the moment the
//!    ball's velocity was parallel to the plane (it leaves the edge tangentially); the
//!    downhill coordinate there is that recording's edge, and the surface's edge is their
//!    median. The plane's other bounds are those of the supported samples on it.
//! 4. **Rolling dynamics.** ẍ = f_r(ẋ) is learned from the supported samples on the plane
//!    (more than [`SurfaceConfig::edge_margin_m`] before the edge) with the same GMM/GMR
//!    estimator and effective-sample BIC as the flight model ([`super::BallModel`]). Knocks
//!    against obstacles are left out: samples whose acceleration is more than
//!    [`SurfaceConfig::support_accel_m_s2`] from the median one (on the slope scene's six
//!    recordings, a mixture fitted with them spent a component of weight 0.17 on a
//!    5.8 m/s² deceleration, which GMR then mixed into every slow roll).
//!
//! [`SurfaceBall`] joins the flight model and the surfaces. A prediction that starts with
//! the ball's centre on a surface's plane (within the tolerance, inside its bounds, not
//! moving off it faster than [`SurfaceConfig::max_normal_speed_m_s`]) starts from the state
//! projected onto it and accelerates by f_r projected on the plane until the ball leaves
//! the surface, then by f_b; one that starts in the air is the flight model's, unchanged
//! (landing is not predicted). So the prediction of a ball still rolling includes its roll
//! to the edge and its fall from there, and a throw that passes where a slope would be is
//! predicted as before. Obstacles on the surface are not learned (they move between episodes);
//! the catcher re-plans when one deflects the ball.
//!
//! File (JSON, [`SurfaceFile`]):
//! ```json
//! { "format_version": 1, "kind": "ball_surfaces",
//!   "surfaces": [{ "normal": [3], "offset_m": 0.22, "downhill": [3],
//!                  "downhill_m": [lo, edge], "across_m": [lo, hi], "tolerance_m": 0.02,
//!                  "max_normal_speed_m_s": 0.4, "roll": { a ball model file } }],
//!   "training": {...} }
//! ```
//! Loading checks the version, the kind, unit and orthogonal directions, ordered finite
//! bounds, positive tolerances and every rolling model as a ball model file, and names the
//! field that fails.

use catchds_robot::stats::mad;
use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::model::BallFile;
use super::smoother::{self, Smoothed};
use super::{
    BallDynamics, BallError, BallEstimate, BallFilter, BallModel, BallModelConfig, GRAVITY_M_S2, Observation,
    PathPoint, Throws,
};
use crate::learning::Table;
use crate::model::{FORMAT_VERSION, ModelError};

/// Value of the `kind` field of surface files.
pub const KIND_SURFACES: &str = "ball_surfaces";

/// Free-flight observations fitted to find where a recording left the plane.
const EDGE_FIT_OBSERVATIONS: usize = 10;

/// How [`Surfaces`] are learned (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SurfaceConfig {
    /// A smoothed sample is supported when its acceleration differs from the flight
    /// model's by more than this \[m/s²\] (default: `3.0`).
    pub support_accel_m_s2: f64,
    /// Largest distance of the ball's centre from the plane that is still on it \[m\]
    /// (default: `0.02`: about 7σ of the tracker's 3 mm noise).
    pub tolerance_m: f64,
    /// A ball moving off the plane (along its normal) faster than this has left it \[m/s\]
    /// (default: `0.4`).
    pub max_normal_speed_m_s: f64,
    /// Samples this close to the edge are left out of the rolling fit: the smoother blurs
    /// the roll into the fall there \[m\] (default: `0.05`).
    pub edge_margin_m: f64,
    /// The rolling model's mixture and smoother (default: [`BallModelConfig::default`]).
    pub roll: BallModelConfig,
}

impl Default for SurfaceConfig {
    fn default() -> Self {
        Self {
            support_accel_m_s2: 3.0,
            tolerance_m: 0.02,
            max_normal_speed_m_s: 0.4,
            edge_margin_m: 0.05,
            roll: BallModelConfig::default(),
        }
    }
}

impl SurfaceConfig {
    fn validate(&self) -> Result<(), BallError> {
        for (name, value) in [
            ("SurfaceConfig.support_accel_m_s2", self.support_accel_m_s2),
            ("SurfaceConfig.tolerance_m", self.tolerance_m),
            ("SurfaceConfig.max_normal_speed_m_s", self.max_normal_speed_m_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(BallError::InvalidParam {
                    name,
                    value,
                    reason: "must be a positive finite number",
                });
            }
        }
        if !(self.edge_margin_m.is_finite() && self.edge_margin_m >= 0.0) {
            return Err(BallError::InvalidParam {
                name: "SurfaceConfig.edge_margin_m",
                value: self.edge_margin_m,
                reason: "must be a finite number ≥ 0",
            });
        }
        Ok(())
    }
}

/// What training saw and found (stored in the file, informative).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceTrainReport {
    /// Recordings used.
    pub throws: usize,
    /// Smoothed samples whose acceleration was not the flight model's.
    pub supported_samples: usize,
    /// Supported samples on the fitted plane, away from the edge: the rolling model's rows.
    pub rolling_samples: usize,
    /// Samples on the plane left out as knocks against obstacles or rails: their
    /// acceleration is more than [`SurfaceConfig::support_accel_m_s2`] from the median.
    pub knock_samples: usize,
    /// RMS distance of the supported samples on the plane from it \[m\].
    pub plane_rms_m: f64,
    /// Inclination of the plane \[deg\].
    pub angle_deg: f64,
    /// Recordings whose departure from the edge was measured.
    pub edge_estimates: usize,
    /// Median absolute deviation of those edge estimates \[m\].
    pub edge_mad_m: f64,
}

/// A plane the ball rolls on, its bounds and the rolling dynamics (see the module docs).
#[derive(Debug, Clone)]
pub struct Surface {
    normal: Vector3<f64>,
    offset_m: f64,
    downhill: Vector3<f64>,
    across: Vector3<f64>,
    downhill_m: [f64; 2],
    across_m: [f64; 2],
    tolerance_m: f64,
    max_normal_speed_m_s: f64,
    roll: BallModel,
}

impl Surface {
    /// Unit normal of the plane, pointing away from the support.
    pub fn normal(&self) -> Vector3<f64> {
        self.normal
    }
    /// n·x of the ball's centre while it rolls \[m\].
    pub fn offset_m(&self) -> f64 {
        self.offset_m
    }
    /// Unit downhill direction in the plane.
    pub fn downhill(&self) -> Vector3<f64> {
        self.downhill
    }
    /// Range of the downhill coordinate (downhill · x) on the plane \[m\]; the upper end is
    /// the edge the ball falls from.
    pub fn downhill_m(&self) -> [f64; 2] {
        self.downhill_m
    }
    /// Range of the across coordinate ((normal × downhill) · x) \[m\].
    pub fn across_m(&self) -> [f64; 2] {
        self.across_m
    }
    /// Inclination of the plane \[deg\].
    pub fn angle_deg(&self) -> f64 {
        self.normal
            .dot(&(-GRAVITY_M_S2).normalize())
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees()
    }
    /// The rolling dynamics ẍ = f_r(ẋ) (before projection on the plane).
    pub fn roll(&self) -> &BallModel {
        &self.roll
    }
    /// Signed distance of `position_m` from the plane of the ball's centre \[m\].
    pub fn height_m(&self, position_m: &Vector3<f64>) -> f64 {
        self.normal.dot(position_m) - self.offset_m
    }

    /// Whether a ball at `position_m` moving at `velocity_m_s` rolls on this surface.
    #[inline]
    pub fn supports(&self, position_m: &Vector3<f64>, velocity_m_s: &Vector3<f64>) -> bool {
        let tol = self.tolerance_m;
        let u = self.downhill.dot(position_m);
        let w = self.across.dot(position_m);
        self.height_m(position_m).abs() <= tol
            && self.normal.dot(velocity_m_s).abs() <= self.max_normal_speed_m_s
            && u >= self.downhill_m[0] - tol
            && u <= self.downhill_m[1]
            && w >= self.across_m[0] - tol
            && w <= self.across_m[1] + tol
    }

    /// Whether `position_m` is within three tolerances of the plane, inside its bounds.
    fn near(&self, position_m: &Vector3<f64>) -> bool {
        let tol = self.tolerance_m;
        let u = self.downhill.dot(position_m);
        let w = self.across.dot(position_m);
        self.height_m(position_m).abs() <= 3.0 * tol
            && u >= self.downhill_m[0] - tol
            && u <= self.downhill_m[1]
            && w >= self.across_m[0] - tol
            && w <= self.across_m[1] + tol
    }

    /// The rolling acceleration at `velocity_m_s`, in the plane.
    #[inline]
    fn rolling(&self, velocity_m_s: &Vector3<f64>) -> Vector3<f64> {
        let a = self.roll.acceleration(velocity_m_s);
        a - self.normal * self.normal.dot(&a)
    }

    /// `s` moved onto the plane, its velocity made parallel to it.
    fn project(&self, s: &PathPoint) -> PathPoint {
        PathPoint {
            t_s: s.t_s,
            position_m: s.position_m - self.normal * self.height_m(&s.position_m),
            velocity_m_s: s.velocity_m_s - self.normal * self.normal.dot(&s.velocity_m_s),
        }
    }

    fn to_file(&self) -> SurfaceEntry {
        SurfaceEntry {
            normal: self.normal.into(),
            offset_m: self.offset_m,
            downhill: self.downhill.into(),
            downhill_m: self.downhill_m,
            across_m: self.across_m,
            tolerance_m: self.tolerance_m,
            max_normal_speed_m_s: self.max_normal_speed_m_s,
            roll: self.roll.to_file(),
        }
    }
}

/// The learned surfaces of a scene (possibly none: the ball only flies).
#[derive(Debug, Clone, Default)]
pub struct Surfaces {
    surfaces: Vec<Surface>,
    report: Option<SurfaceTrainReport>,
}

impl Surfaces {
    /// No surfaces.
    pub fn none() -> Self {
        Self::default()
    }
    /// The surfaces.
    pub fn as_slice(&self) -> &[Surface] {
        &self.surfaces
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.surfaces.is_empty()
    }
    /// What training found, if these were trained (or loaded with a report).
    pub fn report(&self) -> Option<&SurfaceTrainReport> {
        self.report.as_ref()
    }

    /// Learns the one surface the recordings `throws` roll on, given the flight model
    /// `flight` (see the module docs). Errors when no recording shows a supported ball.
    pub fn fit(throws: &Throws, flight: &BallModel, cfg: &SurfaceConfig) -> Result<Self, BallError> {
        cfg.validate()?;
        let sm = smoother::smooth(throws, &cfg.roll.smoother)?;
        let deviates = |s: &Smoothed| {
            (s.acceleration_m_s2 - flight.acceleration(&s.velocity_m_s)).norm() > cfg.support_accel_m_s2
        };
        let supported: Vec<&Smoothed> = sm.interior().filter(|s| deviates(s)).collect();
        if supported.len() < 30 {
            return Err(BallError::NotEnoughData {
                what: format!(
                    "{} smoothed samples in {} recordings accelerate unlike free flight (by more than {} m/s²); record a scene where the ball rolls, e.g. `catchds record throws --scenario slope`",
                    supported.len(),
                    throws.len(),
                    cfg.support_accel_m_s2
                ),
            });
        }
        // The plane: principal axes, refitted to the samples on it.
        let (mut normal, mut offset) = plane(supported.iter().map(|s| s.position_m))?;
        for _ in 0..3 {
            let on = supported
                .iter()
                .map(|s| s.position_m)
                .filter(|p| (normal.dot(p) - offset).abs() <= cfg.tolerance_m);
            (normal, offset) = plane(on)?;
        }
        let up = -GRAVITY_M_S2.normalize();
        if normal.dot(&up) < 0.0 {
            (normal, offset) = (-normal, -offset);
        }
        let on_plane = |s: &Smoothed| {
            (normal.dot(&s.position_m) - offset).abs() <= cfg.tolerance_m
                && normal.dot(&s.velocity_m_s).abs() <= cfg.max_normal_speed_m_s
        };
        let rolling: Vec<&Smoothed> = supported.iter().copied().filter(|s| on_plane(s)).collect();
        let g_plane = GRAVITY_M_S2 - normal * normal.dot(&GRAVITY_M_S2);
        let downhill = if g_plane.norm() > 1e-3 * GRAVITY_M_S2.norm() {
            g_plane.normalize()
        } else {
            // A level plane: "downhill" is the way the ball rolled.
            let v: Vector3<f64> = rolling.iter().map(|s| s.velocity_m_s).sum();
            let v = v - normal * normal.dot(&v);
            if v.norm() < 1e-9 {
                return Err(BallError::NotEnoughData {
                    what: "the ball rests on a level surface: no direction it rolls off".into(),
                });
            }
            v.normalize()
        };
        let across = normal.cross(&downhill);
        let range = |f: &dyn Fn(&Smoothed) -> f64| {
            rolling
                .iter()
                .map(|s| f(s))
                .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], x| {
                    [lo.min(x), hi.max(x)]
                })
        };
        let mut downhill_m = range(&|s| downhill.dot(&s.position_m));
        let across_m = range(&|s| across.dot(&s.position_m));
        // The edge, from where each recording left the plane.
        let mut edges: Vec<f64> = throws
            .throws
            .iter()
            .filter_map(|th| departure(th, flight, &normal, offset, &downhill, cfg))
            .collect();
        edges.sort_by(f64::total_cmp);
        let (edge_estimates, edge_mad_m) = (edges.len(), mad(&edges));
        if let Some(&edge) = edges.get(edges.len() / 2) {
            downhill_m[1] = edge;
        }
        let near_edge = |s: &Smoothed| downhill.dot(&s.position_m) >= downhill_m[1] - cfg.edge_margin_m;
        let candidates: Vec<&Smoothed> = rolling.iter().copied().filter(|s| !near_edge(s)).collect();
        // Knocks against obstacles and rails are not rolling: rows whose acceleration is
        // far from the median roll are left out.
        let median = median_acceleration(&candidates);
        let rows: Vec<&Smoothed> = candidates
            .iter()
            .copied()
            .filter(|s| (s.acceleration_m_s2 - median).norm() <= cfg.support_accel_m_s2)
            .collect();
        let mut table = Table::new(6);
        let mut leverage = 0.0;
        let mut h2 = 0.0;
        for s in &rows {
            let (v, a) = (s.velocity_m_s, s.acceleration_m_s2);
            table.push(&[v.x, v.y, v.z, a.x, a.y, a.z]);
            leverage += s.leverage;
            h2 += (normal.dot(&s.position_m) - offset).powi(2);
        }
        if table.n() < 30 {
            return Err(BallError::NotEnoughData {
                what: format!(
                    "{} rolling samples on the fitted plane, at least 30 needed; record more or longer rolls",
                    table.n()
                ),
            });
        }
        let overlap = (table.n() as f64 / leverage.max(1e-9)).max(1.0);
        let roll = BallModel::fit_rows(&table, overlap, &cfg.roll)?;
        let surface = Surface {
            normal,
            offset_m: offset,
            downhill,
            across,
            downhill_m,
            across_m,
            tolerance_m: cfg.tolerance_m,
            max_normal_speed_m_s: cfg.max_normal_speed_m_s,
            roll,
        };
        let report = SurfaceTrainReport {
            throws: throws.len(),
            supported_samples: supported.len(),
            rolling_samples: table.n(),
            knock_samples: candidates.len() - rows.len(),
            plane_rms_m: (h2 / rows.len() as f64).sqrt(),
            angle_deg: surface.angle_deg(),
            edge_estimates,
            edge_mad_m,
        };
        Ok(Self {
            surfaces: vec![surface],
            report: Some(report),
        })
    }

    /// The file form.
    pub fn to_file(&self) -> SurfaceFile {
        SurfaceFile {
            format_version: FORMAT_VERSION,
            kind: KIND_SURFACES.to_string(),
            surfaces: self.surfaces.iter().map(Surface::to_file).collect(),
            training: self.report.clone(),
        }
    }
    /// JSON text of the file form.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.to_file()).expect("a SurfaceFile always serialises")
    }
    /// Writes the surfaces to `path` as JSON.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        crate::model::write_text(path, &self.to_json())
    }
    /// Parses and checks surfaces from JSON text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ModelError> {
        crate::model::from_json::<SurfaceFile>(text, origin, KIND_SURFACES)?.into_surfaces(origin)
    }
    /// Reads, checks and builds surfaces from `path`.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        Self::parse(&crate::model::read_text(path)?, &path.display().to_string())
    }
}

/// Least-squares plane through `points`: (unit normal, n·x).
fn plane(points: impl Iterator<Item = Vector3<f64>>) -> Result<(Vector3<f64>, f64), BallError> {
    let pts: Vec<Vector3<f64>> = points.collect();
    if pts.len() < 3 {
        return Err(BallError::NotEnoughData {
            what: format!(
                "{} supported samples near the plane, at least 3 needed",
                pts.len()
            ),
        });
    }
    let c = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let cov = pts
        .iter()
        .fold(Matrix3::zeros(), |m, p| m + (p - c) * (p - c).transpose());
    let eig = cov.symmetric_eigen();
    let i = eig.eigenvalues.imin();
    let n = eig.eigenvectors.column(i).into_owned();
    Ok((n, n.dot(&c)))
}

/// Component-wise median of the samples' accelerations (zero for none).
fn median_acceleration(samples: &[&Smoothed]) -> Vector3<f64> {
    let mut m = Vector3::zeros();
    if samples.is_empty() {
        return m;
    }
    for c in 0..3 {
        let mut x: Vec<f64> = samples.iter().map(|s| s.acceleration_m_s2[c]).collect();
        x.sort_by(f64::total_cmp);
        m[c] = catchds_robot::stats::median(&x);
    }
    m
}

/// The downhill coordinate where recording `th` left the plane, if it did: the flight model
/// fitted to its first free-flight observations and integrated back to where its velocity
/// was parallel to the plane.
fn departure(
    th: &super::Throw,
    flight: &BallModel,
    normal: &Vector3<f64>,
    offset: f64,
    downhill: &Vector3<f64>,
    cfg: &SurfaceConfig,
) -> Option<f64> {
    let h = |i: usize| normal.dot(&th.position_m[i]) - offset;
    // The last observation on the plane, and the first clearly off it after that.
    let last_on = (0..th.len())
        .rev()
        .find(|&i| h(i).abs() <= 0.5 * cfg.tolerance_m)?;
    let first_off = (last_on + 1..th.len()).find(|&i| h(i) < -cfg.tolerance_m)?;
    let end = (first_off + EDGE_FIT_OBSERVATIONS).min(th.len());
    if end - first_off < EDGE_FIT_OBSERVATIONS / 2 {
        return None;
    }
    let obs: Vec<Observation> = (first_off..end).map(|i| th.observation(i)).collect();
    let fit = super::fit_state(&obs, flight, 3)?;
    // Back in 2 ms steps while the ball is still moving down off the plane.
    let mut s = fit.state;
    for _ in 0..200 {
        if normal.dot(&s.velocity_m_s) >= 0.0 {
            return Some(downhill.dot(&s.position_m));
        }
        s = flight.propagate(&s, s.t_s - 0.002);
    }
    None
}

/// A flight model joined with the surfaces the ball can roll on (see the module docs).
#[derive(Debug, Clone)]
pub struct SurfaceBall {
    flight: BallModel,
    surfaces: Surfaces,
}

impl SurfaceBall {
    /// The flight model `flight` with `surfaces` (which may be [`Surfaces::none`]).
    pub fn new(flight: BallModel, surfaces: Surfaces) -> Self {
        Self { flight, surfaces }
    }
    /// The flight model.
    pub fn flight(&self) -> &BallModel {
        &self.flight
    }
    /// The surfaces.
    pub fn surfaces(&self) -> &Surfaces {
        &self.surfaces
    }
    /// The surface a ball at `position_m` moving at `velocity_m_s` rolls on, if any.
    #[inline]
    pub fn supporting(&self, position_m: &Vector3<f64>, velocity_m_s: &Vector3<f64>) -> Option<&Surface> {
        self.surfaces
            .surfaces
            .iter()
            .find(|s| s.supports(position_m, velocity_m_s))
    }
}

impl SurfaceBall {
    /// Whether `position_m` is near one of the surfaces (within three tolerances of its
    /// plane, inside its bounds).
    pub fn near_surface(&self, position_m: &Vector3<f64>) -> bool {
        self.surfaces.surfaces.iter().any(|s| s.near(position_m))
    }

    /// The filter's estimate at `now_s`, and whether the ball rolls on a surface. The ball
    /// is fitted as flying; if that estimate is near a surface (within three tolerances of
    /// its plane: a flight fit of a rolling ball bends off it) it is fitted as rolling too,
    /// and it rolls only if that fit explains its observations better and still lies on
    /// the surface: a throw crossing the plane where a slope would be flies on. Predict a rolling ball with [`BallDynamics::predict_into`]
    /// of `self`, a flying one with that of [`SurfaceBall::flight`].
    pub fn estimate(&self, filter: &BallFilter, now_s: f64) -> Option<(BallEstimate, bool)> {
        let flown = filter.estimate(now_s, &self.flight)?;
        let p = flown.state.position_m;
        if !self.surfaces.surfaces.iter().any(|s| s.near(&p)) {
            return Some((flown, false));
        }
        match filter.estimate(now_s, self) {
            Some(rolled)
                if rolled.residual_rms_m < flown.residual_rms_m
                    && self
                        .supporting(&rolled.state.position_m, &rolled.state.velocity_m_s)
                        .is_some() =>
            {
                Some((rolled, true))
            }
            _ => Some((flown, false)),
        }
    }

    /// The mode a ball in state `s` is in, and the state it starts from: projected onto
    /// the surface it rolls on, as it is.
    fn start_mode(&self, s: &PathPoint) -> (Option<&Surface>, PathPoint) {
        match self.supporting(&s.position_m, &s.velocity_m_s) {
            Some(surf) => (Some(surf), surf.project(s)),
            None => (None, *s),
        }
    }

    /// One RK4 step of `h` in `mode`; a rolling ball that has left its surface flies on
    /// (a flying ball never lands: the flight model's prediction is kept as it was).
    #[inline]
    fn step<'a>(&'a self, mode: &mut Option<&'a Surface>, s: &PathPoint, h: f64) -> PathPoint {
        if let Some(surf) = *mode {
            if surf.supports(&s.position_m, &s.velocity_m_s) {
                return super::rk4_step(&Rolling(surf), s, h);
            }
            *mode = None;
        }
        super::rk4_step(&self.flight, s, h)
    }
}

/// A surface's rolling dynamics as [`BallDynamics`].
struct Rolling<'a>(&'a Surface);

impl BallDynamics for Rolling<'_> {
    #[inline]
    fn acceleration(&self, velocity_m_s: &Vector3<f64>) -> Vector3<f64> {
        self.0.rolling(velocity_m_s)
    }
}

/// The mode of a step is the one at its start: a ball on a surface rolls (until it leaves
/// the surface's bounds or plane, then it flies), a ball in the air flies. The surfaces
/// change only the predictions of balls that are on them.
impl BallDynamics for SurfaceBall {
    #[inline]
    fn acceleration(&self, velocity_m_s: &Vector3<f64>) -> Vector3<f64> {
        self.flight.acceleration(velocity_m_s)
    }

    #[inline]
    fn acceleration_at(&self, position_m: &Vector3<f64>, velocity_m_s: &Vector3<f64>) -> Vector3<f64> {
        match self.supporting(position_m, velocity_m_s) {
            Some(s) => s.rolling(velocity_m_s),
            None => self.flight.acceleration(velocity_m_s),
        }
    }

    fn predict_into(&self, start: &PathPoint, dt_s: f64, out: &mut [PathPoint]) -> Result<(), BallError> {
        super::check_start(start, dt_s)?;
        let (mut mode, start) = self.start_mode(start);
        let sub = super::substeps(dt_s);
        let h = dt_s / sub as f64;
        let mut s = start;
        for (i, o) in out.iter_mut().enumerate() {
            if i > 0 {
                for _ in 0..sub {
                    s = self.step(&mut mode, &s, h);
                }
                s.t_s = start.t_s + i as f64 * dt_s;
            }
            *o = s;
        }
        Ok(())
    }

    fn propagate(&self, start: &PathPoint, t_s: f64) -> PathPoint {
        let span = t_s - start.t_s;
        if span == 0.0 || !span.is_finite() {
            return *start;
        }
        let (mut mode, mut s) = self.start_mode(start);
        let n = super::substeps(span.abs());
        let h = span / n as f64;
        for _ in 0..n {
            s = self.step(&mut mode, &s, h);
        }
        s.t_s = t_s;
        s
    }
}

/// One surface in a [`SurfaceFile`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceEntry {
    /// Unit normal, pointing away from the support.
    pub normal: [f64; 3],
    /// n·x of the ball's centre while it rolls \[m\].
    pub offset_m: f64,
    /// Unit downhill direction, perpendicular to the normal.
    pub downhill: [f64; 3],
    /// Range of downhill · x on the plane; the upper end is the edge \[m\].
    pub downhill_m: [f64; 2],
    /// Range of (normal × downhill) · x \[m\].
    pub across_m: [f64; 2],
    /// Distance from the plane still on it \[m\].
    pub tolerance_m: f64,
    /// Normal speed above which the ball has left the plane \[m/s\].
    pub max_normal_speed_m_s: f64,
    /// The rolling dynamics, as a ball model file.
    pub roll: BallFile,
}

/// The JSON layout of a surface file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceFile {
    /// [`FORMAT_VERSION`].
    pub format_version: u32,
    /// [`KIND_SURFACES`].
    pub kind: String,
    /// The surfaces.
    pub surfaces: Vec<SurfaceEntry>,
    /// What training found (informative; not checked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training: Option<SurfaceTrainReport>,
}

impl SurfaceFile {
    /// Checks the file and builds the surfaces (see the module docs for what is checked).
    pub fn into_surfaces(self, path: &str) -> Result<Surfaces, ModelError> {
        let field = |field: String, reason: String| ModelError::Field {
            path: path.to_string(),
            field,
            reason,
        };
        crate::model::check_header(path, self.format_version, &self.kind, KIND_SURFACES)?;
        if self.surfaces.is_empty() {
            // Training never writes one: a scene it found no surface in is an error there.
            return Err(field(
                "surfaces".into(),
                "empty: a surfaces file holds at least one surface (delete the file where the ball only flies)".into(),
            ));
        }
        let mut surfaces = Vec::with_capacity(self.surfaces.len());
        for (i, e) in self.surfaces.into_iter().enumerate() {
            let at = |name: &str| format!("surfaces[{i}].{name}");
            let numbers = e
                .normal
                .iter()
                .chain(&e.downhill)
                .chain(&e.downhill_m)
                .chain(&e.across_m)
                .chain([&e.offset_m, &e.tolerance_m, &e.max_normal_speed_m_s]);
            if numbers.into_iter().any(|v| !v.is_finite()) {
                return Err(field(at("*"), "every number must be finite".into()));
            }
            let normal = Vector3::from(e.normal);
            let downhill = Vector3::from(e.downhill);
            for (name, v) in [("normal", &normal), ("downhill", &downhill)] {
                if (v.norm() - 1.0).abs() > 1e-6 {
                    return Err(field(at(name), format!("has length {}, expected 1", v.norm())));
                }
            }
            if normal.dot(&downhill).abs() > 1e-6 {
                return Err(field(at("downhill"), "is not perpendicular to the normal".into()));
            }
            for (name, r) in [("downhill_m", e.downhill_m), ("across_m", e.across_m)] {
                if r[0] >= r[1] {
                    return Err(field(at(name), format!("[{}, {}] is empty", r[0], r[1])));
                }
            }
            for (name, v) in [
                ("tolerance_m", e.tolerance_m),
                ("max_normal_speed_m_s", e.max_normal_speed_m_s),
            ] {
                if v <= 0.0 {
                    return Err(field(at(name), format!("{v} must be positive")));
                }
            }
            let roll = e.roll.into_model(&format!("{path}: surfaces[{i}].roll"))?;
            surfaces.push(Surface {
                normal,
                offset_m: e.offset_m,
                downhill,
                across: normal.cross(&downhill),
                downhill_m: e.downhill_m,
                across_m: e.across_m,
                tolerance_m: e.tolerance_m,
                max_normal_speed_m_s: e.max_normal_speed_m_s,
                roll,
            });
        }
        Ok(Surfaces {
            surfaces,
            report: self.training,
        })
    }
}

#[cfg(test)]
mod tests;
