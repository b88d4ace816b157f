//! The follower's control tick: four stages in the data-flow order of docs/conventions.md,
//! The control tick, each a struct in the module that owns its equations.
//!
//! Each tick, at [`crate::config::ControlParams::rate_hz`], after the sensors are checked (a
//! non-finite reading gives the damping fallback) and the gait scheduler's clock advanced:
//! 1. [`BaseEstimation`]: joint filters, the base's orientation and rates from the IMU, the
//!    wrench estimator's foot forces and base wrench, contact detection and the Kalman filter
//!    ([`crate::estimation`]) give a [`BaseEstimate`];
//! 2. [`Compliance`]: the overload guard, the admittance law, the CBF and the acceleration-limited
//!    planner ([`crate::compliance`]) turn the leader's command and the estimated force into a
//!    base reference;
//! 3. [`GaitPlanning`]: TAPS, the footstep rule, swing targets and ConvexMPC's problems and
//!    plans give each leg its task. Every `mpc.period_s` of the robot's clock a problem goes to
//!    the [`MpcRunner`]: in lock-step it is solved inside the tick and its plan takes effect
//!    `mpc.delay_s` later (a simulated run is then deterministic and as slow as the machine
//!    needs); on its own thread its plan is taken up when it arrives, as on the robot. A failed
//!    solve keeps the last good plan;
//! 4. [`WholeBody`]: the feedback wrench τ_b, the reactive QP under exact friction cones and
//!    leg control give the joint command, every torque guarded.
//!
//! A stage that cannot go on returns a [`TickFault`] and the tick damps. Every stage's
//! counters and the latest estimates are gathered in one [`TickReport`].
//!
//! The horizontal reference is the centre of mass (the MPC's point, as in the paper); the height
//! reference is the trunk origin's nominal height. After start-up a tick allocates nothing
//! outside the MPC solve.

use crate::Quadruped;
use crate::compliance::cbf::{CbfOutput, CloudStats};
use crate::compliance::{Compliance, ComplianceError, ComplianceOutput};
use crate::config::FollowerConfig;
use crate::estimation::{BaseEstimate, BaseEstimation, TickFault};
use crate::locomotion::gait_planning::{GaitPlanning, LegPlan};
use crate::locomotion::leg_control;
use crate::locomotion::mpc::{MpcRunner, MpcSettings};
use crate::locomotion::taps::TapsState;
use crate::locomotion::whole_body::WholeBody;
use crate::model::RobotModel;
use crate::port::{Controller, LeaderInput, Sensors, Telemetry, TickCounters};
use nalgebra::{Isometry3, Vector2, Vector3};
use tandem_shared::command::JointCommand;
use tandem_shared::robot::LEG_COUNT;

