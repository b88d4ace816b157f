//! Scenario files: TOML descriptions of a simulated trial (every key is documented in
//! `scenarios/README.md`). Parsing is strict: an unknown key, a wrong type, a missing file or an
//! out-of-range value is an error that names the file, the key and what was expected.

use crate::controller;
use crate::criterion::PassCriterion;
use crate::sim::{self, BodyRef, PayloadSpec, RobotSpec, RodSpec, WorldSpec, yaw_rotation};
use nalgebra::Vector3;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tandem_follower::model::RobotModel;
use tandem_follower::{Configuration, Vector12};
use tandem_leader::script::{CommandScript, ScriptError, StepSpec};

/// Why a scenario file was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {path}: {source}")]
    Io {
        /// The path given.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The TOML is malformed or does not have the scenario's shape.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: String,
        /// The TOML parser's message: line, column, key and what was expected.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{path}: {key}: {problem}")]
    Invalid {
        /// The file.
        path: String,
        /// The key, as a dotted path (`physics.dt_s`, `robot[1].name`).
        key: String,
        /// What is wrong and what was expected.
        problem: String,
    },
}

/// A parsed, validated scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// What the scenario shows.
    #[serde(default)]
    pub description: String,
    /// Simulated duration [s].
    pub duration_s: f64,
    /// Default random seed (the command line's `--seed` overrides it).
    #[serde(default)]
    pub seed: u64,
    /// Physics settings.
    #[serde(default)]
    pub physics: Physics,
    /// The robots.
    #[serde(rename = "robot")]
    pub robots: Vec<Robot>,
    /// Sensor rates, LiDAR and noise.
    #[serde(default)]
    pub sensors: SensorSettings,
    /// Command latency between controller and robot.
    #[serde(default)]
    pub latency: Option<Latency>,
    /// Static boxes.
    #[serde(default, rename = "box")]
    pub boxes: Vec<BoxObstacle>,
    /// A rod from a trunk to a second robot or a hand.
    #[serde(default)]
    pub rod: Option<Rod>,
    /// The hand holding the rod's free end.
    #[serde(default)]
    pub hand: Option<Hand>,
    /// Scripted external forces.
    #[serde(default, rename = "force")]
    pub forces: Vec<ForceScript>,
    /// How metrics are taken.
    #[serde(default)]
    pub metrics: MetricSettings,
    /// Pass criteria, `metric op threshold`.
    #[serde(default)]
    pub criteria: Vec<String>,
    /// Whether a fall is the expected outcome (then a fall does not fail the run).
    #[serde(default)]
    pub expect_fall: bool,
    /// What `tandem-scenarios sweep` draws for each trial; a single run ignores it.
    #[serde(default)]
    pub sweep: Option<crate::sweep::SweepSpec>,
    /// The file this came from (set by [`Scenario::from_file`]).
    #[serde(skip)]
    pub file: PathBuf,
    /// The criteria, parsed.
    #[serde(skip)]
    pub parsed_criteria: Vec<PassCriterion>,
}

/// Physics settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Physics {
    /// Time step [s].
    pub dt_s: f64,
    /// Solver iterations per step.
    pub solver_iterations: usize,
    /// Effective foot-ground friction coefficient.
    pub friction: f64,
    /// Gravity [m/s²].
    pub gravity_mps2: f64,
}

impl Default for Physics {
    fn default() -> Self {
        Self { dt_s: 0.001, solver_iterations: 1, friction: 0.8, gravity_mps2: 9.81 }
    }
}

/// One robot.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Robot {
    /// Name (metric prefix, log topics): lowercase letters, digits and `_`.
    pub name: String,
    /// `"go2"` for the built-in model, or a path to an MJCF file relative to the scenario.
    #[serde(default = "default_model")]
    pub model: String,
    /// Initial trunk-origin position [m].
    pub position_m: [f64; 3],
    /// Initial heading [rad].
    #[serde(default)]
    pub yaw_rad: f64,
    /// Initial joint angles: a keyframe name of the model or 12 numbers.
    #[serde(default)]
    pub joints: Option<JointsSpec>,
    /// The controller that drives it.
    pub controller: ControllerSpec,
    /// The leader's velocity commands to this robot (`[[robot.command]]`); none: stand still.
    #[serde(default)]
    pub command: Vec<StepSpec>,
    /// Payloads fixed on the trunk.
    #[serde(default, rename = "payload")]
    pub payloads: Vec<Payload>,
}

impl Robot {
    /// The robot's command script (`None` without `[[robot.command]]`).
    pub fn command_script(&self) -> Option<Result<CommandScript, ScriptError>> {
        if self.command.is_empty() {
            return None;
        }
        Some(CommandScript::from_specs(&self.command, "command"))
    }
}

fn default_model() -> String {
    "go2".to_string()
}

