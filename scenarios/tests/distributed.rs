//! `--distributed`: the follower and its scripted leader as real processes (`tandem-follower
//! run`, `tandem-leader run`) over Zenoh on loopback, the simulator serving the robot. The
//! binaries must be built and current (`cargo test --workspace` builds them; otherwise `cargo build -p
//! tandem-follower -p tandem-leader`).

use std::path::{Path, PathBuf};
use tandem_scenarios::distributed::DistributedOptions;
use tandem_scenarios::runner::{self, Backend, RunOptions};
use tandem_scenarios::scenario::{Scenario, ValidScenario};
use tandem_scenarios::summary::Summary;

/// A port whose successor is free too (the simulator's and the follower's).
fn free_port_pair() -> u16 {
    loop {
        let first = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = first.local_addr().unwrap().port();
        if port < u16::MAX && std::net::TcpListener::bind(("127.0.0.1", port + 1)).is_ok() {
            return port;
        }
    }
}

/// Runs the shipped scenario `case` distributed, as team `team`; returns its summary and its
/// output folder.
fn run_distributed(case: &str, team: &str) -> (Summary, PathBuf) {
    let options = DistributedOptions {
        team: team.into(),
        base_port: free_port_pair(),
        wait: false,
        tls: false,
        go2_dds: None,
    };
    run_with(case, &options)
}

fn run_with(case: &str, distributed: &DistributedOptions) -> (Summary, PathBuf) {
    let out = out_dir(distributed);
    let options = run_options(distributed, &out);
    (runner::run(&shipped(case), &options).unwrap(), out)
}

/// The shipped scenario `case`.
fn shipped(case: &str) -> ValidScenario {
    let cases = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    Scenario::from_file(&cases.join(format!("{case}.toml"))).unwrap()
}

/// A distributed run's output folder, one per team and test process.
fn out_dir(distributed: &DistributedOptions) -> PathBuf {
    std::env::temp_dir().join(format!("tandem-{}-{}", distributed.team, std::process::id()))
}

/// A quiet rapier run, distributed as `distributed` says, into `out`.
fn run_options(distributed: &DistributedOptions, out: &Path) -> RunOptions {
    RunOptions {
        backend: Backend::Rapier,
        seed: None,
        out_dir: out.to_path_buf(),
        progress: false,
        distributed: Some(distributed.clone()),
    }
}

/// A process's log in the run's folder (empty when it wrote none).
fn log(out: &Path, name: &str) -> String {
    std::fs::read_to_string(out.join(name)).unwrap_or_default()
}

/// The number the follower's exit line puts just before `label` (" commands taken"); 0 when
/// the log has no such count.
fn exit_count(log: &str, label: &str) -> u64 {
    let (before, _) = log.split_once(label).unwrap_or_default();
    before.rsplit(' ').next().and_then(|n| n.parse().ok()).unwrap_or(0)
}

