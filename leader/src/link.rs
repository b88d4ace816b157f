//! The leader's side of the link to a follower (docs/conventions.md, Messages and transport):
//! a heartbeat with a sequence number and the send time, velocity commands stamped on the same
//! clock, the round trip measured from the follower's echoes, and the follower's status and
//! telemetry for the live status line.
//!
//! The clock is the leader's own ([`Clock::Wall`]), or a simulation's (`tandem/<team>/clock`,
//! [`Clock::Sim`]) when the follower's robot is simulated: the follower judges heartbeats and
//! commands on its robot's clock, so in a simulation both must run on simulated time.
//!
//! With a [`LinkRecording`] the link records what it sends (each heartbeat, each command) and
//! what it receives (the follower's status, telemetry and echoes), logged at the leader's clock:
//! the receiving side from Zenoh's threads, each subscription through a handle of its own
//! (writes never wait, so a callback never stalls on the disk).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use tandem_shared::command::VelocityCommand;
use tandem_shared::keys::Topic;
use tandem_shared::msg::Message;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{TwistStamped, Vector3, WrenchStamped};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs::{FollowerStatus, Heartbeat};
use tandem_shared::recorder::{Channel, RecorderError, RecorderHandle};
use tandem_shared::transport::{Node, Publisher, Subscription, TransportError};

/// Where the leader's time comes from.
pub enum Clock {
    /// Seconds since the leader started.
    Wall(Instant),
    /// The latest simulation time published on the team's clock key (NaN before the first).
    Sim {
        /// f64 bits of the simulated time [s].
        time: Arc<AtomicU64>,
        /// The clock subscription.
        _subscription: Subscription,
    },
}

impl Clock {
    /// The simulation clock of `node`'s team.
    pub fn sim(node: &Node) -> Result<Self, TransportError> {
        let time = Arc::new(AtomicU64::new(f64::NAN.to_bits()));
        let t = Arc::clone(&time);
        let subscription = node.subscribe_clock::<Time, _>(move |stamp| {
            t.store(stamp.to_seconds().to_bits(), Ordering::Relaxed);
        })?;
        Ok(Clock::Sim { time, _subscription: subscription })
    }

    /// Now [s]; NaN while a simulation clock has not ticked yet.
    pub fn now(&self) -> f64 {
        match self {
            Clock::Wall(start) => start.elapsed().as_secs_f64(),
            Clock::Sim { time, .. } => f64::from_bits(time.load(Ordering::Relaxed)),
        }
    }
}

/// What the leader knows of its follower.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FollowerView {
    /// The follower's last status.
    pub status: Option<FollowerStatus>,
    /// Its last estimated external force (G) [N].
    pub force: Option<Vector3>,
    /// Its last estimated base velocity (G) [m/s].
    pub velocity: Option<Vector3>,
    /// The last round trip of a heartbeat [s].
    pub round_trip_s: Option<f64>,
    /// Echoes received.
    pub echoes: u64,
}

/// Largest status or telemetry payload taken.
const MAX_BYTES: usize = 1024;

/// A time on the leader's clock [s] as a recording's log time [ns]: rounded as a message's
/// stamp is ([`Time::from_seconds`]), so that a message sent at `time_s` is logged at its own
/// stamp; 0 before the clock's epoch or while a simulation clock has not ticked (NaN).
pub(crate) fn log_time_ns(time_s: f64) -> u64 {
    u64::try_from(Time::from_seconds(time_s).to_nanos()).unwrap_or(0)
}

/// Where one subscription records what it receives: its own handle, its channel, and the clock
/// that stamps the log time.
struct Record<M> {
    handle: RecorderHandle,
    channel: Channel<M>,
    clock: Arc<Clock>,
}

impl<M: Message> Record<M> {
    /// Records `message` now; a full or failed recording counts the drop, and the link goes on.
    fn write(&self, message: &M) {
        let _ = self.handle.write(&self.channel, log_time_ns(self.clock.now()), message);
    }
}

/// Subscribes to `follower`'s `topic`, applying each message to `view` and recording it, if
/// `record` is given.
fn watch<M: Message + Send + 'static>(
    node: &Node,
    follower: &str,
    topic: Topic,
    view: &Arc<Mutex<FollowerView>>,
    record: Option<Record<M>>,
    apply: fn(&mut FollowerView, M),
) -> Result<Subscription, TransportError> {
    let view = Arc::clone(view);
    node.subscribe::<M, _>(follower, topic, MAX_BYTES, move |message| {
        if let Some(record) = &record {
            record.write(&message);
        }
        if let Ok(mut view) = view.lock() {
            apply(&mut view, message);
        }
    })
}

