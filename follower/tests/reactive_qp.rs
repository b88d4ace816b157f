//! The reactive whole-body QP (paper Section III, Eq. `didc_optimization`): GPGD against the
//! clarabel reference on random well-posed problems, the closed-form friction-cone projection
//! against brute force, the special cases with known answers, and no allocation per GPGD solve.

mod common;

use nalgebra::{Matrix6, SymmetricEigen, Vector3, Vector6};
use proptest::prelude::*;
use tandem_follower::locomotion::reactive_qp::{
    ClarabelReference, FrictionCone, Gpgd, GpgdSettings, GpgdStatus, Matrix12, QpError, QpWeights,
    ReactiveQp, WarmStart, kkt_residual, step_bound, wrench_map,
};
use tandem_follower::model::kinematics::{FootPoint, OperationalJacobian};
use tandem_follower::{Configuration, Quadruped, Vector12, Vector18};

#[path = "support/counting_allocator.rs"]
mod counting_allocator;
use counting_allocator::allocations_in;

/// GPGD as the follower's default configuration sets it up.
fn configured() -> GpgdSettings {
    GpgdSettings::new(&tandem_follower::config::FollowerConfig::default().qp)
}

/// GPGD run to (near) machine precision, for comparisons.
fn tight() -> GpgdSettings {
    GpgdSettings { max_iterations: 1_000_000, tolerance: 1e-13, ..configured() }
}

fn reference() -> ClarabelReference {
    ClarabelReference::new(ClarabelReference::settings(1e-10))
}

/// Exact extreme eigenvalues of a symmetric matrix.
fn eigen_range(m: &Matrix12) -> (f64, f64) {
    let values = SymmetricEigen::new(*m).eigenvalues;
    (values.min(), values.max())
}

fn stance_block(problem: &ReactiveQp) -> Matrix12 {
    let mut h = problem.quadratic().hessian;
    for i in 0..4 {
        if !problem.stance[i] {
            h.fixed_columns_mut::<3>(3 * i).fill(0.0);
            h.fixed_rows_mut::<3>(3 * i).fill(0.0);
        }
    }
    h
}

/// A random well-posed problem: a random Go2 configuration's J_abᵀ at the contact points, any
/// stance set, μ ∈ [0.3, 1], f_z,max ∈ [50, 300] N, a full positive definite S₁ (diagonal in
/// [0.01, 10] plus a random Gram part), diagonal W and V with entries in [1e-3, 1] (so
/// W + V ≻ 0: strongly convex), τ_b near the weight plus feedback, F_mpc anywhere (often
/// infeasible).
fn problem() -> impl Strategy<Value = ReactiveQp> {
    let quad = Quadruped::go2();
    (
        common::configuration(),
        prop::array::uniform4(any::<bool>()),
        0.3..1.0f64,
        50.0..300.0f64,
        prop::collection::vec(-2.0..1.0f64, 6),
        prop::collection::vec(-1.0..1.0f64, 36),
        prop::collection::vec(-3.0..0.0f64, 24),
        prop::collection::vec(-1.0..1.0f64, 6),
        prop::collection::vec(-1.0..1.0f64, 12),
    )
        .prop_map(move |(config, stance, mu, fmax, s_diag, gram, wv, tau, fm)| {
            let jacobian = OperationalJacobian::new(&quad, &config, FootPoint::Contact);
            let b = Matrix6::from_iterator(gram);
            let wrench = Matrix6::from_diagonal(&Vector6::from_fn(|i, _| 10f64.powf(s_diag[i])))
                + b * b.transpose() * 0.3;
            let force = Matrix12::from_diagonal(&Vector12::from_fn(|i, _| 10f64.powf(wv[i])));
            let mpc = Matrix12::from_diagonal(&Vector12::from_fn(|i, _| 10f64.powf(wv[12 + i])));
            let desired_wrench = Vector6::new(0.0, 0.0, 150.0, 0.0, 0.0, 0.0)
                + Vector6::from_fn(|i, _| tau[i] * if i < 3 { 50.0 } else { 20.0 });
            let mpc_forces =
                Vector12::from_fn(
                    |i, _| if i % 3 == 2 { 150.0 + 200.0 * fm[i] } else { 100.0 * fm[i] },
                );
            ReactiveQp {
                wrench_map: wrench_map(&jacobian),
                desired_wrench,
                mpc_forces,
                weights: QpWeights { wrench, force, mpc },
                cone: FrictionCone { friction: mu, max_normal_force: fmax },
                stance,
            }
        })
}

