//! The paper's predictive controller (Section III, Eq. mpc_optimization, mpc_dynamics and
//! mpc_constraints): the reduced-order ConvexMPC of Di Carlo et al. (2018) on the centre of mass,
//! solved as one sparse QP by clarabel, built once and updated in place.
//!
//! # Model
//! State x = [r, Φ, ṙ, ω] ∈ R¹²: COM position r in G, roll-pitch-yaw Φ (R = Rz(ψ)·Ry(θ)·Rx(φ)),
//! COM velocity ṙ in G and angular velocity ω in G. Input u_k = [f_1, f_2, f_3, f_4]: the ground
//! reaction force on the robot at each foot, in G, legs FL, FR, RL, RR. Per node k = 0…N−1:
//!
//! ```text
//! x_{k+1} = A_k x_k + B_k u_k + b
//! A_k = [ I  0  Δt·I  0            ]      b = [0; 0; Δt·g; 0],  g = (0, 0, −g)
//!       [ 0  I  0     Δt·Rz(ψ_k)ᵀ  ]
//!       [ 0  0  I     0            ]
//!       [ 0  0  0     I            ]
//! B_k = [ 0 … 0 ; 0 … 0 ; Δt/m·I … Δt/m·I ; Δt·I_G,k⁻¹[r_1,k]× … Δt·I_G,k⁻¹[r_4,k]× ]
//! I_G,k = Rz(ψ_k) I_B Rz(ψ_k)ᵀ,  r_i,k = p_i,k − r̄_k
//! ```
//!
//! **Orientation kinematics (the yaw-only linearisation).** For R = Rz·Ry·Rx the exact Euler
//! rates are Φ̇ = E(Φ)⁻¹ ω with E = [[cθcψ, −sψ, 0], [cθsψ, cψ, 0], [−sθ, 0, 1]]. At zero roll and
//! pitch E = Rz(ψ), so Φ̇ = Rz(ψ)ᵀ ω: this is Di Carlo's approximation (small roll and pitch, any
//! yaw), and what the Φ rows of A_k implement. The paper's A writes Φ̇ = ω, which is the same only
//! at ψ = 0: a robot that has turned 90° would read a world-x rotation as roll instead of pitch and
//! correct a pitch error with a roll torque. With ψ_k known in advance (the measured yaw at node 0,
//! the reference yaw after), A_k stays linear in the decision variables (a linear time-varying
//! model) and keeps one sparsity pattern. The same yaw rotates the body inertia into G
//! (I_G = Rz I_B Rzᵀ, roll and pitch neglected) and, as in Di Carlo, the gyroscopic term ω × I ω
//! is dropped. The tests check both: the problem is equivariant under a 90° yaw of everything,
//! and one step of the predicted attitude matches the exact rotation of R by ω.
//!
//! **Linearisation points.** Node 0 uses the measured state (its yaw and COM position); node
//! k ≥ 1 uses the reference state x_ref,k (the paper's r_{p_i/b} = r_{p_i,d,k} − r_{b,d,k}). The
//! caller passes the foot points p_i,k for every node ([`MpcInput::feet`], e.g. the planned
//! footholds; [`MpcInput::hold`] repeats one set), where the force acts: the contact point below
//! the foot sphere. The dynamics are explicit Euler with the affine gravity term b.
//!
//! # Cost
//! Σ_{k=1..N} (x_ref,k − x_k)ᵀ Q (x_ref,k − x_k) + Σ_{k=0..N−1} (u_ref,k − u_k)ᵀ R (u_ref,k − u_k)
//! with diagonal Q and R and u_ref,k = (0, 0, m g / n_k) on each of the n_k stance feet of node k
//! (zero on swing feet): penalising the deviation from an even share of the weight, rather than
//! the absolute force as Cheetah-Software does, keeps the plan from lifting the robot (170 N
//! planned against 149 N of weight with the absolute cost: docs/decisions.md, MPC force cost).
//! x_0 is given, so its term is constant and left out.
//!
//! # Constraints
//! Per node and foot, with s the contact flag of that node (row 0 of [`MpcInput::contact`] is the
//! measured contact ŝ, the later rows the gait schedule), one-sided rows only (no infinite bounds,
//! so clarabel's presolve has nothing to do and stays off):
//!
//! ```text
//!  f_x − μ f_z ≤ 0,  −f_x − μ f_z ≤ 0,  f_y − μ f_z ≤ 0,  −f_y − μ f_z ≤ 0,
//!  f_z ≤ s F_z,max,  −f_z ≤ −s F_z,min   (the last only when F_z,min > 0)
//! ```
//!
//! The pyramid rows imply f_z ≥ 0, so with F_z,min = 0 the lower row goes (15 % faster:
//! docs/decisions.md, MPC friction pyramid rows); a swing foot (s = 0) has f_z ≤ 0 and so f = 0.
//! Swing feet keep their variables, so the sparsity pattern never changes; the plan reports their
//! forces as exactly zero.
//!
//! # Solver
//! Sparse form: z = [x_1 … x_N, u_0 … u_{N−1}] (24 N variables), the dynamics as 12 N equality
//! rows (`ZeroCone`), the bounds as `NonnegativeCone` rows. clarabel is built once in
//! [`ConvexMpc::new`] with the measured settings of docs/decisions.md, MPC solver settings
//! (qdldl, presolve, equilibration and iterative refinement off, tolerances 1e-7, structural
//! zeros kept); every [`ConvexMpc::solve`] rewrites q, A and b in place (P depends on the
//! settings only) and allocates nothing of its own.
//! A solve that ends without a solution is a [`MpcFailure`] carrying clarabel's status; the last
//! good plan stays in place. [`ConvexMpc::dump_problem`] writes settings and input to a JSON file
//! that [`MpcProblem::load`] reads back for replay.