/// Why a follower could not be built.
#[derive(Debug, thiserror::Error)]
pub enum FollowerError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The MPC could not be set up.
    #[error("mpc: {0}")]
    Mpc(#[from] crate::locomotion::mpc::MpcSetupError),
    /// A filter cutoff is not usable.
    #[error("filters: {0}")]
    Filter(#[from] crate::estimation::filters::CutoffError),
    /// The compliance stage could not be set up.
    #[error(transparent)]
    Compliance(#[from] ComplianceError),
}

/// The follower's one report: every stage's counters and what the last tick found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickReport {
    /// The stages' counters.
    pub counters: TickCounters,
    /// Why the last tick damped; `None` when it made its command.
    pub fault: Option<TickFault>,
    /// Estimated trunk-origin position (G).
    pub position: Vector3<f64>,
    /// Estimated trunk-origin velocity (G).
    pub velocity: Vector3<f64>,
    /// Desired COM velocity of the planner (x, y in G).
    pub reference_velocity: Vector2<f64>,
    /// Which legs are controlled as stance legs.
    pub stance: [bool; LEG_COUNT],
    /// The contact detector's probabilities.
    pub contact_probability: [f64; LEG_COUNT],
    /// The foot forces of the wrench estimator (G).
    pub foot_forces: [Vector3<f64>; LEG_COUNT],
    /// The estimated external force on the base, less the bias and filtered (G) [N].
    pub base_force: Vector3<f64>,
    /// TAPS: margin, gait period and base height.
    pub taps: TapsState,
    /// The admittance acceleration K_f F̂_b (heading frame) [m/s²].
    pub compliance_acceleration: Vector2<f64>,
    /// In the controlled stop: the estimated force has been beyond |F|max; the leader's
    /// command and the admittance are set aside.
    pub overloaded: bool,
    /// Distance to the obstacle the CBF sees (infinite when none) [m].
    pub obstacle_distance_m: f64,
    /// The CBF's last evaluation.
    pub cbf: CbfOutput,
    /// What the CBF made of the last cloud it took.
    pub cloud: CloudStats,
    /// The estimated trunk pose in G.
    pub pose: Isometry3<f64>,
}

impl TickReport {
    fn new(taps: TapsState) -> Self {
        Self {
            counters: TickCounters::default(),
            fault: None,
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            reference_velocity: Vector2::zeros(),
            stance: [true; LEG_COUNT],
            contact_probability: [0.0; LEG_COUNT],
            foot_forces: [Vector3::zeros(); LEG_COUNT],
            base_force: Vector3::zeros(),
            taps,
            compliance_acceleration: Vector2::zeros(),
            overloaded: false,
            obstacle_distance_m: f64::INFINITY,
            cbf: CbfOutput::default(),
            cloud: CloudStats::default(),
            pose: Isometry3::identity(),
        }
    }

    fn record(&mut self, estimate: &BaseEstimate, base: &ComplianceOutput, legs: &LegPlan) {
        self.position = estimate.state.position;
        self.velocity = estimate.state.velocity;
        self.reference_velocity = base.reference.velocity;
        self.stance = estimate.stance;
        self.contact_probability = estimate.contact.probability;
        self.foot_forces = estimate.wrench.feet;
        self.base_force = estimate.wrench.base_force;
        self.taps = legs.taps;
        self.compliance_acceleration = base.admittance_acceleration;
        self.overloaded = base.overloaded;
        self.obstacle_distance_m = base.obstacle_distance_m();
        self.cbf = base.barrier;
        self.pose = Isometry3::from_parts(estimate.state.position.into(), estimate.orientation);
    }
}

/// The tick's stages, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// [`BaseEstimation`] (with the gait scheduler's clock before it).
    Estimation,
    /// [`Compliance`].
    Compliance,
    /// [`GaitPlanning`].
    Gait,
    /// [`WholeBody`].
    WholeBody,
}

impl Stage {
    /// The four, in the tick's order.
    pub const ALL: [Stage; 4] =
        [Stage::Estimation, Stage::Compliance, Stage::Gait, Stage::WholeBody];

    /// Its name in the bench's output.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Estimation => "estimation",
            Stage::Compliance => "compliance",
            Stage::Gait => "gait",
            Stage::WholeBody => "whole body",
        }
    }
}

/// Told as each stage of a tick ends ([`Follower::tick_observed`]): the `follower_tick` bench
/// times the stages with it. `()` observes nothing.
pub trait StageObserver {
    /// `stage` has just ended.
    fn stage_done(&mut self, stage: Stage);
}

impl StageObserver for () {
    fn stage_done(&mut self, _stage: Stage) {}
}

/// The follower's controller.
pub struct Follower {
    config: FollowerConfig,
    model: Quadruped,
    dt: f64,
    estimation: BaseEstimation,
    compliance: Compliance,
    gait: GaitPlanning,
    mpc: Box<dyn MpcRunner>,
    whole_body: WholeBody,
    start_s: Option<f64>,
    report: TickReport,
}

impl std::fmt::Debug for Follower {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Follower").field("report", &self.report).finish_non_exhaustive()
    }
}

