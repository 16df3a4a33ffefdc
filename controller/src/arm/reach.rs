//! The reachable workspace of the palm: where the catch point may
//! be. Kim, Gribovskaya & Billard (2010) choose the catch point where the predicted ball
//! path meets the arm's workspace, with the palm facing the ball; [`ReachModel::query`]
//! answers "can the palm be at p (facing o)?" with a signed margin, fast enough to test every
//! point of a predicted path at 50 Hz.
//!
//! # Model
//! Built once, deterministically from a seed ([`ReachConfig::seed`]): [`ReachConfig::samples`]
//! configurations drawn uniformly within the joint limits (blocked torso links at their
//! blocking values) are mapped through FK; their palm positions occupy a voxel grid
//! ([`ReachConfig::voxel_m`], 2 cm). An exact Euclidean distance transform of the occupancy
//! (Felzenszwalb & Huttenlocher 2012, three 1-D passes) gives a signed distance at every
//! voxel centre, positive inside the workspace, interpolated trilinearly at a query point:
//! that is the **margin** \[m\] (negative outside: how far the point is from reach). The
//! samples are kept, sorted by voxel, with their palm directions and joint values: a wanted
//! palm direction is checked against the sampled directions of the 27 voxels around the
//! point, giving the **direction gap** (angle to the closest sampled direction), and the
//! best sample's configuration is a good IK seed ([`ReachModel::seed`]).
//!
//! Accuracy is that of the grid and the sampling: the boundary is known to about half a
//! voxel (1 cm), and the direction gap overestimates the true one by the sampling density
//! (hence [`ReachConfig::direction_tolerance_rad`]). The model is a fast filter: confirm the
//! chosen catch point with [`crate::arm`].
//!
//! With the default 200,000 samples the build takes 60–110 ms in release (well within the 1 s
//! start-up budget; `catchds bench ik` reports it), so nothing is cached; a query takes
//! ~2 µs and allocates nothing. Measured on the 10,000 `bench ik` targets (FK of random
//! in-limit configurations, independent of the model's samples): 99.6% have margin ≥ 0 and
//! 99.6% are reachable with their own palm direction.
//!
//! ```
//! use catchds_robot::kinematics::ArmKinematics;
//! use catchds_controller::arm::{ReachConfig, ReachModel};
//! use catchds_robot::ArmVersion;
//! let kin = ArmKinematics::icub(ArmVersion::V2);
//! let model = ReachModel::build(&kin, &ReachConfig { samples: 20_000, ..Default::default() }).unwrap();
//! let pose = kin.fk(&kin.rest());
//! let r = model.query(&pose.position_m, Some(&pose.palm_direction()));
//! assert!(r.reachable && r.margin_m > 0.0);
//! let far = model.query(&nalgebra::vector![-1.5, 0.0, 0.0], None);
//! assert!(!far.reachable && far.margin_m < -0.5);
//! ```

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use catchds_robot::kinematics::{ArmKinematics, DOF, JointVector};
use catchds_robot::rng::Rng;

/// How to build a [`ReachModel`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReachConfig {
    /// Random configurations mapped through FK (default: `200_000`).
    pub samples: usize,
    /// Voxel edge \[m\] (default: `0.02`).
    pub voxel_m: f64,
    /// Seed of the sampling (default: `1`).
    pub seed: u64,
    /// A wanted palm direction within this angle of a sampled one counts as reachable
    /// \[rad\] (default: `0.35`, 20°).
    pub direction_tolerance_rad: f64,
}

impl Default for ReachConfig {
    fn default() -> Self {
        Self {
            samples: 200_000,
            voxel_m: 0.02,
            seed: 1,
            direction_tolerance_rad: 0.35,
        }
    }
}

/// Why a model could not be built.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ReachError {
    /// A bad setting.
    #[error("ReachConfig.{field} = {value}: {reason}")]
    Config {
        /// Field name.
        field: &'static str,
        /// Value found.
        value: f64,
        /// What is allowed.
        reason: &'static str,
    },
}

/// The answer to a query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    /// Margin ≥ 0 and, if a direction was asked, direction gap within the tolerance.
    pub reachable: bool,
    /// Signed distance to the workspace boundary \[m\]: positive inside.
    pub margin_m: f64,
    /// Angle between the wanted palm direction and the closest sampled one near the point
    /// \[rad\]; `None` if no direction was asked; π if no sample is near the point.
    pub direction_gap_rad: Option<f64>,
}