use crate::Quadruped;
use crate::config::{ConfigError, FollowerConfig, check, non_negative, positive};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;
use tandem_shared::robot::LEG_COUNT;

/// Number of states per node: r, Φ, ṙ, ω.
pub const STATE_DIM: usize = 12;
/// Number of inputs per node: one force per foot.
pub const INPUT_DIM: usize = 3 * LEG_COUNT;

/// The MPC's state of the centre of mass, all in the world frame G except the Euler angles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MpcState {
    /// COM position r in G [m].
    #[serde(with = "vec3")]
    pub position: Vector3<f64>,
    /// Roll, pitch, yaw Φ [rad], R = Rz(yaw)·Ry(pitch)·Rx(roll). The yaw must be continuous
    /// (unwrapped) between the state and the reference: the cost compares the numbers.
    #[serde(with = "vec3")]
    pub rpy: Vector3<f64>,
    /// COM velocity ṙ in G [m/s].
    #[serde(with = "vec3")]
    pub velocity: Vector3<f64>,
    /// Angular velocity ω in G [rad/s].
    #[serde(with = "vec3")]
    pub angular_velocity: Vector3<f64>,
}

impl MpcState {
    /// At rest at `position`, level, with heading `yaw`.
    pub fn at_rest(position: Vector3<f64>, yaw: f64) -> Self {
        Self {
            position,
            rpy: Vector3::new(0.0, 0.0, yaw),
            velocity: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
        }
    }

    /// The 12-vector x = [r, Φ, ṙ, ω].
    pub fn to_array(&self) -> [f64; STATE_DIM] {
        let mut x = [0.0; STATE_DIM];
        for (block, v) in
            [self.position, self.rpy, self.velocity, self.angular_velocity].iter().enumerate()
        {
            x[3 * block..3 * block + 3].copy_from_slice(v.as_slice());
        }
        x
    }

    /// From the 12-vector x = [r, Φ, ṙ, ω].
    pub fn from_slice(x: &[f64]) -> Self {
        let v = |block: usize| Vector3::from_column_slice(&x[3 * block..3 * block + 3]);
        Self { position: v(0), rpy: v(1), velocity: v(2), angular_velocity: v(3) }
    }

    fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// The follower configuration's `[mpc]` table: the horizon, its weights and limits, and how the
/// solves are scheduled.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcParams {
    /// Horizon N (nodes).
    pub horizon: usize,
    /// Node step Δt_mpc [s].
    pub dt_s: f64,
    /// Time between solves [s].
    pub period_s: f64,
    /// Delay from a solve's state to its plan taking effect, simulated in lock-step runs [s].
    pub delay_s: f64,
    /// Solve on a thread of its own (the robot) instead of in lock-step inside the tick.
    pub thread: bool,
    /// Folder where failing problems are saved for replay; empty: not saved.
    pub dump_failures_to: String,
    /// Q: r, Φ, ṙ, ω (12).
    pub state_weights: [f64; 12],
    /// R on f − f_ref (x, y, z).
    pub force_weights: [f64; 3],
    /// The pyramid's μ is `ground.friction` less this: a pyramid's corners reach √2 beyond the
    /// μ of its sides, so a margin keeps the plan inside the ground's cone (docs/decisions.md,
    /// Friction margins).
    pub friction_margin: f64,
    /// Largest normal force of a stance foot [N].
    pub max_normal_force_n: f64,
}

impl Default for MpcParams {
    fn default() -> Self {
        Self {
            horizon: 10,
            dt_s: 0.03,
            period_s: 0.03,
            delay_s: 0.0,
            thread: false,
            dump_failures_to: String::new(),
            state_weights: [20.0, 20.0, 50.0, 1.0, 1.0, 10.0, 2.0, 2.0, 0.1, 0.05, 0.05, 0.3],
            force_weights: [4e-5; 3],
            friction_margin: 0.0,
            max_normal_force_n: 250.0,
        }
    }
}

impl MpcParams {
    /// The μ of the MPC's friction pyramid on a ground of μ = `ground_friction`.
    pub fn pyramid_friction(&self, ground_friction: f64) -> f64 {
        ground_friction - self.friction_margin
    }

    /// Checks each value at a control rate of `rate_hz` on a ground of μ = `ground_friction`,
    /// naming the key.
    pub fn validate(&self, rate_hz: f64, ground_friction: f64) -> Result<(), ConfigError> {
        check((2..=40).contains(&self.horizon), "mpc.horizon", "expected 2-40 nodes")?;
        check(positive(self.dt_s) && self.dt_s <= 0.1, "mpc.dt_s", "expected 0 < Δt ≤ 0.1 s")?;
        check(
            self.period_s >= 1.0 / rate_hz - 1e-12 && self.period_s <= 0.1,
            "mpc.period_s",
            "expected one control tick to 0.1 s",
        )?;
        check(
            non_negative(self.delay_s) && self.delay_s < self.period_s * 4.0,
            "mpc.delay_s",
            "expected 0 to four solve periods",
        )?;
        check(
            self.state_weights.iter().all(|&w| non_negative(w)),
            "mpc.state_weights",
            "expected ≥ 0",
        )?;
        check(
            self.force_weights.iter().all(|&w| positive(w)),
            "mpc.force_weights",
            "expected > 0",
        )?;
        check(
            non_negative(self.friction_margin) && positive(self.pyramid_friction(ground_friction)),
            "mpc.friction_margin",
            "expected ≥ 0 and below ground.friction",
        )?;
        check(positive(self.max_normal_force_n), "mpc.max_normal_force_n", "expected > 0")
    }
}

