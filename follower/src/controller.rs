//! The follower's control tick: the locomotion stack in the data-flow order of
//! docs/conventions.md, The control tick, composed.
//!
//! Each tick, at [`crate::config::ControlConfig::rate_hz`]:
//! 1. sensors are checked (a non-finite reading gives the damping fallback) and filtered;
//! 2. the base orientation and angular velocity come from the IMU, the foot forces from the
//!    wrench estimator ([`crate::estimation::wrench`], with the inertial term), the contact estimate ŝ from
//!    [`crate::estimation::contact`] and position and velocity from the Kalman filter
//!    ([`crate::estimation::estimator`]), which trusts a foot as much as its contact is detected;
//! 3. the gait scheduler advances; the base planner turns the leader's command into r_d, ṙ_d;
//! 4. every `mpc.period_s` of the robot's clock a ConvexMPC problem is made: with `mpc.thread`
//!    off it is solved in lock-step inside the tick and its plan takes effect `mpc.delay_s`
//!    later (a simulated run is then deterministic and as slow as the machine needs); with it
//!    on it is posted to the [`MpcWorker`] thread and its plan is taken up when it arrives, as on
//!    the robot. A failed solve keeps the last good plan and, with `mpc.dump_failures_to` set,
//!    is saved for replay;
//! 5. the reactive QP blends the MPC's forces with a feedback wrench on the base, under exact
//!    friction cones;
//! 6. stance legs realise those forces, swing legs follow their trajectories to the footsteps of
//!    the paper's rule, and the guards clamp every torque.
//!
//! The horizontal reference is the centre of mass (the MPC's point, as in the paper); the height
//! reference is the trunk origin's nominal height. After start-up a tick allocates nothing
//! outside the MPC solve.

use crate::compliance::admittance::{
    AdmittanceLaw, AdmittanceParams, OverloadGuard, OverloadParams,
};
use crate::compliance::base_planner::{BasePlanner, BasePlannerParams, PlannerInput};
use crate::compliance::cbf::{Cbf, CbfOutput, CloudStats, Segment};
use crate::config::FollowerConfig;
use crate::estimation::contact::{ContactDetector, LegContactInput};
use crate::estimation::estimator::{EstimatorInput, LegMeasurement, StateEstimator};
use crate::estimation::filters::Butterworth2;
use crate::estimation::wrench::{WrenchEstimator, WrenchSettings};
use crate::locomotion::footstep::{self, FootstepInput, FootstepParams};
use crate::locomotion::gait::{GaitMode, GaitScheduler, LegPhase};
use crate::locomotion::leg_control::{self, LegState, LegTask};
use crate::locomotion::mpc::{ConvexMpc, MpcInput, MpcPlan, MpcSettings, MpcState};
use crate::locomotion::reactive_qp::{
    FrictionCone, Gpgd, GpgdSettings, QpWeights, ReactiveQp, wrench_map,
};
use crate::locomotion::swing::SwingTrajectory;
use crate::locomotion::taps::{self, Nominal, Taps, TapsState};
use crate::model::RobotModel;
use crate::model::kinematics::{FootPoint, OperationalJacobian};
use crate::model::spatial::RigidInertia;
use crate::mpc_worker::{MpcWorker, dump_failure};
use crate::port::{Controller, LeaderInput, Sensors, Telemetry};
use crate::{Configuration, Quadruped, Vector12, Vector18};
use nalgebra::{Isometry3, Rotation2, Rotation3, UnitQuaternion, Vector2, Vector3};
use std::path::PathBuf;
use tandem_shared::command::{JointCommand, VelocityCommand};
use tandem_shared::robot::{LEG_COUNT, Leg};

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
}

/// Counters and the latest internal state, for telemetry and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerStatus {
    /// Ticks run.
    pub ticks: u64,
    /// Ticks that ended in the damping fallback.
    pub fallbacks: u64,
    /// MPC problems made (solved in lock-step, or posted to the MPC thread).
    pub mpc_solves: u64,
    /// MPC solves that failed (the last good plan stayed).
    pub mpc_failures: u64,
    /// Reactive QP solves that did not converge within the iteration cap.
    pub qp_unconverged: u64,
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
    /// The estimated external force on the base, filtered and tared (G) [N].
    pub base_force: Vector3<f64>,
    /// TAPS: margin, gait period and base height.
    pub taps: TapsState,
    /// The admittance acceleration K_f F̂_b (heading frame) [m/s²].
    pub compliance_acceleration: Vector2<f64>,
    /// In the controlled stop: the estimated force has been beyond |F|max (see
    /// [`OverloadGuard`]); the leader's command and the admittance are set aside.
    pub overloaded: bool,
    /// Controlled stops entered.
    pub overloads: u64,
    /// Distance to the obstacle the CBF sees (infinite when none) [m].
    pub obstacle_distance_m: f64,
    /// The CBF's last evaluation.
    pub cbf: CbfOutput,
    /// What the CBF made of the last cloud it took.
    pub cloud: CloudStats,
    /// The estimated trunk pose in G.
    pub pose: Isometry3<f64>,
}

