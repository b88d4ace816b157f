//! The follower's controller in closed loop with the rapier backend: its scenarios pass, the control tick allocates nothing (the MPC solve aside: clarabel's own allocation),
//! a non-finite reading or a stale leader never reaches the motors as anything but a safe
//! command.

#[path = "../../follower/tests/support/counting_allocator.rs"]
mod counting_allocator;

use counting_allocator::allocations_in;
use std::path::Path;
use tandem_follower::config::FollowerConfig;
use tandem_follower::estimation::TickFault;
use tandem_follower::port::LeaderInput;
use tandem_scenarios::closed_loop::ClosedLoop;
use tandem_scenarios::runner::{self, Backend, RunOptions};
use tandem_scenarios::scenario::{ControllerSpec, Scenario};
use tandem_scenarios::summary::Summary;
use tandem_shared::command::VelocityCommand;

/// The follower's shipped scenarios (locomotion, then the paper's experiments); each must pass
/// on rapier.
const FOLLOWER_CASES: [&str; 18] = [
    "trot-in-place",
    "walk-forward",
    "walk-lateral",
    "turn",
    "walk-turn",
    "push-recovery",
    "paper-push-recovery",
    "paper-push-recovery-strong",
    "paper-circular-force",
    "paper-push-pull",
    "paper-loaded-push",
    "paper-loaded-push-declared",
    "paper-cbf-box",
    "cbf-box-inside-margin",
    "admittance-steps",
    "overload-stop",
    "human-robot-carry",
    "robot-robot-carry",
];

fn rapier(out_dir: std::path::PathBuf) -> RunOptions {
    RunOptions { backend: Backend::Rapier, seed: None, out_dir, progress: false, distributed: None }
}

