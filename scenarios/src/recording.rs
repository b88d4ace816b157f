//! A run's MCAP log (docs/conventions.md, Interface 2): each robot's port topics as a real robot
//! would publish them (`/NAME/joint_states`, `/NAME/joint_command`, `/NAME/imu`, `/NAME/lidar`),
//! its controller's view (`/NAME/estimated_wrench`, `/NAME/follower_state`), the simulator's
//! ground truth under `/sim/` (odometry, foot contacts, the applied wrench, the rod), and the
//! scene Foxglove's 3D panel draws (`/tf`, `/scene`: [`crate::scene`]).
//!
//! The log is written to `run.mcap.partial` and renamed to `run.mcap` only once complete, so a
//! reader never takes a cut-off run for a whole one.

use crate::runner::RunError;
use crate::sim::{FootContacts, RobotState};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use tandem_follower::port::{JointReadings, Telemetry};
use tandem_follower::process::robot_port::{self, vector3 as vec3};
use tandem_shared::command::JointCommand;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{self as geo, PoseWithCovariance, TwistWithCovariance};
use tandem_shared::msg::nav_msgs::Odometry;
use tandem_shared::msg::sensor_msgs::{Imu, JointState, PointCloud2};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs::{self, Scalars};
use tandem_shared::msg::tf2_msgs::TFMessage;
use tandem_shared::msg::visualization_msgs::MarkerArray;
use tandem_shared::recorder::{Channel, McapRecorder};

/// Names of the `follower_state` scalars.
const FOLLOWER_STATE: [&str; 4] =
    ["target_height_m", "gait_period_s", "stability_margin_m", "obstacle_distance_m"];

/// The values of `/NAME/follower_state`, in [`FOLLOWER_STATE`]'s order (an infinite obstacle
/// distance, none seen, as the largest finite number): what the runner logs and a replay writes
/// again.
pub fn follower_state_values(telemetry: &Telemetry) -> Vec<f64> {
    vec![
        telemetry.target_height_m,
        telemetry.gait_period_s,
        telemetry.stability_margin_m,
        telemetry.obstacle_distance_m.min(f64::MAX),
    ]
}

/// One robot's channels.
pub struct RobotChannels {
    joints: Channel<JointState>,
    command: Channel<tandem_msgs::JointCommand>,
    imu: Channel<Imu>,
    tick_input: Channel<tandem_msgs::TickInput>,
    lidar: Option<Channel<PointCloud2>>,
    odometry: Channel<Odometry>,
    contacts: Channel<tandem_msgs::FootContacts>,
    wrench: Channel<geo::WrenchStamped>,
    estimated_wrench: Channel<geo::WrenchStamped>,
    follower_state: Channel<Scalars>,
}

/// The scene's channels: `/tf` and `/scene` (see [`crate::scene`]).
pub struct SceneChannels {
    tf: Channel<TFMessage>,
    scene: Channel<MarkerArray>,
}

/// What the simulator knows of one robot at a truth sample.
pub struct Truth<'a> {
    /// Its state.
    pub state: &'a RobotState,
    /// Its feet's contacts and forces.
    pub contacts: &'a FootContacts,
    /// The scripted force on its trunk (G) [N].
    pub force: Vector3<f64>,
    /// That force's moment about the trunk origin (G) [N·m].
    pub torque: Vector3<f64>,
}

/// The log being written.
pub struct Recording {
    log: McapRecorder,
    partial: PathBuf,
    path: PathBuf,
}

fn stamp(t: f64) -> Header {
    Header::new(Time::from_seconds(t), "")
}

fn frame(t: f64, id: &str) -> Header {
    Header::new(Time::from_seconds(t), id)
}

fn quat(q: &nalgebra::UnitQuaternion<f64>) -> geo::Quaternion {
    geo::Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }
}

