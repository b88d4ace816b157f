//! Kinematics against finite differences and closed forms (paper Eq. 3-4).

mod common;

use common::{H, configuration, derivative, relative_error, unit, velocity};
use nalgebra::{Matrix3, Rotation3, Vector3};
use proptest::prelude::*;
use tandem_follower::model::kinematics::{FootPoint, OperationalJacobian, jdot_nu};
use tandem_follower::{Configuration, Quadruped, Vector12, Vector18};
use tandem_shared::robot::Leg;

fn stand() -> Vector12 {
    Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3])
}

/// Foot points in the world for calf-fixed points.
fn feet_in_world(
    quad: &Quadruped,
    config: &Configuration,
    in_calf: &[Vector3<f64>; 4],
) -> [Vector3<f64>; 4] {
    let poses = quad.body_poses(config);
    std::array::from_fn(|i| poses[3 + 3 * i].point_to_parent(&in_calf[i]))
}

#[test]
fn standing_pose_puts_the_feet_where_the_menagerie_does() {
    // Closed form from the joint origins (docs/conventions.md, The Go2 model): hip at
    // (±0.1934, ±0.0465, 0), thigh 0.0955 further out, calf 0.213 below the thigh joint, foot
    // centre at (−0.002, 0, −0.213) in the calf frame; thigh and calf rotate about y.
    let quad = Quadruped::go2();
    let ry = |a: f64| *Rotation3::from_axis_angle(&Vector3::y_axis(), a).matrix();
    for leg in Leg::ALL {
        let (sx, sy) = (leg.fore_aft_sign(), leg.side_sign());
        let expected = Vector3::new(0.1934 * sx, 0.0465 * sy + 0.0955 * sy, 0.0)
            + ry(0.9)
                * (Vector3::new(0.0, 0.0, -0.213) + ry(-1.8) * Vector3::new(-0.002, 0.0, -0.213));
        let got = quad.foot_position(leg, &Vector3::new(0.0, 0.9, -1.8));
        assert!((got - expected).norm() < 1e-12, "{leg}: {got} vs {expected}");
        // The same, rounded: (+0.192 front / −0.195 rear, ±0.142, −0.266).
        let table = Vector3::new(if sx > 0.0 { 0.192 } else { -0.195 }, 0.142 * sy, -0.266);
        assert!((got - table).amax() < 1e-3, "{leg}: {got} vs table {table}");
    }
}

#[test]
fn hips_sit_at_the_joint_origins() {
    let quad = Quadruped::go2();
    for leg in Leg::ALL {
        let expected = Vector3::new(0.1934 * leg.fore_aft_sign(), 0.0465 * leg.side_sign(), 0.0);
        assert!((quad.hip_position(leg) - expected).norm() < 1e-12);
        // The hip joint does not move its own origin.
        let frames = quad.leg_frames(leg, &Vector3::new(0.4, 1.2, -1.5));
        assert!((frames.links[0].translation - expected).norm() < 1e-12);
    }
}

#[test]
fn contact_point_is_one_radius_below_the_centre() {
    let quad = Quadruped::go2();
    let mut config = Configuration::from_rpy(Vector3::new(0.2, -0.3, 0.8), stand());
    config.position = Vector3::new(0.3, -0.2, 0.29);
    let centre =
        feet_in_world(&quad, &config, &quad.foot_points_in_calf(&config, FootPoint::Centre));
    let contact =
        feet_in_world(&quad, &config, &quad.foot_points_in_calf(&config, FootPoint::Contact));
    for i in 0..4 {
        let drop = centre[i] - contact[i];
        assert!((drop - Vector3::new(0.0, 0.0, quad.foot_radius)).norm() < 1e-12, "{drop}");
    }
}

