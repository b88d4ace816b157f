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
//!
//! Time a peer cannot steer: every local time here is the follower's own clock (the robot's,
//! which only the robot's bridge may publish), so liveness and a command's age never run on a
//! stamp the leader chose. A heartbeat or command stamped more than [`FUTURE_TOLERANCE_S`]
//! ahead of the follower's estimate of the leader's clock is refused and counted: one command
//! stamped far ahead would otherwise be taken and make every later one "out of order". Should
//! the leader's clock really jump ahead, [`RESYNC_AFTER`] heartbeats in a row that all say so
//! re-learn the offset. A heartbeat with a new [`session`](tandem_msgs::Heartbeat::session)
//! means the leader restarted: its clock and sequence start afresh, and so does the monitor's
//! knowledge of them. When the follower's own clock goes backwards (a robot or simulator
//! restarted), [`LinkMonitor::clock_reset`] forgets every local time, and the leader is taken
//! again from its next heartbeat.

use crate::command::VelocityCommand;
#[cfg(doc)]
use crate::msg::tandem_msgs;

/// Heartbeats the clock-offset minimum is taken over: long enough to include a fast delivery,
/// short enough to follow the clocks' drift (at 20 Hz, 5 s).
pub const OFFSET_WINDOW: usize = 100;

/// Sequence numbers the loss fraction is taken over.
pub const LOSS_WINDOW: u64 = 128;

/// How far ahead of the follower's estimate of the leader's clock a stamp may be [s]: the
/// delay's jitter (a heartbeat faster than any in the window) and the clocks' drift over the
/// window, with room to spare. A command stamped further ahead is refused.
pub const FUTURE_TOLERANCE_S: f64 = 0.2;

/// Heartbeats in a row stamped ahead after which the follower believes the leader's clock
/// jumped and learns its offset again (at 20 Hz, half a second without a leader).
pub const RESYNC_AFTER: u32 = 10;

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
    /// Dropped: stamped more than [`FUTURE_TOLERANCE_S`] ahead of the leader's clock as the
    /// heartbeats tell it.
    Future,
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
    /// Commands dropped as stamped in the future.
    pub commands_future: u64,
    /// Heartbeats dropped as stamped in the future.
    pub heartbeats_future: u64,
    /// Leader sessions seen: 1 once the first heartbeat came, one more per leader restart.
    pub leader_sessions: u64,
    /// Times the follower's own clock went backwards ([`LinkMonitor::clock_reset`]).
    pub clock_resets: u64,
}

/// The follower's side of the leader link.
#[derive(Debug, Clone)]
pub struct LinkMonitor {
    timeout_s: f64,
    command_timeout_s: f64,
    last_heartbeat_local_s: Option<f64>,
    session: Option<u64>,
    /// The session before it, whose late heartbeats are ignored.
    retired_session: Option<u64>,
    /// Heartbeats in a row stamped in the future.
    future_streak: u32,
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
            session: None,
            retired_session: None,
            future_streak: 0,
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

    /// A heartbeat of leader `session` sent at `remote_stamp_s` (leader's clock) with
    /// `sequence`, carrying the leader's last round trip (negative: none yet), received at
    /// `local_s`. Returns whether it was taken (not stamped in the future).
    pub fn on_heartbeat(
        &mut self,
        local_s: f64,
        remote_stamp_s: f64,
        sequence: u64,
        round_trip_s: f64,
        session: u64,
    ) -> bool {
        // A late heartbeat of the session just ended (in flight while the leader restarted)
        // must not end the new one.
        if self.retired_session == Some(session) {
            return false;
        }
        if self.session != Some(session) {
            self.start_session(session);
        }
        let ahead = self
            .clock_offset_s()
            .is_some_and(|offset| remote_stamp_s + offset > local_s + FUTURE_TOLERANCE_S);
        if ahead {
            self.counts.heartbeats_future += 1;
            self.future_streak += 1;
            if self.future_streak < RESYNC_AFTER {
                return false;
            }
            // The leader's clock jumped: learn its offset again, from this heartbeat on.
            self.forget_offsets();
        }
        self.future_streak = 0;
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
                // Saturating: a jump to u64::MAX is all loss, never an overflow.
                let gap = sequence - last;
                self.counts.heartbeats_missed =
                    self.counts.heartbeats_missed.saturating_add(gap - 1);
                self.arrivals = if gap >= 128 { 0 } else { self.arrivals << gap };
                self.arrivals |= 1;
                self.span = self.span.saturating_add(gap).min(LOSS_WINDOW);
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
        true
    }