/// A Go2 standing level on bent legs, its feet's contact points on the ground plane.
fn standing() -> (Quadruped, Configuration, OperationalJacobian) {
    let quad = Quadruped::go2();
    let config = Configuration::level(Vector12::from_fn(|i, _| [0.0, 0.8, -1.6][i % 3]));
    let jacobian = OperationalJacobian::new(&quad, &config, FootPoint::Contact);
    (quad, config, jacobian)
}

fn cone_point() -> impl Strategy<Value = (FrictionCone, Vector3<f64>)> {
    (0.2..1.2f64, 20.0..300.0f64, prop::array::uniform3(-1.0..1.0f64), 0.0..3.0f64).prop_map(
        |(friction, max_normal_force, u, scale)| {
            let cone = FrictionCone { friction, max_normal_force };
            (cone, Vector3::from(u) * max_normal_force * scale)
        },
    )
}

/// Points of K_i: the interior, the cone's surface, the cap disc and its rim, the apex.
fn samples_of(cone: &FrictionCone, n: usize) -> Vec<Vector3<f64>> {
    let (mu, fmax) = (cone.friction, cone.max_normal_force);
    let mut out = vec![Vector3::zeros()];
    // A deterministic low-discrepancy sweep (golden-ratio sequences).
    let g = [0.618_033_988_749_895, 0.754_877_666_246_693, 0.569_840_290_998_053];
    for k in 0..n {
        let u = [(k as f64 * g[0]).fract(), (k as f64 * g[1]).fract(), (k as f64 * g[2]).fract()];
        let angle = std::f64::consts::TAU * u[0];
        let z = fmax * u[1];
        let (radius, z) = match k % 4 {
            0 => (mu * z * u[2].sqrt(), z),       // inside
            1 => (mu * z, z),                     // cone surface
            2 => (mu * fmax * u[2].sqrt(), fmax), // cap disc
            _ => (mu * fmax, fmax),               // rim
        };
        out.push(Vector3::new(radius * angle.cos(), radius * angle.sin(), z));
    }
    out
}

proptest! {
    #![proptest_config(common::cases(64))]

    #[test]
    fn wrench_map_is_the_base_rows_of_the_jacobian_transpose(
        config in common::configuration(),
        f in prop::collection::vec(-100.0..100.0f64, 12),
    ) {
        let quad = Quadruped::go2();
        let jacobian = OperationalJacobian::new(&quad, &config, FootPoint::Contact);
        let forces = Vector12::from_vec(f);
        let mut operational = Vector18::zeros();
        operational.fixed_rows_mut::<12>(6).copy_from(&forces);
        let expected = jacobian.apply_transpose(&operational).fixed_rows::<6>(0).into_owned();
        let wrench = wrench_map(&jacobian) * forces;
        prop_assert!((wrench - expected).norm() <= 1e-12 * (1.0 + expected.norm()));
    }
}