/// Where the MPC's solves happen (`mpc.thread`).
enum MpcRunner {
    /// Inside the tick; the plan waits in `pending` until its simulated delay has passed.
    LockStep { mpc: Box<ConvexMpc>, pending: Option<(f64, f64)>, pending_plan: MpcPlan },
    /// On its own thread.
    Thread(MpcWorker),
}

#[derive(Debug, Clone, Copy)]
struct SwingState {
    liftoff: Option<Vector3<f64>>,
    target: Vector3<f64>,
}

/// Leg joint angles (hip, thigh, calf) whose feet set the footstep rule's hip points [rad].
const NOMINAL_LEG: [f64; 3] = [0.0, 0.9, -1.8];

/// Seconds after start before the tare begins (the robot has landed and settled).
const TARE_SETTLE_S: f64 = 0.2;
/// Low-pass on the total normal force that sets |F|max for the controlled stop: the wrench's
/// default cutoff, so both sides of |F̂| > |F|max are smoothed alike [Hz].
const OVERLOAD_NORMAL_CUTOFF_HZ: f64 = 3.0;

/// The follower's controller.
pub struct Follower {
    config: FollowerConfig,
    model: Quadruped,
    dt: f64,
    imu_in_base: Isometry3<f64>,
    position_filter: Option<Butterworth2<12>>,
    velocity_filter: Option<Butterworth2<12>>,
    torque_filter: Option<Butterworth2<12>>,
    estimator: Option<StateEstimator>,
    contact: ContactDetector,
    gait: GaitScheduler,
    planner: BasePlanner,
    mpc_settings: MpcSettings,
    mpc: MpcRunner,
    dump_dir: Option<PathBuf>,
    mpc_input: MpcInput,
    plan: MpcPlan,
    plan_start_s: f64,
    next_mpc_s: f64,
    qp: Gpgd,
    qp_weights: QpWeights,
    swings: [SwingState; LEG_COUNT],
    wrench: WrenchEstimator,
    admittance: AdmittanceLaw,
    overload: OverloadGuard,
    normal_filter: Butterworth2<1>,
    taps: Taps,
    reach_limited: bool,
    cbf: Cbf,
    lidar_in_base: Isometry3<f64>,
    rod: Option<Segment>,
    nominal_feet: [Vector3<f64>; LEG_COUNT],
    start_s: Option<f64>,
    status: FollowerStatus,
}

