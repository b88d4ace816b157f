//! The shipped scenarios (`scenarios/cases/*.toml`).

use crate::scenario::{Scenario, ScenarioError};
use std::path::{Path, PathBuf};

/// The folder of shipped scenarios in this source tree.
pub fn cases_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("cases")
}

/// Every `*.toml` in `dir`, sorted, with its description; fails on the first invalid file.
pub fn list(dir: &Path) -> Result<Vec<(PathBuf, String)>, ScenarioError> {
    let entries = std::fs::read_dir(dir)
        .map_err(|source| ScenarioError::Io { path: dir.display().to_string(), source })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| Scenario::from_file(&p).map(|s| (p, s.into_scenario().description)))
        .collect()
}
