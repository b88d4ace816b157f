//! `geometry_msgs`: vectors, poses, transforms, twists and wrenches.

use super::std_msgs::Header;
use super::{Definition, Message};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `geometry_msgs/msg/Vector3`: a free vector (a direction and magnitude, e.g. a velocity or a
/// force), as opposed to a [`Point`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Vector3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}

impl Message for Vector3 {
    const TYPE: &'static str = "geometry_msgs/msg/Vector3";
    const DEFINITION: &'static str = "float64 x\nfloat64 y\nfloat64 z\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write_array(&[self.x, self.y, self.z]);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [x, y, z] = r.read_array()?;
        Ok(Self { x, y, z })
    }
}

/// `geometry_msgs/msg/Point`: a position in space.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Point {
    /// x coordinate.
    pub x: f64,
    /// y coordinate.
    pub y: f64,
    /// z coordinate.
    pub z: f64,
}

impl Point {
    /// The bytes a point occupies in CDR (padding aside), to bound sequence lengths before
    /// allocating.
    pub(crate) const MIN_CDR_SIZE: usize = 3 * 8;
}

impl Message for Point {
    const TYPE: &'static str = "geometry_msgs/msg/Point";
    const DEFINITION: &'static str = "float64 x\nfloat64 y\nfloat64 z\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write_array(&[self.x, self.y, self.z]);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [x, y, z] = r.read_array()?;
        Ok(Self { x, y, z })
    }
}

/// `geometry_msgs/msg/Quaternion`: an orientation, `w + xi + yj + zk`. ROS 2 gives the fields
/// default values (0, 0, 0, 1), so [`Default`] is the identity rotation, not all zeros.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    /// i component.
    pub x: f64,
    /// j component.
    pub y: f64,
    /// k component.
    pub z: f64,
    /// Real part.
    pub w: f64,
}

impl Quaternion {
    /// The identity rotation.
    pub const IDENTITY: Self = Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Message for Quaternion {
    const TYPE: &'static str = "geometry_msgs/msg/Quaternion";
    const DEFINITION: &'static str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write_array(&[self.x, self.y, self.z, self.w]);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [x, y, z, w] = r.read_array()?;
        Ok(Self { x, y, z, w })
    }
}

/// `geometry_msgs/msg/Pose`: a position and an orientation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Message for Pose {
    const TYPE: &'static str = "geometry_msgs/msg/Pose";
    const DEFINITION: &'static str = "Point position\nQuaternion orientation\n";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<Point>(), Definition::of::<Quaternion>()];

    fn write(&self, w: &mut CdrWriter) {
        self.position.write(w);
        self.orientation.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { position: Point::read(r)?, orientation: Quaternion::read(r)? })
    }
}

/// `geometry_msgs/msg/Twist`: a linear and an angular velocity.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Twist {
    /// Linear velocity [m/s].
    pub linear: Vector3,
    /// Angular velocity [rad/s].
    pub angular: Vector3,
}

impl Message for Twist {
    const TYPE: &'static str = "geometry_msgs/msg/Twist";
    const DEFINITION: &'static str = "Vector3 linear\nVector3 angular\n";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Vector3>()];

    fn write(&self, w: &mut CdrWriter) {
        self.linear.write(w);
        self.angular.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { linear: Vector3::read(r)?, angular: Vector3::read(r)? })
    }
}

/// `geometry_msgs/msg/Wrench`: a force and a torque.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Wrench {
    /// Force \[N\].
    pub force: Vector3,
    /// Torque [N m].
    pub torque: Vector3,
}

impl Message for Wrench {
    const TYPE: &'static str = "geometry_msgs/msg/Wrench";
    const DEFINITION: &'static str = "Vector3 force\nVector3 torque\n";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Vector3>()];

    fn write(&self, w: &mut CdrWriter) {
        self.force.write(w);
        self.torque.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { force: Vector3::read(r)?, torque: Vector3::read(r)? })
    }
}

/// `geometry_msgs/msg/WrenchStamped`: a wrench with a time and a frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WrenchStamped {
    /// When, and in which frame.
    pub header: Header,
    /// The wrench.
    pub wrench: Wrench,
}

impl Message for WrenchStamped {
    const TYPE: &'static str = "geometry_msgs/msg/WrenchStamped";
    const DEFINITION: &'static str = "std_msgs/Header header\nWrench wrench\n";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<Header>(), Definition::of::<Wrench>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.wrench.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { header: Header::read(r)?, wrench: Wrench::read(r)? })
    }
}

