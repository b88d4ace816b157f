//! Running a sweep's trials: each one a `tandem-scenarios run` process with the trial's seed
//! and `--set` assignments, `--jobs` at a time, its line appended to `trials.jsonl` as it ends.
//!
//! A trial is a process of its own so that one that crashes (a signal, a panic) or hangs (past
//! the timeout, then killed) is recorded as such while the others go on. SIGINT and SIGTERM
//! (Ctrl-C, a scheduler's preemption) stop the trials in progress without recording them;
//! the same command later runs them again. The trials run in their own process group, so the
//! terminal's Ctrl-C reaches only the sweep, which decides.

use super::report::{self, ReportError, ReportSettings, SweepSummary};
use super::results::{
    CriterionOutcome, Manifest, Outcome, ResultsError, Shard, TrialLog, TrialRecord, read_trials,
    write_atomically,
};
use super::spec::SweepSpec;
use crate::overrides::Assignment;
use crate::scenario::{Scenario, ScenarioError};
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{IsTerminal, Write};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// What `tandem-scenarios sweep` was asked.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The scenario file with its `[sweep]` table.
    pub file: PathBuf,
    /// Trials in the whole sweep (default the table's `trials`).
    pub trials: Option<u64>,
    /// The sweep's seed S.
    pub seed: u64,
    /// The sweep's folder.
    pub out: PathBuf,
    /// Trials run at once.
    pub jobs: usize,
    /// Which part of the sweep this is.
    pub shard: Shard,
    /// `rapier` or `mujoco`.
    pub backend: String,
    /// A trial's wall-clock limit (default the table's `timeout_s`, else 60 s plus 10 s per
    /// simulated second).
    pub timeout: Option<Duration>,
    /// The `tandem-scenarios` executable each trial runs.
    pub runner: PathBuf,
    /// Draw a progress bar on stderr.
    pub progress: bool,
}