/// What a [`LeaderLink`] records, and the channels it records on: made by
/// [`LinkRecording::register`] at start-up, given to [`LeaderLink::recorded`].
///
/// The topics, `LEADER` and `FOLLOWER` being the two robots' names (each topic named after the
/// robot whose data it is):
///
/// * `/LEADER/cmd_vel_sent` (`geometry_msgs/TwistStamped`): every command sent to the
///   follower's `cmd_vel`, as sent.
/// * `/LEADER/heartbeat` (`tandem_msgs/Heartbeat`): every heartbeat sent, with the last round
///   trip measured in its `round_trip_s`.
/// * `/FOLLOWER/heartbeat_echo` (`tandem_msgs/Heartbeat`): each echo of this run's heartbeats,
///   logged when it came back: its round trip is the log time less its stamp.
/// * `/FOLLOWER/status` (`tandem_msgs/FollowerStatus`), `/FOLLOWER/estimated_wrench`
///   (`geometry_msgs/WrenchStamped`) and `/FOLLOWER/base_twist` (`geometry_msgs/TwistStamped`):
///   the follower's status and telemetry as received, logged when received.
#[derive(Debug)]
pub struct LinkRecording {
    /// The handle the sending side writes through (the thread calling [`LeaderLink::heartbeat`]
    /// and [`LeaderLink::command`]); each subscription gets a clone of its own.
    handle: RecorderHandle,
    cmd_vel_sent: Channel<TwistStamped>,
    heartbeat: Channel<Heartbeat>,
    echo: Channel<Heartbeat>,
    status: Channel<FollowerStatus>,
    wrench: Channel<WrenchStamped>,
    twist: Channel<TwistStamped>,
}

impl LinkRecording {
    /// Registers the link's topics (see [`LinkRecording`]) for `leader` and `follower` on
    /// `handle`'s recording. Waits for the recording thread: call it at start-up.
    pub fn register(
        handle: RecorderHandle,
        leader: &str,
        follower: &str,
    ) -> Result<Self, RecorderError> {
        let (mine, theirs) =
            (|t: &str| format!("/{leader}/{t}"), |t: &str| format!("/{follower}/{t}"));
        Ok(Self {
            cmd_vel_sent: handle.channel(&mine("cmd_vel_sent"))?,
            heartbeat: handle.channel(&mine("heartbeat"))?,
            echo: handle.channel(&theirs("heartbeat_echo"))?,
            status: handle.channel(&theirs("status"))?,
            wrench: handle.channel(&theirs("estimated_wrench"))?,
            twist: handle.channel(&theirs("base_twist"))?,
            handle,
        })
    }

    /// Where a subscription records on `channel`.
    fn record<M>(&self, channel: &Channel<M>, clock: &Arc<Clock>) -> Record<M> {
        Record { handle: self.handle.clone(), channel: channel.clone(), clock: Arc::clone(clock) }
    }
}

/// The link to one follower.
pub struct LeaderLink {
    heartbeats: Publisher<Heartbeat>,
    commands: Publisher<TwistStamped>,
    sequence: u64,
    /// This run's session ([`Heartbeat::session`]): drawn at start, from the operating
    /// system's randomness (through std's hasher seed), so a restart draws another.
    session: u64,
    view: Arc<Mutex<FollowerView>>,
    /// What is sent is recorded here, if anywhere.
    recording: Option<LinkRecording>,
    _subscriptions: Vec<Subscription>,
}

/// A number drawn from the operating system's randomness.
fn draw_session() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    std::collections::hash_map::RandomState::new().build_hasher().finish()
}

impl LeaderLink {
    /// The link to `follower` on `node`; `clock` times the echoes' round trips.
    pub fn new(node: &Node, follower: &str, clock: Arc<Clock>) -> Result<Self, TransportError> {
        Self::recorded(node, follower, clock, None)
    }

    /// As [`Self::new`], recording what is sent and received in `recording` if given, logged
    /// at `clock`'s time.
    pub fn recorded(
        node: &Node,
        follower: &str,
        clock: Arc<Clock>,
        recording: Option<LinkRecording>,
    ) -> Result<Self, TransportError> {
        let view = Arc::new(Mutex::new(FollowerView::default()));
        let v = Arc::clone(&view);
        let session = draw_session();
        let echo_record = recording.as_ref().map(|r| r.record(&r.echo, &clock));
        let echo_clock = Arc::clone(&clock);
        let echoes = node.subscribe::<Heartbeat, _>(
            follower,
            Topic::HeartbeatEcho,
            MAX_BYTES,
            move |echo| {
                // An echo of a previous run's heartbeat times nothing of this one.
                if echo.session != session {
                    return;
                }
                let sent = echo.header.stamp.to_seconds();
                let now = echo_clock.now();
                let round_trip = now - sent;
                if let Ok(mut view) = v.lock() {
                    view.echoes += 1;
                    if round_trip.is_finite() && round_trip >= 0.0 {
                        view.round_trip_s = Some(round_trip);
                    }
                    // Under the lock, so that an echo counted is an echo recorded.
                    if let Some(record) = &echo_record {
                        let _ = record.handle.write(&record.channel, log_time_ns(now), &echo);
                    }
                }
            },
        )?;
        let status = watch(
            node,
            follower,
            Topic::Status,
            &view,
            recording.as_ref().map(|r| r.record(&r.status, &clock)),
            |v, s: FollowerStatus| v.status = Some(s),
        )?;
        let wrench = watch(
            node,
            follower,
            Topic::EstimatedWrench,
            &view,
            recording.as_ref().map(|r| r.record(&r.wrench, &clock)),
            |v, w: WrenchStamped| v.force = Some(w.wrench.force),
        )?;
        let twist = watch(
            node,
            follower,
            Topic::BaseTwist,
            &view,
            recording.as_ref().map(|r| r.record(&r.twist, &clock)),
            |v, t: TwistStamped| v.velocity = Some(t.twist.linear),
        )?;
        Ok(Self {
            heartbeats: node.publisher(follower, Topic::Heartbeat)?,
            commands: node.publisher(follower, Topic::CmdVel)?,
            sequence: 0,
            session,
            view,
            recording,
            _subscriptions: vec![echoes, status, wrench, twist],
        })
    }

