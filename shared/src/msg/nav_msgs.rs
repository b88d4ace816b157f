//! `nav_msgs`: odometry.

use super::geometry_msgs::{PoseWithCovariance, TwistWithCovariance};
use super::std_msgs::Header;
use super::{Definition, Message};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `nav_msgs/msg/Odometry`: an estimate of a body's pose and velocity. By ROS convention the
/// pose is in `header.frame_id` and the twist in `child_frame_id` (the body frame).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Odometry {
    /// When estimated, and the pose's frame.
    pub header: Header,
    /// The body frame, in which the twist is expressed.
    pub child_frame_id: String,
    /// The body's pose in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// The body's velocity in `child_frame_id`.
    pub twist: TwistWithCovariance,
}

impl Message for Odometry {
    const TYPE: &'static str = "nav_msgs/msg/Odometry";
    const DEFINITION: &'static str = "std_msgs/Header header\nstring child_frame_id\n\
                                      geometry_msgs/PoseWithCovariance pose\n\
                                      geometry_msgs/TwistWithCovariance twist\n";
    const FIELD_TYPES: &'static [Definition] = &[
        Definition::of::<Header>(),
        Definition::of::<PoseWithCovariance>(),
        Definition::of::<TwistWithCovariance>(),
    ];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_string(&self.child_frame_id);
        self.pose.write(w);
        self.twist.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            child_frame_id: r.read_string()?,
            pose: PoseWithCovariance::read(r)?,
            twist: TwistWithCovariance::read(r)?,
        })
    }
}
