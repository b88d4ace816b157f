//! The trunk state estimator: the linear Kalman filter of MIT Cheetah 3 (Bledt, Powell, Katz,
//! Di Carlo, Wensing, Kim, "MIT Cheetah 3: Design and Control of a Robust, Dynamic Quadruped
//! Robot", IROS 2018, Section VI), re-derived here.
//!
//! Orientation R (base B to world G) comes from the IMU and is an input. The filter estimates
//! x = [p, v, p_f1 … p_f4] ∈ R¹⁸: the trunk origin's position and velocity in G and the four foot
//! contact points in G.
//!
//! **Prediction** with the trunk-origin acceleration a in G (gravity removed, R·f_imu + g with
//! g = (0, 0, −9.81)):
//! p⁺ = p + v Δt + ½ a Δt², v⁺ = v + a Δt, p_fi⁺ = p_fi + w_i R u_i Δt,
//! where u_i is the foot's roll velocity in B (the foot is a sphere: the geometric contact point
//! under its centre travels with the centre while the calf's material point at the contact is
//! still) and w_i ∈ [0, 1] the leg's trust (its contact probability). A swinging foot (w_i = 0)
//! keeps its position; its process noise is inflated instead, so the filter lets it go.
//!
//! **Measurements**, 28 rows, y = C x + noise:
//! - rows 3i..3i+3: p_fi − p = R p_i^B (leg kinematics, p_i^B the contact point in B);
//! - rows 12+3i..: v = −R(ω^B × p_i^B + ṗ_i^B) (a planted foot's material point is still, ṗ_i^B
//!   that point's velocity in B from the joint rates), so C = [0, I, 0] there;
//! - row 24+i: p_fi,z = h (the ground height).
//!
//! **Noise.** All parameters are variances (or variance rates), used on the diagonal as Cheetah
//! uses them:
//! Q = diag(Δt/20 · q_p I₃, Δt·9.81/20 · q_v I₃, Δt · s_i q_f I₃ (per foot)),
//! R = diag(s_i r_p I₃ (per leg), s_i r_v I₃ (per leg), s_i r_h (per leg)),
//! with the trust inflation s_i = 1 + (1 − w_i) k_swing. The factors 1/20 and 9.81/20 are
//! Cheetah's tuning, taken as pure numbers, so q_p and q_f are in m²/s and q_v in m²/s³.
//! A leg with w_i = 0 has its measurements and foot process noise k_swing + 1 times larger: with
//! the default k_swing = 10⁴ its measurements are all but ignored and its foot estimate can move
//! freely to wherever the foot lands (10⁴ was measured on this project to track better than
//! Cheetah's 100).
//!
//! **Correction**: S = C P⁻ Cᵀ + R (28 × 28, solved by Cholesky), K = P⁻ Cᵀ S⁻¹,
//! x = x⁻ + K (y − C x⁻) and the Joseph form P = (I − KC) P⁻ (I − KC)ᵀ + K R Kᵀ, symmetrised,
//! which keeps P symmetric positive definite under rounding. Every matrix is fixed-size on the
//! stack: an update allocates nothing.

use std::fmt;

