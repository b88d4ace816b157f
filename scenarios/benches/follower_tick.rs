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
use tandem_follower::Vector12;
use tandem_follower::config::FollowerConfig;
use tandem_follower::controller::Follower;
use tandem_follower::port::{JointReadings, LeaderInput, Sensors};
use tandem_scenarios::runner::{self, Backend};
use tandem_scenarios::scenario::Scenario;
use tandem_scenarios::sensors::ImuSensor;
use tandem_scenarios::sim::Simulator;
use tandem_shared::command::{JointCommand, VelocityCommand};

struct Loop {
    sim: Box<dyn Simulator>,
    imu: ImuSensor,
    follower: Follower,
    applied: Vector12,
    command: JointCommand,
    step: u64,
}

impl Loop {
    fn new() -> Self {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/trot-in-place.toml");
        let world = runner::world_spec(&Scenario::from_file(&file).unwrap()).unwrap();
        let sim = runner::build_simulator(Backend::Rapier, &world).unwrap();
        let model = &world.robots[0].model;
        let (_, site) = model.site("imu").unwrap();
        let mut imu = ImuSensor::new(
            nalgebra::Isometry3::from_parts(site.position.into(), site.orientation),
            world.gravity,
        );
        imu.update(&sim.robot_state(0), world.dt);
        let follower = Follower::new(FollowerConfig::default(), model).unwrap();
        Self { sim, imu, follower, applied: Vector12::zeros(), command: JointCommand::OFF, step: 0 }
    }

    /// One tick, timed, then two untimed physics steps; whether the tick solved the MPC.
    fn tick(&mut self) -> (Duration, bool) {
        let state = self.sim.robot_state(0);
        let sensors = Sensors {
            time_s: self.step as f64 * self.sim.dt(),
            joints: JointReadings {
                position: state.config.joints.into(),
                velocity: std::array::from_fn(|j| state.velocity[6 + j]),
                torque: self.applied.into(),
            },
            imu: self.imu.reading().unwrap(),
        };
        let leader = LeaderInput::fresh(VelocityCommand { vx: 0.3, vy: 0.0, yaw_rate: 0.0 });
        let solves = self.follower.status().mpc_solves;
        let start = Instant::now();
        self.follower.step(&sensors, &leader, &mut self.command);
        let elapsed = start.elapsed();
        let solved = self.follower.status().mpc_solves > solves;
        for _ in 0..2 {
            let state = self.sim.robot_state(0);
            let q: [f64; 12] = state.config.joints.into();
            let qd: [f64; 12] = std::array::from_fn(|j| state.velocity[6 + j]);
            self.applied =
                self.sim.set_joint_torques(0, &Vector12::from(self.command.torques(&q, &qd)));
            self.sim.step().unwrap();
            self.imu.update(&self.sim.robot_state(0), self.sim.dt());
            self.step += 1;
        }
        (elapsed, solved)
    }
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn bench(c: &mut Criterion) {
    let lp = RefCell::new(Loop::new());
    // Past the start-up and into the trot.
    for _ in 0..500 {
        lp.borrow_mut().tick();
    }
    let plain = RefCell::new(Vec::new());
    let solving = RefCell::new(Vec::new());
    let mut group = c.benchmark_group("follower_tick");
    group.bench_function("tick without the MPC solve", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut timed = 0;
            while timed < iters {
                let (elapsed, solved) = lp.borrow_mut().tick();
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
