//! The ConvexMPC (paper Section III, Eq. mpc_optimization-mpc_constraints), tested by invariants
//! and closed forms: static balance, constraint satisfaction, a first-order optimality
//! certificate computed independently of the solver, the dynamics, yaw equivariance, in-place
//! updates against fresh solvers, no allocation per solve, and replay of dumped problems.

use clarabel::algebra::CscMatrix;
use clarabel::solver::SolverStatus::Solved;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT};
use nalgebra::{Matrix3, Rotation3, SMatrix, Vector3};
use std::path::PathBuf;
use tandem_follower::Quadruped;
use tandem_follower::locomotion::mpc::{
    ConvexMpc, MpcFailure, MpcInput, MpcPlan, MpcProblem, MpcSettings, MpcState,
};

#[path = "support/counting_allocator.rs"]
mod counting_allocator;
use counting_allocator::allocations_in;

type Matrix12 = SMatrix<f64, 12, 12>;
type Vector12 = SMatrix<f64, 12, 1>;
type Feet = [Vector3<f64>; 4];

const TROT: [[bool; 4]; 2] = [[true, false, false, true], [false, true, true, false]];

/// A small deterministic generator (xorshift64*), so that failures reproduce.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    fn vector(&mut self, half_width: f64) -> Vector3<f64> {
        Vector3::from_fn(|_, _| self.range(-half_width, half_width))
    }
}

/// The Go2 standing on flat ground (z = 0) with bent legs: the COM (the trunk's, as the MPC's
/// defaults have it) and the four contact points below the foot spheres, in G.
fn go2_stance(settings: &MpcSettings) -> (Vector3<f64>, Feet) {
    let quad = Quadruped::go2();
    let joints = tandem_follower::Vector12::from_fn(|i, _| [0.0, 0.8, -1.5][i % 3]);
    let feet = quad.feet(&joints).positions;
    let contact: Feet = feet.map(|p| p - Vector3::new(0.0, 0.0, quad.foot_radius));
    let height = -contact[0].z;
    let origin = Vector3::new(0.0, 0.0, height);
    (origin + settings.com_in_base, contact.map(|p| p + origin))
}

/// Feet in a rectangle centred under the COM.
fn symmetric_feet(com: &Vector3<f64>) -> Feet {
    [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)]
        .map(|(sx, sy)| com + Vector3::new(0.19 * sx, 0.14 * sy, -0.3))
}

fn trot_schedule(horizon: usize, offset: usize) -> Vec<[bool; 4]> {
    (0..horizon).map(|k| TROT[((k + offset) / 5) % 2]).collect()
}

/// A walking problem: velocity `v` (in G) and yaw rate `yaw_rate` from `state`, the reference
/// integrating them, the feet held where they are.
fn walking(
    settings: &MpcSettings,
    state: MpcState,
    feet: Feet,
    v: Vector3<f64>,
    yaw_rate: f64,
    contact: Vec<[bool; 4]>,
) -> MpcInput {
    let mut input = MpcInput::hold(settings.horizon, state, feet);
    for k in 1..=settings.horizon {
        let t = k as f64 * settings.dt;
        let r = &mut input.reference[k - 1];
        r.position = state.position + v * t;
        r.position.z = state.position.z;
        r.rpy = Vector3::new(0.0, 0.0, state.rpy.z + yaw_rate * t);
        r.velocity = Vector3::new(v.x, v.y, 0.0);
        r.angular_velocity = Vector3::new(0.0, 0.0, yaw_rate);
    }
    input.contact = contact;
    input
}

/// A random problem around the Go2's stance: tilted, moving, turning, with random references,
/// schedules (trot, stand, random) and foot positions.
fn random_problem(settings: &MpcSettings, rng: &mut Rng) -> MpcInput {
    let (com, feet) = go2_stance(settings);
    let yaw = rng.range(-3.0, 3.0);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
    let offset = rng.vector(0.5).component_mul(&Vector3::new(1.0, 1.0, 0.0));
    let feet = feet.map(|p| rz * p + offset + rng.vector(0.03));
    let state = MpcState {
        position: rz * com + offset + rng.vector(0.02),
        rpy: Vector3::new(rng.range(-0.1, 0.1), rng.range(-0.1, 0.1), yaw),
        velocity: rng.vector(0.5),
        angular_velocity: rng.vector(0.5),
    };
    let contact = match (rng.uniform() * 3.0) as usize {
        0 => trot_schedule(settings.horizon, (rng.uniform() * 10.0) as usize),
        1 => vec![[true; 4]; settings.horizon],
        _ => (0..settings.horizon).map(|_| std::array::from_fn(|_| rng.uniform() < 0.6)).collect(),
    };
    let v = rng.vector(0.8);
    let mut input = walking(settings, state, feet, v, rng.range(-1.0, 1.0), contact);
    for r in &mut input.reference {
        r.rpy.x += rng.range(-0.05, 0.05);
        r.rpy.y += rng.range(-0.05, 0.05);
    }
    input
}

