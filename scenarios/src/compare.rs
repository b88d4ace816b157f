//! Whether two sets of runs behave the same (`tandem-scenarios compare BEFORE AFTER`): the check
//! a change that promises "no behaviour change" (a refactor, a faster solver) passes; and how
//! the two backends agree on the same scenarios (`tandem-scenarios compare FILE… [--out DIR]`,
//! [`across_backends`]).
//!
//! Each folder holds one sub-folder per run with its `summary.json`, as `tandem-scenarios run
//! --out DIR/NAME` writes them. Runs are paired by scenario and backend. Two runs behave the same
//! when `passed` and `fell` are equal and every metric is within [`Tolerance`] of the earlier
//! run's value: 2 % of it or 1e-3 in its unit, whichever is larger (a metric that is not finite
//! in both runs is the same). Wall time and real-time factor are reported beside, never compared:
//! they are how fast, not what.

use crate::runner::{self, Backend, RunError, RunOptions};
use crate::scenario::Scenario;
use crate::summary::Summary;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Why the runs could not be compared.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// A folder cannot be listed.
    #[error("{}: cannot list: {source}", dir.display())]
    List {
        /// The folder.
        dir: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A summary cannot be read or is not a run's summary.
    #[error("{}: {problem}", file.display())]
    Summary {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A folder holds no run at all.
    #[error("{}: no run in it (expected NAME/summary.json)", dir.display())]
    Empty {
        /// The folder.
        dir: PathBuf,
    },
    /// A scenario could not be run on a backend.
    #[error("{} on {backend:?}: {source}", file.display())]
    Run {
        /// The scenario file.
        file: PathBuf,
        /// The backend.
        backend: Backend,
        /// Why.
        #[source]
        source: Box<RunError>,
    },
}

impl CompareError {
    /// The process exit code: a run's own (2 bad input, 3 it failed), else 2 (bad input).
    pub fn exit_code(&self) -> u8 {
        match self {
            CompareError::Run { source, .. } => source.exit_code(),
            _ => 2,
        }
    }
}

/// How far a metric may move and still be the same.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// Fraction of the earlier value.
    pub relative: f64,
    /// In the metric's unit.
    pub absolute: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Self { relative: 0.02, absolute: 1e-3 }
    }
}

impl Tolerance {
    /// Whether `after` is within tolerance of `before`.
    pub fn same(&self, before: Option<f64>, after: Option<f64>) -> bool {
        match (before.filter(|v| v.is_finite()), after.filter(|v| v.is_finite())) {
            (None, None) => true,
            (Some(b), Some(a)) => (a - b).abs() <= (self.relative * b.abs()).max(self.absolute),
            _ => false,
        }
    }
}

/// What of a `summary.json` the comparison reads.
#[derive(Debug, Clone, Deserialize)]
pub struct RunSummary {
    /// The scenario.
    pub scenario: String,
    /// The backend.
    pub backend: String,
    /// Every criterion held and no robot fell (unless expected).
    pub passed: bool,
    /// A robot fell.
    pub fell: bool,
    /// Wall-clock time [s].
    pub wall_time_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// The metrics (null when not finite).
    pub metrics: BTreeMap<String, Option<f64>>,
}

/// Reads every `NAME/summary.json` under `dir`, keyed "scenario (backend)".
pub fn load(dir: &Path) -> Result<BTreeMap<String, RunSummary>, CompareError> {
    let list = |source| CompareError::List { dir: dir.to_path_buf(), source };
    let mut runs = BTreeMap::new();
    for entry in std::fs::read_dir(dir).map_err(list)? {
        let file = entry.map_err(list)?.path().join("summary.json");
        if !file.is_file() {
            continue;
        }
        let bad = |problem: String| CompareError::Summary { file: file.clone(), problem };
        let text = std::fs::read_to_string(&file).map_err(|e| bad(e.to_string()))?;
        let run: RunSummary = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        let key = format!("{} ({})", run.scenario, run.backend);
        if runs.insert(key.clone(), run).is_some() {
            return Err(bad(format!("a second run of {key}")));
        }
    }
    if runs.is_empty() {
        return Err(CompareError::Empty { dir: dir.to_path_buf() });
    }
    Ok(runs)
}

/// One metric of one run pair.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricRow {
    /// Its name.
    pub name: String,
    /// Before.
    pub before: Option<f64>,
    /// After.
    pub after: Option<f64>,
    /// Within tolerance.
    pub same: bool,
}

/// One run pair, or a run only one side has.
#[derive(Debug, Clone)]
pub struct RunRow {
    /// "scenario (backend)".
    pub key: String,
    /// The earlier run.
    pub before: Option<RunSummary>,
    /// The later run.
    pub after: Option<RunSummary>,
    /// Every metric either run has.
    pub metrics: Vec<MetricRow>,
}