/// `geometry_msgs/msg/TwistStamped`: a twist with a time and a frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TwistStamped {
    /// When, and in which frame.
    pub header: Header,
    /// The twist.
    pub twist: Twist,
}

impl Message for TwistStamped {
    const TYPE: &'static str = "geometry_msgs/msg/TwistStamped";
    const DEFINITION: &'static str = "std_msgs/Header header\nTwist twist\n";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<Header>(), Definition::of::<Twist>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.twist.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { header: Header::read(r)?, twist: Twist::read(r)? })
    }
}

/// `geometry_msgs/msg/PoseStamped`: a pose with a time and a frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PoseStamped {
    /// When, and in which frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

impl Message for PoseStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseStamped";
    const DEFINITION: &'static str = "std_msgs/Header header\nPose pose\n";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<Header>(), Definition::of::<Pose>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { header: Header::read(r)?, pose: Pose::read(r)? })
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`: a pose estimate with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseWithCovariance {
    /// The estimate.
    pub pose: Pose,
    /// Row-major 6×6 covariance over (x, y, z, rotation about x, about y, about z); the rotations
    /// are fixed-axis.
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self { pose: Pose::default(), covariance: [0.0; 36] }
    }
}

impl Message for PoseWithCovariance {
    const TYPE: &'static str = "geometry_msgs/msg/PoseWithCovariance";
    const DEFINITION: &'static str = "Pose pose\nfloat64[36] covariance\n";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Pose>()];

    fn write(&self, w: &mut CdrWriter) {
        self.pose.write(w);
        w.write_array(&self.covariance);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { pose: Pose::read(r)?, covariance: r.read_array()? })
    }
}

/// `geometry_msgs/msg/TwistWithCovariance`: a twist estimate with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwistWithCovariance {
    /// The estimate.
    pub twist: Twist,
    /// Row-major 6×6 covariance over (vx, vy, vz, ωx, ωy, ωz).
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self { twist: Twist::default(), covariance: [0.0; 36] }
    }
}

impl Message for TwistWithCovariance {
    const TYPE: &'static str = "geometry_msgs/msg/TwistWithCovariance";
    const DEFINITION: &'static str = "Twist twist\nfloat64[36] covariance\n";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Twist>()];

    fn write(&self, w: &mut CdrWriter) {
        self.twist.write(w);
        w.write_array(&self.covariance);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { twist: Twist::read(r)?, covariance: r.read_array()? })
    }
}

/// `geometry_msgs/msg/Transform`: the pose of one frame in another, as the translation and
/// rotation that map the child frame's coordinates into the parent's. [`Default`] is the identity
/// transform.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Transform {
    /// The child frame's origin in the parent frame.
    pub translation: Vector3,
    /// The child frame's orientation in the parent frame.
    pub rotation: Quaternion,
}

impl Message for Transform {
    const TYPE: &'static str = "geometry_msgs/msg/Transform";
    const DEFINITION: &'static str = "Vector3 translation\nQuaternion rotation\n";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<Quaternion>(), Definition::of::<Vector3>()];

    fn write(&self, w: &mut CdrWriter) {
        self.translation.write(w);
        self.rotation.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { translation: Vector3::read(r)?, rotation: Quaternion::read(r)? })
    }
}

/// `geometry_msgs/msg/TransformStamped`: the transform from frame `header.frame_id` (the parent)
/// to `child_frame_id` at a time, as tf2 broadcasts it (in a
/// [`crate::msg::tf2_msgs::TFMessage`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TransformStamped {
    /// When, and the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child frame's pose in the parent frame.
    pub transform: Transform,
}

impl TransformStamped {
    /// The fewest bytes a stamped transform occupies in CDR (empty strings, no padding): stamp 8,
    /// two string lengths 4 each, seven `float64`.
    pub(crate) const MIN_CDR_SIZE: usize = 8 + 4 + 4 + 7 * 8;
}

impl Message for TransformStamped {
    const TYPE: &'static str = "geometry_msgs/msg/TransformStamped";
    const DEFINITION: &'static str =
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<Header>(), Definition::of::<Transform>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_string(&self.child_frame_id);
        self.transform.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            child_frame_id: r.read_string()?,
            transform: Transform::read(r)?,
        })
    }
}