fn solve(settings: &MpcSettings, input: &MpcInput) -> MpcPlan {
    let mut mpc = ConvexMpc::new(settings.clone()).expect("valid settings");
    mpc.solve(input).expect("solved").clone()
}

fn state_vector(s: &MpcState) -> Vector12 {
    Vector12::from_column_slice(&s.to_array())
}

/// The model of the module doc, written out again here: A_k and B_k of node k, linearised at the
/// measured state (k = 0) or the reference (k ≥ 1).
fn node_matrices(settings: &MpcSettings, input: &MpcInput, k: usize) -> (Matrix12, Matrix12) {
    let dt = settings.dt;
    let point = if k == 0 { &input.state } else { &input.reference[k - 1] };
    let rz = *Rotation3::from_axis_angle(&Vector3::z_axis(), point.rpy.z).matrix();
    let inertia_world = rz * settings.inertia * rz.transpose();
    let inverse = inertia_world.try_inverse().expect("inertia");
    let mut a = Matrix12::identity();
    a.fixed_view_mut::<3, 3>(0, 6).copy_from(&(Matrix3::identity() * dt));
    a.fixed_view_mut::<3, 3>(3, 9).copy_from(&(rz.transpose() * dt));
    let mut b = Matrix12::zeros();
    for leg in 0..4 {
        let lever = input.feet[k][leg] - point.position;
        b.fixed_view_mut::<3, 3>(6, 3 * leg)
            .copy_from(&(Matrix3::identity() * (dt / settings.mass)));
        b.fixed_view_mut::<3, 3>(9, 3 * leg).copy_from(&(inverse * lever.cross_matrix() * dt));
    }
    (a, b)
}

/// b: gravity and the vertical external force, on the vertical velocity.
fn gravity_term(settings: &MpcSettings, input: &MpcInput) -> Vector12 {
    let mut g = Vector12::zeros();
    g[8] = settings.dt * (input.external_force_z_n / settings.mass - settings.gravity);
    g
}

fn force_vector(forces: &Feet) -> Vector12 {
    Vector12::from_fn(|i, _| forces[i / 3][i % 3])
}

/// x_1 … x_N from x_0 and the forces, through x_{k+1} = A_k x_k + B_k u_k + b.
fn rollout(settings: &MpcSettings, input: &MpcInput, forces: &[Feet]) -> Vec<Vector12> {
    let mut x = state_vector(&input.state);
    let mut states = Vec::new();
    for (k, u) in forces.iter().enumerate() {
        let (a, b) = node_matrices(settings, input, k);
        x = a * x + b * force_vector(u) + gravity_term(settings, input);
        states.push(x);
    }
    states
}

/// The even share of the weight on each stance foot.
fn reference_forces(settings: &MpcSettings, contact: &[bool; 4]) -> Vector12 {
    let n = contact.iter().filter(|&&c| c).count();
    Vector12::from_fn(|i, _| {
        if i % 3 == 2 && contact[i / 3] { settings.mass * settings.gravity / n as f64 } else { 0.0 }
    })
}

fn diagonal(w: &[f64]) -> Vector12 {
    Vector12::from_fn(|i, _| w[i % w.len()])
}

/// The cost of Eq. mpc_optimization as a function of the forces alone (states by rollout), and
/// its gradient by the adjoint recursion: an independent, dense evaluation of the QP.
fn cost_and_gradient(
    settings: &MpcSettings,
    input: &MpcInput,
    forces: &[Feet],
) -> (f64, Vec<Vector12>) {
    let q = diagonal(&settings.state_weights);
    let r = diagonal(&settings.force_weights);
    let states = rollout(settings, input, forces);
    let n = forces.len();
    let mut cost = 0.0;
    let mut state_grad = vec![Vector12::zeros(); n];
    for k in 0..n {
        let e = states[k] - state_vector(&input.reference[k]);
        cost += e.dot(&q.component_mul(&e));
        state_grad[k] = 2.0 * q.component_mul(&e);
    }
    let mut gradient = vec![Vector12::zeros(); n];
    // λ_k = ∂J/∂x_k (k = 1…N): λ_N = 2Q e_N, λ_k = 2Q e_k + A_kᵀ λ_{k+1}; ∂J/∂u_k = 2R(u_k − u_ref) + B_kᵀ λ_{k+1}.
    let mut lambda = Vector12::zeros();
    for k in (0..n).rev() {
        lambda += state_grad[k];
        let (a, b) = node_matrices(settings, input, k);
        let du = force_vector(&forces[k]) - reference_forces(settings, &input.contact[k]);
        cost += du.dot(&r.component_mul(&du));
        gradient[k] = 2.0 * r.component_mul(&du) + b.transpose() * lambda;
        lambda = a.transpose() * lambda;
    }
    (cost, gradient)
}

