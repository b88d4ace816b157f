//! `tandem-scenarios replay LOG.mcap --out DIR`: the follower's tick run again, open loop, on a
//! recorded log's inputs, with the log's configuration or another one, so that a trial is
//! re-analysed with other parameters without running it again.
//!
//! **What a replayable log holds**, per robot `NAME`, in file order:
//!
//! * `/NAME/tick_input` (`tandem_msgs/TickInput`): every tick's sensors and the leader's command
//!   with its age, exactly as the tick took them in;
//! * `/NAME/lidar` (`sensor_msgs/PointCloud2`): every cloud handed to the controller, where it
//!   was handed over (before the tick that first used it);
//! * the metadata record `tandem.follower` (robot, model, the whole configuration as TOML).
//!
//! `tandem-scenarios run` writes all three for every follower it runs in its own process;
//! `tandem-follower run --record FILE` (with `--record-every 1`, the default) writes the first
//! and the last (its clouds are not recorded yet, so a replay of it runs without obstacles).
//!
//! **What a replay writes** (`DIR/run.mcap`, `DIR/summary.json`, `DIR/NAME_replay.svg`): the
//! replayed `/NAME/joint_command` at each recorded tick, and the replayed `/NAME/estimated_wrench`
//! and `/NAME/follower_state` wherever the log holds them (the log's headers kept, the values the
//! replay's): with the log's own configuration, the runner's log is reproduced bit for bit. The
//! inputs and the log's ground truth (`/sim/NAME/external_wrench`, `/sim/NAME/odometry`) are
//! copied, so that the replay opens in Foxglove on its own. The summary compares the replay with
//! the log (commands and estimates, identical or how far apart) and, where the log has ground
//! truth, scores both estimates against the true external force.
//!
//! The controller runs as the log ran it, with two exceptions: a follower recording's robot
//! clock resets (the follower then starts a new controller) are not replayed, and the
//! follower's MPC, solved on its own thread on a robot, is solved in the tick here.

pub mod log;

use crate::metrics::Stats;
use crate::plots::{self, Series};
use crate::runner::RunError;
use log::{Log, LogError, LogMessage};
use nalgebra::Vector3;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tandem_follower::config::{ConfigError, FollowerConfig};
use tandem_follower::controller::{Follower, FollowerError};
use tandem_follower::model::RobotModel;
use tandem_follower::port::Controller;
use tandem_follower::process::robot_port::{self, FOLLOWER_METADATA};
use tandem_shared::command::JointCommand;
use tandem_shared::msg::Message;
use tandem_shared::msg::geometry_msgs::WrenchStamped;
use tandem_shared::msg::nav_msgs::Odometry;
use tandem_shared::msg::sensor_msgs::PointCloud2;
use tandem_shared::msg::tandem_msgs::{self, Scalars, TickInput};
use tandem_shared::recorder::{Channel, McapRecorder};

/// What to replay, and how.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The recorded log.
    pub log: PathBuf,
    /// Where the replay's files go (created if missing).
    pub out_dir: PathBuf,
    /// A configuration file over the log's (the follower's `--config` format).
    pub config: Option<PathBuf>,
    /// Configuration values over that, `KEY=VALUE` (the follower's `--set`).
    pub overrides: Vec<String>,
}

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The log cannot be read (exit 2).
    #[error(transparent)]
    Log(#[from] LogError),
    /// The log has no ticks to replay (exit 2).
    #[error(
        "{}: not replayable: it has no /NAME/tick_input topic. A replayable log holds, per \
         robot, /NAME/tick_input (every tick's sensors and leader command with its age) and \
         /NAME/lidar (every cloud the controller took); `tandem-scenarios run` writes them, and \
         `tandem-follower run --record` writes the ticks",
        path.display()
    )]
    NotReplayable {
        /// The log.
        path: PathBuf,
    },
    /// A topic the replay reads holds another type (exit 2).
    #[error("{}: {topic} holds {found}, expected {expected}", path.display())]
    WrongType {
        /// The log.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its schema's name.
        found: String,
        /// The type the replay reads there.
        expected: &'static str,
    },
    /// A message that does not decode (exit 2).
    #[error("{}: {topic} at {:.6} s (the record at byte {offset}): {message}", path.display(), *log_time as f64 * 1e-9)]
    Decode {
        /// The log.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's log time [ns].
        log_time: u64,
        /// The record holding it.
        offset: u64,
        /// What is wrong.
        message: String,
    },
    /// The configuration (the log's, the file's or an override) is invalid (exit 2).
    #[error("robot {robot}: configuration: {source}")]
    Config {
        /// The robot.
        robot: String,
        /// Why.
        source: ConfigError,
    },
    /// The robot's model cannot be loaded (exit 2).
    #[error("robot {robot}: model {model}: {message}")]
    Model {
        /// The robot.
        robot: String,
        /// The model the log names.
        model: String,
        /// Why.
        message: String,
    },
    /// The follower could not be built (exit 2).
    #[error("robot {robot}: {source}")]
    Follower {
        /// The robot.
        robot: String,
        /// Why.
        source: FollowerError,
    },
    /// An output could not be written (exit 3).
    #[error(transparent)]
    Output(#[from] RunError),
}

