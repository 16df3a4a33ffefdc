//! The catcher's models on disk: `ds.json` (the 7-D SEDS DS of ξ = [x; o; ρ]),
//! `ball.json` (the learned ball model, Eq. 10) and `surfaces.json` (the learned surfaces
//! the ball rolls on) in one directory (default `target/models`). Missing files are
//! trained from the shipped data (`data/catch_demos.csv`, `data/throws.csv`,
//! `data/slope_throws.csv`) with a progress spinner and written there; a corrupt file is
//! refused with the loader's message, never silently replaced.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context as _, bail};
use catchds_controller::catching::{Catcher, CatcherConfig, CatcherModels};
use catchds_controller::learning::Demos;
use catchds_controller::learning::{Components, SedsParams, fit};
use catchds_controller::model::{load_ds, save_ds};
use catchds_controller::object::{BallModel, BallModelConfig, SurfaceConfig, Surfaces, Throws};
use catchds_controller::timing::TimedDs;
use catchds_robot::Robot;

/// Default model directory.
pub const DEFAULT_DIR: &str = "target/models";
/// Shipped catching demonstrations (`catchds record demos --count 40 --seed 2010`).
pub const DEMOS: &str = "data/catch_demos.csv";
/// Shipped ball throws (`catchds record throws --scenario throw --count 6 --seed 2010`).
pub const THROWS: &str = "data/throws.csv";
/// Shipped rolls down the slope (`catchds record throws --scenario slope --count 6 --seed 2010`).
pub const ROLLS: &str = "data/slope_throws.csv";
/// Components of the catching DS.
pub const DS_K: usize = 6;
/// Fastest contraction of the catching DS \[1/s\]: keeps it non-stiff for the explicit
/// Euler steps of Δt' = 2 ms even at λ = 8 (h λ r = 0.32).
pub const MAX_RATE: f64 = 20.0;

fn spinner(msg: &str) -> indicatif::ProgressBar {
    let pb = crate::progress::show(indicatif::ProgressBar::new_spinner());
    pb.set_message(msg.to_string());
    pb.enable_steady_tick(Duration::from_millis(120));
    pb
}

/// Trains the catching DS from `demos` (relative to each demonstration's end, SEDS, K = 6,
/// contraction rate ≤ 20 /s as in `catchds repro`).
pub fn train_ds(demos: &Path) -> anyhow::Result<catchds_controller::learning::Ds> {
    let d = Demos::read_csv(demos).with_context(|| format!("reading {}", demos.display()))?;
    if d.dim() != 7 {
        bail!(
            "{} has {} state columns; the catching state ξ = [x; o; ρ] has 7",
            demos.display(),
            d.dim()
        );
    }
    let params = SedsParams {
        components: Components::Fixed(DS_K),
        seed: 0,
        max_rate: Some(MAX_RATE),
        ..SedsParams::default()
    };
    let (ds, _) = fit(&d.relative_to_end(), &params).context("learning the SEDS DS")?;
    Ok(ds)
}

/// For a relative `path` that is not there, why: the working directory it was looked for
/// in, and that catchds runs from the repository root (the shipped data's paths are
/// relative to it).
pub fn not_here(path: &Path) -> Option<String> {
    (path.is_relative() && !path.exists()).then(|| {
        let cwd = std::env::current_dir().map_or_else(|_| "?".to_string(), |d| d.display().to_string());
        format!("not under the working directory {cwd}: run catchds from the repository root")
    })
}

/// `rel`, one of the shipped data files, checked to be there, so that a binary run from
/// elsewhere gets told where to run it.
fn shipped(rel: &str) -> anyhow::Result<&Path> {
    let path = Path::new(rel);
    if let Some(why) = not_here(path) {
        bail!(
            "the shipped data file {rel} is {why}, or give --models a directory that already holds the trained models"
        );
    }
    if !path.is_file() {
        bail!("the shipped data file {rel} is not a file");
    }
    Ok(path)
}

/// Creates `dir` (before a trained model is written into it).
fn ensure_dir(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating the model directory {}", dir.display()))
}