/// The Frank-Wolfe gap max_V ∇J(U)·(U − V) over the feasible forces V, an upper bound on
/// J(U) − J* for the convex QP. The feasible set is a product of one polytope per foot and node
/// (the truncated pyramid, {0} in swing), so the maximum is taken over each polytope's vertices.
fn frank_wolfe_gap(settings: &MpcSettings, input: &MpcInput, forces: &[Feet]) -> f64 {
    let (_, gradient) = cost_and_gradient(settings, input, forces);
    let mu = settings.friction;
    let mut gap = 0.0;
    for (k, g) in gradient.iter().enumerate() {
        for leg in 0..4 {
            if !input.contact[k][leg] {
                continue;
            }
            let g = Vector3::new(g[3 * leg], g[3 * leg + 1], g[3 * leg + 2]);
            let u = forces[k][leg];
            let mut vertices = Vec::new();
            for fz in [settings.min_normal_force, settings.max_normal_force] {
                for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                    vertices.push(Vector3::new(sx * mu * fz, sy * mu * fz, fz));
                }
            }
            gap += vertices.iter().map(|v| g.dot(&(u - v))).fold(f64::NEG_INFINITY, f64::max);
        }
    }
    gap
}

/// Every foot at every node obeys Eq. mpc_constraints; swing feet carry exactly nothing.
fn assert_feasible(settings: &MpcSettings, plan: &MpcPlan, slack: f64) {
    let mu = settings.friction;
    for (k, (forces, contact)) in plan.forces.iter().zip(&plan.contact).enumerate() {
        for leg in 0..4 {
            let f = forces[leg];
            if !contact[leg] {
                assert_eq!(f, Vector3::zeros(), "swing foot {leg} at node {k}");
                continue;
            }
            assert!(f.x.abs() <= mu * f.z + slack, "node {k} foot {leg}: f_x {f:?}");
            assert!(f.y.abs() <= mu * f.z + slack, "node {k} foot {leg}: f_y {f:?}");
            assert!(f.z >= settings.min_normal_force - slack, "node {k} foot {leg}: {f:?}");
            assert!(f.z <= settings.max_normal_force + slack, "node {k} foot {leg}: {f:?}");
        }
    }
}

fn assert_states_match_rollout(settings: &MpcSettings, input: &MpcInput, plan: &MpcPlan, tol: f64) {
    let rolled = rollout(settings, input, &plan.forces);
    assert_eq!(plan.states.len(), settings.horizon + 1);
    assert_eq!(plan.states[0], input.state);
    for (k, x) in rolled.iter().enumerate() {
        let predicted = state_vector(&plan.states[k + 1]);
        assert!((predicted - x).amax() < tol, "node {}: {:?} vs {:?}", k + 1, predicted, x);
    }
}

fn temp_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("tandem-mpc-{}-{name}.json", std::process::id()))
}

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

#[test]
fn defaults_come_from_the_go2_model() {
    let quad = Quadruped::go2();
    let s = MpcSettings::default();
    assert_eq!(s, MpcSettings::go2());
    assert!((s.mass - quad.total_mass()).abs() < 1e-12);
    assert!((s.mass - 15.206).abs() < 0.01, "total mass {}", s.mass);
    // The rotational inertia about the trunk's COM, carried back to the trunk origin by the
    // parallel-axis theorem, is the model's.
    let c = s.com_in_base;
    let m = quad.base_inertia.mass;
    let about_origin = s.inertia + m * (c.norm_squared() * Matrix3::identity() - c * c.transpose());
    assert!((about_origin - quad.base_inertia.rotational).amax() < 1e-12);
    assert!((c - quad.base_inertia.com()).norm() < 1e-15);
    assert!(s.friction >= 0.4 && s.friction <= 0.5);
    assert_eq!((s.horizon, s.dt), (10, 0.03));
    s.validate().expect("defaults are valid");
    let mpc = ConvexMpc::new(s).expect("builds");
    // 24 N variables, 12 N dynamics rows and 5 rows per foot and node.
    assert_eq!(mpc.size(), (240, 120 + 200));
    assert!(mpc.plan().is_none());
}

/// The MPC runs on its own thread (docs/conventions.md, Real-time rules): the solver must move
/// there, and its plan and input cross the mailbox.
#[test]
fn the_mpc_can_move_to_its_thread() {
    fn send<T: Send>() {}
    send::<ConvexMpc>();
    send::<MpcPlan>();
    send::<MpcInput>();
}

#[test]
fn bad_settings_are_refused() {
    let base = MpcSettings::go2();
    let cases: [fn(&mut MpcSettings); 6] = [
        |s| s.horizon = 0,
        |s| s.dt = -0.01,
        |s| s.friction = 0.0,
        |s| s.max_normal_force = -1.0,
        |s| s.inertia = Matrix3::zeros(),
        |s| s.state_weights[3] = f64::NAN,
    ];
    for change in cases {
        let mut s = base.clone();
        change(&mut s);
        assert!(ConvexMpc::new(s).is_err());
    }
}