/// Initial joint angles.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum JointsSpec {
    /// A keyframe of the model.
    Keyframe(String),
    /// Twelve angles in tandem's joint order [rad].
    Angles([f64; 12]),
}

/// A robot's controller.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum ControllerSpec {
    /// Joint PD towards a pose, executed by the motors (Go2 LowCmd semantics).
    PdStand {
        /// Target pose: keyframe name or 12 angles; default the model's `stand` keyframe.
        #[serde(default)]
        target: Option<JointsSpec>,
        /// Position gain [N·m/rad].
        #[serde(default = "default_kp")]
        kp: f64,
        /// Velocity gain [N·m·s/rad].
        #[serde(default = "default_kd")]
        kd: f64,
        /// Command rate [Hz].
        #[serde(default = "default_rate")]
        rate_hz: f64,
        /// Time to blend from the initial pose to the target [s].
        #[serde(default)]
        ramp_s: f64,
    },
    /// No commands: the motors are off.
    Passive,
    /// The follower's compliant controller, with `config` layered over its documented defaults
    /// (`follower/follower.default.toml`); an unknown key is an error.
    Follower {
        /// Keys of the follower's configuration to change.
        #[serde(default)]
        config: toml::Table,
    },
    /// A leader robot under its vendor's controller, which walks where its velocity commands
    /// say and nowhere else. The follower's locomotion stack stands in for it, with the
    /// compliance off (no admittance, CBF or TAPS); `config` as for `follower`.
    Vendor {
        /// Keys of the follower's configuration to change.
        #[serde(default)]
        config: toml::Table,
    },
}

fn default_kp() -> f64 {
    60.0
}
fn default_kd() -> f64 {
    2.0
}
fn default_rate() -> f64 {
    500.0
}

/// A payload fixed on a trunk: a solid box.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Payload {
    /// Mass [kg].
    pub mass_kg: f64,
    /// Centre in the trunk frame [m].
    pub position_m: [f64; 3],
    /// Half extents [m].
    pub half_extents_m: [f64; 3],
}

/// Sensor settings, the same for every robot.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSettings {
    /// Joint encoder and torque rate [Hz].
    pub joint_rate_hz: f64,
    /// IMU rate [Hz].
    pub imu_rate_hz: f64,
    /// Ground-truth logging rate [Hz].
    pub truth_rate_hz: f64,
    /// The LiDAR; none when absent.
    pub lidar: Option<Lidar>,
    /// White noise standard deviations; none when absent.
    pub noise: Noise,
}

impl Default for SensorSettings {
    fn default() -> Self {
        Self {
            joint_rate_hz: 500.0,
            imu_rate_hz: 500.0,
            truth_rate_hz: 100.0,
            lidar: None,
            noise: Noise::default(),
        }
    }
}

/// A ray-cast LiDAR at the model's `lidar` site.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Lidar {
    /// Scan rate [Hz].
    pub rate_hz: f64,
    /// Rays per row.
    pub horizontal_rays: usize,
    /// Rows.
    pub vertical_rays: usize,
    /// Horizontal field of view, centred on the sensor's x axis [deg].
    pub horizontal_fov_deg: f64,
    /// Lowest and highest row elevation in the sensor frame [deg].
    pub vertical_range_deg: [f64; 2],
    /// Maximum range [m].
    pub range_m: f64,
}

impl Default for Lidar {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            horizontal_rays: 180,
            vertical_rays: 16,
            horizontal_fov_deg: 360.0,
            vertical_range_deg: [-5.0, 85.0],
            range_m: 10.0,
        }
    }
}

/// White sensor noise (standard deviations).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Noise {
    /// Joint angles [rad].
    pub joint_position_rad: f64,
    /// Joint rates [rad/s].
    pub joint_velocity_radps: f64,
    /// Joint torques [N·m].
    pub joint_torque_nm: f64,
    /// Gyro [rad/s].
    pub gyro_radps: f64,
    /// Accelerometer [m/s²].
    pub accelerometer_mps2: f64,
}

/// Command latency: a histogram of round-trip times (paper Section V-A).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Latency {
    /// Bin width [s] (the paper's 5 ms).
    #[serde(default = "default_bin")]
    pub bin_s: f64,
    /// Relative frequency of each bin, from 0 upwards.
    pub histogram: Vec<f64>,
    /// Never let an older command replace a newer one.
    #[serde(default)]
    pub monotonic: bool,
}

fn default_bin() -> f64 {
    0.005
}

/// A static box.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxObstacle {
    /// Centre [m].
    pub position_m: [f64; 3],
    /// Half extents [m].
    pub half_extents_m: [f64; 3],
    /// Rotation about z [rad].
    #[serde(default)]
    pub yaw_rad: f64,
}

