//! Loading the catcher's models from a directory (`ds.json`, the 7-D SEDS DS of
//! ξ = [x; o; ρ], `ball.json`, the learned ball model of Eq. 10, and `surfaces.json`, the
//! learned surfaces the ball rolls on, optional: none means the ball only flies). Only loading: training
//! missing models is the CLI's job (`catchds gym` calls its `load_or_train` and passes the
//! models in).

use std::path::{Path, PathBuf};

use catchds_controller::catching::CatcherModels;
use catchds_controller::model::load_ds;
use catchds_controller::object::{BallModel, Surfaces};
use catchds_controller::timing::TimedDs;

/// Why the models could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ModelsError {
    /// A file is missing.
    #[error("{path} is missing: run `catchds gym` once (it trains the models) or `catchds train`")]
    Missing {
        /// The file.
        path: PathBuf,
    },
    /// A file was refused by its loader.
    #[error("refusing {path}: {reason}")]
    Refused {
        /// The file.
        path: PathBuf,
        /// The loader's message.
        reason: String,
    },
}

/// Loads `dir/ds.json`, `dir/ball.json` and, if it is there, `dir/surfaces.json`.
pub fn load(dir: &Path) -> Result<CatcherModels, ModelsError> {
    let ds_path = dir.join("ds.json");
    let ball_path = dir.join("ball.json");
    for p in [&ds_path, &ball_path] {
        if !p.exists() {
            return Err(ModelsError::Missing { path: p.clone() });
        }
    }
    let refused = |path: &Path| {
        let path = path.to_path_buf();
        move |e: &dyn std::fmt::Display| ModelsError::Refused {
            path,
            reason: e.to_string(),
        }
    };
    let ds = load_ds(&ds_path).map_err(|e| refused(&ds_path)(&e))?;
    let ball = BallModel::load(&ball_path).map_err(|e| refused(&ball_path)(&e))?;
    let ds = TimedDs::new(&ds).map_err(|e| refused(&ds_path)(&e))?;
    let surfaces_path = dir.join("surfaces.json");
    let surfaces = if surfaces_path.exists() {
        Surfaces::load(&surfaces_path).map_err(|e| refused(&surfaces_path)(&e))?
    } else {
        Surfaces::none()
    };
    Ok(CatcherModels { ds, ball, surfaces })
}