use crate::config::{ConfigError, check, positive};
use nalgebra::{Cholesky, Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use tandem_shared::robot::LEG_COUNT;

/// State dimension: p, v and four feet.
const STATES: usize = 6 + 3 * LEG_COUNT;
/// Measurement rows: relative position and velocity (3 + 3) and height (1) per leg.
const MEASUREMENTS: usize = 7 * LEG_COUNT;
/// Row of the first velocity measurement.
const VELOCITY_ROWS: usize = 3 * LEG_COUNT;
/// Row of the first foot-height measurement.
const HEIGHT_ROWS: usize = 6 * LEG_COUNT;

type StateVector = SVector<f64, STATES>;
type StateMatrix = SMatrix<f64, STATES, STATES>;
type MeasurementVector = SVector<f64, MEASUREMENTS>;
type MeasurementMatrix = SMatrix<f64, MEASUREMENTS, STATES>;

/// Standard gravity [m/s²], in Cheetah's velocity process-noise factor Δt·g/20.
const GRAVITY: f64 = 9.81;

/// Initial variance of the trunk position [m²]: the caller gives it (e.g. from kinematics at
/// start-up), so it is known to about 10 cm.
pub const INITIAL_POSITION_VARIANCE: f64 = 1e-2;
/// Initial variance of the trunk velocity after [`StateEstimator::reset`] [(m/s)²]: 1 m/s, so a
/// wrong guess is forgotten fast.
pub const INITIAL_VELOCITY_VARIANCE: f64 = 1.0;
/// Initial variance of the trunk velocity of [`StateEstimator::new`], which starts at rest
/// [(m/s)²]: (3 cm/s)². A robot at rest is known to be so; with the 1 (m/s)² of a reset the first
/// trusted still-foot measurements replace the velocity outright, and at the first touchdown they
/// are the impact's, not the trunk's: a Go2 set down 1 cm above the ground extends its stance legs
/// at 1 m/s until they touch, and on a compliant ground (MuJoCo's) they go on extending for 20 ms
/// while the feet sink 7 mm into it, which reads as a 0.7 m/s forward trunk velocity. The
/// planner's velocity band then drags the reference along, and the robot is driven forward at
/// 0.35 m/s into its first steps (measured: TAPS lowered the base at the trot's start, and with a
/// 15 kg payload the robot fell).
pub const AT_REST_VELOCITY_VARIANCE: f64 = 1e-3;
/// Initial variance of each foot position [m²], as the trunk's.
pub const INITIAL_FOOT_VARIANCE: f64 = 1e-2;

/// Noise parameters; the follower's `[estimator]` configuration. The defaults are Cheetah's;
/// see the module doc for the scaling.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorParams {
    /// q_p: trunk-position process noise rate [m²/s]; Q_p = Δt/20 · q_p.
    pub process_noise_position: f64,
    /// q_v: trunk-velocity process noise rate [m²/s³]; Q_v = Δt·9.81/20 · q_v.
    pub process_noise_velocity: f64,
    /// q_f: foot-position process noise rate [m²/s]; Q_f = Δt · q_f (times the trust inflation).
    pub process_noise_foot: f64,
    /// r_p: variance of a relative foot position measurement [m²].
    pub sensor_noise_foot_position: f64,
    /// r_v: variance of a trunk velocity measured through a foot [(m/s)²].
    pub sensor_noise_foot_velocity: f64,
    /// r_h: variance of a foot height measurement [m²].
    pub sensor_noise_foot_height: f64,
    /// k_swing: noise inflation of an untrusted leg, s_i = 1 + (1 − w_i) k_swing [-].
    pub swing_noise_scale: f64,
    /// h: height of the ground under the feet in G [m]. Not a setting (the follower's G starts
    /// with the feet on the ground at 0), so a configuration leaves it at 0.
    #[serde(skip)]
    pub ground_height: f64,
}

impl Default for EstimatorParams {
    fn default() -> Self {
        Self {
            process_noise_position: 0.02,
            process_noise_velocity: 0.02,
            process_noise_foot: 0.002,
            sensor_noise_foot_position: 0.001,
            sensor_noise_foot_velocity: 0.1,
            sensor_noise_foot_height: 0.001,
            swing_noise_scale: 1e4,
            ground_height: 0.0,
        }
    }
}

impl EstimatorParams {
    /// Checks each noise, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (x, key) in [
            (self.process_noise_position, "estimator.process_noise_position"),
            (self.process_noise_velocity, "estimator.process_noise_velocity"),
            (self.process_noise_foot, "estimator.process_noise_foot"),
            (self.sensor_noise_foot_position, "estimator.sensor_noise_foot_position"),
            (self.sensor_noise_foot_velocity, "estimator.sensor_noise_foot_velocity"),
            (self.sensor_noise_foot_height, "estimator.sensor_noise_foot_height"),
        ] {
            check(positive(x), key, "expected > 0")?;
        }
        check(self.swing_noise_scale >= 1.0, "estimator.swing_noise_scale", "expected ≥ 1")
    }
}

/// What the leg kinematics say about one foot this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegMeasurement {
    /// p_i^B: the geometric contact point (below the foot sphere's centre) in B [m].
    pub position_in_base: Vector3<f64>,
    /// ṗ_i^B: velocity in B of the calf's material point at the contact (J q̇) [m/s].
    pub velocity_in_base: Vector3<f64>,
    /// u_i: velocity in B at which the geometric contact point rolls along the ground [m/s].
    pub roll_velocity_in_base: Vector3<f64>,
    /// w_i: trust in the foot being planted, the contact probability; clamped to [0, 1].
    pub trust: f64,
}