impl ReplayError {
    /// The process exit code: 2 bad input, 3 the outputs could not be written.
    pub fn exit_code(&self) -> u8 {
        match self {
            ReplayError::Output(_) => 3,
            _ => 2,
        }
    }
}

impl From<tandem_shared::recorder::RecorderError> for ReplayError {
    fn from(error: tandem_shared::recorder::RecorderError) -> Self {
        ReplayError::Output(RunError::Recorder(error))
    }
}

/// How a replayed signal compares with the log's.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Agreement {
    /// Samples compared.
    pub compared: u64,
    /// Of those, identical to the bit.
    pub identical: u64,
    /// The largest difference of any component.
    pub max_abs_diff: f64,
}

impl Agreement {
    fn add(&mut self, replayed: &[f64], logged: &[f64]) {
        self.compared += 1;
        let same = replayed.len() == logged.len()
            && replayed.iter().zip(logged).all(|(a, b)| a.to_bits() == b.to_bits());
        self.identical += u64::from(same);
        for (a, b) in replayed.iter().zip(logged) {
            let diff = (a - b).abs();
            if diff > self.max_abs_diff || diff.is_nan() {
                self.max_abs_diff = if diff.is_nan() { f64::INFINITY } else { diff };
            }
        }
    }
}

/// One robot's replay, as `summary.json` gives it.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RobotSummary {
    /// Ticks replayed.
    pub ticks: u64,
    /// Clouds handed to the controller.
    pub clouds: u64,
    /// Where the configuration came from: the log, then the file and overrides given.
    pub config_from: Vec<String>,
    /// The replayed joint commands against the log's [rad, rad/s, N·m, gains].
    pub commands: Agreement,
    /// The replayed external force estimates against the log's [N].
    pub estimates: Agreement,
    /// The log's estimate against the true external force, horizontal RMS error [N] (with
    /// ground truth).
    pub logged_force_error_rms_n: Option<f64>,
    /// The replay's estimate against the true external force, horizontal RMS error [N].
    pub replayed_force_error_rms_n: Option<f64>,
}

/// What a replay did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ReplaySummary {
    /// The log replayed.
    pub log: String,
    /// The tandem build that replayed it.
    pub tandem: String,
    /// Per robot.
    pub robots: BTreeMap<String, RobotSummary>,
}

/// The replay's output channels of one robot, opened as the log's topics appear.
#[derive(Default)]
struct Outputs {
    tick_input: Option<Channel<TickInput>>,
    lidar: Option<Channel<PointCloud2>>,
    command: Option<Channel<tandem_msgs::JointCommand>>,
    estimate: Option<Channel<WrenchStamped>>,
    state: Option<Channel<Scalars>>,
    wrench: Option<Channel<WrenchStamped>>,
    odometry: Option<Channel<Odometry>>,
}

/// Writes `message` on the channel in `slot`, opening it on `topic` first if needed.
fn write<M: Message>(
    out: &mut McapRecorder,
    slot: &mut Option<Channel<M>>,
    topic: &str,
    log_time: u64,
    message: &M,
) -> Result<(), ReplayError> {
    let channel = match slot {
        Some(channel) => channel,
        None => slot.insert(out.channel(topic)?),
    };
    Ok(out.write(channel, log_time, message)?)
}

