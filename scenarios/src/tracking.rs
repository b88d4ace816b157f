//! Locomotion metrics of one robot (docs/conventions.md, Interface 2): how well it follows its
//! command, how far it drifts, and how fast pushes move it.
//!
//! - `vel_tracking_rms_mps`: RMS over samples after `tracking_after_s` of ‖v̄ − v_cmd‖, with v̄ the
//!   ground-truth trunk-origin velocity in the yaw-only heading frame averaged over the last gait
//!   period, and v_cmd the command's (x, y) at that time (zero without a command script).
//! - `yaw_rate_tracking_rms_radps`: the same for the yaw rate.
//! - `base_drift_m`: the largest horizontal distance of the trunk origin from where it was at the
//!   settle time;
//! - `lateral_escape_m`: the largest distance along world y from there (a robot sliding past an
//!   obstacle ahead of it).
//! - `max_push_velocity_mps`: the largest trunk speed along a push's horizontal direction, from
//!   the push's start to one second after it ends (absent without pushes).
//! - `push_recovery_time_max_s`: over the pushes that end (a push: an unbroken stretch of
//!   scripted force on the trunk), the longest time from a push's end until v̄ is back within
//!   [`RECOVERED_MPS`] of the command; missing when a push never recovers (before the next
//!   push or the end of the run), absent when no push ends.
//! - `push_drift_max_m`: over the same pushes, the largest horizontal distance the trunk origin
//!   moved from a push's start to its recovery.
//!
//! From a controller's telemetry (the follower's), from `tracking_after_s` on:
//! - `force_rmse_xy_n`, `force_rmse_z_n`: RMS error of its estimated external force on the trunk
//!   against the true one (the runner passes the scripted force plus the weight of a payload
//!   the controller's model does not carry), horizontally (vector norm) and vertically;
//! - `force_rmse_m_n`: the same along m̂ = (x̂ + ŷ)/√2 (the paper's push-pull direction);
//! - `height_adaptation_outside_push_m`: the largest change of its target base height from the
//!   first one, outside the windows from a push's start to two seconds after it (missing when
//!   no sample falls outside them);
//! - `height_error_mean_m`: the mean of its target base height less the true trunk-origin
//!   height (positive: the trunk sags below its target);
//! - `min_obstacle_distance_m`: the smallest distance to an obstacle its CBF saw (its own
//!   belief; the true clearance is [`crate::clearance`]'s);
//! - `controlled_stops`: how many times it entered a controlled stop (a force beyond what its
//!   feet can resist), counted over the whole run.

use crate::metrics::{Metrics, Stats, WindowMean};
use nalgebra::{Rotation2, Vector2, Vector3};
use tandem_follower::port::Telemetry;
use tandem_shared::command::VelocityCommand;

/// How long after a push its effect is still attributed to it [s].
const PUSH_EFFECT_S: f64 = 1.0;
/// How long after a push a height adaptation is expected [s].
const PUSH_RECOVERY_S: f64 = 2.0;
/// A push is recovered from once v̄ is this close to the command [m/s].
pub const RECOVERED_MPS: f64 = 0.1;

/// One ground-truth sample of a robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// Time [s].
    pub time_s: f64,
    /// Trunk-origin position (G) [m].
    pub position: Vector3<f64>,
    /// Trunk-origin velocity (G) [m/s].
    pub velocity: Vector3<f64>,
    /// Heading [rad].
    pub yaw: f64,
    /// Yaw rate (world z) [rad/s].
    pub yaw_rate: f64,
}

/// Where the tracking stands with respect to pushes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
enum PushPhase {
    /// No push, or the last one recovered.
    #[default]
    None,
    /// A push is on; it started with the trunk origin at `start`.
    Pushed { start: Vector2<f64> },
    /// A push ended at `ended_s`; the trunk has not yet recovered.
    Recovering { start: Vector2<f64>, ended_s: f64 },
}

/// The accumulator.
#[derive(Debug, Clone)]
pub struct Tracking {
    after_s: f64,
    settle_s: f64,
    /// v̄ and the mean yaw rate: (x, y, yaw rate).
    window: WindowMean<Vector3<f64>>,
    velocity_error: Stats,
    yaw_rate_error: Stats,
    origin: Option<Vector2<f64>>,
    drift: Stats,
    lateral: Stats,
    push: Option<(Vector2<f64>, f64)>,
    push_velocity: Stats,
    last_push_s: Option<f64>,
    force_now: bool,
    push_phase: PushPhase,
    recovery_time: Stats,
    push_drift: Stats,
    unrecovered: u32,
    force_xy: Stats,
    force_z: Stats,
    force_m: Stats,
    nominal_height: Option<f64>,
    height_outside_push: Stats,
    height_error: Stats,
    obstacle: Stats,
    stopped: bool,
    controlled_stops: u32,
    telemetry: bool,
}

