//! Metrics of a run, accumulated sample by sample, named as docs/conventions.md, Interface 2
//! says: snake_case with an SI suffix, prefixed `<robot>.` when a scenario has several robots.

use std::collections::{BTreeMap, VecDeque};
use std::ops::{AddAssign, Div, SubAssign};

/// Running statistics of one signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    count: u64,
    sum: f64,
    sum_squares: f64,
    min: f64,
    max: f64,
}

impl Default for Stats {
    fn default() -> Self {
        Self { count: 0, sum: 0.0, sum_squares: 0.0, min: f64::INFINITY, max: f64::NEG_INFINITY }
    }
}

impl Stats {
    /// Adds a sample.
    pub fn add(&mut self, value: f64) {
        self.count += 1;
        self.sum += value;
        self.sum_squares += value * value;
        self.min = self.min.min(value);
        self.max = self.max.max(value);
    }

    /// Mean (`None` without samples).
    pub fn mean(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }

    /// Root mean square.
    pub fn rms(&self) -> Option<f64> {
        (self.count > 0).then(|| (self.sum_squares / self.count as f64).sqrt())
    }

    /// Smallest sample.
    pub fn min(&self) -> Option<f64> {
        (self.count > 0).then_some(self.min)
    }

    /// Largest sample.
    pub fn max(&self) -> Option<f64> {
        (self.count > 0).then_some(self.max)
    }
}

/// The mean of a signal over a trailing time window: a gait period's average, which a gait's
/// own sway does not move.
#[derive(Debug, Clone)]
pub struct WindowMean<T> {
    span_s: f64,
    samples: VecDeque<(f64, T)>,
    sum: T,
}

impl<T: Copy + AddAssign + SubAssign + Div<f64, Output = T>> WindowMean<T> {
    /// A window `span_s` long; `zero` is the signal's zero.
    pub fn new(span_s: f64, zero: T) -> Self {
        Self { span_s, samples: VecDeque::new(), sum: zero }
    }

    /// Adds the sample at `time_s` and returns the mean of the samples less than `span_s` old.
    pub fn add(&mut self, time_s: f64, value: T) -> T {
        self.samples.push_back((time_s, value));
        self.sum += value;
        while let Some(&(t0, v0)) = self.samples.front() {
            if time_s - t0 < self.span_s {
                break;
            }
            self.samples.pop_front();
            self.sum -= v0;
        }
        self.sum / self.samples.len() as f64
    }
}

/// Metric values by name; `None` when a metric has no finite value.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Metrics {
    values: BTreeMap<String, Option<f64>>,
}

impl Metrics {
    /// Records a metric; a non-finite value is stored as `None`.
    pub fn set(&mut self, name: impl Into<String>, value: Option<f64>) {
        self.values.insert(name.into(), value.filter(|v| v.is_finite()));
    }

    /// A metric's value.
    pub fn get(&self, name: &str) -> Option<Option<f64>> {
        self.values.get(name).copied()
    }

    /// All metrics in name order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, Option<f64>)> {
        self.values.iter().map(|(k, v)| (k.as_str(), *v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_match_closed_forms() {
        let mut s = Stats::default();
        assert_eq!(s.mean(), None);
        for v in [3.0, -4.0] {
            s.add(v);
        }
        assert_eq!(s.mean(), Some(-0.5));
        assert_eq!(s.rms(), Some((12.5f64).sqrt()));
        assert_eq!((s.min(), s.max()), (Some(-4.0), Some(3.0)));
    }

    #[test]
    fn a_window_mean_forgets_what_is_older_than_its_span() {
        let mut w = WindowMean::new(0.3, 0.0);
        assert_eq!(w.add(0.0, 3.0), 3.0);
        assert_eq!(w.add(0.1, 6.0), 4.5);
        // 0.3 s after the first sample it has left the window.
        assert_eq!(w.add(0.3, 9.0), 7.5);
    }

    #[test]
    fn non_finite_metrics_become_none() {
        let mut m = Metrics::default();
        m.set("a_m", Some(f64::NAN));
        m.set("b_m", Some(1.0));
        assert_eq!(m.get("a_m"), Some(None));
        assert_eq!(m.get("b_m"), Some(Some(1.0)));
        assert_eq!(m.get("c_m"), None);
    }
}
