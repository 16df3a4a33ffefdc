//! Model files: a learned DS as JSON (DESIGN.md, "Files").
//!
//! ```json
//! { "format_version": 1, "kind": "dynamical_system", "method": "seds", "dim": 2, "k": 6,
//!   "columns": ["x", "y"], "priors": [...], "means": [[...]], "covariances": [[[...]]],
//!   "attractor": [...], "training": {...} }
//! ```
//! `means` and `covariances` are those of the joint mixture over [ξ; ξ̇] (2·dim wide).
//! Loading checks the version, every shape, finiteness, priors, symmetric positive
//! definite covariances and, for `method = "seds"`, the stability certificate; a file that
//! fails any of them is refused with a message that names what is wrong. Only regular files
//! of at most [`MAX_MODEL_BYTES`] are read. A `gmr` file loads without a certificate, but
//! [`crate::timing::TimedDs`] keeps the certificate's verdict and
//! [`crate::catching::Catcher::new`] refuses to run an uncertified DS on an arm.

use std::path::Path;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::learning::Gmm;
use crate::learning::TrainReport;
use crate::learning::{Ds, Method, StabilityError};

/// Version of the model file layout.
pub const FORMAT_VERSION: u32 = 1;
/// Value of the `kind` field of DS files.
pub const KIND_DS: &str = "dynamical_system";
/// Contraction margin required of a `seds` file on load, relative to its largest rate.
pub const LOAD_MARGIN: f64 = 0.0;

/// Why a model file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Not JSON, or not the expected fields.
    #[error("{path}: not a catchds model file: {reason}")]
    Json {
        /// File.
        path: String,
        /// What the parser said (with line and column).
        reason: String,
    },
    /// Written by another layout version.
    #[error(
        "{path}: format_version {got}, this build reads {FORMAT_VERSION}; retrain it with `catchds train ds`, `train ball` or `train surfaces` (or delete it: `catchds demo` retrains missing models)"
    )]
    Version {
        /// File.
        path: String,
        /// Found.
        got: u32,
    },
    /// A field is inconsistent with the others or invalid.
    #[error("{path}: field `{field}`: {reason}")]
    Field {
        /// File.
        path: String,
        /// Field (with index, e.g. `covariances[2]`).
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// Not a regular file (a directory, a FIFO, a device such as `/dev/zero`): reading it
    /// could block or never end.
    #[error("{path}: not a regular file ({what}); give the path of a model file")]
    NotAFile {
        /// File.
        path: String,
        /// What it is instead.
        what: &'static str,
    },
    /// Larger than any model file catchds writes.
    #[error("{path}: {size} bytes, more than the {MAX_MODEL_BYTES}-byte limit of a model file (64 MiB)")]
    TooLarge {
        /// File.
        path: String,
        /// Its size, or how much was read before giving up \[bytes\].
        size: u64,
    },
    /// The DS in the file is not certified stable.
    #[error("{path}: not a stable DS: {source}; retrain it with `catchds train ds --method seds`")]
    Unstable {
        /// File.
        path: String,
        /// Which condition failed.
        #[source]
        source: StabilityError,
    },
}

/// The JSON layout of a DS file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DsFile {
    /// [`FORMAT_VERSION`].
    pub format_version: u32,
    /// [`KIND_DS`].
    pub kind: String,
    /// How it was learned.
    pub method: Method,
    /// State dimension.
    pub dim: usize,
    /// Components.
    pub k: usize,
    /// Names of the state dimensions.
    pub columns: Vec<String>,
    /// Mixture priors.
    pub priors: Vec<f64>,
    /// Joint means over [ξ; ξ̇], each 2·dim.
    pub means: Vec<Vec<f64>>,
    /// Joint covariances, each (2·dim)², row-major nested.
    pub covariances: Vec<Vec<Vec<f64>>>,
    /// Attractor ξ*.
    pub attractor: Vec<f64>,
    /// What training measured (informative; not checked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training: Option<TrainReport>,
}

