//! `summary.json` (docs/conventions.md, Interface 2): a run's metrics from the simulator's ground
//! truth, its pass criteria judged on them, and the facts that identify the run (seed, backend,
//! versions, the log's digest).

use crate::criterion::PassCriterion;
use crate::metrics::{Metrics, Stats};
use crate::runner::RunError;
use crate::sim::RobotState;
use nalgebra::Vector3;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use tandem_follower::port::TickCounters;

/// One pass criterion with its outcome.
#[derive(Debug, Clone, Serialize)]
pub struct CriterionResult {
    /// Metric name.
    pub metric: String,
    /// `<`, `<=`, `>` or `>=`.
    pub op: &'static str,
    /// Threshold.
    pub threshold: f64,
    /// The metric's value (null when missing or not finite).
    pub value: Option<f64>,
    /// Whether it holds.
    pub ok: bool,
}

impl CriterionResult {
    /// Each of `criteria` judged on `metrics`: a missing or non-finite metric fails.
    pub fn judge(criteria: &[PassCriterion], metrics: &Metrics) -> Vec<Self> {
        criteria
            .iter()
            .map(|c| {
                let value = metrics.get(&c.metric).flatten();
                CriterionResult {
                    metric: c.metric.clone(),
                    op: c.op.symbol(),
                    threshold: c.threshold,
                    value,
                    ok: value.is_some_and(|v| c.holds(v)),
                }
            })
            .collect()
    }
}

/// Versions of what produced a run.
#[derive(Debug, Clone, Serialize)]
pub struct Versions {
    /// tandem's commit.
    pub tandem: String,
    /// The backend library.
    pub backend: String,
}

/// `summary.json` (docs/conventions.md, Interface 2).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The scenario file's stem.
    pub scenario: String,
    /// The scenario file as given.
    pub scenario_file: String,
    /// `rapier` or `mujoco`.
    pub backend: String,
    /// Seed used.
    pub seed: u64,
    /// Physics time step [s].
    pub dt_s: f64,
    /// Versions.
    pub versions: Versions,
    /// Simulated time [s].
    pub sim_time_s: f64,
    /// Wall-clock time [s].
    pub wall_time_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Whether any robot fell.
    pub fell: bool,
    /// Whether every criterion holds and no robot fell (unless a fall was expected).
    pub passed: bool,
    /// Metric values by name (null when not finite).
    pub metrics: BTreeMap<String, Option<f64>>,
    /// The criteria and their outcomes.
    pub criteria: Vec<CriterionResult>,
    /// FNV-1a 64 digest of `run.mcap`: equal for equal seeds.
    pub digest: String,
    /// Each controlled robot's controller counters at the end (ticks, fallbacks, MPC and QP
    /// failures, controlled stops), by robot name; robots whose controller reports none (a PD
    /// stand, motors off) are absent.
    pub controllers: BTreeMap<String, TickCounters>,
}

impl Summary {
    /// Writes `summary.json` into `dir` through a temporary name.
    pub fn write(&self, dir: &Path) -> Result<(), RunError> {
        let json = serde_json::to_string_pretty(self).expect("a summary serialises");
        write_atomically(&dir.join("summary.json"), json.as_bytes())
    }
}

/// One robot's trunk, from the ground truth, after the settling time and before any fall.
#[derive(Debug, Clone, Default)]
pub struct TrunkStats {
    height: Stats,
    tilt: Stats,
    speed: Stats,
    lateral_speed: Stats,
    foot_force: Stats,
}

impl TrunkStats {
    /// Takes one truth sample: the state and the sum of the feet's normal forces [N].
    pub fn add(&mut self, state: &RobotState, foot_force_sum_n: f64) {
        let c = &state.config;
        let v: Vector3<f64> = state.world_linear_velocity();
        self.height.add(c.position.z);
        self.tilt.add((c.orientation * Vector3::z()).z.clamp(-1.0, 1.0).acos());
        self.speed.add(v.xy().norm());
        self.lateral_speed.add(v.y.abs());
        self.foot_force.add(foot_force_sum_n);
    }

    /// The metrics, each name after `prefix` (`NAME.` in a team, empty alone).
    pub fn write(&self, prefix: &str, metrics: &mut Metrics) {
        let p = prefix;
        metrics.set(format!("{p}base_height_mean_m"), self.height.mean());
        metrics.set(format!("{p}base_height_min_m"), self.height.min());
        metrics.set(format!("{p}tilt_max_rad"), self.tilt.max());
        metrics.set(format!("{p}speed_max_mps"), self.speed.max());
        metrics.set(format!("{p}lateral_speed_max_mps"), self.lateral_speed.max());
        metrics.set(format!("{p}foot_force_sum_mean_n"), self.foot_force.mean());
    }
}

/// Writes a file through a temporary name, so that a reader never sees half of it.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|source| RunError::Output { path: path.to_path_buf(), source })
}

/// FNV-1a, 64 bits: a stable digest (std's hasher may change between Rust releases).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::criterion::Op;

    #[test]
    fn a_criterion_holds_only_on_a_present_finite_value_that_meets_it() {
        let criterion =
            |metric: &str| PassCriterion { metric: metric.into(), op: Op::Less, threshold: 0.1 };
        let mut metrics = Metrics::default();
        metrics.set("low", Some(0.05));
        metrics.set("high", Some(0.2));
        metrics.set("not_finite", None);
        let names = ["low", "high", "not_finite", "absent"];
        let results = CriterionResult::judge(&names.map(criterion), &metrics);
        let ok: Vec<bool> = results.iter().map(|r| r.ok).collect();
        assert_eq!(ok, [true, false, false, false]);
        assert_eq!(results[1].value, Some(0.2));
        assert_eq!(results[3].value, None);
    }

    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x85944171f73967e8);
    }
}
