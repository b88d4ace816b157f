//! The hand that holds a rod's free end: a point on a scripted path, joined to the rod end by a
//! spring-damper (a person's arm impedance), carrying a share of the rod's weight.

use crate::scenario::{Hand, HandPath};
use nalgebra::Vector3;

impl HandPath {
    /// Offset from the start point and velocity of the path at time `t` [s].
    pub fn offset_at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            HandPath::Hold => (Vector3::zeros(), Vector3::zeros()),
            HandPath::Circle { radius_m, period_s, start_s } => {
                if t < *start_s {
                    return (Vector3::zeros(), Vector3::zeros());
                }
                // A horizontal circle through the start point, entered heading +y.
                let omega = 2.0 * std::f64::consts::PI / period_s;
                let (s, c) = (omega * (t - start_s)).sin_cos();
                (
                    Vector3::new(radius_m * (c - 1.0), radius_m * s, 0.0),
                    Vector3::new(-radius_m * omega * s, radius_m * omega * c, 0.0),
                )
            }
            HandPath::Waypoints { points } => {
                let after = points.partition_point(|p| p[0] <= t);
                if after == points.len() {
                    let last = points[points.len() - 1];
                    return (Vector3::new(last[1], last[2], last[3]), Vector3::zeros());
                }
                let (a, b) = (points[after - 1], points[after]);
                let u = (t - a[0]) / (b[0] - a[0]);
                let pa = Vector3::new(a[1], a[2], a[3]);
                let pb = Vector3::new(b[1], b[2], b[3]);
                (pa + (pb - pa) * u, (pb - pa) / (b[0] - a[0]))
            }
        }
    }
}

impl Hand {
    /// The force the hand exerts on the rod end: K (p_hand − p_end) + D (v_hand − v_end) plus
    /// its share of the rod's weight, upwards.
    pub fn force(
        &self,
        hand: (Vector3<f64>, Vector3<f64>),
        end: (Vector3<f64>, Vector3<f64>),
        rod_weight_n: f64,
    ) -> Vector3<f64> {
        (hand.0 - end.0) * self.stiffness_npm
            + (hand.1 - end.1) * self.damping_nspm
            + Vector3::new(0.0, 0.0, self.load_share * rod_weight_n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_velocity_is_the_derivative_of_its_position() {
        let path = HandPath::Circle { radius_m: 0.4, period_s: 8.0, start_s: 1.0 };
        assert_eq!(path.offset_at(0.5).0, Vector3::zeros());
        for k in 0..50 {
            let t = 1.1 + 0.3 * k as f64;
            let h = 1e-6;
            let fd = (path.offset_at(t + h).0 - path.offset_at(t - h).0) / (2.0 * h);
            assert!((fd - path.offset_at(t).1).norm() < 1e-6);
            // On the circle of radius 0.4 centred at (−0.4, 0, 0).
            assert!(
                ((path.offset_at(t).0 - Vector3::new(-0.4, 0.0, 0.0)).norm() - 0.4).abs() < 1e-12
            );
        }
    }

    #[test]
    fn waypoints_interpolate_and_hold() {
        let path = HandPath::Waypoints {
            points: vec![[0.0, 0.0, 0.0, 0.0], [2.0, 1.0, 0.0, 0.0], [4.0, 1.0, 1.0, 0.0]],
        };
        assert_eq!(path.offset_at(1.0).0, Vector3::new(0.5, 0.0, 0.0));
        assert_eq!(path.offset_at(1.0).1, Vector3::new(0.5, 0.0, 0.0));
        assert_eq!(path.offset_at(3.0).0, Vector3::new(1.0, 0.5, 0.0));
        assert_eq!(path.offset_at(10.0), (Vector3::new(1.0, 1.0, 0.0), Vector3::zeros()));
    }

    #[test]
    fn a_hand_at_rest_on_the_end_carries_its_share() {
        let hand = Hand {
            stiffness_npm: 800.0,
            damping_nspm: 60.0,
            load_share: 0.5,
            path: HandPath::Hold,
        };
        let p = Vector3::new(1.0, 0.0, 0.4);
        let f = hand.force((p, Vector3::zeros()), (p, Vector3::zeros()), 120.0);
        assert_eq!(f, Vector3::new(0.0, 0.0, 60.0));
    }
}
