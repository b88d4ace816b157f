//! Compliance (paper Sections II-D to II-F): the [`admittance`] law and its overload guard, the
//! [`cbf`] collision-avoidance filter (the nearest LiDAR point ahead, the 1-D leader-follower
//! barrier and its closed-form QP) and the acceleration-limited [`base_planner`].

pub mod admittance;
pub mod base_planner;
pub mod cbf;
pub mod self_shape;

use crate::compliance::admittance::{AdmittanceLaw, OverloadGuard};
use crate::compliance::base_planner::{BasePlanner, BaseReference, PlannerInput};
use crate::compliance::cbf::{Cbf, CbfOutput, CloudStats, InvalidCbfParam, Segment};
use crate::compliance::self_shape::SelfShape;
use crate::config::{ConfigError, FollowerConfig};
use crate::estimation::BaseEstimate;
use crate::estimation::filters::{Butterworth2, CutoffError};
use crate::model::RobotModel;
use crate::port::LeaderInput;
use crate::{Quadruped, Vector12};
use nalgebra::{Isometry3, Rotation2, Vector2};
use tandem_shared::command::VelocityCommand;

/// Low-pass on the total normal force that sets |F|max for the controlled stop: the wrench's
/// default cutoff, so both sides of |F̂| > |F|max are smoothed alike [Hz].
pub const OVERLOAD_NORMAL_CUTOFF_HZ: f64 = 3.0;

/// The compliance stage's output: where the base should be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComplianceOutput {
    /// The planner's reference r_d, ṙ_d, yaw.
    pub reference: BaseReference,
    /// The admittance acceleration K_f F̂_b (heading frame) [m/s²].
    pub admittance_acceleration: Vector2<f64>,
    /// In the controlled stop (see [`OverloadGuard`]).
    pub overloaded: bool,
    /// The CBF's evaluation this tick.
    pub barrier: CbfOutput,
}

impl ComplianceOutput {
    /// The distance to the obstacle the CBF sees, infinite when none [m].
    pub fn obstacle_distance_m(&self) -> f64 {
        if self.barrier.obstacle { self.barrier.distance_m } else { f64::INFINITY }
    }
}