/// What the MPC solves with. Weights are the diagonals of Q and R, in the state order
/// [x, y, z, roll, pitch, yaw, ẋ, ẏ, ż, ω_x, ω_y, ω_z] and the force order (f_x, f_y, f_z).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcSettings {
    /// Number of nodes N (default 10: with Δt 0.03 s a 0.3 s horizon, one trot period).
    pub horizon: usize,
    /// Node spacing Δt [s] (default 0.03, which divides the 0.15 s stance of a 0.3 s trot: such
    /// a cadence beats a faster one that does not divide it; docs/decisions.md, MPC cadence).
    pub dt: f64,
    /// Diagonal of Q. Default: position (20, 20, 50), attitude (1, 1, 10), velocity (2, 2, 0.1),
    /// angular velocity (0.05, 0.05, 0.3). These start from Cheetah-Software's Mini Cheetah
    /// weights (a robot of the Go2's size; position (2, 2, 50), attitude (0.25, 0.25, 10),
    /// velocity (0.2, 0.2, 0.1), angular velocity (0, 0, 0.3)) with three changes:
    /// - roll and pitch 1, measured to survive harder lateral pushes on the Go2 (45 against
    ///   30 N·s; docs/decisions.md, MPC state weights);
    /// - horizontal position and velocity ×10: with Cheetah's values and this relative force
    ///   cost the plan leans on friction rather than shifting weight between the feet when the
    ///   COM is not above the centre of the feet (the Go2's trunk COM is 4 cm ahead of it), and
    ///   standing in closed loop on the MPC's own model then creeps forward and falls within 6 s;
    ///   with ×10 it settles within 0.5 mm (tests/mpc.rs);
    /// - roll and pitch rates 0.05 (Cheetah has 0), so that a plan balances moments instead of
    ///   letting the trunk tip (pitch drift over one standing horizon 0.035 → 0.001 rad).
    ///
    /// Not yet tuned in a closed-loop simulation.
    pub state_weights: [f64; STATE_DIM],
    /// Diagonal of R for each foot's (f_x, f_y, f_z) [1/N²] (default 4e-5 each, Cheetah's α,
    /// here on the deviation from the even share of the weight).
    pub force_weights: [f64; 3],
    /// Friction coefficient μ of the pyramid (`ground.friction` less `mpc.friction_margin`: it
    /// must stay below the ground's; an MPC with 0.5 fell on ground of 0.4, docs/decisions.md,
    /// Friction margins).
    pub friction: f64,
    /// Least normal force of a stance foot F_z,min [N] (default 0: the row then goes, the pyramid
    /// implies f_z ≥ 0).
    pub min_normal_force: f64,
    /// Largest normal force of a stance foot F_z,max [N] (default 250: two stance feet carry the
    /// robot and the paper's 150 N payload with 100 N to spare; docs/decisions.md, Normal force
    /// limit).
    pub max_normal_force: f64,
    /// Mass m [kg] (default: the Go2's total mass, 15.206 kg).
    pub mass: f64,
    /// Body-frame rotational inertia I_B about the COM [kg·m²] (default: the trunk's own, without
    /// the legs: with the total mass it is what kept the closed loop stable; docs/decisions.md,
    /// MPC inertia).
    #[serde(with = "mat3")]
    pub inertia: Matrix3<f64>,
    /// Where the MPC's COM sits in the base frame B [m] (default the trunk's COM). Not used by
    /// the solve; the caller converts the trunk-origin state to the COM with it.
    #[serde(with = "vec3")]
    pub com_in_base: Vector3<f64>,
    /// Gravitational acceleration g along −z [m/s²] (default the model's, 9.81).
    pub gravity: f64,
    /// clarabel's tol_gap_abs, tol_gap_rel and tol_feas (default 1e-7: forces within 0.05 N of a
    /// 1e-10 solution; docs/decisions.md, MPC solver settings).
    pub tolerance: f64,
    /// clarabel's iteration limit (default 50; this QP takes 10-20).
    pub max_iterations: u32,
    /// Whether clarabel's `AlmostSolved` (reduced accuracy) counts as a plan (default true: a
    /// slightly loose plan beats a stale one).
    pub accept_almost_solved: bool,
}

/// clarabel's tol_gap_abs, tol_gap_rel and tol_feas: forces within 0.05 N of a 1e-10 solution
/// (docs/decisions.md, MPC solver settings).
pub const SOLVER_TOLERANCE: f64 = 1e-7;

/// clarabel's iteration limit (this QP takes 10-20).
pub const SOLVER_MAX_ITERATIONS: u32 = 50;

impl Default for MpcSettings {
    fn default() -> Self {
        Self::go2()
    }
}

impl MpcSettings {
    /// The follower's default configuration on the Go2 ([`Quadruped::go2`]).
    pub fn go2() -> Self {
        Self::new(&FollowerConfig::default(), &Quadruped::go2())
    }

    /// The MPC `config` asks for (`mpc.*`; the pyramid's μ is `ground.friction` less
    /// `mpc.friction_margin`) on `robot`: its total mass and the trunk's rotational inertia
    /// about the trunk's own COM (from its spatial inertia about the trunk origin,
    /// `Ī = I_c − m[c]×[c]×`, so `I_c = Ī + m[c]×[c]×`); the solver's own settings are
    /// [`SOLVER_TOLERANCE`] and [`SOLVER_MAX_ITERATIONS`].
    pub fn new(config: &FollowerConfig, robot: &Quadruped) -> Self {
        let m = &config.mpc;
        let trunk = &robot.base_inertia;
        let com = trunk.com();
        let cx = com.cross_matrix();
        let inertia = trunk.rotational + cx * cx * trunk.mass;
        Self {
            horizon: m.horizon,
            dt: m.dt_s,
            state_weights: m.state_weights,
            force_weights: m.force_weights,
            friction: m.pyramid_friction(config.ground.friction),
            min_normal_force: 0.0,
            max_normal_force: m.max_normal_force_n,
            mass: robot.total_mass(),
            inertia: (inertia + inertia.transpose()) * 0.5,
            com_in_base: com,
            gravity: robot.gravity,
            tolerance: SOLVER_TOLERANCE,
            max_iterations: SOLVER_MAX_ITERATIONS,
            accept_almost_solved: true,
        }
    }