/// One tick of sensor data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorInput {
    /// Δt since the previous update [s], positive.
    pub dt: f64,
    /// R: orientation of the base in G (from the IMU).
    pub orientation: UnitQuaternion<f64>,
    /// ω^B: the base's angular velocity in B [rad/s].
    pub angular_velocity_base: Vector3<f64>,
    /// a: the trunk origin's linear acceleration in G, gravity removed [m/s²].
    pub acceleration_world: Vector3<f64>,
    /// The four legs, FL, FR, RL, RR.
    pub legs: [LegMeasurement; LEG_COUNT],
}

/// The estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorOutput {
    /// p: trunk-origin position in G [m].
    pub position: Vector3<f64>,
    /// v: trunk-origin velocity in G [m/s].
    pub velocity: Vector3<f64>,
    /// p_fi: foot contact points in G [m].
    pub feet: [Vector3<f64>; LEG_COUNT],
}

/// An input of [`EstimatorInput`], to name the one that was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimatorInputField {
    /// [`EstimatorInput::dt`].
    TimeStep,
    /// [`EstimatorInput::orientation`].
    Orientation,
    /// [`EstimatorInput::angular_velocity_base`].
    AngularVelocity,
    /// [`EstimatorInput::acceleration_world`].
    Acceleration,
    /// [`LegMeasurement::position_in_base`] of leg `.0`.
    LegPosition(usize),
    /// [`LegMeasurement::velocity_in_base`] of leg `.0`.
    LegVelocity(usize),
    /// [`LegMeasurement::roll_velocity_in_base`] of leg `.0`.
    LegRollVelocity(usize),
    /// [`LegMeasurement::trust`] of leg `.0`.
    LegTrust(usize),
}

impl fmt::Display for EstimatorInputField {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TimeStep => f.write_str("dt"),
            Self::Orientation => f.write_str("orientation"),
            Self::AngularVelocity => f.write_str("angular_velocity_base"),
            Self::Acceleration => f.write_str("acceleration_world"),
            Self::LegPosition(i) => write!(f, "legs[{i}].position_in_base"),
            Self::LegVelocity(i) => write!(f, "legs[{i}].velocity_in_base"),
            Self::LegRollVelocity(i) => write!(f, "legs[{i}].roll_velocity_in_base"),
            Self::LegTrust(i) => write!(f, "legs[{i}].trust"),
        }
    }
}

/// Why an update did not complete.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EstimatorError {
    /// An input was NaN or infinite; the state is untouched.
    #[error("estimator input {0} is not finite; the state is unchanged")]
    NonFinite(EstimatorInputField),
    /// Δt was zero or negative; the state is untouched.
    #[error("estimator time step dt = {0} s is not positive; the state is unchanged")]
    NonPositiveTimeStep(f64),
    /// S was not positive definite (only with non-positive noise parameters): the prediction
    /// was applied, the correction skipped, so the estimate dead-reckons rather than freezes.
    #[error(
        "the estimator's innovation covariance is not positive definite: correction skipped, prediction kept"
    )]
    SingularInnovation,
}

/// The Cheetah-3 linear Kalman filter; see the module doc.
#[derive(Debug, Clone, PartialEq)]
pub struct StateEstimator {
    params: EstimatorParams,
    x: StateVector,
    p: StateMatrix,
    c: MeasurementMatrix,
    output: EstimatorOutput,
}

impl StateEstimator {
    /// A filter at `position` with the feet at `feet` (both in G), at rest. The initial
    /// covariance is diagonal: [`INITIAL_POSITION_VARIANCE`], [`AT_REST_VELOCITY_VARIANCE`] and
    /// [`INITIAL_FOOT_VARIANCE`]. The noise parameters must be positive.
    pub fn new(params: EstimatorParams, position: Vector3<f64>, feet: [Vector3<f64>; 4]) -> Self {
        let mut c = MeasurementMatrix::zeros();
        for i in 0..LEG_COUNT {
            let foot = 6 + 3 * i;
            c.fixed_view_mut::<3, 3>(3 * i, 0).copy_from(&-Matrix3::identity());
            c.fixed_view_mut::<3, 3>(3 * i, foot).copy_from(&Matrix3::identity());
            c.fixed_view_mut::<3, 3>(VELOCITY_ROWS + 3 * i, 3).copy_from(&Matrix3::identity());
            c[(HEIGHT_ROWS + i, foot + 2)] = 1.0;
        }
        let mut estimator = Self {
            params,
            x: StateVector::zeros(),
            p: StateMatrix::zeros(),
            c,
            output: EstimatorOutput { position, velocity: Vector3::zeros(), feet },
        };
        estimator.reset(position, Vector3::zeros(), feet);
        for k in 3..6 {
            estimator.p[(k, k)] = AT_REST_VELOCITY_VARIANCE;
        }
        estimator
    }