#[test]
fn standing_symmetric_reproduces_the_static_closed_form() {
    // COM above the centre of the support rectangle: m g/4 on each foot is an exact equilibrium,
    // has zero force cost, and so is the optimum; the robot does not move.
    let settings = MpcSettings::go2();
    let state = MpcState::at_rest(Vector3::new(0.3, -0.2, 0.28), 0.0);
    let input = MpcInput::hold(settings.horizon, state, symmetric_feet(&state.position));
    let plan = solve(&settings, &input);
    let weight = settings.mass * settings.gravity;
    for forces in &plan.forces {
        for f in forces {
            assert!((f - Vector3::new(0.0, 0.0, weight / 4.0)).norm() < 1e-4 * weight, "{f:?}");
        }
    }
    for s in &plan.states {
        assert!((state_vector(s) - state_vector(&state)).amax() < 1e-6);
    }
}

/// A vertical external force at the COM (a load pulling down, a hand lifting) changes what the
/// feet carry and nothing else: (m g − F_z)/4 on each foot of the symmetric stance is again an
/// exact, zero-cost equilibrium, and the plan holds still; the rollout with the force in b
/// reproduces the predicted states.
#[test]
fn a_vertical_external_force_is_carried_in_static_equilibrium() {
    let settings = MpcSettings::go2();
    let state = MpcState::at_rest(Vector3::new(0.1, 0.2, 0.28), 0.0);
    let weight = settings.mass * settings.gravity;
    for load in [-60.0, 40.0] {
        let mut input = MpcInput::hold(settings.horizon, state, symmetric_feet(&state.position));
        input.external_force_z_n = load;
        let plan = solve(&settings, &input);
        for forces in &plan.forces {
            for f in forces {
                let expected = Vector3::new(0.0, 0.0, (weight - load) / 4.0);
                assert!((f - expected).norm() < 1e-4 * weight, "load {load}: {f:?}");
            }
        }
        for s in &plan.states {
            assert!((state_vector(s) - state_vector(&state)).amax() < 1e-6, "load {load}");
        }
        assert_states_match_rollout(&settings, &input, &plan, 1e-6);
    }
    let mut bad = MpcInput::hold(settings.horizon, state, symmetric_feet(&state.position));
    bad.external_force_z_n = f64::NAN;
    let mut mpc = ConvexMpc::new(settings.clone()).unwrap();
    assert!(mpc.solve(&bad).is_err(), "a non-finite force is refused");
}

/// On the Go2's own feet, whose centre lies 4 cm behind the trunk COM, one plan is not an exact
/// equilibrium (the cost trades a little drift for a more even share of the weight), but in
/// closed loop on its own model, re-planned every Δt, the robot settles where the forces are
/// static: m g up, nothing sideways, no moment about the COM, and it stays near x_ref.
#[test]
fn standing_go2_settles_into_static_equilibrium() {
    let settings = MpcSettings::go2();
    let weight = settings.mass * settings.gravity;
    let (com, feet) = go2_stance(&settings);
    for yaw in [0.0, 1.3] {
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        let feet = feet.map(|p| rz * p);
        let start = MpcState::at_rest(rz * com, yaw);
        let mut input = MpcInput::hold(settings.horizon, start, feet);
        let mut mpc = ConvexMpc::new(settings.clone()).unwrap();

        let first = mpc.solve(&input).unwrap().clone();
        let total: Vector3<f64> = first.forces[0].iter().sum();
        assert!((total.z - weight).abs() < 0.01 * weight, "{total:?}");
        assert_states_match_rollout(&settings, &input, &first, 1e-6);

        let mut forces = first.forces[0];
        for _ in 0..200 {
            let (a, b) = node_matrices(&settings, &input, 0);
            let x = a * state_vector(&input.state)
                + b * force_vector(&forces)
                + gravity_term(&settings, &input);
            input.state = MpcState::from_slice(x.as_slice());
            forces = mpc.solve(&input).unwrap().forces[0];
        }
        let state = input.state;
        let total: Vector3<f64> = forces.iter().sum();
        let moment: Vector3<f64> =
            (0..4).map(|i| (feet[i] - state.position).cross(&forces[i])).sum();
        assert!((total.z - weight).abs() < 1e-3 * weight, "yaw {yaw}: {total:?}");
        assert!(total.xy().norm() < 1e-3 * weight, "yaw {yaw}: {total:?}");
        assert!(moment.norm() < 1e-3, "yaw {yaw}: moment {moment:?} N·m");
        assert!(state.velocity.norm() < 1e-4 && state.angular_velocity.norm() < 1e-4, "{state:?}");
        assert!((state.position - start.position).norm() < 0.03, "{state:?}");
        assert!((state.rpy - start.rpy).norm() < 0.02, "{state:?}");
    }
}