    /// Rejects settings the QP cannot be built from.
    pub fn validate(&self) -> Result<(), MpcSetupError> {
        let bad = |what: &'static str| Err(MpcSetupError::Settings(what));
        let finite_nonneg = |v: &[f64]| v.iter().all(|w| w.is_finite() && *w >= 0.0);
        if self.horizon == 0 {
            return bad("horizon must be at least 1");
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return bad("dt must be positive");
        }
        if !finite_nonneg(&self.state_weights) || !finite_nonneg(&self.force_weights) {
            return bad("weights must be finite and non-negative");
        }
        if !(self.friction.is_finite() && self.friction > 0.0) {
            return bad("friction must be positive");
        }
        if !(self.min_normal_force.is_finite()
            && self.min_normal_force >= 0.0
            && self.max_normal_force.is_finite()
            && self.max_normal_force > 0.0
            && self.min_normal_force <= self.max_normal_force)
        {
            return bad("normal force bounds must satisfy 0 <= min <= max, max > 0");
        }
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return bad("mass must be positive");
        }
        let symmetric =
            (self.inertia - self.inertia.transpose()).norm() <= 1e-12 * self.inertia.norm();
        if !self.inertia.iter().all(|v| v.is_finite())
            || !symmetric
            || self.inertia.cholesky().is_none()
        {
            return bad("inertia must be symmetric positive definite");
        }
        if !self.com_in_base.iter().all(|v| v.is_finite()) {
            return bad("com_in_base must be finite");
        }
        if !(self.gravity.is_finite() && self.gravity > 0.0) {
            return bad("gravity must be positive");
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) || self.max_iterations == 0 {
            return bad("tolerance must be positive and max_iterations at least 1");
        }
        Ok(())
    }

    /// Inequality rows per foot and node: the four pyramid rows and f_z ≤ s F_z,max, plus
    /// −f_z ≤ −s F_z,min when F_z,min > 0.
    fn rows_per_foot(&self) -> usize {
        if self.min_normal_force > 0.0 { 6 } else { 5 }
    }
}

/// One problem: the measured state, the reference, the contact schedule and the footholds over
/// the horizon. Serialisable so that a failing problem can be saved ([`MpcInput::dump`]) and
/// replayed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcInput {
    /// The measured state x_0 (linearisation point of node 0).
    pub state: MpcState,
    /// x_ref,1 … x_ref,N: the reference at nodes 1…N (also their linearisation points).
    pub reference: Vec<MpcState>,
    /// Contact flags s_k for the forces u_0 … u_{N−1}: row 0 the measured (detected) contact ŝ,
    /// rows 1… the gait schedule (e.g. from `GaitScheduler::predict`).
    pub contact: Vec<[bool; LEG_COUNT]>,
    /// Foot contact points p_i,k in G [m] for nodes 0…N−1 (where each force acts; a swing foot's
    /// entry is not used).
    #[serde(with = "feet")]
    pub feet: Vec<[Vector3<f64>; LEG_COUNT]>,
    /// The estimated vertical external force on the trunk (G, + up) [N], taken as constant over
    /// the horizon and acting at the COM: it joins gravity in the dynamics (r̈_z = Σf_z/m − g +
    /// F_z/m) and the force reference, so a carried load is planned for, not sagged under.
    /// Absent from older dumps, where it reads 0.
    #[serde(default)]
    pub external_force_z_n: f64,
}

impl MpcInput {
    /// Standing still where `state` is: the reference is `state` at every node, all feet in
    /// contact at `feet` throughout.
    pub fn hold(horizon: usize, state: MpcState, feet: [Vector3<f64>; LEG_COUNT]) -> Self {
        Self {
            state,
            reference: vec![state; horizon],
            contact: vec![[true; LEG_COUNT]; horizon],
            feet: vec![feet; horizon],
            external_force_z_n: 0.0,
        }
    }

    /// Writes the input as JSON (non-finite numbers become `null` and will not load back).
    pub fn dump(&self, path: impl AsRef<Path>) -> std::io::Result<()> {
        write_json(self, path.as_ref())
    }

    /// Reads an input written by [`MpcInput::dump`].
    pub fn load(path: impl AsRef<Path>) -> std::io::Result<Self> {
        read_json(path.as_ref())
    }

    fn check(&self, horizon: usize) -> Result<(), MpcFailure> {
        if self.reference.len() != horizon
            || self.contact.len() != horizon
            || self.feet.len() != horizon
        {
            return Err(MpcFailure::BadInput(
                "reference, contact and feet need one entry per node",
            ));
        }
        if !self.state.is_finite() || !self.reference.iter().all(MpcState::is_finite) {
            return Err(MpcFailure::BadInput("non-finite state or reference"));
        }
        if !self.external_force_z_n.is_finite() {
            return Err(MpcFailure::BadInput("non-finite external force"));
        }
        if !self.feet.iter().flatten().all(|p| p.iter().all(|v| v.is_finite())) {
            return Err(MpcFailure::BadInput("non-finite foot position"));
        }
        Ok(())
    }
}

