//! The follower's configuration: every parameter of the control tick in one typed structure.
//!
//! `follower/follower.default.toml` is the documented default: every key carries a comment, and a
//! test checks that the file parses to exactly [`FollowerConfig::default`]. A user's file, a
//! scenario's `config` table and `--set key=value` overrides are layered over the defaults as TOML
//! tables ([`FollowerConfig::layered`]); the result must not hold a key the defaults do not know,
//! and [`FollowerConfig::validate`] checks the values.

use crate::estimation::contact::ContactParams;
use crate::estimation::estimator::EstimatorParams;
use crate::estimation::wrench::WrenchSettings;
use crate::locomotion::gait::GaitMode;
use crate::locomotion::taps::TapsParams;
use serde::{Deserialize, Serialize};

/// The documented default configuration file.
pub const DEFAULT_CONFIG_TOML: &str = include_str!("../follower.default.toml");

/// Why a configuration was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Not TOML, an unknown key, or a value of the wrong type.
    #[error("{origin}: {message}")]
    Parse {
        /// Where the text came from.
        origin: String,
        /// The parser's message, naming the key.
        message: String,
    },
    /// A `--set` override is not `key=value` or names no known key.
    #[error("override '{text}': {problem}")]
    Override {
        /// The override as given.
        text: String,
        /// What is wrong.
        problem: String,
    },
    /// A value is out of its range.
    #[error("{key}: {problem}")]
    Invalid {
        /// The dotted key.
        key: &'static str,
        /// What was expected.
        problem: String,
    },
}

/// The control loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// Control tick rate [Hz].
    pub rate_hz: f64,
    /// Nominal trunk-origin height above the ground [m].
    pub body_height_m: f64,
    /// A leader command older than this is replaced by a stop [s].
    pub command_timeout_s: f64,
    /// Joint damping of the fallback when the controller cannot produce a command [N·m·s/rad].
    pub fallback_damping: f64,
}

/// Second-order Butterworth cutoffs on the joint signals; 0 leaves a signal unfiltered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilterConfig {
    /// Joint angles [Hz].
    pub joint_position_hz: f64,
    /// Joint rates [Hz].
    pub joint_velocity_hz: f64,
    /// Motor torques [Hz].
    pub joint_torque_hz: f64,
}

/// The gait scheduler.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaitConfig {
    /// The gait once started (`"trot"` or `"stand"`).
    pub mode: GaitMode,
    /// Seconds of standing before the gait starts.
    pub start_after_s: f64,
    /// Gait period t_g [s].
    pub period_s: f64,
    /// Stance fraction φ_st.
    pub stance_fraction: f64,
}

/// Swing legs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwingConfig {
    /// Apex above the straight liftoff-touchdown line [m].
    pub apex_m: f64,
    /// Cartesian stiffness (world frame) [N/m].
    pub kp: f64,
    /// Cartesian damping [N·s/m].
    pub kd: f64,
}

/// The footstep rule (paper Section III).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FootstepConfig {
    /// Capture-point gain k_cp.
    pub k_cp: f64,
    /// Largest horizontal foot offset from the hip [m].
    pub reach_m: f64,
}

/// The base planner (paper Eq. velocity_update).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    /// a_max per axis (x, y) [m/s²].
    pub max_acceleration_mps2: [f64; 2],
    /// v_max per axis (x, y) [m/s].
    pub max_velocity_mps: [f64; 2],
    /// K_b [1/s]; 0 takes the paper's a_max / v_max.
    pub k_b: f64,
    /// δ_v, the band around the estimated velocity [m/s].
    pub velocity_band_mps: f64,
    /// Yaw acceleration limit [rad/s²].
    pub max_yaw_acceleration_radps2: f64,
    /// Yaw rate limit [rad/s].
    pub max_yaw_rate_radps: f64,
}

/// The ground under the feet, as the controller assumes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundConfig {
    /// Friction coefficient μ between the feet and the ground: the reactive QP's exact cones,
    /// |F|max = μ N of the admittance law and (less `mpc.friction_margin`) the MPC's pyramid.
    pub friction: f64,
}

