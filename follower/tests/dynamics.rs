//! Floating-base dynamics by invariant: energy, symmetry, the EOM identity, Coriolis structure
//! and statics (paper Eq. 1-2 and Section II-C).

mod common;

use common::{H, angular_velocity, configuration, derivative, relative_error, unit, velocity};
use nalgebra::{DMatrix, Matrix6, SMatrix, Vector3, Vector6};
use proptest::prelude::*;
use tandem_follower::model::kinematics::{FootPoint, OperationalJacobian};
use tandem_follower::model::spatial::{RigidInertia, Transform};
use tandem_follower::{Configuration, Matrix18, Quadruped, Vector12, Vector18};

/// Mass properties of the 13 bodies in body_poses order (trunk, then FL hip, thigh, calf, …).
fn body_inertias(quad: &Quadruped) -> Vec<RigidInertia> {
    let mut out = vec![quad.base_inertia];
    out.extend(quad.legs.iter().flat_map(|l| l.links.iter().map(|k| k.inertia)));
    out
}

fn armature(quad: &Quadruped) -> Vector12 {
    Vector12::from_iterator(quad.legs.iter().flat_map(|l| l.links.iter().map(|k| k.armature)))
}

/// Σ ½ m |v_c|² + ½ ωᵀ I_c ω + ½ armature q̇², with every body velocity from finite differences
/// of its world pose: independent of the dynamics code.
fn kinetic_energy(quad: &Quadruped, config: &Configuration, nu: &Vector18) -> f64 {
    let inertias = body_inertias(quad);
    let mut energy = 0.0;
    for (b, inertia) in inertias.iter().enumerate() {
        let com = inertia.com();
        let v = derivative(config, nu, |c| quad.body_poses(c)[b].point_to_parent(&com));
        let w = angular_velocity(config, nu, |c| quad.body_poses(c)[b].rotation);
        let rotation = quad.body_poses(config)[b].rotation;
        let cx = com.cross_matrix();
        let about_com = inertia.rotational + cx * cx * inertia.mass;
        energy += 0.5 * inertia.mass * v.norm_squared()
            + 0.5 * w.dot(&(rotation * about_com * rotation.transpose() * w));
    }
    let qd = nu.fixed_rows::<12>(6);
    energy + 0.5 * qd.component_mul(&qd).dot(&armature(quad))
}

fn potential_energy(quad: &Quadruped, config: &Configuration) -> f64 {
    let poses = quad.body_poses(config);
    body_inertias(quad)
        .iter()
        .zip(poses.iter())
        .map(|(inertia, pose)| inertia.mass * quad.gravity * pose.point_to_parent(&inertia.com()).z)
        .sum()
}

/// World-frame spatial Jacobian of body b (rows: velocity of the body point at the world
/// origin, then angular velocity), by finite differences of its pose.
fn spatial_jacobian(quad: &Quadruped, config: &Configuration, b: usize) -> SMatrix<f64, 6, 18> {
    let mut jac = SMatrix::<f64, 6, 18>::zeros();
    let pose = quad.body_poses(config)[b];
    for k in 0..18 {
        let e = unit(k);
        let w = angular_velocity(config, &e, |c| quad.body_poses(c)[b].rotation);
        let p_dot = derivative(config, &e, |c| quad.body_poses(c)[b].translation);
        let v_origin = p_dot - w.cross(&pose.translation);
        jac.fixed_view_mut::<3, 1>(0, k).copy_from(&v_origin);
        jac.fixed_view_mut::<3, 1>(3, k).copy_from(&w);
    }
    jac
}

/// Motion cross-product matrix v× in (linear, angular) ordering.
fn motion_cross(v: &Vector6<f64>) -> Matrix6<f64> {
    let (lin, ang) = (Vector3::new(v[0], v[1], v[2]), Vector3::new(v[3], v[4], v[5]));
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&ang.cross_matrix());
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&lin.cross_matrix());
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&ang.cross_matrix());
    m
}

/// The matrix of v ↦ v ×* f (Echeandia & Wensing 2021, "×̄*").
fn force_cross_bar(f: &Vector6<f64>) -> Matrix6<f64> {
    let (lin, ang) = (Vector3::new(f[0], f[1], f[2]), Vector3::new(f[3], f[4], f[5]));
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-lin.cross_matrix()));
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-lin.cross_matrix()));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-ang.cross_matrix()));
    m
}

