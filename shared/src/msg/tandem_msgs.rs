//! `tandem_msgs`: tandem's own message types, for what no standard type carries. Their `.msg`
//! text is written here (with comments: it is the only documentation a bag viewer shows) and
//! travels in every MCAP file's schema, so any ROS 2 tool can decode them without tandem.

use super::geometry_msgs::{Quaternion, Vector3};
use super::std_msgs::Header;
use super::{Definition, Message};
use crate::cdr::{CdrError, CdrReader, CdrWriter};
use crate::robot::{JOINT_COUNT, LEG_COUNT};

// The `.msg` texts below spell these sizes out.
const _: () = assert!(LEG_COUNT == 4 && JOINT_COUNT == 12);

/// `tandem_msgs/msg/FootContacts`: which feet are on the ground and the force on each, legs in
/// [`crate::robot::Leg`] order (FL, FR, RL, RR).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FootContacts {
    /// When estimated, and the frame of `force`.
    pub header: Header,
    /// True while the leg's foot is in contact with the ground.
    pub in_contact: [bool; LEG_COUNT],
    /// Ground reaction force on each foot, in `header.frame_id` \[N\].
    pub force: [Vector3; LEG_COUNT],
}

impl Message for FootContacts {
    const TYPE: &'static str = "tandem_msgs/msg/FootContacts";
    const DEFINITION: &'static str = "\
# Foot contact state of a quadruped. Legs in the order FL, FR, RL, RR.
std_msgs/Header header
# True while the leg's foot is in contact with the ground.
bool[4] in_contact
# Ground reaction force on each foot, in header.frame_id [N].
geometry_msgs/Vector3[4] force
";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<Header>(), Definition::of::<Vector3>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_array(&self.in_contact);
        for force in &self.force {
            force.write(w);
        }
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let in_contact = r.read_array()?;
        let mut force = [Vector3::default(); LEG_COUNT];
        for slot in &mut force {
            *slot = Vector3::read(r)?;
        }
        Ok(Self { header, in_contact, force })
    }
}

/// `tandem_msgs/msg/JointCommand`: a joint-level command for the 12 actuated joints, in
/// [`crate::robot::JOINT_NAMES`] order. Each motor applies
/// τ = effort + kp · (position − q) + kd · (velocity − q̇), the Go2 low-level command's law.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JointCommand {
    /// When issued.
    pub header: Header,
    /// Desired joint angles \[rad\].
    pub position: [f64; JOINT_COUNT],
    /// Desired joint velocities [rad/s].
    pub velocity: [f64; JOINT_COUNT],
    /// Feed-forward torques [N m].
    pub effort: [f64; JOINT_COUNT],
    /// Position gains [N m/rad].
    pub kp: [f64; JOINT_COUNT],
    /// Velocity gains [N m s/rad].
    pub kd: [f64; JOINT_COUNT],
}

impl Message for JointCommand {
    const TYPE: &'static str = "tandem_msgs/msg/JointCommand";
    const DEFINITION: &'static str = "\
# Command for the 12 actuated joints of a quadruped, in the order
# FL_hip_joint, FL_thigh_joint, FL_calf_joint, FR_..., RL_..., RR_... (legs FL, FR, RL, RR;
# joints hip, thigh, calf). Each motor applies
# torque = effort + kp * (position - q) + kd * (velocity - dq).
std_msgs/Header header
# Desired joint angles [rad].
float64[12] position
# Desired joint velocities [rad/s].
float64[12] velocity
# Feed-forward torques [N m].
float64[12] effort
# Position gains [N m/rad].
float64[12] kp
# Velocity gains [N m s/rad].
float64[12] kd
";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Header>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_array(&self.position);
        w.write_array(&self.velocity);
        w.write_array(&self.effort);
        w.write_array(&self.kp);
        w.write_array(&self.kd);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            position: r.read_array()?,
            velocity: r.read_array()?,
            effort: r.read_array()?,
            kp: r.read_array()?,
            kd: r.read_array()?,
        })
    }
}

/// `tandem_msgs/msg/Scalars`: named scalar signals sampled together, for logging and plotting
/// internal quantities without a message type per signal; `value[i]` is the signal `name[i]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scalars {
    /// When sampled.
    pub header: Header,
    /// Signal names, e.g. `"admittance/vx"`.
    pub name: Vec<String>,
    /// Values, one per name.
    pub value: Vec<f64>,
}

impl Scalars {
    /// The value of the signal called `name`, if present.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.name.iter().position(|n| n == name).and_then(|i| self.value.get(i).copied())
    }
}