impl std::fmt::Debug for Follower {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Follower").field("status", &self.status).finish_non_exhaustive()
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
        let payload = &config.payload;
        if payload.mass_kg > 0.0 {
            let [a, b, c] = payload.half_extents_m;
            let m = payload.mass_kg;
            let inertia = nalgebra::Matrix3::from_diagonal(&Vector3::new(
                m / 3.0 * (b * b + c * c),
                m / 3.0 * (a * a + c * c),
                m / 3.0 * (a * a + b * b),
            ));
            quadruped.base_inertia +=
                RigidInertia::from_com(m, Vector3::from(payload.position_m), inertia);
        }
        let imu_in_base = model
            .site("imu")
            .map(|(_, s)| Isometry3::from_parts(s.position.into(), s.orientation))
            .unwrap_or_else(Isometry3::identity);
        let rate = config.control.rate_hz;
        let filter = |hz: f64| -> Result<Option<Butterworth2<12>>, FollowerError> {
            Ok(if hz > 0.0 { Some(Butterworth2::new(hz, rate)?) } else { None })
        };
        let m = &config.mpc;
        let mut settings = MpcSettings::for_robot(&quadruped);
        settings.horizon = m.horizon;
        settings.dt = m.dt_s;
        settings.state_weights = m.state_weights;
        settings.force_weights = m.force_weights;
        settings.friction = m.friction;
        settings.max_normal_force = m.max_normal_force_n;
        let dump_dir = (!m.dump_failures_to.is_empty()).then(|| PathBuf::from(&m.dump_failures_to));
        let mpc = if m.thread {
            MpcRunner::Thread(MpcWorker::spawn(settings.clone(), dump_dir.clone())?)
        } else {
            MpcRunner::LockStep {
                mpc: Box::new(ConvexMpc::new(settings.clone())?),
                pending: None,
                pending_plan: MpcPlan::empty(m.horizon, m.dt_s),
            }
        };
        let p = &config.planner;
        let k_b = if p.k_b > 0.0 {
            p.k_b
        } else {
            BasePlannerParams::paper_k_b(p.max_acceleration_mps2[0], p.max_velocity_mps[0])
        };
        let planner = BasePlanner::new(
            BasePlannerParams {
                max_acceleration: Vector2::from(p.max_acceleration_mps2),
                max_velocity: Vector2::from(p.max_velocity_mps),
                k_b,
                velocity_band: p.velocity_band_mps,
                max_yaw_acceleration: p.max_yaw_acceleration_radps2,
                max_yaw_rate: p.max_yaw_rate_radps,
            },
            Vector2::zeros(),
            0.0,
        );
        let contact = ContactDetector::new(config.contact);
        let q = &config.qp;
        let taps_nominal =
            Nominal { period_s: config.gait.period_s, height_m: config.control.body_height_m };
        let horizon = m.horizon;
        Ok(Self {
            dt: 1.0 / rate,
            imu_in_base,
            position_filter: filter(config.filters.joint_position_hz)?,
            velocity_filter: filter(config.filters.joint_velocity_hz)?,
            torque_filter: filter(config.filters.joint_torque_hz)?,
            estimator: None,
            contact,
            gait: GaitScheduler::new(config.gait.period_s, config.gait.stance_fraction),
            planner,
            mpc_input: MpcInput::hold(
                horizon,
                MpcState::at_rest(Vector3::zeros(), 0.0),
                [Vector3::zeros(); LEG_COUNT],
            ),
            plan: MpcPlan::empty(horizon, m.dt_s),
            plan_start_s: 0.0,
            next_mpc_s: 0.0,
            mpc_settings: settings,
            mpc,
            dump_dir,
            qp: Gpgd::new(GpgdSettings {
                max_iterations: q.max_iterations,
                tolerance: q.tolerance,
                ..GpgdSettings::default()
            }),
            qp_weights: QpWeights::diagonal(q.wrench_weights, q.force_weight, q.mpc_weight),
            swings: [SwingState { liftoff: None, target: Vector3::zeros() }; LEG_COUNT],
            wrench: WrenchEstimator::new(
                WrenchSettings {
                    inertial_terms: config.wrench.inertial_terms,
                    cutoff_hz: config.wrench.cutoff_hz,
                },
                rate,
            )?,
            admittance: AdmittanceLaw {
                params: AdmittanceParams {
                    max_acceleration: Vector2::from(config.planner.max_acceleration_mps2),
                    friction: config.admittance.friction,
                    dead_band_n: config.admittance.dead_band_n,
                    min_max_force_n: config.admittance.min_max_force_n,
                },
            },
            overload: OverloadGuard::new(OverloadParams {
                after_s: config.admittance.overload_after_s,
                release_s: config.admittance.overload_release_s,
            }),
            normal_filter: Butterworth2::new(OVERLOAD_NORMAL_CUTOFF_HZ, rate)?,
            taps: Taps::new(config.taps, taps_nominal),
            reach_limited: false,
            cbf: Cbf::new(config.cbf_params(config.planner.max_acceleration_mps2[0]))
                .map_err(|problem| crate::config::ConfigError::Invalid { key: "cbf", problem })?,
            lidar_in_base: model
                .site("lidar")
                .map(|(_, s)| Isometry3::from_parts(s.position.into(), s.orientation))
                .unwrap_or_else(Isometry3::identity),
            rod: match config.cbf.rod_m.as_slice() {
                [start, end] => Some(Segment { start: (*start).into(), end: (*end).into() }),
                _ => None,
            },
            nominal_feet: Leg::ALL.map(|leg| {
                let foot = quadruped.foot_position(leg, &Vector3::from(NOMINAL_LEG));
                Vector3::new(foot.x, foot.y, 0.0)
            }),
            start_s: None,
            status: FollowerStatus {
                ticks: 0,
                fallbacks: 0,
                mpc_solves: 0,
                mpc_failures: 0,
                qp_unconverged: 0,
                position: Vector3::zeros(),
                velocity: Vector3::zeros(),
                reference_velocity: Vector2::zeros(),
                stance: [true; LEG_COUNT],
                contact_probability: [0.0; LEG_COUNT],
                foot_forces: [Vector3::zeros(); LEG_COUNT],
                base_force: Vector3::zeros(),
                taps: *Taps::new(config.taps, taps_nominal).state(),
                compliance_acceleration: Vector2::zeros(),
                overloaded: false,
                overloads: 0,
                obstacle_distance_m: f64::INFINITY,
                cbf: CbfOutput::default(),
                cloud: CloudStats::default(),
                pose: Isometry3::identity(),
            },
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
        let s = &self.status;
        Telemetry {
            base_force: s.base_force,
            target_height_m: s.taps.height_m,
            gait_period_s: self.gait.period_s(),
            stability_margin_m: s.taps.margin_m,
            obstacle_distance_m: s.obstacle_distance_m,
            velocity: s.velocity,
            controlled_stop: s.overloaded,
        }
    }

    /// Counters and the latest estimates.
    pub fn status(&self) -> &FollowerStatus {
        &self.status
    }

    /// One control tick (module doc). Never writes a non-finite command.
    pub fn step(&mut self, sensors: &Sensors, leader: &LeaderInput, command: &mut JointCommand) {
        self.status.ticks += 1;
        if sensors.non_finite().is_some() || !self.control(sensors, leader, command) {
            self.status.fallbacks += 1;
            *command = leg_control::damping(self.config.control.fallback_damping);
            return;
        }
        if !command.is_finite() {
            self.status.fallbacks += 1;
            *command = leg_control::damping(self.config.control.fallback_damping);
        }
    }

    /// The tick proper; false when no valid command could be made.
    fn control(
        &mut self,
        sensors: &Sensors,
        leader: &LeaderInput,
        command: &mut JointCommand,
    ) -> bool {
        let dt = self.dt;
        let t = sensors.time_s;
        let start = *self.start_s.get_or_insert(t);
        let elapsed = t - start;
        let cfg = &self.config;

        // 1. Filtered joint signals.
        let mut q = sensors.joints.position;
        let mut qd = sensors.joints.velocity;
        let mut tau = sensors.joints.torque;
        for (filter, signal) in [
            (&mut self.position_filter, &mut q),
            (&mut self.velocity_filter, &mut qd),
            (&mut self.torque_filter, &mut tau),
        ] {
            if let Some(f) = filter {
                let raw = *signal;
                f.filter(&raw, signal);
            }
        }

        // 2. Orientation and angular velocity of the base from the IMU.
        let site = self.imu_in_base;
        let orientation: UnitQuaternion<f64> = sensors.imu.orientation * site.rotation.inverse();
        let rotation = orientation.to_rotation_matrix().into_inner();
        let omega_b = site.rotation * sensors.imu.angular_velocity;
        let (roll, pitch, yaw_measured) = orientation.euler_angles();
        if roll.abs() > 1.0 || pitch.abs() > 1.0 {
            return false; // fallen: only damping is safe
        }
        // Trunk-origin acceleration: the IMU's specific force less gravity and the centripetal
        // acceleration of the IMU's lever arm (the angular-acceleration term is left out).
        let lever = site.translation.vector;
        let accel_b =
            site.rotation * sensors.imu.specific_force - omega_b.cross(&omega_b.cross(&lever));
        let acceleration = rotation * accel_b - Vector3::new(0.0, 0.0, self.model.gravity);

        let joints = Vector12::from(q);
        let qd_v = Vector12::from(qd);
        let estimator = self.estimator.get_or_insert_with(|| {
            // Start on the ground: the trunk above the mean foot height, at the origin in x, y.
            let config = Configuration { position: Vector3::zeros(), orientation, joints };
            let jac = OperationalJacobian::new(&self.model, &config, FootPoint::Contact);
            let feet_rel = jac.points.map(|p| rotation * p);
            let height = -feet_rel.iter().map(|p| p.z).sum::<f64>() / 4.0;
            let position = Vector3::new(0.0, 0.0, height);
            StateEstimator::new(cfg.estimator, position, feet_rel.map(|p| p + position))
        });
        let previous = *estimator.output();
        let config = Configuration { position: previous.position, orientation, joints };
        let jac = OperationalJacobian::new(&self.model, &config, FootPoint::Contact);
        let centres = OperationalJacobian::new(&self.model, &config, FootPoint::Centre);

        // Foot forces by the wrench estimator, inertial term included.
        let mut nu = Vector18::zeros();
        nu.fixed_rows_mut::<3>(0).copy_from(&(rotation.transpose() * previous.velocity));
        nu.fixed_rows_mut::<3>(3).copy_from(&omega_b);
        nu.fixed_rows_mut::<12>(6).copy_from(&qd_v);
        let mass_matrix = self.model.mass_matrix(&config);
        let bias = self.model.nonlinear_effects(&config, &nu);
        let gravity = self.model.gravity_forces(&config);
        // The torque that reaches the links: the motors' less the joints' passive damping and
        // friction.
        let net_torque: [f64; 12] =
            std::array::from_fn(|j| tau[j] - leg_control::passive_torque(&self.model, j, qd[j]));
        // The tare: a still stand before the gait starts, after the landing has settled.
        let taring = cfg.wrench.tare
            && elapsed >= TARE_SETTLE_S
            && elapsed < cfg.gait.start_after_s
            && self.gait.mode() == GaitMode::Stand;
        let Ok(wrench) = self.wrench.update(
            &jac,
            &mass_matrix,
            &bias,
            &nu,
            &net_torque,
            &rotation,
            &acceleration,
            dt,
            taring,
        ) else {
            return false;
        };
        let wrench = *wrench;
        let foot_forces = wrench.feet;
        // |F|max = μ N from the estimated normal forces; beyond it for long, a controlled stop
        // (once the tare is taken: before it, the wrench still holds the robot's own bias). The
        // guard compares F̂, which is low-passed, with an N low-passed alike: the raw sum jumps
        // by half at every touchdown and would reset the guard's count.
        let total_normal: f64 = foot_forces.iter().map(|f| f.z).sum();
        let mut smooth_normal = [total_normal];
        self.normal_filter.filter(&[total_normal], &mut smooth_normal);
        let max_force = self.admittance.max_force(smooth_normal[0]);
        let compliant = elapsed >= cfg.gait.start_after_s;
        let was_overloaded = self.overload.stopped();
        let overloaded =
            compliant && self.overload.update(wrench.base_force.xy().norm(), max_force, dt);
        self.status.overloads += u64::from(overloaded && !was_overloaded);

        // 3. Gait, contact detection, then the estimator with feet trusted by contact. (The
        // controlled stop keeps stepping: a robot dragged by a force beyond its friction falls
        // if it stops stepping, measured in overload-stop.)
        if compliant && cfg.gait.mode == "trot" {
            self.gait.request(GaitMode::Trot);
        }
        self.gait.step(dt);
        let phases = Leg::ALL.map(|leg| self.gait.leg_phase(leg));
        let contact_inputs: [LegContactInput; LEG_COUNT] = std::array::from_fn(|i| {
            let (scheduled_stance, progress) = match phases[i] {
                // Standing is the middle of an endless stance.
                LegPhase::Stance(_) if self.gait.mode() == GaitMode::Stand => (true, 0.5),
                LegPhase::Stance(c) => (true, c),
                LegPhase::Swing(c) => (false, c),
            };
            LegContactInput {
                scheduled_stance,
                progress,
                foot_height_m: previous.position.z + (rotation * jac.points[i]).z,
                normal_force_n: foot_forces[i].z,
            }
        });
        let detected = *self.contact.update(&contact_inputs);
        let stance: [bool; LEG_COUNT] = std::array::from_fn(|i| match phases[i] {
            LegPhase::Stance(_) => true,
            LegPhase::Swing(_) => detected.early_touchdown[i],
        });
        let legs: [LegMeasurement; LEG_COUNT] = std::array::from_fn(|i| {
            let qd_leg = qd_v.fixed_rows::<3>(3 * i);
            let material = jac.legs[i] * qd_leg;
            LegMeasurement {
                position_in_base: jac.points[i],
                velocity_in_base: material,
                roll_velocity_in_base: centres.legs[i] * qd_leg - material,
                // Trusted while it is a stance leg whose contact is detected: a scheduled-stance
                // foot slips in hard pushes (docs/decisions.md, Estimator contact trust). A
                // fractional trust would inflate a planted foot's noise by
                // (1 − w)·swing_noise_scale, so it is all or nothing.
                trust: if stance[i] && detected.contact[i] { 1.0 } else { 0.0 },
            }
        });
        let Ok(estimate) = estimator.update(&EstimatorInput {
            dt,
            orientation,
            angular_velocity_base: omega_b,
            acceleration_world: acceleration,
            legs,
        }) else {
            return false;
        };
        let estimate = *estimate;
        let omega = rotation * omega_b;
        let com_b = self.model.com_in_base(&joints);
        let com = estimate.position + rotation * com_b;
        let com_velocity = estimate.velocity + omega.cross(&(rotation * com_b));

        // The leader's command, or a stop when it is stale or the robot is overloaded.
        let command_in = if !overloaded
            && leader.age_s <= cfg.control.command_timeout_s
            && leader.command.is_finite()
        {
            leader.command
        } else {
            VelocityCommand::STOP
        };
        if self.status.ticks == 1 {
            self.planner.reset(com.xy(), Vector2::zeros(), yaw_measured);
        }
        // The admittance term K_f F̂_b (paper Eq. acc_admittance) in the heading frame, once the
        // tare is taken, and not in the controlled stop.
        let heading = Rotation2::new(self.planner.reference().yaw);
        let compliance = if cfg.admittance.enabled && compliant && !overloaded {
            self.admittance
                .acceleration(&(heading.inverse() * wrench.base_force.xy()), total_normal)
        } else {
            Vector2::zeros()
        };
        // The CBF filters the whole commanded acceleration (tracking + admittance) in G; the
        // planner gets back what it adds to its own tracking term.
        let velocity_command = Vector2::new(command_in.vx, command_in.vy);
        let tracking = self.planner.tracking_acceleration(&velocity_command);
        let barrier = self.cbf.filter(
            t,
            estimate.position.xy(),
            estimate.velocity.xy(),
            heading * (tracking + compliance),
        );
        let extra = if cfg.cbf.enabled && barrier.acceleration.iter().all(|a| a.is_finite()) {
            heading.inverse() * barrier.acceleration - tracking
        } else {
            compliance
        };
        let reference = *self.planner.step(
            &PlannerInput {
                velocity_command,
                yaw_rate_command: command_in.yaw_rate,
                extra_acceleration: extra,
                estimated_velocity: com_velocity.xy(),
            },
            dt,
        );
        // TAPS and Algorithm 1: the margin of the COM in the polygon of the estimated feet.
        let feet_xy = estimate.feet.map(|f| f.xy());
        let polygon = taps::polygon(&feet_xy, self.gait.stance_fraction());
        let taps = *self.taps.update(taps::margin(&polygon, &com.xy()), self.reach_limited, dt);
        self.gait.set_period(taps.period_s);
        // The measured yaw, unwrapped to lie within half a turn of the reference.
        let tau_turn = std::f64::consts::TAU;
        let yaw = yaw_measured + tau_turn * ((reference.yaw - yaw_measured) / tau_turn).round();
        let body_height = taps.height_m;
        let com_height = body_height + com_b.z;

        // 4. Footsteps and swing targets.
        let (_, swing_duration) = self.gait.durations();
        let mut tasks = [LegTask::Stance(Vector3::zeros()); LEG_COUNT];
        let mut reach_limited = false;
        for leg in Leg::ALL {
            let i = leg.index();
            let swing = &mut self.swings[i];
            let foot_now = contact_point(&jac, &estimate.position, i);
            match (stance[i], phases[i]) {
                (false, LegPhase::Swing(u)) => {
                    let liftoff = *swing.liftoff.get_or_insert(foot_now);
                    let remaining = (1.0 - u) * swing_duration;
                    let yaw_td = reference.yaw + reference.yaw_rate * remaining;
                    // The desired hip position at touchdown: where the COM is now plus the
                    // desired velocity over the rest of the swing (anchoring it on r_d instead
                    // turns a lag behind the reference into footsteps that pull, measured to
                    // destabilise the trot).
                    let base_td = com.xy() + reference.velocity * remaining;
                    // The footstep rule's "hip" is where the foot stands under the leg: the hip
                    // joint plus the thigh's sideways offset (the foot's position at the stand
                    // pose); the hip joint itself sits 9.5 cm further in and makes a narrow,
                    // roll-unstable trot.
                    let hip_b = self.nominal_feet[i];
                    let hip_td = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_td)
                        * Vector3::new(hip_b.x, hip_b.y, 0.0);
                    let hip_velocity = estimate.velocity + omega.cross(&(rotation * hip_b));
                    let step = footstep::plan(
                        &FootstepInput {
                            hip_at_touchdown: Vector3::new(
                                base_td.x + hip_td.x,
                                base_td.y + hip_td.y,
                                body_height,
                            ),
                            hip_velocity: hip_velocity.xy(),
                            base_velocity: com_velocity.xy(),
                            desired_velocity: reference.velocity,
                            stance_fraction: self.gait.stance_fraction(),
                            period_s: self.gait.period_s(),
                            ground_height: 0.0,
                        },
                        &FootstepParams {
                            k_cp: cfg.footstep.k_cp,
                            reach_m: cfg.footstep.reach_m,
                            gravity: self.model.gravity,
                        },
                    );
                    swing.target = step.position;
                    reach_limited |= step.reach_limited;
                    let trajectory = SwingTrajectory {
                        start: liftoff,
                        end: step.position,
                        duration_s: swing_duration,
                        apex_m: cfg.swing.apex_m,
                    };
                    tasks[i] = LegTask::Swing(trajectory.at(u));
                }
                _ => {
                    swing.liftoff = None;
                    swing.target = foot_now;
                }
            }
        }

        self.reach_limited = reach_limited;

        // 5. ConvexMPC in lock-step with the robot clock.
        if elapsed + 1e-9 >= self.next_mpc_s {
            self.next_mpc_s = (self.next_mpc_s + cfg.mpc.period_s).max(elapsed);
            let input = &mut self.mpc_input;
            input.state = MpcState {
                position: com,
                rpy: Vector3::new(roll, pitch, yaw),
                velocity: com_velocity,
                angular_velocity: omega,
            };
            let mpc_dt = cfg.mpc.dt_s;
            for (k, node) in input.reference.iter_mut().enumerate() {
                let s = (k + 1) as f64 * mpc_dt;
                let xy = reference.position + reference.velocity * s;
                *node = MpcState {
                    position: Vector3::new(xy.x, xy.y, com_height),
                    rpy: Vector3::new(0.0, 0.0, reference.yaw + reference.yaw_rate * s),
                    velocity: Vector3::new(reference.velocity.x, reference.velocity.y, 0.0),
                    angular_velocity: Vector3::new(0.0, 0.0, reference.yaw_rate),
                };
            }
            self.gait.predict(mpc_dt, &mut input.contact);
            input.contact[0] = stance;
            for feet in input.feet.iter_mut() {
                for i in 0..LEG_COUNT {
                    feet[i] = self.swings[i].target;
                }
            }
            self.status.mpc_solves += 1;
            match &mut self.mpc {
                MpcRunner::LockStep { mpc, pending, pending_plan } => match mpc.solve(input) {
                    Ok(plan) => {
                        pending_plan.copy_from(plan);
                        *pending = Some((elapsed + cfg.mpc.delay_s, elapsed));
                    }
                    Err(_) => {
                        self.status.mpc_failures += 1;
                        dump_failure(mpc, input, &self.dump_dir, self.status.mpc_failures);
                    }
                },
                MpcRunner::Thread(worker) => {
                    worker.post(input, elapsed);
                }
            }
        }
        match &mut self.mpc {
            MpcRunner::LockStep { pending, pending_plan, .. } => {
                if let Some((effective, solved)) = *pending
                    && elapsed + 1e-9 >= effective
                {
                    std::mem::swap(&mut self.plan, pending_plan);
                    self.plan_start_s = solved;
                    *pending = None;
                }
            }
            MpcRunner::Thread(worker) => {
                if let Some(solved) = worker.take(&mut self.plan) {
                    self.plan_start_s = solved;
                }
                self.status.mpc_failures = worker.failures();
            }
        }
        let mpc_forces = *self.plan.forces_at(elapsed - self.plan_start_s);

        // 6. The reactive QP around a feedback wrench on the base.
        let q_cfg = &cfg.qp;
        let mass = self.mpc_settings.mass;
        let g = self.model.gravity;
        let com_target = Vector3::new(reference.position.x, reference.position.y, com_height);
        let velocity_target = Vector3::new(reference.velocity.x, reference.velocity.y, 0.0);
        let accel_target = Vector3::new(reference.acceleration.x, reference.acceleration.y, 0.0);
        let force_g = (Vector3::from(q_cfg.kp_linear).component_mul(&(com_target - com))
            + Vector3::from(q_cfg.kd_linear).component_mul(&(velocity_target - com_velocity))
            + accel_target
            + Vector3::new(0.0, 0.0, g))
            * mass;
        let desired = Rotation3::from_axis_angle(&Vector3::z_axis(), reference.yaw);
        let attitude_error =
            (desired * Rotation3::from_matrix_unchecked(rotation).inverse()).scaled_axis();
        let omega_target = Vector3::new(0.0, 0.0, reference.yaw_rate);
        let inertia_b = self.mpc_settings.inertia;
        let moment_b = inertia_b
            * (Vector3::from(q_cfg.kp_angular)
                .component_mul(&(rotation.transpose() * attitude_error))
                + Vector3::from(q_cfg.kd_angular)
                    .component_mul(&(rotation.transpose() * omega_target - omega_b)));
        let force_b = rotation.transpose() * force_g;
        let mut desired_wrench = nalgebra::Vector6::zeros();
        desired_wrench.fixed_rows_mut::<3>(0).copy_from(&force_b);
        desired_wrench.fixed_rows_mut::<3>(3).copy_from(&(moment_b + com_b.cross(&force_b)));
        let mut mpc_stacked = Vector12::zeros();
        for i in 0..LEG_COUNT {
            if stance[i] {
                mpc_stacked.fixed_rows_mut::<3>(3 * i).copy_from(&mpc_forces[i]);
            }
        }
        let problem = ReactiveQp {
            wrench_map: wrench_map(&jac),
            desired_wrench,
            mpc_forces: mpc_stacked,
            weights: self.qp_weights,
            cone: FrictionCone {
                friction: q_cfg.friction,
                max_normal_force: q_cfg.max_normal_force_n,
            },
            stance,
        };
        let solution = self.qp.solve(&problem);
        if !solution.converged() {
            self.status.qp_unconverged += 1;
        }
        if !solution.forces.iter().all(|f| f.is_finite()) {
            return false;
        }
        for i in 0..LEG_COUNT {
            if stance[i] {
                tasks[i] = LegTask::Stance(solution.forces.fixed_rows::<3>(3 * i).into());
            }
        }

        // 7. Leg torques and guards.
        let state = LegState {
            jacobian: &jac,
            base_position: estimate.position,
            base_velocity: estimate.velocity,
            base_angular_velocity: omega_b,
            joint_velocity: &qd_v,
            mass_matrix: &mass_matrix,
            gravity: &gravity,
        };
        let mut torques = [0.0; 12];
        leg_control::leg_torques(
            &self.model,
            &cfg.swing,
            cfg.leg.friction_compensation,
            &state,
            &tasks,
            &mut torques,
        );
        leg_control::guard(&self.model, &cfg.leg, &q, &mut torques);
        if !torques.iter().all(|t| t.is_finite()) {
            return false;
        }
        leg_control::torque_command(&torques, command);

        self.status.position = estimate.position;
        self.status.velocity = estimate.velocity;
        self.status.reference_velocity = reference.velocity;
        self.status.stance = stance;
        self.status.contact_probability = detected.probability;
        self.status.foot_forces = foot_forces;
        self.status.base_force = wrench.base_force;
        self.status.taps = taps;
        self.status.compliance_acceleration = compliance;
        self.status.overloaded = overloaded;
        self.status.obstacle_distance_m =
            if barrier.obstacle { barrier.distance_m } else { f64::INFINITY };
        self.status.cbf = barrier;
        self.status.pose = Isometry3::from_parts(estimate.position.into(), orientation);
        true
    }
}

impl Controller for Follower {
    fn rate_hz(&self) -> f64 {
        self.config.control.rate_hz
    }

    fn tick(&mut self, sensors: &Sensors, leader: &LeaderInput, command: &mut JointCommand) {
        self.step(sensors, leader, command);
    }

    fn lidar(&mut self, time_s: f64, points: &[[f32; 3]]) {
        if self.config.cbf.enabled && self.status.ticks > 0 {
            let pose = self.status.pose;
            if let Some(stats) =
                self.cbf.observe(time_s, points, &self.lidar_in_base, &pose, self.rod)
            {
                self.status.cloud = stats;
            }
        }
    }

    fn telemetry(&self) -> Option<Telemetry> {
        Some(self.telemetry_now())
    }
}

/// A foot's contact point in G.
fn contact_point(jac: &OperationalJacobian, base: &Vector3<f64>, leg: usize) -> Vector3<f64> {
    base + jac.rotation * jac.points[leg]
}
