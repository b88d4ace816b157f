//! The follower's control tick in closed loop with rapier, trotting and walking at 0.3 m/s:
//! the time of one tick without the MPC solve (criterion's estimate is the mean of the timed
//! ticks; the median and p99 of every timed tick are printed at the end), and for comparison a
//! tick that includes its lock-step MPC solve. The physics steps between ticks are not timed.
//! Each of the tick's four stages (estimation, compliance, gait, whole body) is timed too, and
//! its median and p99 over the ticks without the MPC are printed.
//! `cargo bench -p tandem-scenarios --bench follower_tick`.
//!
//! And the tick without the MPC once more in the same run, while an intruder with a valid team
//! certificate of another name floods a follower node of this process over mutual TLS on
//! loopback with [`FLOOD_PER_S`] puts a second on the follower's protected keys and wildcards of
//! them (each refused by the node's access control on Zenoh's threads): what the attack costs
//! the tick on this machine's cores.

#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use std::cell::RefCell;
use std::path::Path;
use std::time::{Duration, Instant};
use tandem_follower::config::FollowerConfig;
use tandem_follower::controller::{Stage, StageObserver};
use tandem_follower::port::LeaderInput;
use tandem_scenarios::closed_loop::ClosedLoop;
use tandem_scenarios::scenario::Scenario;
use tandem_shared::command::VelocityCommand;

/// The time each stage of a tick took.
struct StageTimer {
    last: Instant,
    took: [Duration; 4],
}

impl StageObserver for StageTimer {
    fn stage_done(&mut self, stage: Stage) {
        let now = Instant::now();
        self.took[stage as usize] = now - self.last;
        self.last = now;
    }
}

