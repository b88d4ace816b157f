//! The Go2 over DDS: the unchanged `tandem-follower run --robot go2` against the runner's DDS
//! twin of the robot, and its watchdog against a twin that stops. The binaries must be built
//! and current (`cargo test --workspace` builds them; otherwise `cargo build -p
//! tandem-follower -p tandem-leader`). Each test has a DDS domain of its own.
//!
//! What a slow machine cannot change is judged (no fall, damping after the twin stops), not
//! timings; the time from the last `LowState` to the damping is printed (`--nocapture`).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tandem_scenarios::distributed::{DistributedOptions, program};
use tandem_scenarios::runner::{self, Backend, RunOptions};
use tandem_scenarios::scenario::Scenario;
use tandem_scenarios::summary::Summary;
use tandem_scenarios::twin::{Go2Twin, MotionSwitcher, TwinCounts, TwinOptions, joint_command};
use tandem_shared::dds::{DdsConfig, Participant};
use tandem_shared::go2;
use tandem_shared::msg::unitree_go::{LowCmd, LowState};

/// One test at a time: each runs a follower process (and most a simulation) at the robot's
/// 500 Hz of wall time, and several side by side on a 2-core machine stalled a follower past
/// even the tests' 50 ms watchdog.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn free_port_pair() -> u16 {
    loop {
        let first = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = first.local_addr().unwrap().port();
        if port < u16::MAX && std::net::TcpListener::bind(("127.0.0.1", port + 1)).is_ok() {
            return port;
        }
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-go2-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// As [`run_once_on_twin`], once more if the run failed: the twin serves its robot at 500 Hz of
/// wall time, and on a shared 2-core machine a stall can make most ticks start late (6569 of
/// 6682 once in `.ci/run` on 2026-12-25, the same build passing at once on an idle machine),
/// which says nothing about the follower. The twin prints how many ticks were late; a run that
/// fails twice fails the test.
fn run_on_twin(case: &str, team: &str, domain: u16) -> (Summary, String) {
    let (summary, logs) = run_once_on_twin(case, team, domain);
    if summary.passed {
        return (summary, logs);
    }
    eprintln!("{case} on the twin failed (see the twin's count of late ticks above): once more");
    run_once_on_twin(case, team, domain)
}

/// Runs the shipped scenario `case` on the Go2 twin, as team `team` from DDS domain `domain`;
/// its summary and the follower's and the leader's logs.
fn run_once_on_twin(case: &str, team: &str, domain: u16) -> (Summary, String) {
    let cases = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    let scenario = Scenario::from_file(&cases.join(format!("{case}.toml"))).unwrap();
    let distributed = DistributedOptions {
        team: team.into(),
        base_port: free_port_pair(),
        go2_dds: Some(TwinOptions { interface: "lo".into(), domain }),
        ..DistributedOptions::default()
    };
    let out = temp_dir(team);
    let options = RunOptions {
        backend: Backend::Rapier,
        seed: None,
        out_dir: out.clone(),
        progress: false,
        distributed: Some(distributed),
    };
    let summary = runner::run(&scenario, &options).unwrap();
    let logs = ["go2.tandem-follower.log", "go2.tandem-leader.log"]
        .map(|name| std::fs::read_to_string(out.join(name)).unwrap_or_default());
    (summary, logs.join("\n"))
}

#[test]
fn the_follower_binary_stands_and_trots_the_go2_twin() {
    let _serial = one_at_a_time();
    let (summary, logs) = run_on_twin("walk-forward", "go2-twin", 21);
    assert!(!summary.fell, "the robot fell; logs:\n{logs}");
    assert!(summary.passed, "{:#?}\nlogs:\n{logs}", summary.criteria);
    // It walked under tandem's controller, not the stand-up's PD alone.
    assert!(logs.contains("0 fallbacks"), "{logs}");
    let ticks = summary.controllers.get("go2").map_or(0, |c| c.ticks);
    assert!(ticks > 4000, "{ticks} controller ticks in 10 s at 500 Hz");
}

#[test]
fn a_leader_go2_in_sport_mode_leads_the_follower_go2_over_the_rod() {
    let _serial = one_at_a_time();
    let (summary, logs) = run_on_twin("robot-robot-carry", "go2-pair", 27);
    assert!(summary.passed, "{:#?}\nlogs:\n{logs}", summary.criteria);
    // The leader robot walked under its vendor controller on the leader's Move requests.
    let drift = summary.metrics.get("lead.base_drift_m").copied().flatten();
    assert!(drift.is_some_and(|d| d > 1.2), "{drift:?}");
}

/// A robot without physics: its joints go where the last command's position targets say (the
/// motors as ideal servos), so that the follower stands it up and then controls it.
struct ServoTwin {
    state: LowState,
}

/// The follower's default lying pose, in tandem's joint order: the right hips mirrored.
fn lying_pose() -> [f64; 12] {
    std::array::from_fn(|joint| {
        let side = if (joint / 3) % 2 == 1 && joint % 3 == 0 { -1.0 } else { 1.0 };
        side * [0.0, 1.36, -2.65][joint % 3]
    })
}

impl ServoTwin {
    fn lying() -> Self {
        let mut state = LowState::default();
        for (joint, q) in lying_pose().into_iter().enumerate() {
            state.motor_state[go2::sdk_slot(joint)].q = q as f32;
        }
        state.imu_state.quaternion = [1.0, 0.0, 0.0, 0.0];
        state.imu_state.accelerometer = [0.0, 0.0, 9.81];
        state.bms_state.soc = 100;
        Self { state }
    }

    fn follow(&mut self, command: &LowCmd) {
        let targets = joint_command(command);
        for joint in 0..12 {
            if targets.kp[joint] > 0.0 {
                self.state.motor_state[go2::sdk_slot(joint)].q = targets.position[joint] as f32;
            }
        }
    }
}

/// `tandem-follower run --robot go2` as a process against a [`ServoTwin`] served from the test
/// over real DDS on `lo`, with the robot's motion switcher.
struct FollowerOnDds {
    states: tandem_shared::dds::Writer<LowState>,
    commands: tandem_shared::dds::Reader<LowCmd>,
    switcher: MotionSwitcher,
    follower: std::process::Child,
    log_path: PathBuf,
    twin: ServoTwin,
    start: Instant,
    last_state: Instant,
    // Last: the endpoints above must go before their participant.
    _participant: Participant,
}

impl FollowerOnDds {
    /// Starts the follower on `domain` with the watchdog `watchdog_s`.
    fn start(name: &str, domain: u16, watchdog_s: f64) -> Self {
        let participant =
            Participant::new(&DdsConfig { domain, interface: Some("lo".into()) }).unwrap();
        let dir = temp_dir(name);
        let log_path = dir.join("follower.log");
        let log = std::fs::File::create(&log_path).unwrap();
        let port = free_port_pair();
        let follower = Command::new(program("tandem-follower", "TANDEM_FOLLOWER"))
            .args(["run", "--name", "go2", "--team", name])
            .args(["--listen", &format!("tcp/127.0.0.1:{port}")])
            .args(["--robot", "go2", "--iface", "lo", "--domain", &domain.to_string()])
            .args(["--set", &format!("go2.watchdog_s={watchdog_s}")])
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .expect("tandem-follower is built (cargo build -p tandem-follower)");
        Self {
            states: participant.writer(go2::LOWSTATE_TOPIC).unwrap(),
            commands: participant.reader(go2::LOWCMD_TOPIC).unwrap(),
            switcher: MotionSwitcher::serve(&participant).unwrap(),
            follower,
            log_path,
            twin: ServoTwin::lying(),
            start: Instant::now(),
            last_state: Instant::now(),
            _participant: participant,
        }
    }

    /// Publishes the state at 500 Hz and follows the commands until `done` says so for one of
    /// them, or the follower has exited (at most 60 s); every command is signed.
    fn serve_until(&mut self, mut done: impl FnMut(&LowCmd) -> bool) {
        let period = Duration::from_millis(2);
        let mut next = Instant::now();
        while self.follower.try_wait().unwrap().is_none() {
            assert!(self.start.elapsed() < Duration::from_secs(60), "{}", self.log());
            self.twin.state.tick = self.start.elapsed().as_millis() as u32;
            self.twin.state.sign();
            self.states.write(&self.twin.state).unwrap();
            self.last_state = Instant::now();
            while let Ok(Some(command)) = self.commands.take() {
                assert!(command.crc_ok(), "every LowCmd is signed");
                self.twin.follow(&command);
                if done(&command) {
                    return;
                }
            }
            next += period;
            std::thread::sleep(next.saturating_duration_since(Instant::now()));
        }
    }

    /// Serves until the compliant controller has run for about 2 s after the stand-up.
    fn serve_until_controlled(&mut self) {
        let damping = LowCmd::damping(2.0);
        let mut controlled = 0;
        self.serve_until(|command| {
            assert_ne!(command, &damping, "damped too early");
            controlled += 1;
            controlled >= 2000
        });
        assert!(controlled >= 2000, "the follower exited: {}", self.log());
        assert_eq!(self.switcher.mode(), "", "the follower released the vendor controller");
    }

    /// Serves until the follower has exited (at most 10 s), handing each command to `check`;
    /// its exit code and log.
    fn serve_until_exit(mut self, mut check: impl FnMut(&LowCmd)) -> (Option<i32>, String) {
        let deadline = Instant::now() + Duration::from_secs(10);
        while self.follower.try_wait().unwrap().is_none() {
            assert!(Instant::now() < deadline, "the follower did not exit: {}", self.log());
            self.serve_until(|command| {
                check(command);
                true
            });
        }
        self.exit()
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log_path).unwrap_or_default()
    }

    /// The follower's exit code and log.
    fn exit(mut self) -> (Option<i32>, String) {
        let status = self.follower.wait().unwrap();
        (status.code(), self.log())
    }
}