impl Message for Scalars {
    const TYPE: &'static str = "tandem_msgs/msg/Scalars";
    const DEFINITION: &'static str = "\
# Named scalar signals sampled at one time, for logging; value[i] is the signal name[i].
std_msgs/Header header
string[] name
float64[] value
";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Header>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_string_sequence(&self.name);
        w.write_sequence(&self.value);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            name: r.read_string_sequence()?,
            value: r.read_sequence()?,
        })
    }
}

/// `tandem_msgs/msg/Heartbeat`: the leader's liveness signal, sent at a fixed rate; the follower
/// sends each one back unchanged on the echo key, so that the leader measures the round trip on
/// its own clock (the two robots' clocks are not synchronised).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Heartbeat {
    /// `stamp`: the send time on the leader's clock.
    pub header: Header,
    /// One more than the previous heartbeat's, from 0; a gap is a lost heartbeat.
    pub sequence: u64,
    /// The last round trip the leader measured [s]; negative before the first echo.
    pub round_trip_s: f64,
    /// The leader's session: a number it draws at start. A new one tells the follower that the
    /// leader restarted, so that its clock and sequence start afresh (a restarted leader would
    /// otherwise be locked out, its new stamps below the last command taken).
    pub session: u64,
}

impl Message for Heartbeat {
    const TYPE: &'static str = "tandem_msgs/msg/Heartbeat";
    const DEFINITION: &'static str = "\
# A leader's liveness signal, sent at a fixed rate. The follower sends each one back unchanged
# (its echo), so that the leader measures the round trip on its own clock.
# header.stamp is the send time on the leader's clock.
std_msgs/Header header
# One more than the previous heartbeat's, from 0; a gap is a lost heartbeat.
uint64 sequence
# The last round trip the leader measured [s]; negative before the first echo.
float64 round_trip_s
# The leader's session, drawn at its start: a new one means the leader restarted, and its clock
# and sequence start afresh.
uint64 session
";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Header>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write(self.sequence);
        w.write(self.round_trip_s);
        w.write(self.session);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            sequence: r.read()?,
            round_trip_s: r.read()?,
            session: r.read()?,
        })
    }
}

/// `tandem_msgs/msg/FollowerStatus`: what the follower is doing and the health of its link to
/// the leader and of its control loop.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FollowerStatus {
    /// When sampled (the follower's clock).
    pub header: Header,
    /// One of the `MODE_*` constants.
    pub mode: u8,
    /// Heartbeats arrive within the timeout.
    pub leader_alive: bool,
    /// One-way link latency, half the leader's last round trip [s]; negative when unknown.
    pub link_latency_s: f64,
    /// Fraction of the heartbeats lost over the last few seconds [-].
    pub link_loss: f64,
    /// Heartbeats received.
    pub heartbeats_received: u64,
    /// Heartbeats missing from the sequence.
    pub heartbeats_missed: u64,
    /// Commands taken.
    pub commands_accepted: u64,
    /// Commands dropped as older than the command timeout.
    pub commands_stale: u64,
    /// Commands dropped as older than one already taken.
    pub commands_out_of_order: u64,
    /// Puts and deletes refused by the access control, on any key, from any peer: a peer that
    /// may not command or feed this follower (another certificate name), or a wildcard key; 0
    /// without access control (plain TCP on loopback).
    pub commands_rejected: u64,
    /// Payloads that did not decode (malformed, truncated, oversized) on any key.
    pub messages_malformed: u64,
    /// Control ticks run.
    pub ticks: u64,
    /// Ticks that took longer than their period.
    pub ticks_over_budget: u64,
    /// Mean tick duration since the last status [s].
    pub tick_mean_s: f64,
    /// Longest tick since the last status [s].
    pub tick_max_s: f64,
    /// The follower's recording has failed (a full disk, say): it records nothing more, and the
    /// robot goes on.
    pub recording_failed: bool,
    /// Messages the recording dropped (its queue full, or after a failure).
    pub recording_dropped: u64,
    /// Commands dropped as stamped ahead of the leader's clock.
    pub commands_future: u64,
    /// Heartbeats dropped as stamped ahead of the leader's clock.
    pub heartbeats_future: u64,
    /// Leader sessions seen: 1 after the first heartbeat, one more per leader restart.
    pub leader_sessions: u64,
    /// Times the robot's clock went backwards (a restarted robot or simulator), recovered.
    pub robot_clock_resets: u64,
    /// Sensor sets refused: stamped too far ahead of the newest, older than it, or not tandem's
    /// twelve joints.
    pub sensors_refused: u64,
    /// LiDAR clouds dropped unused: more than one arrived within a tick (the newest is kept).
    pub clouds_dropped: u64,
    /// Ticks that ended in the damping fallback (a bad reading, a fall, no answer).
    pub fallbacks: u64,
    /// ConvexMPC problems made.
    pub mpc_solves: u64,
    /// ConvexMPC solves that failed (the last good plan stayed).
    pub mpc_failures: u64,
    /// ConvexMPC problems dropped because the MPC thread was taking the last one.
    pub mpc_posts_dropped: u64,
    /// Reactive QP solves that did not converge within the iteration cap.
    pub qp_unconverged: u64,
    /// Controlled stops entered (a force beyond what the feet can resist).
    pub overloads: u64,
}