impl RunRow {
    /// Both runs are there, `passed` and `fell` agree and every metric is the same.
    pub fn same(&self) -> bool {
        match (&self.before, &self.after) {
            (Some(b), Some(a)) => {
                b.passed == a.passed && b.fell == a.fell && self.metrics.iter().all(|m| m.same)
            }
            _ => false,
        }
    }
}

/// Pairs the runs of two folders.
pub fn compare(
    before: &BTreeMap<String, RunSummary>,
    after: &BTreeMap<String, RunSummary>,
    tolerance: Tolerance,
) -> Vec<RunRow> {
    let mut keys: Vec<&String> = before.keys().chain(after.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .map(|key| {
            let (b, a) = (before.get(key), after.get(key));
            let mut names: Vec<&String> =
                b.iter().chain(a.iter()).flat_map(|run| run.metrics.keys()).collect();
            names.sort();
            names.dedup();
            let value = |run: Option<&RunSummary>, name: &str| {
                run.and_then(|r| r.metrics.get(name).copied().flatten())
            };
            let metrics = names
                .into_iter()
                .map(|name| {
                    let (before, after) = (value(b, name), value(a, name));
                    MetricRow {
                        name: name.clone(),
                        before,
                        after,
                        same: tolerance.same(before, after),
                    }
                })
                .collect();
            RunRow { key: key.clone(), before: b.cloned(), after: a.cloned(), metrics }
        })
        .collect()
}

fn number(v: Option<f64>) -> String {
    v.map_or("null".into(), |v| format!("{v:.6}"))
}

/// The comparison as Markdown: one table of the runs (outcome and time before and after), then
/// the metrics, every one with `all`, otherwise only those that differ.
pub fn markdown(rows: &[RunRow], all: bool) -> String {
    let mut out = String::from(
        "| run | passed | fell | wall time [s] | real-time factor | metrics |\n\
         |---|---|---|---|---|---|\n",
    );
    let pair = |row: &RunRow, f: &dyn Fn(&RunSummary) -> String| {
        let side = |run: &Option<RunSummary>| run.as_ref().map_or("absent".to_string(), f);
        format!("{} → {}", side(&row.before), side(&row.after))
    };
    for row in rows {
        let differing = row.metrics.iter().filter(|m| !m.same).count();
        out += &format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            row.key,
            pair(row, &|r| r.passed.to_string()),
            pair(row, &|r| r.fell.to_string()),
            pair(row, &|r| format!("{:.2}", r.wall_time_s)),
            pair(row, &|r| format!("{:.1}", r.real_time_factor)),
            if differing == 0 {
                format!("{} the same", row.metrics.len())
            } else {
                format!("{differing} of {} DIFFER", row.metrics.len())
            },
        );
    }
    let shown: Vec<(&RunRow, &MetricRow)> = rows
        .iter()
        .flat_map(|row| row.metrics.iter().map(move |m| (row, m)))
        .filter(|(_, m)| all || !m.same)
        .collect();
    if !shown.is_empty() {
        out += "\n| run | metric | before | after | |\n|---|---|---|---|---|\n";
        for (row, m) in shown {
            out += &format!(
                "| {} | {} | {} | {} | {} |\n",
                row.key,
                m.name,
                number(m.before),
                number(m.after),
                if m.same { "same" } else { "DIFFERS" }
            );
        }
    }
    out
}

/// One scenario run on both backends.
#[derive(Debug, Clone)]
pub struct BackendPair {
    /// The scenario's name.
    pub scenario: String,
    /// Its run on rapier.
    pub rapier: Summary,
    /// Its run on MuJoCo.
    pub mujoco: Summary,
}

/// Runs each scenario file on rapier and on MuJoCo, the two at once, into `out/NAME-rapier` and
/// `out/NAME-mujoco`.
pub fn across_backends(files: &[PathBuf], out: &Path) -> Result<Vec<BackendPair>, CompareError> {
    let mut pairs = Vec::with_capacity(files.len());
    for file in files {
        let run = |backend: Backend| -> Result<Summary, CompareError> {
            let failed = |source: RunError| CompareError::Run {
                file: file.clone(),
                backend,
                source: Box::new(source),
            };
            let scenario = Scenario::from_file(file).map_err(|e| failed(e.into()))?;
            let suffix = match backend {
                Backend::Rapier => "rapier",
                Backend::Mujoco => "mujoco",
            };
            let options = RunOptions {
                backend,
                seed: None,
                out_dir: out.join(format!("{}-{suffix}", scenario.name())),
                progress: false,
                distributed: None,
            };
            runner::run(&scenario, &options).map_err(failed)
        };
        let (rapier, mujoco) = std::thread::scope(|scope| {
            let mujoco = std::thread::Builder::new()
                .name("tandem-compare-mujoco".into())
                .spawn_scoped(scope, || run(Backend::Mujoco))
                .expect("a thread for the MuJoCo run");
            let rapier = run(Backend::Rapier);
            (rapier, mujoco.join().expect("the MuJoCo run does not panic"))
        });
        let (rapier, mujoco) = (rapier?, mujoco?);
        pairs.push(BackendPair { scenario: rapier.scenario.clone(), rapier, mujoco });
    }
    Ok(pairs)
}