fn nanos(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

fn odometry(t: f64, state: &RobotState) -> Odometry {
    let c = &state.config;
    Odometry {
        header: frame(t, "world"),
        child_frame_id: "base".into(),
        pose: PoseWithCovariance {
            pose: geo::Pose {
                position: geo::Point { x: c.position.x, y: c.position.y, z: c.position.z },
                orientation: quat(&c.orientation),
            },
            covariance: [0.0; 36],
        },
        twist: TwistWithCovariance {
            twist: geo::Twist {
                linear: vec3(&Vector3::from(state.velocity.fixed_rows::<3>(0))),
                angular: vec3(&Vector3::from(state.velocity.fixed_rows::<3>(3))),
            },
            covariance: [0.0; 36],
        },
    }
}

impl Recording {
    /// Starts `run.mcap.partial` in `out_dir`.
    pub fn create(out_dir: &Path) -> Result<Self, RunError> {
        let partial = out_dir.join("run.mcap.partial");
        Ok(Self { log: McapRecorder::create(&partial)?, partial, path: out_dir.join("run.mcap") })
    }

    /// Feeds the live view `sink` as well: every channel and message of the log.
    pub fn live(&mut self, sink: tandem_shared::live::LiveSink) -> Result<(), RunError> {
        Ok(self.log.live(sink)?)
    }

    /// Robot `name`'s channels, with a LiDAR channel when it has a LiDAR. The channels are
    /// opened in a fixed order, so equal runs write equal files.
    pub fn robot(&mut self, name: &str, lidar: bool) -> Result<RobotChannels, RunError> {
        let topic = |t: &str| format!("/{name}/{t}");
        let truth = |t: &str| format!("/sim/{name}/{t}");
        let log = &mut self.log;
        Ok(RobotChannels {
            joints: log.channel(&topic("joint_states"))?,
            command: log.channel(&topic("joint_command"))?,
            imu: log.channel(&topic("imu"))?,
            tick_input: log.channel(&topic("tick_input"))?,
            lidar: if lidar { Some(log.channel(&topic("lidar"))?) } else { None },
            odometry: log.channel(&truth("odometry"))?,
            contacts: log.channel(&truth("foot_contacts"))?,
            wrench: log.channel(&truth("external_wrench"))?,
            estimated_wrench: log.channel(&topic("estimated_wrench"))?,
            follower_state: log.channel(&topic("follower_state"))?,
        })
    }

    /// The rod's channel, `/sim/rod`.
    pub fn rod_channel(&mut self) -> Result<Channel<Scalars>, RunError> {
        Ok(self.log.channel("/sim/rod")?)
    }

    /// The scene's channels, `/tf` and `/scene`.
    pub fn scene_channels(&mut self) -> Result<SceneChannels, RunError> {
        Ok(SceneChannels { tf: self.log.channel("/tf")?, scene: self.log.channel("/scene")? })
    }

    /// The scene at `t`: the robots' frames and the markers that draw the world.
    pub fn scene(
        &mut self,
        channels: &SceneChannels,
        t: f64,
        frames: &TFMessage,
        markers: &MarkerArray,
    ) -> Result<(), RunError> {
        self.log.write(&channels.tf, nanos(t), frames)?;
        Ok(self.log.write(&channels.scene, nanos(t), markers)?)
    }

    /// The joint readings the robot port took at `t`.
    pub fn joints(
        &mut self,
        robot: &RobotChannels,
        t: f64,
        readings: &JointReadings,
    ) -> Result<(), RunError> {
        Ok(self.log.write(&robot.joints, nanos(t), &robot_port::joint_state(t, readings))?)
    }

    /// The joint command the controller answered at `t`.
    pub fn command(
        &mut self,
        robot: &RobotChannels,
        t: f64,
        command: &JointCommand,
    ) -> Result<(), RunError> {
        let message = robot_port::joint_command_message(t, command);
        Ok(self.log.write(&robot.command, nanos(t), &message)?)
    }

    /// What the controller's tick at `t` took in, exactly (`/NAME/tick_input`, which a replay
    /// runs again).
    pub fn tick_input(
        &mut self,
        robot: &RobotChannels,
        t: f64,
        sensors: &tandem_follower::port::Sensors,
        leader: &tandem_follower::port::LeaderInput,
    ) -> Result<(), RunError> {
        Ok(self.log.write(&robot.tick_input, nanos(t), &robot_port::tick_input(sensors, leader))?)
    }

    /// Records robot `name`'s follower configuration and model (`go2` or a model file), for a
    /// replay to build the same controller.
    pub fn follower(
        &mut self,
        name: &str,
        model: &str,
        config: &tandem_follower::config::FollowerConfig,
    ) -> Result<(), RunError> {
        let metadata = robot_port::follower_metadata(name, model, config);
        Ok(self.log.metadata(robot_port::FOLLOWER_METADATA, metadata)?)
    }

    /// The IMU reading taken at `t`.
    pub fn imu(
        &mut self,
        robot: &RobotChannels,
        t: f64,
        reading: &tandem_follower::port::ImuReading,
    ) -> Result<(), RunError> {
        Ok(self.log.write(&robot.imu, nanos(t), &robot_port::imu(t, reading))?)
    }

    /// The LiDAR cloud taken at `t`, in the LiDAR's frame.
    pub fn lidar(
        &mut self,
        robot: &RobotChannels,
        t: f64,
        points: &[[f32; 3]],
    ) -> Result<(), RunError> {
        let channel = robot.lidar.as_ref().expect("opened for a robot with a LiDAR");
        Ok(self.log.write(channel, nanos(t), &PointCloud2::from_xyz(frame(t, "lidar"), points))?)
    }

    /// The ground truth of one robot at `t`: odometry, foot contacts, the applied wrench.
    pub fn truth(
        &mut self,
        robot: &RobotChannels,
        t: f64,
        truth: &Truth<'_>,
    ) -> Result<(), RunError> {
        let time = nanos(t);
        let log = &mut self.log;
        log.write(&robot.odometry, time, &odometry(t, truth.state))?;
        log.write(
            &robot.contacts,
            time,
            &tandem_msgs::FootContacts {
                header: frame(t, "world"),
                in_contact: truth.contacts.in_contact,
                force: truth.contacts.force.map(|f| vec3(&f)),
            },
        )?;
        log.write(
            &robot.wrench,
            time,
            &geo::WrenchStamped {
                header: frame(t, "world"),
                wrench: geo::Wrench { force: vec3(&truth.force), torque: vec3(&truth.torque) },
            },
        )?;
        Ok(())
    }

    /// The controller's own view at `t`: its estimated wrench and its scalars.
    pub fn estimate(
        &mut self,
        robot: &RobotChannels,
        t: f64,
        telemetry: &Telemetry,
    ) -> Result<(), RunError> {
        let time = nanos(t);
        self.log.write(
            &robot.estimated_wrench,
            time,
            &geo::WrenchStamped {
                header: frame(t, "world"),
                wrench: geo::Wrench {
                    force: vec3(&telemetry.base_force),
                    torque: vec3(&Vector3::zeros()),
                },
            },
        )?;
        self.log.write(
            &robot.follower_state,
            time,
            &Scalars {
                header: stamp(t),
                name: FOLLOWER_STATE.iter().map(|s| s.to_string()).collect(),
                value: follower_state_values(telemetry),
            },
        )?;
        Ok(())
    }

    /// The rod at `t`: its largest joint gap, and the largest hand force so far when a hand
    /// holds it.
    pub fn rod(
        &mut self,
        channel: &Channel<Scalars>,
        t: f64,
        gap_m: f64,
        hand_force_max_n: Option<f64>,
    ) -> Result<(), RunError> {
        let mut names = vec!["joint_gap_max_m".to_string()];
        let mut values = vec![gap_m];
        if let Some(h) = hand_force_max_n {
            names.push("hand_force_max_n".into());
            values.push(h);
        }
        Ok(self.log.write(
            channel,
            nanos(t),
            &Scalars { header: stamp(t), name: names, value: values },
        )?)
    }

    /// Closes the log and gives it its final name; returns that path.
    pub fn finish(self) -> Result<PathBuf, RunError> {
        self.log.finish()?;
        std::fs::rename(&self.partial, &self.path)
            .map_err(|source| RunError::Output { path: self.path.clone(), source })?;
        Ok(self.path)
    }
}