/// ConvexMPC (paper Eq. mpc_optimization).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcConfig {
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

impl MpcConfig {
    /// The μ of the MPC's friction pyramid.
    pub fn pyramid_friction(&self, ground: &GroundConfig) -> f64 {
        ground.friction - self.friction_margin
    }
}

/// The reactive whole-body QP (paper Eq. didc_optimization) and its base feedback wrench.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QpConfig {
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

/// Leg torques.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegConfig {
    /// Distance from a joint limit where the guard starts pushing back [rad].
    pub joint_limit_margin_rad: f64,
    /// Stiffness of the joint-limit guard [N·m/rad].
    pub joint_limit_stiffness: f64,
    /// Fraction of each motor's torque limit the controller may use.
    pub torque_limit_fraction: f64,
    /// Fraction of the model's joint damping and friction loss fed forward.
    pub friction_compensation: f64,
}

/// The admittance law (paper Eq. acc_admittance); a_max is the planner's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdmittanceConfig {
    /// Move with the estimated external force.
    pub enabled: bool,
    /// Forces below this are ignored [N].
    pub dead_band_n: f64,
    /// Floor of |F|max [N].
    pub min_max_force_n: f64,
    /// |F̂_xy| > |F|max this long switches to the controlled stop [s].
    pub overload_after_s: f64,
    /// |F̂_xy| ≤ |F|max this long ends the controlled stop [s].
    pub overload_release_s: f64,
}

/// Collision avoidance with the leader (paper Section II-F); a_max is the planner's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CbfConfig {
    /// Filter the base acceleration through the barrier.
    pub enabled: bool,
    /// α [1/s].
    pub alpha: f64,
    /// T_h [s].
    pub horizon_s: f64,
    /// δ_CBF [m].
    pub margin_m: f64,
    /// Crop box in the trunk frame: x from, x to, |y| up to, z from, z to [m].
    pub crop_m: [f64; 5],
    /// Half extents of the robot's own box around the trunk origin (trunk and legs: the LiDAR
    /// sees the front legs), cut from the cloud [m].
    pub trunk_half_extents_m: [f64; 3],
    /// The rod's segment in the trunk frame, mount then far end ([] without a rod) [m].
    pub rod_m: Vec<[f64; 3]>,
    /// Radius around the rod's segment cut from the cloud (the rod, the hand holding it) [m].
    pub rod_radius_m: f64,
    /// A cloud older than this is stale: its obstacle still stands [s].
    pub stale_after_s: f64,
}

/// A payload fixed on the trunk: it enters m, I and η instead of being read as a push.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadConfig {
    /// Mass [kg]; 0: none.
    pub mass_kg: f64,
    /// Its centre in the trunk frame [m].
    pub position_m: [f64; 3],
    /// Half extents of its box, for its inertia [m].
    pub half_extents_m: [f64; 3],
}

/// The leader link and telemetry of `tandem-follower run`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// The leader counts as lost after this long without a heartbeat [s].
    pub heartbeat_timeout_s: f64,
    /// Rate of the status and telemetry messages [Hz].
    pub telemetry_hz: f64,
}

/// Every parameter of the follower's control tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FollowerConfig {
    /// The control loop.
    pub control: ControlConfig,
    /// The ground.
    pub ground: GroundConfig,
    /// Joint signal filters.
    pub filters: FilterConfig,
    /// State estimator.
    pub estimator: EstimatorParams,
    /// Contact detector.
    pub contact: ContactParams,
    /// Gait scheduler.
    pub gait: GaitConfig,
    /// Swing legs.
    pub swing: SwingConfig,
    /// Footstep rule.
    pub footstep: FootstepConfig,
    /// Base planner.
    pub planner: PlannerConfig,
    /// ConvexMPC.
    pub mpc: MpcConfig,
    /// Reactive QP.
    pub qp: QpConfig,
    /// Leg torques.
    pub leg: LegConfig,
    /// Base-wrench estimator.
    pub wrench: WrenchSettings,
    /// Admittance law.
    pub admittance: AdmittanceConfig,
    /// TAPS and Algorithm 1; the nominal period and height are the gait's and the control's.
    pub taps: TapsParams,
    /// Payload on the trunk.
    pub payload: PayloadConfig,
    /// Collision avoidance.
    pub cbf: CbfConfig,
    /// The leader link and telemetry.
    pub link: LinkConfig,
}