/// Loads the models in `dir`, training and writing any that are missing, and refuses a DS
/// without a stability certificate unless `allow` says otherwise.
pub fn load_or_train(dir: &Path, allow: Uncertified) -> anyhow::Result<CatcherModels> {
    if dir.exists() && !dir.is_dir() {
        bail!(
            "--models {}: not a directory (give the directory that holds or will hold ds.json, ball.json and surfaces.json)",
            dir.display()
        );
    }
    let ds_path = dir.join("ds.json");
    let ds = if ds_path.exists() {
        load_ds(&ds_path).with_context(|| {
            format!(
                "refusing the DS model {} (delete it to retrain from {DEMOS})",
                ds_path.display()
            )
        })?
    } else {
        let demos = shipped(DEMOS)?;
        let pb = spinner(&format!(
            "training the catching DS from {DEMOS} (SEDS, K = {DS_K})"
        ));
        let ds = train_ds(demos)?;
        ensure_dir(dir)?;
        save_ds(&ds, None, &ds_path)?;
        pb.finish_with_message(format!("trained the catching DS → {}", ds_path.display()));
        ds
    };
    let ds = TimedDs::new(&ds).with_context(|| {
        format!(
            "refusing the DS model {}: the catcher needs the 7-D DS of ξ = [x; o; ρ] (delete it to retrain from {DEMOS})",
            ds_path.display()
        )
    })?;
    match (ds.certified(), allow) {
        (Ok(()), _) => {}
        (Err(why), Uncertified::Refused) => bail!(
            "refusing the DS model {}: it is not certified stable ({why}), whatever its `method` says; only a certified DS drives the arm (delete it to retrain from {DEMOS}, or pass --allow-uncertified for an experiment in simulation)",
            ds_path.display()
        ),
        (Err(why), Uncertified::Allowed) => tracing::warn!(
            "running the uncertified DS {} ({why}) because of --allow-uncertified: nothing keeps it from driving the arm away from the catch; for experiments in simulation only",
            ds_path.display()
        ),
    }
    let ball_path = dir.join("ball.json");
    let ball = if ball_path.exists() {
        BallModel::load(&ball_path).with_context(|| {
            format!(
                "refusing the ball model {} (delete it to retrain from {THROWS})",
                ball_path.display()
            )
        })?
    } else {
        let throws = Throws::load(shipped(THROWS)?)?;
        let pb = spinner(&format!("training the ball model from {THROWS}"));
        let model = BallModel::fit(&throws, &BallModelConfig::default())?;
        ensure_dir(dir)?;
        model.save(&ball_path)?;
        pb.finish_with_message(format!("trained the ball model → {}", ball_path.display()));
        model
    };
    let surfaces_path = dir.join("surfaces.json");
    let surfaces = if surfaces_path.exists() {
        Surfaces::load(&surfaces_path).with_context(|| {
            format!(
                "refusing the surface model {} (delete it to retrain from {ROLLS})",
                surfaces_path.display()
            )
        })?
    } else {
        let rolls = Throws::load(shipped(ROLLS)?)?;
        let pb = spinner(&format!("learning the slope's surface from {ROLLS}"));
        let surfaces = Surfaces::fit(&rolls, &ball, &SurfaceConfig::default())
            .with_context(|| format!("learning the surfaces of {ROLLS}"))?;
        ensure_dir(dir)?;
        surfaces.save(&surfaces_path)?;
        pb.finish_with_message(format!(
            "{} → {}",
            describe_surfaces(&surfaces),
            surfaces_path.display()
        ));
        surfaces
    };
    Ok(CatcherModels { ds, ball, surfaces })
}

/// Whether a DS without a stability certificate may run (`--allow-uncertified`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Uncertified {
    /// Refused (the default, and always on the real robot).
    Refused,
    /// Run, with a warning every run: experiments in simulation.
    Allowed,
}

/// The catcher for `models`: [`Catcher::new`], which refuses an uncertified DS, unless the
/// user allowed one.
pub fn catcher(
    robot: &Robot,
    models: CatcherModels,
    cfg: CatcherConfig,
    allow: Uncertified,
) -> anyhow::Result<Catcher> {
    Ok(match allow {
        Uncertified::Refused => Catcher::new(robot, models, cfg)?,
        Uncertified::Allowed => Catcher::new_uncertified(robot, models, cfg)?,
    })
}

/// The model directory: the flag, or the default.
pub fn dir(flag: &Option<PathBuf>) -> PathBuf {
    flag.clone().unwrap_or_else(|| PathBuf::from(DEFAULT_DIR))
}

/// One line on learned surfaces.
pub fn describe_surfaces(surfaces: &Surfaces) -> String {
    let mut out = String::new();
    for s in surfaces.as_slice() {
        let [lo, edge] = s.downhill_m();
        out += &format!(
            "surface: {:.1}° plane, {:.2} m long to its edge, rolling model K = {}",
            s.angle_deg(),
            edge - lo,
            s.roll().k()
        );
        if let Some(r) = surfaces.report() {
            out += &format!(
                " ({} rolling samples of {} recordings, plane RMS {:.1} mm, edge from {} departures ± {:.1} mm)",
                r.rolling_samples,
                r.throws,
                r.plane_rms_m * 1e3,
                r.edge_estimates,
                r.edge_mad_m * 1e3
            );
        }
    }
    out
}