impl DsFile {
    /// The file form of `ds`.
    pub fn from_ds(ds: &Ds, training: Option<TrainReport>) -> Self {
        let MixtureFields {
            priors,
            means,
            covariances,
        } = MixtureFields::of(&ds.gmm);
        Self {
            format_version: FORMAT_VERSION,
            kind: KIND_DS.to_string(),
            method: ds.method,
            dim: ds.dim(),
            k: ds.k(),
            columns: ds.columns.clone(),
            priors,
            means,
            covariances,
            attractor: ds.attractor.clone(),
            training,
        }
    }

    /// Checks the file and builds the DS (see the module docs for what is checked).
    pub fn into_ds(self, path: &str) -> Result<Ds, ModelError> {
        let field = |field: String, reason: String| ModelError::Field {
            path: path.to_string(),
            field,
            reason,
        };
        check_header(path, self.format_version, &self.kind, KIND_DS)?;
        let (d, k) = (self.dim, self.k);
        if d == 0 {
            return Err(field("dim".into(), "must be at least 1".into()));
        }
        if k == 0 {
            return Err(field("k".into(), "must be at least 1".into()));
        }
        if self.columns.len() != d {
            return Err(field(
                "columns".into(),
                format!("{} names for dim {d}", self.columns.len()),
            ));
        }
        if self.attractor.len() != d {
            return Err(field(
                "attractor".into(),
                format!("{} entries, expected dim = {d}", self.attractor.len()),
            ));
        }
        if let Some(j) = self.attractor.iter().position(|v| !v.is_finite()) {
            return Err(field(format!("attractor[{j}]"), "not finite".into()));
        }
        let width = 2 * d;
        let gmm = MixtureFields {
            priors: self.priors,
            means: self.means,
            covariances: self.covariances,
        }
        .into_gmm(path, k, width, &format!("2·dim = {width}"))?;
        let ds = Ds::new(self.method, gmm, self.attractor, self.columns)
            .map_err(|e| field("covariances".into(), e.to_string()))?;
        if ds.method == Method::Seds {
            ds.stability_certificate(LOAD_MARGIN)
                .map_err(|source| ModelError::Unstable {
                    path: path.to_string(),
                    source,
                })?;
        }
        Ok(ds)
    }
}

