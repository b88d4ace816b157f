//! The follower's configuration: every parameter of the control tick in one typed structure.
//!
//! `follower/follower.default.toml` is the documented default: every key carries a comment, and a
//! test checks that the file parses to exactly [`FollowerConfig::default`]. A user's file, a
//! scenario's `config` table and `--set key=value` overrides are layered over the defaults as TOML
//! tables ([`FollowerConfig::layered`]); the result must not hold a key the defaults do not know,
//! and [`FollowerConfig::validate`] checks the values.
//!
//! Each `[table]` is the parameter struct of the module that uses it, with its defaults (the
//! file's values) and its own `validate`; [`FollowerConfig`] only embeds them. This module keeps
//! the two tables every stage reads, [`ControlParams`] and [`GroundParams`].

use crate::compliance::admittance::AdmittanceParams;
use crate::compliance::base_planner::BasePlannerParams;
use crate::compliance::cbf::{CbfParams, InvalidCbfParam};
use crate::estimation::contact::ContactParams;
use crate::estimation::estimator::EstimatorParams;
use crate::estimation::filters::JointFilterParams;
use crate::estimation::wrench::WrenchParams;
use crate::locomotion::footstep::FootstepParams;
use crate::locomotion::gait::GaitParams;
use crate::locomotion::leg_control::LegParams;
use crate::locomotion::mpc::MpcParams;
use crate::locomotion::reactive_qp::QpParams;
use crate::locomotion::swing::SwingParams;
use crate::locomotion::taps::TapsParams;
use crate::model::PayloadParams;
use crate::process::go2::Go2Params;
use crate::process::runtime::LinkParams;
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
    /// A CBF parameter is out of its range.
    #[error(transparent)]
    Cbf(#[from] InvalidCbfParam),
}

/// `Ok` when `ok`, else [`ConfigError::Invalid`] naming `key` and what was expected: the one
/// shape of every parameter struct's `validate`.
pub(crate) fn check(ok: bool, key: &'static str, problem: &str) -> Result<(), ConfigError> {
    if ok { Ok(()) } else { Err(ConfigError::Invalid { key, problem: problem.into() }) }
}

/// Finite and above zero.
pub(crate) fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

/// Finite and not below zero.
pub(crate) fn non_negative(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

/// The control loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlParams {
    /// Control tick rate [Hz].
    pub rate_hz: f64,
    /// Nominal trunk-origin height above the ground [m].
    pub body_height_m: f64,
    /// A leader command older than this is replaced by a stop [s].
    pub command_timeout_s: f64,
    /// Joint damping of the fallback when the controller cannot produce a command [N·m·s/rad].
    pub fallback_damping: f64,
}

impl Default for ControlParams {
    fn default() -> Self {
        Self { rate_hz: 500.0, body_height_m: 0.30, command_timeout_s: 0.3, fallback_damping: 2.0 }
    }
}

impl ControlParams {
    /// Checks each value's range, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            positive(self.rate_hz) && self.rate_hz <= 2000.0,
            "control.rate_hz",
            "expected 0 < rate ≤ 2000 Hz",
        )?;
        check(
            self.body_height_m > 0.1 && self.body_height_m < 0.45,
            "control.body_height_m",
            "expected 0.1-0.45 m",
        )?;
        check(positive(self.command_timeout_s), "control.command_timeout_s", "expected > 0")?;
        check(non_negative(self.fallback_damping), "control.fallback_damping", "expected ≥ 0")
    }
}

/// The ground under the feet, as the controller assumes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundParams {
    /// Friction coefficient μ between the feet and the ground: the reactive QP's exact cones,
    /// |F|max = μ N of the admittance law and (less `mpc.friction_margin`) the MPC's pyramid.
    pub friction: f64,
}

impl Default for GroundParams {
    fn default() -> Self {
        Self { friction: 0.4 }
    }
}

impl GroundParams {
    /// Checks μ, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(positive(self.friction), "ground.friction", "expected > 0")
    }
}

/// Every parameter of the follower's control tick: each module's table, embedded as is.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FollowerConfig {
    /// The control loop.
    pub control: ControlParams,
    /// The ground.
    pub ground: GroundParams,
    /// Joint signal filters.
    pub filters: JointFilterParams,
    /// State estimator.
    pub estimator: EstimatorParams,
    /// Contact detector.
    pub contact: ContactParams,
    /// Gait scheduler.
    pub gait: GaitParams,
    /// Swing legs.
    pub swing: SwingParams,
    /// Footstep rule.
    pub footstep: FootstepParams,
    /// Base planner.
    pub planner: BasePlannerParams,
    /// ConvexMPC.
    pub mpc: MpcParams,
    /// Reactive QP.
    pub qp: QpParams,
    /// Leg torques.
    pub leg: LegParams,
    /// Base-wrench estimator.
    pub wrench: WrenchParams,
    /// Admittance law.
    pub admittance: AdmittanceParams,
    /// TAPS and Algorithm 1; the nominal period and height are the gait's and the control's.
    pub taps: TapsParams,
    /// Payload on the trunk.
    pub payload: PayloadParams,
    /// Collision avoidance.
    pub cbf: CbfParams,
    /// The leader link and telemetry.
    pub link: LinkParams,
    /// The real Go2's adapter.
    pub go2: Go2Params,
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

    /// Checks every value's range: each table's own `validate`, given what it depends on in
    /// the others (the control rate, the ground's μ, the gait period, the nominal height).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let rate_hz = self.control.rate_hz;
        self.control.validate()?;
        self.ground.validate()?;
        self.filters.validate(rate_hz)?;
        self.estimator.validate()?;
        self.contact.validate()?;
        self.gait.validate()?;
        self.swing.validate()?;
        self.footstep.validate()?;
        self.planner.validate()?;
        self.mpc.validate(rate_hz, self.ground.friction)?;
        self.qp.validate()?;
        self.leg.validate()?;
        self.wrench.validate(rate_hz)?;
        self.admittance.validate()?;
        self.taps.validate(self.gait.period_s, self.control.body_height_m)?;
        self.payload.validate()?;
        self.cbf.validate()?;
        self.link.validate(rate_hz)?;
        self.go2.validate()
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
    use crate::locomotion::gait::GaitMode;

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