/// Settings and input together: everything a replay needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcProblem {
    /// The settings the solver was built with.
    pub settings: MpcSettings,
    /// The input it was given.
    pub input: MpcInput,
}

impl MpcProblem {
    /// Writes the problem as JSON.
    pub fn dump(&self, path: impl AsRef<Path>) -> std::io::Result<()> {
        write_json(self, path.as_ref())
    }

    /// Reads a problem written by [`MpcProblem::dump`] or [`ConvexMpc::dump_problem`].
    pub fn load(path: impl AsRef<Path>) -> std::io::Result<Self> {
        read_json(path.as_ref())
    }
}

/// Where ConvexMPC's solves happen, as the gait stage sees it: it posts the problem every MPC
/// period and takes up a plan when one is due. In lock-step the solve happens inside the post
/// and its plan waits for its simulated delay; on a thread the post never waits and the plan
/// comes when it comes ([`crate::mpc_worker`] has both).
pub trait MpcRunner: Send {
    /// Hands over the problem `input`, its state taken at `time_s` (seconds since start).
    fn post(&mut self, input: &MpcInput, time_s: f64);
    /// Swaps the newest plan due at `time_s` into `plan`, returning the time its state was
    /// taken; `None` keeps the plan in use.
    fn take(&mut self, time_s: f64, plan: &mut MpcPlan) -> Option<f64>;
    /// Solves that failed (the last good plan stayed).
    fn failures(&self) -> u64;
    /// Problems that found the solver busy and were dropped (the next one follows).
    fn dropped_posts(&self) -> u64;
}

/// The solution: forces and predicted states over the horizon.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcPlan {
    /// Node spacing Δt [s].
    pub dt: f64,
    /// u_0 … u_{N−1}: ground reaction force on the robot at each foot, in G [N]; exactly zero on
    /// the feet the schedule has in swing.
    pub forces: Vec<[Vector3<f64>; LEG_COUNT]>,
    /// x_0 … x_N: the measured state, then the predicted states.
    pub states: Vec<MpcState>,
    /// The contact flags the forces were planned with.
    pub contact: Vec<[bool; LEG_COUNT]>,
    /// clarabel's status (`Solved`, or `AlmostSolved` when accepted).
    pub status: SolverStatus,
    /// clarabel's interior-point iterations.
    pub iterations: u32,
}

impl MpcPlan {
    /// A plan of zero forces over `horizon` nodes of `dt` (unsolved), e.g. to preallocate.
    pub fn empty(horizon: usize, dt: f64) -> Self {
        Self {
            dt,
            forces: vec![[Vector3::zeros(); LEG_COUNT]; horizon],
            states: vec![MpcState::at_rest(Vector3::zeros(), 0.0); horizon + 1],
            contact: vec![[false; LEG_COUNT]; horizon],
            status: SolverStatus::Unsolved,
            iterations: 0,
        }
    }

    /// Copies `other` into `self` reusing its storage (the derived `clone_from` would allocate):
    /// how a plan is handed over without allocating.
    pub fn copy_from(&mut self, other: &MpcPlan) {
        self.dt = other.dt;
        self.forces.clone_from(&other.forces);
        self.states.clone_from(&other.states);
        self.contact.clone_from(&other.contact);
        self.status = other.status;
        self.iterations = other.iterations;
    }

    /// Index of the node whose forces apply `t_since_solve` seconds after the state the plan
    /// started from: ⌊t/Δt⌋, held at 0 before the start (and for NaN) and at the last node past
    /// the horizon.
    pub fn node_at(&self, t_since_solve: f64) -> usize {
        let k = (t_since_solve / self.dt).floor();
        if k >= 0.0 { (k as usize).min(self.forces.len() - 1) } else { 0 }
    }

    /// The paper's F*_c,mpc,k: the forces of the node indexed by the current time step.
    pub fn forces_at(&self, t_since_solve: f64) -> &[Vector3<f64>; LEG_COUNT] {
        &self.forces[self.node_at(t_since_solve)]
    }
}

/// Why a solve gave no plan. The caller keeps its last good plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcFailure {
    /// The input does not match the horizon or holds a non-finite number.
    #[error("bad MPC input: {0}")]
    BadInput(&'static str),
    /// clarabel refused the in-place update of its data.
    #[error("clarabel refused the in-place update: {0}")]
    Update(String),
    /// clarabel stopped without a solution.
    #[error("clarabel stopped with status {status:?} after {iterations} iterations")]
    Solver {
        /// clarabel's final status.
        status: SolverStatus,
        /// Iterations it took.
        iterations: u32,
    },
}

impl MpcFailure {
    /// clarabel's status, when clarabel ran.
    pub fn status(&self) -> Option<SolverStatus> {
        match self {
            MpcFailure::Solver { status, .. } => Some(*status),
            _ => None,
        }
    }
}

/// Why the solver could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcSetupError {
    /// A setting is out of range.
    #[error("bad MPC settings: {0}")]
    Settings(&'static str),
    /// clarabel rejected the problem or its settings.
    #[error("clarabel: {0}")]
    Solver(String),
    /// clarabel would not allow in-place updates of the built problem.
    #[error("clarabel does not allow in-place updates of this problem")]
    UpdatesRefused,
}

/// The linearisation of one node: the yaw rotation of the Φ rows and the ω rows of B.
#[derive(Debug, Clone, Copy)]
struct NodeModel {
    /// Rz(ψ_k)ᵀ.
    yaw_transpose: Matrix3<f64>,
    /// Δt I_G,k⁻¹ [r_i,k]× per foot.
    angular: [Matrix3<f64>; LEG_COUNT],
}