    /// Sends the next heartbeat, stamped `time_s`.
    pub fn heartbeat(&mut self, time_s: f64) -> Result<(), TransportError> {
        let round_trip_s = self.view.lock().ok().and_then(|v| v.round_trip_s).unwrap_or(-1.0);
        let beat = Heartbeat {
            header: Header::new(Time::from_seconds(time_s), "leader"),
            sequence: self.sequence,
            round_trip_s,
            session: self.session,
        };
        self.sequence += 1;
        self.heartbeats.put(&beat)?;
        if let Some(r) = &self.recording {
            let _ = r.handle.write(&r.heartbeat, log_time_ns(time_s), &beat);
        }
        Ok(())
    }

    /// Sends `command` (the follower's base frame), stamped `time_s`.
    pub fn command(&mut self, time_s: f64, command: VelocityCommand) -> Result<(), TransportError> {
        let message = command.stamped(time_s);
        self.commands.put(&message)?;
        if let Some(r) = &self.recording {
            let _ = r.handle.write(&r.cmd_vel_sent, log_time_ns(time_s), &message);
        }
        Ok(())
    }

    /// What the leader knows of the follower.
    pub fn view(&self) -> FollowerView {
        self.view.lock().map(|v| v.clone()).unwrap_or_default()
    }
}

/// The one-line live status: the follower's force estimate, velocity, link latency and loss, its
/// mode, and commands it rejected from other peers, if any.
pub fn status_line(time_s: f64, command: VelocityCommand, view: &FollowerView) -> String {
    let force =
        view.force.map_or("F̂ –".to_string(), |f| format!("F̂ ({:+5.1}, {:+5.1}) N", f.x, f.y));
    let velocity =
        view.velocity.map_or("v –".to_string(), |v| format!("v ({:+.2}, {:+.2}) m/s", v.x, v.y));
    let latency = view
        .round_trip_s
        .map_or("latency –".to_string(), |r| format!("latency {:.2} ms", r * 500.0));
    let recording = match &view.status {
        Some(s) if s.recording_failed => " | follower's recording FAILED",
        _ => "",
    };
    let (mode, loss, rejected) = view.status.as_ref().map_or(("no status", 0.0, 0), |s| {
        let mode = match s.mode {
            FollowerStatus::MODE_FOLLOWING => "following",
            FollowerStatus::MODE_LEADER_LOST => "leader lost",
            FollowerStatus::MODE_STOPPING => "stopping",
            _ => "damping",
        };
        (mode, s.link_loss, s.commands_rejected)
    });
    // Only when it happens: another peer is trying to command this follower.
    let rejected = if rejected > 0 {
        format!(" | {rejected} commands from others rejected")
    } else {
        String::new()
    };
    format!(
        "t {time_s:7.2} s | cmd ({:+.2}, {:+.2}, {:+.2}) | {force} | {velocity} | {latency} | loss {:.1} % | {mode}{rejected}{recording}",
        command.vx,
        command.vy,
        command.yaw_rate,
        loss * 100.0
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_line_shows_what_is_known() {
        let line = status_line(
            1.5,
            VelocityCommand { vx: 0.5, vy: 0.0, yaw_rate: 0.0 },
            &FollowerView::default(),
        );
        assert!(line.contains("F̂ –") && line.contains("no status"), "{line}");
        assert!(!line.contains("rejected") && !line.contains("recording"), "{line}");
        let view = FollowerView {
            status: Some(FollowerStatus {
                mode: FollowerStatus::MODE_LEADER_LOST,
                link_loss: 0.25,
                commands_rejected: 7,
                recording_failed: true,
                ..Default::default()
            }),
            force: Some(Vector3 { x: 12.0, y: -3.0, z: 0.0 }),
            velocity: Some(Vector3 { x: 0.4, y: 0.0, z: 0.0 }),
            round_trip_s: Some(0.0004),
            echoes: 3,
        };
        let line = status_line(1.5, VelocityCommand::STOP, &view);
        for part in [
            "(+12.0,  -3.0) N",
            "(+0.40, +0.00) m/s",
            "latency 0.20 ms",
            "loss 25.0 %",
            "leader lost",
            "7 commands from others rejected",
            "follower's recording FAILED",
        ] {
            assert!(line.contains(part), "{part} in {line}");
        }
    }
}