proptest! {
    #![proptest_config(common::cases(64))]

    #[test]
    fn leg_jacobians_match_finite_differences(config in configuration()) {
        let quad = Quadruped::go2();
        let feet = quad.feet(&config.joints);
        for leg in Leg::ALL {
            let q = config.leg_joints(leg);
            let mut fd = Matrix3::zeros();
            for k in 0..3 {
                let mut dq = Vector3::zeros();
                dq[k] = H;
                fd.set_column(k, &((quad.foot_position(leg, &(q + dq)) - quad.foot_position(leg, &(q - dq))) / (2.0 * H)));
            }
            let jac = quad.leg_jacobian(leg, &q);
            prop_assert!((jac - fd).amax() < 1e-8, "{leg}: {jac} vs {fd}");
            prop_assert_eq!(feet.jacobians[leg.index()], jac);
            prop_assert_eq!(feet.positions[leg.index()], quad.foot_position(leg, &q));
        }
    }

    #[test]
    fn operational_jacobian_matches_finite_differences(config in configuration(), contact in any::<bool>()) {
        let quad = Quadruped::go2();
        let point = if contact { FootPoint::Contact } else { FootPoint::Centre };
        // The calf-fixed points stay fixed while q moves: J is their Jacobian.
        let in_calf = quad.foot_points_in_calf(&config, point);
        let jac = OperationalJacobian::at_calf_points(&quad, &config, &in_calf).matrix();
        prop_assert!((jac - OperationalJacobian::new(&quad, &config, point).matrix()).amax() < 1e-14);
        for k in 0..18 {
            let fd = derivative(&config, &unit(k), |c| {
                let feet = feet_in_world(&quad, c, &in_calf);
                Vector18::from_fn(|r, _| if r < 6 { 0.0 } else { feet[(r - 6) / 3][(r - 6) % 3] })
            });
            let column = jac.column(k);
            for r in 6..18 {
                prop_assert!((column[r] - fd[r]).abs() < 1e-8, "J[{r},{k}] = {} vs {}", column[r], fd[r]);
            }
        }
        // Base rows: the identity on ν's base part, zero on the joints.
        prop_assert_eq!(jac.fixed_view::<6, 6>(0, 0).into_owned(), nalgebra::Matrix6::identity());
        prop_assert!(jac.fixed_view::<6, 12>(0, 6).iter().all(|v| *v == 0.0));
    }

    #[test]
    fn block_products_and_solve_agree_with_the_dense_matrix(config in configuration(), nu in velocity(), f in velocity()) {
        let quad = Quadruped::go2();
        let jac = OperationalJacobian::new(&quad, &config, FootPoint::Contact);
        let dense = jac.matrix();
        prop_assert!(relative_error((jac.apply(&nu)).as_slice(), (dense * nu).as_slice()) < 1e-12);
        let jt_f = jac.apply_transpose(&f);
        prop_assert!(relative_error(jt_f.as_slice(), (dense.transpose() * f).as_slice()) < 1e-12);
        // (Jᵀ)⁻¹ by four 3×3 solves inverts Jᵀ.
        let back = jac.solve_transpose(&jt_f).expect("bent legs are regular");
        prop_assert!(relative_error(back.as_slice(), f.as_slice()) < 1e-9, "{back} vs {f}");
    }

    #[test]
    fn jdot_nu_matches_finite_differences(config in configuration(), nu in velocity(), contact in any::<bool>()) {
        let quad = Quadruped::go2();
        let point = if contact { FootPoint::Contact } else { FootPoint::Centre };
        let in_calf = quad.foot_points_in_calf(&config, point);
        let fd = derivative(&config, &nu, |c| OperationalJacobian::at_calf_points(&quad, c, &in_calf).matrix()) * nu;
        let got = jdot_nu(&quad, &config, &nu, &in_calf);
        prop_assert!(relative_error(got.as_slice(), fd.as_slice()) < 1e-7, "{got} vs {fd}");
    }
}

#[test]
fn a_stretched_leg_is_reported_singular() {
    // With the foot on the thigh's line and the knee straight, the thigh and calf columns of
    // J_FL are parallel: no foot force can be recovered from the joint torques.
    let mut quad = Quadruped::go2();
    quad.legs[0].foot_in_calf = Vector3::new(0.0, 0.0, -0.213);
    let mut joints = stand();
    joints[2] = 0.0;
    let jac = OperationalJacobian::new(&quad, &Configuration::level(joints), FootPoint::Centre);
    let err = jac.solve_transpose(&Vector18::zeros()).expect_err("a straight leg is singular");
    assert_eq!(err.leg, Leg::FrontLeft);
    assert!(err.to_string().contains("FL leg"), "{err}");
    // The same pose with the knee bent is regular.
    let bent = OperationalJacobian::new(&quad, &Configuration::level(stand()), FootPoint::Centre);
    assert!(bent.solve_transpose(&Vector18::zeros()).is_ok());
}