#[test]
fn walk_forward_passes_with_the_follower_and_leader_as_processes() {
    let (summary, out) = run_distributed("walk-forward", "distributed-test");
    let follower_log = log(&out, "go2.tandem-follower.log");
    let leader_log = log(&out, "go2.tandem-leader.log");
    assert!(
        summary.passed,
        "{:?}\nfollower: {follower_log}\nleader: {leader_log}",
        summary.criteria
    );
    // The follower took the leader's commands and heartbeats, none malformed, and said it runs
    // unauthenticated on loopback.
    assert!(follower_log.contains("plain TCP on loopback"), "{follower_log}");
    let taken = exit_count(&follower_log, " commands taken");
    assert!(taken > 400, "10 s of commands at 50 Hz: {follower_log}");
    assert!(follower_log.contains(" 0 malformed"), "{follower_log}");
    // Stopped by SIGTERM at the end, the follower finished its recording: it opens with its
    // summary, and holds its status messages.
    let bytes = std::fs::read(out.join("go2.follower.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let count = |topic: &str| {
        summary
            .channels
            .values()
            .find(|c| c.topic == topic)
            .map(|c| summary.stats.as_ref().unwrap().channel_message_counts[&c.id])
            .unwrap_or_else(|| panic!("no {topic} in the follower's recording"))
    };
    assert!(count("/go2/status") > 400, "50 Hz for 10 s");
    // Enough to reconstruct an incident: every command received (with its verdict), every
    // heartbeat, and each tick's sensors and joint command.
    assert!(count("/go2/cmd_vel_received") >= taken, "every command taken, at least");
    assert!(count("/go2/heartbeat") > 150, "20 Hz for 10 s");
    for topic in ["/go2/joint_states", "/go2/imu", "/go2/joint_command"] {
        assert!(count(topic) > 4000, "{topic}: 500 Hz for 10 s");
    }
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn the_cbf_box_passes_with_the_lidar_crossing_the_robot_port() {
    let (summary, out) = run_distributed("paper-cbf-box", "distributed-cbf");
    let follower_log = log(&out, "go2.tandem-follower.log");
    assert!(summary.passed, "{:?}\n{follower_log}", summary.criteria);
    assert!(!follower_log.contains(" 0 LiDAR clouds"), "{follower_log}");
    let _ = std::fs::remove_dir_all(out);
}

/// The rod-coupled robot team: the follower as a process, its leader robot under the
/// simulated vendor controller, the rod between them.
#[test]
fn robot_robot_carrying_passes_with_the_follower_as_a_process() {
    let (summary, out) = run_distributed("robot-robot-carry", "distributed-carry");
    let follower_log = log(&out, "go2.tandem-follower.log");
    assert!(summary.passed, "{:?}\n{follower_log}", summary.criteria);
    let _ = std::fs::remove_dir_all(out);
}

/// Killing the leader (SIGKILL, mid-walk) makes the follower stop: its status says the leader
/// is lost within the heartbeat timeout plus one tick of the last heartbeat (to the status
/// period), and its velocity comes down to a stand. Then the follower itself is SIGKILL-ed:
/// its recording has no summary, but its complete chunks still read. The processes are started
/// by hand, as `--wait` asks a user to.
#[test]
fn killing_the_leader_stops_the_follower_and_a_killed_followers_recording_still_reads() {
    use std::process::{Command, Stdio};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicU64, Ordering};
    use tandem_scenarios::distributed::{FollowerProcess, process_args, program};
    use tandem_scenarios::scenario::ControllerSpec;
    use tandem_shared::msg::Message;
    use tandem_shared::msg::builtin_interfaces::Time;
    use tandem_shared::msg::geometry_msgs::TwistStamped;
    use tandem_shared::msg::tandem_msgs::FollowerStatus;
    use tandem_shared::transport::{Node, TransportConfig};

    let scenario = shipped("walk-forward");
    let distributed = DistributedOptions {
        team: "kill-test".into(),
        base_port: free_port_pair(),
        wait: true,
        tls: false,
        go2_dds: None,
    };
    let out = out_dir(&distributed);
    let _ = std::fs::remove_dir_all(&out);
    let options = run_options(&distributed, &out);
    let runner = {
        let scenario = scenario.clone();
        std::thread::Builder::new()
            .name("runner".into())
            .spawn(move || runner::run(&scenario, &options))
            .unwrap()
    };

    // The processes, as --wait prints them, once the runner has written their files.
    let robot = &scenario.robots[0];
    let ControllerSpec::Follower { config } = &robot.controller else { panic!("a follower") };
    let script = robot.command_script().unwrap().unwrap();
    let follower = FollowerProcess {
        name: &robot.name,
        config,
        script: Some(&script),
        drive: None,
        duration_s: scenario.duration_s,
    };
    let (follower_args, leader_args) = process_args(&distributed, 0, &follower, &out);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while !out.join("go2.leader.toml").exists() {
        assert!(std::time::Instant::now() < deadline, "the runner wrote no files");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let spawn = |name: &str, variable: &str, args: &[String]| {
        Command::new(program(name, variable))
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let mut follower_process = spawn("tandem-follower", "TANDEM_FOLLOWER", &follower_args);
    let mut leader_process = spawn("tandem-leader", "TANDEM_LEADER", &leader_args.unwrap());

    // Kill the leader at 4 s of simulated time, walking at 0.5 m/s.
    let node = Node::open(&TransportConfig {
        team: distributed.team.clone(),
        listen: Vec::new(),
        connect: vec![format!("tcp/127.0.0.1:{}", distributed.base_port)],
        tls: None,
        access: None,
    })
    .unwrap();
    let sim_time = Arc::new(AtomicU64::new(0f64.to_bits()));
    let t = Arc::clone(&sim_time);
    let _clock = node
        .subscribe_clock::<Time, _>(move |stamp| {
            t.store(stamp.to_seconds().to_bits(), Ordering::Relaxed)
        })
        .unwrap();
    while f64::from_bits(sim_time.load(Ordering::Relaxed)) < 4.0 {
        assert!(!runner.is_finished(), "the run ended before the kill");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    leader_process.kill().unwrap();
    leader_process.wait().unwrap();
    let summary = runner.join().unwrap().unwrap();
    follower_process.kill().unwrap();
    follower_process.wait().unwrap();
    drop(node);

    // The killed follower's file: no summary, its complete chunks read.
    let bytes = std::fs::read(out.join("go2.follower.mcap")).unwrap();
    assert!(!matches!(mcap::Summary::read(&bytes), Ok(Some(_))), "a killed run wrote no summary");
    let (mut statuses, mut twists) = (Vec::new(), Vec::new());
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let Ok(message) = message else { break }; // the chunk cut short by the kill
        match message.channel.topic.as_str() {
            "/go2/status" => statuses.push(FollowerStatus::from_cdr(&message.data).unwrap()),
            "/go2/base_twist" => twists.push(TwistStamped::from_cdr(&message.data).unwrap()),
            _ => {}
        }
    }
    assert!(statuses.len() > 300, "6 s of status at 50 Hz: {}", statuses.len());

    // The last heartbeat shows as the last rise of the count; the loss as the first status
    // that says so after it.
    let time = |s: &FollowerStatus| s.header.stamp.to_seconds();
    let last_beat = statuses
        .windows(2)
        .filter(|w| w[1].heartbeats_received > w[0].heartbeats_received)
        .map(|w| time(&w[1]))
        .next_back()
        .unwrap();
    let lost = statuses
        .iter()
        .find(|s| time(s) > last_beat && s.mode == FollowerStatus::MODE_LEADER_LOST)
        .map(time)
        .expect("the follower noticed");
    // Within a heartbeat period (50 ms) and a status period of the kill, or soon after it.
    assert!((3.9..4.5).contains(&last_beat), "{last_beat}");
    let (timeout, tick, status_period) = (0.3, 1.0 / 500.0, 1.0 / 50.0);
    assert!(
        lost - last_beat <= timeout + tick + status_period,
        "lost at {lost} s, last heartbeat by {last_beat} s"
    );
    assert!(lost - last_beat >= timeout - status_period, "not before the timeout: {lost}");
    // Walking at 0.5 m/s before, trotting in place (the command ramped down at a_max, the
    // estimate still sways by a few cm/s) 2 s later.
    let speed_at = |t0: f64| {
        let near: Vec<f64> = twists
            .iter()
            .filter(|m| (m.header.stamp.to_seconds() - t0).abs() < 0.3)
            .map(|m| m.twist.linear.x.hypot(m.twist.linear.y))
            .collect();
        near.iter().sum::<f64>() / near.len() as f64
    };
    assert!(speed_at(last_beat - 0.5) > 0.35, "walking before: {}", speed_at(last_beat - 0.5));
    assert!(speed_at(lost + 2.0) < 0.15, "standing after: {}", speed_at(lost + 2.0));
    // The simulator saw the follower stand too: the run's tracking of 0.5 m/s fails.
    assert!(!summary.passed);
    let _ = std::fs::remove_dir_all(out);
}