/// Why a compliance stage could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ComplianceError {
    /// A parameter is out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A CBF parameter is out of range.
    #[error(transparent)]
    Cbf(#[from] InvalidCbfParam),
    /// The normal-force filter's cutoff is not usable.
    #[error("filters: {0}")]
    Filter(#[from] CutoffError),
}

/// The compliance stage (paper Sections II-D to II-F): the overload guard, the admittance law
/// K_f F̂_b, the CBF on the whole commanded acceleration, and the acceleration-limited planner
/// that integrates what the CBF lets through into the base reference.
pub struct Compliance {
    admittance: AdmittanceLaw,
    admittance_enabled: bool,
    overload: OverloadGuard,
    normal_filter: Butterworth2<1>,
    cbf: Cbf,
    cbf_enabled: bool,
    lidar_in_base: Isometry3<f64>,
    body: SelfShape,
    /// The joint angles of the last tick, where the body stands when a cloud comes.
    joints: Vector12,
    rod: Option<Segment>,
    planner: BasePlanner,
    command_timeout_s: f64,
    compliant_after_s: f64,
    started: bool,
    overloads: u64,
    cloud: CloudStats,
}

impl Compliance {
    /// The stage for a follower of body `model` configured by `config`, its LiDAR mounted at
    /// `lidar_in_base`.
    pub fn new(
        config: &FollowerConfig,
        model: &RobotModel,
        lidar_in_base: Isometry3<f64>,
    ) -> Result<Self, ComplianceError> {
        let a_max = config.planner.max_acceleration();
        let admittance = &config.admittance;
        Ok(Self {
            admittance: AdmittanceLaw::new(*admittance, a_max, config.ground.friction),
            admittance_enabled: admittance.enabled,
            overload: OverloadGuard::new(admittance),
            normal_filter: Butterworth2::new(OVERLOAD_NORMAL_CUTOFF_HZ, config.control.rate_hz)?,
            cbf: Cbf::new(config.cbf.clone(), a_max.x)?,
            cbf_enabled: config.cbf.enabled,
            lidar_in_base,
            body: SelfShape::new(model, &config.payload, config.cbf.self_margin_m),
            joints: Vector12::zeros(),
            rod: config.cbf.rod(),
            planner: BasePlanner::new(config.planner, Vector2::zeros(), 0.0),
            command_timeout_s: config.control.command_timeout_s,
            compliant_after_s: config.gait.start_after_s,
            started: false,
            overloads: 0,
            cloud: CloudStats::default(),
        })
    }

    /// Controlled stops entered.
    pub fn overloads(&self) -> u64 {
        self.overloads
    }

    /// What the CBF made of the last cloud it took.
    pub fn cloud(&self) -> CloudStats {
        self.cloud
    }

    /// Takes a LiDAR cloud stamped `time_s` (points in the LiDAR frame) with the trunk at
    /// `base_in_world` and the legs where the last tick found them on `model`; with the CBF off
    /// it is ignored. Allocates nothing.
    pub fn observe(
        &mut self,
        model: &Quadruped,
        time_s: f64,
        points: &[[f32; 3]],
        base_in_world: &Isometry3<f64>,
    ) {
        if !self.cbf_enabled {
            return;
        }
        self.body.pose(model, &self.joints);
        if let Some(stats) = self.cbf.observe(
            time_s,
            points,
            &self.lidar_in_base,
            base_in_world,
            &self.body,
            self.rod,
        ) {
            self.cloud = stats;
        }
    }

    /// One tick at robot time `time_s`, `elapsed_s` after the first, `dt` after the last.
    pub fn update(
        &mut self,
        estimate: &BaseEstimate,
        leader: &LeaderInput,
        time_s: f64,
        elapsed_s: f64,
        dt: f64,
    ) -> ComplianceOutput {
        let wrench = &estimate.wrench;
        self.joints = Vector12::from(estimate.joint_position);
        // |F|max = μ N from the estimated normal forces, for K_f and the guard; beyond it for
        // long, a controlled stop (once compliant: before, the robot is still landing). F̂ is
        // low-passed, so N is low-passed alike: the raw sum jumps by half at every touchdown,
        // which would make K_f jump and reset the guard's count.
        let mut smooth_normal = [estimate.total_normal_n];
        self.normal_filter.filter(&[estimate.total_normal_n], &mut smooth_normal);
        let max_force = self.admittance.max_force(smooth_normal[0]);
        let compliant = elapsed_s >= self.compliant_after_s;
        let was_overloaded = self.overload.stopped();
        let overloaded =
            compliant && self.overload.update(wrench.base_force.xy().norm(), max_force, dt);
        self.overloads += u64::from(overloaded && !was_overloaded);

        // The leader's command, or a stop when it is stale or the robot is overloaded.
        let command = if !overloaded
            && leader.age_s <= self.command_timeout_s
            && leader.command.is_finite()
        {
            leader.command
        } else {
            VelocityCommand::STOP
        };
        if !self.started {
            self.started = true;
            self.planner.reset(estimate.com.xy(), Vector2::zeros(), estimate.rpy.z);
        }
        // The admittance term K_f F̂_b (paper Eq. acc_admittance) in the heading frame, once
        // compliant (the landing settled), and not in the controlled stop.
        let heading = Rotation2::new(self.planner.reference().yaw);
        let admittance = if self.admittance_enabled && compliant && !overloaded {
            self.admittance
                .acceleration(&(heading.inverse() * wrench.base_force.xy()), smooth_normal[0])
        } else {
            Vector2::zeros()
        };
        // The CBF filters the whole commanded acceleration (tracking + admittance) in G; the
        // planner integrates what it lets through.
        let nominal =
            self.planner.tracking_acceleration(&Vector2::new(command.vx, command.vy)) + admittance;
        let barrier = self.cbf.filter(
            time_s,
            estimate.state.position.xy(),
            estimate.state.velocity.xy(),
            heading * nominal,
        );
        let acceleration = if self.cbf_enabled && barrier.acceleration.iter().all(|a| a.is_finite())
        {
            heading.inverse() * barrier.acceleration
        } else {
            nominal
        };
        let reference = *self.planner.step(
            &PlannerInput {
                acceleration,
                yaw_rate_command: command.yaw_rate,
                estimated_velocity: estimate.com_velocity.xy(),
            },
            dt,
        );
        ComplianceOutput { reference, admittance_acceleration: admittance, overloaded, barrier }
    }
}
