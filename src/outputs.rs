//! Output paths, checked before the work that fills them: a run of many trials or a model
//! fit must not end in "cannot create" after it has done everything else.

use std::path::Path;

use anyhow::{Context as _, bail};

/// Creates the output directory `dir` (given with `flag`) and its parents.
pub fn dir(flag: &str, dir: &Path) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() {
        bail!(
            "{flag} {}: a file, not a directory (give the directory to write into)",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{flag} {}: cannot create the directory", dir.display()))
}

/// Creates the parent directories of the output file `path` (given with `flag`) and refuses
/// a `path` that is a directory.
pub fn file(flag: &str, path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        bail!(
            "{flag} {}: a directory, not a file (give the file to write)",
            path.display()
        );
    }
    match path.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(parent) => std::fs::create_dir_all(parent).with_context(|| {
            format!(
                "{flag} {}: cannot create its directory {}",
                path.display(),
                parent.display()
            )
        }),
        None => Ok(()),
    }
}

/// A report as JSON with its keys sorted at every level (the order catchds' reports have
/// always been printed in): reports are `Serialize` structs, printed through this.
pub fn json<T: serde::Serialize>(report: &T) -> serde_json::Result<serde_json::Value> {
    serde_json::to_value(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_given_as_a_directory_and_a_directory_given_as_a_file_are_refused() {
        let root = std::env::temp_dir().join(format!("catchds-outputs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let f = root.join("afile");
        std::fs::write(&f, "x").unwrap();
        let err = dir("--out", &f).unwrap_err().to_string();
        assert!(err.contains("a file, not a directory"), "{err}");
        let err = file("--out", &root).unwrap_err().to_string();
        assert!(err.contains("a directory, not a file"), "{err}");
        let err = file("--out", &f.join("m.json")).unwrap_err().to_string();
        assert!(err.contains("cannot create its directory"), "{err}");

        dir("--out", &root.join("a").join("b")).unwrap();
        assert!(root.join("a").join("b").is_dir());
        file("--out", &root.join("c").join("m.json")).unwrap();
        assert!(root.join("c").is_dir() && !root.join("c").join("m.json").exists());
        file("--out", Path::new("m.json")).unwrap();
        std::fs::remove_dir_all(&root).unwrap();
    }
}
