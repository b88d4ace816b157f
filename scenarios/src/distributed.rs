//! `tandem-scenarios run FILE --distributed`: the scenario's followers run as real
//! `tandem-follower run` processes and their scripted leaders as `tandem-leader run`, talking
//! over Zenoh on loopback, while the simulator serves each robot ([`crate::remote`]); the code
//! that runs on a robot is then the code under test.
//!
//! The simulator listens on `tcp/127.0.0.1:<base port>`; follower i listens on `base port + 1 +
//! i` and dials the simulator (its robot); its leader dials the follower and the simulator (for
//! the simulation clock, on which both judge time). Only one side dials each pair. Each
//! process's configuration, script and log are written beside the run's outputs.
//!
//! With `tls` the whole team talks mutual TLS, as on the robots: the runner makes a team CA in
//! `OUT/pki` (or keeps the one there), issues a certificate to the simulator (`sim`), to each
//! follower (its name) and to each leader (`NAME-leader`), and exports each process its own
//! folder, `OUT/tls/NAME` (the CA's certificate, its certificate and key, no other key). Each
//! node's access control admits only its pairing's streams
//! ([`tandem_shared::transport::Pairing`]): each follower obeys only its own leader's
//! certificate and takes sensors only from the simulator's.
//!
//! The simulation holds at t = 0 until every leader's first heartbeat (and then until its
//! follower's first answer). With `wait` the processes are not started: the commands are
//! printed and the runner waits (up to [`crate::remote::STARTUP_TIMEOUT`]) for someone to start
//! them.

use crate::controller::Controller;
use crate::remote::{RemoteFollower, STARTUP_TIMEOUT, VendorCommands};
use crate::runner::Commands;
use crate::twin::{Go2Twin, LEADER_DOMAIN_OFFSET, SportTwin, TwinError, TwinOptions};
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use tandem_leader::script::CommandScript;
use tandem_shared::keys::Topic;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::tandem_msgs::Heartbeat;
use tandem_shared::pki::{self, PkiError};
use tandem_shared::transport::{Access, Node, Pairing, TlsFiles, TransportConfig, TransportError};

/// How to run distributed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DistributedOptions {
    /// The Zenoh team (the key namespace) of the run.
    pub team: String,
    /// The simulator's port; followers take the next ones.
    pub base_port: u16,
    /// Print the commands instead of starting the processes.
    pub wait: bool,
    /// Mutual TLS with a team CA made for the run, instead of plain TCP on loopback.
    pub tls: bool,
    /// Serve each follower as a Go2 over DDS (its twin, [`crate::twin`]) instead of over Zenoh.
    pub go2_dds: Option<TwinOptions>,
}

impl Default for DistributedOptions {
    fn default() -> Self {
        Self { team: "sim".into(), base_port: 7450, wait: false, tls: false, go2_dds: None }
    }
}

impl DistributedOptions {
    /// `tcp/` or, with [`DistributedOptions::tls`], `tls/` on loopback at `port`.
    fn endpoint(&self, port: usize) -> String {
        format!("{}/127.0.0.1:{port}", if self.tls { "tls" } else { "tcp" })
    }
}

/// Where a TLS run keeps its team's certificates.
pub fn pki_dir(out_dir: &Path) -> PathBuf {
    out_dir.join("pki")
}

/// The certificate name of `follower`'s leader in a TLS run.
pub fn leader_name(follower: &str) -> String {
    format!("{follower}-leader")
}

