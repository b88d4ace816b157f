//! `tandem-scenarios`: runs simulated scenarios (docs/conventions.md, Interface 2).

use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use tandem_scenarios::catalog;
use tandem_scenarios::distributed::DistributedOptions;
use tandem_scenarios::overrides::Assignment;
use tandem_scenarios::replay::{self, ReplayOptions};
use tandem_scenarios::runner::{self, Backend, RunOptions};
use tandem_scenarios::scenario::Scenario;
use tandem_scenarios::sweep::{self, SweepOptions, results::Shard};
use tandem_scenarios::twin::TwinOptions;

#[derive(Parser)]
#[command(name = "tandem-scenarios", version, about = "Simulated tandem carrying trials")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum BackendArg {
    Rapier,
    Mujoco,
}

impl BackendArg {
    fn name(self) -> &'static str {
        match self {
            BackendArg::Rapier => "rapier",
            BackendArg::Mujoco => "mujoco",
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run one scenario; exit 0 passed, 1 a criterion failed or a robot fell, 2 bad input,
    /// 3 the simulator or a controller failed.
    Run {
        /// The scenario file (TOML).
        file: PathBuf,
        /// Output folder for summary.json, run.mcap and plots.
        #[arg(long)]
        out: PathBuf,
        /// Physics backend.
        #[arg(long, value_enum, default_value = "rapier")]
        backend: BackendArg,
        /// Random seed (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Change a key of the file, `KEY=VALUE` with a TOML value (repeatable), e.g.
        /// `physics.friction=0.5`, `force[0].at_s=3.1`, `robot[0].controller.config.gait.period_s=0.28`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<Assignment>,
        /// Run each follower as a `tandem-follower run` process and its scripted leader as
        /// `tandem-leader run`, over Zenoh on loopback, the simulator serving the robots.
        #[arg(long)]
        distributed: bool,
        /// With --distributed: print the processes' commands and wait for them to be started.
        #[arg(long, requires = "distributed")]
        wait: bool,
        /// With --distributed: the simulator's port (followers take the next ones).
        #[arg(long, default_value_t = 7450, requires = "distributed")]
        base_port: u16,
        /// With --distributed: mutual TLS between every process, with a team CA made for the
        /// run in OUT/pki, each follower obeying only its own leader's certificate.
        #[arg(long, requires = "distributed")]
        tls: bool,
        /// Serve each follower as a Go2 over DDS (a twin of the robot: its topics, types, QoS
        /// and CRC, at its 500 Hz of wall time) to `tandem-follower run --robot go2`; implies
        /// --distributed. The robots start lying, and each follower stands its robot up
        /// before the scenario's clock starts.
        #[arg(long)]
        go2_dds: bool,
        /// With --go2-dds: the network interface.
        #[arg(long, default_value = "lo", requires = "go2_dds")]
        iface: String,
        /// With --go2-dds: the first follower's DDS domain (each further one takes the next).
        #[arg(long, default_value_t = 1, requires = "go2_dds")]
        domain: u16,
        /// The live view: with --live, the run waits for a Foxglove client, then runs at real
        /// time (SIGINT ends it early, its files written).
        #[command(flatten)]
        live: tandem_shared::cli::LiveArgs,
    },
    /// Run a scenario's `[sweep]`: N randomized trials, each its own process, J at a time;
    /// writes OUT/trials.jsonl as trials end, then OUT/summary.json and OUT/report.html. Run
    /// again on the same OUT, it goes on where it stopped. Exit 0 done (whatever the trials'
    /// outcomes), 2 bad input, 3 could not run, 130 stopped by a signal.
    Sweep {
        /// The scenario file with a `[sweep]` table.
        file: PathBuf,
        /// Trials in the whole sweep (default the table's `trials`).
        #[arg(long)]
        trials: Option<u64>,
        /// The sweep's seed: trial i's parameters depend only on it and i.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The sweep's folder (this shard's, when sharded).
        #[arg(long)]
        out: PathBuf,
        /// Trials run at once (default: the machine's cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Run only shard I of K (trials with i mod K = I); default the environment's
        /// TANDEM_SHARD, else the whole sweep.
        #[arg(long, value_name = "I/K")]
        shard: Option<Shard>,
        /// Physics backend.
        #[arg(long, value_enum, default_value = "rapier")]
        backend: BackendArg,
        /// A trial's wall-clock limit [s] (default the table's `timeout_s`).
        #[arg(long)]
        timeout_s: Option<f64>,
    },
    /// Run the follower's tick again, open loop, on a recorded log's ticks (a run's run.mcap,
    /// or a follower's --record), with the log's configuration or another: writes OUT/run.mcap
    /// (the replayed commands and estimates), OUT/summary.json (how they compare with the
    /// log's, and with its ground truth) and OUT/NAME_replay.svg. Exit 0, 2 bad input (a log
    /// that is not replayable, cut off or corrupt), 3 could not write.
    Replay {
        /// The recorded log (MCAP).
        log: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// A follower configuration file over the log's (follower/follower.default.toml's keys).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// One configuration value over that, e.g. `--set gait.period_s=0.35` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Join the folders of a sweep's shards into one (OUT/trials.jsonl in trial order, and the
    /// report); refuses folders of different sweeps. Exit 0, 2 bad input, 3 could not write.
    SweepMerge {
        /// The shards' folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where the merged sweep goes.
        #[arg(long)]
        out: PathBuf,
    },
    /// Check a scenario file without running it.
    Validate {
        /// The scenario file (TOML).
        file: PathBuf,
    },
    /// `compare BEFORE AFTER`: whether the runs in folder AFTER behave as those in BEFORE (each
    /// holding NAME/summary.json per run): same passed and fell, every metric within 2 % or 1e-3
    /// of before; exit 0 the same, 1 something differs, 2 bad input. `compare FILE.toml…`: runs
    /// each scenario on rapier and on MuJoCo (into --out) and puts every metric side by side with
    /// its relative difference (also written to OUT/backends.md); exit 0, 2 bad input, 3 a run
    /// failed. Both print Markdown tables.
    Compare {
        /// Two folders of runs, or scenario files.
        #[arg(required = true)]
        paths: Vec<PathBuf>,
        /// With scenario files: where the runs go (default a folder under the system's temp).
        #[arg(long)]
        out: Option<PathBuf>,
        /// With folders: print every metric, not only those that differ.
        #[arg(long)]
        all: bool,
    },
    /// List the shipped scenarios.
    List {
        /// Folder to list (default: the shipped `scenarios/cases`).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    if let Err(e) = tandem_shared::transport::log_from_env() {
        return fail(2, &e);
    }
    match Cli::parse().command {
        Command::Run {
            file,
            out,
            backend,
            seed,
            set,
            distributed,
            wait,
            base_port,
            tls,
            go2_dds,
            iface,
            domain,
            live,
        } => {
            let scenario = match Scenario::from_file_with(&file, &set) {
                Ok(s) => s,
                Err(e) => return fail(2, &e),
            };
            let backend = match backend {
                BackendArg::Rapier => Backend::Rapier,
                BackendArg::Mujoco => Backend::Mujoco,
            };
            let distributed = (distributed || go2_dds).then(|| DistributedOptions {
                base_port,
                wait,
                tls,
                go2_dds: go2_dds.then_some(TwinOptions { interface: iface, domain }),
                ..DistributedOptions::default()
            });
            let options = RunOptions { backend, seed, out_dir: out, progress: true, distributed };
            let run = match live.options(&scenario.name()) {
                Ok(None) => runner::run(&scenario, &options),
                Ok(Some(live)) => match run_live(&scenario, &options, &live) {
                    Ok(run) => run,
                    Err(code) => return code,
                },
                Err(e) => return fail(2, &e),
            };
            match run {
                Ok(summary) => {
                    println!(
                        "{}: {} ({:.3} s simulated, {:.1}× real time)",
                        summary.scenario,
                        if summary.passed { "passed" } else { "FAILED" },
                        summary.sim_time_s,
                        summary.real_time_factor
                    );
                    for c in &summary.criteria {
                        let value = c.value.map_or("null".to_string(), |v| format!("{v:.6}"));
                        println!(
                            "  {} {} {} {} = {value}",
                            if c.ok { "ok  " } else { "FAIL" },
                            c.metric,
                            c.op,
                            c.threshold
                        );
                    }
                    if summary.fell {
                        println!("  a robot fell");
                    }
                    ExitCode::from(if summary.passed { 0 } else { 1 })
                }
                Err(e) => fail(e.exit_code(), &e),
            }
        }
        Command::Sweep { file, trials, seed, out, jobs, shard, backend, timeout_s } => {
            let shard = match shard
                .map(Ok)
                .or_else(|| std::env::var("TANDEM_SHARD").ok().map(|s| s.parse::<Shard>()))
            {
                None => Shard::WHOLE,
                Some(Ok(shard)) => shard,
                Some(Err(e)) => return fail(2, &format!("TANDEM_SHARD: {e}")),
            };
            let timeout = match timeout_s {
                Some(t) if !(t.is_finite() && t > 0.0) => {
                    return fail(2, &format!("--timeout-s {t}: expected a time > 0"));
                }
                t => t.map(Duration::from_secs_f64),
            };
            let runner = match std::env::current_exe() {
                Ok(path) => path,
                Err(e) => return fail(3, &format!("cannot find this executable: {e}")),
            };
            let options = SweepOptions {
                file,
                trials,
                seed,
                out,
                jobs: jobs.unwrap_or_else(|| {
                    std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
                }),
                shard,
                backend: backend.name().to_string(),
                timeout,
                runner,
                progress: true,
            };
            match sweep::run_sweep(&options) {
                Ok(summary) => {
                    print_sweep(&summary, &options.out);
                    ExitCode::SUCCESS
                }
                Err(e) => fail(e.exit_code(), &e),
            }
        }
        Command::Replay { log, out, config, set } => {
            let options = ReplayOptions { log, out_dir: out, config, overrides: set };
            match replay::replay(&options) {
                Ok(summary) => {
                    for (name, robot) in &summary.robots {
                        let c = &robot.commands;
                        println!(
                            "{name}: {} ticks replayed; commands {} of {} identical to the log's \
                             (largest difference {:.3e}); estimates {} of {} identical",
                            robot.ticks,
                            c.identical,
                            c.compared,
                            c.max_abs_diff,
                            robot.estimates.identical,
                            robot.estimates.compared
                        );
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => fail(e.exit_code(), &e),
            }
        }
        Command::SweepMerge { dirs, out } => match sweep::merge(&dirs, &out) {
            Ok((summary, missing)) => {
                if !missing.is_empty() {
                    eprintln!("warning: no folder for shard(s) {missing:?}");
                }
                print_sweep(&summary, &out);
                ExitCode::SUCCESS
            }
            Err(e) => fail(e.exit_code(), &e),
        },
        Command::Validate { file } => match Scenario::from_file(&file) {
            Ok(s) => {
                // A sweep's keys are checked on its first trial's draw, as `sweep` does.
                let sweep = s.sweep.as_ref().map(|sweep| {
                    Scenario::from_file_with(&file, &sweep.trial(0, 0).1).map(|_| sweep.vary.len())
                });
                if let Some(Err(e)) = sweep {
                    return fail(2, &e);
                }
                println!(
                    "{}: valid ({} robot(s), {} s, {} criteria{})",
                    file.display(),
                    s.robots.len(),
                    s.duration_s,
                    s.criteria.len(),
                    sweep.map_or(String::new(), |keys| format!(
                        ", a sweep of {} keys",
                        keys.unwrap_or(0)
                    ))
                );
                ExitCode::SUCCESS
            }
            Err(e) => fail(2, &e),
        },
        Command::Compare { paths, out, all } => {
            use tandem_scenarios::compare;
            if paths.iter().all(|p| p.extension().is_some_and(|e| e == "toml")) {
                let out = out.unwrap_or_else(|| {
                    std::env::temp_dir().join(format!("tandem-compare-{}", std::process::id()))
                });
                let pairs = match compare::across_backends(&paths, &out) {
                    Ok(pairs) => pairs,
                    Err(e) => return fail(e.exit_code(), &e),
                };
                let table = compare::backends_markdown(&pairs);
                let file = out.join("backends.md");
                if let Err(e) = std::fs::write(&file, &table) {
                    return fail(3, &format!("cannot write {}: {e}", file.display()));
                }
                print!("{table}");
                return ExitCode::SUCCESS;
            }
            let [before, after] = paths.as_slice() else {
                return fail(2, &"expected two folders of runs, or scenario files (FILE.toml)");
            };
            let (before, after) = match (compare::load(before), compare::load(after)) {
                (Ok(b), Ok(a)) => (b, a),
                (Err(e), _) | (_, Err(e)) => return fail(2, &e),
            };
            let rows = compare::compare(&before, &after, compare::Tolerance::default());
            print!("{}", compare::markdown(&rows, all));
            ExitCode::from(if rows.iter().all(|r| r.same()) { 0 } else { 1 })
        }
        Command::List { dir } => {
            let dir = dir.unwrap_or_else(catalog::cases_dir);
            match catalog::list(&dir) {
                Ok(entries) => {
                    for (path, description) in entries {
                        println!("{:<40} {description}", path.display());
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => fail(2, &e),
            }
        }
    }
}

/// The sweep's headline: trials, falls with their interval, and where the report is.
fn print_sweep(summary: &sweep::report::SweepSummary, out: &std::path::Path) {
    let [low, high] = summary.fall_rate_wilson95;
    println!(
        "{}: {} of {} trials recorded, {} fell ({:.2} %, 95 % interval {:.2}-{:.2} %), {} passed; report: {}",
        summary.scenario,
        summary.recorded,
        summary.trials,
        summary.falls,
        100.0 * summary.fall_rate,
        100.0 * low,
        100.0 * high,
        summary.passed,
        out.join("report.html").display()
    );
}

/// Runs `scenario` served live; the run's result, or how the process ends (the server could not
/// start, or SIGINT stopped the run: exit 130 once its files are written).
fn run_live(
    scenario: &tandem_scenarios::scenario::ValidScenario,
    options: &RunOptions,
    live: &tandem_shared::live::LiveOptions,
) -> Result<Result<tandem_scenarios::summary::Summary, runner::RunError>, ExitCode> {
    let mut server = tandem_shared::live::LiveServer::start(live).map_err(|e| fail(2, &e))?;
    let stop = tandem_shared::recorder::shutdown_flag().map_err(|e| fail(3, &e))?;
    // The address on standard output, for a program that started this one (port 0).
    println!("live: {}", server.url());
    let run =
        runner::run_live(scenario, options, runner::Live { server: &mut server, stop: &stop });
    let (published, dropped) = (server.published(), server.dropped());
    server.stop();
    eprintln!("live view: {published} messages published, {dropped} dropped");
    if stop.load(std::sync::atomic::Ordering::Relaxed) {
        if let Err(e) = &run {
            eprintln!("error: {e}");
        }
        eprintln!("stopped by a signal");
        return Err(ExitCode::from(130));
    }
    Ok(run)
}

fn fail(code: u8, error: &dyn std::fmt::Display) -> ExitCode {
    eprintln!("error: {error}");
    ExitCode::from(code)
}