impl NodeModel {
    fn new(
        settings: &MpcSettings,
        inertia_inverse: &Matrix3<f64>,
        yaw: f64,
        com: &Vector3<f64>,
        feet: &[Vector3<f64>; LEG_COUNT],
    ) -> Self {
        let rz = yaw_rotation(yaw);
        let world_inverse = rz * inertia_inverse * rz.transpose();
        let angular =
            std::array::from_fn(|i| world_inverse * (feet[i] - com).cross_matrix() * settings.dt);
        Self { yaw_transpose: rz.transpose(), angular }
    }
}

/// Rz(ψ).
fn yaw_rotation(yaw: f64) -> Matrix3<f64> {
    let (s, c) = yaw.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// The (row, column) pairs of the yaw block that can be non-zero.
const YAW_ENTRIES: [(usize, usize); 5] = [(0, 0), (0, 1), (1, 0), (1, 1), (2, 2)];

/// Where rows and columns sit in the sparse QP.
#[derive(Debug, Clone, Copy)]
struct Layout {
    horizon: usize,
    rows_per_foot: usize,
}

impl Layout {
    /// Column of x_k, k = 1…N.
    fn state(&self, k: usize) -> usize {
        STATE_DIM * (k - 1)
    }
    /// Column of the force of foot `leg` at node k = 0…N−1.
    fn force(&self, k: usize, leg: usize) -> usize {
        STATE_DIM * self.horizon + INPUT_DIM * k + 3 * leg
    }
    fn variables(&self) -> usize {
        (STATE_DIM + INPUT_DIM) * self.horizon
    }
    fn equalities(&self) -> usize {
        STATE_DIM * self.horizon
    }
    /// First inequality row of foot `leg` at node k.
    fn bound_row(&self, k: usize, leg: usize) -> usize {
        self.equalities() + (LEG_COUNT * k + leg) * self.rows_per_foot
    }
    fn rows(&self) -> usize {
        self.equalities() + LEG_COUNT * self.horizon * self.rows_per_foot
    }
}

/// Emits every entry of the constraint matrix, always the same (row, column) sequence whatever
/// the values (explicit zeros included), so that a pass over new values lines up with the pattern
/// the solver was built with.
fn emit_constraints(
    settings: &MpcSettings,
    layout: &Layout,
    nodes: &[NodeModel],
    mut emit: impl FnMut(usize, usize, f64),
) {
    let dt = settings.dt;
    let mu = settings.friction;
    for (k, node) in nodes.iter().enumerate() {
        let row = STATE_DIM * k;
        // x_{k+1} − A_k x_k − B_k u_k = (A_0 x_0 when k = 0) + b.
        let next = layout.state(k + 1);
        for i in 0..STATE_DIM {
            emit(row + i, next + i, 1.0);
        }
        if k > 0 {
            let this = layout.state(k);
            for i in 0..STATE_DIM {
                emit(row + i, this + i, -1.0);
            }
            for i in 0..3 {
                emit(row + i, this + 6 + i, -dt);
            }
            for (a, b) in YAW_ENTRIES {
                emit(row + 3 + a, this + 9 + b, -dt * node.yaw_transpose[(a, b)]);
            }
        }
        for leg in 0..LEG_COUNT {
            let force = layout.force(k, leg);
            for i in 0..3 {
                emit(row + 6 + i, force + i, -dt / settings.mass);
            }
            for a in 0..3 {
                for b in 0..3 {
                    emit(row + 9 + a, force + b, -node.angular[leg][(a, b)]);
                }
            }
        }
    }
    for k in 0..layout.horizon {
        for leg in 0..LEG_COUNT {
            let row = layout.bound_row(k, leg);
            let (fx, fy, fz) = {
                let c = layout.force(k, leg);
                (c, c + 1, c + 2)
            };
            for (i, (column, sign)) in
                [(fx, 1.0), (fx, -1.0), (fy, 1.0), (fy, -1.0)].into_iter().enumerate()
            {
                emit(row + i, column, sign);
                emit(row + i, fz, -mu);
            }
            emit(row + 4, fz, 1.0);
            if layout.rows_per_foot == 6 {
                emit(row + 5, fz, -1.0);
            }
        }
    }
}

/// A compressed-column matrix from triplets without duplicates, with the position in `nzval` of
/// every triplet.
fn csc_from_triplets(
    rows: usize,
    columns: usize,
    triplets: &[(usize, usize, f64)],
) -> (CscMatrix<f64>, Vec<usize>) {
    let mut order: Vec<usize> = (0..triplets.len()).collect();
    order.sort_by_key(|&t| (triplets[t].1, triplets[t].0));
    let mut colptr = vec![0; columns + 1];
    let mut rowval = Vec::with_capacity(triplets.len());
    let mut nzval = Vec::with_capacity(triplets.len());
    let mut position = vec![0; triplets.len()];
    for (nz, &t) in order.iter().enumerate() {
        let (row, column, value) = triplets[t];
        assert!(row < rows && column < columns, "triplet out of range");
        if nz > 0 {
            let (prev_row, prev_column, _) = triplets[order[nz - 1]];
            assert!((prev_column, prev_row) != (column, row), "duplicate entry ({row}, {column})");
        }
        colptr[column + 1] += 1;
        rowval.push(row);
        nzval.push(value);
        position[t] = nz;
    }
    for c in 0..columns {
        colptr[c + 1] += colptr[c];
    }
    (CscMatrix::new(rows, columns, colptr, rowval, nzval), position)
}

/// The ConvexMPC: one clarabel solver built at construction and updated in place every solve.
pub struct ConvexMpc {
    settings: MpcSettings,
    layout: Layout,
    inertia_inverse: Matrix3<f64>,
    solver: DefaultSolver<f64>,
    nodes: Vec<NodeModel>,
    /// Position in A's nzval of each emitted constraint entry.
    a_positions: Vec<usize>,
    a_values: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    plan: MpcPlan,
    has_plan: bool,
}

impl std::fmt::Debug for ConvexMpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ConvexMpc")
            .field("settings", &self.settings)
            .field("variables", &self.layout.variables())
            .field("rows", &self.layout.rows())
            .field("has_plan", &self.has_plan)
            .finish_non_exhaustive()
    }
}

