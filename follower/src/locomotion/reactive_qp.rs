//! The reactive whole-body QP of the paper's Section III (Eq. `didc_optimization`):
//!
//! ```text
//!   F_c* = argmin  (J_abᵀ F_c − τ_b)ᵀ S₁ (J_abᵀ F_c − τ_b)
//!          F_c ∈ K   + F_cᵀ W F_c + (F_c − F_mpc)ᵀ V (F_c − F_mpc)
//! ```
//!
//! # Variables, frames and data
//!
//! - F_c ∈ R¹²: the ground reaction forces on the robot at the four feet, in the leg order FL, FR,
//!   RL, RR, each expressed in the world frame G.
//! - J_abᵀ ∈ R⁶ˣ¹² ([`WrenchMap`], built by [`wrench_map`]): the base wrench of those forces, the
//!   base rows of [`OperationalJacobian::apply_transpose`]. Foot i contributes
//!   [Rᵀ f_i ; p_i × Rᵀ f_i]: the force and the moment about the trunk origin (not the COM), both
//!   in the base frame B, with R the base-to-world rotation and p_i the foot point in B.
//! - τ_b ∈ R⁶: the desired base wrench in that same frame (force; moment about the trunk origin).
//! - S₁ (6×6), W and V (12×12): weights, symmetric positive semidefinite (diagonal in practice, see
//!   [`QpWeights::diagonal`]). Only their symmetric parts matter; the code symmetrizes them, so
//!   any square matrix is accepted, but only positive semidefinite ones make the problem convex
//!   (GPGD checks only that H has no negative diagonal entry). W + V ≻ 0 makes it strongly
//!   convex with a unique solution.
//! - K = K₁ × … × K₄: a stance foot's set is the truncated friction cone
//!   Kᵢ = {f : ‖(f_x, f_y)‖ ≤ μ f_z, f_z ≤ f_z,max} ([`FrictionCone`]), an exact second-order cone
//!   whose axis is world z, the ground normal on flat ground (0 ≤ f_z follows from μ > 0); a swing
//!   foot's set is {0}.
//!
//! Written as ½ Fᵀ H F − cᵀ F + k ([`Quadratic`]) with S̃ = S₁ + S₁ᵀ, W̃ = W + Wᵀ, Ṽ = V + Vᵀ:
//! H = J_ab S̃ J_abᵀ + W̃ + Ṽ, c = J_ab S̃ τ_b + Ṽ F_mpc, k = τ_bᵀ S₁ τ_b + F_mpcᵀ V F_mpc.
//!
//! # Solvers
//!
//! [`Gpgd`] is the paper's solver (geometric projected gradient descent, from the authors' DIDC
//! work, Khandelwal et al. 2024): projected gradient steps x⁺ = P_K(y − ∇f(y)/L) with the closed
//! form projection of [`FrictionCone::project`], accelerated by FISTA momentum with the adaptive
//! gradient restart of O'Donoghue and Candès (2015): momentum is reset whenever
//! (y − x⁺)ᵀ(x⁺ − x) > 0, i.e. when the step goes against the momentum. The step 1/L uses a
//! guaranteed upper bound L ≥ λ_max of the stance block of H ([`step_bound`]): the smaller of
//! its Frobenius norm and its Gershgorin (largest absolute row sum) bound. Every iterate,
//! and so every returned solution, lies in K exactly (up to rounding). It allocates nothing.
//!
//! [`ClarabelReference`] solves the same problem with the interior-point solver `clarabel` as a
//! reference: each stance foot is one second-order cone row block [μ f_z, f_x, f_y] (clarabel
//! orders a cone (t, x)) and one nonnegative row f_z,max − f_z ≥ 0; each swing foot is three zero
//! rows f = 0. It is rebuilt when the set of stance feet changes (the cones change) and updated
//! in place otherwise.
//!
//! [`kkt_residual`] measures optimality independently of either solver.

use crate::Vector12;
use crate::config::{ConfigError, check, non_negative, positive};
use crate::model::kinematics::OperationalJacobian;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DataUpdateError, DefaultSettings, DefaultSolver, IPSolver, SolverError, SolverStatus,
    SupportedConeT,
};
use nalgebra::{Matrix3, Matrix6, Rotation3, SMatrix, Vector3, Vector6};
use tandem_shared::robot::LEG_COUNT;

/// J_abᵀ: foot forces (12, in G) to the base wrench (force; moment about the trunk origin, in B).
pub type WrenchMap = SMatrix<f64, 6, 12>;
/// A 12×12 matrix over the foot forces.
pub type Matrix12 = SMatrix<f64, 12, 12>;

/// J_abᵀ from the operational-space Jacobian: block i is [Rᵀ ; p_i× Rᵀ], with p_i× the
/// cross-product matrix of p_i, so that `wrench_map(j) * f` equals the base rows of
/// `j.apply_transpose(&[0; f])`.
pub fn wrench_map(jacobian: &OperationalJacobian) -> WrenchMap {
    let rt = jacobian.rotation.transpose();
    let mut map = WrenchMap::zeros();
    for i in 0..LEG_COUNT {
        map.fixed_view_mut::<3, 3>(0, 3 * i).copy_from(&rt);
        map.fixed_view_mut::<3, 3>(3, 3 * i).copy_from(&(jacobian.points[i].cross_matrix() * rt));
    }
    map
}