impl Default for FollowerConfig {
    fn default() -> Self {
        Self {
            control: ControlConfig {
                rate_hz: 500.0,
                body_height_m: 0.30,
                command_timeout_s: 0.3,
                fallback_damping: 2.0,
            },
            ground: GroundConfig { friction: 0.4 },
            filters: FilterConfig {
                joint_position_hz: 0.0,
                joint_velocity_hz: 0.0,
                joint_torque_hz: 0.0,
            },
            estimator: EstimatorParams::default(),
            // A foot within 2 cm of the ground is likely down (the detector's own default is 0).
            contact: ContactParams { height_mean_m: 0.02, ..ContactParams::default() },
            gait: GaitConfig {
                mode: GaitMode::Trot,
                start_after_s: 0.5,
                period_s: 0.3,
                stance_fraction: 0.5,
            },
            swing: SwingConfig { apex_m: 0.07, kp: 500.0, kd: 15.0 },
            footstep: FootstepConfig { k_cp: 1.0, reach_m: 0.2 },
            planner: PlannerConfig {
                max_acceleration_mps2: [1.0, 1.0],
                max_velocity_mps: [1.0, 0.6],
                k_b: 0.0,
                velocity_band_mps: 0.3,
                max_yaw_acceleration_radps2: 2.0,
                max_yaw_rate_radps: 1.5,
            },
            mpc: MpcConfig {
                horizon: 10,
                dt_s: 0.03,
                period_s: 0.03,
                delay_s: 0.0,
                thread: false,
                dump_failures_to: String::new(),
                state_weights: [20.0, 20.0, 50.0, 1.0, 1.0, 10.0, 2.0, 2.0, 0.1, 0.05, 0.05, 0.3],
                force_weights: [4e-5; 3],
                friction_margin: 0.0,
                max_normal_force_n: 150.0,
            },
            qp: QpConfig {
                wrench_weights: [1.0, 1.0, 1.0, 100.0, 100.0, 10.0],
                force_weight: 1e-4,
                mpc_weight: 0.1,
                kp_linear: [30.0, 30.0, 100.0],
                kd_linear: [10.0, 10.0, 20.0],
                kp_angular: [3000.0, 3000.0, 200.0],
                kd_angular: [150.0, 150.0, 30.0],
                max_normal_force_n: 150.0,
                max_iterations: 200,
                tolerance: 1e-6,
            },
            leg: LegConfig {
                joint_limit_margin_rad: 0.05,
                joint_limit_stiffness: 100.0,
                torque_limit_fraction: 1.0,
                friction_compensation: 1.0,
            },
            wrench: WrenchSettings::default(),
            admittance: AdmittanceConfig {
                enabled: true,
                dead_band_n: 3.0,
                min_max_force_n: 10.0,
                overload_after_s: 0.3,
                overload_release_s: 2.0,
            },
            taps: TapsParams {
                enabled: true,
                margin_min_m: 0.0,
                margin_nominal_m: 0.02,
                period_rise: 0.5,
                period_fall: 0.25,
                height_fall_mps: 0.2,
                height_rise_mps: 0.05,
                period_max_s: 0.4,
                height_min_m: 0.24,
            },
            payload: PayloadConfig {
                mass_kg: 0.0,
                position_m: [0.0, 0.0, 0.0],
                half_extents_m: [0.1, 0.1, 0.05],
            },
            cbf: CbfConfig {
                enabled: true,
                alpha: 500.0,
                horizon_s: 0.5,
                margin_m: 0.3,
                crop_m: [0.1, 2.0, 0.6, -0.25, 0.5],
                trunk_half_extents_m: [0.25, 0.2, 0.3],
                rod_m: Vec::new(),
                rod_radius_m: 0.08,
                stale_after_s: 0.5,
            },
            link: LinkConfig { heartbeat_timeout_s: 0.3, telemetry_hz: 50.0 },
        }
    }
}

