//! The scenario runner: builds the world a scenario describes, drives each robot's controller
//! through the robot port (joint readings in, joint commands out, with the paper's rate limits
//! and latency), applies scripted forces and the hand, and writes `summary.json`, `run.mcap`
//! and plots (docs/conventions.md, Interface 2).

use crate::controller::{self, Controller, LeaderInput};
use crate::distributed::{FollowerProcess, Team};
use crate::latency::LatencyLine;
use crate::metrics::{Metrics, Stats};
use crate::plots::{self, Series};
use crate::random::Rng;
use crate::rapier_backend::RapierSim;
use crate::remote::VendorCommands;
use crate::scenario::{ControllerSpec, Hand, ScenarioError, ValidScenario};
use crate::sensors::{Gate, ImuSensor, LidarSensor};
use crate::sim::{BodyRef, RodEnd, SimError, Simulator, WorldSpec};
use crate::sim_robot::SimulatedRobot;
use crate::team::TeamTracking;
use crate::tracking::{Tracking, TruthSample};
use nalgebra::{Isometry3, Point3, Rotation2, Translation3, Vector2, Vector3};
use serde::Serialize;
use std::path::{Path, PathBuf};

use std::time::Instant;
use tandem_follower::Configuration;
use tandem_follower::model::RobotModel;
use tandem_follower::port::TickCounters;
use tandem_follower::process::robot_port::{self, vector3 as vec3};
use tandem_leader::script::CommandScript;
use tandem_shared::command::JointCommand;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{self as geo, PoseWithCovariance, TwistWithCovariance};
use tandem_shared::msg::nav_msgs::Odometry;
use tandem_shared::msg::sensor_msgs::{Imu, JointState, PointCloud2};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs::{self, Scalars};
use tandem_shared::recorder::{Channel, McapRecorder, RecorderError};

/// Which physics backend runs the scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// rapier3d (default, pure Rust).
    Rapier,
    /// MuJoCo (optional, behind the `mujoco` feature).
    Mujoco,
}

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The backend.
    pub backend: Backend,
    /// Overrides the scenario's seed.
    pub seed: Option<u64>,
    /// Output folder (created if missing).
    pub out_dir: PathBuf,
    /// Print a progress line to stderr for long runs.
    pub progress: bool,
    /// Run the followers and their leaders as processes over Zenoh (`--distributed`) instead
    /// of in this process.
    pub distributed: Option<crate::distributed::DistributedOptions>,
}

/// Why a run could not complete.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad input: the scenario or something it names (exit 2).
    #[error(transparent)]
    Input(#[from] ScenarioError),
    /// The simulator failed (exit 3).
    #[error(transparent)]
    Simulator(#[from] SimError),
    /// A controller produced an unusable command (exit 3).
    #[error("controller of robot '{robot}' failed at t = {time:.3} s: {problem}")]
    Controller {
        /// Robot name.
        robot: String,
        /// Simulated time.
        time: f64,
        /// What happened.
        problem: String,
    },
    /// The outputs could not be written (exit 3).
    #[error("cannot write outputs: {0}")]
    Output(String),
    /// A plot could not be written (exit 3).
    #[error("cannot write a plot: {0}")]
    Plot(#[from] crate::plots::PlotError),
}

impl RunError {
    /// The process exit code (docs/conventions.md, Interface 2).
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::Input(_) => 2,
            _ => 3,
        }
    }
}

impl From<RecorderError> for RunError {
    fn from(e: RecorderError) -> Self {
        RunError::Output(e.to_string())
    }
}

/// One pass criterion with its outcome.
#[derive(Debug, Clone, Serialize)]
pub struct CriterionResult {
    /// Metric name.
    pub metric: String,
    /// `<`, `<=`, `>` or `>=`.
    pub op: &'static str,
    /// Threshold.
    pub threshold: f64,
    /// The metric's value (null when missing or not finite).
    pub value: Option<f64>,
    /// Whether it holds.
    pub ok: bool,
}