/// The gains of the feedback wrench τ_b, per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedbackGains {
    /// COM position gains (x, y, z in G) [1/s²].
    pub kp_linear: Vector3<f64>,
    /// COM velocity gains (x, y, z in G) [1/s].
    pub kd_linear: Vector3<f64>,
    /// Attitude gains (roll, pitch, yaw in B) [1/s²].
    pub kp_angular: Vector3<f64>,
    /// Angular velocity gains (in B) [1/s].
    pub kd_angular: Vector3<f64>,
}

/// The measured base as the feedback wrench sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedbackState {
    /// R, B to G.
    pub rotation: Matrix3<f64>,
    /// Angular velocity in B [rad/s].
    pub angular_velocity_base: Vector3<f64>,
    /// The centre of mass in G [m].
    pub com: Vector3<f64>,
    /// Its velocity in G [m/s].
    pub com_velocity: Vector3<f64>,
    /// The centre of mass in B [m].
    pub com_in_base: Vector3<f64>,
    /// The estimated vertical external force on the trunk (G, + up) [N], fed forward as if at
    /// the COM: the feet carry the weight less it (a load's pull down included), so a carried
    /// load does not sag the trunk by its force over k_p.
    pub external_force_z_n: f64,
}

/// Where the feedback wrench steers the base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedbackTarget {
    /// COM position (G) [m].
    pub com: Vector3<f64>,
    /// COM velocity (G) [m/s].
    pub com_velocity: Vector3<f64>,
    /// COM acceleration, fed forward (G) [m/s²].
    pub com_acceleration: Vector3<f64>,
    /// Heading (roll and pitch are held at zero) [rad].
    pub yaw: f64,
    /// Yaw rate [rad/s].
    pub yaw_rate: f64,
}

/// The desired feedback wrench τ_b on the base of Eq. `didc_optimization`: a PD law on the
/// COM, with the target's acceleration and gravity fed forward, scaled by the mass, less the
/// estimated vertical external force (fed forward as well), and a PD
/// law on the attitude (the rotation vector from R to the target heading) scaled by the
/// trunk's inertia. The paper names τ_b without its law; this is the usual task-space PD of
/// the MIT Cheetah's balance controller. Returned in the QP's frame: force in B, moment about
/// the trunk origin in B (the COM's moment plus c_B × f).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedbackLaw {
    /// The gains.
    pub gains: FeedbackGains,
    /// The robot's mass [kg].
    pub mass_kg: f64,
    /// The trunk's rotational inertia about its COM, in B [kg m²].
    pub inertia: Matrix3<f64>,
    /// ‖g‖ [m/s²].
    pub gravity: f64,
}

impl FeedbackLaw {
    /// τ_b for the base at `state` steered to `target`.
    pub fn wrench(&self, state: &FeedbackState, target: &FeedbackTarget) -> Vector6<f64> {
        let k = &self.gains;
        let r = state.rotation;
        let force_g = (k.kp_linear.component_mul(&(target.com - state.com))
            + k.kd_linear.component_mul(&(target.com_velocity - state.com_velocity))
            + target.com_acceleration
            + Vector3::new(0.0, 0.0, self.gravity))
            * self.mass_kg
            - Vector3::new(0.0, 0.0, state.external_force_z_n);
        let desired = Rotation3::from_axis_angle(&Vector3::z_axis(), target.yaw);
        let attitude_error =
            (desired * Rotation3::from_matrix_unchecked(r).inverse()).scaled_axis();
        let omega_target = Vector3::new(0.0, 0.0, target.yaw_rate);
        let moment_b = self.inertia
            * (k.kp_angular.component_mul(&(r.transpose() * attitude_error))
                + k.kd_angular
                    .component_mul(&(r.transpose() * omega_target - state.angular_velocity_base)));
        let force_b = r.transpose() * force_g;
        let mut wrench = Vector6::zeros();
        wrench.fixed_rows_mut::<3>(0).copy_from(&force_b);
        wrench.fixed_rows_mut::<3>(3).copy_from(&(moment_b + state.com_in_base.cross(&force_b)));
        wrench
    }
}

/// One stance foot's feasible set, the truncated friction cone
/// Kᵢ = {f : ‖(f_x, f_y)‖ ≤ μ f_z, f_z ≤ f_z,max} (world z is the ground normal).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionCone {
    /// The friction coefficient μ (> 0).
    pub friction: f64,
    /// The largest normal force f_z,max in N (> 0, finite).
    pub max_normal_force: f64,
}

