//! The `[sweep]` table of a scenario file: which keys each trial draws, and from what.
//!
//! ```toml
//! [sweep]
//! trials = 1000                 # the default of --trials
//! timeout_s = 300               # a trial's wall-clock limit
//! worst_by = "push_recovery_time_max_s"
//!
//! [sweep.vary]
//! "physics.friction" = { uniform = [0.4, 1.0] }
//! "force[0].direction_deg" = { uniform = [0.0, 360.0] }
//! "sensors.noise.gyro_radps" = { log_uniform = [0.001, 0.01] }
//! "robot[0].yaw_rad" = { normal = [0.0, 0.5] }
//! "latency.histogram" = { choice = [[1.0], [0.8, 0.15, 0.04, 0.01]] }
//! "hand.stiffness_npm" = { grid = [400.0, 800.0, 1600.0] }
//! ```
//!
//! Trial i's values depend only on the sweep's seed S and i: its run seed is drawn from (S, i)
//! and each random key from (that seed, the key's name), so adding a key changes no other
//! key's draws, and any shard computes any trial alone. Grid keys take every combination in
//! turn (trial i takes combination i mod their product, the first key varying slowest).

use crate::overrides::Assignment;
use crate::random::Rng;
use serde::Deserialize;
use std::collections::BTreeMap;

/// The `[sweep]` table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Trials when `--trials` is not given.
    #[serde(default)]
    pub trials: Option<u64>,
    /// A trial's wall-clock limit [s]; default 60 s plus 10 s per simulated second.
    #[serde(default)]
    pub timeout_s: Option<f64>,
    /// The metric that ranks the worst trials in the report (higher is worse).
    #[serde(default)]
    pub worst_by: Option<String>,
    /// Parameters to plot the fall rate against (default every numeric one).
    #[serde(default)]
    pub plot: Vec<String>,
    /// Metrics whose distribution the report plots (default `worst_by`, else the criteria's).
    #[serde(default)]
    pub distribution: Vec<String>,
    /// What each key is drawn from, by key (`crate::overrides` says how keys are written).
    pub vary: BTreeMap<String, Draw>,
}

/// Where one key's value comes from.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Draw {
    /// Uniform on `[low, high)`.
    Uniform([f64; 2]),
    /// Gaussian `[mean, standard deviation]`.
    Normal([f64; 2]),
    /// Uniform in the logarithm on `[low, high)`, 0 < low.
    LogUniform([f64; 2]),
    /// One of the values, each as likely.
    Choice(Vec<toml::Value>),
    /// Every value in turn, combined with the other grid keys.
    Grid(Vec<toml::Value>),
}

impl Draw {
    fn check(&self) -> Result<(), String> {
        let ordered = |[low, high]: [f64; 2]| low.is_finite() && high.is_finite() && low < high;
        match self {
            Draw::Uniform(range) if ordered(*range) => Ok(()),
            Draw::Uniform(_) => Err("uniform needs finite [low, high] with low < high".into()),
            Draw::Normal([mean, sd]) if mean.is_finite() && sd.is_finite() && *sd > 0.0 => Ok(()),
            Draw::Normal(_) => Err("normal needs a finite [mean, sd] with sd > 0".into()),
            Draw::LogUniform(range) if ordered(*range) && range[0] > 0.0 => Ok(()),
            Draw::LogUniform(_) => Err("log_uniform needs [low, high] with 0 < low < high".into()),
            Draw::Choice(v) | Draw::Grid(v) if !v.is_empty() => Ok(()),
            Draw::Choice(_) | Draw::Grid(_) => {
                Err("choice and grid need at least one value".into())
            }
        }
    }
}

/// FNV-1a 64 of a key's name: the stream its draws take.
fn stream(key: &str) -> u64 {
    crate::summary::fnv1a(key.as_bytes())
}

/// Trial `trial`'s run seed in the sweep seeded `seed`.
pub fn trial_seed(seed: u64, trial: u64) -> u64 {
    Rng::new(seed, trial).next_u64()
}

impl SweepSpec {
    /// Checks every draw; `Err` is `(key, problem)`.
    pub fn check(&self) -> Result<(), (String, String)> {
        if self.vary.is_empty() {
            return Err(("sweep.vary".into(), "a sweep needs at least one key to vary".into()));
        }
        if let Some(t) = self.timeout_s
            && !(t.is_finite() && t > 0.0)
        {
            return Err(("sweep.timeout_s".into(), format!("{t}: expected a time > 0")));
        }
        for (key, draw) in &self.vary {
            draw.check().map_err(|p| (format!("sweep.vary.\"{key}\""), p))?;
            format!("{key}=0").parse::<Assignment>().map_err(|e| (e.key, e.problem))?;
        }
        Ok(())
    }

    /// The keys drawn, in the order trials list them.
    pub fn parameters(&self) -> Vec<String> {
        self.vary.keys().cloned().collect()
    }

