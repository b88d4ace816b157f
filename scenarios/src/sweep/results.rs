//! A sweep's files: `sweep.json`, what identifies the sweep and this shard of it, and
//! `trials.jsonl`, one JSON line per trial, appended as each trial ends.
//!
//! A line is written whole with one `write` and flushed, so a killed sweep leaves at most one
//! partial last line; [`TrialLog::open`] cuts it off and the trial is run again.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The name of the manifest in a sweep's folder.
pub const MANIFEST: &str = "sweep.json";
/// The name of the trial table in a sweep's folder.
pub const TRIALS: &str = "trials.jsonl";

/// Why a sweep's files cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A file does not hold what a sweep writes.
    #[error("{path}: line {line}: {problem}")]
    Format {
        /// The file.
        path: PathBuf,
        /// Its line (1-based).
        line: usize,
        /// What is wrong.
        problem: String,
    },
    /// The folder holds another sweep (resuming, or merging shards).
    #[error("{path}: another sweep: {problem}")]
    Mismatch {
        /// The manifest.
        path: PathBuf,
        /// Which field differs, with both values.
        problem: String,
    },
}

/// `sweep.json`: what makes two folders parts of one sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// FNV-1a 64 of the scenario file's text, the trial count and the seed: equal for every
    /// shard of one sweep, and only for them.
    pub sweep_id: String,
    /// The scenario file as given on the command line.
    pub scenario_file: String,
    /// The scenario's name (the file's stem).
    pub scenario: String,
    /// Trials in the whole sweep (every shard).
    pub trials: u64,
    /// The sweep's seed S: trial i's parameters depend only on (S, i).
    pub seed: u64,
    /// The parameters drawn, by key (as written in `[sweep.vary]`).
    pub parameters: Vec<String>,
    /// The physics backend.
    pub backend: String,
    /// Which trials this folder runs: those with `trial % shard.count == shard.index`.
    pub shard: Shard,
    /// tandem's commit.
    pub tandem: String,
    /// The metric ranking the worst trials (`[sweep] worst_by`), kept so that merging needs
    /// no scenario file.
    pub worst_by: Option<String>,
    /// Parameters the report plots the fall rate against (`[sweep] plot`).
    pub plot: Vec<String>,
    /// Metrics whose distribution the report plots (`[sweep] distribution`).
    pub distribution: Vec<String>,
}

/// One part of a sweep: trial i belongs to shard `i % count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shard {
    /// This shard, 0 ≤ index < count.
    pub index: u64,
    /// The number of shards.
    pub count: u64,
}

impl Shard {
    /// The whole sweep in one part.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Whether trial `trial` is this shard's.
    pub fn holds(&self, trial: u64) -> bool {
        trial % self.count == self.index
    }
}

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The run ended and wrote its summary (it may have failed criteria or fallen).
    Completed,
    /// The drawn parameters make no valid scenario (`error` says which key).
    Invalid,
    /// The simulator or a controller failed (the runner's exit 3).
    Failed,
    /// The process died (a signal or an unexpected exit code).
    Crashed,
    /// The process ran past the sweep's timeout and was killed.
    TimedOut,
}

impl Outcome {
    /// Every outcome, in the order a report lists them.
    pub const ALL: [Outcome; 5] = [
        Outcome::Completed,
        Outcome::Invalid,
        Outcome::Failed,
        Outcome::Crashed,
        Outcome::TimedOut,
    ];

    /// Its name, as serde writes it in `trials.jsonl`.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Invalid => "invalid",
            Outcome::Failed => "failed",
            Outcome::Crashed => "crashed",
            Outcome::TimedOut => "timed_out",
        }
    }
}

/// One criterion of one trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CriterionOutcome {
    /// The metric.
    pub metric: String,
    /// `<`, `<=`, `>` or `>=`.
    pub op: String,
    /// The threshold.
    pub threshold: f64,
    /// The metric's value (null when missing).
    pub value: Option<f64>,
    /// Whether it held.
    pub ok: bool,
}

/// One line of `trials.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialRecord {
    /// The trial's index i in the sweep.
    pub trial: u64,
    /// The run's seed (noise, latency), drawn from (S, i).
    pub seed: u64,
    /// The drawn parameters, by key, as JSON values (numbers, strings, arrays).
    pub parameters: BTreeMap<String, serde_json::Value>,
    /// How it ended.
    pub outcome: Outcome,
    /// Whether every criterion held and no robot fell (false unless completed).
    pub passed: bool,
    /// Whether a robot fell (false unless completed).
    pub fell: bool,
    /// The run's metrics (empty unless completed).
    pub metrics: BTreeMap<String, Option<f64>>,
    /// The criteria (empty unless completed).
    pub criteria: Vec<CriterionOutcome>,
    /// Wall-clock time of the trial [s].
    pub wall_s: f64,
    /// What went wrong, for every outcome but `completed`.
    pub error: Option<String>,
    /// The one command that runs this trial alone, with its seed and parameters.
    pub command: String,
}