impl FrictionCone {
    /// The Euclidean projection onto Kᵢ, in closed form.
    ///
    /// First onto the untruncated cone C = {‖t‖ ≤ μ z} (t = (f_x, f_y), r = ‖t‖): a point of C
    /// stays; a point of the polar cone {μ r ≤ −z} goes to 0; any other point goes to the nearest
    /// point of the boundary ray through it, z' = (μ r + z)/(1 + μ²), t' = t μ z'/r.
    ///
    /// Then the cap H = {z ≤ z_max}. Lemma: for a closed convex C and a halfspace H, if
    /// p = P_C(x) ∉ H then q = P_{C∩H}(x) lies on ∂H. Proof: if q were in the interior of H,
    /// the segment from q to p lies in C (convexity) and its points near q in H too. Along it
    /// φ(s) = ‖x − q − s(p − q)‖² is convex with φ(1) < φ(0) (p is the unique nearest point of C
    /// and q ≠ p, q ∈ C), so φ(s) ≤ (1 − s)φ(0) + sφ(1) < φ(0) for every s ∈ (0, 1]: a point of
    /// C∩H near q would be nearer to x than q, a contradiction. If instead p ∈ H, p is nearest
    /// in C ⊇ C∩H and belongs to C∩H, so q = p. Hence: when z' ≤ z_max the cone projection is
    /// the answer; otherwise the answer is the projection onto C∩∂H, the disc
    /// {z = z_max, ‖t‖ ≤ μ z_max}, i.e. z = z_max and t radially clipped to radius μ z_max.
    ///
    /// Points of Kᵢ are returned unchanged, bit for bit.
    pub fn project(&self, f: &Vector3<f64>) -> Vector3<f64> {
        let mu = self.friction;
        let (x, y, z) = (f.x, f.y, f.z);
        let r = (x * x + y * y).sqrt();
        let (scale, cone_z) = if r <= mu * z {
            (1.0, z)
        } else if mu * r <= -z {
            (0.0, 0.0)
        } else {
            // Here r > 0: r = 0 would need z < 0 and z > 0 at once.
            let cone_z = (mu * r + z) / (1.0 + mu * mu);
            (mu * cone_z / r, cone_z)
        };
        if cone_z <= self.max_normal_force {
            return Vector3::new(scale * x, scale * y, cone_z);
        }
        let radius = mu * self.max_normal_force;
        let clip = if r <= radius { 1.0 } else { radius / r };
        Vector3::new(clip * x, clip * y, self.max_normal_force)
    }

    /// Whether f lies in Kᵢ up to `tolerance` (N): ‖t‖ ≤ μ f_z + tol and f_z ≤ f_z,max + tol.
    pub fn contains(&self, f: &Vector3<f64>, tolerance: f64) -> bool {
        f.xy().norm() <= self.friction * f.z + tolerance
            && f.z <= self.max_normal_force + tolerance
            && f.z >= -tolerance
    }
}

/// The weights S₁, W and V of Eq. `didc_optimization`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpWeights {
    /// S₁: on the base-wrench error (force rows in N⁻², moment rows in (N·m)⁻²).
    pub wrench: Matrix6<f64>,
    /// W: on the forces themselves.
    pub force: Matrix12,
    /// V: on the deviation from the MPC forces.
    pub mpc: Matrix12,
}

impl QpWeights {
    /// Diagonal weights: S₁ = diag(`wrench`), W = `force`·I, V = `mpc`·I.
    pub fn diagonal(wrench: [f64; 6], force: f64, mpc: f64) -> Self {
        Self {
            wrench: Matrix6::from_diagonal(&Vector6::from(wrench)),
            force: Matrix12::identity() * force,
            mpc: Matrix12::identity() * mpc,
        }
    }
}

/// One instance of the reactive QP (see the module documentation for frames and units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReactiveQp {
    /// J_abᵀ, e.g. from [`wrench_map`].
    pub wrench_map: WrenchMap,
    /// τ_b: the desired base wrench (force in N; moment about the trunk origin in N·m; in B).
    pub desired_wrench: Vector6<f64>,
    /// F_mpc: the MPC's forces for this tick (on the robot, in G).
    pub mpc_forces: Vector12,
    /// S₁, W, V.
    pub weights: QpWeights,
    /// The friction cone every stance foot shares.
    pub cone: FrictionCone,
    /// Which feet (FL, FR, RL, RR) are in stance; swing feet get zero force.
    pub stance: [bool; LEG_COUNT],
}

/// Why a [`ReactiveQp`] cannot be solved.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum QpError {
    /// A matrix or vector holds a NaN or an infinity.
    #[error("non-finite value in {field}")]
    NonFinite {
        /// The offending field.
        field: &'static str,
    },
    /// μ must be positive and finite.
    #[error("friction coefficient {0} is not positive and finite")]
    Friction(f64),
    /// f_z,max must be positive and finite.
    #[error("largest normal force {0} N is not positive and finite")]
    MaxNormalForce(f64),
}