/// Why a distributed run could not start.
#[derive(Debug, thiserror::Error)]
pub enum DistributedError {
    /// The network.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The team's certificates.
    #[error(transparent)]
    Pki(#[from] PkiError),
    /// A program that was not found or would not start.
    #[error(
        "cannot start {program}: {source} (build it: cargo build --release -p {package}; or set {variable})"
    )]
    Spawn {
        /// The program.
        program: PathBuf,
        /// Its package.
        package: &'static str,
        /// The variable that names it.
        variable: &'static str,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The Go2 twin.
    #[error("the Go2 twin: {0}")]
    Twin(#[from] TwinError),
    /// A file beside the outputs.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
}

/// One follower to serve, with what its processes need.
pub struct FollowerProcess<'a> {
    /// The robot's name.
    pub name: &'a str,
    /// The scenario's configuration layer for it.
    pub config: &'a toml::Table,
    /// Its leader's script, if it has one.
    pub script: Option<&'a CommandScript>,
    /// The robot its leader drives with the script (`tandem-leader run --drive`), a leader robot
    /// under its vendor's controller; the follower itself then gets standing commands and
    /// follows by the rod.
    pub drive: Option<&'a str>,
    /// How long the leader keeps the script's last command [s]: the scenario's duration.
    pub duration_s: f64,
}

/// The simulator's node and the processes it started.
pub struct Team {
    node: Node,
    options: DistributedOptions,
    children: Vec<(String, Child)>,
    /// A twin run's robots, served from before the processes start (a process waits for its
    /// robot's state and services before it does anything): each follower's, and each leader
    /// robot's by name, until the runner takes them.
    followers_dds: RefCell<Vec<(String, Go2Twin)>>,
    leaders_dds: RefCell<Vec<(String, SportTwin)>>,
}

/// The program `name`: `$variable` if set, else beside this executable (cargo puts a
/// workspace's binaries in one folder), else one folder up (a test binary's `deps/`).
pub fn program(name: &str, variable: &str) -> PathBuf {
    if let Some(path) = std::env::var_os(variable) {
        return path.into();
    }
    let exe = std::env::current_exe().unwrap_or_default();
    let dir = exe.parent().unwrap_or(Path::new("."));
    [dir.join(name), dir.join("..").join(name)]
        .into_iter()
        .find(|p| p.exists())
        .unwrap_or_else(|| dir.join(name))
}

fn write(path: PathBuf, text: &str) -> Result<PathBuf, DistributedError> {
    std::fs::write(&path, text)
        .map_err(|source| DistributedError::Write { path: path.clone(), source })?;
    Ok(path)
}

/// The arguments of follower `index`'s `tandem-follower run` and, when it has a script, of its
/// leader's `tandem-leader run`, with their files in `out_dir` (`NAME.follower.toml`,
/// `NAME.leader.toml`, which [`Team::start`] writes, and the follower's `NAME.follower.mcap`).
pub fn process_args(
    options: &DistributedOptions,
    index: usize,
    follower: &FollowerProcess<'_>,
    out_dir: &Path,
) -> (Vec<String>, Option<Vec<String>>) {
    let sim_endpoint = options.endpoint(options.base_port.into());
    let endpoint = options.endpoint(options.base_port as usize + 1 + index);
    let leader = leader_name(follower.name);
    let tls_dir = |name: &str| node_tls_dir(out_dir, name).display().to_string();
    let (follower_tls, leader_tls) = (tls_dir(follower.name), tls_dir(&leader));
    let file =
        |suffix: &str| out_dir.join(format!("{}.{suffix}", follower.name)).display().to_string();
    let mut follower_args = [
        "run",
        "--name",
        follower.name,
        "--team",
        &options.team,
        "--listen",
        &endpoint,
        "--connect",
        &sim_endpoint,
        "--config",
        &file("follower.toml"),
        "--record",
        &file("follower.mcap"),
    ]
    .map(String::from)
    .to_vec();
    if options.tls {
        follower_args.extend(
            ["--tls-dir", &follower_tls, "--leader", &leader, "--bridge", BRIDGE].map(String::from),
        );
    }
    if let Some(twin) = &options.go2_dds {
        let domain = twin_domain(twin, index).to_string();
        follower_args.extend(
            ["--robot", "go2", "--iface", &twin.interface, "--domain", &domain].map(String::from),
        );
    }
    let leader_args = follower.script.map(|_| {
        let duration = format!("{}", follower.duration_s + 1.0);
        let mut args = [
            "run",
            "--script",
            &file("leader.toml"),
            "--follower",
            follower.name,
            "--team",
            &options.team,
            "--connect",
            &endpoint,
            "--connect",
            &sim_endpoint,
            "--sim-clock",
            "--duration-s",
            &duration,
            "--quiet",
        ]
        .map(String::from)
        .to_vec();
        match (follower.drive, &options.go2_dds) {
            (Some(_), Some(twin)) => {
                let domain = leader_domain(twin, index).to_string();
                args.extend(
                    ["--go2", "--iface", &twin.interface, "--go2-domain", &domain]
                        .map(String::from),
                );
            }
            (Some(robot), None) => args.extend(["--drive".into(), robot.into()]),
            (None, _) => {}
        }
        if options.tls {
            args.extend(
                ["--tls-dir", &leader_tls, "--name", &leader, "--bridge", BRIDGE].map(String::from),
            );
        }
        args
    });
    (follower_args, leader_args)
}