#[test]
fn constraints_hold_on_random_problems() {
    let mut rng = Rng(0x5eed_1234_abcd_0001);
    let mut settings = MpcSettings::go2();
    for case in 0..40 {
        // Half of the cases with a least normal force, which adds the sixth row per foot.
        settings.min_normal_force = if case % 2 == 0 { 0.0 } else { 5.0 };
        let input = random_problem(&settings, &mut rng);
        let plan = solve(&settings, &input);
        assert_feasible(&settings, &plan, 1e-6);
    }
}

#[test]
fn dynamics_rollout_reproduces_the_predicted_states() {
    let mut rng = Rng(0xd1ce_0000_0000_0042);
    let settings = MpcSettings::go2();
    let mut tight = settings.clone();
    tight.tolerance = 1e-10;
    for _ in 0..20 {
        let input = random_problem(&settings, &mut rng);
        let plan = solve(&settings, &input);
        // The solver meets the dynamics rows to its feasibility tolerance (about 2e-8 seen).
        assert_states_match_rollout(&settings, &input, &plan, 1e-6);
        let exact = solve(&tight, &input);
        assert_states_match_rollout(&settings, &input, &exact, 1e-9);
    }
}

/// Optimality, checked against a dense reference built here independently of the solver's
/// sparse matrices: the cost as a function of the forces alone (states by rollout) and its
/// gradient by the adjoint recursion. For a convex problem over a product of polytopes, the
/// Frank-Wolfe gap max_V ∇J(U*)·(U* − V) (a maximum over vertices, foot by foot) bounds the
/// suboptimality J(U*) − J*; for the exact optimum it is zero. This needs no duals from clarabel
/// and no second formulation, and a perturbed plan shows that it has teeth.
#[test]
fn plans_are_optimal_by_a_dense_first_order_certificate() {
    let mut rng = Rng(0x0b7e_cafe_0000_0007);
    let settings = MpcSettings::go2();
    let mut tight = settings.clone();
    tight.tolerance = 1e-10;
    for case in 0..20 {
        let input = random_problem(&settings, &mut rng);
        let plan = solve(&settings, &input);
        let (cost, _) = cost_and_gradient(&settings, &input, &plan.forces);
        let gap = frank_wolfe_gap(&settings, &input, &plan.forces);
        // Seen at most 2.4e-5 relative on such problems at the default 1e-7.
        assert!(gap < 2e-4 * (1.0 + cost), "case {case}: gap {gap:e}, cost {cost:e}");

        let exact = solve(&tight, &input);
        let gap_tight = frank_wolfe_gap(&settings, &input, &exact.forces);
        assert_eq!(exact.status, clarabel::solver::SolverStatus::Solved);
        // Seen at most 2e-8 relative at 1e-10.
        assert!(gap_tight < 2e-7 * (1.0 + cost), "case {case}: gap {gap_tight:e} at 1e-10");
        // The cost is flat in the forces (R = 4e-5), so a small gap still leaves force errors of
        // order sqrt(gap/R): at most 0.18 N seen at 1e-7 against 1e-10 on these random problems.
        for (a, b) in plan.forces.iter().flatten().zip(exact.forces.iter().flatten()) {
            assert!((a - b).norm() < 0.5, "case {case}: {a:?} vs {b:?}");
        }

        // Teeth: node 0's forces scaled by 0.9 stay feasible (the pyramid is a cone) but, the
        // optimum being unique (R > 0), cost more, and the certificate sees it.
        let mut worse = exact.forces.clone();
        worse[0] = worse[0].map(|f| f * 0.9);
        let (exact_cost, _) = cost_and_gradient(&settings, &input, &exact.forces);
        let (worse_cost, _) = cost_and_gradient(&settings, &input, &worse);
        let worse_gap = frank_wolfe_gap(&settings, &input, &worse);
        if input.contact[0].iter().any(|&c| c) {
            assert!(worse_cost > exact_cost, "case {case}");
            assert!(worse_gap > 1e3 * gap_tight.max(1e-12), "case {case}: {worse_gap:e}");
        }
    }
}

#[test]
fn forward_velocity_reference_pushes_forward() {
    let settings = MpcSettings::go2();
    let (com, feet) = go2_stance(&settings);
    let state = MpcState::at_rest(com, 0.0);
    for (trot, contact) in
        [(false, vec![[true; 4]; settings.horizon]), (true, trot_schedule(settings.horizon, 0))]
    {
        // Against the same schedule without the velocity: on one diagonal the COM is off the
        // support line, and holding it takes horizontal forces of its own.
        let still = walking(&settings, state, feet, Vector3::zeros(), 0.0, contact.clone());
        let input = walking(&settings, state, feet, Vector3::new(0.5, 0.0, 0.0), 0.0, contact);
        let plan = solve(&settings, &input);
        let base: Vector3<f64> = solve(&settings, &still).forces[0].iter().sum();
        let push = plan.forces[0].iter().sum::<Vector3<f64>>() - base;
        assert!(push.x > 5.0, "net forward force {push:?}");
        // On a diagonal, the forward push's pitch moment is met by moving weight between two
        // feet on a diagonal, which rolls too, and that takes sideways force: only the velocity
        // is forward.
        if !trot {
            assert!(push.y.abs() < 0.1 * push.x, "{push:?}");
        }
        let end = plan.states[settings.horizon].velocity;
        assert!(end.x > 0.2 && end.y.abs() < 0.5 * end.x, "{end:?}");
        assert_feasible(&settings, &plan, 1e-6);
    }
}