#[test]
fn the_follower_scenarios_pass_on_rapier() {
    let cases = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    let mut failures = Vec::new();
    for name in FOLLOWER_CASES {
        let scenario = Scenario::from_file(&cases.join(format!("{name}.toml"))).unwrap();
        let out =
            std::env::temp_dir().join(format!("tandem-follower-{}-{name}", std::process::id()));
        let summary = runner::run(&scenario, &rapier(out.clone())).unwrap();
        if !summary.passed {
            failures.push(format!("{name}: fell {} criteria {:?}", summary.fell, summary.criteria));
        }
        // The paper's figures: force and velocity response, height, TAPS, and the distance to
        // the obstacle wherever the CBF saw one.
        let compliance = std::fs::read_to_string(out.join("go2_compliance.svg")).unwrap();
        assert!(compliance.contains("gait period"), "{name}");
        assert_eq!(
            compliance.contains("distance to the nearest obstacle"),
            matches!(name, "paper-cbf-box" | "cbf-box-inside-margin" | "robot-robot-carry"),
            "{name}: the obstacle panel"
        );
        let forces = std::fs::read_to_string(out.join("go2_forces.svg")).unwrap();
        assert!(forces.contains("estimated") && forces.contains("F_y [N]"), "{name}");
        let _ = std::fs::remove_dir_all(out);
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A shipped case on rapier, its first robot a follower whose configuration has `keys` in its
/// table `table` (and the defaults elsewhere).
fn run_configured(case: &str, table: &str, keys: toml::Table) -> Summary {
    let cases = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    let mut scenario =
        Scenario::from_file(&cases.join(format!("{case}.toml"))).unwrap().into_scenario();
    let mut config = toml::Table::new();
    config.insert(table.into(), keys.into());
    scenario.robots[0].controller = ControllerSpec::Follower { config };
    let scenario = scenario.validate().unwrap();
    let out = std::env::temp_dir().join(format!("tandem-configured-{case}-{}", std::process::id()));
    let summary = runner::run(&scenario, &rapier(out.clone())).unwrap();
    let _ = std::fs::remove_dir_all(out);
    summary
}

/// overload-stop with the stop's delay beyond the run: the follower walks off with the fallen
/// leader's lean, which the stop prevents (the scenario's drift criterion can fail).
#[test]
fn without_the_controlled_stop_the_follower_walks_off_with_the_fallen_leader() {
    let summary =
        run_configured("overload-stop", "admittance", toml::toml! { overload_after_s = 100.0 });
    let value = |name: &str| summary.metrics[name].unwrap();
    assert_eq!(value("controlled_stops"), 0.0);
    assert!(value("base_drift_m") >= 1.3, "{:?}", summary.criteria);
    assert!(!summary.passed);
}

/// admittance-steps with the admittance off: the follower only leans on its locomotion's
/// stiffness, and the response criterion, judged on the true velocity, fails (it scores about
/// 1: the law's motion is missing).
#[test]
fn without_the_admittance_the_response_criterion_fails() {
    let summary = run_configured("admittance-steps", "admittance", toml::toml! { enabled = false });
    let error = summary.metrics["admittance_response_error"].unwrap();
    assert!(error > 0.8, "{error}");
    assert!(!summary.passed && !summary.fell, "{:?}", summary.criteria);
}

/// paper-push-recovery-strong with the footstep reach of before (0.2 m): the first 30 N·s push
/// throws the follower over, which the reach of 0.28 m prevents.
#[test]
fn the_strong_pushes_need_the_longer_reach() {
    let summary =
        run_configured("paper-push-recovery-strong", "footstep", toml::toml! { reach_m = 0.2 });
    assert!(summary.fell && !summary.passed, "{:?}", summary.criteria);
}

/// The feet carry the walking robot's weight: their mean normal force sum, from every physics
/// step, is m g within 1 % (sampled at 100 Hz it aliased with the trot to 8 % less).
#[test]
fn the_walking_robots_feet_carry_its_weight() {
    let cases = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    let scenario = Scenario::from_file(&cases.join("walk-forward.toml")).unwrap();
    let weight = scenario.world().robots[0].model.total_mass() * scenario.world().gravity;
    let out = std::env::temp_dir().join(format!("tandem-weight-{}", std::process::id()));
    let summary = runner::run(&scenario, &rapier(out.clone())).unwrap();
    let _ = std::fs::remove_dir_all(out);
    let feet = summary.metrics["foot_force_sum_mean_n"].unwrap();
    assert!((feet - weight).abs() < 0.01 * weight, "{feet} N against m g = {weight} N");
}

/// The trot-in-place world with a follower of `config`.
fn closed_loop(config: FollowerConfig) -> ClosedLoop {
    let cases = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    let scenario = Scenario::from_file(&cases.join("trot-in-place.toml")).unwrap();
    ClosedLoop::new(&scenario, config).unwrap()
}

#[test]
fn the_control_tick_allocates_nothing_but_clarabel_does_in_a_solve() {
    let mut lp = closed_loop(FollowerConfig::default());
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);
    let leader = LeaderInput::fresh(VelocityCommand { vx: 0.3, vy: 0.0, yaw_rate: 0.2 });
    let (mut plain, mut with_solve) = (0, 0);
    // 2 s: standing, the start of the trot, walking and turning.
    for k in 0..1000 {
        let sensors = lp.sensors();
        let solves = lp.follower.report().counters.mpc_solves;
        let count = allocations_in(|| lp.tick(&sensors, &leader));
        if k >= 1 {
            if lp.follower.report().counters.mpc_solves > solves {
                assert!(count <= 1, "tick {k} with an MPC solve allocated {count} times");
                with_solve += 1;
            } else {
                assert_eq!(count, 0, "tick {k} allocated");
                plain += 1;
            }
        }
        lp.advance().unwrap();
    }
    assert!(plain > 800 && with_solve > 50, "{plain} plain ticks, {with_solve} with a solve");
    assert_eq!(lp.follower.report().counters.fallbacks, 0);
}

#[test]
fn a_non_finite_reading_gives_damping_and_the_loop_recovers() {
    let mut lp = closed_loop(FollowerConfig::default());
    let leader = LeaderInput::fresh(VelocityCommand::STOP);
    for _ in 0..400 {
        let sensors = lp.sensors();
        lp.tick(&sensors, &leader);
        lp.advance().unwrap();
    }
    let mut bad = lp.sensors();
    bad.joints.velocity[4] = f64::NAN;
    lp.tick(&bad, &leader);
    assert!(lp.command.is_finite());
    assert_eq!(lp.command, tandem_follower::locomotion::leg_control::damping(2.0));
    assert_eq!(lp.follower.report().counters.fallbacks, 1);
    assert_eq!(lp.follower.report().fault, Some(TickFault::NonFiniteSensors), "named");
    lp.advance().unwrap();
    for _ in 0..400 {
        let sensors = lp.sensors();
        lp.tick(&sensors, &leader);
        assert!(lp.command.is_finite());
        lp.advance().unwrap();
    }
    assert_eq!(lp.follower.report().counters.fallbacks, 1, "one bad reading, one fallback");
    assert_eq!(lp.follower.report().fault, None, "the next tick made its command");
    let height = lp.sim.robot_state(0).config.position.z;
    assert!(height > 0.25, "still standing after the bad reading: {height}");
}

#[test]
fn a_stale_leader_command_counts_as_a_stop() {
    let config = FollowerConfig::default();
    let timeout = config.control.command_timeout_s;
    let mut fresh = closed_loop(config.clone());
    let mut stale = closed_loop(config);
    let walk = VelocityCommand { vx: 0.5, vy: 0.0, yaw_rate: 0.0 };
    for _ in 0..1000 {
        let sensors = fresh.sensors();
        fresh.tick(&sensors, &LeaderInput::fresh(walk));
        fresh.advance().unwrap();
        let sensors = stale.sensors();
        stale.tick(&sensors, &LeaderInput { command: walk, age_s: timeout * 1.01 });
        stale.advance().unwrap();
    }
    let moved = |lp: &ClosedLoop| lp.sim.robot_state(0).config.position.x;
    assert!(moved(&fresh) > 0.4, "the fresh command walks: {}", moved(&fresh));
    assert!(moved(&stale).abs() < 0.1, "the stale one stands: {}", moved(&stale));
    let reference = fresh.follower.report().reference_velocity.x;
    assert!(reference > 0.4, "{reference}");
    // Only the admittance term (estimator noise inside the dead band, mostly) moves it.
    let stale_reference = stale.follower.report().reference_velocity.x;
    assert!(stale_reference.abs() < 0.05, "{stale_reference}");
}

#[test]
fn with_the_mpc_on_its_own_thread_the_tick_allocates_nothing_and_the_robot_walks() {
    let layer = FollowerConfig::parse_override("mpc.thread=true").unwrap();
    let mut lp = closed_loop(FollowerConfig::layered(&[("--set", layer)]).unwrap());
    let leader = LeaderInput::fresh(VelocityCommand { vx: 0.3, vy: 0.0, yaw_rate: 0.0 });
    for k in 0..1500 {
        let sensors = lp.sensors();
        let count = allocations_in(|| lp.tick(&sensors, &leader));
        assert!(k == 0 || count == 0, "tick {k} allocated {count} times");
        lp.advance().unwrap();
    }
    let state = lp.sim.robot_state(0);
    assert!(state.config.position.z > 0.25, "standing: {}", state.config.position.z);
    assert!(state.config.position.x > 0.4, "walked: {}", state.config.position.x);
    let status = lp.follower.report().counters;
    assert_eq!((status.fallbacks, status.mpc_failures), (0, 0));
    assert!(status.mpc_solves > 90, "a problem every 30 ms: {}", status.mpc_solves);
}