/// f(F) = ½ Fᵀ H F − cᵀ F + k, the objective of a [`ReactiveQp`] as a quadratic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quadratic {
    /// H = J_ab S̃ J_abᵀ + W̃ + Ṽ (symmetric).
    pub hessian: Matrix12,
    /// c = J_ab S̃ τ_b + Ṽ F_mpc.
    pub linear: Vector12,
    /// k = τ_bᵀ S₁ τ_b + F_mpcᵀ V F_mpc.
    pub constant: f64,
}

impl ReactiveQp {
    /// Checks that every number is finite and that μ and f_z,max are positive.
    pub fn check(&self) -> Result<(), QpError> {
        let finite = |field, values: &[f64]| {
            // v·0 is 0 for finite v and NaN otherwise: one branch-free pass per field.
            if values.iter().map(|v| v * 0.0).sum::<f64>() == 0.0 {
                Ok(())
            } else {
                Err(QpError::NonFinite { field })
            }
        };
        finite("wrench_map", self.wrench_map.as_slice())?;
        finite("desired_wrench", self.desired_wrench.as_slice())?;
        finite("mpc_forces", self.mpc_forces.as_slice())?;
        finite("weights.wrench", self.weights.wrench.as_slice())?;
        finite("weights.force", self.weights.force.as_slice())?;
        finite("weights.mpc", self.weights.mpc.as_slice())?;
        let FrictionCone { friction, max_normal_force } = self.cone;
        if !(friction > 0.0 && friction.is_finite()) {
            return Err(QpError::Friction(friction));
        }
        if !(max_normal_force > 0.0 && max_normal_force.is_finite()) {
            return Err(QpError::MaxNormalForce(max_normal_force));
        }
        Ok(())
    }

    /// The objective as ½ Fᵀ H F − cᵀ F + k.
    pub fn quadratic(&self) -> Quadratic {
        let w = &self.weights;
        let s = w.wrench + w.wrench.transpose();
        let v = w.mpc + w.mpc.transpose();
        let s_map = s * self.wrench_map;
        Quadratic {
            hessian: self.wrench_map.tr_mul(&s_map) + w.force + w.force.transpose() + v,
            linear: s_map.tr_mul(&self.desired_wrench) + v * self.mpc_forces,
            constant: self.desired_wrench.dot(&(w.wrench * self.desired_wrench))
                + self.mpc_forces.dot(&(w.mpc * self.mpc_forces)),
        }
    }

    /// The objective of Eq. `didc_optimization`, evaluated term by term as the paper writes it.
    pub fn objective(&self, forces: &Vector12) -> f64 {
        let w = &self.weights;
        let error = self.wrench_map * forces - self.desired_wrench;
        let deviation = forces - self.mpc_forces;
        error.dot(&(w.wrench * error))
            + forces.dot(&(w.force * forces))
            + deviation.dot(&(w.mpc * deviation))
    }

    /// ∇f(F) = H F − c.
    pub fn gradient(&self, forces: &Vector12) -> Vector12 {
        let q = self.quadratic();
        q.hessian * forces - q.linear
    }

    /// The Euclidean projection P_K onto the feasible set: each stance foot onto its
    /// [`FrictionCone`], each swing foot to zero.
    pub fn project(&self, forces: &Vector12) -> Vector12 {
        let mut out = Vector12::zeros();
        for i in 0..LEG_COUNT {
            if self.stance[i] {
                let f: Vector3<f64> = forces.fixed_rows::<3>(3 * i).into();
                out.fixed_rows_mut::<3>(3 * i).copy_from(&self.cone.project(&f));
            }
        }
        out
    }

    /// Whether the forces are feasible up to `tolerance` (N): stance feet in their cone, swing
    /// feet within `tolerance` of zero in every component.
    pub fn contains(&self, forces: &Vector12, tolerance: f64) -> bool {
        (0..LEG_COUNT).all(|i| {
            let f: Vector3<f64> = forces.fixed_rows::<3>(3 * i).into();
            if self.stance[i] { self.cone.contains(&f, tolerance) } else { f.amax() <= tolerance }
        })
    }
}

/// The optimality measure r(F) = ‖F − P_K(F − ∇f(F))‖₂ (the natural, or projected-gradient
/// fixed-point, residual with unit step), independent of the solver that produced F.
///
/// For a convex problem r(F) = 0 exactly at the optima: F = P_K(F − ∇f(F)) is the variational
/// inequality ⟨∇f(F), G − F⟩ ≥ 0 for all G ∈ K. It is defined for infeasible F too (an interior-
/// point solution is feasible only to its tolerance). With H ≻ 0 (λ_min = m, λ_max = L) it bounds
/// the distance to the unique optimum F* from any F ∈ R¹² (Pang 1987):
/// ‖F − F*‖ ≤ (1 + L)/m · r(F). Its units are those of the forces when the weights are O(1);
/// scaling the whole objective by s scales it by at most max(1, s).
pub fn kkt_residual(problem: &ReactiveQp, forces: &Vector12) -> f64 {
    let gradient = problem.gradient(forces);
    (forces - problem.project(&(forces - gradient))).norm()
}