impl FollowerStatus {
    /// Walking with the leader: its commands and the admittance move the base.
    pub const MODE_FOLLOWING: u8 = 0;
    /// The leader is silent: the command ramps to zero, the robot stands and stays compliant.
    pub const MODE_LEADER_LOST: u8 = 1;
    /// A force beyond what the feet can resist: stopping under control, commands ignored.
    pub const MODE_STOPPING: u8 = 2;
    /// Joint damping only (shut down, or the controller could not produce a command).
    pub const MODE_DAMPING: u8 = 3;
}

impl Message for FollowerStatus {
    const TYPE: &'static str = "tandem_msgs/msg/FollowerStatus";
    const DEFINITION: &'static str = "\
# The follower's mode and the health of its leader link and of its control loop.
uint8 MODE_FOLLOWING=0
uint8 MODE_LEADER_LOST=1
uint8 MODE_STOPPING=2
uint8 MODE_DAMPING=3
# header.stamp is the follower's clock.
std_msgs/Header header
# FOLLOWING: the leader's commands and the admittance move the base. LEADER_LOST: the leader is
# silent; the command ramps to zero, the robot stands and stays compliant. STOPPING: a force
# beyond what the feet can resist; commands are ignored. DAMPING: joint damping only.
uint8 mode
# Heartbeats arrive within the timeout.
bool leader_alive
# One-way link latency, half the leader's last round trip [s]; negative when unknown.
float64 link_latency_s
# Fraction of the heartbeats lost over the last few seconds.
float64 link_loss
uint64 heartbeats_received
# Heartbeats missing from the sequence.
uint64 heartbeats_missed
uint64 commands_accepted
# Commands dropped as older than the command timeout, or than one already taken.
uint64 commands_stale
uint64 commands_out_of_order
# Puts and deletes refused by the access control, on any key, from any peer (another certificate's
# name, or a wildcard key); 0 without access control.
uint64 commands_rejected
# Payloads that did not decode (malformed, truncated, oversized), on any key.
uint64 messages_malformed
uint64 ticks
# Ticks that took longer than their period; mean and longest tick since the last status [s].
uint64 ticks_over_budget
float64 tick_mean_s
float64 tick_max_s
# The recording failed (a full disk, say) and records nothing more; the robot goes on.
bool recording_failed
# Messages the recording dropped (its queue full, or after a failure).
uint64 recording_dropped
# Commands and heartbeats dropped as stamped ahead of the leader's clock.
uint64 commands_future
uint64 heartbeats_future
# Leader sessions seen: 1 after the first heartbeat, one more per leader restart.
uint64 leader_sessions
# Times the robot's clock went backwards (a restarted robot or simulator), recovered.
uint64 robot_clock_resets
# Sensor sets refused: stamped too far ahead of the newest, older than it, or not 12 joints.
uint64 sensors_refused
# LiDAR clouds dropped unused: more than one arrived within a tick (the newest is kept).
uint64 clouds_dropped
# The controller's counters: ticks that ended in damping; ConvexMPC problems made, failed and
# dropped (the MPC thread busy); reactive QP solves not converged; controlled stops entered.
uint64 fallbacks
uint64 mpc_solves
uint64 mpc_failures
uint64 mpc_posts_dropped
uint64 qp_unconverged
uint64 overloads
";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Header>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write(self.mode);
        w.write(self.leader_alive);
        w.write(self.link_latency_s);
        w.write(self.link_loss);
        for count in [
            self.heartbeats_received,
            self.heartbeats_missed,
            self.commands_accepted,
            self.commands_stale,
            self.commands_out_of_order,
            self.commands_rejected,
            self.messages_malformed,
            self.ticks,
            self.ticks_over_budget,
        ] {
            w.write(count);
        }
        w.write(self.tick_mean_s);
        w.write(self.tick_max_s);
        w.write(self.recording_failed);
        w.write(self.recording_dropped);
        for count in [
            self.commands_future,
            self.heartbeats_future,
            self.leader_sessions,
            self.robot_clock_resets,
            self.sensors_refused,
            self.clouds_dropped,
            self.fallbacks,
            self.mpc_solves,
            self.mpc_failures,
            self.mpc_posts_dropped,
            self.qp_unconverged,
            self.overloads,
        ] {
            w.write(count);
        }
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            mode: r.read()?,
            leader_alive: r.read()?,
            link_latency_s: r.read()?,
            link_loss: r.read()?,
            heartbeats_received: r.read()?,
            heartbeats_missed: r.read()?,
            commands_accepted: r.read()?,
            commands_stale: r.read()?,
            commands_out_of_order: r.read()?,
            commands_rejected: r.read()?,
            messages_malformed: r.read()?,
            ticks: r.read()?,
            ticks_over_budget: r.read()?,
            tick_mean_s: r.read()?,
            tick_max_s: r.read()?,
            recording_failed: r.read()?,
            recording_dropped: r.read()?,
            commands_future: r.read()?,
            heartbeats_future: r.read()?,
            leader_sessions: r.read()?,
            robot_clock_resets: r.read()?,
            sensors_refused: r.read()?,
            clouds_dropped: r.read()?,
            fallbacks: r.read()?,
            mpc_solves: r.read()?,
            mpc_failures: r.read()?,
            mpc_posts_dropped: r.read()?,
            qp_unconverged: r.read()?,
            overloads: r.read()?,
        })
    }
}