/// Writes `ds` (and what training measured) to `path` as JSON.
pub fn save_ds(ds: &Ds, training: Option<TrainReport>, path: &Path) -> Result<(), ModelError> {
    let file = DsFile::from_ds(ds, training);
    let text = serde_json::to_string_pretty(&file).map_err(|e| ModelError::Json {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    write_text(path, &text)
}

/// Parses and checks a DS from JSON text; `origin` names it in errors.
pub fn parse_ds(text: &str, origin: &str) -> Result<Ds, ModelError> {
    from_json::<DsFile>(text, origin, KIND_DS)?.into_ds(origin)
}

/// Reads, checks and builds a DS from `path`.
pub fn load_ds(path: &Path) -> Result<Ds, ModelError> {
    parse_ds(&read_text(path)?, &path.display().to_string())
}

/// Checks a model file's `format_version` and `kind` (`path` names it in errors).
pub(crate) fn check_header(
    path: &str,
    format_version: u32,
    kind: &str,
    expected: &str,
) -> Result<(), ModelError> {
    if format_version != FORMAT_VERSION {
        return Err(ModelError::Version {
            path: path.to_string(),
            got: format_version,
        });
    }
    if kind != expected {
        return Err(ModelError::Field {
            path: path.to_string(),
            field: "kind".into(),
            reason: format!("{kind:?}, expected {expected:?}"),
        });
    }
    Ok(())
}

/// The largest model file read: 64 MiB (the shipped models are under 100 kB).
pub const MAX_MODEL_BYTES: u64 = 64 << 20;

/// What a file that is not a regular file is.
fn file_type_name(t: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt as _;
    if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// Reads a model file's text: a regular file (checked before it is opened, so a FIFO
/// cannot block the reader) of at most [`MAX_MODEL_BYTES`].
pub(crate) fn read_text(path: &Path) -> Result<String, ModelError> {
    use std::io::Read as _;
    let name = || path.display().to_string();
    let io = |source| ModelError::Io { path: name(), source };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(ModelError::NotAFile {
            path: name(),
            what: file_type_name(meta.file_type()),
        });
    }
    if meta.len() > MAX_MODEL_BYTES {
        return Err(ModelError::TooLarge {
            path: name(),
            size: meta.len(),
        });
    }
    let file = std::fs::File::open(path).map_err(io)?;
    let mut text = String::new();
    // The size can change between the check and the read: read no more than the limit.
    file.take(MAX_MODEL_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(io)?;
    if text.len() as u64 > MAX_MODEL_BYTES {
        return Err(ModelError::TooLarge {
            path: name(),
            size: text.len() as u64,
        });
    }
    Ok(text)
}

/// A mixture as model files hold it: priors, means, and covariances as nested rows.
pub(crate) struct MixtureFields {
    pub(crate) priors: Vec<f64>,
    pub(crate) means: Vec<Vec<f64>>,
    pub(crate) covariances: Vec<Vec<Vec<f64>>>,
}

impl MixtureFields {
    /// The file form of `gmm`.
    pub(crate) fn of(gmm: &Gmm) -> Self {
        Self {
            priors: gmm.weights.clone(),
            means: gmm.means.iter().map(|m| m.iter().copied().collect()).collect(),
            covariances: gmm
                .covariances
                .iter()
                .map(|c| c.row_iter().map(|r| r.iter().copied().collect()).collect())
                .collect(),
        }
    }

    /// Checks the fields and builds the mixture: `k` priors, positive, finite and summing
    /// to 1; `k` means of `width` finite numbers; `k` symmetric positive definite
    /// `width`² covariances. Errors name the file `path` and give the width as `width_is`
    /// (e.g. `2·dim = 14`).
    pub(crate) fn into_gmm(
        self,
        path: &str,
        k: usize,
        width: usize,
        width_is: &str,
    ) -> Result<Gmm, ModelError> {
        let Self {
            priors,
            means,
            covariances,
        } = self;
        let field = |field: String, reason: String| ModelError::Field {
            path: path.to_string(),
            field,
            reason,
        };
        for (name, len) in [
            ("priors", priors.len()),
            ("means", means.len()),
            ("covariances", covariances.len()),
        ] {
            if len != k {
                return Err(field(name.into(), format!("{len} entries, expected k = {k}")));
            }
        }
        for (i, &p) in priors.iter().enumerate() {
            if !(p.is_finite() && p > 0.0) {
                return Err(field(
                    format!("priors[{i}]"),
                    format!("{p} must be positive and finite"),
                ));
            }
        }
        let total: f64 = priors.iter().sum();
        if (total - 1.0).abs() > 1e-6 {
            return Err(field("priors".into(), format!("sum to {total}, expected 1")));
        }
        let mut mus = Vec::with_capacity(k);
        let mut covs = Vec::with_capacity(k);
        for (c, (m, rows)) in means.iter().zip(covariances).enumerate() {
            if m.len() != width {
                return Err(field(
                    format!("means[{c}]"),
                    format!("{} entries, expected {width_is}", m.len()),
                ));
            }
            if let Some(j) = m.iter().position(|v| !v.is_finite()) {
                return Err(field(format!("means[{c}][{j}]"), "not finite".into()));
            }
            mus.push(DVector::from_column_slice(m));
            if rows.len() != width || rows.iter().any(|r| r.len() != width) {
                return Err(field(
                    format!("covariances[{c}]"),
                    format!("must be {width}×{width}"),
                ));
            }
            for (r, row) in rows.iter().enumerate() {
                if let Some(q) = row.iter().position(|v| !v.is_finite()) {
                    return Err(field(format!("covariances[{c}][{r}][{q}]"), "not finite".into()));
                }
            }
            let cov = DMatrix::from_fn(width, width, |r, q| rows[r][q]);
            let asym = (&cov - cov.transpose()).amax();
            if asym > 1e-9 * cov.amax().max(1.0) {
                return Err(field(
                    format!("covariances[{c}]"),
                    format!("not symmetric (max |C − Cᵀ| = {asym:e})"),
                ));
            }
            if nalgebra::Cholesky::new(cov.clone()).is_none() {
                return Err(field(format!("covariances[{c}]"), "not positive definite".into()));
            }
            covs.push(cov);
        }
        Ok(Gmm {
            weights: priors,
            means: mus,
            covariances: covs,
            report: Default::default(),
        })
    }
}

/// Writes a model file's text: into a temporary file beside `path`, then renamed over it,
/// so a process loading `path` meanwhile (a second `demo` training the same missing model)
/// reads the old file or the whole new one, never half of one.
pub(crate) fn write_text(path: &Path, text: &str) -> Result<(), ModelError> {
    let io = |source| ModelError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".tmp-{}", std::process::id()));
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(e)
    })
}