/// A rigid rod.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rod {
    /// The robot carrying the first end.
    pub robot: String,
    /// Mount point on that trunk [m].
    pub mount_m: [f64; 3],
    /// Initial direction from the mount, in the world.
    pub direction: [f64; 3],
    /// Length between the joints [m].
    pub length_m: f64,
    /// Collider radius [m].
    #[serde(default = "default_rod_radius")]
    pub radius_m: f64,
    /// Mass with anything hung on it [kg].
    pub mass_kg: f64,
    /// The far end: `"hand"`, or a robot's name with `end_mount_m`.
    pub end: String,
    /// Mount point on the far robot's trunk [m] (robot ends only).
    #[serde(default)]
    pub end_mount_m: Option<[f64; 3]>,
}

/// Who holds a rod's far end, as [`Rod::end`] names it (the simulator's [`sim::RodEnd`] is
/// the same end resolved to a robot index and mount).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RodHolder<'a> {
    /// By the hand.
    Hand,
    /// By the robot with this name.
    Robot(&'a str),
}

impl Rod {
    /// The far end.
    pub fn end_kind(&self) -> RodHolder<'_> {
        if self.end == "hand" { RodHolder::Hand } else { RodHolder::Robot(&self.end) }
    }
}

fn default_rod_radius() -> f64 {
    0.015
}

/// The hand at the rod's free end: a point on a scripted path, joined to the rod end by a
/// spring-damper (a person's arm impedance), carrying a share of the rod's weight.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hand {
    /// Spring stiffness [N/m].
    #[serde(default = "default_hand_stiffness")]
    pub stiffness_npm: f64,
    /// Damping [N·s/m].
    #[serde(default = "default_hand_damping")]
    pub damping_nspm: f64,
    /// Share of the rod's weight the hand carries, on top of the spring (0-1).
    #[serde(default = "default_share")]
    pub load_share: f64,
    /// The path.
    pub path: HandPath,
}

fn default_hand_stiffness() -> f64 {
    800.0
}
fn default_hand_damping() -> f64 {
    60.0
}
fn default_share() -> f64 {
    0.5
}

/// A hand path.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum HandPath {
    /// Where the rod end starts, held still.
    Hold,
    /// A horizontal circle through the start point, entered after `start_s`.
    Circle {
        /// Radius [m].
        radius_m: f64,
        /// Time per revolution [s].
        period_s: f64,
        /// When the motion starts [s].
        #[serde(default)]
        start_s: f64,
    },
    /// Straight segments between timed offsets from the start point, `[t, dx, dy, dz]`.
    Waypoints {
        /// Points `[t_s, dx_m, dy_m, dz_m]`, times increasing from 0.
        points: Vec<[f64; 4]>,
    },
}

/// A scripted external force on a body: `body`, `point_m` and a profile's keys in one table.
#[derive(Debug, Clone)]
pub struct ForceScript {
    /// A robot's name (its trunk) or `"rod"`.
    pub body: String,
    /// Application point in the body frame [m].
    pub point_m: [f64; 3],
    /// The profile.
    pub profile: ForceProfile,
}

impl<'de> Deserialize<'de> for ForceScript {
    // By hand: serde's `flatten` cannot reject unknown keys of an internally tagged enum.
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut table = toml::Table::deserialize(deserializer)?;
        let body = match table.remove("body") {
            Some(toml::Value::String(s)) => s,
            Some(other) => {
                return Err(D::Error::custom(format!(
                    "body: expected a string, got {}",
                    other.type_str()
                )));
            }
            None => return Err(D::Error::missing_field("body")),
        };
        let point_m = match table.remove("point_m") {
            Some(v) => {
                v.try_into::<[f64; 3]>().map_err(|e| D::Error::custom(format!("point_m: {e}")))?
            }
            None => [0.0; 3],
        };
        let profile = toml::Value::Table(table)
            .try_into::<ForceProfile>()
            .map_err(|e| D::Error::custom(e.to_string().trim_end().to_string()))?;
        Ok(Self { body, point_m, profile })
    }
}