/// `tandem_msgs/msg/GaitState`: the gait and TAPS (paper Section IV, Algorithm 1).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GaitState {
    /// When sampled.
    pub header: Header,
    /// Gait period t_g in force [s].
    pub period_s: f64,
    /// Stance fraction φ_st [-].
    pub stance_fraction: f64,
    /// Base height Algorithm 1 aims for [m].
    pub target_height_m: f64,
    /// TAPS stability margin h [m].
    pub stability_margin_m: f64,
    /// One of the `BRANCH_*` constants: which branch of Algorithm 1 ran.
    pub taps_branch: u8,
    /// Legs the schedule has in stance, FL, FR, RL, RR.
    pub scheduled_stance: [bool; LEG_COUNT],
    /// Legs the contact detector finds on the ground.
    pub contact: [bool; LEG_COUNT],
}

impl GaitState {
    /// h ≥ h_nom and within reach: nominal period and height.
    pub const BRANCH_STABLE: u8 = 0;
    /// h < h_nom or reach-limited: slow down, lower gradually.
    pub const BRANCH_MARGINAL: u8 = 1;
    /// h < h_min: slow down at once, lowest base.
    pub const BRANCH_UNSTABLE: u8 = 2;
}

impl Message for GaitState {
    const TYPE: &'static str = "tandem_msgs/msg/GaitState";
    const DEFINITION: &'static str = "\
# The gait and its TAPS adaptation (Algorithm 1 of the paper). Legs in the order FL, FR, RL, RR.
uint8 BRANCH_STABLE=0
uint8 BRANCH_MARGINAL=1
uint8 BRANCH_UNSTABLE=2
std_msgs/Header header
# Gait period in force [s] and stance fraction.
float64 period_s
float64 stance_fraction
# Base height Algorithm 1 aims for [m].
float64 target_height_m
# TAPS stability margin [m].
float64 stability_margin_m
# Which branch of Algorithm 1 ran: STABLE, MARGINAL (below the nominal margin or out of
# reach) or UNSTABLE (below the minimum margin).
uint8 taps_branch
# Legs the schedule has in stance, and legs the contact detector finds on the ground.
bool[4] scheduled_stance
bool[4] contact
";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Header>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write(self.period_s);
        w.write(self.stance_fraction);
        w.write(self.target_height_m);
        w.write(self.stability_margin_m);
        w.write(self.taps_branch);
        w.write_array(&self.scheduled_stance);
        w.write_array(&self.contact);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            period_s: r.read()?,
            stance_fraction: r.read()?,
            target_height_m: r.read()?,
            stability_margin_m: r.read()?,
            taps_branch: r.read()?,
            scheduled_stance: r.read_array()?,
            contact: r.read_array()?,
        })
    }
}