impl TrialRecord {
    /// The record with its wall time zeroed: what must be equal between two runs of a trial.
    pub fn without_wall_time(&self) -> TrialRecord {
        TrialRecord { wall_s: 0.0, ..self.clone() }
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ResultsError + '_ {
    move |source| ResultsError::Io { path: path.to_path_buf(), source }
}

impl Manifest {
    /// Reads `dir/sweep.json`; `None` when the folder has none.
    pub fn read(dir: &Path) -> Result<Option<Manifest>, ResultsError> {
        let path = dir.join(MANIFEST);
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io(&path)(e)),
        };
        serde_json::from_str(&text).map(Some).map_err(|e| ResultsError::Format {
            path,
            line: e.line(),
            problem: e.to_string(),
        })
    }

    /// Writes `dir/sweep.json` through a temporary name.
    pub fn write(&self, dir: &Path) -> Result<(), ResultsError> {
        let json = serde_json::to_string_pretty(self).expect("a manifest serialises");
        write_atomically(&dir.join(MANIFEST), (json + "\n").as_bytes())
    }

    /// Whether `other` is another part of the same sweep, run by the same build: `Err` names
    /// the first field that differs (the shard index may).
    pub fn same_sweep(&self, other: &Manifest, path: &Path) -> Result<(), ResultsError> {
        let differs = |field: &str, a: &dyn std::fmt::Debug, b: &dyn std::fmt::Debug| {
            Err(ResultsError::Mismatch {
                path: path.to_path_buf(),
                problem: format!("{field} is {b:?}, expected {a:?}"),
            })
        };
        if self.sweep_id != other.sweep_id {
            return differs("sweep_id", &self.sweep_id, &other.sweep_id);
        }
        if self.backend != other.backend {
            return differs("backend", &self.backend, &other.backend);
        }
        if self.parameters != other.parameters {
            return differs("parameters", &self.parameters, &other.parameters);
        }
        // Trials of two builds are not one sweep's.
        if self.tandem != other.tandem {
            return differs("tandem (the commit built)", &self.tandem, &other.tandem);
        }
        if self.shard.count != other.shard.count {
            return differs("shard count", &self.shard.count, &other.shard.count);
        }
        Ok(())
    }
}

/// Reads every whole line of `dir/trials.jsonl` (none when the file is missing). A last line
/// without its newline is a trial cut off while it was written: it is left out, and
/// [`TrialLog::open`] removes it.
pub fn read_trials(dir: &Path) -> Result<Vec<TrialRecord>, ResultsError> {
    let path = dir.join(TRIALS);
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io(&path)(e)),
    };
    let whole = &text[..text.rfind('\n').map_or(0, |end| end + 1)];
    whole
        .lines()
        .enumerate()
        .map(|(i, line)| {
            serde_json::from_str(line).map_err(|e| ResultsError::Format {
                path: path.clone(),
                line: i + 1,
                problem: e.to_string(),
            })
        })
        .collect()
}

/// `trials.jsonl`, open for appending.
#[derive(Debug)]
pub struct TrialLog {
    file: std::fs::File,
    path: PathBuf,
}

impl TrialLog {
    /// Opens (or creates) `dir/trials.jsonl` for appending, first cutting off a partial last
    /// line.
    pub fn open(dir: &Path) -> Result<TrialLog, ResultsError> {
        let path = dir.join(TRIALS);
        if let Ok(bytes) = std::fs::read(&path) {
            let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |end| end + 1);
            if whole < bytes.len() {
                let file =
                    std::fs::OpenOptions::new().write(true).open(&path).map_err(io(&path))?;
                file.set_len(whole as u64).map_err(io(&path))?;
            }
        }
        let file =
            std::fs::OpenOptions::new().create(true).append(true).open(&path).map_err(io(&path))?;
        Ok(TrialLog { file, path })
    }

    /// Appends one trial's line, whole, and flushes it to the file.
    pub fn append(&mut self, record: &TrialRecord) -> Result<(), ResultsError> {
        let mut line = serde_json::to_string(record).expect("a trial record serialises");
        line.push('\n');
        self.file.write_all(line.as_bytes()).map_err(io(&self.path))?;
        self.file.flush().map_err(io(&self.path))
    }
}

/// Writes `contents` to `path` through a temporary name beside it, so that a reader never sees
/// half a file.
pub fn write_atomically(path: &Path, contents: &[u8]) -> Result<(), ResultsError> {
    let mut partial = path.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    std::fs::write(&partial, contents).map_err(io(&partial))?;
    std::fs::rename(&partial, path).map_err(io(path))
}