    /// A leader session begins (the first, or a restarted leader's): its clock, sequence and
    /// commands are new; the command taken from the previous session no longer stands.
    fn start_session(&mut self, session: u64) {
        self.retired_session = self.session.replace(session);
        self.counts.leader_sessions += 1;
        self.forget_offsets();
        self.last_sequence = None;
        self.arrivals = 0;
        self.span = 0;
        self.command = VelocityCommand::STOP;
        self.command_local_s = f64::NEG_INFINITY;
    }

    /// Forgets what is known of the leader's clock: the offsets, and the stamp of the last
    /// command taken (the next command is judged afresh against the next heartbeats).
    fn forget_offsets(&mut self) {
        self.offsets = [f64::INFINITY; OFFSET_WINDOW];
        self.offset_count = 0;
        self.offset_next = 0;
        self.future_streak = 0;
        self.last_command_stamp_s = None;
    }

    /// The follower's own clock went backwards (its robot or simulator restarted): every local
    /// time known is in the new clock's future, so it is forgotten, and the leader counts as
    /// lost until its next heartbeat. Without this, the last heartbeat's local time would lie
    /// ahead of every new one and the leader would seem alive for ever.
    pub fn clock_reset(&mut self) {
        self.counts.clock_resets += 1;
        self.last_heartbeat_local_s = None;
        self.forget_offsets();
        self.command = VelocityCommand::STOP;
        self.command_local_s = f64::NEG_INFINITY;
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
            CommandVerdict::Future => self.counts.commands_future += 1,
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
        if age < -FUTURE_TOLERANCE_S {
            return CommandVerdict::Future;
        }
        self.command_age_at_arrival_s = age.max(0.0);
        CommandVerdict::Accepted
    }

