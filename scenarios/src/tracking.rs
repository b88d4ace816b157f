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
//!
//! From a controller's telemetry (the follower's), from `tracking_after_s` on:
//! - `force_rmse_xy_n`, `force_rmse_z_n`: RMS error of its estimated external force on the trunk
//!   against the scripted force applied there, horizontally (vector norm) and vertically;
//! - `force_rmse_m_n`: the same along m̂ = (x̂ + ŷ)/√2 (the paper's push-pull direction);
//! - `height_adaptation_outside_push_m`: the largest change of its target base height from the
//!   first one, outside the windows from a push's start to two seconds after it;
//! - `min_obstacle_distance_m`: the smallest distance to an obstacle its CBF saw;
//! - `controlled_stops`: how many times it entered a controlled stop (a force beyond what its
//!   feet can resist), counted over the whole run.

use crate::metrics::{Metrics, Stats};
use nalgebra::{Rotation2, Vector2, Vector3};
use std::collections::VecDeque;
use tandem_follower::port::Telemetry;
use tandem_shared::command::VelocityCommand;

/// How long after a push its effect is still attributed to it [s].
const PUSH_EFFECT_S: f64 = 1.0;
/// How long after a push a height adaptation is expected [s].
const PUSH_RECOVERY_S: f64 = 2.0;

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

/// The accumulator.
#[derive(Debug, Clone)]
pub struct Tracking {
    after_s: f64,
    settle_s: f64,
    averaging_s: f64,
    window: VecDeque<(f64, Vector2<f64>, f64)>,
    sum: (Vector2<f64>, f64),
    velocity_error: Stats,
    yaw_rate_error: Stats,
    origin: Option<Vector2<f64>>,
    drift: Stats,
    lateral: Stats,
    push: Option<(Vector2<f64>, f64)>,
    push_velocity: Stats,
    last_push_s: Option<f64>,
    force_xy: Stats,
    force_z: Stats,
    force_m: Stats,
    nominal_height: Option<f64>,
    height_outside_push: Stats,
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
            averaging_s,
            window: VecDeque::new(),
            sum: (Vector2::zeros(), 0.0),
            velocity_error: Stats::default(),
            yaw_rate_error: Stats::default(),
            origin: None,
            drift: Stats::default(),
            lateral: Stats::default(),
            push: None,
            push_velocity: Stats::default(),
            last_push_s: None,
            force_xy: Stats::default(),
            force_z: Stats::default(),
            force_m: Stats::default(),
            nominal_height: None,
            height_outside_push: Stats::default(),
            obstacle: Stats::default(),
            stopped: false,
            controlled_stops: 0,
            telemetry: false,
        }
    }

    /// A force acting on the trunk at `time_s` (world frame).
    pub fn pushed(&mut self, time_s: f64, force: &Vector3<f64>) {
        let horizontal = force.xy();
        if horizontal.norm() > 0.0 {
            self.push = Some((horizontal.normalize(), time_s + PUSH_EFFECT_S));
            self.last_push_s = Some(time_s);
        }
    }

    /// Adds a controller's telemetry at `time_s` with the scripted force on the trunk then.
    pub fn observe(&mut self, time_s: f64, telemetry: &Telemetry, applied: &Vector3<f64>) {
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
        self.window.push_back((s.time_s, heading, s.yaw_rate));
        self.sum.0 += heading;
        self.sum.1 += s.yaw_rate;
        while let Some(&(t0, v0, w0)) = self.window.front() {
            if s.time_s - t0 < self.averaging_s {
                break;
            }
            self.window.pop_front();
            self.sum.0 -= v0;
            self.sum.1 -= w0;
        }
        let n = self.window.len() as f64;
        if s.time_s >= self.after_s {
            let mean_velocity = self.sum.0 / n;
            let mean_yaw_rate = self.sum.1 / n;
            let wanted = Vector2::new(command.vx, command.vy);
            self.velocity_error.add((mean_velocity - wanted).norm());
            self.yaw_rate_error.add(mean_yaw_rate - command.yaw_rate);
        }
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
        if self.telemetry {
            metrics.set(format!("{prefix}force_rmse_xy_n"), self.force_xy.rms());
            metrics.set(format!("{prefix}force_rmse_z_n"), self.force_z.rms());
            metrics.set(format!("{prefix}force_rmse_m_n"), self.force_m.rms());
            metrics.set(
                format!("{prefix}height_adaptation_outside_push_m"),
                self.height_outside_push.max().or(Some(0.0)),
            );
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
        tracking.observe(0.1, &telemetry, &Vector3::zeros());
        for (t, height) in [(0.2, 0.30), (0.3, 0.28), (0.4, 0.30)] {
            telemetry.target_height_m = height;
            tracking.observe(t, &telemetry, &Vector3::zeros());
        }
        let mut m = Metrics::default();
        tracking.write("", &mut m);
        let adaptation = m.get("height_adaptation_outside_push_m").flatten().unwrap();
        assert!((adaptation - 0.02).abs() < 1e-12, "{adaptation}");
    }
}