/// Why a sweep could not run or be merged.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The scenario file (exit 2).
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The file has no `[sweep]` table (exit 2).
    #[error("{0}: no [sweep] table: nothing to draw")]
    NoSweep(String),
    /// Neither `--trials` nor `[sweep] trials` (exit 2).
    #[error("how many trials? give --trials N or [sweep] trials")]
    NoTrials,
    /// A shard that is not one (exit 2).
    #[error("--shard {0}: expected I/K with 0 ≤ I < K, e.g. 3/8")]
    Shard(String),
    /// The sweep's files (exit 2 when they belong to another sweep, else 3).
    #[error(transparent)]
    Results(#[from] ResultsError),
    /// The report (exit 3).
    #[error(transparent)]
    Report(#[from] ReportError),
    /// A trial's process could not be started (exit 3).
    #[error("cannot start {path}: {source}")]
    Spawn {
        /// The runner.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Two shards disagree (exit 2).
    #[error("{0}")]
    Merge(String),
    /// Stopped by a signal; what ended is kept (exit 130).
    #[error("stopped: {done} of {total} trials are in {dir}; the same command goes on from there")]
    Interrupted {
        /// Trials recorded.
        done: usize,
        /// This shard's trials.
        total: usize,
        /// The sweep's folder.
        dir: PathBuf,
    },
}

impl SweepError {
    /// The process exit code: 2 bad input, 3 could not run, 130 interrupted.
    pub fn exit_code(&self) -> u8 {
        match self {
            SweepError::Interrupted { .. } => 130,
            SweepError::Results(ResultsError::Io { .. })
            | SweepError::Report(_)
            | SweepError::Spawn { .. } => 3,
            _ => 2,
        }
    }
}

impl std::str::FromStr for Shard {
    type Err = SweepError;

    /// `I/K`, 0 ≤ I < K.
    fn from_str(text: &str) -> Result<Shard, SweepError> {
        let bad = || SweepError::Shard(text.to_string());
        let (index, count) = text.trim().split_once('/').ok_or_else(bad)?;
        let index: u64 = index.trim().parse().map_err(|_| bad())?;
        let count: u64 = count.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// Runs (or goes on with) the sweep, then writes its report.
pub fn run_sweep(options: &SweepOptions) -> Result<SweepSummary, SweepError> {
    let name = options.file.display().to_string();
    let text = std::fs::read_to_string(&options.file)
        .map_err(|source| ScenarioError::Io { path: name.clone(), source })?;
    let base = Scenario::parse(&text, &options.file)?;
    let spec = base.sweep.clone().ok_or_else(|| SweepError::NoSweep(name.clone()))?;
    let trials = options.trials.or(spec.trials).ok_or(SweepError::NoTrials)?;
    // The first trial's draw must make a valid scenario: a key the file does not have (a
    // typo) is then named here, not in every trial's record.
    Scenario::from_file_with(&options.file, &spec.trial(options.seed, 0).1)?;
    let manifest = Manifest {
        sweep_id: sweep_id(&text, trials, options.seed),
        scenario_file: name,
        scenario: base.name(),
        trials,
        seed: options.seed,
        parameters: spec.parameters(),
        backend: options.backend.clone(),
        shard: options.shard,
        tandem: env!("TANDEM_COMMIT").to_string(),
        worst_by: spec.worst_by.clone(),
        plot: spec.plot.clone(),
        distribution: spec.distribution.clone(),
    };
    let out = &options.out;
    std::fs::create_dir_all(out)
        .map_err(|source| ResultsError::Io { path: out.clone(), source })?;
    claim(out, &manifest)?;
    let earlier = read_trials(out)?;
    let done: BTreeSet<u64> = earlier.iter().map(|r| r.trial).collect();
    let pending: Vec<u64> =
        (0..trials).filter(|&i| options.shard.holds(i) && !done.contains(&i)).collect();
    let total = (0..trials).filter(|&i| options.shard.holds(i)).count();
    let timeout = options.timeout.unwrap_or_else(|| {
        Duration::from_secs_f64(spec.timeout_s.unwrap_or(60.0 + 10.0 * base.duration_s))
    });
    let runner = TrialRunner { options, spec: &spec, timeout };

    let stop = Arc::new(AtomicBool::new(false));
    let signals = [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM]
        .map(|signal| signal_hook::flag::register(signal, Arc::clone(&stop)));
    let mut log = TrialLog::open(out)?;
    let mut progress = Progress::new(total, &earlier, options.progress);
    let next = AtomicUsize::new(0);
    let mut failure: Option<SweepError> = None;
    std::thread::scope(|scope| {
        let jobs = options.jobs.max(1);
        let (tx, rx) = std::sync::mpsc::sync_channel::<Result<TrialRecord, SweepError>>(jobs);
        for job in 0..jobs {
            let (tx, runner, pending, next, stop) = (tx.clone(), &runner, &pending, &next, &stop);
            let worker = std::thread::Builder::new().name(format!("trial-{job}"));
            let spawned = worker.spawn_scoped(scope, move || {
                while !stop.load(Ordering::Relaxed) {
                    let Some(&trial) = pending.get(next.fetch_add(1, Ordering::Relaxed)) else {
                        break;
                    };
                    match runner.run(trial, stop) {
                        Ok(None) => break,
                        Ok(Some(record)) => drop(tx.send(Ok(record))),
                        Err(e) => drop(tx.send(Err(e))),
                    }
                }
            });
            if let Err(source) = spawned {
                failure = Some(SweepError::Spawn { path: "a trial thread".into(), source });
                stop.store(true, Ordering::Relaxed);
            }
        }
        drop(tx);
        for result in rx {
            match result.and_then(|record| {
                log.append(&record)?;
                Ok(record)
            }) {
                Ok(record) => progress.add(&record),
                Err(e) => {
                    stop.store(true, Ordering::Relaxed);
                    failure.get_or_insert(e);
                }
            }
        }
    });
    progress.finish();
    for id in signals.into_iter().flatten() {
        signal_hook::low_level::unregister(id);
    }
    if let Some(e) = failure {
        return Err(e);
    }
    let mut records = read_trials(out)?;
    if stop.load(Ordering::Relaxed) {
        return Err(SweepError::Interrupted { done: records.len(), total, dir: out.clone() });
    }
    records.sort_by_key(|r| r.trial);
    // Left only when a trial did not complete (its folder keeps the runner's log).
    let _ = std::fs::remove_dir(out.join("trials"));
    Ok(report::write_report(out, &manifest, &records, &settings(&manifest))?)
}

/// The report's settings, from the sweep's table (kept in the manifest).
fn settings(manifest: &Manifest) -> ReportSettings {
    ReportSettings {
        worst_by: manifest.worst_by.clone(),
        worst_count: 10,
        plot_parameters: manifest.plot.clone(),
        distribution_metrics: manifest.distribution.clone(),
    }
}

/// What identifies a sweep: FNV-1a 64 of the scenario's text, the trial count and the seed.
fn sweep_id(text: &str, trials: u64, seed: u64) -> String {
    format!("{:016x}", crate::summary::fnv1a(format!("{text}\0{trials}\0{seed}").as_bytes()))
}

/// Makes `out` this sweep's folder: a new one gets the manifest; one that has it already is
/// gone on with; one holding another sweep, another shard or trials without a manifest is
/// refused.
fn claim(out: &Path, manifest: &Manifest) -> Result<(), SweepError> {
    let path = out.join(super::results::MANIFEST);
    match Manifest::read(out)? {
        Some(existing) => {
            existing.same_sweep(manifest, &path)?;
            if existing.shard != manifest.shard {
                return Err(ResultsError::Mismatch {
                    path,
                    problem: format!(
                        "shard is {}/{}, expected {}/{}",
                        manifest.shard.index,
                        manifest.shard.count,
                        existing.shard.index,
                        existing.shard.count
                    ),
                }
                .into());
            }
            Ok(())
        }
        None if out.join(super::results::TRIALS).exists() => Err(ResultsError::Mismatch {
            path,
            problem: "trials.jsonl is there without sweep.json".into(),
        }
        .into()),
        None => Ok(manifest.write(out)?),
    }
}

/// The parts of a trial's `summary.json` a sweep keeps.
#[derive(Deserialize)]
struct TrialSummary {
    passed: bool,
    fell: bool,
    metrics: BTreeMap<String, Option<f64>>,
    criteria: Vec<CriterionOutcome>,
}

struct TrialRunner<'a> {
    options: &'a SweepOptions,
    spec: &'a SweepSpec,
    timeout: Duration,
}

impl TrialRunner<'_> {
    /// Runs trial `trial`; `None` when the sweep was stopped meanwhile (nothing to record).
    fn run(&self, trial: u64, stop: &AtomicBool) -> Result<Option<TrialRecord>, SweepError> {
        let options = self.options;
        let (seed, assignments) = self.spec.trial(options.seed, trial);
        let started = Instant::now();
        let mut record = TrialRecord {
            trial,
            seed,
            parameters: assignments
                .iter()
                .map(|a| (a.key.clone(), serde_json::to_value(&a.value).unwrap_or_default()))
                .collect(),
            outcome: Outcome::Invalid,
            passed: false,
            fell: false,
            metrics: BTreeMap::new(),
            criteria: Vec::new(),
            wall_s: 0.0,
            error: None,
            command: shell_line(&rerun_command(options, seed, &assignments, trial)),
        };
        // Drawn values the scenario refuses are known without a process.
        if let Err(e) = Scenario::from_file_with(&options.file, &assignments) {
            record.error = Some(e.to_string());
            return Ok(Some(record));
        }
        let dir = options.out.join("trials").join(trial.to_string());
        let _ = std::fs::remove_dir_all(&dir);
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| SweepError::Results(ResultsError::Io { path, source })
        };
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let log_path = dir.join("run.log");
        let log = std::fs::File::create(&log_path).map_err(io(&log_path))?;
        let mut child = Command::new(&options.runner)
            .args(trial_args(options, seed, &assignments, &dir))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .process_group(0)
            .spawn()
            .map_err(|source| SweepError::Spawn { path: options.runner.clone(), source })?;
        let status = loop {
            if let Some(status) = child.try_wait().map_err(io(&options.runner))? {
                break Some(status);
            }
            if stop.load(Ordering::Relaxed) {
                let _ = child.kill();
                let _ = child.wait();
                return Ok(None);
            }
            if started.elapsed() > self.timeout {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        record.wall_s = started.elapsed().as_secs_f64();
        let last_line = || {
            let text = std::fs::read_to_string(&log_path).unwrap_or_default();
            let text = text.replace('\r', "\n");
            text.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").trim().to_string()
        };
        let (outcome, error) = match status.map(|s| (s.code(), s.signal())) {
            None => (Outcome::TimedOut, format!("still running after {:?}", self.timeout)),
            Some((Some(0 | 1), _)) => match read_summary(&dir) {
                Ok(summary) => {
                    record.outcome = Outcome::Completed;
                    record.passed = summary.passed;
                    record.fell = summary.fell;
                    record.metrics = summary.metrics;
                    record.criteria = summary.criteria;
                    let _ = std::fs::remove_dir_all(&dir);
                    return Ok(Some(record));
                }
                Err(problem) => (Outcome::Crashed, problem),
            },
            Some((Some(2), _)) => (Outcome::Invalid, last_line()),
            Some((Some(3), _)) => (Outcome::Failed, last_line()),
            Some((Some(code), _)) => (Outcome::Crashed, format!("exit {code}: {}", last_line())),
            Some((None, signal)) => (
                Outcome::Crashed,
                format!("killed by signal {}: {}", signal.unwrap_or(0), last_line()),
            ),
        };
        record.outcome = outcome;
        record.error = Some(format!("{error} (log: {})", log_path.display()));
        Ok(Some(record))
    }
}

fn read_summary(dir: &Path) -> Result<TrialSummary, String> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// The arguments of `tandem-scenarios` that run one trial into `out`.
fn trial_args(
    options: &SweepOptions,
    seed: u64,
    assignments: &[Assignment],
    out: &Path,
) -> Vec<String> {
    let mut args = vec!["run".to_string(), options.file.display().to_string()];
    if options.backend != "rapier" {
        args.extend(["--backend".to_string(), options.backend.clone()]);
    }
    args.extend(["--seed".to_string(), seed.to_string()]);
    for a in assignments {
        args.extend(["--set".to_string(), a.to_string()]);
    }
    args.extend(["--out".to_string(), out.display().to_string()]);
    args
}

/// The command that runs trial `trial` alone, as a person types it.
fn rerun_command(
    options: &SweepOptions,
    seed: u64,
    assignments: &[Assignment],
    trial: u64,
) -> Vec<String> {
    let out = PathBuf::from(format!("out/{}-trial-{trial}", options.scenario_stem()));
    let mut words = vec!["tandem-scenarios".to_string()];
    words.extend(trial_args(options, seed, assignments, &out));
    words
}

impl SweepOptions {
    fn scenario_stem(&self) -> String {
        self.file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
    }
}

/// Words joined for a POSIX shell, each quoted when it holds anything the shell would read.
pub fn shell_line(words: &[String]) -> String {
    let safe = |c: char| c.is_ascii_alphanumeric() || "_-./=:,+@%".contains(c);
    words
        .iter()
        .map(|w| {
            if !w.is_empty() && w.chars().all(safe) {
                w.clone()
            } else {
                format!("'{}'", w.replace('\'', r"'\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The progress bar: trials done, falls so far, rate and time left.
struct Progress {
    total: usize,
    resumed: usize,
    done: usize,
    falls: usize,
    not_completed: usize,
    started: Instant,
    last: Option<Instant>,
    show: bool,
    terminal: bool,
}

impl Progress {
    fn new(total: usize, earlier: &[TrialRecord], show: bool) -> Progress {
        Progress {
            total,
            resumed: earlier.len(),
            done: 0,
            falls: earlier.iter().filter(|r| r.fell).count(),
            not_completed: earlier.iter().filter(|r| r.outcome != Outcome::Completed).count(),
            started: Instant::now(),
            last: None,
            show,
            terminal: std::io::stderr().is_terminal(),
        }
    }

    fn add(&mut self, record: &TrialRecord) {
        self.done += 1;
        self.falls += usize::from(record.fell);
        self.not_completed += usize::from(record.outcome != Outcome::Completed);
        // On a terminal, every trial; in a log (a scheduler's), every 10 s.
        let due = self.terminal || self.last.is_none_or(|t| t.elapsed() > Duration::from_secs(10));
        if self.show && due {
            self.print();
        }
    }

    fn print(&mut self) {
        self.last = Some(Instant::now());
        let finished = self.resumed + self.done;
        let elapsed = self.started.elapsed().as_secs_f64();
        let rate = self.done as f64 / elapsed.max(1e-9);
        let left = (self.total - finished.min(self.total)) as f64 / rate.max(1e-9);
        let width = 24;
        let filled = finished * width / self.total.max(1);
        let line = format!(
            "[{}{}] {finished}/{} trials, {} falls, {} not completed, {:.1} trials/min, {} left",
            "#".repeat(filled),
            "-".repeat(width - filled),
            self.total,
            self.falls,
            self.not_completed,
            rate * 60.0,
            if self.done == 0 { "?".to_string() } else { human(left) },
        );
        let mut err = std::io::stderr().lock();
        let _ = if self.terminal { write!(err, "\r{line}\x1b[K") } else { writeln!(err, "{line}") };
        let _ = err.flush();
    }

    fn finish(&mut self) {
        if self.show && self.done > 0 {
            self.print();
            if self.terminal {
                eprintln!();
            }
        }
    }
}

/// `1h 02m`, `3m 20s`, `12s`.
fn human(seconds: f64) -> String {
    let s = seconds.round() as u64;
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m {:02}s", s / 60, s % 60),
        _ => format!("{}h {:02}m", s / 3600, s % 3600 / 60),
    }
}

/// Joins the shards' folders into `out`: every folder must hold a part of one sweep (the same
/// id, backend, parameters and shard count), a trial found twice must be the same both times
/// (its wall time aside), and each trial must be its folder's shard's. Writes `out/sweep.json`
/// (as one whole shard), `out/trials.jsonl` in trial order and the report.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(SweepSummary, Vec<u64>), SweepError> {
    let mut first: Option<Manifest> = None;
    let mut records: BTreeMap<u64, (TrialRecord, PathBuf)> = BTreeMap::new();
    let mut shards = BTreeSet::new();
    for dir in dirs {
        let path = dir.join(super::results::MANIFEST);
        let manifest = Manifest::read(dir)?.ok_or_else(|| {
            SweepError::Merge(format!("{}: no sweep.json: not a sweep's folder", dir.display()))
        })?;
        if let Some(first) = &first {
            first.same_sweep(&manifest, &path)?;
        }
        shards.insert(manifest.shard.index);
        for record in read_trials(dir)? {
            if !manifest.shard.holds(record.trial) {
                return Err(SweepError::Merge(format!(
                    "{}: trial {} is not shard {}/{}'s",
                    dir.display(),
                    record.trial,
                    manifest.shard.index,
                    manifest.shard.count
                )));
            }
            match records.get(&record.trial) {
                Some((other, from)) if other.without_wall_time() != record.without_wall_time() => {
                    return Err(SweepError::Merge(format!(
                        "trial {} differs between {} and {}",
                        record.trial,
                        from.display(),
                        dir.display()
                    )));
                }
                Some(_) => {}
                None => {
                    records.insert(record.trial, (record, dir.clone()));
                }
            }
        }
        first.get_or_insert(manifest);
    }
    let Some(mut manifest) = first else {
        return Err(SweepError::Merge("no folders to merge".into()));
    };
    let missing: Vec<u64> = (0..manifest.shard.count).filter(|i| !shards.contains(i)).collect();
    manifest.shard = Shard::WHOLE;
    std::fs::create_dir_all(out)
        .map_err(|source| ResultsError::Io { path: out.to_path_buf(), source })?;
    if let Some(existing) = Manifest::read(out)? {
        existing.same_sweep(&manifest, &out.join(super::results::MANIFEST))?;
    }
    let records: Vec<TrialRecord> = records.into_values().map(|(r, _)| r).collect();
    let mut lines = String::new();
    for r in &records {
        lines.push_str(&serde_json::to_string(r).expect("a trial record serialises"));
        lines.push('\n');
    }
    write_atomically(&out.join(super::results::TRIALS), lines.as_bytes())?;
    manifest.write(out)?;
    let summary = report::write_report(out, &manifest, &records, &settings(&manifest))?;
    Ok((summary, missing))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_as_index_of_count() {
        assert_eq!("3/8".parse::<Shard>().unwrap(), Shard { index: 3, count: 8 });
        for bad in ["8/8", "1/0", "a/2", "2", "-1/3"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let shard = Shard { index: 1, count: 3 };
        assert_eq!((0..9).filter(|&i| shard.holds(i)).collect::<Vec<_>>(), [1, 4, 7]);
    }

    #[test]
    fn a_shell_line_reads_back_as_its_words() {
        let words: Vec<String> =
            ["run", "a b.toml", "--set", "force[0].at_s=3.1", "--set", "x=\"it's\""]
                .map(String::from)
                .to_vec();
        let line = shell_line(&words);
        assert_eq!(line, r#"run 'a b.toml' --set 'force[0].at_s=3.1' --set 'x="it'\''s"'"#);
        let out = Command::new("sh")
            .arg("-c")
            .arg(format!("for w in {line}; do printf '%s\\n' \"$w\"; done"))
            .output()
            .unwrap();
        let back: Vec<String> =
            String::from_utf8(out.stdout).unwrap().lines().map(String::from).collect();
        assert_eq!(back, words);
    }
}