    /// Whether a heartbeat came within the timeout before `local_s`.
    pub fn leader_alive(&self, local_s: f64) -> bool {
        // A heartbeat "after" now (stamped on a clock that has since gone back) is no sign of
        // life: only 0 ≤ elapsed ≤ timeout counts.
        self.last_heartbeat_local_s.is_some_and(|t| (0.0..=self.timeout_s).contains(&(local_s - t)))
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
            link.on_heartbeat(t + delay, t + skew, sequence, 2.0 * delay, 1);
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
        link.on_heartbeat(2.0, 1002.0, 21, 0.004, 1);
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
            link.on_heartbeat(sequence as f64 * 0.05, 0.0, sequence, -1.0, 1);
        }
        // 0..=98 spans 99 numbers, of which 24 (3, 7, …, 95) are missing.
        assert_eq!(link.counts().heartbeats_missed, 24);
        assert!((link.loss() - 24.0 / 99.0).abs() < 1e-12, "{}", link.loss());
        link.on_heartbeat(5.0, 0.0, 95, -1.0, 1);
        assert_eq!(link.counts().heartbeats_missed, 23);
        link.on_heartbeat(5.0, 0.0, 95, -1.0, 1);
        assert_eq!(link.counts().heartbeats_missed, 23, "a duplicate changes nothing");
        assert!(link.latency_s().is_none());
        link.on_heartbeat(5.1, 0.0, 1000, 0.01, 1);
        assert_eq!(link.latency_s(), Some(0.005));
        assert!(link.loss() > 0.99, "a jump of 900 numbers is all loss");
    }

    #[test]
    fn a_command_stamped_in_the_future_is_refused_and_takes_nothing_over() {
        let mut link = with_heartbeats(5.0, 0.001, 1.0);
        // One command stamped an hour ahead: refused, so the leader's next one still counts.
        assert_eq!(link.on_command(1.01, 3605.0, VelocityCommand::STOP), CommandVerdict::Future);
        assert_eq!(link.on_command(1.011, 6.01, FORWARD), CommandVerdict::Accepted);
        // Just inside the tolerance (a fast delivery) is taken; just beyond it is not.
        assert_eq!(link.on_command(1.02, 6.019 + 0.15, FORWARD), CommandVerdict::Accepted);
        assert_eq!(
            link.on_command(1.03, 6.03 + FUTURE_TOLERANCE_S + 0.05, FORWARD),
            CommandVerdict::Future
        );
        let counts = link.counts();
        assert_eq!((counts.commands_future, counts.commands_accepted), (2, 2));
    }

    #[test]
    fn heartbeats_stamped_ahead_neither_keep_the_leader_alive_nor_move_its_clock() {
        let mut link = with_heartbeats(5.0, 0.001, 1.0);
        // Stamped far ahead, arriving until after the timeout: the leader is lost all the same.
        for i in 0..(RESYNC_AFTER - 1) {
            let t = 1.1 + f64::from(i) * 0.05;
            assert!(!link.on_heartbeat(t, 1e6 + t, 100 + u64::from(i), 0.002, 1));
        }
        assert!(!link.leader_alive(1.4), "refused heartbeats are no sign of life");
        assert_eq!(link.counts().heartbeats_future, u64::from(RESYNC_AFTER) - 1);
        // The leader's own commands are judged on the clock its honest heartbeats told.
        assert!(link.on_heartbeat(1.5, 6.499, 200, 0.002, 1));
        assert_eq!(link.on_command(1.51, 6.509, FORWARD), CommandVerdict::Accepted);
        // A clock that really jumped ahead: after RESYNC_AFTER heartbeats in a row it is believed.
        for i in 0..RESYNC_AFTER {
            let t = 2.0 + f64::from(i) * 0.05;
            let taken = link.on_heartbeat(t, 1e6 + t, 300 + u64::from(i), 0.002, 1);
            assert_eq!(taken, i + 1 == RESYNC_AFTER, "heartbeat {i}");
        }
        assert_eq!(link.on_command(2.46, 1e6 + 2.46, FORWARD), CommandVerdict::Accepted);
    }

    #[test]
    fn a_restarted_leader_commands_again_from_its_first_heartbeats() {
        let mut link = with_heartbeats(100.0, 0.001, 1.0);
        assert_eq!(link.on_command(1.01, 101.009, FORWARD), CommandVerdict::Accepted);
        // Restarted: its clock starts at 0 again, far below the last command taken, and its
        // sequence starts at 0. Same session number: out of order, as before the fix.
        let mut same = link.clone();
        same.on_heartbeat(1.5, 0.0, 0, -1.0, 1);
        assert_eq!(same.on_command(1.51, 0.01, FORWARD), CommandVerdict::OutOfOrder);
        // A new session: the first heartbeat sets the clock afresh.
        let stop = VelocityCommand::STOP;
        assert!(link.on_heartbeat(1.5, 0.0, 0, -1.0, 2));
        assert!(link.command(1.5).is_none(), "the old session's command no longer stands");
        assert_eq!(link.on_command(1.51, 0.009, stop), CommandVerdict::Accepted);
        assert_eq!(link.command(1.52).unwrap().0, stop);
        // A late heartbeat of the old session changes nothing.
        assert!(!link.on_heartbeat(1.52, 101.5, 30, -1.0, 1));
        assert_eq!(link.command(1.53).unwrap().0, stop);
        let counts = link.counts();
        assert_eq!((counts.leader_sessions, counts.heartbeats_missed), (2, 0));
    }

    #[test]
    fn a_clock_that_goes_backwards_is_recovered_from_the_next_heartbeat() {
        let mut link = with_heartbeats(5.0, 0.001, 10.0);
        assert_eq!(link.on_command(10.01, 15.009, FORWARD), CommandVerdict::Accepted);
        // The robot's clock restarts at 0: without the reset, the leader would seem alive (its
        // last heartbeat "in the future") and its commands stale for ever.
        link.clock_reset();
        assert!(!link.leader_alive(0.0));
        assert!(link.command(0.0).is_none());
        assert!(link.on_heartbeat(0.05, 15.05, 201, 0.002, 1));
        assert!(link.leader_alive(0.06));
        assert_eq!(link.on_command(0.061, 15.06, FORWARD), CommandVerdict::Accepted);
        assert_eq!(link.counts().clock_resets, 1);
    }

    #[test]
    fn a_sequence_jump_to_the_end_of_the_numbers_does_not_overflow() {
        let mut link = LinkMonitor::new(0.3, 0.2);
        link.on_heartbeat(0.0, 0.0, 0, -1.0, 1);
        link.on_heartbeat(0.05, 0.05, u64::MAX, -1.0, 1);
        link.on_heartbeat(0.1, 0.1, 1, -1.0, 1);
        assert_eq!(link.counts().heartbeats_missed, u64::MAX - 1);
        // A new session of the same leader counts on from there.
        link.on_heartbeat(0.15, 0.0, 0, -1.0, 2);
        link.on_heartbeat(0.2, 0.05, u64::MAX, -1.0, 2);
        assert_eq!(link.counts().heartbeats_missed, u64::MAX);
        assert!(link.loss() > 0.99 && link.loss() <= 1.0, "{}", link.loss());
        assert!(link.leader_alive(0.2));
    }
}