impl ConvexMpc {
    /// Validates the settings and builds the solver (the only allocation of the QP's memory).
    pub fn new(settings: MpcSettings) -> Result<Self, MpcSetupError> {
        settings.validate()?;
        let layout = Layout { horizon: settings.horizon, rows_per_foot: settings.rows_per_foot() };
        let inertia_inverse = settings
            .inertia
            .try_inverse()
            .ok_or(MpcSetupError::Settings("inertia must be invertible"))?;
        // Values for the build only: the pattern does not depend on them.
        let nominal_feet = [
            Vector3::new(0.2, 0.15, -0.3),
            Vector3::new(0.2, -0.15, -0.3),
            Vector3::new(-0.2, 0.15, -0.3),
            Vector3::new(-0.2, -0.15, -0.3),
        ];
        let node =
            NodeModel::new(&settings, &inertia_inverse, 0.0, &Vector3::zeros(), &nominal_feet);
        let nodes = vec![node; settings.horizon];

        let mut triplets = Vec::new();
        emit_constraints(&settings, &layout, &nodes, |r, c, v| triplets.push((r, c, v)));
        let (a, a_positions) = csc_from_triplets(layout.rows(), layout.variables(), &triplets);

        let n = layout.variables();
        let mut diagonal = Vec::with_capacity(n);
        for _ in 0..settings.horizon {
            diagonal.extend(settings.state_weights.iter().map(|w| 2.0 * w));
        }
        for _ in 0..settings.horizon * LEG_COUNT {
            diagonal.extend(settings.force_weights.iter().map(|w| 2.0 * w));
        }
        let p = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), diagonal);

        let cones: [SupportedConeT<f64>; 2] =
            [ZeroConeT(layout.equalities()), NonnegativeConeT(layout.rows() - layout.equalities())];
        let q = vec![0.0; n];
        let mut b = vec![0.0; layout.rows()];
        for k in 0..settings.horizon {
            for leg in 0..LEG_COUNT {
                b[layout.bound_row(k, leg) + 4] = settings.max_normal_force;
            }
        }
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, clarabel_settings(&settings))
            .map_err(|e| MpcSetupError::Solver(e.to_string()))?;
        if !solver.is_data_update_allowed() {
            return Err(MpcSetupError::UpdatesRefused);
        }
        let a_values = a.nzval.clone();
        let plan = MpcPlan::empty(settings.horizon, settings.dt);
        Ok(Self {
            settings,
            layout,
            inertia_inverse,
            solver,
            nodes,
            a_positions,
            a_values,
            q,
            b,
            plan,
            has_plan: false,
        })
    }

    /// The settings the solver was built with.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// The last good plan, if any solve has succeeded.
    pub fn plan(&self) -> Option<&MpcPlan> {
        self.has_plan.then_some(&self.plan)
    }

    /// Variables and constraint rows of the QP.
    pub fn size(&self) -> (usize, usize) {
        (self.layout.variables(), self.layout.rows())
    }

    /// Solves one problem: rewrites q, A and b in place, runs clarabel and, on success, replaces
    /// the plan. On failure the previous plan stays (see [`ConvexMpc::plan`]).
    pub fn solve(&mut self, input: &MpcInput) -> Result<&MpcPlan, MpcFailure> {
        let s = &self.settings;
        let horizon = s.horizon;
        input.check(horizon)?;
        let layout = self.layout;

        // Linearisation points: the measured state at node 0, the reference after.
        for k in 0..horizon {
            let point = if k == 0 { &input.state } else { &input.reference[k - 1] };
            self.nodes[k] = NodeModel::new(
                s,
                &self.inertia_inverse,
                point.rpy.z,
                &point.position,
                &input.feet[k],
            );
        }
        let (a_positions, a_values) = (&self.a_positions, &mut self.a_values);
        let mut t = 0;
        emit_constraints(s, &layout, &self.nodes, |_, _, v| {
            a_values[a_positions[t]] = v;
            t += 1;
        });

        // b: A_0 x_0 + b for node 0, gravity and the vertical external force for the others;
        // the force bounds by contact.
        let gravity_dv = s.dt * (input.external_force_z_n / s.mass - s.gravity);
        for k in 0..horizon {
            let row = STATE_DIM * k;
            self.b[row..row + STATE_DIM].fill(0.0);
            self.b[row + 8] = gravity_dv;
        }
        let x0 = &input.state;
        let euler_rates = self.nodes[0].yaw_transpose * x0.angular_velocity;
        for i in 0..3 {
            self.b[i] += x0.position[i] + s.dt * x0.velocity[i];
            self.b[3 + i] += x0.rpy[i] + s.dt * euler_rates[i];
            self.b[6 + i] += x0.velocity[i];
            self.b[9 + i] += x0.angular_velocity[i];
        }
        for k in 0..horizon {
            for leg in 0..LEG_COUNT {
                let row = layout.bound_row(k, leg);
                let stance = input.contact[k][leg];
                self.b[row..row + 4].fill(0.0);
                self.b[row + 4] = if stance { s.max_normal_force } else { 0.0 };
                if layout.rows_per_foot == 6 {
                    self.b[row + 5] = if stance { -s.min_normal_force } else { 0.0 };
                }
            }
        }

        // q = −2 Q x_ref and −2 R u_ref.
        for k in 1..=horizon {
            let reference = input.reference[k - 1].to_array();
            let column = layout.state(k);
            for i in 0..STATE_DIM {
                self.q[column + i] = -2.0 * s.state_weights[i] * reference[i];
            }
        }
        for k in 0..horizon {
            let stance = input.contact[k].iter().filter(|&&c| c).count();
            // The feet's share of the weight less the vertical external force (never below 0:
            // a lift beyond the weight leaves nothing to push).
            let carried = (s.mass * s.gravity - input.external_force_z_n).max(0.0);
            let share = if stance > 0 { carried / stance as f64 } else { 0.0 };
            for leg in 0..LEG_COUNT {
                let column = layout.force(k, leg);
                let fz_ref = if input.contact[k][leg] { share } else { 0.0 };
                self.q[column] = 0.0;
                self.q[column + 1] = 0.0;
                self.q[column + 2] = -2.0 * s.force_weights[2] * fz_ref;
            }
        }

        let update = |e: clarabel::solver::DataUpdateError| MpcFailure::Update(e.to_string());
        self.solver.update_q(&self.q).map_err(update)?;
        self.solver.update_A(&self.a_values).map_err(update)?;
        self.solver.update_b(&self.b).map_err(update)?;
        self.solver.solve();

        let solution = &self.solver.solution;
        let accepted = match solution.status {
            SolverStatus::Solved => true,
            SolverStatus::AlmostSolved => s.accept_almost_solved,
            _ => false,
        };
        if !accepted {
            return Err(MpcFailure::Solver {
                status: solution.status,
                iterations: solution.iterations,
            });
        }
        let z = &solution.x;
        if !z.iter().all(|v| v.is_finite()) {
            return Err(MpcFailure::Solver {
                status: SolverStatus::NumericalError,
                iterations: solution.iterations,
            });
        }
        let plan = &mut self.plan;
        plan.states[0] = input.state;
        for k in 1..=horizon {
            let column = layout.state(k);
            plan.states[k] = MpcState::from_slice(&z[column..column + STATE_DIM]);
        }
        for k in 0..horizon {
            for leg in 0..LEG_COUNT {
                let column = layout.force(k, leg);
                plan.forces[k][leg] = if input.contact[k][leg] {
                    Vector3::from_column_slice(&z[column..column + 3])
                } else {
                    Vector3::zeros()
                };
            }
            plan.contact[k] = input.contact[k];
        }
        plan.status = solution.status;
        plan.iterations = solution.iterations;
        self.has_plan = true;
        Ok(&self.plan)
    }

    /// Saves the solver's settings with `input` (e.g. one that failed) for replay.
    pub fn dump_problem(&self, input: &MpcInput, path: impl AsRef<Path>) -> std::io::Result<()> {
        MpcProblem { settings: self.settings.clone(), input: input.clone() }.dump(path)
    }
}