/// One tick, timed, then the untimed physics; whether the tick solved the MPC; its stages' times.
fn tick(lp: &mut ClosedLoop) -> (Duration, bool, [Duration; 4]) {
    let sensors = lp.sensors();
    let leader = LeaderInput::fresh(VelocityCommand { vx: 0.3, vy: 0.0, yaw_rate: 0.0 });
    let solves = lp.follower.report().counters.mpc_solves;
    let start = Instant::now();
    let mut stages = StageTimer { last: start, took: [Duration::ZERO; 4] };
    lp.follower.tick_observed(&sensors, &leader, &mut lp.command, &mut stages);
    let elapsed = start.elapsed();
    let solved = lp.follower.report().counters.mpc_solves > solves;
    lp.advance().unwrap();
    (elapsed, solved, stages.took)
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// The intruder's rate: small messages as fast as a shared Wi-Fi carries them, about.
const FLOOD_PER_S: u32 = 10_000;

/// A follower node (its access control, its subscriptions on its command and sensor keys) and an
/// intruder flooding it from a thread until the returned flag is set; returns the flag, the
/// intruder's thread (its count of puts) and the node.
fn flood() -> (
    std::sync::Arc<std::sync::atomic::AtomicBool>,
    std::thread::JoinHandle<u64>,
    tandem_shared::transport::Node,
    Vec<tandem_shared::transport::Subscription>,
) {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    use tandem_shared::keys::Topic;
    use tandem_shared::msg::geometry_msgs::TwistStamped;
    use tandem_shared::msg::sensor_msgs::{Imu, JointState, PointCloud2};
    use tandem_shared::msg::tandem_msgs::Heartbeat;
    use tandem_shared::pki;
    use tandem_shared::transport::{Access, Node, Pairing, TransportConfig};
    use zenoh::Wait;
    let dir = std::env::temp_dir().join(format!("tandem-flood-pki-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    pki::init(&dir, "flood").unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let endpoint = format!("tls/127.0.0.1:{port}");
    let pairing = Pairing {
        follower: "go2".into(),
        leader: "go2-leader".into(),
        bridge: Some("sim".into()),
        drives: None,
    };
    let config = |me: &str, listen: Vec<String>, connect: Vec<String>| TransportConfig {
        team: "flood".into(),
        listen,
        connect,
        tls: Some(pki::issue(&dir, me, &[]).unwrap()),
        access: Some(Access { me: "go2".into(), pairings: vec![pairing.clone()] }),
    };
    let node = Node::open(&config("go2", vec![endpoint.clone()], vec![])).unwrap();
    let subscriptions = vec![
        node.subscribe::<TwistStamped, _>("go2", Topic::CmdVel, 256, |_| {}).unwrap(),
        node.subscribe::<Heartbeat, _>("go2", Topic::Heartbeat, 256, |_| {}).unwrap(),
        node.subscribe::<JointState, _>("go2", Topic::JointStates, 4096, |_| {}).unwrap(),
        node.subscribe::<Imu, _>("go2", Topic::Imu, 4096, |_| {}).unwrap(),
        node.subscribe::<PointCloud2, _>("go2", Topic::Lidar, 1_700_000, |_| {}).unwrap(),
    ];
    let mut intruder = config("intruder", vec![], vec![endpoint]).zenoh_config().unwrap();
    intruder.insert_json5("access_control", "{ enabled: false }").unwrap();
    let intruder = zenoh::open(intruder).wait().unwrap();
    let keys = [
        "tandem/flood/go2/cmd_vel",
        "tandem/flood/go2/heartbeat",
        "tandem/flood/go2/robot/joint_states",
        "tandem/flood/go2/robot/lidar",
        "tandem/flood/*/cmd_vel",
        "tandem/flood/go2/**",
        "tandem/**",
    ];
    let publishers: Vec<_> =
        keys.iter().map(|key| intruder.declare_publisher(*key).wait().unwrap()).collect();
    let stop = Arc::new(AtomicBool::new(false));
    let done = Arc::clone(&stop);
    let thread = std::thread::Builder::new()
        .name("intruder".into())
        .spawn(move || {
            let (mut sent, start) = (0u64, Instant::now());
            let period = Duration::from_secs(1) / FLOOD_PER_S;
            while !done.load(Ordering::Relaxed) {
                let publisher = &publishers[sent as usize % publishers.len()];
                sent += u64::from(publisher.put(vec![0u8, 1, 0, 0, 1, 2, 3, 4]).wait().is_ok());
                if let Some(wait) =
                    (start + period * sent as u32).checked_duration_since(Instant::now())
                {
                    std::thread::sleep(wait);
                }
            }
            let _ = intruder.close().wait();
            sent
        })
        .unwrap();
    (stop, thread, node, subscriptions)
}

fn bench(c: &mut Criterion) {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/trot-in-place.toml");
    let scenario = Scenario::from_file(&file).unwrap();
    let lp = RefCell::new(ClosedLoop::new(&scenario, FollowerConfig::default()).unwrap());
    // Past the start-up and into the trot.
    for _ in 0..500 {
        tick(&mut lp.borrow_mut());
    }
    let plain = RefCell::new(Vec::new());
    let plain_stages = RefCell::new(Vec::new());
    let solving = RefCell::new(Vec::new());
    let mut group = c.benchmark_group("follower_tick");
    group.bench_function("tick without the MPC solve", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut timed = 0;
            while timed < iters {
                let (elapsed, solved, stages) = tick(&mut lp.borrow_mut());
                if solved {
                    solving.borrow_mut().push(elapsed);
                } else {
                    plain.borrow_mut().push(elapsed);
                    plain_stages.borrow_mut().push(stages);
                    total += elapsed;
                    timed += 1;
                }
            }
            total
        })
    });
    let (stop, intruder, node, _subscriptions) = flood();
    // Until the flood is refused at the node's edge: its subscriptions have reached the intruder.
    let deadline = Instant::now() + Duration::from_secs(10);
    while node.rejected_commands().count().unwrap() == 0 {
        assert!(Instant::now() < deadline, "the flood never reached the follower's node");
        std::thread::sleep(Duration::from_millis(10));
    }
    let flooded = RefCell::new(Vec::new());
    let flooded_solving = RefCell::new(Vec::new());
    group.bench_function("tick without the MPC solve, under a flood", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut timed = 0;
            while timed < iters {
                let (elapsed, solved, _) = tick(&mut lp.borrow_mut());
                if solved {
                    flooded_solving.borrow_mut().push(elapsed);
                } else {
                    flooded.borrow_mut().push(elapsed);
                    total += elapsed;
                    timed += 1;
                }
            }
            total
        })
    });
    group.finish();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent = intruder.join().unwrap();
    let refused = node.rejected_commands().count().unwrap();
    println!("the flood: {sent} puts sent, {refused} refused by the follower node");
    let quantiles = |samples: &RefCell<Vec<Duration>>| {
        let mut s = samples.borrow().clone();
        s.sort();
        (percentile(&s, 0.5), percentile(&s, 0.99))
    };
    let ((p50, p99), (flood_p50, flood_p99)) = (quantiles(&plain), quantiles(&flooded));
    println!(
        "under the flood / without: median {:.2}x, p99 {:.2}x",
        flood_p50.as_secs_f64() / p50.as_secs_f64(),
        flood_p99.as_secs_f64() / p99.as_secs_f64()
    );
    for (name, samples) in [
        ("without the MPC", plain),
        ("with a lock-step MPC solve", solving),
        ("without the MPC, under the flood", flooded),
    ] {
        let mut s = samples.into_inner();
        s.sort();
        if !s.is_empty() {
            println!(
                "follower tick {name}: {} ticks, median {:?}, p99 {:?}, max {:?}",
                s.len(),
                percentile(&s, 0.5),
                percentile(&s, 0.99),
                s[s.len() - 1]
            );
        }
    }
    let stages = plain_stages.into_inner();
    for stage in Stage::ALL {
        let mut s: Vec<Duration> = stages.iter().map(|took| took[stage as usize]).collect();
        s.sort();
        if !s.is_empty() {
            println!(
                "  stage {}: median {:?}, p99 {:?}",
                stage.name(),
                percentile(&s, 0.5),
                percentile(&s, 0.99)
            );
        }
    }
    assert_eq!(lp.borrow().follower.report().counters.fallbacks, 0, "the loop kept walking");
}

criterion_group!(benches, bench);
criterion_main!(benches);
