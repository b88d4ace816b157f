//! `--distributed`: the follower and its scripted leader as real processes (`tandem-follower
//! run`, `tandem-leader run`) over Zenoh on loopback, the simulator serving the robot. The
//! binaries must be built and current (`cargo test --workspace` builds them; otherwise `cargo build -p
//! tandem-follower -p tandem-leader`).

use std::path::{Path, PathBuf};
use tandem_scenarios::distributed::DistributedOptions;
use tandem_scenarios::runner::{self, Backend, RunOptions, Summary};
use tandem_scenarios::scenario::Scenario;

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
    let cases = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    let scenario = Scenario::from_file(&cases.join(format!("{case}.toml"))).unwrap();
    let out = std::env::temp_dir().join(format!("tandem-{team}-{}", std::process::id()));
    let options = RunOptions {
        backend: Backend::Rapier,
        seed: None,
        out_dir: out.clone(),
        progress: false,
        distributed: Some(DistributedOptions {
            team: team.into(),
            base_port: free_port_pair(),
            wait: false,
        }),
    };
    (runner::run(&scenario, &options).unwrap(), out)
}

#[test]
fn walk_forward_passes_with_the_follower_and_leader_as_processes() {
    let (summary, out) = run_distributed("walk-forward", "distributed-test");
    let log = |name: &str| std::fs::read_to_string(out.join(name)).unwrap_or_default();
    let follower_log = log("go2.tandem-follower.log");
    let leader_log = log("go2.tandem-leader.log");
    assert!(
        summary.passed,
        "{:?}\nfollower: {follower_log}\nleader: {leader_log}",
        summary.criteria
    );
    // The follower took the leader's commands and heartbeats, none malformed, and said it runs
    // unauthenticated on loopback.
    assert!(follower_log.contains("plain TCP on loopback"), "{follower_log}");
    let taken: u64 = follower_log
        .split(" commands taken")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(taken > 400, "10 s of commands at 50 Hz: {follower_log}");
    assert!(follower_log.contains(" 0 malformed"), "{follower_log}");
    // Stopped by SIGTERM at the end, the follower finished its recording: it opens with its
    // summary, and holds its status messages.
    let bytes = std::fs::read(out.join("go2.follower.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let statuses = summary
        .channels
        .values()
        .find(|c| c.topic == "/go2/status")
        .map(|c| summary.stats.as_ref().unwrap().channel_message_counts[&c.id])
        .unwrap();
    assert!(statuses > 400, "50 Hz for 10 s: {statuses}");
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn the_cbf_box_passes_with_the_lidar_crossing_the_robot_port() {
    let (summary, out) = run_distributed("paper-cbf-box", "distributed-cbf");
    let follower_log =
        std::fs::read_to_string(out.join("go2.tandem-follower.log")).unwrap_or_default();
    assert!(summary.passed, "{:?}\n{follower_log}", summary.criteria);
    assert!(!follower_log.contains(" 0 LiDAR clouds"), "{follower_log}");
    let _ = std::fs::remove_dir_all(out);
}

/// The rod-coupled robot team: the follower as a process, its leader robot under the
/// simulated vendor controller, the rod between them.
#[test]
fn robot_robot_carrying_passes_with_the_follower_as_a_process() {
    let (summary, out) = run_distributed("robot-robot-carry", "distributed-carry");
    let follower_log =
        std::fs::read_to_string(out.join("go2.tandem-follower.log")).unwrap_or_default();
    assert!(summary.passed, "{:?}\n{follower_log}", summary.criteria);
    let _ = std::fs::remove_dir_all(out);
}