/// Parses a model file's JSON text into its file form; `origin` names it in errors.
pub(crate) fn from_json<T: serde::de::DeserializeOwned>(
    text: &str,
    origin: &str,
    kind: &str,
) -> Result<T, ModelError> {
    let json = |e: serde_json::Error| ModelError::Json {
        path: origin.to_string(),
        reason: e.to_string(),
    };
    // The header first, so that a model of another kind (a ball model given as the DS)
    // is named as such rather than reported as missing the fields of this kind.
    let header: Header = serde_json::from_str(text).map_err(json)?;
    if let (Some(version), Some(got)) = (header.format_version, header.kind.as_deref()) {
        check_header(origin, version, got, kind)?;
    }
    serde_json::from_str(text).map_err(json)
}

/// The fields every model file starts with; the rest is left to the kind's own layout.
#[derive(Deserialize)]
struct Header {
    format_version: Option<u32>,
    kind: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learning::{Demo, Demos, Table};
    use crate::learning::{SedsParams, fit};

    fn demos() -> Demos {
        let mut ds = Vec::new();
        for s in [1.0, 1.3] {
            let mut t = Vec::new();
            let mut x = Table::new(2);
            for i in 0..200 {
                let ti = i as f64 * 0.01;
                t.push(ti);
                x.push(&[
                    s * 3.0 * (1.0 - ti / 2.0).powi(2),
                    s * (3.0 * ti).sin() * (1.0 - ti / 2.0),
                ]);
            }
            ds.push(Demo { t, x, v: None });
        }
        Demos {
            columns: vec!["x".into(), "y".into()],
            demos: ds,
        }
    }

    fn trained_text() -> (Ds, String) {
        let (ds, rep) = fit(&demos(), &SedsParams::default()).unwrap();
        let text = serde_json::to_string(&DsFile::from_ds(&ds, Some(rep))).unwrap();
        (ds, text)
    }

    #[test]
    fn save_load_gives_identical_predictions() {
        let (ds, text) = trained_text();
        let back = parse_ds(&text, "mem").unwrap();
        for x in [[0.5, 0.2], [3.0, -1.0], [10.0, 7.0]] {
            assert_eq!(ds.velocity(&x), back.velocity(&x));
        }
    }

