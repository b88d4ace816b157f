//! Controllers the runner can put on a simulated robot, behind the robot port
//! ([`tandem_follower::port`]): the follower's compliant controller, a joint PD stand (the Go2
//! SDK's stand example, as motor-side PD) and motors off.

use crate::admittance_response::AdmittanceLawFigures;
use crate::scenario::{ControllerSpec, JointsSpec};
use tandem_follower::config::{ConfigError, FollowerConfig};
use tandem_follower::controller::{Follower, FollowerError};
use tandem_follower::model::RobotModel;
pub use tandem_follower::port::{Controller, JointReadings, LeaderInput, Sensors};
use tandem_shared::command::JointCommand;

/// The gait period tracking metrics average over when a controller has no gait [s].
pub const DEFAULT_AVERAGING_S: f64 = 0.3;

/// Joint PD towards a pose, executed by the motors; blends from the first reading to the
/// target over `ramp_s`.
#[derive(Debug, Clone)]
pub struct PdStand {
    target: [f64; 12],
    kp: f64,
    kd: f64,
    rate_hz: f64,
    ramp_s: f64,
    start: Option<(f64, [f64; 12])>,
}

impl PdStand {
    /// A PD stand towards `target`.
    pub fn new(target: [f64; 12], kp: f64, kd: f64, rate_hz: f64, ramp_s: f64) -> Self {
        Self { target, kp, kd, rate_hz, ramp_s, start: None }
    }
}

impl Controller for PdStand {
    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    fn tick(&mut self, sensors: &Sensors, _leader: &LeaderInput, command: &mut JointCommand) {
        let (t, joints) = (sensors.time_s, &sensors.joints);
        let (t0, q0) = *self.start.get_or_insert((t, joints.position));
        let blend = if self.ramp_s > 0.0 { ((t - t0) / self.ramp_s).clamp(0.0, 1.0) } else { 1.0 };
        for i in 0..12 {
            command.position[i] = q0[i] + (self.target[i] - q0[i]) * blend;
            command.velocity[i] = 0.0;
            command.effort[i] = 0.0;
            command.kp[i] = self.kp;
            command.kd[i] = self.kd;
        }
    }
}

/// No commands: the motors stay off.
#[derive(Debug, Clone)]
pub struct Passive;

impl Controller for Passive {
    fn rate_hz(&self) -> f64 {
        100.0
    }

    fn tick(&mut self, _sensors: &Sensors, _leader: &LeaderInput, command: &mut JointCommand) {
        *command = JointCommand::OFF;
    }
}

/// Why a scenario's controller could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// A joint target names a keyframe the model lacks.
    #[error("the model has no keyframe '{0}'")]
    NoKeyframe(String),
    /// A keyframe's joint part is not 12 angles.
    #[error("keyframe '{0}' does not hold 12 joint angles")]
    NotTwelveJoints(String),
    /// The follower's configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The follower could not be set up.
    #[error(transparent)]
    Follower(#[from] FollowerError),
}

/// Joint angles from a spec: a keyframe of the model (its joint part) or 12 numbers.
pub fn resolve_joints(spec: &JointsSpec, model: &RobotModel) -> Result<[f64; 12], ControllerError> {
    match spec {
        JointsSpec::Angles(a) => Ok(*a),
        JointsSpec::Keyframe(name) => {
            let key =
                model.keyframe(name).ok_or_else(|| ControllerError::NoKeyframe(name.clone()))?;
            key.qpos[7..].try_into().map_err(|_| ControllerError::NotTwelveJoints(name.clone()))
        }
    }
}

/// A controller built for a robot, with the period its velocity is averaged over in tracking
/// metrics (its gait period).
pub struct Built {
    /// The controller.
    pub controller: Box<dyn Controller>,
    /// Averaging window of tracking metrics [s].
    pub averaging_s: f64,
    /// The admittance law a follower is scored against (none for other controllers, a vendor
    /// robot's included).
    pub admittance: Option<AdmittanceLawFigures>,
    /// The payload mass the controller's model carries (a follower's `[payload]`) [kg].
    pub declared_payload_kg: f64,
    /// The follower's configuration (a follower's or a vendor robot's), which the log records
    /// so that a replay runs the same controller.
    pub config: Option<FollowerConfig>,
}

/// Builds the controller a scenario names for a robot.
pub fn build(spec: &ControllerSpec, model: &RobotModel) -> Result<Built, ControllerError> {
    let layers = match spec {
        ControllerSpec::Follower { config } => Some(vec![("controller.config", config.clone())]),
        ControllerSpec::Vendor { config } => Some(vec![
            (
                "vendor",
                toml::toml! {
                    admittance = { enabled = false }
                    cbf = { enabled = false }
                    taps = { enabled = false }
                },
            ),
            ("controller.config", config.clone()),
        ]),
        _ => None,
    };
    if let Some(layers) = layers {
        let config = FollowerConfig::layered(&layers)?;
        let averaging_s = config.gait.period_s;
        let admittance = matches!(spec, ControllerSpec::Follower { .. })
            .then(|| AdmittanceLawFigures::of(&config));
        let declared_payload_kg = config.payload.mass_kg;
        let follower = Follower::new(config.clone(), model)?;
        return Ok(Built {
            controller: Box::new(follower),
            averaging_s,
            admittance,
            declared_payload_kg,
            config: Some(config),
        });
    }
    let controller: Box<dyn Controller> = match spec {
        ControllerSpec::PdStand { target, kp, kd, rate_hz, ramp_s } => {
            let target = resolve_joints(
                target.as_ref().unwrap_or(&JointsSpec::Keyframe("stand".into())),
                model,
            )?;
            Box::new(PdStand::new(target, *kp, *kd, *rate_hz, *ramp_s))
        }
        ControllerSpec::Passive => Box::new(Passive),
        ControllerSpec::Follower { .. } | ControllerSpec::Vendor { .. } => {
            unreachable!("built above")
        }
    };
    Ok(Built {
        controller,
        averaging_s: DEFAULT_AVERAGING_S,
        admittance: None,
        declared_payload_kg: 0.0,
        config: None,
    })
}