/// Force profiles (world frame).
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ForceProfile {
    /// A constant force from `start_s` to `end_s`.
    Constant {
        /// Force [N].
        force_n: [f64; 3],
        /// Start [s].
        #[serde(default)]
        start_s: f64,
        /// End [s] (default: the end of the run).
        #[serde(default)]
        end_s: Option<f64>,
    },
    /// An impulse [N·s] delivered as a constant force over `duration_s`, once or every `every_s`.
    Impulse {
        /// Impulse [N·s].
        impulse_ns: [f64; 3],
        /// First push [s].
        at_s: f64,
        /// Push duration [s].
        #[serde(default = "default_push_duration")]
        duration_s: f64,
        /// Repeat period [s]; once when absent.
        #[serde(default)]
        every_s: Option<f64>,
    },
    /// A horizontal push that changes the robot's speed by `speed_mps` along the world azimuth
    /// `direction_deg` (0 along +x, 90 along +y): the impulse m·Δv, m the robot's mass with its
    /// payloads, over `duration_s`. [`Scenario::validate`] turns it into that `impulse`.
    Push {
        /// The speed change Δv [m/s].
        speed_mps: f64,
        /// Its direction in the world's horizontal plane [deg].
        direction_deg: f64,
        /// When it starts [s].
        at_s: f64,
        /// Push duration [s].
        #[serde(default = "default_push_duration")]
        duration_s: f64,
    },
    /// `amplitude · sin(2π f t + φ)` along `amplitude_n`.
    Sine {
        /// Amplitude vector [N].
        amplitude_n: [f64; 3],
        /// Frequency [Hz].
        frequency_hz: f64,
        /// Phase [rad].
        #[serde(default)]
        phase_rad: f64,
        /// Start [s].
        #[serde(default)]
        start_s: f64,
    },
    /// The paper's F_ref = |F| (−sin ωt, cos ωt) in the horizontal plane plus a constant
    /// vertical part.
    Circular {
        /// |F| [N].
        magnitude_n: f64,
        /// ω [rad/s].
        omega_radps: f64,
        /// Constant vertical force [N].
        #[serde(default)]
        vertical_n: f64,
        /// Start [s].
        #[serde(default)]
        start_s: f64,
    },
    /// Piecewise constant: `forces_n[i]` from `times_s[i]` to the next time.
    Piecewise {
        /// Switch times [s], increasing.
        times_s: Vec<f64>,
        /// Forces [N].
        forces_n: Vec<[f64; 3]>,
    },
}

fn default_push_duration() -> f64 {
    0.05
}

/// How metrics are taken.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricSettings {
    /// Samples before this time are left out of averages and extremes [s]; default 1 s, or half
    /// the run when that is shorter.
    pub settle_s: Option<f64>,
    /// Velocity-tracking metrics start at this time [s]; default the settle time.
    pub tracking_after_s: Option<f64>,
}