    /// Trial `trial`'s run seed and assignments in the sweep seeded `seed`.
    pub fn trial(&self, seed: u64, trial: u64) -> (u64, Vec<Assignment>) {
        let run_seed = trial_seed(seed, trial);
        let grid_sizes: Vec<u64> = self
            .vary
            .values()
            .filter_map(|d| match d {
                Draw::Grid(values) => Some(values.len() as u64),
                _ => None,
            })
            .collect();
        // Mixed radix, the first grid key the most significant digit.
        let mut place = grid_sizes.iter().product::<u64>();
        let mut point = trial % place.max(1);
        let assignments = self
            .vary
            .iter()
            .map(|(key, draw)| {
                let mut rng = Rng::new(run_seed, stream(key));
                let value = match draw {
                    Draw::Uniform([low, high]) => {
                        toml::Value::Float(low + (high - low) * rng.uniform())
                    }
                    Draw::Normal([mean, sd]) => toml::Value::Float(mean + sd * rng.normal()),
                    Draw::LogUniform([low, high]) => {
                        let (a, b) = (low.ln(), high.ln());
                        toml::Value::Float((a + (b - a) * rng.uniform()).exp())
                    }
                    Draw::Choice(values) => {
                        let pick = (rng.uniform() * values.len() as f64) as usize;
                        values[pick.min(values.len() - 1)].clone()
                    }
                    Draw::Grid(values) => {
                        place /= values.len() as u64;
                        let digit = point / place;
                        point %= place;
                        values[digit as usize].clone()
                    }
                };
                Assignment { key: key.clone(), value }
            })
            .collect();
        (run_seed, assignments)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(vary: &str) -> SweepSpec {
        toml::from_str(&format!("[vary]\n{vary}")).unwrap()
    }

    fn floats(spec: &SweepSpec, key: &str, trials: u64) -> Vec<f64> {
        (0..trials)
            .map(|i| {
                let (_, a) = spec.trial(7, i);
                a.iter().find(|a| a.key == key).unwrap().value.as_float().unwrap()
            })
            .collect()
    }

    #[test]
    fn a_trial_depends_only_on_the_seed_and_its_index() {
        let s =
            spec("\"physics.friction\" = { uniform = [0.4, 1.0] }\n\"a.b\" = { normal = [0, 1] }");
        assert_eq!(s.trial(7, 41), s.trial(7, 41));
        assert_ne!(s.trial(7, 41).1, s.trial(7, 42).1);
        assert_ne!(s.trial(7, 41).1, s.trial(8, 41).1);
        // Adding a key leaves the others' draws as they were.
        let more = spec(
            "\"physics.friction\" = { uniform = [0.4, 1.0] }\n\"a.b\" = { normal = [0, 1] }\n\
             \"c\" = { log_uniform = [1, 10] }",
        );
        assert_eq!(floats(&s, "physics.friction", 50), floats(&more, "physics.friction", 50));
    }

    #[test]
    fn draws_follow_their_distributions() {
        let n = 4000;
        let s = spec(
            "u = { uniform = [0.4, 1.0] }\nn = { normal = [2.0, 0.5] }\n\
             l = { log_uniform = [0.001, 0.1] }",
        );
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let u = floats(&s, "u", n);
        assert!(u.iter().all(|x| (0.4..1.0).contains(x)));
        // Mean 0.7, standard error 0.6/√12/√n ≈ 0.0027.
        assert!((mean(&u) - 0.7).abs() < 0.011, "{}", mean(&u));
        let g = floats(&s, "n", n);
        let sd = (g.iter().map(|x| (x - mean(&g)).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!((mean(&g) - 2.0).abs() < 0.03 && (sd - 0.5).abs() < 0.03, "{} {sd}", mean(&g));
        // Log-uniform: each decade as likely.
        let l = floats(&s, "l", n);
        let low_decade = l.iter().filter(|x| **x < 0.01).count() as f64 / n as f64;
        assert!(l.iter().all(|x| (0.001..0.1).contains(x)) && (low_decade - 0.5).abs() < 0.04);
    }

    #[test]
    fn grids_take_every_combination_in_turn_and_choices_every_value() {
        let s = spec(
            "a = { grid = [1, 2, 3] }\nb = { grid = [\"x\", \"y\"] }\nc = { choice = [10, 20] }",
        );
        let value = |i: u64, key: &str| {
            s.trial(3, i).1.into_iter().find(|a| a.key == key).unwrap().value.to_string()
        };
        let combos: Vec<String> = (0..6).map(|i| value(i, "a") + &value(i, "b")).collect();
        assert_eq!(combos, ["1\"x\"", "1\"y\"", "2\"x\"", "2\"y\"", "3\"x\"", "3\"y\""]);
        assert_eq!(value(6, "a") + &value(6, "b"), combos[0]);
        let tens = (0..200).filter(|&i| value(i, "c") == "10").count();
        assert!((70..130).contains(&tens), "{tens}");
    }

    #[test]
    fn bad_draws_and_keys_are_named() {
        for (vary, wanted) in [
            ("a = { uniform = [1.0, 0.5] }", "low < high"),
            ("a = { normal = [0.0, 0.0] }", "sd > 0"),
            ("a = { log_uniform = [0.0, 1.0] }", "0 < low"),
            ("a = { choice = [] }", "at least one"),
            ("\"a..b\" = { uniform = [0, 1] }", "expected names"),
        ] {
            let (key, problem) = spec(vary).check().unwrap_err();
            assert!(problem.contains(wanted), "{vary}: {key}: {problem}");
        }
        assert!(toml::from_str::<SweepSpec>("[vary]\na = { gauss = [0, 1] }").is_err());
    }
}
