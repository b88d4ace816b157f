//! Second-order Butterworth low-pass filters for joint positions, velocities and torques (paper
//! Section II-C: "a second order Butterworth filter was used").
//!
//! Coefficients by the bilinear transform with frequency pre-warping, so the −3 dB point sits
//! exactly at the cutoff: with K = tan(π f_c / f_s),
//! b = [K², 2K², K²] / n and a = [1, 2(K² − 1) / n, (1 − √2 K + K²) / n], n = 1 + √2 K + K².
//! Realised in transposed direct form II over N channels in fixed arrays: no allocation.

use crate::config::{ConfigError, check, non_negative};

/// The follower configuration's `[filters]` table: a Butterworth cutoff per joint signal, 0
/// leaving the signal unfiltered.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointFilterParams {
    /// Joint angles [Hz].
    pub joint_position_hz: f64,
    /// Joint rates [Hz].
    pub joint_velocity_hz: f64,
    /// Motor torques [Hz].
    pub joint_torque_hz: f64,
}

impl JointFilterParams {
    /// Rejects a cutoff a filter sampled at `rate_hz` cannot have, naming the key.
    pub fn validate(&self, rate_hz: f64) -> Result<(), ConfigError> {
        for (hz, key) in [
            (self.joint_position_hz, "filters.joint_position_hz"),
            (self.joint_velocity_hz, "filters.joint_velocity_hz"),
            (self.joint_torque_hz, "filters.joint_torque_hz"),
        ] {
            check(
                non_negative(hz) && hz < 0.5 * rate_hz,
                key,
                "expected 0 (off) or a cutoff below half the control rate",
            )?;
        }
        Ok(())
    }
}

/// Why a filter cannot be built.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "a Butterworth cutoff of {cutoff_hz} Hz needs 0 < cutoff < {nyquist_hz} Hz (half the {sample_hz} Hz sample rate)"
)]
pub struct CutoffError {
    /// The cutoff asked for.
    pub cutoff_hz: f64,
    /// The sample rate.
    pub sample_hz: f64,
    /// Half the sample rate.
    pub nyquist_hz: f64,
}

/// A second-order Butterworth low-pass filter over `N` independent channels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Butterworth2<const N: usize> {
    b: [f64; 3],
    a: [f64; 2],
    state: [[f64; 2]; N],
    primed: bool,
}

impl<const N: usize> Butterworth2<N> {
    /// A filter with cutoff `cutoff_hz` for samples at `sample_hz`.
    pub fn new(cutoff_hz: f64, sample_hz: f64) -> Result<Self, CutoffError> {
        let nyquist_hz = 0.5 * sample_hz;
        if !(cutoff_hz > 0.0 && cutoff_hz < nyquist_hz && sample_hz.is_finite()) {
            return Err(CutoffError { cutoff_hz, sample_hz, nyquist_hz });
        }
        let k = (std::f64::consts::PI * cutoff_hz / sample_hz).tan();
        let sqrt2 = std::f64::consts::SQRT_2;
        let n = 1.0 + sqrt2 * k + k * k;
        let b0 = k * k / n;
        Ok(Self {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) / n, (1.0 - sqrt2 * k + k * k) / n],
            state: [[0.0; 2]; N],
            primed: false,
        })
    }

    /// Sets every channel to the steady state of a constant input `x` (no start-up transient).
    pub fn reset(&mut self, x: &[f64; N]) {
        for (s, &x) in self.state.iter_mut().zip(x) {
            // Steady state of the transposed direct form II for y = x.
            s[0] = x * (1.0 - self.b[0]);
            s[1] = x * (self.b[2] - self.a[1]);
        }
        self.primed = true;
    }

    /// Filters one sample of every channel into `y`. The first sample primes the filter at its
    /// value, so a filter started on a standing robot does not ring.
    pub fn filter(&mut self, x: &[f64; N], y: &mut [f64; N]) {
        if !self.primed {
            self.reset(x);
        }
        for i in 0..N {
            let s = &mut self.state[i];
            let out = self.b[0] * x[i] + s[0];
            s[0] = self.b[1] * x[i] - self.a[0] * out + s[1];
            s[1] = self.b[2] * x[i] - self.a[1] * out;
            y[i] = out;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Steady-state amplitude of the response to a unit sine at `f` Hz.
    fn gain(cutoff: f64, f: f64) -> f64 {
        let fs = 500.0;
        let mut filter = Butterworth2::<1>::new(cutoff, fs).unwrap();
        let mut y = [0.0];
        let mut peak: f64 = 0.0;
        for k in 0..20_000 {
            let t = k as f64 / fs;
            filter.filter(&[(2.0 * std::f64::consts::PI * f * t).sin()], &mut y);
            if k > 15_000 {
                peak = peak.max(y[0].abs());
            }
        }
        peak
    }

    #[test]
    fn minus_three_decibels_at_the_cutoff_and_forty_per_decade_beyond() {
        assert!((gain(20.0, 20.0) - std::f64::consts::FRAC_1_SQRT_2).abs() < 2e-3);
        assert!((gain(20.0, 1.0) - 1.0).abs() < 1e-3, "pass band");
        // |H| = 1/√(1 + (f/f_c)^4) for the analog prototype; the bilinear map compresses
        // frequencies, so the digital filter attenuates at least that much.
        let g = gain(10.0, 100.0);
        assert!(g < 1.0 / (1.0f64 + 1e4).sqrt() && g > 0.001, "{g}");
    }

    #[test]
    fn constant_input_passes_unchanged_from_the_first_sample() {
        let mut filter = Butterworth2::<3>::new(5.0, 500.0).unwrap();
        let mut y = [0.0; 3];
        for _ in 0..100 {
            filter.filter(&[1.5, -0.2, 9.0], &mut y);
            assert!(
                (y[0] - 1.5).abs() < 1e-12
                    && (y[1] + 0.2).abs() < 1e-12
                    && (y[2] - 9.0).abs() < 1e-12,
                "{y:?}"
            );
        }
    }

    #[test]
    fn a_step_settles_without_overshooting_much() {
        let mut filter = Butterworth2::<1>::new(10.0, 500.0).unwrap();
        filter.reset(&[0.0]);
        let mut y = [0.0];
        let mut max: f64 = 0.0;
        for _ in 0..500 {
            filter.filter(&[1.0], &mut y);
            max = max.max(y[0]);
        }
        // A second-order Butterworth overshoots a step by 4.3 %.
        assert!((y[0] - 1.0).abs() < 1e-9 && max < 1.05 && max > 1.03, "{max}");
    }

    #[test]
    fn bad_cutoffs_are_refused() {
        assert!(Butterworth2::<1>::new(0.0, 500.0).is_err());
        assert!(Butterworth2::<1>::new(250.0, 500.0).is_err());
        let err = Butterworth2::<1>::new(300.0, 500.0).unwrap_err();
        assert!(err.to_string().contains("0 < cutoff < 250 Hz"), "{err}");
    }
}