/// An upper bound on L = λ_max(H_ss), H_ss the stance block of H (swing forces are fixed at
/// zero, so only that block drives the iteration): the smaller of its Frobenius norm
/// ‖H_ss‖_F = (Σλ²)^½ and its largest absolute row sum ‖H_ss‖_∞ (the Gershgorin bound). Both are
/// ≥ λ_max for a symmetric H, and ‖H_ss‖_F ≤ √12 λ_max when H_ss ⪰ 0; on random and Go2
/// problems the smaller one is 1.0-1.5 λ_max. Zero when the stance block is zero.
pub fn step_bound(problem: &ReactiveQp) -> f64 {
    bound_of(&masked_quadratic(problem).hessian)
}

fn bound_of(hessian: &Matrix12) -> f64 {
    let gershgorin = (0..FORCES)
        .map(|i| hessian.row(i).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    hessian.norm().min(gershgorin)
}

/// The quadratic restricted to the stance forces: swing rows and columns of H and entries of c
/// zeroed, so that a gradient step leaves the (zero) swing forces where they are.
fn masked_quadratic(problem: &ReactiveQp) -> Quadratic {
    let mut q = problem.quadratic();
    for i in 0..LEG_COUNT {
        if !problem.stance[i] {
            q.hessian.fixed_columns_mut::<3>(3 * i).fill(0.0);
            q.hessian.fixed_rows_mut::<3>(3 * i).fill(0.0);
            q.linear.fixed_rows_mut::<3>(3 * i).fill(0.0);
        }
    }
    q
}

/// Where [`Gpgd`] starts (the start is projected onto K first, so it need not be feasible).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WarmStart {
    /// From the problem's F_mpc.
    #[default]
    Mpc,
    /// From the last solution this solver returned (F_mpc on the first solve or after a failed
    /// one).
    Previous,
}

/// Settings of [`Gpgd`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpgdSettings {
    /// The iteration cap (gradient steps).
    pub max_iterations: usize,
    /// Stop when one projected-gradient step moves the forces by at most
    /// `tolerance` · max(‖F‖, 1 N), i.e. ‖P_K(y − ∇f(y)/L) − y‖, the gradient mapping at y
    /// divided by L. Scaling the objective scales ∇f and L alike, so the test ignores it. On the
    /// benchmark's Go2 problems 1e-6 leaves the forces within 3e-3 N of the optimum and 1e-8
    /// within 2e-5 N.
    pub tolerance: f64,
    /// FISTA momentum with adaptive restart; plain projected gradient when false.
    pub accelerated: bool,
    /// The starting point.
    pub warm_start: WarmStart,
}

/// The follower configuration's `[qp]` table: the reactive QP's weights, the feedback wrench's
/// gains and the solver's limits.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QpParams {
    /// S₁ diagonal: force x, y, z, moment x, y, z.
    pub wrench_weights: [f64; 6],
    /// W diagonal (regularisation of the forces).
    pub force_weight: f64,
    /// V diagonal (closeness to the MPC forces).
    pub mpc_weight: f64,
    /// Position gains of the feedback wrench (x, y, z) [1/s²].
    pub kp_linear: [f64; 3],
    /// Velocity gains (x, y, z) [1/s].
    pub kd_linear: [f64; 3],
    /// Orientation gains (roll, pitch, yaw) [1/s²].
    pub kp_angular: [f64; 3],
    /// Angular velocity gains [1/s].
    pub kd_angular: [f64; 3],
    /// Largest normal force of a stance foot [N].
    pub max_normal_force_n: f64,
    /// GPGD iteration cap.
    pub max_iterations: usize,
    /// GPGD stopping tolerance on the projected-gradient step.
    pub tolerance: f64,
}

impl Default for QpParams {
    fn default() -> Self {
        Self {
            wrench_weights: [1.0, 1.0, 1.0, 100.0, 100.0, 10.0],
            force_weight: 1e-4,
            mpc_weight: 0.1,
            kp_linear: [30.0, 30.0, 100.0],
            kd_linear: [10.0, 10.0, 20.0],
            kp_angular: [3000.0, 3000.0, 200.0],
            kd_angular: [150.0, 150.0, 30.0],
            max_normal_force_n: 250.0,
            max_iterations: 200,
            tolerance: 1e-6,
        }
    }
}

impl QpParams {
    /// Checks the weights, gains and solver limits, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            self.wrench_weights.iter().all(|&w| non_negative(w)),
            "qp.wrench_weights",
            "expected ≥ 0",
        )?;
        check(
            non_negative(self.force_weight)
                && non_negative(self.mpc_weight)
                && self.force_weight + self.mpc_weight > 0.0,
            "qp.force_weight",
            "expected force_weight, mpc_weight ≥ 0 with a positive sum",
        )?;
        for (v, key) in [
            (self.kp_linear, "qp.kp_linear"),
            (self.kd_linear, "qp.kd_linear"),
            (self.kp_angular, "qp.kp_angular"),
            (self.kd_angular, "qp.kd_angular"),
        ] {
            check(v.iter().all(|&x| non_negative(x)), key, "expected ≥ 0")?;
        }
        check(positive(self.max_normal_force_n), "qp.max_normal_force_n", "expected > 0")?;
        check(self.max_iterations > 0, "qp.max_iterations", "expected > 0")?;
        check(positive(self.tolerance), "qp.tolerance", "expected > 0")
    }
}

