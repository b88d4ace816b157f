//! Sweep throughput (criterion throughput, one element = one trial): trials of
//! `scenarios/sweeps/push-sweep.toml` with `--jobs 1` and `--jobs 2`, each trial a runner
//! process as in a real sweep (process start, scenario, MCAP and plots, the trial's line).
//! Trials per hour = elements per second × 3600; the scaling is the ratio of the two.
//! `cargo bench -p tandem-scenarios --bench sweep`.

#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::path::PathBuf;
use std::time::Duration;
use tandem_scenarios::sweep::results::Shard;
use tandem_scenarios::sweep::{SweepOptions, run_sweep};

/// Trials per measured sweep: a multiple of both job counts.
const TRIALS: u64 = 4;

fn sweep_throughput(c: &mut Criterion) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let base = std::env::temp_dir().join(format!("tandem-sweep-bench-{}", std::process::id()));
    let mut group = c.benchmark_group("push_sweep");
    group.sample_size(10).measurement_time(Duration::from_secs(60));
    group.throughput(Throughput::Elements(TRIALS));
    for jobs in [1, 2] {
        let mut run = 0u64;
        group.bench_function(format!("jobs_{jobs}"), |b| {
            b.iter(|| {
                // A fresh folder (and seed) each time: a sweep run again would resume, not run.
                run += 1;
                let out = base.join(format!("jobs-{jobs}-{run}"));
                let summary = run_sweep(&SweepOptions {
                    file: root.join("sweeps/push-sweep.toml"),
                    trials: Some(TRIALS),
                    seed: run,
                    out: out.clone(),
                    jobs,
                    shard: Shard::WHOLE,
                    backend: "rapier".into(),
                    timeout: None,
                    runner: env!("CARGO_BIN_EXE_tandem-scenarios").into(),
                    progress: false,
                })
                .expect("the sweep runs");
                assert_eq!(summary.recorded, TRIALS);
                let _ = std::fs::remove_dir_all(&out);
            })
        });
    }
    group.finish();
    let _ = std::fs::remove_dir_all(&base);
}

criterion_group!(benches, sweep_throughput);
criterion_main!(benches);
