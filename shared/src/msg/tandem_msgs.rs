//! `tandem_msgs`: tandem's own message types, for what no standard type carries. Their `.msg`
//! text is written here (with comments: it is the only documentation a bag viewer shows) and
//! travels in every MCAP file's schema, so any ROS 2 tool can decode them without tandem.

use super::geometry_msgs::Vector3;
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
