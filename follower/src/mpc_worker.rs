//! Where ConvexMPC runs ([`MpcRunner`]): in [`LockStep`] inside the tick, or in [`MpcWorker`]
//! on its own thread, as `mpc.thread` says ([`runner`]).
//!
//! On its own thread (docs/conventions.md, Real-time rules), the control tick posts
//! the latest problem into a single-slot mailbox and picks up the latest plan from another, both
//! with `try_lock`, so it never waits for the solver. A posted problem overwrites one the worker
//! has not started; a finished plan overwrites one the tick has not taken. Both slots are
//! allocated once and copied into in place, so the tick allocates nothing.
//!
//! A failed solve is counted and, if asked, saved as a replayable problem file
//! ([`crate::locomotion::mpc::MpcProblem`]); the last good plan stays in its slot.

use crate::locomotion::mpc::MpcParams;
use crate::locomotion::mpc::{
    ConvexMpc, MpcInput, MpcPlan, MpcRunner, MpcSettings, MpcSetupError, MpcState,
};
use nalgebra::Vector3;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, TryLockError};
use std::thread::JoinHandle;
use tandem_shared::robot::LEG_COUNT;

/// Failing problems saved per run at most (the disk is not a log).
pub const MAX_DUMPS: u64 = 10;

/// Copies `from` into `to` reusing `to`'s storage (same horizon: no allocation).
pub fn copy_input(to: &mut MpcInput, from: &MpcInput) {
    to.state = from.state;
    to.reference.clone_from(&from.reference);
    to.contact.clone_from(&from.contact);
    to.feet.clone_from(&from.feet);
}

/// Saves a failing problem as `dir/mpc-failure-<n>.json` while fewer than [`MAX_DUMPS`] were.
pub fn dump_failure(mpc: &ConvexMpc, input: &MpcInput, dir: &Option<PathBuf>, failures: u64) {
    if let Some(dir) = dir
        && failures <= MAX_DUMPS
    {
        let path = dir.join(format!("mpc-failure-{failures}.json"));
        // A failed write must not stop the controller; the failure itself is counted.
        let _ = std::fs::create_dir_all(dir).and_then(|()| mpc.dump_problem(input, &path));
    }
}

/// The runner `mpc.thread` asks for, solving problems of `settings`; failing problems go to
/// `mpc.dump_failures_to` when set.
pub fn runner(
    settings: MpcSettings,
    config: &MpcParams,
) -> Result<Box<dyn MpcRunner>, MpcSetupError> {
    let dump_dir =
        (!config.dump_failures_to.is_empty()).then(|| PathBuf::from(&config.dump_failures_to));
    Ok(if config.thread {
        Box::new(MpcWorker::spawn(settings, dump_dir)?)
    } else {
        Box::new(LockStep::new(settings, config.delay_s, dump_dir)?)
    })
}

/// Solves inside the tick; the plan waits until its simulated delay has passed, so a simulated
/// run is deterministic and as slow as the machine needs.
pub struct LockStep {
    mpc: Box<ConvexMpc>,
    delay_s: f64,
    dump_dir: Option<PathBuf>,
    /// When the pending plan takes effect and when its state was taken.
    pending: Option<(f64, f64)>,
    pending_plan: MpcPlan,
    failures: u64,
}

impl LockStep {
    /// A lock-step runner whose plans take effect `delay_s` after their state was taken.
    pub fn new(
        settings: MpcSettings,
        delay_s: f64,
        dump_dir: Option<PathBuf>,
    ) -> Result<Self, MpcSetupError> {
        let pending_plan = MpcPlan::empty(settings.horizon, settings.dt);
        Ok(Self {
            mpc: Box::new(ConvexMpc::new(settings)?),
            delay_s,
            dump_dir,
            pending: None,
            pending_plan,
            failures: 0,
        })
    }
}

impl MpcRunner for LockStep {
    fn post(&mut self, input: &MpcInput, time_s: f64) {
        match self.mpc.solve(input) {
            Ok(plan) => {
                self.pending_plan.copy_from(plan);
                self.pending = Some((time_s + self.delay_s, time_s));
            }
            Err(_) => {
                self.failures += 1;
                dump_failure(&self.mpc, input, &self.dump_dir, self.failures);
            }
        }
    }