proptest! {
    #![proptest_config(common::cases(256))]

    #[test]
    fn projection_lands_in_the_set_is_idempotent_and_is_the_nearest_point(
        (cone, x) in cone_point(),
    ) {
        let scale = cone.max_normal_force.max(x.norm());
        let p = cone.project(&x);
        prop_assert!(cone.contains(&p, 1e-12 * scale), "{p:?} outside {cone:?}");
        prop_assert!((cone.project(&p) - p).norm() <= 1e-12 * scale);
        // Nearest among samples of the set, and the variational inequality that characterises
        // the projection onto a convex set: ⟨x − P(x), s − P(x)⟩ ≤ 0 for every s in it.
        let distance = (x - p).norm();
        for s in samples_of(&cone, 2000) {
            prop_assert!(distance <= (x - s).norm() + 1e-9 * scale, "{s:?} is nearer to {x:?}");
            prop_assert!((x - p).dot(&(s - p)) <= 1e-9 * scale * scale);
        }
    }

    #[test]
    fn points_of_the_set_are_left_unchanged((cone, _) in cone_point()) {
        let mut checked = 0;
        for s in samples_of(&cone, 64) {
            // Computed boundary samples may lie an ulp outside; every sample inside stays put.
            if cone.contains(&s, 0.0) {
                prop_assert_eq!(cone.project(&s), s);
                checked += 1;
            }
        }
        prop_assert!(checked >= 16, "only {checked} samples inside");
    }
}

