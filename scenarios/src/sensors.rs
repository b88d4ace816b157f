//! Simulated sensors: what a Go2 reports, at their own rates (docs/conventions.md, Simulated
//! sensors). Joint readings come from the backend's generalized coordinates and the torques
//! actually applied; the IMU reads at its mounting site (orientation, angular velocity and
//! specific force in the IMU frame, +g along z at rest); the LiDAR casts rays from its mounting
//! pose and reports hits in its own frame.

use crate::scenario::Lidar;
use crate::sim::{RobotState, Simulator};
use nalgebra::{Isometry3, Vector3};

/// Fires every `n` physics steps: a sensor or controller rate on the simulation clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gate {
    every: u64,
}

impl Gate {
    /// A gate for `rate_hz` at time step `dt` (rounded to whole steps, at least one).
    pub fn new(rate_hz: f64, dt: f64) -> Self {
        Self { every: ((1.0 / (rate_hz * dt)).round() as u64).max(1) }
    }

    /// Whether step `step` is a sample.
    pub fn fires(&self, step: u64) -> bool {
        step.is_multiple_of(self.every)
    }

    /// Steps between samples.
    pub fn period_steps(&self) -> u64 {
        self.every
    }
}

pub use tandem_follower::port::ImuReading;

/// An IMU fixed to a trunk. Call [`ImuSensor::update`] every physics step: the acceleration is
/// the one-step difference of the site's velocity.
#[derive(Debug, Clone)]
pub struct ImuSensor {
    site: Isometry3<f64>,
    gravity: f64,
    previous_velocity: Option<Vector3<f64>>,
    reading: Option<ImuReading>,
}

impl ImuSensor {
    /// An IMU at `site` (in the trunk frame).
    pub fn new(site: Isometry3<f64>, gravity: f64) -> Self {
        Self { site, gravity, previous_velocity: None, reading: None }
    }

    /// Advances with the robot's state after a physics step of `dt`.
    pub fn update(&mut self, state: &RobotState, dt: f64) {
        let rotation = state.config.orientation;
        let lever = rotation * self.site.translation.vector;
        let omega = state.world_angular_velocity();
        let velocity = state.world_linear_velocity() + omega.cross(&lever);
        let acceleration = self.previous_velocity.map_or(Vector3::zeros(), |v| (velocity - v) / dt);
        self.previous_velocity = Some(velocity);
        let orientation = rotation * self.site.rotation;
        let specific = acceleration + Vector3::new(0.0, 0.0, self.gravity);
        self.reading = Some(ImuReading {
            orientation,
            angular_velocity: orientation.inverse() * omega,
            specific_force: orientation.inverse() * specific,
        });
    }

    /// The latest sample (none before the first update).
    pub fn reading(&self) -> Option<ImuReading> {
        self.reading
    }
}

/// A ray-cast LiDAR fixed to a trunk.
#[derive(Debug, Clone)]
pub struct LidarSensor {
    site: Isometry3<f64>,
    range: f64,
    /// Ray directions in the sensor frame.
    directions: Vec<Vector3<f64>>,
    world_directions: Vec<Vector3<f64>>,
    hits: Vec<f64>,
}

impl LidarSensor {
    /// A LiDAR at `site` (in the trunk frame) with the scan pattern of `spec`: rows evenly from
    /// the lowest to the highest elevation, columns evenly across the horizontal field of view.
    pub fn new(site: Isometry3<f64>, spec: &Lidar) -> Self {
        let mut directions = Vec::with_capacity(spec.horizontal_rays * spec.vertical_rays);
        let fov = spec.horizontal_fov_deg.to_radians();
        let [low, high] = spec.vertical_range_deg.map(f64::to_radians);
        for row in 0..spec.vertical_rays {
            let elevation = if spec.vertical_rays == 1 {
                0.5 * (low + high)
            } else {
                low + (high - low) * row as f64 / (spec.vertical_rays - 1) as f64
            };
            for col in 0..spec.horizontal_rays {
                // A full circle has no duplicate column at ±180°.
                let span = if spec.horizontal_fov_deg >= 360.0 {
                    fov
                } else {
                    fov * spec.horizontal_rays as f64 / (spec.horizontal_rays.max(2) - 1) as f64
                };
                let azimuth = -0.5 * fov + span * col as f64 / spec.horizontal_rays as f64;
                let (se, ce) = elevation.sin_cos();
                let (sa, ca) = azimuth.sin_cos();
                directions.push(Vector3::new(ce * ca, ce * sa, se));
            }
        }
        let n = directions.len();
        Self {
            site,
            range: spec.range_m,
            directions,
            world_directions: Vec::with_capacity(n),
            hits: Vec::with_capacity(n),
        }
    }

    /// The sensor's pose in the world for a trunk pose.
    pub fn pose(&self, trunk: &Isometry3<f64>) -> Isometry3<f64> {
        trunk * self.site
    }

    /// Scans the world; appends the hit points, in the sensor frame, to `points`.
    pub fn scan(
        &mut self,
        sim: &dyn Simulator,
        trunk: &Isometry3<f64>,
        points: &mut Vec<[f32; 3]>,
    ) {
        let pose = self.pose(trunk);
        self.world_directions.clear();
        self.world_directions.extend(self.directions.iter().map(|d| pose.rotation * d));
        sim.cast_rays(pose.translation.vector, &self.world_directions, self.range, &mut self.hits);
        points.clear();
        for (d, r) in self.directions.iter().zip(&self.hits) {
            if r.is_finite() {
                let p = d * *r;
                points.push([p.x as f32, p.y as f32, p.z as f32]);
            }
        }
    }

    /// Number of rays per scan.
    pub fn ray_count(&self) -> usize {
        self.directions.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gates_fire_at_their_rate() {
        let gate = Gate::new(500.0, 0.001);
        assert_eq!(gate.period_steps(), 2);
        assert_eq!((0..1000).filter(|s| gate.fires(*s)).count(), 500);
        assert_eq!(Gate::new(5000.0, 0.001).period_steps(), 1);
    }

    #[test]
    fn scan_pattern_covers_the_field_of_view() {
        let spec = Lidar {
            horizontal_rays: 8,
            vertical_rays: 3,
            vertical_range_deg: [-30.0, 30.0],
            ..Lidar::default()
        };
        let lidar = LidarSensor::new(Isometry3::identity(), &spec);
        assert_eq!(lidar.ray_count(), 24);
        assert!(lidar.directions.iter().all(|d| (d.norm() - 1.0).abs() < 1e-12));
        let elevations: Vec<f64> =
            lidar.directions.iter().map(|d| d.z.asin().to_degrees()).collect();
        assert!((elevations[0] + 30.0).abs() < 1e-9 && (elevations[23] - 30.0).abs() < 1e-9);
        // 360° without a duplicate column: azimuths 45° apart.
        let a0 = lidar.directions[0].y.atan2(lidar.directions[0].x);
        let a1 = lidar.directions[1].y.atan2(lidar.directions[1].x);
        assert!(((a1 - a0).to_degrees() - 45.0).abs() < 1e-9);
    }
}