/// A voxel model of the palm's reachable positions and directions.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachModel {
    cfg: ReachConfig,
    /// Centre of voxel (0, 0, 0) \[m\].
    origin: Vector3<f64>,
    dims: [usize; 3],
    /// Signed distance at voxel centres \[m\].
    sdf: Vec<f32>,
    /// CSR index: samples of voxel c are `cell_start[c]..cell_start[c + 1]`.
    cell_start: Vec<u32>,
    dirs: Vec<[f32; 3]>,
    qs: Vec<[f32; DOF]>,
}

const PAD: usize = 2;
const FAR: f64 = 1e20;

impl ReachModel {
    /// Samples the workspace of `kin` and builds the model (deterministic in `cfg`).
    pub fn build(kin: &ArmKinematics, cfg: &ReachConfig) -> Result<Self, ReachError> {
        let bad = |field, value, reason| Err(ReachError::Config { field, value, reason });
        if !(cfg.voxel_m.is_finite() && cfg.voxel_m >= 1e-3) {
            return bad("voxel_m", cfg.voxel_m, "must be ≥ 0.001 m");
        }
        if cfg.samples < 1000 || cfg.samples > 20_000_000 {
            return bad("samples", cfg.samples as f64, "must be within 1,000..20,000,000");
        }
        if !(cfg.direction_tolerance_rad.is_finite() && cfg.direction_tolerance_rad >= 0.0) {
            return bad(
                "direction_tolerance_rad",
                cfg.direction_tolerance_rad,
                "must be ≥ 0",
            );
        }
        let h = cfg.voxel_m;
        let mut rng = Rng::new(cfg.seed);
        let mut pos = Vec::with_capacity(cfg.samples);
        let mut dirs_raw = Vec::with_capacity(cfg.samples);
        let mut qs_raw = Vec::with_capacity(cfg.samples);
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for _ in 0..cfg.samples {
            let q = kin.random_configuration(&mut rng);
            let pose = kin.fk(&q);
            lo = lo.inf(&pose.position_m);
            hi = hi.sup(&pose.position_m);
            pos.push(pose.position_m);
            let o = pose.palm_direction();
            dirs_raw.push([o.x as f32, o.y as f32, o.z as f32]);
            qs_raw.push(std::array::from_fn::<f32, DOF, _>(|i| q[i] as f32));
        }
        let origin = lo - Vector3::repeat(PAD as f64 * h);
        let dims: [usize; 3] = std::array::from_fn(|k| ((hi[k] - lo[k]) / h).floor() as usize + 1 + 2 * PAD);
        let cells = dims[0] * dims[1] * dims[2];
        let index = |p: &Vector3<f64>| -> usize {
            let c: [usize; 3] = std::array::from_fn(|k| {
                (((p[k] - origin[k]) / h).round().max(0.0) as usize).min(dims[k] - 1)
            });
            (c[2] * dims[1] + c[1]) * dims[0] + c[0]
        };

        // Counting sort of the samples by voxel (stable: keeps sampling order).
        let cell_of: Vec<usize> = pos.iter().map(index).collect();
        let mut cell_start = vec![0u32; cells + 1];
        for &c in &cell_of {
            cell_start[c + 1] += 1;
        }
        for c in 0..cells {
            cell_start[c + 1] += cell_start[c];
        }
        let mut fill: Vec<u32> = cell_start[..cells].to_vec();
        let mut dirs = vec![[0f32; 3]; cfg.samples];
        let mut qs = vec![[0f32; DOF]; cfg.samples];
        for (s, &c) in cell_of.iter().enumerate() {
            let at = fill[c] as usize;
            fill[c] += 1;
            dirs[at] = dirs_raw[s];
            qs[at] = qs_raw[s];
        }

        // Signed distance: inside = distance to the nearest empty voxel, outside = to the
        // nearest occupied one; both shifted by half a voxel so the zero level lies on the
        // faces between them.
        let occupied: Vec<bool> = (0..cells).map(|c| cell_start[c + 1] > cell_start[c]).collect();
        let d_out = distance_transform(&occupied, dims, true);
        let d_in = distance_transform(&occupied, dims, false);
        let sdf = (0..cells)
            .map(|c| {
                let v = if occupied[c] {
                    d_in[c].sqrt() * h - 0.5 * h
                } else {
                    -(d_out[c].sqrt() * h - 0.5 * h)
                };
                v as f32
            })
            .collect();
        Ok(Self {
            cfg: *cfg,
            origin,
            dims,
            sdf,
            cell_start,
            dirs,
            qs,
        })
    }