/// The time series a replay plots.
#[derive(Default)]
struct ReplayPlot {
    applied: [Vec<(f64, f64)>; 2],
    logged: [Vec<(f64, f64)>; 2],
    replayed: [Vec<(f64, f64)>; 2],
    target_height: Vec<(f64, f64)>,
    gait_period: Vec<(f64, f64)>,
}

/// One robot being replayed.
struct RobotReplay {
    follower: Follower,
    command: JointCommand,
    summary: RobotSummary,
    /// The true external force on the trunk at its log time [ns], the latest.
    applied: Option<(u64, Vector3<f64>)>,
    logged_error: Stats,
    replayed_error: Stats,
    out: Outputs,
    plot: ReplayPlot,
}

/// The log's follower metadata per robot: its model and its configuration's TOML.
fn recorded_followers(log: &Log) -> Result<BTreeMap<String, (String, String)>, ReplayError> {
    let mut followers = BTreeMap::new();
    for record in log.metadata()? {
        if record.name != FOLLOWER_METADATA {
            continue;
        }
        let get = |key: &str| record.metadata.get(key).cloned().unwrap_or_default();
        followers.insert(get("robot"), (get("model"), get("config")));
    }
    Ok(followers)
}

/// The robot's controller: its configuration is the log's (or the defaults), then the file,
/// then the overrides.
fn build_robot(
    name: &str,
    recorded: Option<&(String, String)>,
    options: &ReplayOptions,
) -> Result<RobotReplay, ReplayError> {
    let config_error = |source| ReplayError::Config { robot: name.to_owned(), source };
    let mut layers = Vec::new();
    let mut config_from = Vec::new();
    if let Some((_, toml)) = recorded {
        let origin = format!("the log's tandem.follower record of {name}");
        layers.push((
            origin.clone(),
            FollowerConfig::parse_layer(toml, &origin).map_err(config_error)?,
        ));
        config_from.push("log".to_owned());
    } else {
        config_from.push("defaults (the log records no configuration)".to_owned());
    }
    if let Some(path) = &options.config {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| {
            config_error(ConfigError::Parse { origin: origin.clone(), message: e.to_string() })
        })?;
        layers.push((
            origin.clone(),
            FollowerConfig::parse_layer(&text, &origin).map_err(config_error)?,
        ));
        config_from.push(origin);
    }
    for text in &options.overrides {
        layers.push((
            format!("--set {text}"),
            FollowerConfig::parse_override(text).map_err(config_error)?,
        ));
        config_from.push(format!("--set {text}"));
    }
    let layers: Vec<(&str, toml::Table)> =
        layers.iter().map(|(origin, table)| (origin.as_str(), table.clone())).collect();
    let config = FollowerConfig::layered(&layers).map_err(config_error)?;
    let model = match recorded.map(|(model, _)| model.as_str()) {
        None | Some("go2") | Some("") => RobotModel::go2(),
        Some(file) => RobotModel::from_file(Path::new(file)).map_err(|e| ReplayError::Model {
            robot: name.to_owned(),
            model: file.to_owned(),
            message: e.to_string(),
        })?,
    };
    let follower = Follower::new(config, &model)
        .map_err(|source| ReplayError::Follower { robot: name.to_owned(), source })?;
    Ok(RobotReplay {
        follower,
        command: JointCommand::OFF,
        summary: RobotSummary { config_from, ..RobotSummary::default() },
        applied: None,
        logged_error: Stats::default(),
        replayed_error: Stats::default(),
        out: Outputs::default(),
        plot: ReplayPlot::default(),
    })
}

/// The robot and the kind of a topic the replay reads: `/NAME/KIND`, or `/sim/NAME/KIND` for
/// the ground truth.
fn route(topic: &str) -> Option<(&str, &str)> {
    let (truth, rest) = match topic.strip_prefix("/sim/") {
        Some(rest) => (true, rest),
        None => (false, topic.strip_prefix('/')?),
    };
    let (robot, kind) = rest.split_once('/')?;
    let read = match truth {
        true => matches!(kind, "external_wrench" | "odometry"),
        false => matches!(
            kind,
            "tick_input" | "lidar" | "joint_command" | "estimated_wrench" | "follower_state"
        ),
    };
    read.then_some((robot, kind))
}