impl FollowerConfig {
    /// The defaults with each layer merged over them in turn (later layers win), then
    /// validated. A layer may hold any subset of the keys; an unknown key is an error naming it.
    pub fn layered(layers: &[(&str, toml::Table)]) -> Result<Self, ConfigError> {
        let mut table = toml::Table::try_from(Self::default()).expect("the defaults serialise");
        let mut origin = String::from("defaults");
        for (name, layer) in layers {
            merge(&mut table, layer);
            origin = name.to_string();
        }
        let config: Self = table
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse { origin, message: e.to_string() })?;
        config.validate()?;
        Ok(config)
    }

    /// Parses a (possibly partial) configuration file's text; `origin` names it in errors.
    pub fn parse_layer(text: &str, origin: &str) -> Result<toml::Table, ConfigError> {
        text.parse::<toml::Table>()
            .map_err(|e| ConfigError::Parse { origin: origin.into(), message: e.to_string() })
    }

    /// A `key=value` override (`gait.period_s=0.35`) as a one-key layer.
    pub fn parse_override(text: &str) -> Result<toml::Table, ConfigError> {
        let bad =
            |problem: &str| ConfigError::Override { text: text.into(), problem: problem.into() };
        let (key, value) = text.split_once('=').ok_or_else(|| bad("expected key=value"))?;
        // A TOML value (`0.35`, `[1.0, 2.0]`, `"trot"`), or else a bare word taken as a string
        // (`gait.mode=stand`); its type is checked when the layers are merged.
        let value: toml::Value = format!("v = {}", value.trim())
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.trim().into()));
        let mut layer = value;
        let parts: Vec<&str> = key.trim().split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(bad("the key has an empty part"));
        }
        for part in parts.iter().rev() {
            let mut t = toml::Table::new();
            t.insert(part.to_string(), layer);
            layer = toml::Value::Table(t);
        }
        match layer {
            toml::Value::Table(t) => Ok(t),
            _ => unreachable!("wrapped in at least one table"),
        }
    }

    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |x: f64| x.is_finite() && x > 0.0;
        let non_negative = |x: f64| x.is_finite() && x >= 0.0;
        let check = |ok: bool, key: &'static str, problem: &str| {
            if ok { Ok(()) } else { Err(ConfigError::Invalid { key, problem: problem.into() }) }
        };
        let c = &self.control;
        check(
            positive(c.rate_hz) && c.rate_hz <= 2000.0,
            "control.rate_hz",
            "expected 0 < rate ≤ 2000 Hz",
        )?;
        check(
            c.body_height_m > 0.1 && c.body_height_m < 0.45,
            "control.body_height_m",
            "expected 0.1-0.45 m",
        )?;
        check(positive(c.command_timeout_s), "control.command_timeout_s", "expected > 0")?;
        check(non_negative(c.fallback_damping), "control.fallback_damping", "expected ≥ 0")?;
        let nyquist = 0.5 * c.rate_hz;
        for (hz, key) in [
            (self.filters.joint_position_hz, "filters.joint_position_hz"),
            (self.filters.joint_velocity_hz, "filters.joint_velocity_hz"),
            (self.filters.joint_torque_hz, "filters.joint_torque_hz"),
        ] {
            check(
                non_negative(hz) && hz < nyquist,
                key,
                "expected 0 (off) or a cutoff below half the control rate",
            )?;
        }
        let e = &self.estimator;
        for (x, key) in [
            (e.process_noise_position, "estimator.process_noise_position"),
            (e.process_noise_velocity, "estimator.process_noise_velocity"),
            (e.process_noise_foot, "estimator.process_noise_foot"),
            (e.sensor_noise_foot_position, "estimator.sensor_noise_foot_position"),
            (e.sensor_noise_foot_velocity, "estimator.sensor_noise_foot_velocity"),
            (e.sensor_noise_foot_height, "estimator.sensor_noise_foot_height"),
        ] {
            check(positive(x), key, "expected > 0")?;
        }
        check(e.swing_noise_scale >= 1.0, "estimator.swing_noise_scale", "expected ≥ 1")?;
        let k = &self.contact;
        for (x, key) in [
            (k.phase_std, "contact.phase_std"),
            (k.height_std_m, "contact.height_std_m"),
            (k.force_std_n, "contact.force_std_n"),
            (k.phase_model_variance, "contact.phase_model_variance"),
            (k.height_measurement_variance, "contact.height_measurement_variance"),
            (k.force_measurement_variance, "contact.force_measurement_variance"),
        ] {
            check(positive(x), key, "expected > 0")?;
        }
        check(k.threshold > 0.0 && k.threshold < 1.0, "contact.threshold", "expected in (0, 1)")?;
        check(
            (0.0..=1.0).contains(&k.early_touchdown_after),
            "contact.early_touchdown_after",
            "expected in [0, 1]",
        )?;
        let g = &self.gait;
        check(non_negative(g.start_after_s), "gait.start_after_s", "expected ≥ 0")?;
        check((0.1..=2.0).contains(&g.period_s), "gait.period_s", "expected 0.1-2 s")?;
        check(
            (0.3..=0.9).contains(&g.stance_fraction),
            "gait.stance_fraction",
            "expected 0.3-0.9",
        )?;
        let s = &self.swing;
        check(non_negative(s.apex_m) && s.apex_m < 0.2, "swing.apex_m", "expected 0-0.2 m")?;
        check(non_negative(s.kp) && non_negative(s.kd), "swing", "expected kp, kd ≥ 0")?;
        check(non_negative(self.footstep.k_cp), "footstep.k_cp", "expected ≥ 0")?;
        check(positive(self.footstep.reach_m), "footstep.reach_m", "expected > 0")?;
        let p = &self.planner;
        check(
            p.max_acceleration_mps2.iter().all(|&a| positive(a)),
            "planner.max_acceleration_mps2",
            "expected > 0",
        )?;
        check(
            p.max_velocity_mps.iter().all(|&v| positive(v)),
            "planner.max_velocity_mps",
            "expected > 0",
        )?;
        check(non_negative(p.k_b), "planner.k_b", "expected ≥ 0 (0: a_max / v_max)")?;
        check(positive(p.velocity_band_mps), "planner.velocity_band_mps", "expected > 0")?;
        check(
            positive(p.max_yaw_acceleration_radps2) && positive(p.max_yaw_rate_radps),
            "planner",
            "expected positive yaw limits",
        )?;
        let m = &self.mpc;
        check((2..=40).contains(&m.horizon), "mpc.horizon", "expected 2-40 nodes")?;
        check(positive(m.dt_s) && m.dt_s <= 0.1, "mpc.dt_s", "expected 0 < Δt ≤ 0.1 s")?;
        check(
            m.period_s >= 1.0 / c.rate_hz - 1e-12 && m.period_s <= 0.1,
            "mpc.period_s",
            "expected one control tick to 0.1 s",
        )?;
        check(
            non_negative(m.delay_s) && m.delay_s < m.period_s * 4.0,
            "mpc.delay_s",
            "expected 0 to four solve periods",
        )?;
        check(
            m.state_weights.iter().all(|&w| non_negative(w)),
            "mpc.state_weights",
            "expected ≥ 0",
        )?;
        check(m.force_weights.iter().all(|&w| positive(w)), "mpc.force_weights", "expected > 0")?;
        check(positive(self.ground.friction), "ground.friction", "expected > 0")?;
        check(
            non_negative(m.friction_margin) && positive(m.pyramid_friction(&self.ground)),
            "mpc.friction_margin",
            "expected ≥ 0 and below ground.friction",
        )?;
        check(positive(m.max_normal_force_n), "mpc.max_normal_force_n", "expected > 0")?;
        let q = &self.qp;
        check(
            q.wrench_weights.iter().all(|&w| non_negative(w)),
            "qp.wrench_weights",
            "expected ≥ 0",
        )?;
        check(
            non_negative(q.force_weight)
                && non_negative(q.mpc_weight)
                && q.force_weight + q.mpc_weight > 0.0,
            "qp.force_weight",
            "expected force_weight, mpc_weight ≥ 0 with a positive sum",
        )?;
        for (v, key) in [
            (q.kp_linear, "qp.kp_linear"),
            (q.kd_linear, "qp.kd_linear"),
            (q.kp_angular, "qp.kp_angular"),
            (q.kd_angular, "qp.kd_angular"),
        ] {
            check(v.iter().all(|&x| non_negative(x)), key, "expected ≥ 0")?;
        }
        check(positive(q.max_normal_force_n), "qp.max_normal_force_n", "expected > 0")?;
        check(q.max_iterations > 0, "qp.max_iterations", "expected > 0")?;
        check(positive(q.tolerance), "qp.tolerance", "expected > 0")?;
        let l = &self.leg;
        check(
            non_negative(l.joint_limit_margin_rad),
            "leg.joint_limit_margin_rad",
            "expected ≥ 0",
        )?;
        check(non_negative(l.joint_limit_stiffness), "leg.joint_limit_stiffness", "expected ≥ 0")?;
        check(
            l.torque_limit_fraction > 0.0 && l.torque_limit_fraction <= 1.0,
            "leg.torque_limit_fraction",
            "expected in (0, 1]",
        )?;
        check(
            (0.0..=1.0).contains(&l.friction_compensation),
            "leg.friction_compensation",
            "expected in [0, 1]",
        )?;
        self.wrench.validate(c.rate_hz)?;
        let a = &self.admittance;
        check(non_negative(a.dead_band_n), "admittance.dead_band_n", "expected ≥ 0")?;
        check(positive(a.min_max_force_n), "admittance.min_max_force_n", "expected > 0")?;
        check(positive(a.overload_after_s), "admittance.overload_after_s", "expected > 0")?;
        check(non_negative(a.overload_release_s), "admittance.overload_release_s", "expected ≥ 0")?;
        let t = &self.taps;
        check(
            t.margin_min_m.is_finite() && t.margin_nominal_m >= t.margin_min_m,
            "taps.margin_nominal_m",
            "expected margin_nominal_m ≥ margin_min_m",
        )?;
        for (x, key) in [
            (t.period_rise, "taps.period_rise"),
            (t.period_fall, "taps.period_fall"),
            (t.height_fall_mps, "taps.height_fall_mps"),
            (t.height_rise_mps, "taps.height_rise_mps"),
        ] {
            check(non_negative(x), key, "expected ≥ 0")?;
        }
        check(
            t.period_max_s >= g.period_s && t.period_max_s <= 2.0,
            "taps.period_max_s",
            "expected gait.period_s ≤ period_max_s ≤ 2 s",
        )?;
        check(
            t.height_min_m > 0.1 && t.height_min_m <= c.body_height_m,
            "taps.height_min_m",
            "expected 0.1 m < height_min_m ≤ control.body_height_m",
        )?;
        let p = &self.payload;
        check(
            non_negative(p.mass_kg)
                && p.position_m.iter().all(|x| x.is_finite())
                && p.half_extents_m.iter().all(|&h| positive(h)),
            "payload",
            "expected mass_kg ≥ 0, a finite position_m and half_extents_m > 0",
        )?;
        check(
            self.cbf.rod_m.is_empty() || self.cbf.rod_m.len() == 2,
            "cbf.rod_m",
            "expected [] or two points (mount, far end)",
        )?;
        crate::compliance::cbf::Cbf::new(self.cbf_params(self.planner.max_acceleration_mps2[0]))
            .map_err(|e| ConfigError::Invalid { key: "cbf", problem: e.to_string() })?;
        check(positive(self.link.heartbeat_timeout_s), "link.heartbeat_timeout_s", "expected > 0")?;
        check(
            positive(self.link.telemetry_hz) && self.link.telemetry_hz <= self.control.rate_hz,
            "link.telemetry_hz",
            "expected 0 < rate ≤ control.rate_hz",
        )?;
        Ok(())
    }

    /// The CBF's parameters, with the braking deceleration a_max.
    pub fn cbf_params(&self, max_acceleration: f64) -> crate::compliance::cbf::CbfParams {
        let c = &self.cbf;
        let [x_min_m, x_max_m, half_width_m, z_min_m, z_max_m] = c.crop_m;
        crate::compliance::cbf::CbfParams {
            alpha: c.alpha,
            horizon_s: c.horizon_s,
            margin_m: c.margin_m,
            max_acceleration,
            crop: crate::compliance::cbf::CropBox {
                x_min_m,
                x_max_m,
                half_width_m,
                z_min_m,
                z_max_m,
            },
            trunk_half_extents_m: c.trunk_half_extents_m.into(),
            rod_radius_m: c.rod_radius_m,
            stale_after_s: c.stale_after_s,
        }
    }
}