impl Tracking {
    /// Tracking from `after_s`, drift from `settle_s`, averaging over `averaging_s`.
    pub fn new(after_s: f64, settle_s: f64, averaging_s: f64) -> Self {
        Self {
            after_s,
            settle_s,
            window: WindowMean::new(averaging_s, Vector3::zeros()),
            velocity_error: Stats::default(),
            yaw_rate_error: Stats::default(),
            origin: None,
            drift: Stats::default(),
            lateral: Stats::default(),
            push: None,
            push_velocity: Stats::default(),
            last_push_s: None,
            force_now: false,
            push_phase: PushPhase::None,
            recovery_time: Stats::default(),
            push_drift: Stats::default(),
            unrecovered: 0,
            force_xy: Stats::default(),
            force_z: Stats::default(),
            force_m: Stats::default(),
            nominal_height: None,
            height_outside_push: Stats::default(),
            height_error: Stats::default(),
            obstacle: Stats::default(),
            stopped: false,
            controlled_stops: 0,
            telemetry: false,
        }
    }

    /// A force acting on the trunk during the step from `time_s` (world frame).
    pub fn pushed(&mut self, time_s: f64, force: &Vector3<f64>) {
        let horizontal = force.xy();
        if horizontal.norm() > 0.0 {
            self.force_now = true;
            self.push = Some((horizontal.normalize(), time_s + PUSH_EFFECT_S));
            self.last_push_s = Some(time_s);
        }
    }

    /// Adds a controller's telemetry at `time_s` with the true external force on the trunk then
    /// and the true trunk-origin height.
    pub fn observe(
        &mut self,
        time_s: f64,
        telemetry: &Telemetry,
        applied: &Vector3<f64>,
        true_height_m: f64,
    ) {
        self.telemetry = true;
        // The first finite target height: a follower in another process reports its gait
        // state apart from its first telemetry, which leaves the height unknown until then.
        if self.nominal_height.is_none() && telemetry.target_height_m.is_finite() {
            self.nominal_height = Some(telemetry.target_height_m);
        }
        let pushed = self.last_push_s.is_some_and(|p| time_s - p <= PUSH_RECOVERY_S);
        self.controlled_stops += u32::from(telemetry.controlled_stop && !self.stopped);
        self.stopped = telemetry.controlled_stop;
        if time_s < self.after_s {
            return;
        }
        let error = telemetry.base_force - applied;
        self.force_xy.add(error.xy().norm());
        self.force_z.add(error.z);
        self.force_m.add(error.xy().dot(&Vector2::new(1.0, 1.0).normalize()));
        if telemetry.target_height_m.is_finite() {
            self.height_error.add(telemetry.target_height_m - true_height_m);
        }
        if let Some(nominal) = self.nominal_height
            && !pushed
            && telemetry.target_height_m.is_finite()
        {
            self.height_outside_push.add((telemetry.target_height_m - nominal).abs());
        }
        if telemetry.obstacle_distance_m.is_finite() {
            self.obstacle.add(telemetry.obstacle_distance_m);
        }
    }

    /// Adds a ground-truth sample with the command in force.
    pub fn sample(&mut self, s: &TruthSample, command: VelocityCommand) {
        let heading = Rotation2::new(-s.yaw) * s.velocity.xy();
        let mean = self.window.add(s.time_s, Vector3::new(heading.x, heading.y, s.yaw_rate));
        let wanted = Vector2::new(command.vx, command.vy);
        let velocity_error = (mean.xy() - wanted).norm();
        if s.time_s >= self.after_s {
            self.velocity_error.add(velocity_error);
            self.yaw_rate_error.add(mean.z - command.yaw_rate);
        }
        self.push_phase = match (std::mem::take(&mut self.force_now), self.push_phase) {
            (true, PushPhase::Recovering { .. }) => {
                // A new push before the last one recovered.
                self.unrecovered += 1;
                PushPhase::Pushed { start: s.position.xy() }
            }
            (true, PushPhase::None) => PushPhase::Pushed { start: s.position.xy() },
            (true, pushed) => pushed,
            (false, PushPhase::Pushed { start }) => {
                PushPhase::Recovering { start, ended_s: s.time_s }
            }
            (false, PushPhase::Recovering { start, ended_s })
                if velocity_error <= RECOVERED_MPS =>
            {
                self.recovery_time.add(s.time_s - ended_s);
                self.push_drift.add((s.position.xy() - start).norm());
                PushPhase::None
            }
            (false, phase) => phase,
        };
        if s.time_s >= self.settle_s {
            let origin = *self.origin.get_or_insert(s.position.xy());
            self.drift.add((s.position.xy() - origin).norm());
            self.lateral.add((s.position.y - origin.y).abs());
        }
        if let Some((direction, until)) = self.push {
            if s.time_s <= until {
                self.push_velocity.add(s.velocity.xy().dot(&direction));
            } else {
                self.push = None;
            }
        }
    }

