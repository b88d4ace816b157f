//! The state estimator's update allocates nothing (docs/conventions.md, Real-time rules): a
//! counting global allocator watches this thread while it runs.

use nalgebra::{UnitQuaternion, Vector3};
use tandem_follower::estimation::contact::{ContactDetector, ContactParams, LegContactInput};
use tandem_follower::estimation::estimator::{
    EstimatorInput, EstimatorParams, LegMeasurement, StateEstimator,
};

#[path = "support/counting_allocator.rs"]
mod counting_allocator;
use counting_allocator::allocations_in;

#[test]
fn estimator_and_contact_updates_do_not_allocate() {
    let position = Vector3::new(0.0, 0.0, 0.3);
    let feet = [
        Vector3::new(0.2, 0.15, 0.0),
        Vector3::new(0.2, -0.15, 0.0),
        Vector3::new(-0.2, 0.15, 0.0),
        Vector3::new(-0.2, -0.15, 0.0),
    ];
    let mut estimator = StateEstimator::new(EstimatorParams::default(), position, feet);
    let legs = std::array::from_fn(|i| LegMeasurement {
        position_in_base: feet[i] - position,
        velocity_in_base: Vector3::new(-0.1, 0.0, 0.0),
        roll_velocity_in_base: Vector3::zeros(),
        trust: [1.0, 0.2, 0.0, 1.0][i],
    });
    let input = EstimatorInput {
        dt: 0.002,
        orientation: UnitQuaternion::from_euler_angles(0.02, -0.01, 0.3),
        angular_velocity_base: Vector3::new(0.0, 0.0, 0.1),
        acceleration_world: Vector3::new(0.05, 0.0, 0.0),
        legs,
    };
    let mut detector = ContactDetector::new(ContactParams::default());
    let contact_legs = [LegContactInput {
        scheduled_stance: true,
        progress: 0.4,
        foot_height_m: 0.01,
        normal_force_n: 40.0,
    }; 4];
    // The counter itself works: a Vec allocates.
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);
    // Warm up outside the count (nothing is lazily initialised, but be fair).
    estimator.update(&input).expect("finite input");
    let count = allocations_in(|| {
        for _ in 0..10 {
            let out = *estimator.update(std::hint::black_box(&input)).expect("finite input");
            let est = *detector.update(std::hint::black_box(&contact_legs));
            std::hint::black_box((out, est));
        }
    });
    assert_eq!(count, 0, "allocations in the estimator and contact updates");
}
