//! The gait scheduler: which feet are on the ground, now and over the MPC horizon.
//!
//! A periodic gait has a period t_g, a stance fraction φ_st and a phase offset per leg; leg i is
//! in stance while ((φ − o_i) mod 1) < φ_st, φ the gait phase advancing by Δt / t_g. Trot pairs
//! the diagonals (FL+RR, FR+RL half a period apart). Both t_g and φ_st can change online (the
//! paper's Algorithm 1 adapts t_g); the phase is kept, so a change never teleports a foot from
//! swing to stance mid-step except where the new φ_st says so. Standing is all feet in stance.
//! Stand → trot starts at once at phase 0 (one diagonal lifts); trot → stand waits for the next
//! touchdown of the swinging pair, so no foot is put down early.

use crate::config::{ConfigError, check, non_negative};
use tandem_shared::robot::{LEG_COUNT, Leg};

/// Gait patterns (`gait.mode` in the configuration: `"stand"` or `"trot"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GaitMode {
    /// All four feet on the ground.
    Stand,
    /// Diagonal pairs alternate.
    Trot,
}

/// The follower configuration's `[gait]` table.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaitParams {
    /// The gait once started (`"trot"` or `"stand"`).
    pub mode: GaitMode,
    /// Seconds of standing before the gait starts.
    pub start_after_s: f64,
    /// Gait period t_g [s].
    pub period_s: f64,
    /// Stance fraction φ_st.
    pub stance_fraction: f64,
}

impl Default for GaitParams {
    fn default() -> Self {
        Self { mode: GaitMode::Trot, start_after_s: 0.5, period_s: 0.3, stance_fraction: 0.5 }
    }
}

impl GaitParams {
    /// Checks the start delay, period and stance fraction (the scheduler's clamps), naming the
    /// key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(non_negative(self.start_after_s), "gait.start_after_s", "expected ≥ 0")?;
        check((0.1..=2.0).contains(&self.period_s), "gait.period_s", "expected 0.1-2 s")?;
        check(
            (0.3..=0.9).contains(&self.stance_fraction),
            "gait.stance_fraction",
            "expected 0.3-0.9",
        )
    }
}

/// Where one leg is in its cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LegPhase {
    /// On the ground; progress through the stance in [0, 1).
    Stance(f64),
    /// In the air; progress through the swing in [0, 1).
    Swing(f64),
}

impl LegPhase {
    /// Whether the foot is scheduled on the ground.
    pub fn in_stance(self) -> bool {
        matches!(self, LegPhase::Stance(_))
    }
}

/// What the scheduler says of the gait this tick, which the contact detector and the estimator
/// weigh the measurements by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitSchedule {
    /// Each leg's scheduled phase.
    pub phases: [LegPhase; LEG_COUNT],
    /// All feet down for good (standing, not a trot's stance).
    pub standing: bool,
}

/// Trot phase offsets: FL and RR together, FR and RL half a period later.
pub const TROT_OFFSETS: [f64; LEG_COUNT] = [0.0, 0.5, 0.5, 0.0];

/// The gait scheduler.
#[derive(Debug, Clone, PartialEq)]
pub struct GaitScheduler {
    mode: GaitMode,
    requested: GaitMode,
    phase: f64,
    period_s: f64,
    stance_fraction: f64,
}

impl GaitScheduler {
    /// Standing, with the trot's period and stance fraction ready.
    pub fn new(period_s: f64, stance_fraction: f64) -> Self {
        let mut g = Self {
            mode: GaitMode::Stand,
            requested: GaitMode::Stand,
            phase: 0.0,
            period_s: 0.5,
            stance_fraction: 0.5,
        };
        g.set_period(period_s);
        g.set_stance_fraction(stance_fraction);
        g
    }

    /// The gait in force.
    pub fn mode(&self) -> GaitMode {
        self.mode
    }

    /// Asks for a gait; see the module doc for when it takes over.
    pub fn request(&mut self, mode: GaitMode) {
        self.requested = mode;
        if mode == GaitMode::Trot && self.mode == GaitMode::Stand {
            self.mode = GaitMode::Trot;
            self.phase = 0.0;
        }
    }

    /// Gait period t_g [s] (clamped to 0.1-2 s).
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Changes t_g online, keeping the phase.
    pub fn set_period(&mut self, period_s: f64) {
        if period_s.is_finite() {
            self.period_s = period_s.clamp(0.1, 2.0);
        }
    }

    /// Stance fraction φ_st (clamped to 0.3-0.9).
    pub fn stance_fraction(&self) -> f64 {
        self.stance_fraction
    }

    /// Changes φ_st online.
    pub fn set_stance_fraction(&mut self, fraction: f64) {
        if fraction.is_finite() {
            self.stance_fraction = fraction.clamp(0.3, 0.9);
        }
    }

    /// The gait phase φ in [0, 1).
    pub fn phase(&self) -> f64 {
        self.phase
    }

    /// Advances by `dt` seconds.
    pub fn step(&mut self, dt: f64) {
        if self.mode == GaitMode::Stand {
            return;
        }
        let previous = self.phase;
        self.phase = (self.phase + dt / self.period_s).rem_euclid(1.0);
        if self.requested == GaitMode::Stand {
            // Stop when a swinging pair has just touched down.
            let touchdowns = Leg::ALL.iter().any(|&leg| {
                let touchdown = (TROT_OFFSETS[leg.index()] + self.stance_fraction).rem_euclid(1.0);
                crossed(previous, self.phase, touchdown)
            });
            if touchdowns && self.all_touching_or_landing() {
                self.mode = GaitMode::Stand;
            }
        }
    }

