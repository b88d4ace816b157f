//! The model computations the control tick calls allocate nothing (design.md, real-time rules):
//! a counting global allocator watches this thread while they run.

// A global allocator is an `unsafe impl`; it only counts and forwards to the system allocator.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use tandem_follower::kinematics::{FootPoint, OperationalJacobian, jdot_nu};
use tandem_follower::{Configuration, Quadruped, Vector12, Vector18};

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_in(f: impl FnOnce()) -> usize {
    ALLOCATIONS.with(|a| a.set(0));
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get)
}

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