impl GpgdSettings {
    /// The paper's solver as `qp.*` configures it: FISTA with adaptive restart, warm-started at
    /// the MPC's forces, `qp.max_iterations` and `qp.tolerance`.
    pub fn new(config: &QpParams) -> Self {
        Self {
            max_iterations: config.max_iterations,
            tolerance: config.tolerance,
            accelerated: true,
            warm_start: WarmStart::Mpc,
        }
    }
}

/// How a [`Gpgd`] solve ended. Not an error: every outcome comes with forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GpgdStatus {
    /// The step fell below the tolerance.
    Converged,
    /// The iteration cap was reached; the forces are the last (feasible) iterate.
    MaxIterations,
    /// The problem failed [`ReactiveQp::check`]; the forces are zero.
    InvalidProblem(QpError),
    /// A diagonal entry of the stance block of H is negative, so the weights are not positive
    /// semidefinite (a necessary condition only: it is all a solve checks); the forces are zero.
    NotConvex,
    /// An iterate became non-finite (e.g. weights that are not positive semidefinite); the
    /// forces are zero.
    NonFinite,
}

/// The result of one [`Gpgd`] solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpgdSolution {
    /// The forces, in K exactly (up to rounding) whatever the status.
    pub forces: Vector12,
    /// Gradient steps taken.
    pub iterations: usize,
    /// How it ended.
    pub status: GpgdStatus,
    /// The step bound L used (1/L is the step).
    pub step_bound: f64,
}

impl GpgdSolution {
    /// Whether the solve converged.
    pub fn converged(&self) -> bool {
        self.status == GpgdStatus::Converged
    }
}

/// The paper's GPGD solver for the reactive QP (module documentation). Fixed-size, allocation
/// free; it keeps only the last solution for warm starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gpgd {
    /// Its settings.
    pub settings: GpgdSettings,
    previous: Option<Vector12>,
}

impl Gpgd {
    /// A solver with these settings.
    pub fn new(settings: GpgdSettings) -> Self {
        Self { settings, previous: None }
    }

    /// Forgets the last solution.
    pub fn reset(&mut self) {
        self.previous = None;
    }

    /// Solves the problem (see [`GpgdSettings`] for the start and the stopping rule).
    pub fn solve(&mut self, problem: &ReactiveQp) -> GpgdSolution {
        if let Err(error) = problem.check() {
            return self.fail(GpgdStatus::InvalidProblem(error), 0.0);
        }
        let quadratic = masked_quadratic(problem);
        if quadratic.hessian.diagonal().iter().any(|&h| h < 0.0) {
            return self.fail(GpgdStatus::NotConvex, 0.0);
        }
        let bound = bound_of(&quadratic.hessian);
        // A zero stance block (no stance foot, or zero weights on it) has a constant gradient:
        // any step is safe, take 1.
        let step = if bound > 0.0 { 1.0 / bound } else { 1.0 };
        let start = match (self.settings.warm_start, self.previous) {
            (WarmStart::Previous, Some(previous)) => previous,
            _ => problem.mpc_forces,
        };
        let mut x = problem.project(&start);
        let mut y = x;
        let mut theta = 1.0_f64;
        let tolerance_squared = self.settings.tolerance * self.settings.tolerance;
        let mut iterations = 0;
        let mut status = GpgdStatus::MaxIterations;
        while iterations < self.settings.max_iterations {
            iterations += 1;
            let gradient = quadratic.hessian * y - quadratic.linear;
            let next = problem.project(&(y - gradient * step));
            // Squared norms: ‖next − y‖ ≤ tol · max(‖next‖, 1) without two square roots.
            let moved = (next - y).norm_squared();
            if !moved.is_finite() {
                return self.fail(GpgdStatus::NonFinite, bound);
            }
            if moved <= tolerance_squared * next.norm_squared().max(1.0) {
                x = next;
                status = GpgdStatus::Converged;
                break;
            }
            if self.settings.accelerated && (y - next).dot(&(next - x)) <= 0.0 {
                let theta_next = 0.5 * (1.0 + (1.0 + 4.0 * theta * theta).sqrt());
                y = next + (next - x) * ((theta - 1.0) / theta_next);
                theta = theta_next;
            } else {
                // Plain step, or a restart: the step went against the momentum.
                y = next;
                theta = 1.0;
            }
            x = next;
        }
        self.previous = Some(x);
        GpgdSolution { forces: x, iterations, status, step_bound: bound }
    }

    fn fail(&mut self, status: GpgdStatus, step_bound: f64) -> GpgdSolution {
        self.previous = None;
        GpgdSolution { forces: Vector12::zeros(), iterations: 0, status, step_bound }
    }
}