    /// Writes the metrics with the robot's name prefix.
    pub fn write(&self, prefix: &str, metrics: &mut Metrics) {
        metrics.set(format!("{prefix}vel_tracking_rms_mps"), self.velocity_error.rms());
        metrics.set(format!("{prefix}yaw_rate_tracking_rms_radps"), self.yaw_rate_error.rms());
        metrics.set(format!("{prefix}base_drift_m"), self.drift.max());
        metrics.set(format!("{prefix}lateral_escape_m"), self.lateral.max());
        if self.push_velocity.max().is_some() {
            metrics.set(format!("{prefix}max_push_velocity_mps"), self.push_velocity.max());
        }
        let unrecovered =
            self.unrecovered + u32::from(matches!(self.push_phase, PushPhase::Recovering { .. }));
        if unrecovered > 0 || self.recovery_time.max().is_some() {
            let recovered = |v: Option<f64>| v.filter(|_| unrecovered == 0);
            metrics.set(
                format!("{prefix}push_recovery_time_max_s"),
                recovered(self.recovery_time.max()),
            );
            metrics.set(format!("{prefix}push_drift_max_m"), recovered(self.push_drift.max()));
        }
        if self.telemetry {
            metrics.set(format!("{prefix}force_rmse_xy_n"), self.force_xy.rms());
            metrics.set(format!("{prefix}force_rmse_z_n"), self.force_z.rms());
            metrics.set(format!("{prefix}force_rmse_m_n"), self.force_m.rms());
            metrics.set(
                format!("{prefix}height_adaptation_outside_push_m"),
                self.height_outside_push.max(),
            );
            metrics.set(format!("{prefix}height_error_mean_m"), self.height_error.mean());
            metrics.set(format!("{prefix}controlled_stops"), Some(self.controlled_stops.into()));
            if self.obstacle.min().is_some() {
                metrics.set(format!("{prefix}min_obstacle_distance_m"), self.obstacle.min());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, v: Vector3<f64>, yaw: f64, yaw_rate: f64) -> TruthSample {
        TruthSample { time_s: t, position: v * t, velocity: v, yaw, yaw_rate }
    }

    #[test]
    fn a_perfect_follower_tracks_with_zero_error_in_any_heading() {
        let mut tracking = Tracking::new(0.5, 0.0, 0.3);
        let yaw: f64 = 2.0;
        // Walking 0.5 m/s forward in its own frame while facing `yaw`.
        let v = Vector3::new(0.5 * yaw.cos(), 0.5 * yaw.sin(), 0.0);
        for k in 0..1000 {
            tracking.sample(
                &sample(k as f64 * 0.002, v, yaw, 0.3),
                VelocityCommand { vx: 0.5, vy: 0.0, yaw_rate: 0.3 },
            );
        }
        let mut m = Metrics::default();
        tracking.write("", &mut m);
        assert!(m.get("vel_tracking_rms_mps").unwrap().unwrap() < 1e-12);
        assert!(m.get("yaw_rate_tracking_rms_radps").unwrap().unwrap() < 1e-12);
        let drift = m.get("base_drift_m").unwrap().unwrap();
        assert!((drift - 0.5 * 1.998).abs() < 1e-9, "{drift}");
        assert_eq!(m.get("max_push_velocity_mps"), None);
    }

    #[test]
    fn a_gait_period_oscillation_averages_out_but_an_offset_does_not() {
        let mut tracking = Tracking::new(1.0, 0.0, 0.3);
        for k in 0..3000 {
            let t = k as f64 * 0.001;
            // 0.2 m/s sway at the gait frequency plus a 0.05 m/s error.
            let vx = 0.55 + 0.2 * (std::f64::consts::TAU * t / 0.3).sin();
            tracking.sample(
                &sample(t, Vector3::new(vx, 0.0, 0.0), 0.0, 0.0),
                VelocityCommand { vx: 0.5, vy: 0.0, yaw_rate: 0.0 },
            );
        }
        let mut m = Metrics::default();
        tracking.write("go2.", &mut m);
        let rms = m.get("go2.vel_tracking_rms_mps").unwrap().unwrap();
        assert!((rms - 0.05).abs() < 2e-3, "{rms}");
    }

    #[test]
    fn push_velocity_is_taken_along_the_push_for_a_second() {
        let mut tracking = Tracking::new(0.0, 0.0, 0.3);
        tracking.pushed(1.0, &Vector3::new(0.0, 50.0, 0.0));
        for (t, vy) in [(1.1, 1.2), (1.5, -0.3), (2.5, 3.0)] {
            tracking
                .sample(&sample(t, Vector3::new(2.0, vy, 0.0), 0.0, 0.0), VelocityCommand::STOP);
        }
        let mut m = Metrics::default();
        tracking.write("", &mut m);
        // 3.0 m/s at 2.5 s is past the push's second; 2.0 m/s along x is not along the push.
        assert_eq!(m.get("max_push_velocity_mps"), Some(Some(1.2)));
    }

    #[test]
    fn the_height_adaptation_counts_from_the_first_known_target_height() {
        let mut tracking = Tracking::new(0.0, 0.0, 0.3);
        let mut telemetry = Telemetry::unknown();
        // A remote follower's first telemetry, before its gait state: the height is unknown.
        tracking.observe(0.1, &telemetry, &Vector3::zeros(), 0.3);
        for (t, height) in [(0.2, 0.30), (0.3, 0.28), (0.4, 0.30)] {
            telemetry.target_height_m = height;
            tracking.observe(t, &telemetry, &Vector3::zeros(), 0.29);
        }
        let mut m = Metrics::default();
        tracking.write("", &mut m);
        let adaptation = m.get("height_adaptation_outside_push_m").flatten().unwrap();
        assert!((adaptation - 0.02).abs() < 1e-12, "{adaptation}");
        // Targets 0.30, 0.28, 0.30 against a trunk at 0.29: a mean sag of 0.0033 m.
        let error = m.get("height_error_mean_m").flatten().unwrap();
        assert!((error - 0.01 / 3.0).abs() < 1e-12, "{error}");
    }

    #[test]
    fn a_height_adaptation_with_no_sample_outside_pushes_is_missing_not_zero() {
        let mut tracking = Tracking::new(0.0, 0.0, 0.3);
        let mut telemetry = Telemetry::unknown();
        telemetry.target_height_m = 0.3;
        tracking.pushed(0.0, &Vector3::new(10.0, 0.0, 0.0));
        tracking.observe(0.5, &telemetry, &Vector3::zeros(), 0.3);
        let mut m = Metrics::default();
        tracking.write("", &mut m);
        assert_eq!(m.get("height_adaptation_outside_push_m"), Some(None));
    }

    /// A push from 1 s to 1.2 s; the trunk is at the commanded standstill until the push, runs
    /// at 0.5 m/s while it lasts and for 0.5 s after, then stands again. With a 0.3 s window, v̄
    /// is within 0.1 m/s of 0 once the window holds at most 0.06 s of the run, 0.24 s after the
    /// run stops: 0.74 s after the push ends. The trunk moved 0.35 m.
    #[test]
    fn recovery_is_the_time_from_a_push_end_until_the_command_is_tracked_again() {
        let run = |recover: bool| {
            let mut tracking = Tracking::new(0.0, 0.0, 0.3);
            let mut x = 0.0;
            for k in 0..4000 {
                let t = k as f64 * 0.001;
                if (1.0..1.2).contains(&t) {
                    tracking.pushed(t, &Vector3::new(0.0, 30.0, 0.0));
                }
                let moving = (1.0..1.7).contains(&t) || (!recover && t >= 1.0);
                let v = if moving { 0.5 } else { 0.0 };
                x += v * 0.001;
                tracking.sample(
                    &TruthSample {
                        time_s: t + 0.001,
                        position: Vector3::new(0.0, x, 0.0),
                        velocity: Vector3::new(0.0, v, 0.0),
                        yaw: 0.0,
                        yaw_rate: 0.0,
                    },
                    VelocityCommand::STOP,
                );
            }
            let mut m = Metrics::default();
            tracking.write("", &mut m);
            m
        };
        let m = run(true);
        let time = m.get("push_recovery_time_max_s").flatten().unwrap();
        assert!((time - 0.74).abs() < 3e-3, "{time}");
        let drift = m.get("push_drift_max_m").flatten().unwrap();
        assert!((drift - 0.35).abs() < 2e-3, "{drift}");
        // A trunk that never stops: the push has no recovery, and the metrics are missing.
        let m = run(false);
        assert_eq!(m.get("push_recovery_time_max_s"), Some(None));
        assert_eq!(m.get("push_drift_max_m"), Some(None));
    }
}