    /// The configuration used to build the model.
    pub fn config(&self) -> &ReachConfig {
        &self.cfg
    }

    /// Number of voxels in the grid and how many of them hold samples.
    pub fn voxels(&self) -> (usize, usize) {
        let cells = self.sdf.len();
        let occupied = (0..cells)
            .filter(|&c| self.cell_start[c + 1] > self.cell_start[c])
            .count();
        (cells, occupied)
    }

    /// Whether the palm can be at `p` \[m\] (root frame), facing `palm_direction` (unit) if
    /// given, and with what margin.
    pub fn query(&self, p: &Vector3<f64>, palm_direction: Option<&Vector3<f64>>) -> Reach {
        let margin_m = self.margin(p);
        let direction_gap_rad = palm_direction.map(|o| match self.best_sample(p, o) {
            Some((_, cos)) => cos.clamp(-1.0, 1.0).acos(),
            None => std::f64::consts::PI,
        });
        let dir_ok = direction_gap_rad.is_none_or(|g| g <= self.cfg.direction_tolerance_rad);
        Reach {
            reachable: margin_m >= 0.0 && dir_ok,
            margin_m,
            direction_gap_rad,
        }
    }

    /// The sampled configuration near `p` whose palm direction is closest to
    /// `palm_direction`: a warm start for IK. `None` if no sample lies near `p`.
    pub fn seed(&self, p: &Vector3<f64>, palm_direction: &Vector3<f64>) -> Option<JointVector> {
        self.best_sample(p, palm_direction)
            .map(|(s, _)| JointVector::from_fn(|i, _| f64::from(self.qs[s][i])))
    }

    /// Signed distance of `p` to the workspace boundary \[m\], positive inside.
    pub fn margin(&self, p: &Vector3<f64>) -> f64 {
        if !p.iter().all(|v| v.is_finite()) {
            return f64::NEG_INFINITY;
        }
        let h = self.cfg.voxel_m;
        // Continuous voxel coordinates, clamped into the grid.
        let mut u = [0.0; 3];
        let mut outside2 = 0.0;
        for k in 0..3 {
            let x = (p[k] - self.origin[k]) / h;
            let top = (self.dims[k] - 1) as f64;
            let c = x.clamp(0.0, top);
            outside2 += ((x - c) * h).powi(2);
            u[k] = c;
        }
        let i0: [usize; 3] = std::array::from_fn(|k| (u[k].floor() as usize).min(self.dims[k] - 2));
        let f: [f64; 3] = std::array::from_fn(|k| u[k] - i0[k] as f64);
        let mut v = 0.0;
        for corner in 0..8 {
            let mut w = 1.0;
            let mut idx = [0usize; 3];
            for k in 0..3 {
                let bit = (corner >> k) & 1;
                idx[k] = i0[k] + bit;
                w *= if bit == 1 { f[k] } else { 1.0 - f[k] };
            }
            v += w * f64::from(self.sdf[self.cell(idx)]);
        }
        v - outside2.sqrt()
    }

    /// The workspace's boundary as points \[m\]: the centres of the voxels inside
    /// (margin > 0) with a face neighbour outside, for drawing.
    pub fn boundary(&self) -> Vec<Vector3<f64>> {
        let d = self.dims;
        let mut out = Vec::new();
        for z in 1..d[2] - 1 {
            for y in 1..d[1] - 1 {
                for x in 1..d[0] - 1 {
                    let c = [x, y, z];
                    if self.sdf[self.cell(c)] <= 0.0 {
                        continue;
                    }
                    let outside = (0..3).any(|k| {
                        [c[k] - 1, c[k] + 1].into_iter().any(|v| {
                            let mut n = c;
                            n[k] = v;
                            self.sdf[self.cell(n)] <= 0.0
                        })
                    });
                    if outside {
                        out.push(self.origin + Vector3::new(x as f64, y as f64, z as f64) * self.cfg.voxel_m);
                    }
                }
            }
        }
        out
    }

