//! Robustness sweeps: many randomized trials of one scenario, drawn from its `[sweep]` table,
//! run in parallel on one machine and sharded across machines by the schedulers users have.
//!
//! `tandem-scenarios sweep FILE --trials N --seed S --out DIR [--jobs J] [--shard I/K]` runs
//! the trials i < N with i mod K = I, each as its own `tandem-scenarios run` process (so a
//! trial that crashes or hangs costs only itself), and writes `DIR/sweep.json`,
//! `DIR/trials.jsonl` (a line per trial as it ends) and the report (`summary.json`,
//! `report.html`, SVG plots). Run again on the same folder, it goes on where it stopped.
//! `sweep-merge` joins the shards' folders into one.

pub mod exec;
pub mod report;
pub mod results;
pub mod spec;

pub use exec::{SweepError, SweepOptions, merge, run_sweep};
pub use spec::{Draw, SweepSpec};