/// Versions of what produced a run.
#[derive(Debug, Clone, Serialize)]
pub struct Versions {
    /// tandem's commit.
    pub tandem: String,
    /// The backend library.
    pub backend: String,
}

/// `summary.json` (docs/conventions.md, Interface 2).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The scenario file's stem.
    pub scenario: String,
    /// The scenario file as given.
    pub scenario_file: String,
    /// `rapier` or `mujoco`.
    pub backend: String,
    /// Seed used.
    pub seed: u64,
    /// Physics time step [s].
    pub dt_s: f64,
    /// Versions.
    pub versions: Versions,
    /// Simulated time [s].
    pub sim_time_s: f64,
    /// Wall-clock time [s].
    pub wall_time_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Whether any robot fell.
    pub fell: bool,
    /// Whether every criterion holds and no robot fell (unless a fall was expected).
    pub passed: bool,
    /// Metric values by name (null when not finite).
    pub metrics: std::collections::BTreeMap<String, Option<f64>>,
    /// The criteria and their outcomes.
    pub criteria: Vec<CriterionResult>,
    /// FNV-1a 64 digest of `run.mcap`: equal for equal seeds.
    pub digest: String,
    /// Each controlled robot's controller counters at the end (ticks, fallbacks, MPC and QP
    /// failures, controlled stops), by robot name; robots whose controller reports none (a PD
    /// stand, motors off) are absent.
    pub controllers: std::collections::BTreeMap<String, TickCounters>,
}

/// The fall rule (docs/conventions.md, Interface 2): trunk origin below 0.15 m, |roll| or
/// |pitch| above 1 rad, or a body other than a foot on the ground.
pub fn has_fallen(config: &Configuration, non_foot_contact: bool) -> bool {
    let (roll, pitch, _) = config.orientation.euler_angles();
    config.position.z < 0.15 || roll.abs() > 1.0 || pitch.abs() > 1.0 || non_foot_contact
}

struct Channels {
    joints: Channel<JointState>,
    command: Channel<tandem_msgs::JointCommand>,
    imu: Channel<Imu>,
    lidar: Option<Channel<PointCloud2>>,
    odometry: Channel<Odometry>,
    contacts: Channel<tandem_msgs::FootContacts>,
    wrench: Channel<geo::WrenchStamped>,
    estimated_wrench: Channel<geo::WrenchStamped>,
    follower_state: Channel<Scalars>,
}

/// Where a robot's velocity commands come from.
enum Commands {
    /// None: it stands.
    None,
    /// Its scenario's script, in the simulator.
    Script(CommandScript),
    /// The leader process that drives it (a distributed run's leader robot).
    Driven(VendorCommands),
}

impl Commands {
    /// The command in force at `t` with its age.
    fn input(&self, t: f64) -> LeaderInput {
        match self {
            Commands::None => LeaderInput::NONE,
            Commands::Script(script) => LeaderInput::fresh(script.command_at(t)),
            Commands::Driven(link) => link.input(t),
        }
    }
}

struct RobotRun {
    name: String,
    prefix: String,
    controller: Box<dyn Controller>,
    control_gate: Gate,
    command: JointCommand,
    port: SimulatedRobot,
    commands: Commands,
    tracking: Tracking,
    lidar: Option<(LidarSensor, Gate)>,
    channels: Channels,
    external_force: Vector3<f64>,
    external_torque: Vector3<f64>,
    height: Stats,
    tilt: Stats,
    speed: Stats,
    lateral_speed: Stats,
    foot_force: Stats,
    fell_at: Option<f64>,
    plot: RobotPlot,
}