#[test]
fn trot_puts_force_on_stance_feet_only() {
    let settings = MpcSettings::go2();
    let (com, feet) = go2_stance(&settings);
    let state = MpcState::at_rest(com, 0.0);
    let contact = trot_schedule(settings.horizon, 2);
    let input = walking(&settings, state, feet, Vector3::new(0.3, 0.1, 0.0), 0.5, contact.clone());
    let plan = solve(&settings, &input);
    let weight = settings.mass * settings.gravity;
    for (k, forces) in plan.forces.iter().enumerate() {
        let mut vertical = 0.0;
        for leg in 0..4 {
            if contact[k][leg] {
                assert!(forces[leg].z > 0.2 * weight, "node {k} stance {leg}: {:?}", forces[leg]);
                vertical += forces[leg].z;
            } else {
                assert_eq!(forces[leg], Vector3::zeros(), "node {k} swing {leg}");
            }
        }
        assert!((vertical - weight).abs() < 0.3 * weight, "node {k}: {vertical} N");
    }
    assert_feasible(&settings, &plan, 1e-6);
}

/// Rotates a problem by `angle` about the world z axis through the origin.
fn yawed(input: &MpcInput, angle: f64) -> MpcInput {
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), angle);
    let turn = |s: &MpcState| MpcState {
        position: rz * s.position,
        rpy: s.rpy + Vector3::new(0.0, 0.0, angle),
        velocity: rz * s.velocity,
        angular_velocity: rz * s.angular_velocity,
    };
    MpcInput {
        state: turn(&input.state),
        reference: input.reference.iter().map(turn).collect(),
        contact: input.contact.clone(),
        feet: input.feet.iter().map(|f| f.map(|p| rz * p)).collect(),
        external_force_z_n: input.external_force_z_n,
    }
}

/// The yaw-only linearisation (Φ̇ = Rz(ψ)ᵀ ω, I_G = Rz I_B Rzᵀ) makes the MPC independent of the
/// heading: the same problem turned by 90° about z (the pyramid's own symmetry) gives the same
/// forces turned by 90°. The paper's literal Φ̇ = ω would not: at a 90° heading it couples a
/// world-x rotation to roll, so a pitch reference would be chased with roll torques.
#[test]
fn the_plan_turns_with_the_problem() {
    let mut settings = MpcSettings::go2();
    settings.tolerance = 1e-10;
    let mut rng = Rng(0x7a3_0000_0000_0099);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
    let mut worst = 0.0f64;
    for case in 0..8 {
        let mut input = random_problem(&settings, &mut rng);
        // A pitch target and a tilted start, so that attitude matters.
        input.state.rpy.x = 0.05;
        for r in &mut input.reference {
            r.rpy.y = 0.08;
        }
        let plan = solve(&settings, &input);
        let turned = yawed(&input, std::f64::consts::FRAC_PI_2);
        let turned_plan = solve(&settings, &turned);
        assert_eq!((plan.status, turned_plan.status), (Solved, Solved));
        // The two problems differ in rounding, so clarabel's paths differ: equal within its
        // accuracy (up to 2e-3 N seen at 1e-10, on feet at a corner of the pyramid; the cost is
        // flat in the forces).
        for (a, b) in plan.forces.iter().flatten().zip(turned_plan.forces.iter().flatten()) {
            worst = worst.max((rz * a - b).norm());
        }
        for (a, b) in plan.states.iter().zip(&turned_plan.states) {
            assert!((a.rpy.xy() - b.rpy.xy()).norm() < 1e-6, "case {case}: {a:?} vs {b:?}");
        }
    }
    eprintln!("largest difference of turned forces: {worst:e} N");
    assert!(worst < 1e-2, "{worst:e} N");
}