    /// Restarts at the given state (all in G) with the initial covariance of [`Self::new`] but
    /// for the velocity's, [`INITIAL_VELOCITY_VARIANCE`]: a given velocity is a guess.
    pub fn reset(
        &mut self,
        position: Vector3<f64>,
        velocity: Vector3<f64>,
        feet: [Vector3<f64>; 4],
    ) {
        self.x.fixed_rows_mut::<3>(0).copy_from(&position);
        self.x.fixed_rows_mut::<3>(3).copy_from(&velocity);
        for (i, foot) in feet.iter().enumerate() {
            self.x.fixed_rows_mut::<3>(6 + 3 * i).copy_from(foot);
        }
        self.p = StateMatrix::zeros();
        for k in 0..STATES {
            self.p[(k, k)] = match k {
                0..3 => INITIAL_POSITION_VARIANCE,
                3..6 => INITIAL_VELOCITY_VARIANCE,
                _ => INITIAL_FOOT_VARIANCE,
            };
        }
        self.write_output();
    }

    /// One predict-correct step. On an error the state is untouched, except after
    /// [`EstimatorError::SingularInnovation`], where the prediction has been applied.
    pub fn update(&mut self, input: &EstimatorInput) -> Result<&EstimatorOutput, EstimatorError> {
        validate(input)?;
        let dt = input.dt;
        let prm = &self.params;
        let r = input.orientation.to_rotation_matrix().into_inner();
        let trust = input.legs.map(|leg| leg.trust.clamp(0.0, 1.0));
        let inflation = trust.map(|w| 1.0 + (1.0 - w) * prm.swing_noise_scale);

        // Prediction x⁻ = A x + B a + feet rolling, P⁻ = A P Aᵀ + Q.
        let a = input.acceleration_world;
        let mut x = self.x;
        let v = x.fixed_rows::<3>(3).into_owned();
        x.fixed_rows_mut::<3>(0).axpy(dt, &(v + 0.5 * dt * a), 1.0);
        x.fixed_rows_mut::<3>(3).axpy(dt, &a, 1.0);
        for (i, leg) in input.legs.iter().enumerate() {
            x.fixed_rows_mut::<3>(6 + 3 * i).axpy(
                trust[i] * dt,
                &(r * leg.roll_velocity_in_base),
                1.0,
            );
        }
        let mut transition = StateMatrix::identity();
        transition.fixed_view_mut::<3, 3>(0, 3).fill_with_identity();
        transition.fixed_view_mut::<3, 3>(0, 3).scale_mut(dt);
        let mut p = transition * self.p * transition.transpose();
        for k in 0..3 {
            p[(k, k)] += dt / 20.0 * prm.process_noise_position;
            p[(3 + k, 3 + k)] += dt * GRAVITY / 20.0 * prm.process_noise_velocity;
            for i in 0..LEG_COUNT {
                p[(6 + 3 * i + k, 6 + 3 * i + k)] += dt * inflation[i] * prm.process_noise_foot;
            }
        }

        // Measurements y and their variances (the diagonal of R).
        let mut y = MeasurementVector::zeros();
        let mut noise = MeasurementVector::zeros();
        for (i, leg) in input.legs.iter().enumerate() {
            let relative = r * leg.position_in_base;
            let still_foot = -(r
                * (input.angular_velocity_base.cross(&leg.position_in_base)
                    + leg.velocity_in_base));
            y.fixed_rows_mut::<3>(3 * i).copy_from(&relative);
            y.fixed_rows_mut::<3>(VELOCITY_ROWS + 3 * i).copy_from(&still_foot);
            y[HEIGHT_ROWS + i] = prm.ground_height;
            noise.fixed_rows_mut::<3>(3 * i).fill(inflation[i] * prm.sensor_noise_foot_position);
            noise
                .fixed_rows_mut::<3>(VELOCITY_ROWS + 3 * i)
                .fill(inflation[i] * prm.sensor_noise_foot_velocity);
            noise[HEIGHT_ROWS + i] = inflation[i] * prm.sensor_noise_foot_height;
        }

        // Correction.
        let cp = self.c * p;
        let mut s = cp * self.c.transpose();
        for k in 0..MEASUREMENTS {
            s[(k, k)] += noise[k];
        }
        let Some(cholesky) = Cholesky::new(s) else {
            self.x = x;
            self.p = p;
            self.write_output();
            return Err(EstimatorError::SingularInnovation);
        };
        // Kᵀ = S⁻¹ C P⁻ (P⁻ and S are symmetric), so no inverse is formed.
        let gain = cholesky.solve(&cp).transpose();
        let innovation = y - self.c * x;
        x += gain * innovation;
        let mut joseph = StateMatrix::identity();
        joseph -= gain * self.c;
        let mut gain_noise = gain;
        for k in 0..MEASUREMENTS {
            gain_noise.column_mut(k).scale_mut(noise[k]);
        }
        let p = joseph * p * joseph.transpose() + gain_noise * gain.transpose();
        self.p = 0.5 * (p + p.transpose());
        self.x = x;
        self.write_output();
        Ok(&self.output)
    }

