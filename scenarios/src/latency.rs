//! Command latency as the paper simulates it (Section V-A): round-trip times measured on the
//! robot, binned in 5 ms; on every simulation step the latest command is pushed at the front of
//! a buffer, a latency is drawn from the histogram, and the command that many steps old is the
//! one the motors get. Optionally an older command never replaces a newer one once applied.

use crate::random::Rng;
use crate::scenario::Latency;
use std::collections::VecDeque;

/// The latency model with its command buffer.
#[derive(Debug, Clone)]
pub struct LatencyLine<C> {
    cumulative: Vec<f64>,
    bin_s: f64,
    monotonic: bool,
    dt: f64,
    /// (issue step, command), newest first.
    buffer: VecDeque<(u64, C)>,
    last_applied: Option<u64>,
    rng: Rng,
}

impl<C: Clone> LatencyLine<C> {
    /// A line for time step `dt`.
    pub fn new(spec: &Latency, dt: f64, rng: Rng) -> Self {
        let total: f64 = spec.histogram.iter().sum();
        let mut acc = 0.0;
        let cumulative = spec
            .histogram
            .iter()
            .map(|w| {
                acc += w / total;
                acc
            })
            .collect();
        let capacity = (spec.histogram.len() as f64 * spec.bin_s / dt).ceil() as usize + 2;
        Self {
            cumulative,
            bin_s: spec.bin_s,
            monotonic: spec.monotonic,
            dt,
            buffer: VecDeque::with_capacity(capacity),
            last_applied: None,
            rng,
        }
    }

    /// Draws one latency [s]: a bin by its weight, uniform within the bin.
    pub fn sample_latency(&mut self) -> f64 {
        let u = self.rng.uniform();
        let bin = self.cumulative.iter().position(|c| u < *c).unwrap_or(self.cumulative.len() - 1);
        (bin as f64 + self.rng.uniform()) * self.bin_s
    }

    /// Pushes the command current at `step` and returns the one the robot receives, with the
    /// step it was issued at.
    pub fn step(&mut self, step: u64, latest: &C) -> (u64, C) {
        if self.buffer.len() == self.buffer.capacity() {
            self.buffer.pop_back();
        }
        self.buffer.push_front((step, latest.clone()));
        let age = (self.sample_latency() / self.dt).floor() as usize;
        let index = age.min(self.buffer.len() - 1);
        let mut chosen = index;
        if self.monotonic
            && let Some(last) = self.last_applied
            && self.buffer[index].0 < last
        {
            // Keep the newest command already applied.
            chosen = self.buffer.iter().position(|(s, _)| *s == last).unwrap_or(index);
        }
        let (issued, command) = self.buffer[chosen].clone();
        self.last_applied = Some(issued);
        (issued, command)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(histogram: Vec<f64>, monotonic: bool, seed: u64) -> LatencyLine<u64> {
        LatencyLine::new(&Latency { bin_s: 0.005, histogram, monotonic }, 0.001, Rng::new(seed, 9))
    }

    #[test]
    fn delays_follow_the_histogram() {
        // Weights of the 0-5, 5-10, 10-15 and 15-20 ms bins.
        let weights = vec![0.1, 0.5, 0.3, 0.1];
        let mut l = line(weights.clone(), false, 3);
        let n = 40_000u64;
        let mut counts = [0usize; 4];
        for step in 0..n {
            let (issued, command) = l.step(step, &step);
            assert_eq!(issued, command);
            if step > 100 {
                // The applied command is floor(latency / dt) steps old.
                let delay_s = (step - issued) as f64 * 0.001;
                counts[(delay_s / 0.005) as usize] += 1;
            }
        }
        let total: usize = counts.iter().sum();
        // Pearson's χ² with 3 degrees of freedom; 16.27 is the 0.1 % critical value.
        let chi2: f64 = counts
            .iter()
            .zip(&weights)
            .map(|(c, w)| {
                let expected = w * total as f64;
                (*c as f64 - expected).powi(2) / expected
            })
            .sum();
        assert!(chi2 < 16.27, "χ² = {chi2}, counts {counts:?}");
    }

    #[test]
    fn monotonic_lines_never_go_back_in_time() {
        let mut plain = line(vec![1.0, 1.0, 1.0, 1.0], false, 5);
        let mut mono = line(vec![1.0, 1.0, 1.0, 1.0], true, 5);
        let (mut back_plain, mut last_plain, mut last_mono) = (0, 0, 0);
        for step in 0..5000 {
            let (p, _) = plain.step(step, &step);
            let (m, _) = mono.step(step, &step);
            if p < last_plain {
                back_plain += 1;
            }
            assert!(m >= last_mono, "monotonic line went from {last_mono} back to {m}");
            last_plain = p;
            last_mono = m;
        }
        assert!(back_plain > 100, "the plain line reorders ({back_plain} times)");
    }

    #[test]
    fn zero_latency_passes_commands_through() {
        let mut l = line(vec![1.0], false, 1);
        l.bin_s = 1e-9;
        for step in 0..10 {
            assert_eq!(l.step(step, &step).0, step);
        }
    }
}