proptest! {
    #![proptest_config(common::cases(48))]

    /// Both solvers reach the same optimum. Forces: the residual bound for a strongly convex
    /// problem, ‖F − F*‖ ≤ (1 + L)/m · r(F) for any F (m, L the extreme eigenvalues of H, r the
    /// [`kkt_residual`]), so the two solutions differ by at most (1 + L)/m · (r_gpgd + r_ref).
    #[test]
    fn gpgd_and_clarabel_reach_the_same_optimum(problem in problem()) {
        let gpgd = Gpgd::new(tight()).solve(&problem);
        prop_assert_eq!(gpgd.status, GpgdStatus::Converged);
        let clarabel = reference().solve(&problem).expect("clarabel runs");
        prop_assert_eq!(clarabel.status, clarabel::solver::SolverStatus::Solved);

        let f_gpgd = problem.objective(&gpgd.forces);
        let f_ref = problem.objective(&clarabel.forces);
        prop_assert!(
            (f_gpgd - f_ref).abs() <= 1e-6 * f_ref.abs().max(1.0),
            "objectives {f_gpgd} (gpgd, {} iterations) vs {f_ref}", gpgd.iterations
        );
        // The residual's natural scale: c = −∇f(0), the gradient the forces must balance.
        let scale = 1.0 + problem.quadratic().linear.norm();
        let r_gpgd = kkt_residual(&problem, &gpgd.forces);
        let r_ref = kkt_residual(&problem, &clarabel.forces);
        prop_assert!(r_gpgd <= 1e-8 * scale, "gpgd residual {r_gpgd}");
        prop_assert!(r_ref <= 1e-6 * scale, "clarabel residual {r_ref}");

        let (m, l) = eigen_range(&problem.quadratic().hessian);
        let bound = (1.0 + l) / m * (r_gpgd + r_ref);
        let gap = (gpgd.forces - clarabel.forces).norm();
        prop_assert!(gap <= bound + 1e-9, "forces differ by {gap} N > {bound} N");
    }

    /// Whatever the settings and however far from converged, a GPGD solution is in K: every
    /// stance foot in its truncated cone, every swing foot exactly zero.
    #[test]
    fn gpgd_solutions_are_feasible(
        problem in problem(),
        cap in 1usize..50,
        accelerated in any::<bool>(),
    ) {
        let settings = GpgdSettings { max_iterations: cap, accelerated, ..configured() };
        let solution = Gpgd::new(settings).solve(&problem);
        prop_assert!(solution.iterations <= cap);
        for i in 0..4 {
            let f: Vector3<f64> = solution.forces.fixed_rows::<3>(3 * i).into();
            if problem.stance[i] {
                prop_assert!(problem.cone.contains(&f, 1e-12), "foot {i}: {f:?}");
            } else {
                prop_assert_eq!(f, Vector3::zeros());
            }
        }
    }

    /// λ_max ≤ L ≤ √12 λ_max on the stance block: the Frobenius norm, one of the bounds taken,
    /// exceeds λ_max by at most √rank.
    #[test]
    fn the_step_bound_bounds_the_largest_eigenvalue(problem in problem()) {
        let h = stance_block(&problem);
        let (_, largest) = eigen_range(&h);
        let bound = step_bound(&problem);
        prop_assert!(bound >= largest * (1.0 - 1e-12), "{bound} < λ_max {largest}");
        prop_assert!(bound <= 12f64.sqrt() * largest * (1.0 + 1e-12) + 1e-12);
    }

    /// With S₁ = 0, W = w I and V = v I the objective is (w + v)‖F − v/(w + v) F_mpc‖² + const,
    /// so the solution is the projection of the weighted combination v/(w+v) F_mpc + w/(w+v) 0.
    #[test]
    fn without_the_wrench_term_the_solution_projects_the_blend_of_zero_and_the_mpc_forces(
        problem in problem(), w in 0.0..2.0f64, v in 0.01..2.0f64,
    ) {
        let problem = ReactiveQp {
            weights: QpWeights::diagonal([0.0; 6], w, v),
            ..problem
        };
        let expected = problem.project(&(problem.mpc_forces * (v / (w + v))));
        let solution = Gpgd::new(tight()).solve(&problem);
        prop_assert_eq!(solution.status, GpgdStatus::Converged);
        // Condition number 1: one projected step of length 1/L lands on the answer.
        prop_assert!((solution.forces - expected).norm() <= 1e-10 * (1.0 + expected.norm()));
    }

    /// W = 0, V = I, S₁ = 0 and feasible F_mpc: F* = F_mpc exactly (the gradient there is 0).
    #[test]
    fn feasible_mpc_forces_are_returned_exactly(problem in problem()) {
        // Strictly inside (the tangential part shrunk), so that P_K(F_mpc) = F_mpc bit for bit;
        // a point on the boundary may move by an ulp when projected again.
        let mut mpc_forces = problem.project(&problem.mpc_forces);
        for i in 0..4 {
            mpc_forces[3 * i] *= 0.99;
            mpc_forces[3 * i + 1] *= 0.99;
        }
        let problem = ReactiveQp {
            mpc_forces,
            weights: QpWeights::diagonal([0.0; 6], 0.0, 1.0),
            ..problem
        };
        let solution = Gpgd::new(configured()).solve(&problem);
        prop_assert_eq!(solution.status, GpgdStatus::Converged);
        prop_assert_eq!(solution.iterations, 1);
        prop_assert_eq!(solution.forces, mpc_forces);
    }

    /// A second solve warm-started from the first one's answer stops at once, at the same forces.
    #[test]
    fn a_warm_start_from_the_previous_solution_stops_at_once(problem in problem()) {
        let mut solver = Gpgd::new(GpgdSettings { warm_start: WarmStart::Previous, ..tight() });
        let first = solver.solve(&problem);
        let second = solver.solve(&problem);
        prop_assert!(second.converged());
        prop_assert!(second.iterations <= 2, "{} iterations", second.iterations);
        prop_assert!((second.forces - first.forces).norm() <= 1e-9 * (1.0 + first.forces.norm()));
    }
}

proptest! {
    #![proptest_config(common::cases(16))]

    /// Plain projected gradient (no momentum) reaches the same optimum on a well-conditioned
    /// problem (W = V = I keeps L/m small enough for the unaccelerated rate).
    #[test]
    fn unaccelerated_gpgd_reaches_the_same_optimum(problem in problem()) {
        let problem = ReactiveQp {
            weights: QpWeights {
                force: Matrix12::identity(),
                mpc: Matrix12::identity(),
                ..problem.weights
            },
            ..problem
        };
        let plain = Gpgd::new(GpgdSettings { accelerated: false, ..tight() }).solve(&problem);
        let fast = Gpgd::new(tight()).solve(&problem);
        prop_assert!(plain.converged() && fast.converged());
        let (m, l) = eigen_range(&problem.quadratic().hessian);
        let r = kkt_residual(&problem, &plain.forces) + kkt_residual(&problem, &fast.forces);
        prop_assert!((plain.forces - fast.forces).norm() <= (1.0 + l) / m * r + 1e-9);
    }
}