/// The damping command of the follower's defaults (`control.fallback_damping`).
fn damping() -> LowCmd {
    LowCmd::damping(2.0)
}

#[test]
fn the_watchdog_damps_when_the_twin_stops() {
    let _serial = one_at_a_time();
    // 50 ms unless asked (TANDEM_WATCHDOG_S=0.008 measures a real robot's setting): a test
    // machine shared with other tests must not trip it before the twin stops.
    let watchdog_s: f64 =
        std::env::var("TANDEM_WATCHDOG_S").ok().and_then(|v| v.parse().ok()).unwrap_or(0.05);
    let mut robot = FollowerOnDds::start("go2-watchdog", 22, watchdog_s);
    robot.serve_until_controlled();
    // The twin stops publishing; the follower must damp on its own.
    let mut damped_after = None;
    while robot.last_state.elapsed() < Duration::from_secs(2) {
        if let Ok(Some(command)) = robot.commands.wait(Duration::from_millis(1)) {
            if command == damping() {
                damped_after.get_or_insert(robot.last_state.elapsed());
            } else {
                assert!(damped_after.is_none(), "a command other than damping after the damping");
            }
        }
    }
    let damped_after =
        damped_after.expect("the follower damped the robot after rt/lowstate stopped");
    println!(
        "watchdog {:.0} ms: the damping came {:.1} ms after the last LowState",
        watchdog_s * 1e3,
        damped_after.as_secs_f64() * 1e3
    );
    let (code, log) = robot.exit();
    assert_eq!(code, Some(3), "{log}");
    assert!(log.contains("no rt/lowstate for"), "{log}");
}