    /// The current estimate.
    pub fn output(&self) -> &EstimatorOutput {
        &self.output
    }

    /// The covariance P of the state [p, v, p_f1 … p_f4] (SI units squared).
    pub fn covariance(&self) -> &SMatrix<f64, 18, 18> {
        &self.p
    }

    fn write_output(&mut self) {
        self.output.position = self.x.fixed_rows::<3>(0).into_owned();
        self.output.velocity = self.x.fixed_rows::<3>(3).into_owned();
        for (i, foot) in self.output.feet.iter_mut().enumerate() {
            *foot = self.x.fixed_rows::<3>(6 + 3 * i).into_owned();
        }
    }
}

/// The first input that is not finite (or a non-positive Δt).
fn validate(input: &EstimatorInput) -> Result<(), EstimatorError> {
    use EstimatorInputField as Field;
    let finite = |v: &Vector3<f64>| v.iter().all(|c| c.is_finite());
    let check = |ok: bool, field| if ok { Ok(()) } else { Err(EstimatorError::NonFinite(field)) };
    check(input.dt.is_finite(), Field::TimeStep)?;
    if input.dt <= 0.0 {
        return Err(EstimatorError::NonPositiveTimeStep(input.dt));
    }
    check(input.orientation.coords.iter().all(|c| c.is_finite()), Field::Orientation)?;
    check(finite(&input.angular_velocity_base), Field::AngularVelocity)?;
    check(finite(&input.acceleration_world), Field::Acceleration)?;
    for (i, leg) in input.legs.iter().enumerate() {
        check(finite(&leg.position_in_base), Field::LegPosition(i))?;
        check(finite(&leg.velocity_in_base), Field::LegVelocity(i))?;
        check(finite(&leg.roll_velocity_in_base), Field::LegRollVelocity(i))?;
        check(leg.trust.is_finite(), Field::LegTrust(i))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SymmetricEigen;

    const DT: f64 = 0.002;

    /// A rigid scene the filter should see exactly: the trunk under constant acceleration and
    /// body-frame angular velocity, feet planted (or rolling at a constant world velocity).
    #[derive(Clone)]
    struct Scene {
        position: Vector3<f64>,
        velocity: Vector3<f64>,
        acceleration: Vector3<f64>,
        orientation: UnitQuaternion<f64>,
        omega_base: Vector3<f64>,
        feet: [Vector3<f64>; 4],
        roll_world: [Vector3<f64>; 4],
    }

    impl Scene {
        fn standing() -> Self {
            Self {
                position: Vector3::new(0.3, -0.2, 0.3),
                velocity: Vector3::zeros(),
                acceleration: Vector3::zeros(),
                orientation: UnitQuaternion::from_euler_angles(0.05, -0.03, 0.4),
                omega_base: Vector3::zeros(),
                feet: [
                    Vector3::new(0.5, -0.05, 0.0),
                    Vector3::new(0.5, -0.35, 0.0),
                    Vector3::new(0.1, -0.05, 0.0),
                    Vector3::new(0.1, -0.35, 0.0),
                ],
                roll_world: [Vector3::zeros(); 4],
            }
        }

        /// The measurements of a foot whose material contact point is still.
        fn input(&self, trust: [f64; 4]) -> EstimatorInput {
            let rt = self.orientation.inverse();
            let legs = std::array::from_fn(|i| {
                let position_in_base = rt * (self.feet[i] - self.position);
                LegMeasurement {
                    position_in_base,
                    velocity_in_base: -(rt * self.velocity)
                        - self.omega_base.cross(&position_in_base),
                    roll_velocity_in_base: rt * self.roll_world[i],
                    trust: trust[i],
                }
            });
            EstimatorInput {
                dt: DT,
                orientation: self.orientation,
                angular_velocity_base: self.omega_base,
                acceleration_world: self.acceleration,
                legs,
            }
        }

        fn advance(&mut self) {
            self.position += self.velocity * DT + 0.5 * self.acceleration * DT * DT;
            self.velocity += self.acceleration * DT;
            self.orientation *= UnitQuaternion::from_scaled_axis(self.omega_base * DT);
            for (foot, roll) in self.feet.iter_mut().zip(&self.roll_world) {
                *foot += roll * DT;
            }
        }

        fn yawed(&self, yaw: f64) -> Self {
            let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
            Self {
                position: q * self.position,
                velocity: q * self.velocity,
                acceleration: q * self.acceleration,
                orientation: q * self.orientation,
                omega_base: self.omega_base,
                feet: self.feet.map(|f| q * f),
                roll_world: self.roll_world.map(|r| q * r),
            }
        }
    }

    fn run(estimator: &mut StateEstimator, scene: &mut Scene, steps: usize, trust: [f64; 4]) {
        for _ in 0..steps {
            scene.advance();
            estimator.update(&scene.input(trust)).expect("finite input");
        }
    }

    fn assert_symmetric_positive_definite(p: &StateMatrix) {
        let asymmetry = (p - p.transpose()).abs().max();
        assert!(asymmetry <= 1e-12 * p.abs().max(), "asymmetry {asymmetry}");
        let min = SymmetricEigen::new(*p).eigenvalues.min();
        assert!(min > 0.0, "smallest eigenvalue {min}");
    }

    #[test]
    fn a_standing_robot_stays_put() {
        let mut scene = Scene::standing();
        let start = scene.clone();
        let mut est = StateEstimator::new(EstimatorParams::default(), scene.position, scene.feet);
        run(&mut est, &mut scene, 2000, [1.0; 4]);
        let out = est.output();
        assert!((out.position - start.position).norm() < 1e-12, "{:?}", out.position);
        assert!(out.velocity.norm() < 1e-12, "{:?}", out.velocity);
        for (f, truth) in out.feet.iter().zip(&start.feet) {
            assert!((f - truth).norm() < 1e-12);
        }
    }

    #[test]
    fn a_touchdown_impact_does_not_become_the_velocity_of_a_robot_started_at_rest() {
        // The robot started at rest lands: for 10 ms its planted feet still move 0.7 m/s along x
        // in the world (sinking into a compliant ground), which the still-foot measurement reads
        // as a trunk velocity of −0.7 m/s. A robot known at rest must not take that whole.
        let mut scene = Scene::standing();
        let mut est = StateEstimator::new(EstimatorParams::default(), scene.position, scene.feet);
        let impact = Vector3::new(0.7, 0.0, 0.0);
        let rt = scene.orientation.inverse();
        for _ in 0..5 {
            scene.advance();
            let mut input = scene.input([1.0; 4]);
            for leg in &mut input.legs {
                leg.velocity_in_base += rt * impact;
            }
            est.update(&input).expect("finite input");
        }
        let speed = est.output().velocity.norm();
        assert!(speed < 0.2, "{speed} m/s after the impact");
        // A reset's velocity is a guess, and the same measurements replace it.
        est.reset(scene.position, Vector3::zeros(), scene.feet);
        let mut input = scene.input([1.0; 4]);
        for leg in &mut input.legs {
            leg.velocity_in_base += rt * impact;
        }
        est.update(&input).expect("finite input");
        assert!(est.output().velocity.x < -0.5, "{:?}", est.output().velocity);
    }

    #[test]
    fn a_wrong_velocity_on_a_standing_robot_decays_to_zero() {
        let mut scene = Scene::standing();
        let mut est = StateEstimator::new(EstimatorParams::default(), scene.position, scene.feet);
        est.reset(scene.position, Vector3::new(0.4, -0.3, 0.2), scene.feet);
        let mut previous = f64::INFINITY;
        for _ in 0..10 {
            run(&mut est, &mut scene, 200, [1.0; 4]);
            let speed = est.output().velocity.norm();
            // Decreasing until it reaches rounding.
            assert!(speed < previous || speed < 1e-12, "{speed} after {previous}");
            previous = speed;
        }
        assert!(previous < 1e-6, "{previous}");
        // The trunk and the feet drifted together at most by the velocity error's integral.
        let out = est.output();
        assert!((out.position - scene.position).norm() < 0.05);
        let relative = out.feet[0] - out.position;
        assert!((relative - (scene.feet[0] - scene.position)).norm() < 1e-6);
    }

    #[test]
    fn constant_velocity_is_recovered_from_a_wrong_start() {
        let mut scene = Scene::standing();
        scene.velocity = Vector3::new(0.5, 0.1, 0.0);
        scene.omega_base = Vector3::new(0.0, 0.0, 0.3);
        let mut est = StateEstimator::new(EstimatorParams::default(), scene.position, scene.feet);
        est.reset(scene.position, Vector3::new(-0.2, 0.3, 0.1), scene.feet);
        run(&mut est, &mut scene, 1500, [1.0; 4]);
        let error = (est.output().velocity - scene.velocity).norm();
        assert!(error < 1e-3, "velocity error {error}");
    }

    #[test]
    fn consistent_measurements_from_the_true_state_are_followed_exactly() {
        // Accelerating, turning, with a rolling foot: the prediction is exact, so every
        // innovation is zero and the estimate is the truth.
        let mut scene = Scene::standing();
        scene.velocity = Vector3::new(0.3, -0.1, 0.05);
        scene.acceleration = Vector3::new(0.5, 0.2, -0.1);
        scene.omega_base = Vector3::new(0.1, -0.2, 0.4);
        scene.roll_world[1] = Vector3::new(0.02, 0.01, 0.0);
        let mut est = StateEstimator::new(EstimatorParams::default(), scene.position, scene.feet);
        est.reset(scene.position, scene.velocity, scene.feet);
        run(&mut est, &mut scene, 500, [1.0; 4]);
        let out = est.output();
        assert!((out.position - scene.position).norm() < 1e-9);
        assert!((out.velocity - scene.velocity).norm() < 1e-9);
        for (f, truth) in out.feet.iter().zip(&scene.feet) {
            assert!((f - truth).norm() < 1e-9, "{f:?} vs {truth:?}");
        }
    }

    #[test]
    fn an_untrusted_leg_barely_moves_the_estimate() {
        let velocity_error = |trust: f64| {
            let mut scene = Scene::standing();
            let mut est =
                StateEstimator::new(EstimatorParams::default(), scene.position, scene.feet);
            for _ in 0..500 {
                scene.advance();
                let mut input = scene.input([1.0, 1.0, trust, 1.0]);
                input.legs[2].velocity_in_base += Vector3::new(3.0, -2.0, 1.0);
                est.update(&input).unwrap();
            }
            est.output().velocity.norm()
        };
        let trusted = velocity_error(1.0);
        let untrusted = velocity_error(0.0);
        assert!(trusted > 0.1, "the garbage does show when trusted: {trusted}");
        assert!(untrusted < 1e-2 * trusted && untrusted < 1e-3, "{untrusted} vs {trusted}");
    }

    #[test]
    fn the_covariance_stays_symmetric_positive_definite() {
        let mut scene = Scene::standing();
        scene.velocity = Vector3::new(0.4, 0.0, 0.0);
        scene.omega_base = Vector3::new(0.0, 0.1, -0.2);
        let mut est = StateEstimator::new(EstimatorParams::default(), scene.position, scene.feet);
        for k in 0..5000 {
            // A trot-like trust pattern with soft transitions.
            let phase = (k as f64 * DT / 0.4).fract();
            let w = (0.5 + 0.5 * (2.0 * std::f64::consts::PI * phase).cos()).clamp(0.0, 1.0);
            scene.advance();
            est.update(&scene.input([w, 1.0 - w, 1.0 - w, w])).unwrap();
            if k % 250 == 0 {
                assert_symmetric_positive_definite(est.covariance());
            }
        }
        assert_symmetric_positive_definite(est.covariance());
    }

    #[test]
    fn yawing_the_scene_yaws_the_estimate() {
        let yaw = 1.1;
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        let mut a = Scene::standing();
        a.velocity = Vector3::new(0.3, 0.2, 0.0);
        a.acceleration = Vector3::new(0.1, -0.3, 0.2);
        a.omega_base = Vector3::new(0.2, 0.1, 0.5);
        a.roll_world[3] = Vector3::new(0.01, -0.02, 0.0);
        let mut b = a.yawed(yaw);
        let wrong = Vector3::new(0.1, -0.4, 0.2);
        let mut est_a = StateEstimator::new(EstimatorParams::default(), a.position, a.feet);
        let mut est_b = StateEstimator::new(EstimatorParams::default(), b.position, b.feet);
        est_a.reset(a.position, wrong, a.feet);
        est_b.reset(b.position, q * wrong, b.feet);
        for k in 0..800 {
            let trust = [1.0, 0.7, if k % 100 < 50 { 0.0 } else { 1.0 }, 1.0];
            a.advance();
            b.advance();
            let out_a = *est_a.update(&a.input(trust)).unwrap();
            let out_b = *est_b.update(&b.input(trust)).unwrap();
            assert!((out_b.position - q * out_a.position).norm() < 1e-9);
            assert!((out_b.velocity - q * out_a.velocity).norm() < 1e-9);
            for (fb, fa) in out_b.feet.iter().zip(&out_a.feet) {
                assert!((fb - q * fa).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn non_finite_inputs_are_rejected_and_leave_the_state_untouched() {
        use EstimatorInputField as Field;
        let mut scene = Scene::standing();
        scene.velocity = Vector3::new(0.2, 0.0, 0.0);
        let mut est = StateEstimator::new(EstimatorParams::default(), scene.position, scene.feet);
        run(&mut est, &mut scene, 10, [1.0; 4]);
        let before = est.clone();
        const NAN: f64 = f64::NAN;
        type Spoiler = fn(&mut EstimatorInput);
        let spoilers: [(Spoiler, Field); 8] = [
            (|i| i.dt = f64::INFINITY, Field::TimeStep),
            (
                |i| {
                    i.orientation =
                        UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(NAN, 0.0, 0.0, 0.0))
                },
                Field::Orientation,
            ),
            (|i| i.angular_velocity_base.y = NAN, Field::AngularVelocity),
            (|i| i.acceleration_world.z = f64::NEG_INFINITY, Field::Acceleration),
            (|i| i.legs[1].position_in_base.x = NAN, Field::LegPosition(1)),
            (|i| i.legs[3].velocity_in_base.z = NAN, Field::LegVelocity(3)),
            (|i| i.legs[0].roll_velocity_in_base.y = NAN, Field::LegRollVelocity(0)),
            (|i| i.legs[2].trust = NAN, Field::LegTrust(2)),
        ];
        scene.advance();
        for (spoil, field) in spoilers {
            let mut input = scene.input([1.0; 4]);
            spoil(&mut input);
            let err = est.update(&input).unwrap_err();
            assert_eq!(err, EstimatorError::NonFinite(field));
            assert!(err.to_string().contains(&field.to_string()), "{err}");
            assert_eq!(est, before, "state changed by a rejected {field}");
        }
        let mut input = scene.input([1.0; 4]);
        input.dt = 0.0;
        assert_eq!(est.update(&input).unwrap_err(), EstimatorError::NonPositiveTimeStep(0.0));
        assert_eq!(est, before);
        // A clean input still goes through afterwards.
        assert!(est.update(&scene.input([1.0; 4])).is_ok());
    }

    #[test]
    fn a_singular_innovation_skips_the_correction_but_keeps_the_prediction() {
        let params = EstimatorParams { sensor_noise_foot_velocity: -1e3, ..Default::default() };
        let mut scene = Scene::standing();
        let mut est = StateEstimator::new(params, scene.position, scene.feet);
        let velocity = Vector3::new(0.1, 0.2, 0.0);
        est.reset(scene.position, velocity, scene.feet);
        let p_before = *est.covariance();
        scene.advance();
        let mut input = scene.input([1.0; 4]);
        input.acceleration_world = Vector3::new(1.0, 0.0, 0.0);
        assert_eq!(est.update(&input).unwrap_err(), EstimatorError::SingularInnovation);
        let out = est.output();
        let a = input.acceleration_world;
        assert!(
            (out.position - (scene.position + velocity * DT + 0.5 * a * DT * DT)).norm() < 1e-15
        );
        assert!((out.velocity - (velocity + a * DT)).norm() < 1e-15);
        // The covariance grew by the prediction only: the velocity variance by Q_v.
        let q_v = DT * GRAVITY / 20.0 * params.process_noise_velocity;
        assert!((est.covariance()[(3, 3)] - (p_before[(3, 3)] + q_v)).abs() < 1e-15);
    }
}
