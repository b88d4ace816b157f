//! The leader link as the follower sees it: liveness from heartbeats, the latency and loss of
//! the link, and which commands to take. Plain logic over local receive times; the transport
//! feeds it and the control loop reads it, so that it is tested without a network.
//!
//! The two robots' clocks are not synchronised, so a remote stamp is never compared with a
//! local time directly. Latency is half the round trip the leader measures on its own clock
//! (each heartbeat is echoed back, and the next one carries the round trip). A command's age is
//! judged against the heartbeats of the same leader: the smallest `local receive − remote send`
//! seen over the last [`OFFSET_WINDOW`] heartbeats is the clock offset plus the fastest one-way
//! delay, so `local now − (remote stamp + that minimum) + latency` is the command's age, a
//! little under its true age only by the delay's jitter floor.

use crate::command::VelocityCommand;

/// Heartbeats the clock-offset minimum is taken over: long enough to include a fast delivery,
/// short enough to follow the clocks' drift (at 20 Hz, 5 s).
pub const OFFSET_WINDOW: usize = 100;

/// Sequence numbers the loss fraction is taken over.
pub const LOSS_WINDOW: u64 = 128;

/// What the follower did with a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandVerdict {
    /// Taken: it is the latest command.
    Accepted,
    /// Dropped: older than the timeout, or its age cannot be judged (no heartbeat yet), or not
    /// finite.
    Stale,
    /// Dropped: stamped at or before a command already taken.
    OutOfOrder,
}

/// Counters of the link, for the follower's status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkCounts {
    /// Heartbeats received (in sequence or late).
    pub heartbeats_received: u64,
    /// Sequence numbers skipped.
    pub heartbeats_missed: u64,
    /// Commands taken.
    pub commands_accepted: u64,
    /// Commands dropped as stale.
    pub commands_stale: u64,
    /// Commands dropped as out of order.
    pub commands_out_of_order: u64,
}

/// The follower's side of the leader link.
#[derive(Debug, Clone)]
pub struct LinkMonitor {
    timeout_s: f64,
    command_timeout_s: f64,
    last_heartbeat_local_s: Option<f64>,
    last_sequence: Option<u64>,
    /// Bit i: sequence `last_sequence − i` arrived.
    arrivals: u128,
    /// Sequence numbers the arrivals bitset spans so far (up to [`LOSS_WINDOW`]).
    span: u64,
    offsets: [f64; OFFSET_WINDOW],
    offset_count: usize,
    offset_next: usize,
    latency_s: Option<f64>,
    last_command_stamp_s: Option<f64>,
    command: VelocityCommand,
    command_local_s: f64,
    command_age_at_arrival_s: f64,
    counts: LinkCounts,
}

impl LinkMonitor {
    /// A monitor that declares the leader lost after `timeout_s` without a heartbeat and drops
    /// commands older than `command_timeout_s`.
    pub fn new(timeout_s: f64, command_timeout_s: f64) -> Self {
        Self {
            timeout_s,
            command_timeout_s,
            last_heartbeat_local_s: None,
            last_sequence: None,
            arrivals: 0,
            span: 0,
            offsets: [f64::INFINITY; OFFSET_WINDOW],
            offset_count: 0,
            offset_next: 0,
            latency_s: None,
            last_command_stamp_s: None,
            command: VelocityCommand::STOP,
            command_local_s: f64::NEG_INFINITY,
            command_age_at_arrival_s: 0.0,
            counts: LinkCounts::default(),
        }
    }

    /// A heartbeat sent at `remote_stamp_s` (leader's clock) with `sequence`, carrying the
    /// leader's last round trip (negative: none yet), received at `local_s`.
    pub fn on_heartbeat(
        &mut self,
        local_s: f64,
        remote_stamp_s: f64,
        sequence: u64,
        round_trip_s: f64,
    ) {
        self.counts.heartbeats_received += 1;
        self.last_heartbeat_local_s =
            Some(self.last_heartbeat_local_s.map_or(local_s, |t| t.max(local_s)));
        if round_trip_s.is_finite() && round_trip_s >= 0.0 {
            self.latency_s = Some(round_trip_s / 2.0);
        }
        let offset = local_s - remote_stamp_s;
        if offset.is_finite() {
            self.offsets[self.offset_next] = offset;
            self.offset_next = (self.offset_next + 1) % OFFSET_WINDOW;
            self.offset_count = (self.offset_count + 1).min(OFFSET_WINDOW);
        }
        match self.last_sequence {
            None => {
                self.last_sequence = Some(sequence);
                self.arrivals = 1;
                self.span = 1;
            }
            Some(last) if sequence > last => {
                let gap = sequence - last;
                self.counts.heartbeats_missed += gap - 1;
                self.arrivals = if gap >= 128 { 0 } else { self.arrivals << gap };
                self.arrivals |= 1;
                self.span = (self.span + gap).min(LOSS_WINDOW);
                self.last_sequence = Some(sequence);
            }
            Some(last) => {
                // Late: it was counted missed when a later one came; it arrived after all.
                let back = last - sequence;
                if back < LOSS_WINDOW && self.arrivals & (1 << back) == 0 {
                    self.arrivals |= 1 << back;
                    self.counts.heartbeats_missed = self.counts.heartbeats_missed.saturating_sub(1);
                }
            }
        }
    }