/// The watchdog a twin's follower runs with unless its scenario sets one: 50 ms instead of a
/// real robot's 8 ms. A debug build on a machine shared with the simulator (and, in CI, other
/// tests) misses 8 ms now and then, and the damping would drop the robot; a stopped twin is
/// still caught at once.
pub const TWIN_WATCHDOG_S: f64 = 0.05;

fn twin_watchdog(config: &mut toml::Table) {
    let go2 = config.entry("go2").or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let toml::Value::Table(go2) = go2 {
        go2.entry("watchdog_s").or_insert(toml::Value::Float(TWIN_WATCHDOG_S));
    }
}

/// The DDS domain of follower `index`'s twin: each its own, so that their `rt/lowcmd` never
/// meet.
pub fn twin_domain(twin: &TwinOptions, index: usize) -> u16 {
    twin.domain + u16::try_from(index).unwrap_or(u16::MAX)
}

/// Takes robot `name`'s twin out of `served`.
fn take<T>(served: &RefCell<Vec<(String, T)>>, name: &str) -> Option<T> {
    let mut served = served.borrow_mut();
    let index = served.iter().position(|(n, _)| n == name)?;
    Some(served.swap_remove(index).1)
}

/// The DDS domain of the leader robot that follower `index` is paired with, in a twin run.
pub fn leader_domain(twin: &TwinOptions, index: usize) -> u16 {
    twin_domain(twin, index) + LEADER_DOMAIN_OFFSET
}

/// Where a TLS run puts node `name`'s own folder: its certificate and key and the CA's
/// certificate, and nothing else (`tandem-leader pki export`), as on a robot.
pub fn node_tls_dir(out_dir: &Path, name: &str) -> PathBuf {
    out_dir.join("tls").join(name)
}