/// One step of the predicted attitude, Φ_1 = Φ_0 + Δt Rz(ψ_0)ᵀ ω_0 (the forces do not enter it),
/// against the exact rotation R_1 = exp(Δt [ω_0]×) R_0 read back as roll-pitch-yaw. At a 90°
/// heading a world-x rotation is a pitch rate, not a roll rate.
#[test]
fn predicted_attitude_follows_the_rotation_at_any_heading() {
    let settings = MpcSettings::go2();
    let (com, feet) = go2_stance(&settings);
    for (yaw, omega) in [
        (std::f64::consts::FRAC_PI_2, Vector3::new(0.5, 0.0, 0.0)),
        (0.7, Vector3::new(0.3, -0.2, 0.5)),
        (-2.5, Vector3::new(-0.4, 0.4, -0.2)),
    ] {
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        let mut state = MpcState::at_rest(rz * com, yaw);
        state.angular_velocity = omega;
        let input = MpcInput::hold(settings.horizon, state, feet.map(|p| rz * p));
        let plan = solve(&settings, &input);
        let r0 = Rotation3::from_euler_angles(0.0, 0.0, yaw);
        let r1 = Rotation3::new(omega * settings.dt) * r0;
        let (roll, pitch, yaw1) = r1.euler_angles();
        let exact = Vector3::new(roll, pitch, yaw1);
        let predicted = plan.states[1].rpy;
        // Second order in Δt·|ω| (about 3e-4 here).
        assert!((predicted - exact).norm() < 2e-4, "{predicted:?} vs exact {exact:?}");
        // And it is the linearisation, to the solver's feasibility tolerance.
        let rates = (predicted - state.rpy) / settings.dt;
        assert!((rates - rz.inverse() * omega).norm() < 1e-5);
    }
    // At 90° the world-x rotation shows up as pitch: the paper's literal Φ̇ = ω would be roll.
    let yaw = std::f64::consts::FRAC_PI_2;
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
    let mut state = MpcState::at_rest(rz * com, yaw);
    state.angular_velocity = Vector3::new(0.5, 0.0, 0.0);
    let plan = solve(&settings, &MpcInput::hold(settings.horizon, state, feet.map(|p| rz * p)));
    assert!(plan.states[1].rpy.x.abs() < 1e-7);
    assert!((plan.states[1].rpy.y + 0.5 * settings.dt).abs() < 1e-7);
}

#[test]
fn in_place_updates_match_fresh_solvers() {
    let settings = MpcSettings::go2();
    let mut rng = Rng(0xabcd_ef01_2345_6789);
    let a = random_problem(&settings, &mut rng);
    let b = random_problem(&settings, &mut rng);
    let (com, feet) = go2_stance(&settings);
    let c = MpcInput::hold(settings.horizon, MpcState::at_rest(com, 0.0), feet);
    let mut mpc = ConvexMpc::new(settings.clone()).unwrap();
    let first = mpc.solve(&a).unwrap().clone();
    mpc.solve(&b).unwrap();
    mpc.solve(&c).unwrap();
    let again = mpc.solve(&a).unwrap().clone();
    let fresh = solve(&settings, &a);
    for (x, y) in [(&first, &fresh), (&again, &fresh)] {
        for (f, g) in x.forces.iter().flatten().zip(y.forces.iter().flatten()) {
            assert!((f - g).norm() < 1e-6, "{f:?} vs {g:?}");
        }
        assert_eq!(x.iterations, y.iterations);
    }
    let fresh_b = solve(&settings, &b);
    let mut other = ConvexMpc::new(settings).unwrap();
    other.solve(&c).unwrap();
    let b_after_c = other.solve(&b).unwrap();
    for (f, g) in b_after_c.forces.iter().flatten().zip(fresh_b.forces.iter().flatten()) {
        assert!((f - g).norm() < 1e-6, "{f:?} vs {g:?}");
    }
}

/// After the first solve, the MPC's own work allocates nothing. clarabel 0.11.1 itself allocates
/// once per solve: `Timers::reset_timer("solve")` clears the nested timer map, and the
/// "IP iteration" timer's map of sub-timers is allocated again. A bare clarabel solve of a tiny
/// QP shows the same count, so the MPC adds none.
#[test]
fn solves_allocate_only_what_clarabel_does() {
    let settings = MpcSettings::go2();
    let mut rng = Rng(0x0a11_0c00_0000_0001);
    let problems: Vec<MpcInput> = (0..4).map(|_| random_problem(&settings, &mut rng)).collect();
    let mut mpc = ConvexMpc::new(settings).unwrap();
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);

    // min x² subject to x ≥ 1, solved twice.
    let p = CscMatrix::new(1, 1, vec![0, 1], vec![0], vec![2.0]);
    let a = CscMatrix::new(1, 1, vec![0, 1], vec![0], vec![-1.0]);
    let bare_settings =
        DefaultSettings { verbose: false, presolve_enable: false, ..Default::default() };
    let mut bare =
        DefaultSolver::new(&p, &[0.0], &a, &[-1.0], &[NonnegativeConeT(1)], bare_settings).unwrap();
    bare.solve();
    let clarabel_own = allocations_in(|| bare.solve());
    assert!(clarabel_own <= 1, "{clarabel_own}");

    mpc.solve(&problems[0]).unwrap();
    for p in &problems {
        let count = allocations_in(|| {
            mpc.solve(p).unwrap();
        });
        assert_eq!(count, clarabel_own, "allocations in one solve");
    }
}

