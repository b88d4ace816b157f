//! The robot port as the control loop sees it (docs/conventions.md, Ports): new sensor sets in,
//! joint commands out, and the damping that ends every run. Two robots implement it: a robot
//! over Zenoh ([`crate::process::robot_port::RobotClient`], the scenario runner's simulated
//! robots) and a Go2 over DDS ([`crate::process::go2::Go2Robot`], the real robot or its twin).
//! The runtime ([`crate::process::runtime`]) runs the same loop against either.

use crate::port::Sensors;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tandem_shared::command::JointCommand;

/// A LiDAR cloud in the LiDAR's frame and its time on the robot's clock.
#[derive(Debug, Clone, PartialEq)]
pub struct Cloud {
    /// When taken [s].
    pub time_s: f64,
    /// The points [m].
    pub points: Vec<[f32; 3]>,
}

/// The newest cloud, waiting for the control thread: one tick uses one cloud, the newest, so a
/// newer one replaces it and the older is counted as dropped (a flood of clouds costs the tick
/// nothing).
#[derive(Default)]
pub(crate) struct CloudSlot {
    cloud: Mutex<Option<Cloud>>,
    /// Read by the control thread without a lock.
    dropped: AtomicU64,
}

impl CloudSlot {
    pub(crate) fn put(&self, cloud: Cloud) {
        let Ok(mut slot) = self.cloud.lock() else { return };
        let replaced = slot.replace(cloud);
        drop(slot);
        // Freed outside the lock: the control thread's `try_lock` never waits for it.
        if replaced.is_some() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl CloudSlot {
    /// The newest cloud, if one came since the last call; never waits (a cloud being put right
    /// now is taken at the next call).
    pub(crate) fn take(&self) -> Option<Cloud> {
        self.cloud.try_lock().ok().and_then(|mut slot| slot.take())
    }

    /// Clouds replaced unseen.
    pub(crate) fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// What a robot port counts, for the run's report and status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PortStats {
    /// Sensor sets dropped because the control loop was behind.
    pub sensors_dropped: u64,
    /// Sensor sets refused: malformed, off the robot's clock, or failing the robot's checks.
    pub sensors_refused: u64,
    /// LiDAR clouds replaced by a newer one before the control loop took them.
    pub clouds_dropped: u64,
    /// Answers sent again because the robot repeated its sensors (a lost joint command).
    pub answers_repeated: u64,
}

/// A robot the control loop drives.
pub trait RobotPort {
    /// Why the robot can no longer be driven.
    type Error: std::error::Error + Send + Sync + 'static;

    /// The next new sensor set, waiting at most `timeout`; `None` when none came.
    fn next(&mut self, timeout: Duration) -> Result<Option<Sensors>, Self::Error>;

    /// The newest LiDAR cloud since the last call, if any; never waits.
    fn cloud(&mut self) -> Option<Cloud>;

    /// Sends `command`, the answer to the sensors stamped `time_s`. A command the robot must
    /// not be given (not finite, beyond its limits) is an error, and the robot is left damped.
    fn send(&mut self, time_s: f64, command: &JointCommand) -> Result<(), Self::Error>;

    /// Leaves the robot in `damping` (for a standing Go2: lying down first), whatever ended
    /// the run; the sensors last answered were stamped `time_s`.
    fn damp(&mut self, time_s: f64, damping: &JointCommand) -> Result<(), Self::Error>;

    /// The port's counters so far.
    fn stats(&self) -> PortStats;
}
