//! Helpers shared by the tests that drive the `catchds` binary.

use std::path::PathBuf;
use std::process::Command;

/// The `catchds` binary, run from the workspace root with warnings-only logging.
pub fn catchds() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_catchds"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c.env("RUST_LOG", "warn");
    c
}

/// A fresh scratch directory under the system temp dir, unique to this process.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("catchds-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}