/// |a − b| / max(|a|, |b|): 0 when equal, 1 when one is 0, up to 2 for opposite signs; `None`
/// when either is missing.
pub fn relative_difference(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    let (a, b) = (a.filter(|v| v.is_finite())?, b.filter(|v| v.is_finite())?);
    let scale = a.abs().max(b.abs());
    Some(if scale == 0.0 { 0.0 } else { (a - b).abs() / scale })
}

/// The backends side by side as Markdown: each scenario's outcome on both, then every metric
/// with its difference and relative difference, those beyond 10 % marked (a metric near 0, a
/// mean error of a millimetre say, can differ by far more than 10 % and by little).
pub fn backends_markdown(pairs: &[BackendPair]) -> String {
    let mut out =
        String::from("| scenario | rapier | MuJoCo | metrics beyond 10 % |\n|---|---|---|---|\n");
    let outcome = |s: &Summary| {
        format!(
            "{}{}",
            if s.passed { "passed" } else { "FAILED" },
            if s.fell { ", fell" } else { "" }
        )
    };
    let mut rows = String::from(
        "\n| scenario | metric | rapier | MuJoCo | MuJoCo − rapier | relative difference |\n\
         |---|---|---|---|---|---|\n",
    );
    for pair in pairs {
        let mut names: Vec<&String> =
            pair.rapier.metrics.keys().chain(pair.mujoco.metrics.keys()).collect();
        names.sort();
        names.dedup();
        let mut beyond = 0;
        for name in names {
            let r = pair.rapier.metrics.get(name).copied().flatten();
            let m = pair.mujoco.metrics.get(name).copied().flatten();
            let difference = relative_difference(r, m);
            let mark = match difference {
                Some(d) if d > 0.1 => {
                    beyond += 1;
                    format!("**{:.1} %**", 100.0 * d)
                }
                Some(d) => format!("{:.1} %", 100.0 * d),
                None if r.is_none() && m.is_none() => "both missing".into(),
                None => {
                    beyond += 1;
                    "**one missing**".into()
                }
            };
            rows += &format!(
                "| {} | {name} | {} | {} | {} | {mark} |\n",
                pair.scenario,
                number(r),
                number(m),
                number(r.zip(m).map(|(r, m)| m - r))
            );
        }
        out += &format!(
            "| {} | {} | {} | {beyond} |\n",
            pair.scenario,
            outcome(&pair.rapier),
            outcome(&pair.mujoco)
        );
    }
    out + &rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_relative_difference_is_symmetric_and_bounded() {
        assert_eq!(relative_difference(Some(2.0), Some(1.0)), Some(0.5));
        assert_eq!(relative_difference(Some(1.0), Some(2.0)), Some(0.5));
        assert_eq!(relative_difference(Some(-1.0), Some(1.0)), Some(2.0));
        assert_eq!(relative_difference(Some(0.0), Some(0.0)), Some(0.0));
        assert_eq!(relative_difference(Some(0.0), Some(3.0)), Some(1.0));
        assert_eq!(relative_difference(None, Some(3.0)), None);
        assert_eq!(relative_difference(Some(f64::NAN), Some(3.0)), None);
    }

    #[test]
    fn two_percent_or_a_thousandth_whichever_is_larger() {
        let t = Tolerance::default();
        assert!(t.same(Some(10.0), Some(10.19)));
        assert!(!t.same(Some(10.0), Some(10.21)));
        assert!(t.same(Some(-10.0), Some(-9.81)), "relative to the magnitude");
        assert!(t.same(Some(0.01), Some(0.0109)), "1e-3 absolute near zero");
        assert!(!t.same(Some(0.01), Some(0.0111)));
        assert!(t.same(None, Some(f64::NAN)), "not finite on both sides");
        assert!(!t.same(None, Some(0.0)));
        assert!(!t.same(Some(0.0), None));
    }
}