impl Follower {
    /// A follower for the robot described by `model` (its IMU site must exist).
    pub fn new(config: FollowerConfig, model: &RobotModel) -> Result<Self, FollowerError> {
        config.validate()?;
        let mut quadruped = Quadruped::from_model(model).map_err(|e| {
            crate::config::ConfigError::Invalid { key: "model", problem: e.to_string() }
        })?;
        // A declared payload is part of the trunk: the dynamics, the estimator and the MPC's
        // mass carry it, so it is not read as an external force.
        if config.payload.mass_kg > 0.0 {
            quadruped.base_inertia += config.payload.inertia();
        }
        let site = |name: &str| {
            model
                .site(name)
                .map(|(_, s)| Isometry3::from_parts(s.position.into(), s.orientation))
                .unwrap_or_else(Isometry3::identity)
        };
        let settings = MpcSettings::new(&config, &quadruped);
        let gait = GaitPlanning::new(&config, &quadruped);
        Ok(Self {
            dt: 1.0 / config.control.rate_hz,
            estimation: BaseEstimation::new(&config, site("imu"))?,
            compliance: Compliance::new(
                &config,
                model,
                config.cbf.lidar_mount().unwrap_or_else(|| site("lidar")),
            )?,
            report: TickReport::new(*gait.taps()),
            gait,
            mpc: crate::mpc_worker::runner(settings.clone(), &config.mpc)?,
            whole_body: WholeBody::new(&config, &settings),
            start_s: None,
            model: quadruped,
            config,
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &FollowerConfig {
        &self.config
    }

    /// What [`Controller::telemetry`] reports, which a follower always has.
    pub fn telemetry_now(&self) -> Telemetry {
        let r = &self.report;
        Telemetry {
            base_force: r.base_force,
            target_height_m: r.taps.height_m,
            gait_period_s: self.gait.period_s(),
            stability_margin_m: r.taps.margin_m,
            obstacle_distance_m: r.obstacle_distance_m,
            obstacle_direction: if r.cbf.obstacle { r.cbf.direction } else { Vector2::zeros() },
            barrier_h_m: if r.cbf.obstacle { r.cbf.h } else { f64::INFINITY },
            velocity: r.velocity,
            controlled_stop: r.overloaded,
            counters: r.counters,
        }
    }

    /// The counters and the latest estimates.
    pub fn report(&self) -> &TickReport {
        &self.report
    }

    /// One control tick (module doc). Never writes a non-finite command.
    pub fn tick(&mut self, sensors: &Sensors, leader: &LeaderInput, command: &mut JointCommand) {
        self.tick_observed(sensors, leader, command, &mut ());
    }

    /// [`Follower::tick`], telling `observer` as each stage ends.
    pub fn tick_observed(
        &mut self,
        sensors: &Sensors,
        leader: &LeaderInput,
        command: &mut JointCommand,
        observer: &mut impl StageObserver,
    ) {
        let outcome = match sensors.non_finite() {
            Some(_) => Err(TickFault::NonFiniteSensors),
            None => self.run_stages(sensors, leader, command, observer),
        };
        let fault = match outcome {
            Ok(()) if !command.is_finite() => Some(TickFault::NonFiniteCommand),
            Ok(()) => None,
            Err(fault) => Some(fault),
        };
        let counters = &mut self.report.counters;
        counters.ticks += 1;
        counters.fallbacks += u64::from(fault.is_some());
        counters.mpc_solves = self.gait.mpc_solves();
        counters.mpc_failures = self.mpc.failures();
        counters.mpc_posts_dropped = self.mpc.dropped_posts();
        counters.qp_unconverged = self.whole_body.qp_unconverged();
        counters.overloads = self.compliance.overloads();
        self.report.fault = fault;
        if fault.is_some() {
            *command = leg_control::damping(self.config.control.fallback_damping);
        }
    }

    /// The four stages; a fault leaves `command` for the caller to replace.
    fn run_stages(
        &mut self,
        sensors: &Sensors,
        leader: &LeaderInput,
        command: &mut JointCommand,
        observer: &mut impl StageObserver,
    ) -> Result<(), TickFault> {
        let (t, dt) = (sensors.time_s, self.dt);
        let elapsed = t - *self.start_s.get_or_insert(t);
        let schedule = self.gait.schedule(elapsed, dt);
        let estimate = self.estimation.update(&self.model, sensors, &schedule, dt)?;
        observer.stage_done(Stage::Estimation);
        let base = self.compliance.update(estimate, leader, t, elapsed, dt);
        observer.stage_done(Stage::Compliance);
        let legs =
            self.gait.plan(estimate, &schedule, &base.reference, elapsed, dt, &mut *self.mpc);
        observer.stage_done(Stage::Gait);
        self.whole_body.command(&self.model, estimate, &base.reference, &legs, command)?;
        observer.stage_done(Stage::WholeBody);
        self.report.record(estimate, &base, &legs);
        Ok(())
    }
}

impl Controller for Follower {
    fn rate_hz(&self) -> f64 {
        self.config.control.rate_hz
    }

    fn tick(&mut self, sensors: &Sensors, leader: &LeaderInput, command: &mut JointCommand) {
        Follower::tick(self, sensors, leader, command);
    }

    fn lidar(&mut self, time_s: f64, points: &[[f32; 3]]) {
        if self.report.counters.ticks > 0 {
            let pose = self.report.pose;
            self.compliance.observe(&self.model, time_s, points, &pose);
            self.report.cloud = self.compliance.cloud();
        }
    }

    fn telemetry(&self) -> Option<Telemetry> {
        Some(self.telemetry_now())
    }
}