    /// The smallest `local − remote` over the recent heartbeats (module doc), if any.
    fn clock_offset_s(&self) -> Option<f64> {
        (self.offset_count > 0).then(|| {
            self.offsets[..self.offset_count].iter().copied().fold(f64::INFINITY, f64::min)
        })
    }

    /// A command stamped `remote_stamp_s` on the leader's clock, received at `local_s`.
    pub fn on_command(
        &mut self,
        local_s: f64,
        remote_stamp_s: f64,
        command: VelocityCommand,
    ) -> CommandVerdict {
        let verdict = self.judge(local_s, remote_stamp_s, &command);
        match verdict {
            CommandVerdict::Accepted => {
                self.counts.commands_accepted += 1;
                self.last_command_stamp_s = Some(remote_stamp_s);
                self.command = command;
                self.command_local_s = local_s;
            }
            CommandVerdict::Stale => self.counts.commands_stale += 1,
            CommandVerdict::OutOfOrder => self.counts.commands_out_of_order += 1,
        }
        verdict
    }

    fn judge(
        &mut self,
        local_s: f64,
        remote_stamp_s: f64,
        command: &VelocityCommand,
    ) -> CommandVerdict {
        if !remote_stamp_s.is_finite() || !command.is_finite() {
            return CommandVerdict::Stale;
        }
        if self.last_command_stamp_s.is_some_and(|last| remote_stamp_s <= last) {
            return CommandVerdict::OutOfOrder;
        }
        let Some(offset) = self.clock_offset_s() else {
            return CommandVerdict::Stale;
        };
        let age = local_s - (remote_stamp_s + offset) + self.latency_s.unwrap_or(0.0);
        if age > self.command_timeout_s {
            return CommandVerdict::Stale;
        }
        self.command_age_at_arrival_s = age.max(0.0);
        CommandVerdict::Accepted
    }

    /// Whether a heartbeat came within the timeout before `local_s`.
    pub fn leader_alive(&self, local_s: f64) -> bool {
        self.last_heartbeat_local_s.is_some_and(|t| local_s - t <= self.timeout_s)
    }

    /// The latest command and its age at `local_s`, while the leader is alive; `None` when it
    /// is silent (the follower then brings the command to zero).
    pub fn command(&self, local_s: f64) -> Option<(VelocityCommand, f64)> {
        (self.leader_alive(local_s) && self.command_local_s.is_finite()).then(|| {
            (
                self.command,
                self.command_age_at_arrival_s + (local_s - self.command_local_s).max(0.0),
            )
        })
    }

    /// One-way latency: half the leader's last round trip [s].
    pub fn latency_s(&self) -> Option<f64> {
        self.latency_s
    }

    /// Fraction of the last [`LOSS_WINDOW`] sequence numbers that did not arrive.
    pub fn loss(&self) -> f64 {
        if self.span == 0 {
            return 0.0;
        }
        let window = if self.span >= 128 { u128::MAX } else { (1u128 << self.span) - 1 };
        let arrived = (self.arrivals & window).count_ones();
        1.0 - f64::from(arrived) / self.span as f64
    }