/// Why [`ClarabelReference::solve`] could not run clarabel.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// The problem failed [`ReactiveQp::check`].
    #[error(transparent)]
    InvalidProblem(#[from] QpError),
    /// clarabel refused to build the solver.
    #[error("clarabel setup: {0}")]
    Setup(#[from] SolverError),
    /// clarabel refused an in-place update.
    #[error("clarabel update: {0}")]
    Update(#[from] DataUpdateError),
}

/// The result of one [`ClarabelReference`] solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSolution {
    /// clarabel's primal solution (feasible to its tolerance only).
    pub forces: Vector12,
    /// clarabel's status.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Whether the solver was (re)built for this solve rather than updated in place.
    pub rebuilt: bool,
}

const FORCES: usize = 3 * LEG_COUNT;
/// Nonzeros of the upper triangle of the dense 12×12 P.
const P_NONZEROS: usize = FORCES * (FORCES + 1) / 2;

/// The reference solver: clarabel on the same problem (module documentation for the rows).
///
/// The pattern never changes for a given stance set (P is stored dense, zeros included, and
/// presolve and zero dropping are off), so successive solves update P, q, A and b in place; a
/// change of stance set changes the cones and rebuilds the solver. It allocates (it assembles
/// A and b every call, and clarabel allocates): a reference and a fallback, not for the tick.
pub struct ClarabelReference {
    settings: DefaultSettings<f64>,
    solver: Option<(DefaultSolver<f64>, [bool; LEG_COUNT])>,
    p_values: Vec<f64>,
    q: Vec<f64>,
}

impl std::fmt::Debug for ClarabelReference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClarabelReference")
            .field("built_for", &self.solver.as_ref().map(|(_, stance)| *stance))
            .finish_non_exhaustive()
    }
}

impl ClarabelReference {
    /// Settings for in-place updates at the given tolerance: quiet, presolve and zero dropping
    /// off (both forbid updates), equilibration off (updates would reuse a stale scaling),
    /// `tol_gap_abs = tol_gap_rel = tol_feas = tolerance`; iterative refinement stays on.
    pub fn settings(tolerance: f64) -> DefaultSettings<f64> {
        DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            equilibrate_enable: false,
            tol_gap_abs: tolerance,
            tol_gap_rel: tolerance,
            tol_feas: tolerance,
            ..DefaultSettings::default()
        }
    }

    /// A reference solver with these settings (see [`ClarabelReference::settings`]; presolve
    /// and zero dropping must stay off for in-place updates).
    pub fn new(settings: DefaultSettings<f64>) -> Self {
        Self {
            settings,
            solver: None,
            p_values: Vec::with_capacity(P_NONZEROS),
            q: Vec::with_capacity(FORCES),
        }
    }

    /// Solves the problem with clarabel.
    pub fn solve(&mut self, problem: &ReactiveQp) -> Result<ReferenceSolution, ReferenceError> {
        problem.check()?;
        let quadratic = problem.quadratic();
        self.p_values.clear();
        for j in 0..FORCES {
            for i in 0..=j {
                self.p_values.push(quadratic.hessian[(i, j)]);
            }
        }
        self.q.clear();
        self.q.extend(quadratic.linear.iter().map(|c| -c));
        let (a, b, cones) = constraints(problem);
        let rebuilt;
        let solver = match &mut self.solver {
            Some((solver, stance)) if *stance == problem.stance => {
                rebuilt = false;
                solver.update_P(&self.p_values)?;
                solver.update_q(&self.q)?;
                solver.update_A(&a.nzval)?;
                solver.update_b(&b)?;
                solver
            }
            slot => {
                rebuilt = true;
                let p = upper_triangle_pattern(&self.p_values);
                let solver =
                    DefaultSolver::new(&p, &self.q, &a, &b, &cones, self.settings.clone())?;
                &mut slot.insert((solver, problem.stance)).0
            }
        };
        solver.solve();
        let solution = &solver.solution;
        Ok(ReferenceSolution {
            forces: Vector12::from_iterator(solution.x.iter().copied()),
            status: solution.status,
            iterations: solution.iterations,
            rebuilt,
        })
    }
}

/// The dense upper triangle of P in compressed-column form, values in column order.
fn upper_triangle_pattern(values: &[f64]) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(FORCES + 1);
    let mut rowval = Vec::with_capacity(P_NONZEROS);
    colptr.push(0);
    for j in 0..FORCES {
        rowval.extend(0..=j);
        colptr.push(rowval.len());
    }
    CscMatrix::new(FORCES, FORCES, colptr, rowval, values.to_vec())
}

