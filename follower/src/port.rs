//! The follower's two ports (docs/conventions.md, Ports): what the robot reports and what the
//! leader asks, and the [`Controller`] interface every robot controller offers behind them. The
//! simulator, a simulated robot over Zenoh and the Go2 adapter all fill the same [`Sensors`].

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use tandem_shared::command::{JointCommand, VelocityCommand};

/// The joint encoders and motor torque readings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointReadings {
    /// Joint angles [rad], in tandem's joint order.
    pub position: [f64; 12],
    /// Joint rates [rad/s].
    pub velocity: [f64; 12],
    /// Motor torques [N·m].
    pub torque: [f64; 12],
}

/// One IMU sample, in the IMU's own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuReading {
    /// IMU frame to world (the IMU's attitude filter; its yaw drifts on hardware).
    pub orientation: UnitQuaternion<f64>,
    /// Angular velocity in the IMU frame [rad/s].
    pub angular_velocity: Vector3<f64>,
    /// Specific force (acceleration minus gravity) in the IMU frame [m/s²]: +g along z at rest.
    pub specific_force: Vector3<f64>,
}

impl Default for ImuReading {
    /// Level and at rest under standard gravity.
    fn default() -> Self {
        Self {
            orientation: UnitQuaternion::identity(),
            angular_velocity: Vector3::zeros(),
            specific_force: Vector3::new(0.0, 0.0, 9.81),
        }
    }
}

/// Everything the robot port reports at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sensors {
    /// Time of the readings on the robot's clock [s].
    pub time_s: f64,
    /// Joint encoders and torques.
    pub joints: JointReadings,
    /// The IMU.
    pub imu: ImuReading,
    /// The foot force sensors, FL, FR, RL, RR: a Go2's report uncalibrated counts, simulated
    /// ones nothing (0); the controller judges contact from the joints, not from these.
    pub foot_force: [f64; 4],
    /// Each motor's temperature [°C] (0 where the robot does not report it), watched by the
    /// hardware adapter.
    pub motor_temperature_c: [f64; 12],
}

impl Sensors {
    /// The first reading that is not finite, named (`None` when all are finite).
    pub fn non_finite(&self) -> Option<&'static str> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let q = &self.imu.orientation;
        if !self.time_s.is_finite() {
            Some("time")
        } else if !finite(&self.joints.position) {
            Some("joint positions")
        } else if !finite(&self.joints.velocity) {
            Some("joint velocities")
        } else if !finite(&self.joints.torque) {
            Some("joint torques")
        } else if !finite(q.coords.as_slice()) {
            Some("IMU orientation")
        } else if !finite(self.imu.angular_velocity.as_slice()) {
            Some("IMU angular velocity")
        } else if !finite(self.imu.specific_force.as_slice()) {
            Some("IMU specific force")
        } else {
            None
        }
    }
}

/// What the leader port reports: the latest command and how old it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderInput {
    /// The leader's velocity command in the follower's base frame.
    pub command: VelocityCommand,
    /// Seconds since the command arrived (0 in-process; infinite when none has).
    pub age_s: f64,
}

impl LeaderInput {
    /// A fresh command.
    pub fn fresh(command: VelocityCommand) -> Self {
        Self { command, age_s: 0.0 }
    }

    /// No leader: stand still.
    pub const NONE: Self = Self { command: VelocityCommand::STOP, age_s: f64::INFINITY };
}

/// What a controller reports about itself after a tick, for logs, plots and metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    /// The estimated external force on the base (G) [N].
    pub base_force: Vector3<f64>,
    /// The base height it aims for [m].
    pub target_height_m: f64,
    /// The gait period in force [s].
    pub gait_period_s: f64,
    /// The stability margin (TAPS) [m].
    pub stability_margin_m: f64,
    /// Distance to the nearest obstacle the CBF sees (infinite when none) [m].
    pub obstacle_distance_m: f64,
    /// The horizontal direction from the base to that obstacle (G, unit; zero when none).
    pub obstacle_direction: Vector2<f64>,
    /// The CBF's margin H, the paper's barrier value (infinite when no obstacle) [m].
    pub barrier_h_m: f64,
    /// The estimated trunk velocity (G) [m/s].
    pub velocity: Vector3<f64>,
    /// In a controlled stop: a force beyond what the feet can resist has set the leader aside.
    pub controlled_stop: bool,
    /// The controller's counters so far.
    pub counters: TickCounters,
}