impl Scenario {
    /// Reads, parses and validates a scenario file.
    pub fn from_file(path: &Path) -> Result<ValidScenario, ScenarioError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Io { path: path.display().to_string(), source })?;
        Self::parse(&text, path)
    }

    /// Reads a scenario file with keys changed by `assignments` (`--set`, a sweep's trial), then
    /// parses and validates the result; an assignment that cannot be made is named.
    pub fn from_file_with(
        path: &Path,
        assignments: &[crate::overrides::Assignment],
    ) -> Result<ValidScenario, ScenarioError> {
        if assignments.is_empty() {
            return Self::from_file(path);
        }
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Io { path: name.clone(), source })?;
        let format = |message: String| ScenarioError::Format { path: name.clone(), message };
        let mut table: toml::Table =
            toml::from_str(&text).map_err(|e| format(e.to_string().trim_end().to_string()))?;
        for a in assignments {
            crate::overrides::apply(&mut table, a).map_err(|e| ScenarioError::Invalid {
                path: name.clone(),
                key: e.key,
                problem: e.problem,
            })?;
        }
        let mut scenario: Scenario =
            toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| {
                let keys = assignments.iter().map(|a| a.key.as_str()).collect::<Vec<_>>();
                format(format!("{} (with {})", e.to_string().trim_end(), keys.join(", ")))
            })?;
        scenario.file = path.to_path_buf();
        scenario.validate()
    }

    /// Parses and validates scenario text; `path` names it and anchors relative model paths.
    pub fn parse(text: &str, path: &Path) -> Result<ValidScenario, ScenarioError> {
        let name = path.display().to_string();
        let mut scenario: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Format {
            path: name.clone(),
            message: e.to_string().trim_end().to_string(),
        })?;
        scenario.file = path.to_path_buf();
        scenario.validate()
    }

    /// Checks every value and resolves what the scenario names (robots, models, controllers,
    /// scripts): the one way to a [`ValidScenario`], e.g. after editing a parsed one's fields.
    pub fn validate(mut self) -> Result<ValidScenario, ScenarioError> {
        self.check()?;
        let world = world_spec(&self)?;
        self.resolve_pushes(&world);
        let mut scripts = Vec::with_capacity(self.robots.len());
        for (i, r) in self.robots.iter().enumerate() {
            scripts.push(
                r.command_script()
                    .transpose()
                    .map_err(|e| self.invalid(format!("robot[{i}].command"), e.to_string()))?,
            );
        }
        let mut force_targets = Vec::with_capacity(self.forces.len());
        for (i, f) in self.forces.iter().enumerate() {
            force_targets.push(match f.body.as_str() {
                "rod" => BodyRef::Rod,
                body => BodyRef::Trunk(self.robot_index(body).ok_or_else(|| {
                    self.invalid(format!("force[{i}].body"), format!("no robot '{body}'"))
                })?),
            });
        }
        Ok(ValidScenario { scenario: self, world, scripts, force_targets })
    }

    /// Each push becomes the impulse that changes its robot's speed by its Δv: m·Δv along
    /// its direction, m the model's mass and its payloads' (the world's, already built).
    fn resolve_pushes(&mut self, world: &WorldSpec) {
        for i in 0..self.forces.len() {
            let ForceProfile::Push { speed_mps, direction_deg, at_s, duration_s } =
                self.forces[i].profile
            else {
                continue;
            };
            let Some(r) = self.robot_index(&self.forces[i].body) else { continue };
            let robot = &world.robots[r];
            let mass =
                robot.model.total_mass() + robot.payloads.iter().map(|p| p.mass).sum::<f64>();
            let (sin, cos) = direction_deg.to_radians().sin_cos();
            self.forces[i].profile = ForceProfile::Impulse {
                impulse_ns: [mass * speed_mps * cos, mass * speed_mps * sin, 0.0],
                at_s,
                duration_s,
                every_s: None,
            };
        }
    }

    /// The file's stem: the scenario's name in summaries.
    pub fn name(&self) -> String {
        self.file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
    }

    /// A model path as given in the file, resolved against the file's folder.
    pub fn resolve(&self, relative: &str) -> PathBuf {
        self.file.parent().unwrap_or(Path::new(".")).join(relative)
    }

    /// When metric sampling starts [s].
    pub fn settle_s(&self) -> f64 {
        self.metrics.settle_s.unwrap_or(f64::min(1.0, 0.5 * self.duration_s))
    }

    /// When velocity-tracking metrics start [s].
    pub fn tracking_after_s(&self) -> f64 {
        self.metrics.tracking_after_s.unwrap_or_else(|| self.settle_s())
    }

    /// The leader robot that `follower`'s leader process drives in a distributed run: a
    /// robot under its vendor's controller, with commands, at the far end of the rod from
    /// `follower`. Its commands are then sent by that process rather than by the simulator.
    pub fn driven_leader(&self, follower: &str) -> Option<usize> {
        let rod = self.rod.as_ref().filter(|rod| rod.robot == follower)?;
        let RodHolder::Robot(end) = rod.end_kind() else { return None };
        let index = self.robot_index(end)?;
        let robot = &self.robots[index];
        (matches!(robot.controller, ControllerSpec::Vendor { .. }) && !robot.command.is_empty())
            .then_some(index)
    }

    /// Index of the robot with this name.
    pub fn robot_index(&self, name: &str) -> Option<usize> {
        self.robots.iter().position(|r| r.name == name)
    }

    fn invalid(&self, key: impl Into<String>, problem: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.file.display().to_string(),
            key: key.into(),
            problem: problem.into(),
        }
    }

    fn check(&mut self) -> Result<(), ScenarioError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !positive(self.duration_s) || self.duration_s > 3600.0 {
            return Err(self.invalid(
                "duration_s",
                format!("{} is out of range: expected 0 < duration_s ≤ 3600", self.duration_s),
            ));
        }
        let p = &self.physics;
        if !(positive(p.dt_s) && p.dt_s <= 0.005) {
            return Err(self.invalid("physics.dt_s", format!("{} is out of range: expected 0 < dt_s ≤ 0.005 (explicit torque PD degrades beyond)", p.dt_s)));
        }
        if p.solver_iterations == 0 || p.solver_iterations > 64 {
            return Err(self.invalid(
                "physics.solver_iterations",
                format!("{} is out of range: expected 1-64", p.solver_iterations),
            ));
        }
        if !(positive(p.friction) && p.friction <= 2.0) {
            return Err(self.invalid(
                "physics.friction",
                format!("{} is out of range: expected 0 < friction ≤ 2", p.friction),
            ));
        }
        if !(p.gravity_mps2.is_finite() && p.gravity_mps2 >= 0.0) {
            return Err(
                self.invalid("physics.gravity_mps2", "expected a finite, non-negative number")
            );
        }
        if self.robots.is_empty() {
            return Err(self.invalid("robot", "a scenario needs at least one [[robot]]"));
        }
        for (i, r) in self.robots.iter().enumerate() {
            let key = |k: &str| format!("robot[{i}].{k}");
            let valid = !r.name.is_empty()
                && r.name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
            if !valid {
                return Err(self.invalid(
                    key("name"),
                    format!(
                        "'{}' is not a valid name: expected lowercase letters, digits and _",
                        r.name
                    ),
                ));
            }
            if self.robots[..i].iter().any(|o| o.name == r.name) {
                return Err(self.invalid(key("name"), format!("'{}' is used twice", r.name)));
            }
            if let Some(Err(problem)) = r.command_script() {
                return Err(self.invalid(key("command"), problem.to_string()));
            }
            if !finite(&r.position_m) || !r.yaw_rad.is_finite() {
                return Err(self.invalid(key("position_m"), "expected finite numbers"));
            }
            if let Some(JointsSpec::Angles(a)) = &r.joints
                && !finite(a)
            {
                return Err(self.invalid(key("joints"), "expected 12 finite angles"));
            }
            if let ControllerSpec::PdStand { kp, kd, rate_hz, ramp_s, .. } = r.controller
                && !(kp >= 0.0
                    && kd >= 0.0
                    && positive(rate_hz)
                    && rate_hz <= 1.0 / self.physics.dt_s + 1e-9
                    && ramp_s >= 0.0)
            {
                return Err(self.invalid(
                    key("controller"),
                    format!(
                        "expected kp ≥ 0, kd ≥ 0, ramp_s ≥ 0 and 0 < rate_hz ≤ 1/dt_s = {}",
                        1.0 / self.physics.dt_s
                    ),
                ));
            }
            for (j, pl) in r.payloads.iter().enumerate() {
                let valid = pl.mass_kg.is_finite()
                    && pl.mass_kg >= 0.0
                    && finite(&pl.position_m)
                    && pl.half_extents_m.iter().all(|h| positive(*h));
                if !valid {
                    return Err(self.invalid(
                        format!("robot[{i}].payload[{j}]"),
                        "expected mass_kg ≥ 0 (0: no payload), finite position_m and half_extents_m > 0",
                    ));
                }
            }
        }
        let s = &self.sensors;
        let max_rate = 1.0 / self.physics.dt_s + 1e-9;
        for (k, v) in [
            ("sensors.joint_rate_hz", s.joint_rate_hz),
            ("sensors.imu_rate_hz", s.imu_rate_hz),
            ("sensors.truth_rate_hz", s.truth_rate_hz),
        ] {
            if !(positive(v) && v <= max_rate) {
                return Err(self.invalid(
                    k,
                    format!(
                        "{v} is out of range: expected 0 < rate ≤ 1/dt_s = {}",
                        1.0 / self.physics.dt_s
                    ),
                ));
            }
        }
        if let Some(l) = &s.lidar {
            if !(positive(l.rate_hz) && l.rate_hz <= max_rate)
                || l.horizontal_rays == 0
                || l.vertical_rays == 0
                || l.horizontal_rays * l.vertical_rays > 100_000
            {
                return Err(self.invalid(
                    "sensors.lidar",
                    "expected 0 < rate_hz ≤ 1/dt_s and 1 ≤ rays ≤ 100000 in all",
                ));
            }
            if !(positive(l.range_m)
                && positive(l.horizontal_fov_deg)
                && l.horizontal_fov_deg <= 360.0
                && l.vertical_range_deg[0] <= l.vertical_range_deg[1])
            {
                return Err(self.invalid("sensors.lidar", "expected range_m > 0, 0 < horizontal_fov_deg ≤ 360 and vertical_range_deg [low, high]"));
            }
        }
        let n = &s.noise;
        if ![
            n.joint_position_rad,
            n.joint_velocity_radps,
            n.joint_torque_nm,
            n.gyro_radps,
            n.accelerometer_mps2,
        ]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0)
        {
            return Err(self.invalid("sensors.noise", "standard deviations must be finite and ≥ 0"));
        }
        if let Some(l) = &self.latency
            && (!positive(l.bin_s)
                || l.histogram.is_empty()
                || l.histogram.len() > 200
                || !l.histogram.iter().all(|w| w.is_finite() && *w >= 0.0)
                || l.histogram.iter().sum::<f64>() <= 0.0)
        {
            return Err(self.invalid(
                "latency.histogram",
                "expected 1-200 non-negative weights, not all zero, and bin_s > 0",
            ));
        }
        for (i, b) in self.boxes.iter().enumerate() {
            if !finite(&b.position_m)
                || !b.half_extents_m.iter().all(|h| positive(*h))
                || !b.yaw_rad.is_finite()
            {
                return Err(self.invalid(
                    format!("box[{i}]"),
                    "expected finite position_m and half_extents_m > 0",
                ));
            }
        }
        match (&self.rod, &self.hand) {
            (Some(rod), hand) => {
                if self.robot_index(&rod.robot).is_none() {
                    return Err(
                        self.invalid("rod.robot", format!("no robot named '{}'", rod.robot))
                    );
                }
                if !(positive(rod.length_m)
                    && positive(rod.radius_m)
                    && positive(rod.mass_kg)
                    && finite(&rod.mount_m))
                    || Vector3::from(rod.direction).norm() < 1e-9
                {
                    return Err(self.invalid("rod", "expected length_m, radius_m, mass_kg > 0, a finite mount_m and a non-zero direction"));
                }
                match (rod.end.as_str(), hand) {
                    ("hand", None) => {
                        return Err(
                            self.invalid("hand", "a rod that ends in a hand needs a [hand] table")
                        );
                    }
                    ("hand", Some(h)) => {
                        if !(positive(h.stiffness_npm)
                            && h.damping_nspm >= 0.0
                            && (0.0..=1.0).contains(&h.load_share))
                        {
                            return Err(self.invalid("hand", "expected stiffness_npm > 0, damping_nspm ≥ 0 and 0 ≤ load_share ≤ 1"));
                        }
                        self.validate_hand_path(&h.path)?;
                    }
                    (other, _) => {
                        let Some(j) = self.robot_index(other) else {
                            return Err(self.invalid(
                                "rod.end",
                                format!("'{other}' is neither \"hand\" nor a robot's name"),
                            ));
                        };
                        if self.robots[j].name == rod.robot {
                            return Err(
                                self.invalid("rod.end", "the rod cannot join a robot to itself")
                            );
                        }
                        if rod.end_mount_m.is_none() {
                            return Err(self.invalid(
                                "rod.end_mount_m",
                                "a rod that ends on a robot needs end_mount_m",
                            ));
                        }
                        if hand.is_some() {
                            return Err(
                                self.invalid("hand", "the rod ends on a robot: remove [hand]")
                            );
                        }
                    }
                }
            }
            (None, Some(_)) => return Err(self.invalid("hand", "a hand needs a [rod] to hold")),
            (None, None) => {}
        }
        for (i, f) in self.forces.iter().enumerate() {
            let key = format!("force[{i}]");
            if f.body != "rod" && self.robot_index(&f.body).is_none() {
                return Err(self.invalid(
                    format!("{key}.body"),
                    format!("'{}' is neither a robot's name nor \"rod\"", f.body),
                ));
            }
            if f.body == "rod" && self.rod.is_none() {
                return Err(self.invalid(format!("{key}.body"), "there is no rod"));
            }
            let ok = match &f.profile {
                ForceProfile::Constant { force_n, start_s, end_s } => {
                    finite(force_n) && start_s.is_finite() && end_s.is_none_or(|e| e >= *start_s)
                }
                ForceProfile::Impulse { impulse_ns, at_s, duration_s, every_s } => {
                    finite(impulse_ns)
                        && at_s.is_finite()
                        && positive(*duration_s)
                        && every_s.is_none_or(|e| e > *duration_s)
                }
                ForceProfile::Push { speed_mps, direction_deg, at_s, duration_s } => {
                    f.body != "rod"
                        && finite(&[*speed_mps, *direction_deg, *at_s])
                        && *speed_mps >= 0.0
                        && positive(*duration_s)
                }
                ForceProfile::Sine { amplitude_n, frequency_hz, phase_rad, start_s } => {
                    finite(amplitude_n)
                        && positive(*frequency_hz)
                        && phase_rad.is_finite()
                        && start_s.is_finite()
                }
                ForceProfile::Circular { magnitude_n, omega_radps, vertical_n, start_s } => {
                    finite(&[*magnitude_n, *omega_radps, *vertical_n, *start_s])
                }
                ForceProfile::Piecewise { times_s, forces_n } => {
                    !times_s.is_empty()
                        && times_s.len() == forces_n.len()
                        && times_s.windows(2).all(|w| w[1] > w[0])
                        && forces_n.iter().all(|f| finite(f))
                }
            };
            if !ok {
                return Err(self.invalid(
                    key,
                    "out-of-range values: see scenarios/README.md for what each kind needs",
                ));
            }
        }
        if let Some(settle) = self.metrics.settle_s
            && !(settle >= 0.0 && settle < self.duration_s)
        {
            return Err(self.invalid(
                "metrics.settle_s",
                format!("{settle} is out of range: expected 0 ≤ settle_s < duration_s"),
            ));
        }
        if let Some(after) = self.metrics.tracking_after_s
            && !(after >= 0.0 && after < self.duration_s)
        {
            return Err(self.invalid(
                "metrics.tracking_after_s",
                format!("{after} is out of range: expected 0 ≤ tracking_after_s < duration_s"),
            ));
        }
        if let Some(sweep) = &self.sweep {
            sweep.check().map_err(|(key, problem)| self.invalid(key, problem))?;
        }
        let mut parsed = Vec::with_capacity(self.criteria.len());
        for (i, c) in self.criteria.iter().enumerate() {
            parsed.push(
                c.parse::<PassCriterion>()
                    .map_err(|e| self.invalid(format!("criteria[{i}]"), e.to_string()))?,
            );
        }
        self.parsed_criteria = parsed;
        Ok(())
    }

    fn validate_hand_path(&self, path: &HandPath) -> Result<(), ScenarioError> {
        let ok = match path {
            HandPath::Hold => true,
            HandPath::Circle { radius_m, period_s, start_s } => {
                *radius_m > 0.0
                    && radius_m.is_finite()
                    && *period_s > 0.0
                    && period_s.is_finite()
                    && start_s.is_finite()
            }
            HandPath::Waypoints { points } => {
                !points.is_empty()
                    && points[0][0] == 0.0
                    && points.windows(2).all(|w| w[1][0] > w[0][0])
                    && points.iter().all(|p| p.iter().all(|v| v.is_finite()))
            }
        };
        if ok {
            Ok(())
        } else {
            Err(self.invalid("hand.path", "expected radius_m, period_s > 0 (circle) or waypoints [t, dx, dy, dz] with t from 0, increasing"))
        }
    }
}