    fn cell(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// Index and cosine of the sample, in the 27 voxels around `p`, whose direction is
    /// closest to `o`.
    fn best_sample(&self, p: &Vector3<f64>, o: &Vector3<f64>) -> Option<(usize, f64)> {
        let h = self.cfg.voxel_m;
        let mut c = [0i64; 3];
        for k in 0..3 {
            let x = ((p[k] - self.origin[k]) / h).round();
            if !x.is_finite() || x < -1.0 || x > self.dims[k] as f64 {
                return None;
            }
            c[k] = x as i64;
        }
        let (ox, oy, oz) = (o.x as f32, o.y as f32, o.z as f32);
        let mut best: Option<(usize, f32)> = None;
        for dz in -1..=1i64 {
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    let n = [c[0] + dx, c[1] + dy, c[2] + dz];
                    if (0..3).any(|k| n[k] < 0 || n[k] >= self.dims[k] as i64) {
                        continue;
                    }
                    let cell = self.cell(n.map(|v| v as usize));
                    let (a, b) = (self.cell_start[cell] as usize, self.cell_start[cell + 1] as usize);
                    for (s, d) in self.dirs[a..b].iter().enumerate() {
                        let cos = d[0] * ox + d[1] * oy + d[2] * oz;
                        if best.is_none_or(|(_, bc)| cos > bc) {
                            best = Some((a + s, cos));
                        }
                    }
                }
            }
        }
        best.map(|(s, cos)| (s, f64::from(cos)))
    }
}

/// Squared Euclidean distance (in voxels²) from every voxel to the nearest voxel whose
/// occupancy equals `to_occupied`.
fn distance_transform(occupied: &[bool], dims: [usize; 3], to_occupied: bool) -> Vec<f64> {
    let mut g: Vec<f64> = occupied
        .iter()
        .map(|&o| if o == to_occupied { 0.0 } else { FAR })
        .collect();
    let n_max = dims.iter().copied().max().unwrap_or(1);
    let mut f = vec![0.0; n_max];
    let mut d = vec![0.0; n_max];
    let mut v = vec![0usize; n_max];
    let mut z = vec![0.0; n_max + 1];
    let stride = [1, dims[0], dims[0] * dims[1]];
    for axis in 0..3 {
        let n = dims[axis];
        let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
        for i in 0..dims[a1] {
            for j in 0..dims[a2] {
                let base = i * stride[a1] + j * stride[a2];
                for t in 0..n {
                    f[t] = g[base + t * stride[axis]];
                }
                edt_1d(&f[..n], &mut d[..n], &mut v[..n], &mut z[..n + 1]);
                for t in 0..n {
                    g[base + t * stride[axis]] = d[t];
                }
            }
        }
    }
    g
}

