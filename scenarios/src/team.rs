//! Metrics of a rod-coupled team: the follower carries the rod's mount, its leader holds the far
//! end (a person's hand walking its path, or a leader robot's trunk). From `tracking_after_s`:
//!
//! - `path_tracking_rms_m`: RMS of the horizontal distance between the follower's trunk origin
//!   and where the leader's path puts it, p_leader − d₀, with d₀ the leader's horizontal offset
//!   from the follower at the settle time (the rod's span then); the leader point is the hand's
//!   scripted target, or the leader robot's trunk origin;
//! - `rod_force_rms_n`: RMS of the magnitude of the force the rod puts on the follower's trunk
//!   (where the backend reports it);
//! - `min_leader_distance_m`: the smallest horizontal distance between the follower's trunk
//!   origin and the leader point;
//! - `leader_effort_rms_n`, `leader_effort_max_n`: RMS and largest magnitude of the horizontal
//!   force the leader puts on the rod's far end (the hand's, or the far joint's on a leader
//!   robot): what the person or the leader robot has to push and pull to move the follower;
//! - `rod_span_error_rms_m`: RMS of the follower's distance error to the rod's far end along the
//!   rod: (p_far − p_follower) · û less its value at the settle time, û the rod's horizontal
//!   direction from mount to far end, p_follower the trunk origin (horizontally). Positive:
//!   the follower lags; negative: it crowds its leader.

use crate::metrics::{Metrics, Stats};
use nalgebra::{Vector2, Vector3};

/// The accumulator.
#[derive(Debug, Clone)]
pub struct TeamTracking {
    after_s: f64,
    settle_s: f64,
    offset: Option<Vector2<f64>>,
    path: Stats,
    rod_force: Stats,
    distance: Stats,
    span: Option<f64>,
    span_error: Stats,
    effort: Stats,
}

/// One sample of the team.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeamSample {
    /// The follower's trunk origin (G) [m].
    pub follower: Vector3<f64>,
    /// The leader point (G) [m].
    pub leader: Vector3<f64>,
    /// The rod's force on the follower's trunk, where the backend reports it (G) [N].
    pub rod_force: Option<Vector3<f64>>,
    /// The rod's mount and far-end joint centres (G) [m].
    pub rod_ends: Option<(Vector3<f64>, Vector3<f64>)>,
    /// The force the leader puts on the rod's far end, where known (G) [N].
    pub leader_force: Option<Vector3<f64>>,
}

impl TeamTracking {
    /// Tracking from `after_s`, the path offset taken at `settle_s`.
    pub fn new(after_s: f64, settle_s: f64) -> Self {
        Self {
            after_s,
            settle_s,
            offset: None,
            path: Stats::default(),
            rod_force: Stats::default(),
            distance: Stats::default(),
            span: None,
            span_error: Stats::default(),
            effort: Stats::default(),
        }
    }

    /// One sample at `time_s`.
    pub fn sample(&mut self, time_s: f64, s: &TeamSample) {
        let span = s.leader.xy() - s.follower.xy();
        let along = s.rod_ends.and_then(|(mount, far)| {
            let direction = (far - mount).xy();
            (direction.norm() > 1e-9)
                .then(|| (far.xy() - s.follower.xy()).dot(&direction.normalize()))
        });
        if time_s >= self.settle_s {
            self.offset.get_or_insert(span);
            if let Some(along) = along {
                self.span.get_or_insert(along);
            }
        }
        if time_s < self.after_s {
            return;
        }
        if let Some(offset) = self.offset {
            self.path.add((span - offset).norm());
        }
        if let Some(force) = s.rod_force {
            self.rod_force.add(force.norm());
        }
        if let (Some(along), Some(initial)) = (along, self.span) {
            self.span_error.add(along - initial);
        }
        if let Some(force) = s.leader_force {
            self.effort.add(force.xy().norm());
        }
        self.distance.add(span.norm());
    }

    /// Writes the metrics.
    pub fn write(&self, metrics: &mut Metrics) {
        metrics.set("path_tracking_rms_m", self.path.rms());
        if self.rod_force.max().is_some() {
            metrics.set("rod_force_rms_n", self.rod_force.rms());
        }
        metrics.set("min_leader_distance_m", self.distance.min());
        if self.span.is_some() {
            metrics.set("rod_span_error_rms_m", self.span_error.rms());
        }
        if self.effort.max().is_some() {
            metrics.set("leader_effort_rms_n", self.effort.rms());
            metrics.set("leader_effort_max_n", self.effort.max());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metric(m: &Metrics, name: &str) -> f64 {
        m.get(name).flatten().unwrap()
    }

    #[test]
    fn a_follower_keeping_the_rods_span_tracks_exactly_and_a_lagging_one_by_its_lag() {
        let (mut exact, mut lagging) = (TeamTracking::new(1.0, 0.5), TeamTracking::new(1.0, 0.5));
        for k in 0..400 {
            let t = k as f64 * 0.01;
            let leader = Vector3::new(0.3 * t, 0.1 * t, 0.0);
            let span = Vector3::new(1.0, 0.0, 0.0);
            let follower = leader - span;
            // The rod from a mount 0.1 m ahead of the trunk to the leader point.
            let rod = Some((follower + Vector3::new(0.1, 0.0, 0.3), leader));
            exact.sample(
                t,
                &TeamSample {
                    follower,
                    leader,
                    rod_force: Some(Vector3::new(3.0, 4.0, 0.0)),
                    rod_ends: rod,
                    leader_force: Some(Vector3::new(6.0, -8.0, 50.0)),
                },
            );
            // 0.2 m further behind once tracking counts.
            let lag = if t >= 1.0 { Vector3::new(0.2, 0.0, 0.0) } else { Vector3::zeros() };
            lagging.sample(
                t,
                &TeamSample {
                    follower: follower - lag,
                    leader,
                    rod_force: None,
                    rod_ends: rod.map(|(mount, far)| (mount - lag, far)),
                    leader_force: None,
                },
            );
        }
        let (mut a, mut b) = (Metrics::default(), Metrics::default());
        exact.write(&mut a);
        lagging.write(&mut b);
        assert!(metric(&a, "path_tracking_rms_m") < 1e-12);
        assert!((metric(&a, "rod_force_rms_n") - 5.0).abs() < 1e-12);
        assert!((metric(&a, "min_leader_distance_m") - 1.0).abs() < 1e-12);
        assert!((metric(&b, "path_tracking_rms_m") - 0.2).abs() < 1e-12);
        assert!(b.get("rod_force_rms_n").is_none(), "no force where the backend gives none");
        // The leader's effort is the horizontal part of its force on the rod.
        assert!((metric(&a, "leader_effort_rms_n") - 10.0).abs() < 1e-12);
        assert!((metric(&a, "leader_effort_max_n") - 10.0).abs() < 1e-12);
        assert!(b.get("leader_effort_rms_n").is_none());
        // The lagging follower is 0.2 m further from the far end along the rod.
        assert!(metric(&a, "rod_span_error_rms_m") < 1e-12);
        assert!((metric(&b, "rod_span_error_rms_m") - 0.2).abs() < 1e-9);
    }
}