    /// The counters.
    pub fn counts(&self) -> LinkCounts {
        self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FORWARD: VelocityCommand = VelocityCommand { vx: 0.5, vy: 0.0, yaw_rate: 0.0 };

    /// A leader whose clock runs `skew` ahead of the follower's, heartbeats every 50 ms with
    /// a one-way delay of `delay`.
    fn with_heartbeats(skew: f64, delay: f64, until_s: f64) -> LinkMonitor {
        let mut link = LinkMonitor::new(0.3, 0.2);
        let mut sequence = 0;
        let mut t = 0.0;
        while t <= until_s {
            link.on_heartbeat(t + delay, t + skew, sequence, 2.0 * delay);
            sequence += 1;
            t += 0.05;
        }
        link
    }

    #[test]
    fn silence_longer_than_the_timeout_loses_the_leader_and_a_heartbeat_restores_it() {
        let mut link = with_heartbeats(1000.0, 0.002, 1.0);
        assert!(link.leader_alive(1.2));
        assert!(!link.leader_alive(1.31), "300 ms after the last heartbeat at 1.002 s");
        link.on_command(1.25, 1001.248, FORWARD);
        assert!(link.command(1.31).is_none(), "no command while the leader is silent");
        link.on_heartbeat(2.0, 1002.0, 21, 0.004);
        assert!(link.leader_alive(2.0));
        assert!(link.command(2.0).is_some());
    }

    #[test]
    fn command_age_does_not_depend_on_the_clock_offset() {
        for skew in [-1e6, -3.0, 0.0, 42.0, 1e9] {
            let mut link = with_heartbeats(skew, 0.004, 1.0);
            // Sent 1.02 s (follower's clock), arrives 4 ms later: age 4 ms.
            assert_eq!(link.on_command(1.024, 1.02 + skew, FORWARD), CommandVerdict::Accepted);
            let (command, age) = link.command(1.034).unwrap();
            assert_eq!(command, FORWARD);
            assert!((age - 0.014).abs() < 1e-6, "skew {skew}: age {age}");
            // Sent 0.5 s ago: stale whatever the skew.
            assert_eq!(link.on_command(1.53, 1.03 + skew, FORWARD), CommandVerdict::Stale);
        }
    }

    #[test]
    fn older_commands_are_out_of_order_and_bad_ones_stale() {
        let mut link = with_heartbeats(5.0, 0.001, 1.0);
        assert_eq!(link.on_command(1.01, 6.009, FORWARD), CommandVerdict::Accepted);
        assert_eq!(link.on_command(1.02, 6.005, VelocityCommand::STOP), CommandVerdict::OutOfOrder);
        assert_eq!(link.on_command(1.02, 6.009, VelocityCommand::STOP), CommandVerdict::OutOfOrder);
        let nan = VelocityCommand { vx: f64::NAN, ..FORWARD };
        assert_eq!(link.on_command(1.02, 6.019, nan), CommandVerdict::Stale);
        assert_eq!(link.on_command(1.02, f64::INFINITY, FORWARD), CommandVerdict::Stale);
        assert_eq!(link.command(1.02).unwrap().0, FORWARD, "the accepted one stands");
        let counts = link.counts();
        assert_eq!(
            (counts.commands_accepted, counts.commands_out_of_order, counts.commands_stale),
            (1, 2, 2)
        );
    }

    #[test]
    fn without_a_heartbeat_no_command_is_taken() {
        let mut link = LinkMonitor::new(0.3, 0.2);
        assert_eq!(link.on_command(0.0, 0.0, FORWARD), CommandVerdict::Stale);
        assert!(link.command(0.0).is_none());
    }

    #[test]
    fn loss_counts_sequence_gaps_and_late_arrivals_undo_them() {
        let mut link = LinkMonitor::new(0.3, 0.2);
        for sequence in (0..100).filter(|s| s % 4 != 3) {
            link.on_heartbeat(sequence as f64 * 0.05, 0.0, sequence, -1.0);
        }
        // 0..=98 spans 99 numbers, of which 24 (3, 7, …, 95) are missing.
        assert_eq!(link.counts().heartbeats_missed, 24);
        assert!((link.loss() - 24.0 / 99.0).abs() < 1e-12, "{}", link.loss());
        link.on_heartbeat(5.0, 0.0, 95, -1.0);
        assert_eq!(link.counts().heartbeats_missed, 23);
        link.on_heartbeat(5.0, 0.0, 95, -1.0);
        assert_eq!(link.counts().heartbeats_missed, 23, "a duplicate changes nothing");
        assert!(link.latency_s().is_none());
        link.on_heartbeat(5.1, 0.0, 1000, 0.01);
        assert_eq!(link.latency_s(), Some(0.005));
        assert!(link.loss() > 0.99, "a jump of 900 numbers is all loss");
    }
}
