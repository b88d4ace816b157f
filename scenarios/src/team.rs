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
//!   origin and the leader point.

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
        }
    }

    /// One sample at `time_s`: the follower's trunk origin, the leader point, the rod's force on
    /// the follower.
    pub fn sample(
        &mut self,
        time_s: f64,
        follower: &Vector3<f64>,
        leader: &Vector3<f64>,
        rod_force: Option<Vector3<f64>>,
    ) {
        let span = leader.xy() - follower.xy();
        if time_s >= self.settle_s {
            self.offset.get_or_insert(span);
        }
        if time_s < self.after_s {
            return;
        }
        if let Some(offset) = self.offset {
            self.path.add((span - offset).norm());
        }
        if let Some(force) = rod_force {
            self.rod_force.add(force.norm());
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
            exact.sample(t, &(leader - span), &leader, Some(Vector3::new(3.0, 4.0, 0.0)));
            // 0.2 m further behind once tracking counts.
            let lag = if t >= 1.0 { Vector3::new(0.2, 0.0, 0.0) } else { Vector3::zeros() };
            lagging.sample(t, &(leader - span - lag), &leader, None);
        }
        let (mut a, mut b) = (Metrics::default(), Metrics::default());
        exact.write(&mut a);
        lagging.write(&mut b);
        assert!(metric(&a, "path_tracking_rms_m") < 1e-12);
        assert!((metric(&a, "rod_force_rms_n") - 5.0).abs() < 1e-12);
        assert!((metric(&a, "min_leader_distance_m") - 1.0).abs() < 1e-12);
        assert!((metric(&b, "path_tracking_rms_m") - 0.2).abs() < 1e-12);
        assert!(b.get("rod_force_rms_n").is_none(), "no force where the backend gives none");
    }
}
