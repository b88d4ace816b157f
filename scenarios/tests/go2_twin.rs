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
use tandem_scenarios::twin::{Go2Twin, MotionSwitcher, TwinCounts, TwinOptions, joint_command};
use tandem_shared::dds::{DdsConfig, Participant};
use tandem_shared::go2;
use tandem_shared::msg::unitree_go::{LowCmd, LowState};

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

#[test]
fn the_follower_binary_stands_and_trots_the_go2_twin() {
    let cases = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    let scenario = Scenario::from_file(&cases.join("walk-forward.toml")).unwrap();
    let distributed = DistributedOptions {
        team: "go2-twin".into(),
        base_port: free_port_pair(),
        go2_dds: Some(TwinOptions { interface: "lo".into(), domain: 21 }),
        ..DistributedOptions::default()
    };
    let out = temp_dir("walk");
    let options = RunOptions {
        backend: Backend::Rapier,
        seed: None,
        out_dir: out.clone(),
        progress: false,
        distributed: Some(distributed),
    };
    let summary = runner::run(&scenario, &options).unwrap();
    let log = std::fs::read_to_string(out.join("go2.tandem-follower.log")).unwrap_or_default();
    assert!(!summary.fell, "the robot fell; follower log:\n{log}");
    assert!(summary.passed, "{:#?}\nfollower log:\n{log}", summary.criteria);
    // It walked under tandem's controller, not the stand-up's PD alone.
    assert!(log.contains("0 fallbacks"), "{log}");
    let ticks = summary.controllers.get("go2").map_or(0, |c| c.ticks);
    assert!(ticks > 4000, "{ticks} controller ticks in 10 s at 500 Hz");
}

/// A robot without physics: its joints go where the last command's position targets say (the
/// motors as ideal servos), so that the follower stands it up and then controls it.
struct ServoTwin {
    state: LowState,
}

impl ServoTwin {
    fn lying() -> Self {
        let mut state = LowState::default();
        let lying = [0.0, 1.36, -2.65];
        for joint in 0..12 {
            let side = if (joint / 3) % 2 == 1 && joint % 3 == 0 { -1.0 } else { 1.0 };
            state.motor_state[go2::sdk_slot(joint)].q = side * lying[joint % 3];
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

#[test]
fn the_watchdog_damps_when_the_twin_stops() {
    // 50 ms unless asked (TANDEM_WATCHDOG_S=0.008 measures a real robot's setting): a test
    // machine shared with other tests must not trip it before the twin stops.
    let watchdog_s: f64 =
        std::env::var("TANDEM_WATCHDOG_S").ok().and_then(|v| v.parse().ok()).unwrap_or(0.05);
    let domain = 22;
    let participant =
        Participant::new(&DdsConfig { domain, interface: Some("lo".into()) }).unwrap();
    let mut states = participant.writer::<LowState>(go2::LOWSTATE_TOPIC).unwrap();
    let mut commands = participant.reader::<LowCmd>(go2::LOWCMD_TOPIC).unwrap();
    let switcher = MotionSwitcher::serve(&participant).unwrap();
    let dir = temp_dir("watchdog");
    let log_path = dir.join("follower.log");
    let log = std::fs::File::create(&log_path).unwrap();
    let port = free_port_pair();
    let mut follower = Command::new(program("tandem-follower", "TANDEM_FOLLOWER"))
        .args(["run", "--name", "go2", "--team", "go2-watchdog"])
        .args(["--listen", &format!("tcp/127.0.0.1:{port}")])
        .args(["--robot", "go2", "--iface", "lo", "--domain", &domain.to_string()])
        .args(["--set", &format!("go2.watchdog_s={watchdog_s}")])
        .stdin(Stdio::null())
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .spawn()
        .expect("tandem-follower is built (cargo build -p tandem-follower)");
    let damping = LowCmd::damping(2.0);
    let mut twin = ServoTwin::lying();
    let period = Duration::from_millis(2);
    let start = Instant::now();
    let mut controlled = 0;
    let mut next = start;
    let mut last_state = start;
    // Serve until the controller has run a while (past the 2 s stand-up), at most 60 s.
    while controlled < 1500 {
        assert!(start.elapsed() < Duration::from_secs(60), "no control after 60 s");
        twin.state.tick = start.elapsed().as_millis() as u32;
        twin.state.sign();
        states.write(&twin.state).unwrap();
        last_state = Instant::now();
        while let Ok(Some(command)) = commands.take() {
            assert!(command.crc_ok(), "every LowCmd is signed");
            assert_ne!(command, damping, "damped before the twin stopped: {:?}", switcher.mode());
            twin.follow(&command);
            controlled += 1;
        }
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    assert_eq!(switcher.mode(), "", "the follower released the vendor controller");
    // The twin stops publishing; the follower must damp on its own.
    let mut damped_after = None;
    while last_state.elapsed() < Duration::from_secs(2) {
        if let Ok(Some(command)) = commands.wait(Duration::from_millis(1)) {
            if command == damping {
                damped_after.get_or_insert(last_state.elapsed());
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
    let status = follower.wait().unwrap();
    let log = std::fs::read_to_string(&log_path).unwrap();
    assert_eq!(status.code(), Some(3), "{log}");
    assert!(log.contains("no rt/lowstate for"), "{log}");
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
    let mut twin = Go2Twin::new(&node, "go2", &options, domain, 500.0).unwrap();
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