#[test]
fn plan_is_indexed_by_the_time_since_the_solve() {
    let settings = MpcSettings::go2();
    let (com, feet) = go2_stance(&settings);
    let state = MpcState::at_rest(com, 0.0);
    let input =
        walking(&settings, state, feet, Vector3::new(0.4, 0.0, 0.0), 0.0, trot_schedule(10, 0));
    let plan = solve(&settings, &input);
    let dt = settings.dt;
    assert_eq!(plan.node_at(0.0), 0);
    assert_eq!(plan.node_at(0.5 * dt), 0);
    assert_eq!(plan.node_at(1.01 * dt), 1);
    assert_eq!(plan.node_at(7.5 * dt), 7);
    assert_eq!(plan.node_at(100.0), settings.horizon - 1);
    assert_eq!(plan.node_at(-1.0), 0);
    assert_eq!(plan.node_at(f64::NAN), 0);
    assert_eq!(plan.forces_at(5.2 * dt), &plan.forces[5]);
}

#[test]
fn bad_input_is_a_status_and_keeps_the_last_plan() {
    let settings = MpcSettings::go2();
    let (com, feet) = go2_stance(&settings);
    let good = MpcInput::hold(settings.horizon, MpcState::at_rest(com, 0.0), feet);
    let mut mpc = ConvexMpc::new(settings.clone()).unwrap();
    let plan = mpc.solve(&good).unwrap().clone();
    let mut nan = good.clone();
    nan.state.velocity.x = f64::NAN;
    assert!(matches!(mpc.solve(&nan), Err(MpcFailure::BadInput(_))));
    let mut short = good.clone();
    short.contact.pop();
    assert!(matches!(mpc.solve(&short), Err(MpcFailure::BadInput(_))));
    assert_eq!(mpc.plan(), Some(&plan));
}

#[test]
fn dumped_problems_load_back_bit_for_bit() {
    let settings = MpcSettings::go2();
    let mut rng = Rng(0xf11e_0000_0000_0003);
    let input = random_problem(&settings, &mut rng);
    let path = temp_path("input");
    input.dump(&path).unwrap();
    assert_eq!(MpcInput::load(&path).unwrap(), input);
    let mpc = ConvexMpc::new(settings.clone()).unwrap();
    mpc.dump_problem(&input, &path).unwrap();
    let problem = MpcProblem::load(&path).unwrap();
    assert_eq!(problem, MpcProblem { settings, input });
    std::fs::remove_file(&path).unwrap();
}

/// A trotting, turning, sideways-walking problem at a heading of about 2 rad (regenerate with
/// `cargo test --test mpc -- --ignored write_fixtures`).
fn fixture_trot_turn() -> MpcProblem {
    let settings = MpcSettings::go2();
    let (com, feet) = go2_stance(&settings);
    let yaw = 2.1;
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
    let mut state = MpcState::at_rest(rz * com + Vector3::new(1.5, -0.7, 0.004), yaw);
    state.rpy.x = 0.04;
    state.rpy.y = -0.03;
    state.velocity = rz * Vector3::new(0.6, -0.2, 0.05);
    state.angular_velocity = Vector3::new(0.3, -0.2, 0.8);
    let feet = feet.map(|p| rz * p + Vector3::new(1.5, -0.7, 0.0));
    let input = walking(
        &settings,
        state,
        feet,
        rz * Vector3::new(0.8, -0.3, 0.0),
        1.0,
        trot_schedule(10, 3),
    );
    MpcProblem { settings, input }
}

/// The same problem with an iteration limit too small to converge: a failing solve to replay.
fn fixture_iteration_limit() -> MpcProblem {
    let mut problem = fixture_trot_turn();
    problem.settings.max_iterations = 3;
    problem
}

#[test]
#[ignore = "writes the fixture files"]
fn write_fixtures() {
    fixture_trot_turn().dump(fixture("mpc_trot_turn.json")).unwrap();
    fixture_iteration_limit().dump(fixture("mpc_iteration_limit.json")).unwrap();
}

#[test]
fn replays_the_fixture_problems() {
    let problem = MpcProblem::load(fixture("mpc_trot_turn.json")).expect("fixture");
    let settings = &problem.settings;
    let mut mpc = ConvexMpc::new(settings.clone()).unwrap();
    let plan = mpc.solve(&problem.input).expect("solves").clone();
    assert_feasible(settings, &plan, 1e-6);
    assert_states_match_rollout(settings, &problem.input, &plan, 1e-8);
    let (cost, _) = cost_and_gradient(settings, &problem.input, &plan.forces);
    assert!(frank_wolfe_gap(settings, &problem.input, &plan.forces) < 2e-4 * (1.0 + cost));

    // The failing problem fails with clarabel's status; the solver it failed in still solves the
    // good problem afterwards.
    let failing = MpcProblem::load(fixture("mpc_iteration_limit.json")).expect("fixture");
    let mut limited = ConvexMpc::new(failing.settings.clone()).unwrap();
    let err = limited.solve(&failing.input).unwrap_err();
    assert_eq!(err.status(), Some(clarabel::solver::SolverStatus::MaxIterations), "{err}");
    assert!(limited.plan().is_none());
    let again = mpc.solve(&problem.input).unwrap();
    assert_eq!(again, &plan);
}