    fn all_touching_or_landing(&self) -> bool {
        // With φ_st ≥ 0.5 a trot always has one pair down; once the other lands all four are.
        self.stance_fraction >= 0.5
            || Leg::ALL.iter().all(|&l| self.leg_phase_at(l, self.phase).in_stance())
    }

    /// Where `leg` is in its cycle now.
    pub fn leg_phase(&self, leg: Leg) -> LegPhase {
        self.leg_phase_at(leg, self.phase)
    }

    fn leg_phase_at(&self, leg: Leg, phase: f64) -> LegPhase {
        if self.mode == GaitMode::Stand {
            return LegPhase::Stance(0.0);
        }
        let local = (phase - TROT_OFFSETS[leg.index()]).rem_euclid(1.0);
        if local < self.stance_fraction {
            LegPhase::Stance(local / self.stance_fraction)
        } else {
            LegPhase::Swing((local - self.stance_fraction) / (1.0 - self.stance_fraction))
        }
    }

    /// Scheduled contacts of the four feet now.
    pub fn contacts(&self) -> [bool; LEG_COUNT] {
        Leg::ALL.map(|leg| self.leg_phase(leg).in_stance())
    }

    /// Duration of a stance and of a swing [s].
    pub fn durations(&self) -> (f64, f64) {
        (self.stance_fraction * self.period_s, (1.0 - self.stance_fraction) * self.period_s)
    }

    /// The predicted contact schedule: node k of `out` holds the contacts at k·dt from now
    /// (node 0 is now), as the MPC needs them. Allocation-free.
    pub fn predict(&self, dt: f64, out: &mut [[bool; LEG_COUNT]]) {
        for (k, node) in out.iter_mut().enumerate() {
            let phase = (self.phase + k as f64 * dt / self.period_s).rem_euclid(1.0);
            *node = Leg::ALL.map(|leg| self.leg_phase_at(leg, phase).in_stance());
        }
    }
}

/// Whether the circular phase went past `mark` moving from `from` to `to` (less than a turn).
fn crossed(from: f64, to: f64, mark: f64) -> bool {
    let travelled = (to - from).rem_euclid(1.0);
    let to_mark = (mark - from).rem_euclid(1.0);
    to_mark > 0.0 && to_mark <= travelled
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standing_is_all_feet_down() {
        let mut g = GaitScheduler::new(0.3, 0.5);
        g.step(0.1);
        assert_eq!(g.contacts(), [true; 4]);
        let mut schedule = [[false; 4]; 10];
        g.predict(0.03, &mut schedule);
        assert!(schedule.iter().all(|n| *n == [true; 4]));
    }

    #[test]
    fn trot_alternates_diagonals_with_the_stance_fraction() {
        let mut g = GaitScheduler::new(0.4, 0.5);
        g.request(GaitMode::Trot);
        let dt = 0.002;
        let mut stance_time = [0.0; 4];
        for _ in 0..2000 {
            let c = g.contacts();
            assert_eq!(c[0], c[3], "FL with RR");
            assert_eq!(c[1], c[2], "FR with RL");
            assert_ne!(c[0], c[1], "the diagonals alternate");
            for (t, on) in stance_time.iter_mut().zip(c) {
                if on {
                    *t += dt;
                }
            }
            g.step(dt);
        }
        for t in stance_time {
            assert!((t / 4.0 - 0.5).abs() < 0.01, "stance fraction {}", t / 4.0);
        }
    }

    #[test]
    fn the_prediction_is_what_the_schedule_will_be() {
        let mut g = GaitScheduler::new(0.3, 0.6);
        g.request(GaitMode::Trot);
        g.step(0.037);
        let mut schedule = [[false; 4]; 10];
        g.predict(0.03, &mut schedule);
        let mut later = g.clone();
        for node in &schedule {
            assert_eq!(*node, later.contacts());
            for _ in 0..15 {
                later.step(0.002);
            }
        }
    }

    #[test]
    fn changing_the_period_keeps_the_phase() {
        let mut g = GaitScheduler::new(0.3, 0.5);
        g.request(GaitMode::Trot);
        g.step(0.1);
        let phase = g.phase();
        g.set_period(0.5);
        assert_eq!(g.phase(), phase);
        g.step(0.05);
        assert!((g.phase() - (phase + 0.1)).abs() < 1e-12);
        g.set_period(f64::NAN);
        assert_eq!(g.period_s(), 0.5);
    }

    #[test]
    fn trot_to_stand_waits_for_a_touchdown() {
        let mut g = GaitScheduler::new(0.4, 0.5);
        g.request(GaitMode::Trot);
        g.step(0.05); // FR and RL in the air
        assert!(!g.contacts()[1]);
        g.request(GaitMode::Stand);
        let mut steps = 0;
        while g.mode() == GaitMode::Trot {
            g.step(0.002);
            steps += 1;
            assert!(steps < 200, "stands within a step");
        }
        // It stood when the swinging pair landed: 0.2 s (half a period) after liftoff.
        let t = 0.05 + steps as f64 * 0.002;
        assert!((t - 0.2).abs() < 0.003, "{t}");
        assert_eq!(g.contacts(), [true; 4]);
    }

    #[test]
    fn swing_and_stance_progress_run_from_zero_to_one() {
        let mut g = GaitScheduler::new(0.3, 0.5);
        g.request(GaitMode::Trot);
        let mut last = -1.0;
        for _ in 0..74 {
            if let LegPhase::Stance(p) = g.leg_phase(Leg::FrontLeft) {
                assert!(p > last && (0.0..1.0).contains(&p));
                last = p;
            }
            g.step(0.002);
        }
        assert!(matches!(g.leg_phase(Leg::FrontLeft), LegPhase::Stance(_)));
        g.step(0.004);
        assert!(matches!(g.leg_phase(Leg::FrontLeft), LegPhase::Swing(p) if p < 0.1));
    }
}
