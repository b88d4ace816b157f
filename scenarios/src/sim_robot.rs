//! A simulated robot's port, as its controller sees it: the joint encoders, the motor torques
//! and the IMU, read with the scenario's sensor noise, and the motors applying the joint command
//! after the scenario's command latency. The runner and the closed loop both step their robots
//! through it, so there is one robot port in simulation.

use crate::latency::LatencyLine;
use crate::random::Rng;
use crate::scenario::Noise;
use crate::sensors::ImuSensor;
use crate::sim::{RobotState, Simulator};
use nalgebra::Vector3;
use tandem_follower::Vector12;
use tandem_follower::port::{ImuReading, JointReadings, Sensors};
use tandem_shared::command::JointCommand;

/// One robot's sensors and motors in a simulator.
pub struct SimulatedRobot {
    index: usize,
    noise: Noise,
    rng: Rng,
    latency: Option<LatencyLine<JointCommand>>,
    imu: ImuSensor,
    joints: JointReadings,
    imu_reading: ImuReading,
    applied_torques: Vector12,
}

impl SimulatedRobot {
    /// Robot `index` of the simulator, in `state`, with its `imu`; sensor noise drawn from
    /// `rng`, commands delayed by `latency` when given.
    pub fn new(
        index: usize,
        state: &RobotState,
        mut imu: ImuSensor,
        dt: f64,
        noise: Noise,
        rng: Rng,
        latency: Option<LatencyLine<JointCommand>>,
    ) -> Self {
        imu.update(state, dt);
        let imu_reading = imu.reading().expect("updated");
        Self {
            index,
            noise,
            rng,
            latency,
            imu,
            joints: JointReadings::default(),
            imu_reading,
            applied_torques: Vector12::zeros(),
        }
    }

    /// Reads the joint encoders and the torques the motors applied last, with noise.
    pub fn sample_joints(&mut self, state: &RobotState) -> &JointReadings {
        let (noise, rng) = (&self.noise, &mut self.rng);
        for j in 0..12 {
            self.joints.position[j] =
                state.config.joints[j] + noise.joint_position_rad * rng.normal();
            self.joints.velocity[j] =
                state.velocity[6 + j] + noise.joint_velocity_radps * rng.normal();
            self.joints.torque[j] = self.applied_torques[j] + noise.joint_torque_nm * rng.normal();
        }
        &self.joints
    }

    /// Integrates the IMU over the physics step that led to `state` (every step).
    pub fn advance_imu(&mut self, state: &RobotState, dt: f64) {
        self.imu.update(state, dt);
    }

    /// Reads the IMU, with noise on the gyro and the accelerometer.
    pub fn sample_imu(&mut self) -> &ImuReading {
        let r = self.imu.reading().expect("updated at construction");
        let (noise, rng) = (&self.noise, &mut self.rng);
        let gyro = r.angular_velocity + Vector3::from_fn(|_, _| noise.gyro_radps * rng.normal());
        let accel =
            r.specific_force + Vector3::from_fn(|_, _| noise.accelerometer_mps2 * rng.normal());
        self.imu_reading = ImuReading {
            orientation: r.orientation,
            angular_velocity: gyro,
            specific_force: accel,
        };
        &self.imu_reading
    }

    /// The last readings, stamped `time_s`: what the controller is given.
    pub fn sensors(&self, time_s: f64) -> Sensors {
        Sensors { time_s, joints: self.joints, imu: self.imu_reading, ..Sensors::default() }
    }

    /// The motors at physics step `step`: the command in force (after the latency) turned
    /// into torques at `state`, applied until the next step.
    pub fn actuate(
        &mut self,
        sim: &mut dyn Simulator,
        state: &RobotState,
        step: u64,
        command: &JointCommand,
    ) {
        let applied = match &mut self.latency {
            Some(line) => line.step(step, command).1,
            None => *command,
        };
        let q: [f64; 12] = state.config.joints.into();
        let qd: [f64; 12] = std::array::from_fn(|j| state.velocity[6 + j]);
        self.applied_torques =
            sim.set_joint_torques(self.index, &Vector12::from(applied.torques(&q, &qd)));
    }
}
