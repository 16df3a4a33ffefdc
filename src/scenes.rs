//! Scenes by name or file: a built-in scene (`throw`, `slope`, `wire`) or a scenario TOML.

use std::path::Path;

use anyhow::Context as _;
use catchds_physics::scenario::Scenario;

/// Loads a scenario by built-in name or from a TOML file.
pub fn load(spec: &str) -> anyhow::Result<Scenario> {
    let path = Path::new(spec);
    if spec.ends_with(".toml") || path.exists() {
        Scenario::load(path).with_context(|| format!("loading scenario file {spec}"))
    } else {
        Scenario::builtin(spec).map_err(anyhow::Error::from)
    }
}