/// `tandem_msgs/msg/CbfState`: the collision-avoidance barrier (paper Section II-F).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CbfState {
    /// When sampled; `frame_id` is the frame of `obstacle` (the world).
    pub header: Header,
    /// An obstacle stands (seen in the crop box, or kept from a stale cloud).
    pub has_obstacle: bool,
    /// The last cloud is older than the stale timeout (its obstacle is kept).
    pub stale: bool,
    /// The nearest obstacle point, horizontal distance from the base [m]; negative without one.
    pub distance_m: f64,
    /// The nearest obstacle point.
    pub obstacle: Vector3,
    /// The barrier H; negative inside the margin.
    pub barrier: f64,
    /// The acceleration the barrier added along the obstacle direction [m/s²].
    pub correction_mps2: f64,
    /// Points of the last cloud inside the crop box.
    pub points_in_crop: u32,
    /// Of those, points cut as the robot's own body or the rod.
    pub points_self_filtered: u32,
}

impl Message for CbfState {
    const TYPE: &'static str = "tandem_msgs/msg/CbfState";
    const DEFINITION: &'static str = "\
# The collision-avoidance barrier (Section II-F of the paper).
# header.frame_id is the frame of obstacle (the world).
std_msgs/Header header
# An obstacle stands: seen in the crop box, or kept from a stale cloud.
bool has_obstacle
# The last cloud is older than the stale timeout (its obstacle is kept).
bool stale
# Horizontal distance from the base to the nearest obstacle point [m]; negative without one.
float64 distance_m
geometry_msgs/Vector3 obstacle
# The barrier H; negative inside the margin.
float64 barrier
# The acceleration the barrier added along the obstacle direction [m/s^2].
float64 correction_mps2
# Points of the last cloud inside the crop box, and those of them cut as the robot's own body
# or the rod.
uint32 points_in_crop
uint32 points_self_filtered
";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<Header>(), Definition::of::<Vector3>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write(self.has_obstacle);
        w.write(self.stale);
        w.write(self.distance_m);
        self.obstacle.write(w);
        w.write(self.barrier);
        w.write(self.correction_mps2);
        w.write(self.points_in_crop);
        w.write(self.points_self_filtered);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            has_obstacle: r.read()?,
            stale: r.read()?,
            distance_m: r.read()?,
            obstacle: Vector3::read(r)?,
            barrier: r.read()?,
            correction_mps2: r.read()?,
            points_in_crop: r.read()?,
            points_self_filtered: r.read()?,
        })
    }
}

/// `tandem_msgs/msg/CommandReceived`: a velocity command as the follower received it, and what
/// it did with it, for the follower's recording: an incident can then be traced to the command
/// that caused it, or to one that was refused.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CommandReceived {
    /// `stamp`: the arrival on the follower's clock.
    pub header: Header,
    /// The command's own stamp, on the leader's clock [s].
    pub sent_s: f64,
    /// Forward, sideways and turning speed commanded [m/s, m/s, rad/s].
    pub vx: f64,
    /// Sideways [m/s].
    pub vy: f64,
    /// Turning [rad/s].
    pub yaw_rate: f64,
    /// One of the `VERDICT_*` constants.
    pub verdict: u8,
}

impl CommandReceived {
    /// Taken: the latest command.
    pub const VERDICT_ACCEPTED: u8 = 0;
    /// Refused: older than the command timeout, not finite, or before any heartbeat.
    pub const VERDICT_STALE: u8 = 1;
    /// Refused: stamped at or before a command already taken.
    pub const VERDICT_OUT_OF_ORDER: u8 = 2;
    /// Refused: stamped ahead of the leader's clock.
    pub const VERDICT_FUTURE: u8 = 3;
}

impl Message for CommandReceived {
    const TYPE: &'static str = "tandem_msgs/msg/CommandReceived";
    const DEFINITION: &'static str = "\
# A velocity command as the follower received it, and what it did with it.
uint8 VERDICT_ACCEPTED=0
uint8 VERDICT_STALE=1
uint8 VERDICT_OUT_OF_ORDER=2
uint8 VERDICT_FUTURE=3
# header.stamp is the arrival on the follower's clock.
std_msgs/Header header
# The command's own stamp, on the leader's clock [s].
float64 sent_s
# Forward and sideways speed [m/s] and turning rate [rad/s], in the follower's base frame.
float64 vx
float64 vy
float64 yaw_rate
# ACCEPTED: taken. STALE: older than the timeout, not finite, or before any heartbeat.
# OUT_OF_ORDER: stamped at or before one already taken. FUTURE: stamped ahead of the leader's
# clock.
uint8 verdict
";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Header>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        for value in [self.sent_s, self.vx, self.vy, self.yaw_rate] {
            w.write(value);
        }
        w.write(self.verdict);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            sent_s: r.read()?,
            vx: r.read()?,
            vy: r.read()?,
            yaw_rate: r.read()?,
            verdict: r.read()?,
        })
    }
}

