//! The model computations the control tick calls allocate nothing (docs/conventions.md,
//! Real-time rules): a counting global allocator watches this thread while they run.

use tandem_follower::model::kinematics::{FootPoint, OperationalJacobian, jdot_nu};
use tandem_follower::{Configuration, Quadruped, Vector12, Vector18};

#[path = "support/counting_allocator.rs"]
mod counting_allocator;
use counting_allocator::allocations_in;

#[test]
fn model_computations_do_not_allocate() {
    let quad = Quadruped::go2();
    let config = Configuration::level(Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]));
    let nu = Vector18::from_fn(|i, _| 0.1 * i as f64);
    // The counter itself works: a Vec allocates.
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);
    let count = allocations_in(|| {
        let feet = quad.feet(&config.joints);
        let m = quad.mass_matrix(&config);
        let eta = quad.nonlinear_effects(&config, &nu);
        let rnea = quad.inverse_dynamics(&config, &nu, &eta);
        let jac = OperationalJacobian::new(&quad, &config, FootPoint::Contact);
        let in_calf = quad.foot_points_in_calf(&config, FootPoint::Contact);
        let bias = jdot_nu(&quad, &config, &nu, &in_calf);
        let forces = jac.solve_transpose(&eta).expect("bent legs");
        std::hint::black_box((feet, m, rnea, bias, forces));
    });
    assert_eq!(count, 0, "allocations in the model computations");
}
