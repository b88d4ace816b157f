//! The scenario runner: builds the world a scenario describes, drives each robot's controller
//! through the robot port ([`SimulatedRobot`]: joint readings in, joint commands out, with the
//! paper's rate limits and latency), applies scripted forces and the hand, and writes
//! `run.mcap` ([`crate::recording`]), `summary.json` ([`crate::summary`]) and the figures
//! ([`crate::figures`]) (docs/conventions.md, Interface 2).

use crate::admittance_response::AdmittanceResponse;
use crate::clearance::Clearance;
use crate::controller::{self, Controller, ControllerError, LeaderInput, Sensors};
use crate::distributed::{DistributedError, FollowerProcess, Team};
use crate::figures::{self, RobotPlot, RodPlot};
use crate::latency::LatencyLine;
use crate::metrics::{Metrics, Stats, WindowMean};
use crate::random::Rng;
use crate::rapier_backend::RapierSim;
use crate::recording::{Recording, RobotChannels, Truth};
use crate::remote::VendorCommands;
use crate::scenario::{ControllerSpec, Hand, ScenarioError, ValidScenario};
use crate::scene;
use crate::sensors::{Gate, ImuSensor, LidarSensor};
use crate::sim::{
    BodyRef, FootContacts, RobotState, RodEnd, RodSpec, SimError, Simulator, WorldSpec,
};
use crate::sim_robot::SimulatedRobot;
use crate::summary::{CriterionResult, Summary, TrunkStats, Versions, fnv1a};
use crate::team::{TeamSample, TeamTracking};
use crate::tracking::{Tracking, TruthSample};
use crate::twin::SportTwin;
use nalgebra::{Isometry3, Point3, Rotation2, Translation3, Vector2, Vector3};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tandem_follower::Configuration;
use tandem_follower::model::RobotModel;
use tandem_follower::port::{ControllerFailure, Telemetry};
use tandem_leader::script::CommandScript;
use tandem_shared::command::JointCommand;
use tandem_shared::live::LiveServer;
use tandem_shared::msg::tandem_msgs::Scalars;
use tandem_shared::recorder::{Channel, RecorderError};
use tandem_shared::transport::TransportError;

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
    /// A robot's controller could not be built (exit 3).
    #[error("controller of robot '{robot}': {source}")]
    ControllerBuild {
        /// Robot name.
        robot: String,
        /// Why.
        #[source]
        source: ControllerError,
    },
    /// A controller could no longer control (exit 3).
    #[error("controller of robot '{robot}' failed at t = {time:.3} s: {failure}")]
    Controller {
        /// Robot name.
        robot: String,
        /// Simulated time.
        time: f64,
        /// What happened.
        failure: ControllerFailure,
    },
    /// An output file could not be written (exit 3).
    #[error("cannot write {}: {source}", path.display())]
    Output {
        /// The file or folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP log could not be written (exit 3).
    #[error("cannot write the log: {0}")]
    Recorder(#[from] RecorderError),
    /// The processes of a distributed run could not be started (exit 3).
    #[error(transparent)]
    Team(#[from] DistributedError),
    /// A distributed run's link to a process could not be opened (exit 3).
    #[error("the team's link: {0}")]
    Transport(#[from] TransportError),
    /// A follower did not take its robot over in time (exit 3).
    #[error("{robot} was not engaged within {timeout_s} s (see its tandem-follower log)")]
    NotEngaged {
        /// The robot.
        robot: String,
        /// How long the runner waited [s].
        timeout_s: f64,
    },
    /// The Go2 twin could not place its robots (exit 3).
    #[error("--go2-dds: {0}")]
    Twin(String),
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

/// The fall rule (docs/conventions.md, Interface 2): trunk origin below 0.15 m, |roll| or
/// |pitch| above 1 rad, or a body other than a foot on the ground.
pub fn has_fallen(config: &Configuration, non_foot_contact: bool) -> bool {
    let (roll, pitch, _) = config.orientation.euler_angles();
    config.position.z < 0.15 || roll.abs() > 1.0 || pitch.abs() > 1.0 || non_foot_contact
}

/// One robot in the run: its port and controller, where its commands come from, and what is
/// measured and recorded of it.
struct RobotRun {
    name: String,
    prefix: String,
    controller: Box<dyn Controller>,
    control_gate: Gate,
    command: JointCommand,
    port: SimulatedRobot,
    commands: Commands,
    tracking: Tracking,
    response: Option<AdmittanceResponse>,
    lidar: Option<(LidarSensor, Gate)>,
    channels: RobotChannels,
    external_force: Vector3<f64>,
    external_torque: Vector3<f64>,
    /// The controller's telemetry after the last physics step.
    telemetry: Option<Telemetry>,
    /// The weight of what rides on the trunk beyond what the controller's model carries (an
    /// undeclared payload), along −z [N]: an external force the estimator should see.
    unmodelled_weight: Vector3<f64>,
    trunk: TrunkStats,
    /// |CBF distance − true base distance| while the CBF sees an obstacle.
    obstacle_error: Stats,
    /// The true base distance to the nearest box or robot.
    base_distance: Stats,
    fell_at: Option<f64>,
    plot: RobotPlot,
}

/// Where a robot's velocity commands come from.
pub(crate) enum Commands {
    /// None: it stands.
    None,
    /// Its scenario's script, in the simulator.
    Script(CommandScript),
    /// The leader process that drives it (a distributed run's leader robot).
    Driven(VendorCommands),
    /// The leader process that drives it as a Go2 in sport mode (a twin run's leader robot).
    Sport(Box<SportTwin>),
}

impl Commands {
    /// The command in force at `t` with its age.
    fn input(&self, t: f64) -> LeaderInput {
        match self {
            Commands::None => LeaderInput::NONE,
            Commands::Script(script) => LeaderInput::fresh(script.command_at(t)),
            Commands::Driven(link) => link.input(t),
            Commands::Sport(twin) => twin.input(),
        }
    }
}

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
    run_watched(scenario, options, None)
}

/// A live view a run feeds ([`run_live`]).
pub struct Live<'a> {
    /// The server; the run's log feeds its sink.
    pub server: &'a mut LiveServer,
    /// Set (by SIGINT, say) to stop waiting for a viewer, or to end the run early: the log, the
    /// plots and the summary are still written, of what ran.
    pub stop: &'a AtomicBool,
}

/// As [`run`], also serving the log to a live view: once every channel is advertised, the run
/// waits for a client to subscribe (printing the address), then runs at real time (the
/// simulation's clock paced to the wall's), so that a person watches it as it happens.
/// Everything written is what [`run`] writes, bit for bit.
pub fn run_live(
    scenario: &ValidScenario,
    options: &RunOptions,
    live: Live<'_>,
) -> Result<Summary, RunError> {
    run_watched(scenario, options, Some(live))
}

/// Waits for a live view's first subscription, or `stop`; false if stopped.
fn wait_for_viewer(live: &Live<'_>) -> bool {
    eprintln!("live view at {}: waiting for a Foxglove client to subscribe", live.server.url());
    while live.server.subscriptions() == 0 {
        if live.stop.load(Ordering::Relaxed) {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // A client subscribes to its channels one message after another: a moment for the rest.
    std::thread::sleep(Duration::from_millis(300));
    true
}

fn run_watched(
    scenario: &ValidScenario,
    options: &RunOptions,
    mut live: Option<Live<'_>>,
) -> Result<Summary, RunError> {
    let wall = Instant::now();
    let seed = options.seed.unwrap_or(scenario.seed);
    let twin = options.distributed.as_ref().is_some_and(|d| d.go2_dds.is_some());
    // A Go2 is engaged lying down: the twin's followers start so, and stand up themselves.
    let lying_world = twin.then(|| crate::twin::lying_world(scenario)).transpose()?;
    let world = lying_world.as_ref().unwrap_or(scenario.world());
    let mut sim = build_simulator(options.backend, world)?;
    std::fs::create_dir_all(&options.out_dir)
        .map_err(|source| RunError::Output { path: options.out_dir.clone(), source })?;
    let mut log = Recording::create(&options.out_dir)?;
    if let Some(sink) = live.as_mut().and_then(|live| live.server.sink()) {
        log.live(sink)?;
    }
    let dt = world.dt;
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
            Some(Team::start(distributed, &followers, &options.out_dir)?)
        }
    };
    let mut robots = Vec::with_capacity(world.robots.len());
    for i in 0..world.robots.len() {
        let robot =
            RobotRun::new(scenario, i, sim.as_ref(), seed, team.as_ref(), &drives, &mut log)?;
        robots.push(robot);
    }
    let mut rod = RodRun::new(scenario, sim.as_ref(), &mut log)?;
    let scene = SceneRun::new(world, &mut log, dt)?;
    // The physics steps before the scenario's clock, which the motors' latency lines go on
    // counting from (0 unless a twin's followers engage).
    let engage_steps = if twin { engage(&mut robots, sim.as_mut(), &mut rod, dt)? } else { 0 };
    let mut clearance = Clearance::new(world, rod.person_direction());
    let mut configs: Vec<Configuration> =
        (0..robots.len()).map(|i| sim.robot_state(i).config).collect();
    let mut fallen = vec![false; robots.len()];
    let force_targets = scenario.force_targets();

    let joint_gate = Gate::new(scenario.sensors.joint_rate_hz, dt);
    let imu_gate = Gate::new(scenario.sensors.imu_rate_hz, dt);
    let truth_gate = Gate::new(scenario.sensors.truth_rate_hz, dt);
    let total_steps = (scenario.duration_s / dt).round() as u64;
    let settle = scenario.settle_s();
    let mut points: Vec<[f32; 3]> = Vec::new();
    let mut last_progress = Instant::now();
    let mut stop_at: Option<u64> = None;
    let mut step = 0;
    let watched = live.as_ref().is_none_or(wait_for_viewer);
    let paced_from = Instant::now();
    let stopped = || live.as_ref().is_some_and(|live| live.stop.load(Ordering::Relaxed));
    while watched && step < total_steps && stop_at.is_none_or(|s| step < s) && !stopped() {
        let t = step as f64 * dt;
        if live.is_some() {
            // Real time for the viewer: never ahead of the wall clock.
            let ahead = t - paced_from.elapsed().as_secs_f64();
            if ahead > 1e-3 {
                std::thread::sleep(Duration::from_secs_f64(ahead));
            }
        }
        // The robot port: readings in, commands out, motors apply them.
        for (i, robot) in robots.iter_mut().enumerate() {
            let state = sim.robot_state(i);
            if joint_gate.fires(step) {
                let readings = robot.port.sample_joints(&state);
                log.joints(&robot.channels, t, readings)?;
            }
            if robot.control_gate.fires(step) {
                let (sensors, leader) = robot.control(t, &state)?;
                log.tick_input(&robot.channels, t, &sensors, &leader)?;
                log.command(&robot.channels, t, &robot.command)?;
            }
            robot.port.actuate(sim.as_mut(), &state, engage_steps + step, &robot.command);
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
        rod.apply_hand(sim.as_mut(), t, t >= settle);
        sim.step()?;
        step += 1;
        let t = step as f64 * dt;
        for (i, robot) in robots.iter_mut().enumerate() {
            let state = sim.robot_state(i);
            robot.port.advance_imu(&state, dt);
            if imu_gate.fires(step) {
                let reading = robot.port.sample_imu();
                log.imu(&robot.channels, t, reading)?;
            }
            if let Some((lidar, gate)) = &mut robot.lidar
                && gate.fires(step)
            {
                let trunk = sim.body_pose(BodyRef::Trunk(i));
                lidar.scan(sim.as_ref(), &trunk, &mut points);
                // The cloud's time is its stamp's, as a robot's cloud over the wire gives it, so
                // that a replay of the log hands the controller the very same time.
                let stamp = tandem_shared::msg::builtin_interfaces::Time::from_seconds(t);
                robot.controller.lidar(stamp.to_seconds(), &points);
                log.lidar(&robot.channels, t, &points)?;
            }
            let contacts = sim.foot_contacts(i);
            if robot.measure(t, &state, &contacts, sim.non_foot_ground_contact(i), settle) {
                // Keep half a second of the fall in the log, then stop.
                stop_at.get_or_insert(step + (0.5 / dt) as u64);
            }
            if truth_gate.fires(step) {
                robot.record(&mut log, t, &state, &contacts)?;
            }
            configs[i] = state.config;
            fallen[i] = robot.fell_at.is_some();
        }
        clearance.step(&configs, rod.hand_point(t), &fallen);
        for (i, robot) in robots.iter_mut().enumerate() {
            robot.judge_obstacle_distance(clearance.base_distance(i));
        }
        rod.measure(sim.as_ref(), t, t >= settle);
        if truth_gate.fires(step) {
            rod.record(&mut log, t)?;
        }
        if scene.gate.fires(step) {
            scene.record(&mut log, t, sim.as_ref(), &clearance, &robots)?;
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
    let mcap_path = log.finish()?;
    // The scenario's time: a twin's engaging, before it, is not part of the run.
    let sim_time = step as f64 * dt;
    let wall_time = wall.elapsed().as_secs_f64();
    if let Some(team) = team {
        for outcome in team.stop() {
            eprintln!("process {outcome}");
        }
    }
    let plots: Vec<(&str, &RobotPlot)> =
        robots.iter().map(|r| (r.name.as_str(), &r.plot)).collect();
    figures::write(&options.out_dir, &plots, &rod.plot)?;

    let mut metrics = Metrics::default();
    for robot in &robots {
        robot.trunk.write(&robot.prefix, &mut metrics);
        robot.tracking.write(&robot.prefix, &mut metrics);
        if let Some(response) = &robot.response {
            response.write(&robot.prefix, &mut metrics);
        }
        if robot.base_distance.min().is_some() {
            metrics.set(format!("{}min_base_distance_m", robot.prefix), robot.base_distance.min());
        }
        if robot.obstacle_error.max().is_some() {
            let name = format!("{}obstacle_distance_error_max_m", robot.prefix);
            metrics.set(name, robot.obstacle_error.max());
        }
    }
    let prefixes: Vec<String> = robots.iter().map(|r| r.prefix.clone()).collect();
    clearance.write(&prefixes, &mut metrics);
    rod.write(&mut metrics);
    let fell = robots.iter().any(|r| r.fell_at.is_some());
    metrics.set("fell", Some(f64::from(u8::from(fell))));
    let criteria = CriterionResult::judge(&scenario.parsed_criteria, &metrics);
    let passed = criteria.iter().all(|c| c.ok) && (!fell || scenario.expect_fall);
    let log_bytes = std::fs::read(&mcap_path)
        .map_err(|source| RunError::Output { path: mcap_path.clone(), source })?;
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
        digest: format!("{:016x}", fnv1a(&log_bytes)),
        controllers: robots
            .iter()
            .filter_map(|r| Some((r.name.clone(), r.controller.telemetry()?.counters)))
            .collect(),
    };
    summary.write(&options.out_dir)?;
    Ok(summary)
}

/// The run's scene in the log ([`scene`]): what it needs besides the robots and the world.
struct SceneRun {
    channels: crate::recording::SceneChannels,
    gate: Gate,
    /// The rod's radius and the robot it is mounted on, when there is one.
    rod: Option<(f64, usize)>,
}

impl SceneRun {
    fn new(world: &WorldSpec, log: &mut Recording, dt: f64) -> Result<Self, RunError> {
        Ok(Self {
            channels: log.scene_channels()?,
            gate: Gate::new(SCENE_RATE_HZ, dt),
            rod: world.rod.as_ref().map(|r| (r.radius, r.robot)),
        })
    }

    /// The scene at `t`: each robot's true frame and forces, its CBF's view, and the world's
    /// shapes as the clearance placed them this step.
    fn record(
        &self,
        log: &mut Recording,
        t: f64,
        sim: &dyn Simulator,
        clearance: &Clearance,
        robots: &[RobotRun],
    ) -> Result<(), RunError> {
        let poses: Vec<(&str, Isometry3<f64>)> = (0..robots.len())
            .map(|i| (robots[i].name.as_str(), sim.body_pose(BodyRef::Trunk(i))))
            .collect();
        // The true force on each trunk: the scripted one, and the rod's on its mount robot.
        let rod_force = sim.rod_mount_force().unwrap_or_default();
        let forces: Vec<scene::RobotForces<'_>> = robots
            .iter()
            .zip(&poses)
            .enumerate()
            .map(|(i, (r, (name, trunk)))| scene::RobotForces {
                name,
                origin: trunk.translation.vector,
                applied: r.external_force
                    + if self.rod.is_some_and(|(_, mount)| mount == i) {
                        rod_force
                    } else {
                        Vector3::zeros()
                    },
                estimated: r.telemetry.as_ref().map(|t| t.base_force),
                obstacle: r.telemetry.as_ref().filter(|t| t.obstacle_distance_m.is_finite()).map(
                    |t| {
                        let d = t.obstacle_distance_m * t.obstacle_direction;
                        (Vector3::new(d.x, d.y, 0.0), t.barrier_h_m)
                    },
                ),
            })
            .collect();
        let rod_line = sim.rod_ends().zip(self.rod).map(|((a, b), (radius, _))| (a, b, radius));
        let markers = scene::markers(t, clearance.shapes(), rod_line, &forces);
        log.scene(&self.channels, t, &scene::frames(t, &poses), &markers)
    }
}

/// How often the scene (`/tf`, `/scene`) is logged [Hz]: smooth to watch, a fraction of
/// the log's size at the truth rate.
const SCENE_RATE_HZ: f64 = 20.0;

/// The gains a robot holds its pose with while the others engage: the Go2 SDK's stand
/// example's.
const HOLD_KP: f64 = 60.0;
const HOLD_KD: f64 = 5.0;

/// Runs the robots before the scenario's clock starts, until every controller has taken its
/// robot over ([`Controller::ready`]): a twin's follower process releases the vendor
/// controller and stands its robot up. Nothing is logged or measured; the clock stays at 0.
/// Returns the physics steps it ran.
fn engage(
    robots: &mut [RobotRun],
    sim: &mut dyn Simulator,
    rod: &mut RodRun,
    dt: f64,
) -> Result<u64, RunError> {
    let deadline = Instant::now() + crate::remote::STARTUP_TIMEOUT;
    // The others (a vendor-controlled leader robot) hold their initial pose meanwhile, as a
    // robot held still by its own controller: theirs start with the scenario's clock.
    let holds: Vec<Option<JointCommand>> = robots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            r.controller.ready().then(|| {
                let joints = sim.robot_state(i).config.joints;
                JointCommand {
                    position: joints.into(),
                    kp: [HOLD_KP; 12],
                    kd: [HOLD_KD; 12],
                    ..JointCommand::OFF
                }
            })
        })
        .collect();
    let mut step = 0;
    while !robots.iter().all(|r| r.controller.ready()) {
        if Instant::now() > deadline {
            let robot = robots.iter().find(|r| !r.controller.ready()).map(|r| r.name.clone());
            return Err(RunError::NotEngaged {
                robot: robot.unwrap_or_default(),
                timeout_s: crate::remote::STARTUP_TIMEOUT.as_secs_f64(),
            });
        }
        for (i, robot) in robots.iter_mut().enumerate() {
            let state = sim.robot_state(i);
            robot.port.sample_joints(&state);
            match &holds[i] {
                Some(hold) => robot.command = *hold,
                None if robot.control_gate.fires(step) => {
                    robot.control(0.0, &state)?;
                }
                None => {}
            }
            robot.port.actuate(sim, &state, step, &robot.command);
        }
        rod.apply_hand(sim, 0.0, false);
        sim.step()?;
        step += 1;
        for (i, robot) in robots.iter_mut().enumerate() {
            robot.port.advance_imu(&sim.robot_state(i), dt);
            robot.port.sample_imu();
        }
    }
    Ok(step)
}

impl RobotRun {
    /// Robot `i` of `scenario` at the simulator's initial state: its controller (in this
    /// process, or its follower process in `team`), port, command source and channels.
    fn new(
        scenario: &ValidScenario,
        i: usize,
        sim: &dyn Simulator,
        seed: u64,
        team: Option<&Team>,
        drives: &[Option<usize>],
        log: &mut Recording,
    ) -> Result<Self, RunError> {
        let world = scenario.world();
        let (spec, scenario_robot, dt) = (&world.robots[i], &scenario.robots[i], world.dt);
        // Built once in validation; a fresh one per run, since a controller has state.
        let built = controller::build(&scenario_robot.controller, &spec.model)
            .map_err(|source| RunError::ControllerBuild { robot: spec.name.clone(), source })?;
        let controller = match (team, &scenario_robot.controller) {
            (Some(team), ControllerSpec::Follower { .. }) => {
                // Its index among the followers, the processes the team started.
                let index = scenario.robots[..i]
                    .iter()
                    .filter(|r| matches!(r.controller, ControllerSpec::Follower { .. }))
                    .count();
                team.remote(&spec.name, index, built.controller.rate_hz())?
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
        let payload_kg: f64 = spec.payloads.iter().map(|p| p.mass).sum();
        if let Some(config) = &built.config {
            let model = match scenario_robot.model.as_str() {
                "go2" => "go2".to_string(),
                file => scenario.resolve(file).display().to_string(),
            };
            log.follower(&spec.name, &model, config)?;
        }
        let commands = match team {
            Some(team) if drives.contains(&Some(i)) => {
                // The follower that drives it, by its index among the followers.
                let driver = drives.iter().position(|d| *d == Some(i)).unwrap_or_default();
                let index = scenario.robots[..driver]
                    .iter()
                    .filter(|r| matches!(r.controller, ControllerSpec::Follower { .. }))
                    .count();
                team.vendor_robot(&spec.name, index)?
            }
            _ => scenario.script(i).cloned().map_or(Commands::None, Commands::Script),
        };
        Ok(Self {
            name: spec.name.clone(),
            prefix: if world.robots.len() > 1 { format!("{}.", spec.name) } else { String::new() },
            control_gate: Gate::new(controller.rate_hz(), dt),
            controller,
            command: JointCommand::OFF,
            port,
            commands,
            tracking: Tracking::new(
                scenario.tracking_after_s(),
                scenario.settle_s(),
                built.averaging_s,
            ),
            response: built.admittance.map(|law| {
                let weight = (spec.model.total_mass() + payload_kg) * world.gravity;
                AdmittanceResponse::new(law, weight, scenario.tracking_after_s(), built.averaging_s)
            }),
            channels: log.robot(&spec.name, lidar.is_some())?,
            lidar,
            external_force: Vector3::zeros(),
            external_torque: Vector3::zeros(),
            telemetry: None,
            unmodelled_weight: Vector3::new(
                0.0,
                0.0,
                -(payload_kg - built.declared_payload_kg) * world.gravity,
            ),
            trunk: TrunkStats::default(),
            obstacle_error: Stats::default(),
            base_distance: Stats::default(),
            fell_at: None,
            plot: RobotPlot::default(),
        })
    }

    /// One controller tick at `t` on the port's sensors and the leader's command, which it
    /// returns (for the log); a controller that can no longer control, or answers with a
    /// non-finite command, ends the run.
    fn control(&mut self, t: f64, state: &RobotState) -> Result<(Sensors, LeaderInput), RunError> {
        if let Commands::Sport(twin) = &mut self.commands {
            twin.publish(t, state).map_err(|e| {
                RunError::Team(crate::distributed::DistributedError::Twin(e.into()))
            })?;
        }
        let sensors = self.port.sensors(t);
        let leader = self.commands.input(t);
        self.controller.tick(&sensors, &leader, &mut self.command);
        let failure = match self.controller.failure() {
            Some(failure) => Some(failure),
            None => (!self.command.is_finite()).then_some(ControllerFailure::NonFiniteCommand),
        };
        match failure {
            Some(failure) => {
                Err(RunError::Controller { robot: self.name.clone(), time: t, failure })
            }
            None => Ok((sensors, leader)),
        }
    }

    /// The truth after a physics step at `t`: measured (after `settle_s`, before a fall) and
    /// tracked with the controller's own view, every step, so that no metric aliases with the
    /// gait. Returns whether the robot has just fallen.
    fn measure(
        &mut self,
        t: f64,
        state: &RobotState,
        contacts: &FootContacts,
        non_foot_contact: bool,
        settle_s: f64,
    ) -> bool {
        let c = &state.config;
        let fell = self.fell_at.is_none() && has_fallen(c, non_foot_contact);
        if fell {
            self.fell_at = Some(t);
        }
        if t >= settle_s && self.fell_at.is_none() {
            self.trunk.add(state, foot_force_sum(contacts));
        }
        let (velocity, yaw) = (state.world_linear_velocity(), c.orientation.euler_angles().2);
        self.tracking.sample(
            &TruthSample {
                time_s: t,
                position: c.position,
                velocity,
                yaw,
                yaw_rate: state.world_angular_velocity().z,
            },
            self.commands.input(t).command,
        );
        if let Some(response) = &mut self.response {
            response.sample(t, &self.external_force, yaw, &velocity);
        }
        self.telemetry = self.controller.telemetry();
        if let Some(telemetry) = &self.telemetry {
            let load = self.external_force + self.unmodelled_weight;
            self.tracking.observe(t, telemetry, &load, c.position.z);
        }
        fell
    }

    /// Scores the CBF's distance to the obstacle, while it sees one, against the true distance
    /// from the trunk origin to the nearest box or robot after this step.
    fn judge_obstacle_distance(&mut self, truth: Option<f64>) {
        if let Some(truth) = truth
            && self.fell_at.is_none()
        {
            self.base_distance.add(truth);
        }
        if let (Some(telemetry), Some(truth)) = (&self.telemetry, truth)
            && telemetry.obstacle_distance_m.is_finite()
            && self.fell_at.is_none()
        {
            self.obstacle_error.add((telemetry.obstacle_distance_m - truth).abs());
        }
    }

    /// A truth sample at `t`, at the log's truth rate (after [`RobotRun::measure`]): recorded,
    /// and plotted with the controller's own view.
    fn record(
        &mut self,
        log: &mut Recording,
        t: f64,
        state: &RobotState,
        contacts: &FootContacts,
    ) -> Result<(), RunError> {
        let truth =
            Truth { state, contacts, force: self.external_force, torque: self.external_torque };
        log.truth(&self.channels, t, &truth)?;
        if let Some(telemetry) = &self.telemetry {
            log.estimate(&self.channels, t, telemetry)?;
            self.plot.estimate(t, telemetry);
        }
        let c = &state.config;
        let command = self.commands.input(t).command;
        // The command turned into the world frame, to read against the world velocity.
        let yaw = c.orientation.euler_angles().2;
        let commanded = Rotation2::new(yaw) * Vector2::new(command.vx, command.vy);
        let v = state.world_linear_velocity();
        self.plot.truth(
            t,
            c.position.z,
            &v,
            &commanded,
            &self.external_force,
            foot_force_sum(contacts),
        );
        Ok(())
    }
}

/// The sum of the feet's normal forces [N].
fn foot_force_sum(contacts: &FootContacts) -> f64 {
    contacts.force.iter().map(|f| f.z).sum()
}

/// The window over which the far joint's force on a leader robot is averaged [s].
const FAR_FORCE_AVERAGING_S: f64 = 0.05;

/// The rod and what holds its far end: the hand's force, the rod's joint gap, and the team's
/// tracking of its leader (a robot or the hand).
struct RodRun<'a> {
    channel: Option<Channel<Scalars>>,
    rod: Option<RodSpec>,
    hand: Option<&'a Hand>,
    hand_start: Option<Vector3<f64>>,
    rod_weight_n: f64,
    gap: Stats,
    last_gap: f64,
    hand_force: Stats,
    /// The force the leader (hand or far robot) put on the rod's far end in the last step.
    leader_force: Option<Vector3<f64>>,
    /// The rod centre's velocity after the last step, for its acceleration.
    rod_velocity: Option<Vector3<f64>>,
    far_force: WindowMean<Vector3<f64>>,
    dt: f64,
    team: Option<TeamTracking>,
    plot: RodPlot,
}

impl<'a> RodRun<'a> {
    /// The rod of `scenario`, if it has one, with its channel.
    fn new(
        scenario: &'a ValidScenario,
        sim: &dyn Simulator,
        log: &mut Recording,
    ) -> Result<Self, RunError> {
        let world = scenario.world();
        Ok(Self {
            channel: if world.rod.is_some() { Some(log.rod_channel()?) } else { None },
            rod: world.rod,
            hand: scenario
                .hand
                .as_ref()
                .filter(|_| matches!(world.rod.map(|r| r.end), Some(RodEnd::Hand))),
            hand_start: sim.rod_ends().map(|(_, end)| end),
            rod_weight_n: world.rod.map_or(0.0, |r| r.mass * world.gravity),
            gap: Stats::default(),
            last_gap: 0.0,
            hand_force: Stats::default(),
            leader_force: None,
            rod_velocity: None,
            far_force: WindowMean::new(FAR_FORCE_AVERAGING_S, Vector3::zeros()),
            dt: world.dt,
            team: world
                .rod
                .map(|_| TeamTracking::new(scenario.tracking_after_s(), scenario.settle_s())),
            plot: RodPlot::default(),
        })
    }

    /// The hand's force on the rod's far end at `t` (counted once `measured`).
    fn apply_hand(&mut self, sim: &mut dyn Simulator, t: f64, measured: bool) {
        if let (Some(hand), Some(start), Some((_, end))) =
            (self.hand, self.hand_start, sim.rod_ends())
        {
            let (offset, velocity) = hand.path.offset_at(t);
            let end_velocity = sim.point_velocity(BodyRef::Rod, end);
            let force =
                hand.force((start + offset, velocity), (end, end_velocity), self.rod_weight_n);
            sim.add_force(BodyRef::Rod, force, end);
            self.leader_force = Some(force);
            if measured {
                self.hand_force.add(force.norm());
            }
        }
    }

    /// Where the hand holding the rod's far end is at `t` (its path's point), if one does.
    fn hand_point(&self, t: f64) -> Option<Vector3<f64>> {
        self.hand.zip(self.hand_start).map(|(hand, start)| start + hand.path.offset_at(t).0)
    }

    /// The rod's horizontal direction from its mount at the start, when a hand holds it: the
    /// side of the hand the person stands on.
    fn person_direction(&self) -> Option<Vector3<f64>> {
        self.hand.and(self.rod).map(|rod| rod.direction)
    }

    /// The truth after a physics step at `t` (measured once `measured`): the joint gap and the
    /// team's tracking of its leader, every step.
    fn measure(&mut self, sim: &dyn Simulator, t: f64, measured: bool) {
        if self.channel.is_some() {
            self.last_gap = sim.rod_joint_gaps().iter().copied().fold(0.0, f64::max);
            if measured {
                self.gap.add(self.last_gap);
            }
        }
        if let Some(rod) = self.rod {
            let leader = match rod.end {
                RodEnd::Robot { robot, .. } => Some(sim.robot_state(robot).config.position),
                RodEnd::Hand => self.hand_point(t),
            };
            let rod_ends = sim.rod_ends();
            let mount_force = sim.rod_mount_force();
            if let (RodEnd::Robot { .. }, Some((mount, far))) = (rod.end, rod_ends) {
                // The far joint's force on the rod, from the rod's own momentum:
                // m a = F_far − F_mount + m g, F_mount the mount joint's force on the trunk.
                let velocity = sim.point_velocity(BodyRef::Rod, 0.5 * (mount + far));
                let acceleration = self.rod_velocity.map(|v| (velocity - v) / self.dt);
                self.rod_velocity = Some(velocity);
                let far = acceleration
                    .zip(mount_force)
                    .map(|(a, f)| a * rod.mass + f + Vector3::new(0.0, 0.0, self.rod_weight_n));
                // Averaged over FAR_FORCE_AVERAGING_S: the joint solver's step-to-step jitter
                // is no one's effort.
                self.leader_force = far.map(|f| self.far_force.add(t, f));
            }
            if let (Some(team), Some(leader)) = (&mut self.team, leader) {
                team.sample(
                    t,
                    &TeamSample {
                        follower: sim.robot_state(rod.robot).config.position,
                        leader,
                        rod_force: mount_force,
                        rod_ends,
                        leader_force: self.leader_force,
                    },
                );
            }
        }
    }

    /// A sample at `t`, at the log's truth rate: the joint gap recorded and plotted.
    fn record(&mut self, log: &mut Recording, t: f64) -> Result<(), RunError> {
        if let Some(channel) = &self.channel {
            self.plot.gap.push((t, self.last_gap));
            log.rod(channel, t, self.last_gap, self.hand_force.max())?;
        }
        if self.hand.is_some() {
            self.plot.hand.push((t, self.hand_force.max().unwrap_or(0.0)));
        }
        Ok(())
    }

    /// The rod's metrics.
    fn write(&self, metrics: &mut Metrics) {
        if self.rod.is_some() {
            metrics.set("rod_joint_gap_max_m", self.gap.max());
        }
        if let Some(team) = &self.team {
            team.write(metrics);
        }
        if self.hand.is_some() {
            metrics.set("hand_force_rms_n", self.hand_force.rms());
            metrics.set("hand_force_max_n", self.hand_force.max());
        }
    }
}
