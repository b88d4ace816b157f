//! The follower's control tick in closed loop with rapier, trotting and walking at 0.3 m/s:
//! the time of one tick without the MPC solve (criterion's estimate is the mean of the timed
//! ticks; the median and p99 of every timed tick are printed at the end), and for comparison a
//! tick that includes its lock-step MPC solve. The physics steps between ticks are not timed.
//! `cargo bench -p tandem-scenarios --bench follower_tick`.

#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use std::cell::RefCell;
use std::path::Path;
use std::time::{Duration, Instant};
use tandem_follower::config::FollowerConfig;
use tandem_follower::port::LeaderInput;
use tandem_scenarios::closed_loop::ClosedLoop;
use tandem_scenarios::scenario::Scenario;
use tandem_shared::command::VelocityCommand;

/// One tick, timed, then the untimed physics; whether the tick solved the MPC.
fn tick(lp: &mut ClosedLoop) -> (Duration, bool) {
    let sensors = lp.sensors();
    let leader = LeaderInput::fresh(VelocityCommand { vx: 0.3, vy: 0.0, yaw_rate: 0.0 });
    let solves = lp.follower.status().mpc_solves;
    let start = Instant::now();
    lp.tick(&sensors, &leader);
    let elapsed = start.elapsed();
    let solved = lp.follower.status().mpc_solves > solves;
    lp.advance().unwrap();
    (elapsed, solved)
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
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
    let solving = RefCell::new(Vec::new());
    let mut group = c.benchmark_group("follower_tick");
    group.bench_function("tick without the MPC solve", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut timed = 0;
            while timed < iters {
                let (elapsed, solved) = tick(&mut lp.borrow_mut());
                if solved {
                    solving.borrow_mut().push(elapsed);
                } else {
                    plain.borrow_mut().push(elapsed);
                    total += elapsed;
                    timed += 1;
                }
            }
            total
        })
    });
    group.finish();
    for (name, samples) in [("without the MPC", plain), ("with a lock-step MPC solve", solving)] {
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
    assert_eq!(lp.borrow().follower.status().fallbacks, 0, "the loop kept walking");
}

criterion_group!(benches, bench);
criterion_main!(benches);