/// 1-D squared distance transform of sampled function `f` (lower envelope of parabolas).
fn edt_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    if n > 1 {
        z[1] = f64::INFINITY;
    }
    for q in 1..n {
        let qf = q as f64;
        let mut s;
        loop {
            let vk = v[k] as f64;
            s = ((f[q] + qf * qf) - (f[v[k]] + vk * vk)) / (2.0 * qf - 2.0 * vk);
            if s <= z[k] && k > 0 {
                k -= 1;
            } else {
                break;
            }
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        if k + 1 < z.len() {
            z[k + 1] = f64::INFINITY;
        }
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate() {
        let qf = q as f64;
        while k + 1 < n && z[k + 1] < qf {
            k += 1;
        }
        let vk = v[k] as f64;
        *dq = (qf - vk) * (qf - vk) + f[v[k]];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use catchds_robot::ArmVersion;

    fn small(seed: u64) -> ReachModel {
        let kin = ArmKinematics::icub(ArmVersion::V2);
        ReachModel::build(
            &kin,
            &ReachConfig {
                samples: 50_000,
                seed,
                ..ReachConfig::default()
            },
        )
        .expect("valid config")
    }

    #[test]
    fn boundary_points_lie_on_the_boundary() {
        let m = small(7);
        let shell = m.boundary();
        let (_, occupied) = m.voxels();
        assert!(
            shell.len() > 100 && shell.len() < occupied,
            "{} of {occupied}",
            shell.len()
        );
        let h = m.cfg.voxel_m;
        for p in &shell {
            let margin = m.margin(p);
            assert!(margin > 0.0 && margin <= 1.5 * h, "margin {margin} at {p}");
        }
    }

    #[test]
    fn same_seed_same_model_other_seed_other_model() {
        let a = small(7);
        let b = small(7);
        let c = small(8);
        assert_eq!(a, b);
        assert_ne!(a.sdf, c.sdf);
        let p = Vector3::new(-0.25, 0.2, 0.0);
        let o = Vector3::new(-1.0, 0.0, 0.0);
        assert_eq!(a.query(&p, Some(&o)), b.query(&p, Some(&o)));
    }

    #[test]
    fn fk_points_are_inside_and_far_points_outside() {
        let m = small(1);
        let kin = ArmKinematics::icub(ArmVersion::V2);
        let mut rng = Rng::new(99); // other configurations than the model's
        let n = 2000;
        let (mut inside, mut with_dir, mut random_dir) = (0, 0, 0);
        for _ in 0..n {
            let pose = kin.fk(&kin.random_configuration(&mut rng));
            let r = m.query(&pose.position_m, Some(&pose.palm_direction()));
            inside += usize::from(r.margin_m >= 0.0);
            with_dir += usize::from(r.reachable);
            let o = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
            random_dir += usize::from(m.query(&pose.position_m, Some(&o)).reachable);
        }
        assert!(inside >= n * 97 / 100, "{inside}/{n}");
        assert!(with_dir >= n * 90 / 100, "{with_dir}/{n}");
        // The direction matters: arbitrary palm directions are reachable far less often.
        assert!(random_dir < with_dir * 9 / 10, "{random_dir} vs {with_dir}");

        // Far away: unreachable, margin ≈ minus the distance to the workspace.
        let far = m.query(&Vector3::new(-2.0, 0.0, 0.0), None);
        assert!(!far.reachable);
        assert!(far.margin_m < -1.3 && far.margin_m > -2.0, "{}", far.margin_m);
        // The root frame origin is inside the body, out of the right hand's reach.
        assert!(m.margin(&Vector3::zeros()) < 0.0);
        // The rest palm position is well inside.
        let rest = kin.fk(&kin.rest()).position_m;
        assert!(m.margin(&rest) > 0.02, "{}", m.margin(&rest));
    }

    #[test]
    fn seed_is_a_configuration_near_the_point() {
        let m = small(3);
        let kin = ArmKinematics::icub(ArmVersion::V2);
        let pose = kin.fk(&kin.rest());
        let q = m
            .seed(&pose.position_m, &pose.palm_direction())
            .expect("samples near rest");
        let p = kin.fk(&q);
        assert!((p.position_m - pose.position_m).norm() < 0.07);
        assert!(p.palm_direction().dot(&pose.palm_direction()) > 0.8);
        assert!(kin.is_admissible(&q, 1e-6));
        assert!(
            m.seed(&Vector3::new(5.0, 5.0, 5.0), &pose.palm_direction())
                .is_none()
        );
    }

    #[test]
    fn distance_transform_is_exact_on_a_small_grid() {
        let dims = [7, 5, 4];
        let mut occ = vec![false; 7 * 5 * 4];
        occ[(5 + 2) * 7 + 3] = true; // voxel (3, 2, 1): (z·5 + y)·7 + x
        let d = distance_transform(&occ, dims, true);
        for z in 0..4 {
            for y in 0..5 {
                for x in 0..7 {
                    let want = (x as f64 - 3.0).powi(2) + (y as f64 - 2.0).powi(2) + (z as f64 - 1.0).powi(2);
                    assert_eq!(d[(z * 5 + y) * 7 + x], want, "({x},{y},{z})");
                }
            }
        }
    }

    #[test]
    fn bad_config_is_rejected() {
        let kin = ArmKinematics::icub(ArmVersion::V2);
        let cfg = ReachConfig {
            voxel_m: 0.0,
            ..ReachConfig::default()
        };
        assert!(matches!(
            ReachModel::build(&kin, &cfg),
            Err(ReachError::Config { field: "voxel_m", .. })
        ));
    }
}
