//! One follower on one simulated Go2, stepped by hand: the robot port without the runner's
//! logging and scoring, for tests and benchmarks that drive the control tick themselves.

use crate::random::Rng;
use crate::runner::{self, Backend, RunError};
use crate::scenario::{Noise, ValidScenario};
use crate::sensors::ImuSensor;
use crate::sim::{SimError, Simulator};
use crate::sim_robot::SimulatedRobot;
use nalgebra::Isometry3;
use tandem_follower::config::FollowerConfig;
use tandem_follower::controller::Follower;
use tandem_follower::port::{LeaderInput, Sensors};
use tandem_shared::command::JointCommand;

/// The loop: the scenario's world (its first robot carries the follower, read without noise or
/// latency through the simulated robot port) and the last command.
pub struct ClosedLoop {
    /// The simulator.
    pub sim: Box<dyn Simulator>,
    /// The follower.
    pub follower: Follower,
    /// The command in force.
    pub command: JointCommand,
    port: SimulatedRobot,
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
        let port = SimulatedRobot::new(
            0,
            &sim.robot_state(0),
            ImuSensor::new(site, world.gravity),
            world.dt,
            Noise::default(),
            Rng::new(0, 0),
            None,
        );
        let steps_per_tick = (1.0 / (config.control.rate_hz * world.dt)).round().max(1.0) as u64;
        let follower = Follower::new(config, model).map_err(|e| RunError::ControllerBuild {
            robot: "follower".into(),
            source: e.into(),
        })?;
        Ok(Self { sim, follower, command: JointCommand::OFF, port, steps_per_tick, step: 0 })
    }

    /// What the robot port reports now.
    pub fn sensors(&mut self) -> Sensors {
        let state = self.sim.robot_state(0);
        self.port.sample_joints(&state);
        self.port.sample_imu();
        self.port.sensors(self.step as f64 * self.sim.dt())
    }

    /// One control tick on `sensors` (usually [`ClosedLoop::sensors`]).
    pub fn tick(&mut self, sensors: &Sensors, leader: &LeaderInput) {
        self.follower.tick(sensors, leader, &mut self.command);
    }

    /// Advances the physics by one control period with the command in force.
    pub fn advance(&mut self) -> Result<(), SimError> {
        for _ in 0..self.steps_per_tick {
            let state = self.sim.robot_state(0);
            self.port.actuate(self.sim.as_mut(), &state, self.step, &self.command);
            self.sim.step()?;
            self.port.advance_imu(&self.sim.robot_state(0), self.sim.dt());
            self.step += 1;
        }
        Ok(())
    }
}