/// Decodes a message of the type the replay reads on its topic.
fn decode<M: Message>(log: &Log, message: &LogMessage<'_>) -> Result<M, ReplayError> {
    if message.schema != M::TYPE {
        return Err(ReplayError::WrongType {
            path: log.path().to_owned(),
            topic: message.topic.to_owned(),
            found: message.schema.to_owned(),
            expected: M::TYPE,
        });
    }
    M::from_cdr(message.data).map_err(|e| undecodable(log, message, e))
}

/// `message` does not decode, for `why`.
fn undecodable(log: &Log, message: &LogMessage<'_>, why: impl std::fmt::Display) -> ReplayError {
    ReplayError::Decode {
        path: log.path().to_owned(),
        topic: message.topic.to_owned(),
        log_time: message.log_time,
        offset: message.offset,
        message: why.to_string(),
    }
}

fn command_values(command: &JointCommand) -> Vec<f64> {
    [command.position, command.velocity, command.effort, command.kp, command.kd].concat()
}

impl RobotReplay {
    /// One message of this robot's, in file order.
    fn take(
        &mut self,
        log: &Log,
        robot: &str,
        kind: &str,
        message: &LogMessage<'_>,
        out: &mut McapRecorder,
    ) -> Result<(), ReplayError> {
        let (t, topic) = (message.log_time, message.topic);
        let seconds = t as f64 * 1e-9;
        match kind {
            "tick_input" => {
                let input: TickInput = decode(log, message)?;
                let (sensors, leader) = robot_port::from_tick_input(&input);
                self.follower.tick(&sensors, &leader, &mut self.command);
                self.summary.ticks += 1;
                write(out, &mut self.out.tick_input, topic, t, &input)?;
                let replayed = robot_port::joint_command_message(sensors.time_s, &self.command);
                write(
                    out,
                    &mut self.out.command,
                    &format!("/{robot}/joint_command"),
                    t,
                    &replayed,
                )?;
            }
            "lidar" => {
                let cloud: PointCloud2 = decode(log, message)?;
                let points: Vec<[f32; 3]> =
                    cloud.xyz().map_err(|e| undecodable(log, message, e))?.collect();
                self.follower.lidar(cloud.header.stamp.to_seconds(), &points);
                self.summary.clouds += 1;
                write(out, &mut self.out.lidar, topic, t, &cloud)?;
            }
            "joint_command" => {
                let logged: tandem_msgs::JointCommand = decode(log, message)?;
                let logged = robot_port::joint_command(&logged);
                self.summary.commands.add(&command_values(&self.command), &command_values(&logged));
            }
            "estimated_wrench" => {
                let mut logged: WrenchStamped = decode(log, message)?;
                let telemetry = self.follower.telemetry_now();
                let f = &telemetry.base_force;
                let l = &logged.wrench.force;
                self.summary.estimates.add(f.as_slice(), &[l.x, l.y, l.z]);
                if let Some((_, applied)) = self.applied.filter(|(at, _)| *at == t) {
                    let horizontal = |v: Vector3<f64>| (v - applied).xy().norm();
                    self.logged_error.add(horizontal(Vector3::new(l.x, l.y, l.z)));
                    self.replayed_error.add(horizontal(*f));
                }
                for k in 0..2 {
                    self.plot.logged[k].push((seconds, [l.x, l.y][k]));
                    self.plot.replayed[k].push((seconds, f[k]));
                }
                logged.wrench.force = robot_port::vector3(f);
                write(out, &mut self.out.estimate, topic, t, &logged)?;
            }
            "follower_state" => {
                let mut logged: Scalars = decode(log, message)?;
                let telemetry = self.follower.telemetry_now();
                logged.value = crate::recording::follower_state_values(&telemetry);
                self.plot.target_height.push((seconds, telemetry.target_height_m));
                self.plot.gait_period.push((seconds, telemetry.gait_period_s));
                write(out, &mut self.out.state, topic, t, &logged)?;
            }
            "external_wrench" => {
                let truth: WrenchStamped = decode(log, message)?;
                let f = &truth.wrench.force;
                self.applied = Some((t, Vector3::new(f.x, f.y, f.z)));
                self.plot.applied[0].push((seconds, f.x));
                self.plot.applied[1].push((seconds, f.y));
                write(out, &mut self.out.wrench, topic, t, &truth)?;
            }
            "odometry" => {
                let truth: Odometry = decode(log, message)?;
                write(out, &mut self.out.odometry, topic, t, &truth)?;
            }
            _ => {}
        }
        Ok(())
    }