/// Merges `layer` into `base`: tables recursively, anything else replaced.
fn merge(base: &mut toml::Table, layer: &toml::Table) {
    for (key, value) in layer {
        match (base.get_mut(key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(l)) => merge(b, l),
            _ => {
                base.insert(key.clone(), value.clone());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_file_is_the_default() {
        let layer = FollowerConfig::parse_layer(DEFAULT_CONFIG_TOML, "follower.default.toml")
            .expect("the default file is TOML");
        let parsed: FollowerConfig =
            toml::Value::Table(layer).try_into().expect("the default file is complete");
        assert_eq!(parsed, FollowerConfig::default());
        FollowerConfig::default().validate().expect("the defaults are valid");
    }

    #[test]
    fn every_key_of_the_default_file_is_commented() {
        let lines: Vec<&str> = DEFAULT_CONFIG_TOML.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let t = line.trim();
            if t.is_empty() || t.starts_with('#') || t.starts_with('[') {
                continue;
            }
            let commented = t.contains(" # ") || (i > 0 && lines[i - 1].trim().starts_with('#'));
            assert!(commented, "line {}: '{t}' has no comment", i + 1);
        }
    }

    #[test]
    fn layers_override_and_unknown_keys_are_named() {
        let layer = FollowerConfig::parse_override("gait.period_s=0.4").unwrap();
        let c = FollowerConfig::layered(&[("--set", layer)]).unwrap();
        assert_eq!(c.gait.period_s, 0.4);
        let layer = FollowerConfig::parse_override("gait.mode=stand").unwrap();
        assert_eq!(
            FollowerConfig::layered(&[("--set", layer)]).unwrap().gait.mode,
            GaitMode::Stand
        );
        let above_nyquist = FollowerConfig::parse_override("wrench.cutoff_hz=300").unwrap();
        let error = FollowerConfig::layered(&[("--set", above_nyquist)]).unwrap_err().to_string();
        assert!(error.starts_with("wrench.cutoff_hz: "), "{error}");
        let walk = FollowerConfig::parse_override("gait.mode=walk").unwrap();
        let error = FollowerConfig::layered(&[("--set", walk)]).unwrap_err().to_string();
        assert!(error.contains("walk") && error.contains("trot"), "{error}");

        let unknown = FollowerConfig::parse_override("gait.perod_s=0.4").unwrap();
        let err = FollowerConfig::layered(&[("--set", unknown)]).unwrap_err().to_string();
        assert!(err.contains("perod_s"), "{err}");
        let wrong_type =
            FollowerConfig::parse_layer("[gait]\nperiod_s = \"slow\"", "f.toml").unwrap();
        let err = FollowerConfig::layered(&[("f.toml", wrong_type)]).unwrap_err().to_string();
        assert!(err.contains("f.toml") && err.contains("period_s"), "{err}");
        let out_of_range = FollowerConfig::parse_override("control.rate_hz=-5").unwrap();
        let err = FollowerConfig::layered(&[("--set", out_of_range)]).unwrap_err().to_string();
        assert!(err.contains("control.rate_hz"), "{err}");
        assert!(FollowerConfig::parse_override("no-equals").is_err());
        assert!(FollowerConfig::parse_override("a..b=1").is_err());
    }
}