/// The clarabel settings measured for this QP (docs/decisions.md, MPC solver settings).
fn clarabel_settings(settings: &MpcSettings) -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        max_iter: settings.max_iterations,
        tol_gap_abs: settings.tolerance,
        tol_gap_rel: settings.tolerance,
        tol_feas: settings.tolerance,
        direct_kkt_solver: true,
        direct_solve_method: "qdldl".to_string(),
        presolve_enable: false,
        equilibrate_enable: false,
        iterative_refinement_enable: false,
        input_sparse_dropzeros: false,
        ..DefaultSettings::default()
    }
}

fn write_json<T: Serialize>(value: &T, path: &Path) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(std::io::Error::other)?;
    std::fs::write(path, text)
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> std::io::Result<T> {
    let text = std::fs::read_to_string(path)?;
    serde_json::from_str(&text).map_err(|e| {
        std::io::Error::new(std::io::ErrorKind::InvalidData, format!("{}: {e}", path.display()))
    })
}

/// nalgebra has no serde here: vectors as `[x, y, z]`.
mod vec3 {
    use nalgebra::Vector3;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub(super) fn serialize<S: Serializer>(v: &Vector3<f64>, s: S) -> Result<S::Ok, S::Error> {
        [v.x, v.y, v.z].serialize(s)
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vector3<f64>, D::Error> {
        Ok(Vector3::from(<[f64; 3]>::deserialize(d)?))
    }
}

/// Matrices as rows `[[a, b, c], …]`.
mod mat3 {
    use nalgebra::Matrix3;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub(super) fn serialize<S: Serializer>(m: &Matrix3<f64>, s: S) -> Result<S::Ok, S::Error> {
        let rows: [[f64; 3]; 3] = std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]));
        rows.serialize(s)
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Matrix3<f64>, D::Error> {
        let rows = <[[f64; 3]; 3]>::deserialize(d)?;
        Ok(Matrix3::from_fn(|r, c| rows[r][c]))
    }
}

/// Foot positions per node as `[[[x, y, z]; 4], …]`.
mod feet {
    use nalgebra::Vector3;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use tandem_shared::robot::LEG_COUNT;

    type Node = [Vector3<f64>; LEG_COUNT];

    pub(super) fn serialize<S: Serializer>(feet: &[Node], s: S) -> Result<S::Ok, S::Error> {
        let plain: Vec<[[f64; 3]; LEG_COUNT]> =
            feet.iter().map(|node| node.map(|p| [p.x, p.y, p.z])).collect();
        plain.serialize(s)
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Node>, D::Error> {
        let plain = Vec::<[[f64; 3]; LEG_COUNT]>::deserialize(d)?;
        Ok(plain.into_iter().map(|node| node.map(Vector3::from)).collect())
    }
}