#[test]
fn the_remotes_chord_damps_at_once() {
    let _serial = one_at_a_time();
    let mut robot = FollowerOnDds::start("go2-estop", 25, 0.05);
    robot.serve_until_controlled();
    // L2 alone does nothing; L2 and B together damp (bit 5 of byte 2, bit 1 of byte 3).
    robot.twin.state.wireless_remote[2] = 1 << 5;
    let mut after_l2 = 0;
    robot.serve_until(|command| {
        assert_ne!(command, &damping(), "L2 alone damped");
        after_l2 += 1;
        after_l2 >= 200
    });
    robot.twin.state.wireless_remote[3] = 1 << 1;
    let pressed = Instant::now();
    robot.serve_until(|command| *command == damping());
    println!("the chord damped {:.1} ms after it was sent", pressed.elapsed().as_secs_f64() * 1e3);
    // The controller never gets the robot back: only damping follows, until the follower exits.
    robot.twin.state.wireless_remote = [0; 40];
    let (code, log) = robot.serve_until_exit(|command| {
        assert_eq!(command, &damping(), "a command other than damping after the stop");
    });
    assert_eq!(code, Some(3), "{log}");
    assert!(log.contains("emergency stop"), "{log}");
}

#[test]
fn a_low_battery_lies_the_robot_down_before_the_damping() {
    let _serial = one_at_a_time();
    let mut robot = FollowerOnDds::start("go2-battery", 26, 0.05);
    robot.serve_until_controlled();
    robot.twin.state.bms_state.soc = 15;
    // A controlled stop: the joints are brought to the lying pose, and then the damping.
    let mut last_targets = None;
    robot.serve_until(|command| {
        if *command == damping() {
            return true;
        }
        last_targets = Some(joint_command(command));
        false
    });
    let last = last_targets.expect("commands before the damping");
    let lying = lying_pose();
    for j in 0..12 {
        assert!((last.position[j] - lying[j]).abs() < 1e-3, "joint {j}: {:?}", last.position);
    }
    let (code, log) = robot.serve_until_exit(|command| assert_eq!(command, &damping()));
    assert_eq!(code, Some(3), "{log}");
    assert!(log.contains("battery at 15 %"), "{log}");
}

/// Writes `command` until the twin has taken it (DDS drops what is written before the reader
/// matched), and returns the twin's counts then.
fn until_taken(
    twin: &mut Go2Twin,
    writer: &mut tandem_shared::dds::Writer<LowCmd>,
    command: &LowCmd,
    counted: impl Fn(&TwinCounts) -> bool,
) -> TwinCounts {
    let start = Instant::now();
    while !counted(&twin.counts()) {
        assert!(start.elapsed() < Duration::from_secs(10), "the twin never took the command");
        writer.write(command).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        twin.take_commands();
    }
    twin.counts()
}