/// A, b and the cones of clarabel's s = b − A x ∈ cones, foot by foot: a stance foot gives the
/// second-order cone [μ f_z, f_x, f_y] (rows −μ e_z, −e_x, −e_y; b = 0) and the nonnegative row
/// f_z,max − f_z (row e_z, b = f_z,max); a swing foot gives the zero rows −f (rows −I, b = 0).
fn constraints(problem: &ReactiveQp) -> (CscMatrix<f64>, Vec<f64>, Vec<SupportedConeT<f64>>) {
    let mu = problem.cone.friction;
    let (mut rows, mut cols, mut values) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    let mut cones = Vec::new();
    for i in 0..LEG_COUNT {
        let (x, y, z) = (3 * i, 3 * i + 1, 3 * i + 2);
        let row = b.len();
        if problem.stance[i] {
            for (r, c, v) in [(0, z, -mu), (1, x, -1.0), (2, y, -1.0), (3, z, 1.0)] {
                rows.push(row + r);
                cols.push(c);
                values.push(v);
            }
            b.extend([0.0, 0.0, 0.0, problem.cone.max_normal_force]);
            cones.push(SupportedConeT::SecondOrderConeT(3));
            cones.push(SupportedConeT::NonnegativeConeT(1));
        } else {
            for k in 0..3 {
                rows.push(row + k);
                cols.push(3 * i + k);
                values.push(-1.0);
            }
            b.extend([0.0; 3]);
            cones.push(SupportedConeT::ZeroConeT(3));
        }
    }
    let a = CscMatrix::new_from_triplets(b.len(), FORCES, rows, cols, values);
    (a, b, cones)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law() -> FeedbackLaw {
        FeedbackLaw {
            gains: FeedbackGains {
                kp_linear: Vector3::new(30.0, 40.0, 50.0),
                kd_linear: Vector3::new(5.0, 6.0, 7.0),
                kp_angular: Vector3::new(80.0, 90.0, 100.0),
                kd_angular: Vector3::new(8.0, 9.0, 10.0),
            },
            mass_kg: 15.0,
            inertia: Matrix3::from_diagonal(&Vector3::new(0.1, 0.3, 0.35)),
            gravity: 9.81,
        }
    }

    fn state(yaw: f64) -> FeedbackState {
        FeedbackState {
            rotation: *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix(),
            angular_velocity_base: Vector3::zeros(),
            com: Vector3::new(1.0, 2.0, 0.3),
            com_velocity: Vector3::zeros(),
            com_in_base: Vector3::new(0.02, 0.0, -0.01),
            external_force_z_n: 0.0,
        }
    }

    fn target_of(state: &FeedbackState, yaw: f64) -> FeedbackTarget {
        FeedbackTarget {
            com: state.com,
            com_velocity: state.com_velocity,
            com_acceleration: Vector3::zeros(),
            yaw,
            yaw_rate: 0.0,
        }
    }

    #[test]
    fn on_target_the_wrench_carries_the_weight_alone() {
        let (law, yaw) = (law(), 0.7);
        let state = state(yaw);
        let wrench = law.wrench(&state, &target_of(&state, yaw));
        let weight_b = state.rotation.transpose() * Vector3::new(0.0, 0.0, 15.0 * 9.81);
        assert!((wrench.fixed_rows::<3>(0) - weight_b).norm() < 1e-12, "{wrench}");
        let moment = state.com_in_base.cross(&weight_b);
        assert!((wrench.fixed_rows::<3>(3) - moment).norm() < 1e-12, "the weight's moment");
    }

    /// A load pulling the trunk down by 60 N (a rod's share) is carried by the feet on top of
    /// the weight, at the COM; a lift of the same size takes as much off.
    #[test]
    fn a_vertical_load_is_fed_forward_at_the_com() {
        let (law, yaw) = (law(), 0.3);
        let free = state(yaw);
        let on_target = law.wrench(&free, &target_of(&free, yaw));
        for load in [-60.0, 60.0] {
            let loaded = FeedbackState { external_force_z_n: load, ..free };
            let change = law.wrench(&loaded, &target_of(&loaded, yaw)) - on_target;
            let force_b = free.rotation.transpose() * Vector3::new(0.0, 0.0, -load);
            assert!((change.fixed_rows::<3>(0) - force_b).norm() < 1e-12, "{change}");
            let moment = free.com_in_base.cross(&force_b);
            assert!((change.fixed_rows::<3>(3) - moment).norm() < 1e-12, "{change}");
        }
    }

    #[test]
    fn each_error_pulls_back_with_its_gain() {
        let law = law();
        let state = state(0.0);
        let on_target = law.wrench(&state, &target_of(&state, 0.0));
        let mut target = target_of(&state, 0.0);
        target.com.y += 0.01;
        target.com_velocity.x += 0.1;
        let change = law.wrench(&state, &target) - on_target;
        let expected = Vector3::new(5.0 * 0.1, 40.0 * 0.01, 0.0) * 15.0;
        assert!((change.fixed_rows::<3>(0) - expected).norm() < 1e-12, "{change}");
        // A small heading error: a moment about z of I_zz k_p,yaw Δψ (and no other axis).
        let turned = law.wrench(&state, &target_of(&state, 0.01)) - on_target;
        assert!((turned[5] - 0.35 * 100.0 * 0.01).abs() < 1e-9, "{turned}");
        assert!(turned[3].abs() < 1e-12 && turned[4].abs() < 1e-12, "{turned}");
    }
}