/// The Coriolis matrix C(q, ν) = Σ_b J_bᵀ (I_b J̇_b + B_b J_b) with
/// B_b = ½[(v_b×*) I_b − I_b (v_b×) + (I_b v_b)×̄*], built from finite-difference Jacobians of
/// the bodies' world poses (Echeandia & Wensing 2021). With this C, Ṁ − 2C is skew-symmetric.
fn coriolis_matrix(quad: &Quadruped, config: &Configuration, nu: &Vector18) -> Matrix18 {
    let mut c = Matrix18::zeros();
    let poses = quad.body_poses(config);
    for (b, inertia) in body_inertias(quad).iter().enumerate() {
        let pose: Transform = poses[b];
        let world_inertia = pose.inertia_to_parent(inertia).to_matrix();
        let jac = spatial_jacobian(quad, config, b);
        let jac_dot = (spatial_jacobian(quad, &config.integrate(nu, 10.0 * H), b)
            - spatial_jacobian(quad, &config.integrate(nu, -10.0 * H), b))
            / (20.0 * H);
        let v = jac * nu;
        let cross = motion_cross(&v);
        let b_matrix = 0.5
            * (-cross.transpose() * world_inertia - world_inertia * cross
                + force_cross_bar(&(world_inertia * v)));
        c += jac.transpose() * (world_inertia * jac_dot + b_matrix * jac);
    }
    c
}

#[test]
fn total_mass_is_the_menagerie_figure() {
    // Trunk, then hip, thigh and lumped calf per leg: 6.921 + 4 × (0.678 + 1.152 + 0.241352).
    assert!((Quadruped::go2().total_mass() - 15.206).abs() < 5e-4);
}

proptest! {
    #![proptest_config(common::cases(32))]

    #[test]
    fn mass_matrix_is_symmetric_positive_definite(config in configuration()) {
        let m = Quadruped::go2().mass_matrix(&config);
        prop_assert!((m - m.transpose()).amax() < 1e-14);
        prop_assert!(m.cholesky().is_some());
        let eig = m.symmetric_eigenvalues();
        prop_assert!(eig.min() > 0.0, "{eig}");
    }

    #[test]
    fn mass_matrix_does_not_depend_on_the_base_pose(config in configuration()) {
        let quad = Quadruped::go2();
        let level = Configuration::level(config.joints);
        prop_assert!((quad.mass_matrix(&config) - quad.mass_matrix(&level)).amax() < 1e-14);
    }

    #[test]
    fn kinetic_energy_is_half_nu_m_nu(config in configuration(), nu in velocity()) {
        let quad = Quadruped::go2();
        let from_m = 0.5 * nu.dot(&(quad.mass_matrix(&config) * nu));
        let from_bodies = kinetic_energy(&quad, &config, &nu);
        prop_assert!((from_m - from_bodies).abs() < 1e-6 * from_bodies.max(1.0), "{from_m} vs {from_bodies}");
    }

    #[test]
    fn gravity_forces_are_the_gradient_of_potential_energy(config in configuration()) {
        let quad = Quadruped::go2();
        let g = quad.gravity_forces(&config);
        for k in 0..18 {
            let dv = derivative(&config, &unit(k), |c| potential_energy(&quad, c));
            prop_assert!((g[k] - dv).abs() < 1e-6, "η(q,0)[{k}] = {} vs dV = {dv}", g[k]);
        }
    }

    #[test]
    fn velocity_terms_do_no_work_beyond_the_change_of_inertia(config in configuration(), nu in velocity()) {
        // Energy balance of free motion without gravity: νᵀ C(q, ν) ν = ½ νᵀ Ṁ ν.
        let quad = Quadruped::go2();
        let coriolis = quad.nonlinear_effects(&config, &nu) - quad.gravity_forces(&config);
        let m_dot = derivative(&config, &nu, |q| quad.mass_matrix(q));
        let (power, half) = (nu.dot(&coriolis), 0.5 * nu.dot(&(m_dot * nu)));
        prop_assert!((power - half).abs() < 1e-6 * half.abs().max(1.0), "{power} vs {half}");
    }

    #[test]
    fn inverse_dynamics_is_m_nudot_plus_eta(config in configuration(), nu in velocity(), nu_dot in velocity()) {
        let quad = Quadruped::go2();
        let rnea = quad.inverse_dynamics(&config, &nu, &nu_dot);
        let eom = quad.mass_matrix(&config) * nu_dot + quad.nonlinear_effects(&config, &nu);
        prop_assert!(relative_error(rnea.as_slice(), eom.as_slice()) < 1e-12, "{rnea} vs {eom}");
    }
}

proptest! {
    // Nested finite differences over 13 bodies: fewer cases.
    #![proptest_config(common::cases(8))]

    #[test]
    fn coriolis_terms_satisfy_skew_symmetry(config in configuration(), nu in velocity()) {
        let quad = Quadruped::go2();
        let c = coriolis_matrix(&quad, &config, &nu);
        // The velocity part of η is C ν.
        let coriolis = quad.nonlinear_effects(&config, &nu) - quad.gravity_forces(&config);
        prop_assert!(relative_error((c * nu).as_slice(), coriolis.as_slice()) < 1e-5, "{} vs {coriolis}", c * nu);
        // Ṁ − 2C is skew-symmetric (Ṁ by differences of the CRBA along ν).
        let m_dot = derivative(&config, &nu, |q| quad.mass_matrix(q));
        let n = m_dot - 2.0 * c;
        let scale = m_dot.amax().max(1.0);
        prop_assert!((n + n.transpose()).amax() < 1e-5 * scale, "asymmetry {}", (n + n.transpose()).amax());
    }
}