    #[test]
    fn a_model_file_is_replaced_whole_and_no_temporary_file_is_left() {
        let dir = std::env::temp_dir().join(format!("catchds-write-text-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.json");
        write_text(&path, "{\"old\": 1}").unwrap();
        write_text(&path, "{\"new\": 2}").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"new\": 2}");
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["m.json"]);
        let err = write_text(&dir.join("missing").join("m.json"), "{}").unwrap_err();
        assert!(err.to_string().contains("missing"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn edit(text: &str, f: impl FnOnce(&mut serde_json::Value)) -> String {
        let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
        f(&mut v);
        v.to_string()
    }

    #[test]
    fn a_model_of_another_kind_is_named_by_its_kind_not_its_missing_fields() {
        let ball = r#"{"format_version": 1, "kind": "ball_dynamics", "k": 1, "vrmse": 0.1}"#;
        let err = parse_ds(ball, "m.json").unwrap_err().to_string();
        assert!(err.contains("m.json: field `kind`"), "{err}");
        assert!(
            err.contains("\"ball_dynamics\", expected \"dynamical_system\""),
            "{err}"
        );
        // Without a header, the layout's own error still names what is missing.
        let err = parse_ds(r#"{"k": 1}"#, "m.json").unwrap_err().to_string();
        assert!(err.contains("missing field"), "{err}");
    }

    #[test]
    fn corrupt_files_are_refused_with_the_reason() {
        let (_, text) = trained_text();
        let cases: Vec<(String, &str)> = vec![
            (text[..text.len() / 2].to_string(), "not a catchds model file"),
            (
                edit(&text, |v| v["format_version"] = 9.into()),
                "format_version 9",
            ),
            (edit(&text, |v| v["priors"][0] = (-0.1).into()), "priors[0]"),
            (
                edit(&text, |v| v["means"][1] = serde_json::json!([1.0])),
                "field `means[1]`: 1 entries, expected 2·dim = 4",
            ),
            (
                edit(&text, |v| v["covariances"][0][0][1] = 1e6.into()),
                "not symmetric",
            ),
            (
                edit(&text, |v| v["attractor"] = serde_json::json!([0.0])),
                "attractor",
            ),
            (edit(&text, |v| v["surprise"] = 1.into()), "unknown field"),
            (
                edit(&text, |v| {
                    // Negate the velocity block's coupling: A → −A, now expanding.
                    let d = 2;
                    for c in 0..v["k"].as_u64().unwrap() as usize {
                        for r in 0..d {
                            for q in 0..d {
                                let a = v["covariances"][c][r][d + q].as_f64().unwrap();
                                v["covariances"][c][r][d + q] = (-a).into();
                                v["covariances"][c][d + q][r] = (-a).into();
                            }
                            let m = v["means"][c][d + r].as_f64().unwrap();
                            v["means"][c][d + r] = (-m).into();
                        }
                    }
                }),
                "not a stable DS",
            ),
        ];
        for (bad, want) in cases {
            let e = parse_ds(&bad, "m.json").unwrap_err().to_string();
            assert!(e.contains(want), "expected {want:?} in {e:?}");
            assert!(e.starts_with("m.json"), "{e}");
        }
        // JSON has no NaN, but a file form built in code can: the entry is named.
        let mut file: DsFile = serde_json::from_str(&text).unwrap();
        file.covariances[1][2][3] = f64::NAN;
        let e = file.into_ds("m.json").unwrap_err().to_string();
        assert!(e.contains("field `covariances[1][2][3]`: not finite"), "{e}");
    }

    /// Every Aₖ of `ds` negated (velocity means and cross-covariances change sign), filed
    /// as a plain `gmr` model.
    fn negated_as_gmr(ds: &Ds) -> String {
        let mut f = DsFile::from_ds(ds, None);
        let d = f.dim;
        for m in &mut f.means {
            for v in &mut m[d..] {
                *v = -*v;
            }
        }
        for c in &mut f.covariances {
            for i in 0..2 * d {
                for j in 0..2 * d {
                    if (i < d) != (j < d) {
                        c[i][j] = -c[i][j];
                    }
                }
            }
        }
        f.method = Method::Gmr;
        serde_json::to_string(&f).unwrap()
    }

    #[test]
    fn an_unstable_ds_relabelled_gmr_loads_but_carries_no_certificate() {
        let (ds, _) = trained_text();
        let text = negated_as_gmr(&ds);
        let as_seds = text.replace("\"method\":\"gmr\"", "\"method\":\"seds\"");
        assert!(matches!(
            parse_ds(&as_seds, "m.json"),
            Err(ModelError::Unstable { .. })
        ));
        let back = parse_ds(&text, "m.json").expect("a gmr file is not judged on load");
        let timed = crate::timing::TimedDs::<2>::new(&back).unwrap();
        assert!(
            matches!(timed.certified(), Err(StabilityError::NotContracting { .. })),
            "{:?}",
            timed.certified()
        );
        assert!(crate::timing::TimedDs::<2>::new(&ds).unwrap().certified().is_ok());
    }

    #[test]
    fn files_that_are_not_regular_or_too_large_are_refused_before_reading() {
        let dir = std::env::temp_dir().join(format!("catchds-model-kinds-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert!(matches!(
            read_text(&dir),
            Err(ModelError::NotAFile {
                what: "a directory",
                ..
            })
        ));
        assert!(matches!(
            read_text(Path::new("/dev/zero")),
            Err(ModelError::NotAFile { what: "a device", .. })
        ));
        let big = dir.join("big.json");
        std::fs::File::create(&big)
            .unwrap()
            .set_len(MAX_MODEL_BYTES + 1)
            .unwrap();
        let e = read_text(&big).unwrap_err();
        assert!(
            matches!(e, ModelError::TooLarge { size, .. } if size == MAX_MODEL_BYTES + 1),
            "{e}"
        );
        assert!(e.to_string().contains("64 MiB"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