/// A scenario [`Scenario::validate`] has checked: every value in range, every name resolved,
/// every model loaded and every controller built once. Only `validate` makes one, so what takes
/// it (the runner) never checks again.
#[derive(Debug, Clone)]
pub struct ValidScenario {
    scenario: Scenario,
    world: WorldSpec,
    scripts: Vec<Option<CommandScript>>,
    force_targets: Vec<BodyRef>,
}

impl std::ops::Deref for ValidScenario {
    type Target = Scenario;

    fn deref(&self) -> &Scenario {
        &self.scenario
    }
}

impl ValidScenario {
    /// The world it describes, for a simulator backend.
    pub fn world(&self) -> &WorldSpec {
        &self.world
    }

    /// Robot `robot`'s command script, if it has one.
    pub fn script(&self, robot: usize) -> Option<&CommandScript> {
        self.scripts.get(robot).and_then(Option::as_ref)
    }

    /// The body each `[[force]]` pushes, in their order.
    pub fn force_targets(&self) -> &[BodyRef] {
        &self.force_targets
    }

    /// The scenario, to edit (then [`Scenario::validate`] again).
    pub fn into_scenario(self) -> Scenario {
        self.scenario
    }
}

/// Builds the world a scenario describes: loads its models, checks that each builds its
/// controller, and resolves the rod's robots.
fn world_spec(scenario: &Scenario) -> Result<WorldSpec, ScenarioError> {
    let invalid = |key: String, problem: String| scenario.invalid(key, problem);
    let mut robots = Vec::with_capacity(scenario.robots.len());
    for (i, r) in scenario.robots.iter().enumerate() {
        let model = if r.model == "go2" {
            RobotModel::go2()
        } else {
            RobotModel::from_file(&scenario.resolve(&r.model))
                .map_err(|e| invalid(format!("robot[{i}].model"), e.to_string()))?
        };
        tandem_follower::Quadruped::from_model(&model)
            .map_err(|e| invalid(format!("robot[{i}].model"), e.to_string()))?;
        let joints = controller::resolve_joints(
            r.joints.as_ref().unwrap_or(&JointsSpec::Keyframe("stand".into())),
            &model,
        )
        .map_err(|e| invalid(format!("robot[{i}].joints"), e.to_string()))?;
        controller::build(&r.controller, &model)
            .map_err(|e| invalid(format!("robot[{i}].controller"), e.to_string()))?;
        let initial = Configuration {
            position: Vector3::from(r.position_m),
            orientation: yaw_rotation(r.yaw_rad),
            joints: Vector12::from(joints),
        };
        // A payload of 0 kg is none: a sweep draws masses from 0.
        let payloads = r
            .payloads
            .iter()
            .filter(|p| p.mass_kg > 0.0)
            .map(|p| PayloadSpec {
                mass: p.mass_kg,
                position: Vector3::from(p.position_m),
                half_extents: Vector3::from(p.half_extents_m),
            })
            .collect();
        robots.push(RobotSpec { name: r.name.clone(), model: Arc::new(model), initial, payloads });
    }
    let robot_index = |key: &str, name: &str| {
        scenario.robot_index(name).ok_or_else(|| invalid(key.into(), format!("no robot '{name}'")))
    };
    let rod = match scenario.rod.as_ref() {
        None => None,
        Some(rod) => Some(RodSpec {
            robot: robot_index("rod.robot", &rod.robot)?,
            mount: Vector3::from(rod.mount_m),
            direction: Vector3::from(rod.direction),
            length: rod.length_m,
            radius: rod.radius_m,
            mass: rod.mass_kg,
            end: match rod.end_kind() {
                RodHolder::Hand => sim::RodEnd::Hand,
                RodHolder::Robot(name) => sim::RodEnd::Robot {
                    robot: robot_index("rod.end", name)?,
                    mount: Vector3::from(rod.end_mount_m.ok_or_else(|| {
                        invalid("rod.end_mount_m".into(), "a rod to a robot needs it".into())
                    })?),
                },
            },
        }),
    };
    Ok(WorldSpec {
        dt: scenario.physics.dt_s,
        solver_iterations: scenario.physics.solver_iterations,
        friction: scenario.physics.friction,
        gravity: scenario.physics.gravity_mps2,
        robots,
        boxes: scenario
            .boxes
            .iter()
            .map(|b| sim::BoxSpec {
                position: Vector3::from(b.position_m),
                yaw: b.yaw_rad,
                half_extents: Vector3::from(b.half_extents_m),
            })
            .collect(),
        rod,
    })
}