#[test]
fn the_twin_applies_only_signed_commands_after_the_vendor_controller_is_released() {
    let _serial = one_at_a_time();
    use tandem_shared::dds::RpcClient;
    use tandem_shared::transport::{Node, TransportConfig};
    let node = Node::open(&TransportConfig {
        team: "go2-crc".into(),
        listen: vec![format!("tcp/127.0.0.1:{}", free_port_pair())],
        connect: Vec::new(),
        tls: None,
        access: None,
    })
    .unwrap();
    let domain = 23;
    let options = TwinOptions { interface: "lo".into(), domain };
    let mut twin = Go2Twin::new(&node, "go2", &options, domain).unwrap();
    let participant =
        Participant::new(&DdsConfig { domain, interface: Some("lo".into()) }).unwrap();
    let mut writer = participant.writer::<LowCmd>(go2::LOWCMD_TOPIC).unwrap();
    let mut command = LowCmd::damping(3.0);
    command.motor_cmd[go2::sdk_slot(4)].kp = 20.0;
    command.motor_cmd[go2::sdk_slot(4)].q = 0.7;
    command.sign();
    let applied = |twin: &mut Go2Twin| {
        let mut out = tandem_shared::command::JointCommand::OFF;
        let sensors = tandem_scenarios::controller::Sensors::default();
        let leader = tandem_scenarios::controller::LeaderInput::NONE;
        use tandem_scenarios::controller::Controller;
        twin.tick(&sensors, &leader, &mut out);
        out
    };
    // The vendor controller holds the motors until released: the command is refused.
    let counts = until_taken(&mut twin, &mut writer, &command, |c| c.while_vendor > 0);
    assert_eq!(counts.commands, 0);
    assert_eq!(applied(&mut twin), tandem_shared::command::JointCommand::OFF);
    let mut switcher = RpcClient::new(&participant, go2::MOTION_SWITCHER_SERVICE).unwrap();
    switcher.call(go2::MOTION_SWITCHER_RELEASE_MODE, "{}", Duration::from_secs(5)).unwrap();
    // A bad CRC is refused, as the robot refuses it.
    let mut forged = command.clone();
    forged.crc ^= 1;
    let counts = until_taken(&mut twin, &mut writer, &forged, |c| c.bad_crc > 0);
    assert_eq!(counts.commands, 0);
    // A signed one is applied, in tandem's joint order (joint 4, FR's thigh, is SDK slot 1).
    until_taken(&mut twin, &mut writer, &command, |c| c.commands > 0);
    let out = applied(&mut twin);
    assert_eq!(out, joint_command(&command));
    assert_eq!((out.kp[4], out.position[4], out.kd[0]), (20.0, 0.7f32 as f64, 3.0));
}

#[test]
fn the_vendor_controller_comes_back_only_to_a_lying_robot() {
    let _serial = one_at_a_time();
    use tandem_shared::dds::RpcClient;
    let domain = 24;
    let participant =
        Participant::new(&DdsConfig { domain, interface: Some("lo".into()) }).unwrap();
    let mut states = participant.writer::<LowState>(go2::LOWSTATE_TOPIC).unwrap();
    let switcher = MotionSwitcher::serve(&participant).unwrap();
    // A participant of its own: RustDDS does not deliver between one participant's endpoints.
    let caller = Participant::new(&DdsConfig { domain, interface: Some("lo".into()) }).unwrap();
    let mut client = RpcClient::new(&caller, go2::MOTION_SWITCHER_SERVICE).unwrap();
    client.call(go2::MOTION_SWITCHER_RELEASE_MODE, "{}", Duration::from_secs(5)).unwrap();
    assert_eq!(switcher.mode(), "");
    let mut vendor = |state: &LowState| {
        let mut child = Command::new(program("tandem-follower", "TANDEM_FOLLOWER"))
            .args(["go2-vendor", "--iface", "lo", "--domain", &domain.to_string()])
            .stdin(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("tandem-follower is built");
        while child.try_wait().unwrap().is_none() {
            states.write(state).unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
        let output = child.wait_with_output().unwrap();
        (output.status.code(), String::from_utf8_lossy(&output.stderr).into_owned())
    };
    let mut standing = ServoTwin::lying();
    for joint in 0..12 {
        standing.state.motor_state[go2::sdk_slot(joint)].q = [0.0, 0.9, -1.8][joint % 3];
    }
    let (code, stderr) = vendor(&standing.state);
    assert_eq!(code, Some(3), "{stderr}");
    assert!(stderr.contains("not lying down"), "{stderr}");
    assert_eq!(switcher.mode(), "", "a standing robot stays released");
    let (code, stderr) = vendor(&ServoTwin::lying().state);
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(switcher.mode(), "normal");
}