/// A standing Go2: τ_b is the base part of η(q, 0), the wrench the ground must apply to the base
/// to hold it still (Jᵀ F = η for ν = ν̇ = 0, zero joint torques aside), F_mpc = m g / 4 up at
/// each foot. With W = 0 and V small, the forces reproduce that wrench and sum to m g.
#[test]
fn a_standing_robot_gets_forces_that_produce_the_requested_wrench() {
    let (quad, config, jacobian) = standing();
    let weight = quad.total_mass() * quad.gravity;
    let desired_wrench: Vector6<f64> = quad.gravity_forces(&config).fixed_rows::<6>(0).into();
    let mpc_forces = Vector12::from_fn(|i, _| if i % 3 == 2 { weight / 4.0 } else { 0.0 });
    let problem = ReactiveQp {
        wrench_map: wrench_map(&jacobian),
        desired_wrench,
        mpc_forces,
        weights: QpWeights::diagonal([1.0; 6], 0.0, 1e-6),
        cone: FrictionCone { friction: 0.6, max_normal_force: 150.0 },
        stance: [true; 4],
    };
    let solution = Gpgd::new(tight()).solve(&problem);
    assert!(solution.converged(), "{solution:?}");
    let wrench = problem.wrench_map * solution.forces;
    assert!(
        (wrench - desired_wrench).norm() <= 1e-4,
        "wrench {wrench:?} vs requested {desired_wrench:?}"
    );
    let total: Vector3<f64> =
        (0..4).map(|i| solution.forces.fixed_rows::<3>(3 * i).into_owned()).sum();
    assert!((total - Vector3::new(0.0, 0.0, weight)).norm() <= 1e-4, "{total:?} vs m g = {weight}");
    // No constraint is active (every foot well inside its cone), so F* is the unconstrained
    // minimiser F_mpc + (AᵀSA + V)⁻¹ AᵀS (τ_b − A F_mpc).
    let a = problem.wrench_map;
    let normal = a.transpose() * a + Matrix12::identity() * 1e-6;
    let unconstrained = mpc_forces
        + normal
            .cholesky()
            .expect("positive definite")
            .solve(&(a.transpose() * (desired_wrench - a * mpc_forces)));
    assert!((solution.forces - unconstrained).norm() <= 1e-6, "{:?}", solution.forces);
    let clarabel = reference().solve(&problem).expect("clarabel runs");
    assert!((clarabel.forces - solution.forces).norm() <= 1e-4);
}

#[test]
fn clarabel_updates_in_place_and_rebuilds_when_the_stance_set_changes() {
    let (quad, config, jacobian) = standing();
    let weight = quad.total_mass() * quad.gravity;
    let mut problem = ReactiveQp {
        wrench_map: wrench_map(&jacobian),
        desired_wrench: quad.gravity_forces(&config).fixed_rows::<6>(0).into(),
        mpc_forces: Vector12::from_fn(|i, _| if i % 3 == 2 { weight / 4.0 } else { 0.0 }),
        weights: QpWeights::diagonal([1.0, 1.0, 1.0, 10.0, 10.0, 10.0], 1e-4, 1e-2),
        cone: FrictionCone { friction: 0.6, max_normal_force: 150.0 },
        stance: [true; 4],
    };
    let mut solver = reference();
    assert!(solver.solve(&problem).expect("solves").rebuilt);
    // New numbers, same stance set: updated in place, and the same as a fresh build.
    problem.desired_wrench += Vector6::new(10.0, -5.0, 20.0, 1.0, -2.0, 0.5);
    problem.cone.friction = 0.4;
    problem.weights.mpc *= 3.0;
    let updated = solver.solve(&problem).expect("solves");
    assert!(!updated.rebuilt);
    let fresh = reference().solve(&problem).expect("solves");
    assert!((updated.forces - fresh.forces).norm() <= 1e-6, "{updated:?} vs {fresh:?}");
    // A trot's stance pair: new cones, rebuilt; swing feet at zero.
    problem.stance = [true, false, false, true];
    let trot = solver.solve(&problem).expect("solves");
    assert!(trot.rebuilt);
    for i in [1, 2] {
        assert!(trot.forces.fixed_rows::<3>(3 * i).norm() <= 1e-8);
    }
    let gpgd = Gpgd::new(tight()).solve(&problem);
    assert!(
        (problem.objective(&gpgd.forces) - problem.objective(&trot.forces)).abs()
            <= 1e-6 * problem.objective(&trot.forces)
    );
}