    fn take(&mut self, time_s: f64, plan: &mut MpcPlan) -> Option<f64> {
        let (effective, solved) = self.pending?;
        if time_s + 1e-9 < effective {
            return None;
        }
        std::mem::swap(plan, &mut self.pending_plan);
        self.pending = None;
        Some(solved)
    }

    fn failures(&self) -> u64 {
        self.failures
    }

    fn dropped_posts(&self) -> u64 {
        0
    }
}

struct Request {
    input: MpcInput,
    stamp_s: f64,
    fresh: bool,
    stop: bool,
}

struct Reply {
    plan: MpcPlan,
    stamp_s: f64,
    fresh: bool,
}

struct Shared {
    request: Mutex<Request>,
    wake: Condvar,
    reply: Mutex<Reply>,
    solves: AtomicU64,
    failures: AtomicU64,
}

/// The MPC thread and its two mailboxes.
pub struct MpcWorker {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    dropped_posts: u64,
}

impl std::fmt::Debug for MpcWorker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MpcWorker")
            .field("solves", &self.solves())
            .field("failures", &self.failures())
            .finish_non_exhaustive()
    }
}

fn empty_input(horizon: usize) -> MpcInput {
    MpcInput::hold(horizon, MpcState::at_rest(Vector3::zeros(), 0.0), [Vector3::zeros(); LEG_COUNT])
}

impl MpcWorker {
    /// Builds the solver and starts the thread `tandem-mpc`; failing problems go to `dump_dir`.
    pub fn spawn(settings: MpcSettings, dump_dir: Option<PathBuf>) -> Result<Self, MpcSetupError> {
        let mut mpc = ConvexMpc::new(settings)?;
        let (horizon, dt) = (mpc.settings().horizon, mpc.settings().dt);
        let shared = Arc::new(Shared {
            request: Mutex::new(Request {
                input: empty_input(horizon),
                stamp_s: 0.0,
                fresh: false,
                stop: false,
            }),
            wake: Condvar::new(),
            reply: Mutex::new(Reply {
                plan: MpcPlan::empty(horizon, dt),
                stamp_s: 0.0,
                fresh: false,
            }),
            solves: AtomicU64::new(0),
            failures: AtomicU64::new(0),
        });
        let worker = shared.clone();
        let thread = std::thread::Builder::new()
            .name("tandem-mpc".into())
            .spawn(move || {
                let mut input = empty_input(horizon);
                loop {
                    let stamp_s = {
                        let mut request =
                            worker.request.lock().expect("the tick never panics holding it");
                        while !request.fresh && !request.stop {
                            request = worker.wake.wait(request).expect("not poisoned");
                        }
                        if request.stop {
                            return;
                        }
                        request.fresh = false;
                        copy_input(&mut input, &request.input);
                        request.stamp_s
                    };
                    worker.solves.fetch_add(1, Ordering::Relaxed);
                    match mpc.solve(&input) {
                        Ok(plan) => {
                            let mut reply = worker.reply.lock().expect("not poisoned");
                            reply.plan.copy_from(plan);
                            reply.stamp_s = stamp_s;
                            reply.fresh = true;
                        }
                        Err(_) => {
                            let n = worker.failures.fetch_add(1, Ordering::Relaxed) + 1;
                            dump_failure(&mpc, &input, &dump_dir, n);
                        }
                    }
                }
            })
            .expect("the OS starts a thread");
        Ok(Self { shared, thread: Some(thread), dropped_posts: 0 })
    }

    /// Posts the latest problem, its state taken at `stamp_s`; never waits. Returns false (and
    /// counts it) when the worker was reading the slot at that instant: the next post follows.
    pub fn post(&mut self, input: &MpcInput, stamp_s: f64) -> bool {
        match self.shared.request.try_lock() {
            Ok(mut request) => {
                copy_input(&mut request.input, input);
                request.stamp_s = stamp_s;
                request.fresh = true;
                drop(request);
                self.shared.wake.notify_one();
                true
            }
            Err(TryLockError::WouldBlock) => {
                self.dropped_posts += 1;
                false
            }
            Err(TryLockError::Poisoned(_)) => false,
        }
    }

    /// Swaps a new plan into `plan` if one is waiting and the slot is free; returns the time
    /// stamp of the state it was solved from. Never waits.
    pub fn take(&mut self, plan: &mut MpcPlan) -> Option<f64> {
        let mut reply = self.shared.reply.try_lock().ok()?;
        if !reply.fresh {
            return None;
        }
        reply.fresh = false;
        std::mem::swap(&mut reply.plan, plan);
        Some(reply.stamp_s)
    }