/// Issues the certificates of the module doc with the run's team CA, made in `OUT/pki` unless
/// one is there already (an existing CA is never replaced: certificates it issued elsewhere
/// would stop working), and exports each process's folder; returns the simulator's files.
fn issue_certificates(
    options: &DistributedOptions,
    followers: &[FollowerProcess<'_>],
    out_dir: &Path,
) -> Result<TlsFiles, PkiError> {
    let dir = pki_dir(out_dir);
    if !pki::CaFiles::in_dir(&dir).certificate.exists() {
        pki::init(&dir, &options.team)?;
    }
    for follower in followers {
        for name in [follower.name.to_owned(), leader_name(follower.name)] {
            pki::issue(&dir, &name, &[])?;
            pki::export(&dir, &name, &node_tls_dir(out_dir, &name))?;
        }
    }
    // The simulator's certificate last: the tests take it as the sign that the CA is complete.
    pki::issue(&dir, BRIDGE, &[])?;
    pki::export(&dir, BRIDGE, &node_tls_dir(out_dir, BRIDGE))
}

/// The simulator's certificate name in a TLS run: the bridge of every robot it serves.
pub const BRIDGE: &str = "sim";

/// The simulator's access control: it serves every follower's robot, hears their leaders, and
/// takes the driven robots' commands ([`tandem_shared::transport::Pairing`]).
fn bridge_access(followers: &[FollowerProcess<'_>]) -> Access {
    Access {
        me: BRIDGE.into(),
        pairings: followers
            .iter()
            .map(|f| Pairing {
                follower: f.name.into(),
                leader: leader_name(f.name),
                bridge: Some(BRIDGE.into()),
                drives: f.drive.map(String::from),
            })
            .collect(),
    }
}

impl Team {
    /// Opens the simulator's node and starts (or asks for) each follower and its leader.
    pub fn start(
        options: &DistributedOptions,
        followers: &[FollowerProcess<'_>],
        out_dir: &Path,
    ) -> Result<Self, DistributedError> {
        let tls =
            if options.tls { Some(issue_certificates(options, followers, out_dir)?) } else { None };
        let node = Node::open(&TransportConfig {
            team: options.team.clone(),
            listen: vec![options.endpoint(options.base_port.into())],
            connect: Vec::new(),
            access: tls.is_some().then(|| bridge_access(followers)),
            tls,
        })?;
        let (mut followers_dds, mut leaders_dds) = (Vec::new(), Vec::new());
        if let Some(twin) = &options.go2_dds {
            for (i, follower) in followers.iter().enumerate() {
                let domain = twin_domain(twin, i);
                followers_dds.push((
                    follower.name.into(),
                    Go2Twin::new(&node, follower.name, twin, domain)?,
                ));
                if let Some(leader_robot) = follower.drive {
                    leaders_dds
                        .push((leader_robot.into(), SportTwin::new(twin, leader_domain(twin, i))?));
                }
            }
        }
        let mut team = Self {
            node,
            options: options.clone(),
            children: Vec::new(),
            followers_dds: RefCell::new(followers_dds),
            leaders_dds: RefCell::new(leaders_dds),
        };
        for (i, follower) in followers.iter().enumerate() {
            let mut config = follower.config.clone();
            if options.go2_dds.is_some() {
                twin_watchdog(&mut config);
            }
            write(out_dir.join(format!("{}.follower.toml", follower.name)), &config.to_string())?;
            if let Some(script) = follower.script {
                write(out_dir.join(format!("{}.leader.toml", follower.name)), &script.to_toml())?;
            }
            let (follower_args, leader_args) = process_args(options, i, follower, out_dir);
            // The follower never overwrites a recording: an earlier run's, in this run's
            // folder, is this runner's own output (like run.mcap), replaced by this run.
            let recording = out_dir.join(format!("{}.follower.mcap", follower.name));
            let _ = std::fs::remove_file(&recording);
            team.launch(
                follower.name,
                "tandem-follower",
                "TANDEM_FOLLOWER",
                &follower_args,
                out_dir,
            )?;
            if let Some(leader_args) = leader_args {
                team.launch(
                    follower.name,
                    "tandem-leader",
                    "TANDEM_LEADER",
                    &leader_args,
                    out_dir,
                )?;
            }
        }
        let leaders: Vec<&str> =
            followers.iter().filter(|f| f.script.is_some()).map(|f| f.name).collect();
        team.wait_for_leaders(&leaders)?;
        Ok(team)
    }

    /// Holds the simulation at t = 0, its clock published, until every leader's first
    /// heartbeat: a leader that starts late would otherwise miss the start of its script.
    fn wait_for_leaders(&self, followers: &[&str]) -> Result<(), DistributedError> {
        let heard = Arc::new(AtomicUsize::new(0));
        let mut subscriptions = Vec::new();
        for follower in followers {
            let seen = Arc::new(AtomicBool::new(false));
            let heard = Arc::clone(&heard);
            subscriptions.push(self.node.subscribe::<Heartbeat, _>(
                follower,
                Topic::Heartbeat,
                256,
                move |_| {
                    if !seen.swap(true, Ordering::Relaxed) {
                        heard.fetch_add(1, Ordering::Relaxed);
                    }
                },
            )?);
        }
        let mut clock = self.node.clock_publisher::<Time>()?;
        let deadline = Instant::now() + STARTUP_TIMEOUT;
        while heard.load(Ordering::Relaxed) < followers.len() {
            if Instant::now() > deadline {
                return Err(DistributedError::Transport(TransportError::Zenoh(format!(
                    "no heartbeat from the leaders of {followers:?} within {} s",
                    STARTUP_TIMEOUT.as_secs()
                ))));
            }
            clock.put(&Time::default())?;
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(())
    }

    fn launch(
        &mut self,
        robot: &str,
        program_name: &'static str,
        variable: &'static str,
        args: &[String],
        out_dir: &Path,
    ) -> Result<(), DistributedError> {
        let path = program(program_name, variable);
        if self.options.wait {
            eprintln!("start: {} {}", path.display(), args.join(" "));
            return Ok(());
        }
        let log_path = out_dir.join(format!("{robot}.{program_name}.log"));
        let log = std::fs::File::create(&log_path)
            .map_err(|source| DistributedError::Write { path: log_path.clone(), source })?;
        let log_err =
            log.try_clone().map_err(|source| DistributedError::Write { path: log_path, source })?;
        let child = Command::new(&path)
            .args(args.iter())
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(log_err)
            .spawn()
            .map_err(|source| DistributedError::Spawn {
                program: path,
                package: program_name,
                variable,
                source,
            })?;
        self.children.push((format!("{robot} {program_name}"), child));
        Ok(())
    }

    /// The commands of the vendor-controlled robot `name`, from the leader that drives it:
    /// over Zenoh, or (a twin run) as a Go2 in sport mode in the domain of the follower
    /// `index` that it leads ([`leader_domain`]).
    pub(crate) fn vendor_robot(
        &self,
        name: &str,
        index: usize,
    ) -> Result<Commands, DistributedError> {
        Ok(match &self.options.go2_dds {
            None => Commands::Driven(VendorCommands::new(&self.node, name)?),
            Some(twin) => {
                let served = take(&self.leaders_dds, name);
                let sport = match served {
                    Some(sport) => sport,
                    None => SportTwin::new(twin, leader_domain(twin, index))?,
                };
                Commands::Sport(Box::new(sport))
            }
        })
    }

    /// The robot `name`, follower `index` of the run, served to its process: over Zenoh, or
    /// as a Go2 twin over DDS.
    pub fn remote(
        &self,
        name: &str,
        index: usize,
        rate_hz: f64,
    ) -> Result<Box<dyn Controller>, DistributedError> {
        Ok(match &self.options.go2_dds {
            None => {
                Box::new(RemoteFollower::new(&self.node, name, rate_hz, Duration::from_secs(5))?)
            }
            Some(twin) => {
                let served = take(&self.followers_dds, name);
                let robot = match served {
                    Some(robot) => robot,
                    None => Go2Twin::new(&self.node, name, twin, twin_domain(twin, index))?,
                };
                Box::new(robot.with_rate(rate_hz))
            }
        })
    }

    /// Stops the processes (SIGTERM, then SIGKILL after 5 s) and says how each ended.
    pub fn stop(mut self) -> Vec<String> {
        let mut outcomes = Vec::new();
        for (name, child) in &mut self.children {
            if matches!(child.try_wait(), Ok(None)) {
                let _ = Command::new("kill").arg("-TERM").arg(child.id().to_string()).status();
            }
            let deadline = Instant::now() + Duration::from_secs(5);
            let status = loop {
                match child.try_wait() {
                    Ok(Some(status)) => break Some(status),
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(20))
                    }
                    _ => {
                        let _ = child.kill();
                        break child.wait().ok();
                    }
                }
            };
            outcomes.push(format!(
                "{name}: {}",
                status.map_or("unknown".to_string(), |s| s.to_string())
            ));
        }
        outcomes
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        // An early return of the runner must not leave processes behind.
        for (_, child) in &mut self.children {
            if matches!(child.try_wait(), Ok(None)) {
                let _ = child.kill();
                let _ = child.wait();
            }
        }
    }
}