    fn finish(mut self, name: &str, dir: &Path) -> Result<RobotSummary, ReplayError> {
        self.summary.logged_force_error_rms_n = self.logged_error.rms();
        self.summary.replayed_force_error_rms_n = self.replayed_error.rms();
        let p = &self.plot;
        let mut panels = Vec::new();
        for (k, axis) in ["F_x [N]", "F_y [N]"].into_iter().enumerate() {
            let mut series = vec![
                Series::new("logged estimate", &p.logged[k]),
                Series::new("replayed estimate", &p.replayed[k]),
            ];
            if !p.applied[k].is_empty() {
                series.insert(0, Series::new("applied (truth)", &p.applied[k]));
            }
            panels.push((axis, series));
        }
        if !p.target_height.is_empty() {
            panels.push(("target height [m]", vec![Series::new("z target", &p.target_height)]));
            panels.push(("gait period t_g [s]", vec![Series::new("t_g", &p.gait_period)]));
        }
        let path = dir.join(format!("{name}_replay.svg"));
        plots::stacked(&path, &format!("{name}: replayed"), &panels).map_err(RunError::from)?;
        Ok(self.summary)
    }
}

/// Replays `options.log` into `options.out_dir`.
pub fn replay(options: &ReplayOptions) -> Result<ReplaySummary, ReplayError> {
    let log = Log::read(&options.log)?;
    let recorded = recorded_followers(&log)?;
    let mut robots: BTreeMap<String, RobotReplay> = BTreeMap::new();
    for (name, record) in &recorded {
        robots.insert(name.clone(), build_robot(name, Some(record), options)?);
    }
    let dir = &options.out_dir;
    std::fs::create_dir_all(dir)
        .map_err(|source| RunError::Output { path: dir.clone(), source })?;
    let partial = dir.join("run.mcap.partial");
    let mut out = McapRecorder::create(&partial)?;
    let walked = log.messages(|message: &LogMessage<'_>| -> Result<(), ReplayError> {
        let Some((robot, kind)) = route(message.topic) else { return Ok(()) };
        if !robots.contains_key(robot) {
            if kind != "tick_input" {
                return Ok(()); // Not a replayed robot (yet): its ticks have not started.
            }
            robots.insert(robot.to_owned(), build_robot(robot, None, options)?);
        }
        let replay = robots.get_mut(robot).expect("inserted above");
        replay.take(&log, robot, kind, message, &mut out)
    });
    let walked = walked.and_then(|()| match robots.values().any(|r| r.summary.ticks > 0) {
        true => Ok(()),
        false => Err(ReplayError::NotReplayable { path: options.log.clone() }),
    });
    if let Err(error) = walked {
        // Nothing half-written is left behind.
        drop(out);
        let _ = std::fs::remove_file(&partial);
        return Err(error);
    }
    out.finish()?;
    let path = dir.join("run.mcap");
    std::fs::rename(&partial, &path).map_err(|source| RunError::Output { path, source })?;
    let mut summary = ReplaySummary {
        log: options.log.display().to_string(),
        tandem: env!("TANDEM_COMMIT").to_string(),
        robots: BTreeMap::new(),
    };
    for (name, robot) in robots {
        if robot.summary.ticks > 0 {
            summary.robots.insert(name.clone(), robot.finish(&name, dir)?);
        }
    }
    let json = serde_json::to_string_pretty(&summary).expect("a summary serialises");
    crate::summary::write_atomically(&dir.join("summary.json"), json.as_bytes())?;
    Ok(summary)
}
