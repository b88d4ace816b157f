//! The model at one state, as the JSON object of docs/conventions.md, Interface 1
//! (`tandem-follower model`). Other tools compare against it, so its fields are stable.

use crate::{Configuration, Quadruped, Vector18};
use serde::Serialize;
use tandem_shared::robot::{JOINT_NAMES, Leg};

/// The value of the `velocity_convention` field (docs/conventions.md, Interface 1).
pub const VELOCITY_CONVENTION: &str = "base_local_linear_angular";

/// Kinematics and dynamics of the quadruped at one state (base at the world origin).
#[derive(Debug, Clone, Serialize)]
pub struct ModelReport {
    /// The 12 joint names in tandem's order.
    pub joint_order: [&'static str; 12],
    /// Total mass [kg].
    pub total_mass: f64,
    /// Whole-robot centre of mass in B [m].
    pub com_in_base: [f64; 3],
    /// Foot points (sphere centres) in B [m].
    pub feet_in_base: [[f64; 3]; 4],
    /// d foot-in-B / d that leg's joints, rows x, y, z.
    pub leg_jacobians_in_base: [[[f64; 3]; 3]; 4],
    /// Joint block of M(q), armature included.
    pub joint_mass_matrix: Vec<[f64; 12]>,
    /// Joint part of η(q, 0).
    pub joint_gravity_torques: [f64; 12],
    /// M(q), 18×18, for ν = [v, ω, q̇] (v, ω in B).
    pub mass_matrix: Vec<[f64; 18]>,
    /// η(q, ν).
    pub bias: [f64; 18],
    /// Always [`VELOCITY_CONVENTION`].
    pub velocity_convention: &'static str,
}

impl ModelReport {
    /// Evaluates the model at `config` (its base position is ignored: the base sits at the
    /// world origin) and generalized velocity `nu`.
    pub fn compute(quad: &Quadruped, config: &Configuration, nu: &Vector18) -> Self {
        let config = Configuration { position: nalgebra::Vector3::zeros(), ..*config };
        let feet = quad.feet(&config.joints);
        let m = quad.mass_matrix(&config);
        let gravity = quad.gravity_forces(&config);
        let bias = quad.nonlinear_effects(&config, nu);
        Self {
            joint_order: JOINT_NAMES,
            total_mass: quad.total_mass(),
            com_in_base: quad.com_in_base(&config.joints).into(),
            feet_in_base: Leg::ALL.map(|leg| feet.positions[leg.index()].into()),
            leg_jacobians_in_base: Leg::ALL.map(|leg| {
                let j = feet.jacobians[leg.index()];
                std::array::from_fn(|r| std::array::from_fn(|c| j[(r, c)]))
            }),
            joint_mass_matrix: (6..18).map(|r| std::array::from_fn(|c| m[(r, 6 + c)])).collect(),
            joint_gravity_torques: std::array::from_fn(|i| gravity[6 + i]),
            mass_matrix: (0..18).map(|r| std::array::from_fn(|c| m[(r, c)])).collect(),
            bias: bias.into(),
            velocity_convention: VELOCITY_CONVENTION,
        }
    }
}