/// Foot forces in G that hold the robot statically with zero base wrench: the least-norm
/// solution of the six base rows of the static EOM, η_b(q, 0) = Σ J_b,iᵀ f_i.
fn holding_forces(jac: &OperationalJacobian, gravity: &Vector18) -> Vector18 {
    let mut base_rows = DMatrix::zeros(6, 12);
    for k in 0..12 {
        let mut f = Vector18::zeros();
        f[6 + k] = 1.0;
        base_rows.column_mut(k).copy_from(&jac.apply_transpose(&f).fixed_rows::<6>(0));
    }
    let rhs = DMatrix::from_column_slice(6, 1, gravity.fixed_rows::<6>(0).as_slice());
    let f = base_rows.pseudo_inverse(1e-12).expect("full rank") * rhs;
    let mut out = Vector18::zeros();
    out.fixed_rows_mut::<12>(6).copy_from_slice(f.as_slice());
    out
}

#[test]
fn a_statically_standing_robot_reads_its_weight_on_the_feet_and_no_base_wrench() {
    let quad = Quadruped::go2();
    let joints = Vector12::from_fn(|i, _| [0.05, 0.85, -1.75][i % 3]);
    for rpy in [Vector3::zeros(), Vector3::new(0.1, -0.15, 0.7)] {
        let config = Configuration::from_rpy(rpy, joints);
        let jac = OperationalJacobian::new(&quad, &config, FootPoint::Contact);
        let eta = quad.nonlinear_effects(&config, &Vector18::zeros());
        let feet = holding_forces(&jac, &eta);
        // The joint torques that hold it: Sᵀτ = η − Jᵀ F_c (static EOM, paper Eq. 2).
        let held = eta - jac.apply_transpose(&feet);
        let tau = Vector12::from(held.fixed_rows::<12>(6));
        assert!(held.fixed_rows::<6>(0).amax() < 1e-9);
        // The paper's estimator fed with them: F̂ = −(Jᵀ)⁻¹(Sᵀτ − η).
        let mut s_tau = Vector18::zeros();
        s_tau.fixed_rows_mut::<12>(6).copy_from(&tau);
        let estimate = -jac.solve_transpose(&(s_tau - eta)).unwrap();
        let total: Vector3<f64> =
            (0..4).map(|i| Vector3::from(estimate.fixed_rows::<3>(6 + 3 * i))).sum();
        let weight = quad.total_mass() * quad.gravity;
        assert!((total - Vector3::new(0.0, 0.0, weight)).norm() < 1e-9, "{total} vs {weight}");
        assert!(
            estimate.fixed_rows::<6>(0).norm() < 1e-9,
            "base wrench {}",
            estimate.fixed_rows::<6>(0)
        );
    }
}

#[test]
fn a_wrench_on_the_base_is_recovered() {
    // A standing robot pushed by a known wrench W at the trunk: its feet take the difference.
    // η = Sᵀτ + Jᵀ[W; f] must then give back F̂_b = W and F̂_c = f.
    let quad = Quadruped::go2();
    let config = Configuration::from_rpy(
        Vector3::new(0.05, 0.1, -0.4),
        Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]),
    );
    let jac = OperationalJacobian::new(&quad, &config, FootPoint::Contact);
    let eta = quad.gravity_forces(&config);
    let wrench = Vector6::new(20.0, -12.0, -50.0, 1.5, -2.0, 0.7);
    let mut pushed = eta;
    let mut applied = Vector18::zeros();
    applied.fixed_rows_mut::<6>(0).copy_from(&wrench);
    pushed -= jac.apply_transpose(&applied);
    let mut forces = holding_forces(&jac, &pushed);
    let tau = pushed - jac.apply_transpose(&forces);
    forces.fixed_rows_mut::<6>(0).copy_from(&wrench);
    let mut s_tau = Vector18::zeros();
    s_tau.fixed_rows_mut::<12>(6).copy_from(&tau.fixed_rows::<12>(6));
    let estimate = -jac.solve_transpose(&(s_tau - eta)).unwrap();
    assert!(
        relative_error(estimate.as_slice(), forces.as_slice()) < 1e-10,
        "{estimate} vs {forces}"
    );
}

#[test]
fn armature_sits_on_the_joint_diagonal_only() {
    let mut bare = Quadruped::go2();
    let with = bare.clone();
    for leg in &mut bare.legs {
        for link in &mut leg.links {
            link.armature = 0.0;
        }
    }
    let config = Configuration::level(Vector12::from_fn(|i, _| [0.1, 0.7, -1.5][i % 3]));
    let diff = with.mass_matrix(&config) - bare.mass_matrix(&config);
    let expected =
        Matrix18::from_diagonal(&Vector18::from_fn(|i, _| if i < 6 { 0.0 } else { 0.01 }));
    assert!((diff - expected).amax() < 1e-15);
}