/// What the follower's stages count, summed since it started: the part of its tick report
/// that telemetry, `tandem_msgs/FollowerStatus` and `summary.json` carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct TickCounters {
    /// Ticks run.
    pub ticks: u64,
    /// Ticks that ended in the damping fallback (a bad reading, a fall, no answer).
    pub fallbacks: u64,
    /// MPC problems made (solved in lock-step, or posted to the MPC thread).
    pub mpc_solves: u64,
    /// MPC solves that failed (the last good plan stayed).
    pub mpc_failures: u64,
    /// MPC problems dropped because the MPC thread was taking the last one at that instant.
    pub mpc_posts_dropped: u64,
    /// Reactive QP solves that did not converge within the iteration cap.
    pub qp_unconverged: u64,
    /// Controlled stops entered (a force beyond what the feet can resist).
    pub overloads: u64,
}

impl TickCounters {
    /// The sum of two runs' counts (a controller rebuilt after a robot clock reset goes on
    /// counting where the old one stopped).
    pub fn plus(&self, other: &TickCounters) -> TickCounters {
        TickCounters {
            ticks: self.ticks + other.ticks,
            fallbacks: self.fallbacks + other.fallbacks,
            mpc_solves: self.mpc_solves + other.mpc_solves,
            mpc_failures: self.mpc_failures + other.mpc_failures,
            mpc_posts_dropped: self.mpc_posts_dropped + other.mpc_posts_dropped,
            qp_unconverged: self.qp_unconverged + other.qp_unconverged,
            overloads: self.overloads + other.overloads,
        }
    }
}

impl Telemetry {
    /// Nothing known yet (a controller in another process before its first report): no force,
    /// no target height, period or margin, no obstacle, standing still.
    pub fn unknown() -> Self {
        Self {
            base_force: Vector3::zeros(),
            target_height_m: f64::NAN,
            gait_period_s: f64::NAN,
            stability_margin_m: f64::NAN,
            obstacle_distance_m: f64::INFINITY,
            obstacle_direction: Vector2::zeros(),
            barrier_h_m: f64::INFINITY,
            velocity: Vector3::zeros(),
            controlled_stop: false,
            counters: TickCounters::default(),
        }
    }
}

/// A controller behind the robot port: reads sensors and the leader, writes joint commands.
pub trait Controller {
    /// Ticks per second.
    fn rate_hz(&self) -> f64;
    /// One tick: reads `sensors` and `leader`, writes `command`, which must be finite.
    fn tick(&mut self, sensors: &Sensors, leader: &LeaderInput, command: &mut JointCommand);
    /// A LiDAR cloud in the LiDAR's frame, taken at `time_s` (ignored by default).
    fn lidar(&mut self, _time_s: f64, _points: &[[f32; 3]]) {}
    /// The controller's own state after its last tick (none by default).
    fn telemetry(&self) -> Option<Telemetry> {
        None
    }
    /// Whether the controller has taken the robot over: a Go2's follower first releases the
    /// vendor controller and stands the robot up (true by default).
    fn ready(&self) -> bool {
        true
    }
    /// Why the controller can no longer control (a controller in another process that stopped
    /// answering, say); `None` while it can.
    fn failure(&self) -> Option<ControllerFailure> {
        None
    }
}

/// Why a controller can no longer control.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerFailure {
    /// A controller in another process did not answer a sensor set in time.
    #[error(
        "no joint command answered the sensors of t = {time_s:.3} s in time (is tandem-follower running and connected?)"
    )]
    NoAnswer {
        /// The sensors' stamp [s].
        time_s: f64,
    },
    /// The link its commands came over ended.
    #[error("the command subscription ended")]
    LinkEnded,
    /// The sensors could not be sent; the transport's message.
    #[error("cannot send the sensors: {0}")]
    Send(String),
    /// It answered with a joint command that is not finite.
    #[error("a non-finite joint command")]
    NonFiniteCommand,
}