/// `tandem_msgs/msg/TickInput`: everything one control tick of the follower took in, each value
/// exactly as the tick saw it (its sensors and the leader's command with its age), recorded at
/// every tick so that `tandem-scenarios replay` can run the same ticks again.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TickInput {
    /// The tick's time (`stamp`, rounded to nanoseconds) and no frame.
    pub header: Header,
    /// The sensors' time on the robot's clock, exactly [s].
    pub time_s: f64,
    /// Joint angles [rad], in tandem's joint order.
    pub joint_position: [f64; 12],
    /// Joint rates [rad/s].
    pub joint_velocity: [f64; 12],
    /// Motor torques [N·m].
    pub joint_torque: [f64; 12],
    /// The IMU's attitude, IMU frame to world (not renormalized).
    pub imu_orientation: Quaternion,
    /// The IMU's angular velocity, in its frame [rad/s].
    pub imu_angular_velocity: Vector3,
    /// The IMU's specific force, in its frame [m/s²].
    pub imu_specific_force: Vector3,
    /// The foot force sensors, FL, FR, RL, RR (uncalibrated counts; 0 where there are none).
    pub foot_force: [f64; 4],
    /// Each motor's temperature [°C] (0 where the robot does not report it).
    pub motor_temperature_c: [f64; 12],
    /// The leader's velocity command in the base frame: `x` forward and `y` leftward [m/s],
    /// `z` the yaw rate [rad/s].
    pub leader_command: Vector3,
    /// Seconds since that command arrived (infinite when none has).
    pub leader_age_s: f64,
}

impl Message for TickInput {
    const TYPE: &'static str = "tandem_msgs/msg/TickInput";
    const DEFINITION: &'static str = "\
# Everything one control tick of the follower took in, each value exactly as the tick saw it:
# its sensors and the leader's command with its age. Recorded at every tick, so that a replay
# runs the same ticks again.
# header.stamp is time_s rounded to nanoseconds; no frame.
std_msgs/Header header
# The sensors' time on the robot's clock, exactly [s].
float64 time_s
# Joint angles [rad], rates [rad/s] and motor torques [N m], in tandem's joint order.
float64[12] joint_position
float64[12] joint_velocity
float64[12] joint_torque
# The IMU: attitude (IMU frame to world, not renormalized), angular velocity [rad/s] and
# specific force [m/s^2] in its frame.
geometry_msgs/Quaternion imu_orientation
geometry_msgs/Vector3 imu_angular_velocity
geometry_msgs/Vector3 imu_specific_force
# The foot force sensors FL, FR, RL, RR (uncalibrated counts; 0 where there are none).
float64[4] foot_force
# Each motor's temperature [C] (0 where the robot does not report it).
float64[12] motor_temperature_c
# The leader's velocity command in the base frame: x forward, y leftward [m/s], z the yaw
# rate [rad/s]; and seconds since it arrived (infinite when none has).
geometry_msgs/Vector3 leader_command
float64 leader_age_s
";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<Header>(), Definition::of::<Quaternion>(), Definition::of::<Vector3>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write(self.time_s);
        w.write_array(&self.joint_position);
        w.write_array(&self.joint_velocity);
        w.write_array(&self.joint_torque);
        self.imu_orientation.write(w);
        self.imu_angular_velocity.write(w);
        self.imu_specific_force.write(w);
        w.write_array(&self.foot_force);
        w.write_array(&self.motor_temperature_c);
        self.leader_command.write(w);
        w.write(self.leader_age_s);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            time_s: r.read()?,
            joint_position: r.read_array()?,
            joint_velocity: r.read_array()?,
            joint_torque: r.read_array()?,
            imu_orientation: Quaternion::read(r)?,
            imu_angular_velocity: Vector3::read(r)?,
            imu_specific_force: Vector3::read(r)?,
            foot_force: r.read_array()?,
            motor_temperature_c: r.read_array()?,
            leader_command: Vector3::read(r)?,
            leader_age_s: r.read()?,
        })
    }
}
