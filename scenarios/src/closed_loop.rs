//! One follower on one simulated Go2, stepped by hand: the robot port without the runner's
//! logging and scoring, for tests and benchmarks that drive the control tick themselves.

use crate::runner::{self, Backend, RunError};
use crate::scenario::ValidScenario;
use crate::sensors::ImuSensor;
use crate::sim::{SimError, Simulator};
use nalgebra::Isometry3;
use tandem_follower::Vector12;
use tandem_follower::config::FollowerConfig;
use tandem_follower::controller::Follower;
use tandem_follower::port::{JointReadings, LeaderInput, Sensors};
use tandem_shared::command::JointCommand;

/// The loop: the scenario's world (its first robot carries the follower), the IMU, the last
/// command and the torques the motors applied.
pub struct ClosedLoop {
    /// The simulator.
    pub sim: Box<dyn Simulator>,
    /// The follower.
    pub follower: Follower,
    /// The command in force.
    pub command: JointCommand,
    imu: ImuSensor,
    applied: Vector12,
    steps_per_tick: u64,
    step: u64,
}

impl ClosedLoop {
    /// The world of `scenario` on rapier, with a follower of `config` on its first robot.
    pub fn new(scenario: &ValidScenario, config: FollowerConfig) -> Result<Self, RunError> {
        let world = scenario.world();
        let sim = runner::build_simulator(Backend::Rapier, world)?;
        let model = &world.robots[0].model;
        let site = model
            .site("imu")
            .map(|(_, s)| Isometry3::from_parts(s.position.into(), s.orientation))
            .unwrap_or_else(Isometry3::identity);
        let mut imu = ImuSensor::new(site, world.gravity);
        imu.update(&sim.robot_state(0), world.dt);
        let steps_per_tick = (1.0 / (config.control.rate_hz * world.dt)).round().max(1.0) as u64;
        let follower = Follower::new(config, model)
            .map_err(|e| RunError::Output(format!("the follower: {e}")))?;
        Ok(Self {
            sim,
            follower,
            command: JointCommand::OFF,
            imu,
            applied: Vector12::zeros(),
            steps_per_tick,
            step: 0,
        })
    }

    /// What the robot port reports now.
    pub fn sensors(&self) -> Sensors {
        let state = self.sim.robot_state(0);
        Sensors {
            time_s: self.step as f64 * self.sim.dt(),
            joints: JointReadings {
                position: state.config.joints.into(),
                velocity: std::array::from_fn(|j| state.velocity[6 + j]),
                torque: self.applied.into(),
            },
            imu: self.imu.reading().expect("updated at construction"),
        }
    }

    /// One control tick on `sensors` (usually [`ClosedLoop::sensors`]).
    pub fn tick(&mut self, sensors: &Sensors, leader: &LeaderInput) {
        self.follower.tick(sensors, leader, &mut self.command);
    }

    /// Advances the physics by one control period with the command in force.
    pub fn advance(&mut self) -> Result<(), SimError> {
        for _ in 0..self.steps_per_tick {
            let state = self.sim.robot_state(0);
            let q: [f64; 12] = state.config.joints.into();
            let qd: [f64; 12] = std::array::from_fn(|j| state.velocity[6 + j]);
            self.applied =
                self.sim.set_joint_torques(0, &Vector12::from(self.command.torques(&q, &qd)));
            self.sim.step()?;
            self.imu.update(&self.sim.robot_state(0), self.sim.dt());
            self.step += 1;
        }
        Ok(())
    }
}