    /// Problems solved so far.
    pub fn solves(&self) -> u64 {
        self.shared.solves.load(Ordering::Relaxed)
    }

    /// Solves that failed.
    pub fn failures(&self) -> u64 {
        self.shared.failures.load(Ordering::Relaxed)
    }

    /// Posts that found the slot busy.
    pub fn dropped_posts(&self) -> u64 {
        self.dropped_posts
    }
}

impl MpcRunner for MpcWorker {
    fn post(&mut self, input: &MpcInput, time_s: f64) {
        MpcWorker::post(self, input, time_s);
    }

    fn take(&mut self, _time_s: f64, plan: &mut MpcPlan) -> Option<f64> {
        MpcWorker::take(self, plan)
    }

    fn failures(&self) -> u64 {
        MpcWorker::failures(self)
    }

    fn dropped_posts(&self) -> u64 {
        MpcWorker::dropped_posts(self)
    }
}

impl Drop for MpcWorker {
    fn drop(&mut self) {
        if let Ok(mut request) = self.shared.request.lock() {
            request.stop = true;
        }
        self.shared.wake.notify_one();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    fn stance() -> MpcInput {
        let settings = MpcSettings::go2();
        let com = Vector3::new(0.0, 0.0, 0.3);
        let feet = [
            Vector3::new(0.19, 0.14, 0.0),
            Vector3::new(0.19, -0.14, 0.0),
            Vector3::new(-0.19, 0.14, 0.0),
            Vector3::new(-0.19, -0.14, 0.0),
        ];
        MpcInput::hold(settings.horizon, MpcState::at_rest(com, 0.0), feet)
    }

    fn wait_for(worker: &mut MpcWorker, plan: &mut MpcPlan) -> f64 {
        let start = Instant::now();
        loop {
            if let Some(stamp) = worker.take(plan) {
                return stamp;
            }
            assert!(start.elapsed() < Duration::from_secs(10), "no plan came back");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    #[test]
    fn a_posted_problem_comes_back_as_the_plan_a_direct_solve_gives() {
        let settings = MpcSettings::go2();
        let input = stance();
        let mut direct = ConvexMpc::new(settings.clone()).unwrap();
        let expected = direct.solve(&input).unwrap().clone();
        let mut worker = MpcWorker::spawn(settings.clone(), None).unwrap();
        let mut plan = MpcPlan::empty(settings.horizon, settings.dt);
        assert!(worker.take(&mut plan).is_none(), "nothing before a post");
        assert!(worker.post(&input, 1.25));
        assert_eq!(wait_for(&mut worker, &mut plan), 1.25);
        for (a, b) in plan.forces.iter().flatten().zip(expected.forces.iter().flatten()) {
            assert!((a - b).norm() < 1e-9);
        }
        assert!(worker.take(&mut plan).is_none(), "a plan is taken once");
        assert_eq!((worker.solves(), worker.failures()), (1, 0));
    }

    #[test]
    fn a_failing_problem_is_counted_and_saved_for_replay() {
        // One interior-point iteration cannot solve it: clarabel stops with MaxIterations.
        let settings = MpcSettings { max_iterations: 1, ..MpcSettings::go2() };
        let dir = std::env::temp_dir().join(format!("tandem-mpc-dump-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut worker = MpcWorker::spawn(settings.clone(), Some(dir.clone())).unwrap();
        let mut plan = MpcPlan::empty(settings.horizon, settings.dt);
        worker.post(&stance(), 0.0);
        let saved = dir.join("mpc-failure-1.json");
        let start = Instant::now();
        while worker.failures() == 0 || !saved.exists() {
            assert!(start.elapsed() < Duration::from_secs(10), "the failure was not reported");
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(worker.take(&mut plan).is_none(), "a failed solve hands over no plan");
        drop(worker);
        // The saved problem replays to the same failure.
        let problem = crate::locomotion::mpc::MpcProblem::load(&saved).unwrap();
        assert_eq!(problem.input, stance());
        let mut replay = ConvexMpc::new(problem.settings).unwrap();
        assert!(replay.solve(&problem.input).is_err());
        let _ = std::fs::remove_dir_all(dir);
    }
}
