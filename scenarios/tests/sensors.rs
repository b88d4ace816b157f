//! Simulated sensors report what the Go2 reports: the accelerometer reads specific force at
//! its site (+g along z at rest, zero in free fall), the gyro the trunk's rate in its frame.

use nalgebra::{Isometry3, Translation3, Vector3};
use std::sync::Arc;
use tandem_follower::model::RobotModel;
use tandem_follower::{Configuration, Vector12};
use tandem_scenarios::rapier_backend::RapierSim;
use tandem_scenarios::sensors::ImuSensor;
use tandem_scenarios::sim::{RobotSpec, Simulator, WorldSpec};

fn imu_site() -> Isometry3<f64> {
    let model = RobotModel::go2();
    let (_, site) = model.site("imu").unwrap();
    Isometry3::from_parts(Translation3::from(site.position), site.orientation)
}

fn sim(height: f64, gravity: f64) -> RapierSim {
    let mut initial = Configuration::level(Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]));
    initial.position.z = height;
    RapierSim::new(&WorldSpec {
        dt: 0.001,
        solver_iterations: 1,
        friction: 0.8,
        gravity,
        robots: vec![RobotSpec {
            name: "go2".into(),
            model: Arc::new(RobotModel::go2()),
            initial,
            payloads: vec![],
        }],
        boxes: vec![],
        rod: None,
    })
    .unwrap()
}

#[test]
fn accelerometer_reads_plus_g_at_rest_and_nothing_in_free_fall() {
    let target = Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]);
    let mut standing = sim(0.29, 9.81);
    let mut imu = ImuSensor::new(imu_site(), 9.81);
    for _ in 0..3000 {
        let s = standing.robot_state(0);
        standing.set_joint_torques(
            0,
            &((target - s.config.joints) * 60.0 - s.velocity.fixed_rows::<12>(6) * 2.0),
        );
        standing.step().unwrap();
        imu.update(&standing.robot_state(0), 0.001);
    }
    let r = imu.reading().unwrap();
    let expected = r.orientation.inverse() * Vector3::new(0.0, 0.0, 9.81);
    assert!((r.specific_force - expected).norm() < 0.05, "{} vs {expected}", r.specific_force);
    assert!(r.angular_velocity.norm() < 1e-3);

    let mut falling = sim(3.0, 9.81);
    let mut imu = ImuSensor::new(imu_site(), 9.81);
    for _ in 0..200 {
        falling.step().unwrap();
        imu.update(&falling.robot_state(0), 0.001);
    }
    let f = imu.reading().unwrap().specific_force;
    assert!(f.norm() < 1e-6, "free fall reads zero: {f}");
}

#[test]
fn gyro_reads_the_trunk_rate_in_the_imu_frame() {
    let mut flying = sim(2.0, 0.0);
    let mut imu = ImuSensor::new(imu_site(), 0.0);
    for _ in 0..100 {
        let pose = flying.body_pose(tandem_scenarios::sim::BodyRef::Trunk(0));
        let p = pose * nalgebra::Point3::new(0.2, 0.1, 0.0);
        flying.add_force(
            tandem_scenarios::sim::BodyRef::Trunk(0),
            Vector3::new(0.0, 0.0, 20.0),
            p.coords,
        );
        flying.step().unwrap();
        imu.update(&flying.robot_state(0), 0.001);
    }
    let state = flying.robot_state(0);
    let r = imu.reading().unwrap();
    let expected = r.orientation.inverse() * state.world_angular_velocity();
    assert!(expected.norm() > 0.1);
    assert!((r.angular_velocity - expected).norm() < 1e-12);
    // The IMU is mounted level on the trunk: its frame is the trunk's.
    assert!(r.orientation.angle_to(&state.config.orientation) < 1e-12);
}

/// The simulated robot port reads each joint with the scenario's white noise: over many reads
/// the error has mean 0 and the standard deviation asked for (per channel), and the applied
/// torque it reports is what the simulator applied.
#[test]
fn the_simulated_robot_reads_with_the_noise_asked_for() {
    use tandem_scenarios::random::Rng;
    use tandem_scenarios::scenario::Noise;
    use tandem_scenarios::sim_robot::SimulatedRobot;
    use tandem_shared::command::JointCommand;
    let mut sim = sim(0.5, 9.81);
    let state = sim.robot_state(0);
    let noise = Noise {
        joint_position_rad: 0.01,
        joint_velocity_radps: 0.2,
        joint_torque_nm: 0.5,
        gyro_radps: 0.03,
        accelerometer_mps2: 0.1,
    };
    let imu = ImuSensor::new(imu_site(), 9.81);
    let mut port = SimulatedRobot::new(0, &state, imu, 0.001, noise, Rng::new(7, 1), None);
    let command = JointCommand { effort: [1.5; 12], ..JointCommand::OFF };
    port.actuate(&mut sim, &state, 0, &command);
    let n = 4000;
    let (mut sum, mut sum_sq) = ([0.0; 3], [0.0; 3]);
    for _ in 0..n {
        let r = *port.sample_joints(&state);
        let errors = [
            r.position[4] - state.config.joints[4],
            r.velocity[4] - state.velocity[10],
            r.torque[4] - 1.5,
        ];
        for k in 0..3 {
            sum[k] += errors[k];
            sum_sq[k] += errors[k] * errors[k];
        }
    }
    for (k, sigma) in [0.01, 0.2, 0.5].into_iter().enumerate() {
        let mean = sum[k] / n as f64;
        let std = (sum_sq[k] / n as f64 - mean * mean).sqrt();
        assert!(mean.abs() < 4.0 * sigma / (n as f64).sqrt(), "channel {k}: mean {mean}");
        assert!((std / sigma - 1.0).abs() < 0.1, "channel {k}: std {std} for {sigma}");
    }
    let quiet = ImuSensor::new(imu_site(), 9.81);
    let mut exact =
        SimulatedRobot::new(0, &state, quiet, 0.001, Noise::default(), Rng::new(7, 1), None);
    let r = *exact.sample_joints(&state);
    assert_eq!(r.position[4], state.config.joints[4], "no noise, the truth");
}