#[test]
fn invalid_problems_are_reported_not_solved() {
    let (_, _, jacobian) = standing();
    let good = ReactiveQp {
        wrench_map: wrench_map(&jacobian),
        desired_wrench: Vector6::new(0.0, 0.0, 150.0, 0.0, 0.0, 0.0),
        mpc_forces: Vector12::from_fn(|i, _| if i % 3 == 2 { 37.0 } else { 0.0 }),
        weights: QpWeights::diagonal([1.0; 6], 1e-3, 1e-2),
        cone: FrictionCone { friction: 0.6, max_normal_force: 150.0 },
        stance: [true; 4],
    };
    let mut nan = good;
    nan.desired_wrench.x = f64::NAN;
    let mut frictionless = good;
    frictionless.cone.friction = 0.0;
    let mut unbounded = good;
    unbounded.cone.max_normal_force = f64::INFINITY;
    let mut solver = Gpgd::new(GpgdSettings { warm_start: WarmStart::Previous, ..configured() });
    assert!(solver.solve(&good).converged());
    for (problem, error) in [
        (nan, QpError::NonFinite { field: "desired_wrench" }),
        (frictionless, QpError::Friction(0.0)),
        (unbounded, QpError::MaxNormalForce(f64::INFINITY)),
    ] {
        let solution = solver.solve(&problem);
        assert_eq!(solution.status, GpgdStatus::InvalidProblem(error));
        assert_eq!(solution.forces, Vector12::zeros());
        assert!(reference().solve(&problem).is_err());
    }
    // Weights that are plainly not positive semidefinite (a negative diagonal in H): reported.
    let mut indefinite = good;
    indefinite.weights = QpWeights::diagonal([1.0; 6], -10.0, 0.0);
    let solution = Gpgd::new(configured()).solve(&indefinite);
    assert_eq!(solution.status, GpgdStatus::NotConvex);
    assert_eq!(solution.forces, Vector12::zeros());
}

#[test]
fn a_gpgd_solve_does_not_allocate() {
    let (quad, config, jacobian) = standing();
    let weight = quad.total_mass() * quad.gravity;
    let problem = ReactiveQp {
        wrench_map: wrench_map(&jacobian),
        desired_wrench: quad.gravity_forces(&config).fixed_rows::<6>(0).into(),
        mpc_forces: Vector12::from_fn(|i, _| if i % 3 == 2 { weight / 2.0 } else { 3.0 }),
        weights: QpWeights::diagonal([1.0, 1.0, 1.0, 10.0, 10.0, 10.0], 1e-4, 1e-2),
        cone: FrictionCone { friction: 0.6, max_normal_force: 150.0 },
        stance: [true, false, false, true],
    };
    let mut solver = Gpgd::new(GpgdSettings { warm_start: WarmStart::Previous, ..configured() });
    // The counter itself works: a Vec allocates.
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);
    let count = allocations_in(|| {
        for _ in 0..3 {
            let solution = solver.solve(std::hint::black_box(&problem));
            std::hint::black_box((solution, kkt_residual(&problem, &solution.forces)));
        }
    });
    assert_eq!(count, 0, "allocations in a GPGD solve");
}