/// A robot's signals over time, for its plots: (time [s], value).
#[derive(Default)]
struct RobotPlot {
    height: Vec<(f64, f64)>,
    target_height: Vec<(f64, f64)>,
    velocity: [Vec<(f64, f64)>; 2],
    estimated_velocity: [Vec<(f64, f64)>; 2],
    commanded_velocity: [Vec<(f64, f64)>; 2],
    force: [Vec<(f64, f64)>; 3],
    estimated_force: [Vec<(f64, f64)>; 3],
    feet: Vec<(f64, f64)>,
    stability_margin: Vec<(f64, f64)>,
    gait_period: Vec<(f64, f64)>,
    obstacle_distance: Vec<(f64, f64)>,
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

/// Names of the `follower_state` scalars.
const FOLLOWER_STATE: [&str; 4] =
    ["target_height_m", "gait_period_s", "stability_margin_m", "obstacle_distance_m"];

/// Builds the backend.
pub fn build_simulator(
    backend: Backend,
    world: &WorldSpec,
) -> Result<Box<dyn Simulator>, RunError> {
    match backend {
        Backend::Rapier => Ok(Box::new(RapierSim::new(world)?)),
        #[cfg(feature = "mujoco")]
        Backend::Mujoco => Ok(Box::new(crate::mujoco_backend::MujocoSim::new(world)?)),
        #[cfg(not(feature = "mujoco"))]
        Backend::Mujoco => Err(RunError::Simulator(SimError::Build(
            "the MuJoCo backend is not built into this binary (build with --features mujoco)"
                .into(),
        ))),
    }
}

fn site(model: &RobotModel, name: &str) -> Isometry3<f64> {
    model
        .site(name)
        .filter(|(body, _)| *body == 0)
        .map(|(_, s)| Isometry3::from_parts(Translation3::from(s.position), s.orientation))
        .unwrap_or_else(Isometry3::identity)
}

/// Runs a scenario and writes its outputs.
pub fn run(scenario: &ValidScenario, options: &RunOptions) -> Result<Summary, RunError> {
    let wall = Instant::now();
    let seed = options.seed.unwrap_or(scenario.seed);
    let world = scenario.world();
    let mut sim = build_simulator(options.backend, world)?;
    std::fs::create_dir_all(&options.out_dir)
        .map_err(|e| RunError::Output(format!("{}: {e}", options.out_dir.display())))?;
    let mcap_path = options.out_dir.join("run.mcap");
    let partial = options.out_dir.join("run.mcap.partial");
    let mut log = McapRecorder::create(&partial)?;
    let dt = world.dt;
    let multi = world.robots.len() > 1;
    // Per robot, the leader robot its leader process drives (distributed runs only).
    let drives: Vec<Option<usize>> = match &options.distributed {
        Some(_) => scenario.robots.iter().map(|r| scenario.driven_leader(&r.name)).collect(),
        None => vec![None; scenario.robots.len()],
    };
    let team = match &options.distributed {
        None => None,
        Some(distributed) => {
            let followers: Vec<FollowerProcess<'_>> = scenario
                .robots
                .iter()
                .enumerate()
                .zip(&drives)
                .filter_map(|((i, r), &driven)| match &r.controller {
                    ControllerSpec::Follower { config } => Some(FollowerProcess {
                        name: &r.name,
                        config,
                        script: scenario.script(driven.unwrap_or(i)),
                        drive: driven.map(|j| scenario.robots[j].name.as_str()),
                        duration_s: scenario.duration_s,
                    }),
                    _ => None,
                })
                .collect();
            let team = Team::start(distributed, &followers, &options.out_dir)
                .map_err(|e| RunError::Output(e.to_string()))?;
            Some(team)
        }
    };
    let mut robots = Vec::with_capacity(world.robots.len());
    for (i, spec) in world.robots.iter().enumerate() {
        let scenario_robot = &scenario.robots[i];
        let topic = |t: &str| format!("/{}/{t}", spec.name);
        let truth = |t: &str| format!("/sim/{}/{t}", spec.name);
        // Built once in validation; a fresh one per run, since a controller has state.
        let built = controller::build(&scenario_robot.controller, &spec.model).map_err(|e| {
            RunError::Controller { robot: spec.name.clone(), time: 0.0, problem: e.to_string() }
        })?;
        let controller = match (&team, &scenario_robot.controller) {
            (Some(team), ControllerSpec::Follower { .. }) => {
                let remote = team
                    .remote(&spec.name, built.controller.rate_hz())
                    .map_err(|e| RunError::Output(e.to_string()))?;
                Box::new(remote) as Box<dyn Controller>
            }
            _ => built.controller,
        };
        let port = SimulatedRobot::new(
            i,
            &sim.robot_state(i),
            ImuSensor::new(site(&spec.model, "imu"), world.gravity),
            dt,
            scenario.sensors.noise.clone(),
            Rng::new(seed, 200 + i as u64),
            scenario
                .latency
                .as_ref()
                .map(|l| LatencyLine::new(l, dt, Rng::new(seed, 100 + i as u64))),
        );
        let lidar =
            scenario.sensors.lidar.as_ref().map(|l| {
                (LidarSensor::new(site(&spec.model, "lidar"), l), Gate::new(l.rate_hz, dt))
            });
        let channels = Channels {
            joints: log.channel(&topic("joint_states"))?,
            command: log.channel(&topic("joint_command"))?,
            imu: log.channel(&topic("imu"))?,
            lidar: if lidar.is_some() { Some(log.channel(&topic("lidar"))?) } else { None },
            odometry: log.channel(&truth("odometry"))?,
            contacts: log.channel(&truth("foot_contacts"))?,
            wrench: log.channel(&truth("external_wrench"))?,
            estimated_wrench: log.channel(&topic("estimated_wrench"))?,
            follower_state: log.channel(&topic("follower_state"))?,
        };
        robots.push(RobotRun {
            name: spec.name.clone(),
            prefix: if multi { format!("{}.", spec.name) } else { String::new() },
            control_gate: Gate::new(controller.rate_hz(), dt),
            controller,
            command: JointCommand::OFF,
            port,
            commands: match &team {
                Some(team) if drives.contains(&Some(i)) => Commands::Driven(
                    team.vendor_commands(&spec.name)
                        .map_err(|e| RunError::Output(e.to_string()))?,
                ),
                _ => scenario.script(i).cloned().map_or(Commands::None, Commands::Script),
            },
            tracking: Tracking::new(
                scenario.tracking_after_s(),
                scenario.settle_s(),
                built.averaging_s,
            ),
            lidar,
            channels,
            external_force: Vector3::zeros(),
            external_torque: Vector3::zeros(),
            height: Stats::default(),
            tilt: Stats::default(),
            speed: Stats::default(),
            lateral_speed: Stats::default(),
            foot_force: Stats::default(),
            fell_at: None,
            plot: RobotPlot::default(),
        });
    }
    let rod_channel: Option<Channel<Scalars>> =
        if world.rod.is_some() { Some(log.channel("/sim/rod")?) } else { None };
    let hand: Option<&Hand> =
        scenario.hand.as_ref().filter(|_| matches!(world.rod.map(|r| r.end), Some(RodEnd::Hand)));
    let hand_start = sim.rod_ends().map(|(_, end)| end);
    let rod_weight = world.rod.map_or(0.0, |r| r.mass * world.gravity);
    let force_targets = scenario.force_targets();

    let joint_gate = Gate::new(scenario.sensors.joint_rate_hz, dt);
    let imu_gate = Gate::new(scenario.sensors.imu_rate_hz, dt);
    let truth_gate = Gate::new(scenario.sensors.truth_rate_hz, dt);
    let total_steps = (scenario.duration_s / dt).round() as u64;
    let settle = scenario.settle_s();
    let mut rod_gap = Stats::default();
    let mut team_tracking =
        world.rod.map(|_| TeamTracking::new(scenario.tracking_after_s(), scenario.settle_s()));
    let mut hand_force = Stats::default();
    let mut plot_gap: Vec<(f64, f64)> = Vec::new();
    let mut plot_hand: Vec<(f64, f64)> = Vec::new();
    let mut points: Vec<[f32; 3]> = Vec::new();
    let mut last_progress = Instant::now();
    let mut stop_at: Option<u64> = None;
    let mut step = 0;
    while step < total_steps && stop_at.is_none_or(|s| step < s) {
        let t = step as f64 * dt;
        // The robot port: readings in, commands out, motors apply them.
        for (i, robot) in robots.iter_mut().enumerate() {
            let state = sim.robot_state(i);
            if joint_gate.fires(step) {
                let readings = robot.port.sample_joints(&state);
                log.write(&robot.channels.joints, nanos(t), &robot_port::joint_state(t, readings))?;
            }
            if robot.control_gate.fires(step) {
                let sensors = robot.port.sensors(t);
                let leader = robot.commands.input(t);
                robot.controller.tick(&sensors, &leader, &mut robot.command);
                if let Some(problem) = robot.controller.failure() {
                    return Err(RunError::Controller {
                        robot: robot.name.clone(),
                        time: t,
                        problem,
                    });
                }
                if !robot.command.is_finite() {
                    return Err(RunError::Controller {
                        robot: robot.name.clone(),
                        time: t,
                        problem: "a non-finite joint command".into(),
                    });
                }
                log.write(
                    &robot.channels.command,
                    nanos(t),
                    &robot_port::joint_command_message(t, &robot.command),
                )?;
            }
            robot.port.actuate(sim.as_mut(), &state, step, &robot.command);
            robot.external_force = Vector3::zeros();
            robot.external_torque = Vector3::zeros();
        }
        for (script, target) in scenario.forces.iter().zip(force_targets) {
            let force = script.profile.force_at(t);
            if force == Vector3::zeros() {
                continue;
            }
            let point = sim.body_pose(*target) * Point3::from(Vector3::from(script.point_m));
            sim.add_force(*target, force, point.coords);
            if let BodyRef::Trunk(r) = target {
                let origin = sim.body_pose(*target).translation.vector;
                robots[*r].external_force += force;
                robots[*r].tracking.pushed(t, &force);
                robots[*r].external_torque += (point.coords - origin).cross(&force);
            }
        }
        if let (Some(hand), Some(start), Some((_, end))) = (hand, hand_start, sim.rod_ends()) {
            let (offset, velocity) = hand.path.offset_at(t);
            let end_velocity = sim.point_velocity(BodyRef::Rod, end);
            let force = hand.force((start + offset, velocity), (end, end_velocity), rod_weight);
            sim.add_force(BodyRef::Rod, force, end);
            if t >= settle {
                hand_force.add(force.norm());
            }
        }
        sim.step()?;
        step += 1;
        let t = step as f64 * dt;
        for (i, robot) in robots.iter_mut().enumerate() {
            let state = sim.robot_state(i);
            robot.port.advance_imu(&state, dt);
            if imu_gate.fires(step) {
                let reading = robot.port.sample_imu();
                log.write(&robot.channels.imu, nanos(t), &robot_port::imu(t, reading))?;
            }
            if let Some((lidar, gate)) = &mut robot.lidar
                && gate.fires(step)
            {
                let trunk = sim.body_pose(BodyRef::Trunk(i));
                lidar.scan(sim.as_ref(), &trunk, &mut points);
                robot.controller.lidar(t, &points);
                log.write(
                    robot.channels.lidar.as_ref().expect("lidar channel"),
                    nanos(t),
                    &PointCloud2::from_xyz(frame(t, "lidar"), &points),
                )?;
            }
            if truth_gate.fires(step) {
                let contacts = sim.foot_contacts(i);
                let c = &state.config;
                log.write(
                    &robot.channels.odometry,
                    nanos(t),
                    &Odometry {
                        header: frame(t, "world"),
                        child_frame_id: "base".into(),
                        pose: PoseWithCovariance {
                            pose: geo::Pose {
                                position: geo::Point {
                                    x: c.position.x,
                                    y: c.position.y,
                                    z: c.position.z,
                                },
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
                    },
                )?;
                log.write(
                    &robot.channels.contacts,
                    nanos(t),
                    &tandem_msgs::FootContacts {
                        header: frame(t, "world"),
                        in_contact: contacts.in_contact,
                        force: contacts.force.map(|f| vec3(&f)),
                    },
                )?;
                log.write(
                    &robot.channels.wrench,
                    nanos(t),
                    &geo::WrenchStamped {
                        header: frame(t, "world"),
                        wrench: geo::Wrench {
                            force: vec3(&robot.external_force),
                            torque: vec3(&robot.external_torque),
                        },
                    },
                )?;
                let fell = has_fallen(c, sim.non_foot_ground_contact(i));
                if fell && robot.fell_at.is_none() {
                    robot.fell_at = Some(t);
                    // Keep half a second of the fall in the log, then stop.
                    stop_at.get_or_insert(step + (0.5 / dt) as u64);
                }
                let v = state.world_linear_velocity();
                let feet: f64 = contacts.force.iter().map(|f| f.z).sum();
                if t >= settle && robot.fell_at.is_none() {
                    robot.height.add(c.position.z);
                    robot.tilt.add((c.orientation * Vector3::z()).z.clamp(-1.0, 1.0).acos());
                    robot.speed.add(v.xy().norm());
                    robot.lateral_speed.add(v.y.abs());
                    robot.foot_force.add(feet);
                }
                let command = robot.commands.input(t).command;
                let yaw = c.orientation.euler_angles().2;
                robot.tracking.sample(
                    &TruthSample {
                        time_s: t,
                        position: c.position,
                        velocity: v,
                        yaw,
                        yaw_rate: state.world_angular_velocity().z,
                    },
                    command,
                );
                if let Some(telemetry) = robot.controller.telemetry() {
                    robot.tracking.observe(t, &telemetry, &robot.external_force);
                    log.write(
                        &robot.channels.estimated_wrench,
                        nanos(t),
                        &geo::WrenchStamped {
                            header: frame(t, "world"),
                            wrench: geo::Wrench {
                                force: vec3(&telemetry.base_force),
                                torque: vec3(&Vector3::zeros()),
                            },
                        },
                    )?;
                    log.write(
                        &robot.channels.follower_state,
                        nanos(t),
                        &Scalars {
                            header: stamp(t),
                            name: FOLLOWER_STATE.iter().map(|s| s.to_string()).collect(),
                            value: vec![
                                telemetry.target_height_m,
                                telemetry.gait_period_s,
                                telemetry.stability_margin_m,
                                telemetry.obstacle_distance_m.min(f64::MAX),
                            ],
                        },
                    )?;
                    let plot = &mut robot.plot;
                    for k in 0..3 {
                        plot.estimated_force[k].push((t, telemetry.base_force[k]));
                    }
                    for k in 0..2 {
                        plot.estimated_velocity[k].push((t, telemetry.velocity[k]));
                    }
                    plot.target_height.push((t, telemetry.target_height_m));
                    plot.stability_margin.push((t, telemetry.stability_margin_m));
                    plot.gait_period.push((t, telemetry.gait_period_s));
                    if telemetry.obstacle_distance_m.is_finite() {
                        plot.obstacle_distance.push((t, telemetry.obstacle_distance_m));
                    }
                }
                let plot = &mut robot.plot;
                plot.height.push((t, c.position.z));
                // The command turned into the world frame, to read against the world velocity.
                let commanded = Rotation2::new(yaw) * Vector2::new(command.vx, command.vy);
                for k in 0..2 {
                    plot.velocity[k].push((t, v[k]));
                    plot.commanded_velocity[k].push((t, commanded[k]));
                }
                for k in 0..3 {
                    plot.force[k].push((t, robot.external_force[k]));
                }
                plot.feet.push((t, feet));
            }
        }
        if let Some(channel) = &rod_channel
            && truth_gate.fires(step)
        {
            let gaps = sim.rod_joint_gaps();
            let gap = gaps.iter().copied().fold(0.0, f64::max);
            if t >= settle {
                rod_gap.add(gap);
            }
            plot_gap.push((t, gap));
            let mut names = vec!["joint_gap_max_m".to_string()];
            let mut values = vec![gap];
            if let Some(h) = hand_force.max() {
                names.push("hand_force_max_n".into());
                values.push(h);
            }
            log.write(
                channel,
                nanos(t),
                &Scalars { header: stamp(t), name: names, value: values },
            )?;
        }
        if let (Some(team), Some(rod)) = (&mut team_tracking, &world.rod)
            && truth_gate.fires(step)
        {
            let leader = match rod.end {
                RodEnd::Robot { robot, .. } => Some(sim.robot_state(robot).config.position),
                RodEnd::Hand => {
                    hand.zip(hand_start).map(|(hand, start)| start + hand.path.offset_at(t).0)
                }
            };
            if let Some(leader) = leader {
                let follower = sim.robot_state(rod.robot).config.position;
                team.sample(t, &follower, &leader, sim.rod_mount_force());
            }
        }
        if hand.is_some() && truth_gate.fires(step) {
            plot_hand.push((t, hand_force.max().unwrap_or(0.0)));
        }
        if options.progress && last_progress.elapsed().as_secs_f64() > 2.0 {
            last_progress = Instant::now();
            eprint!(
                "\r{}: {:.1} / {:.1} s simulated ({:.1}× real time)   ",
                scenario.name(),
                t,
                scenario.duration_s,
                t / wall.elapsed().as_secs_f64()
            );
        }
    }
    if options.progress && wall.elapsed().as_secs_f64() > 2.0 {
        eprintln!();
    }
    log.finish()?;
    std::fs::rename(&partial, &mcap_path)
        .map_err(|e| RunError::Output(format!("{}: {e}", mcap_path.display())))?;
    let sim_time = sim.time();
    let wall_time = wall.elapsed().as_secs_f64();

    let mut metrics = Metrics::default();
    for robot in &robots {
        let p = &robot.prefix;
        metrics.set(format!("{p}base_height_mean_m"), robot.height.mean());
        metrics.set(format!("{p}base_height_min_m"), robot.height.min());
        metrics.set(format!("{p}tilt_max_rad"), robot.tilt.max());
        metrics.set(format!("{p}speed_max_mps"), robot.speed.max());
        metrics.set(format!("{p}lateral_speed_max_mps"), robot.lateral_speed.max());
        metrics.set(format!("{p}foot_force_sum_mean_n"), robot.foot_force.mean());
        robot.tracking.write(p, &mut metrics);
    }
    if world.rod.is_some() {
        metrics.set("rod_joint_gap_max_m", rod_gap.max());
    }
    if let Some(team) = &team_tracking {
        team.write(&mut metrics);
    }
    if hand.is_some() {
        metrics.set("hand_force_rms_n", hand_force.rms());
        metrics.set("hand_force_max_n", hand_force.max());
    }
    let fell = robots.iter().any(|r| r.fell_at.is_some());
    metrics.set("fell", Some(f64::from(u8::from(fell))));
    let criteria: Vec<CriterionResult> = scenario
        .parsed_criteria
        .iter()
        .map(|c| {
            let value = metrics.get(&c.metric).flatten();
            CriterionResult {
                metric: c.metric.clone(),
                op: c.op.symbol(),
                threshold: c.threshold,
                value,
                ok: value.is_some_and(|v| c.holds(v)),
            }
        })
        .collect();
    let passed = criteria.iter().all(|c| c.ok) && (!fell || scenario.expect_fall);

    if let Some(team) = team {
        for outcome in team.stop() {
            eprintln!("process {outcome}");
        }
    }
    write_plots(&options.out_dir, &robots, &plot_gap, &plot_hand)?;
    let digest = fnv1a(
        &std::fs::read(&mcap_path)
            .map_err(|e| RunError::Output(format!("{}: {e}", mcap_path.display())))?,
    );
    let summary = Summary {
        scenario: scenario.name(),
        scenario_file: scenario.file.display().to_string(),
        backend: sim.backend().to_string(),
        seed,
        dt_s: dt,
        versions: Versions { tandem: env!("TANDEM_COMMIT").to_string(), backend: sim.version() },
        sim_time_s: sim_time,
        wall_time_s: wall_time,
        real_time_factor: sim_time / wall_time.max(1e-9),
        fell,
        passed,
        metrics: metrics.iter().map(|(k, v)| (k.to_string(), v)).collect(),
        criteria,
        digest: format!("{digest:016x}"),
        controllers: robots
            .iter()
            .filter_map(|r| Some((r.name.clone(), r.controller.telemetry()?.counters)))
            .collect(),
    };
    write_atomically(
        &options.out_dir.join("summary.json"),
        serde_json::to_string_pretty(&summary).expect("serialisable").as_bytes(),
    )?;
    Ok(summary)
}

fn write_plots(
    dir: &Path,
    robots: &[RobotRun],
    gap: &[(f64, f64)],
    hand: &[(f64, f64)],
) -> Result<(), RunError> {
    for robot in robots {
        let p = &robot.plot;
        let name = &robot.name;
        // The paper's figures: height against its TAPS target, the velocity response against
        // the command, each applied force against its estimate.
        plots::stacked(
            &dir.join(format!("{name}_base.svg")),
            &format!("{name}: trunk"),
            &[
                (
                    "height [m]",
                    vec![Series::new("z", &p.height), Series::new("z target", &p.target_height)],
                ),
                (
                    "velocity x (G) [m/s]",
                    vec![
                        Series::new("v_x", &p.velocity[0]),
                        Series::new("v̂_x estimated", &p.estimated_velocity[0]),
                        Series::new("v_x commanded", &p.commanded_velocity[0]),
                    ],
                ),
                (
                    "velocity y (G) [m/s]",
                    vec![
                        Series::new("v_y", &p.velocity[1]),
                        Series::new("v̂_y estimated", &p.estimated_velocity[1]),
                        Series::new("v_y commanded", &p.commanded_velocity[1]),
                    ],
                ),
            ],
        )?;
        let axis = |k: usize, label: &'static str| {
            (
                label,
                vec![
                    Series::new("applied", &p.force[k]),
                    Series::new("estimated", &p.estimated_force[k]),
                ],
            )
        };
        plots::stacked(
            &dir.join(format!("{name}_forces.svg")),
            &format!("{name}: external force on the trunk (G), applied and estimated"),
            &[
                axis(0, "F_x [N]"),
                axis(1, "F_y [N]"),
                axis(2, "F_z [N]"),
                ("ground reaction, sum of normals [N]", vec![Series::new("ΣF_n", &p.feet)]),
            ],
        )?;
        if !p.stability_margin.is_empty() {
            let mut panels = vec![
                ("TAPS stability margin h [m]", vec![Series::new("h", &p.stability_margin)]),
                ("gait period t_g [s]", vec![Series::new("t_g", &p.gait_period)]),
            ];
            if !p.obstacle_distance.is_empty() {
                panels.push((
                    "distance to the nearest obstacle [m]",
                    vec![Series::new("d", &p.obstacle_distance)],
                ));
            }
            plots::stacked(
                &dir.join(format!("{name}_compliance.svg")),
                &format!("{name}: TAPS and CBF"),
                &panels,
            )?;
        }
    }
    if !gap.is_empty() {
        let mut panels = vec![("rod joint gap [m]", vec![Series::new("gap", gap)])];
        if !hand.is_empty() {
            panels.push(("largest hand force so far [N]", vec![Series::new("|F_hand|", hand)]));
        }
        plots::stacked(&dir.join("rod.svg"), "rod", &panels)?;
    }
    Ok(())
}

/// Writes a file through a temporary name, so that a reader never sees half of it.
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| RunError::Output(format!("{}: {e}", path.display())))
}

/// FNV-1a, 64 bits: a stable digest (std's hasher may change between Rust releases).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3))
}
