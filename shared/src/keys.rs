//! Zenoh key expressions: every key is `tandem/<team>/<robot>/<topic>`, so that several teams
//! share one network without crosstalk and access control can name one robot's command keys.
//!
//! `robot` is the robot the data is for or about: a leader commands follower `f` on
//! `tandem/<team>/f/cmd_vel`, and `f` reports on `tandem/<team>/f/status`. The robot port (a
//! simulated or real robot's sensors and motors, served to the program that controls it) is
//! under `tandem/<team>/<robot>/robot/…`, and a simulation's clock is `tandem/<team>/clock`.
//! A leader reports on keys of its own name: `tandem/<team>/<leader>/pose` is the pose and
//! velocity of the robot it walks (its own Go2, `tandem-leader run --go2`), which its follower
//! may read (the access control lets no one else put it).

use std::fmt;

/// The first chunk of every tandem key.
pub const PREFIX: &str = "tandem";

/// A team or robot name that cannot be a key chunk.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} name '{name}' is not valid: use 1 to 64 of a-z, 0-9, '_' and '-'")]
pub struct NameError {
    /// `"team"` or `"robot"`.
    pub what: &'static str,
    /// The name as given.
    pub name: String,
}

fn check(what: &'static str, name: &str) -> Result<(), NameError> {
    let valid = (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-');
    if valid { Ok(()) } else { Err(NameError { what, name: name.to_owned() }) }
}

/// What travels on a key, and which way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// Leader → follower: the velocity command (`geometry_msgs/TwistStamped`, stamped on the
    /// leader's clock).
    CmdVel,
    /// Leader → follower: liveness (`tandem_msgs/Heartbeat`).
    Heartbeat,
    /// Follower → leader: each heartbeat sent back unchanged (`tandem_msgs/Heartbeat`).
    HeartbeatEcho,
    /// Follower: mode, link and loop health (`tandem_msgs/FollowerStatus`).
    Status,
    /// Follower: the estimated external wrench on the base (`geometry_msgs/WrenchStamped`).
    EstimatedWrench,
    /// Follower: the estimated base twist (`geometry_msgs/TwistStamped`).
    BaseTwist,
    /// Follower: gait and TAPS (`tandem_msgs/GaitState`).
    GaitState,
    /// Follower: the collision-avoidance barrier (`tandem_msgs/CbfState`).
    CbfState,
    /// Robot port, robot → controller: joint angles, rates and torques (`sensor_msgs/JointState`).
    JointStates,
    /// Robot port, robot → controller: the IMU (`sensor_msgs/Imu`).
    Imu,
    /// Robot port, robot → controller: LiDAR clouds (`sensor_msgs/PointCloud2`).
    Lidar,
    /// Robot port, controller → robot: motor commands (`tandem_msgs/JointCommand`).
    JointCommand,
    /// Robot port, leader → its vendor-controlled robot: a velocity for the robot's own
    /// controller (`geometry_msgs/TwistStamped`).
    VendorCmdVel,
    /// Leader → follower, on the leader's own key (`tandem/<team>/<leader>/pose`): the pose of
    /// the leader's robot in its odometry frame and its velocity in its base frame
    /// (`nav_msgs/Odometry`, frame `odom`, child `base`, stamped on the leader's clock).
    LeaderPose,
}

impl Topic {
    /// Every topic.
    pub const ALL: [Topic; 14] = [
        Topic::CmdVel,
        Topic::Heartbeat,
        Topic::HeartbeatEcho,
        Topic::Status,
        Topic::EstimatedWrench,
        Topic::BaseTwist,
        Topic::GaitState,
        Topic::CbfState,
        Topic::JointStates,
        Topic::Imu,
        Topic::Lidar,
        Topic::JointCommand,
        Topic::VendorCmdVel,
        Topic::LeaderPose,
    ];

    /// The key's last chunks.
    pub const fn suffix(self) -> &'static str {
        match self {
            Topic::CmdVel => "cmd_vel",
            Topic::Heartbeat => "heartbeat",
            Topic::HeartbeatEcho => "heartbeat_echo",
            Topic::Status => "status",
            Topic::EstimatedWrench => "estimated_wrench",
            Topic::BaseTwist => "base_twist",
            Topic::GaitState => "gait_state",
            Topic::CbfState => "cbf_state",
            Topic::JointStates => "robot/joint_states",
            Topic::Imu => "robot/imu",
            Topic::Lidar => "robot/lidar",
            Topic::JointCommand => "robot/joint_command",
            Topic::VendorCmdVel => "robot/vendor_cmd_vel",
            Topic::LeaderPose => "pose",
        }
    }

    /// Whether it is a command (priority RealTime, express) rather than telemetry (Data).
    pub const fn is_command(self) -> bool {
        matches!(self, Topic::CmdVel | Topic::Heartbeat | Topic::JointCommand | Topic::VendorCmdVel)
    }
}

/// One team's keys.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TeamKeys {
    team: String,
}

impl TeamKeys {
    /// The keys of `team`.
    pub fn new(team: &str) -> Result<Self, NameError> {
        check("team", team)?;
        Ok(Self { team: team.to_owned() })
    }

    /// The team's name.
    pub fn team(&self) -> &str {
        &self.team
    }

    /// `tandem/<team>/<robot>/<topic>`.
    pub fn key(&self, robot: &str, topic: Topic) -> Result<String, NameError> {
        check("robot", robot)?;
        Ok(format!("{PREFIX}/{}/{robot}/{}", self.team, topic.suffix()))
    }

    /// The simulation clock: `tandem/<team>/clock`.
    pub fn clock(&self) -> String {
        format!("{PREFIX}/{}/clock", self.team)
    }
}

impl fmt::Display for TeamKeys {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{PREFIX}/{}", self.team)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_namespaced_by_team_and_robot() {
        let keys = TeamKeys::new("blue").unwrap();
        assert_eq!(keys.key("follower", Topic::CmdVel).unwrap(), "tandem/blue/follower/cmd_vel");
        assert_eq!(
            keys.key("go2-a", Topic::JointStates).unwrap(),
            "tandem/blue/go2-a/robot/joint_states"
        );
        assert_eq!(keys.clock(), "tandem/blue/clock");
        assert_eq!(keys.key("leader", Topic::LeaderPose).unwrap(), "tandem/blue/leader/pose");
        // Telemetry: a pose that comes late is still worth recording.
        assert!(!Topic::LeaderPose.is_command());
        // No two topics share a key.
        let mut suffixes: Vec<_> = Topic::ALL.iter().map(|t| t.suffix()).collect();
        suffixes.sort_unstable();
        suffixes.dedup();
        assert_eq!(suffixes.len(), Topic::ALL.len());
    }

    #[test]
    fn names_that_would_change_the_key_are_refused() {
        for bad in ["", "a/b", "*", "**", "a$b", "Blue", "a b", "?", "#", &"x".repeat(65)] {
            assert!(TeamKeys::new(bad).is_err(), "team {bad:?}");
            let keys = TeamKeys::new("t").unwrap();
            let error = keys.key(bad, Topic::Status).unwrap_err();
            assert_eq!(error.what, "robot");
            assert!(error.to_string().contains(&format!("'{bad}'")));
        }
    }
}
