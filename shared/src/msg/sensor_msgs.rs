//! `sensor_msgs`: joint states, IMU readings, point clouds and compressed images.

use super::geometry_msgs::{Quaternion, Vector3};
use super::std_msgs::Header;
use super::{Definition, Message};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `sensor_msgs/msg/JointState`: named joints' positions, velocities and efforts. Each array is
/// either empty (not measured) or as long as `name`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JointState {
    /// When measured; the frame is unused.
    pub header: Header,
    /// Joint names; tandem uses [`crate::robot::JOINT_NAMES`] in that order.
    pub name: Vec<String>,
    /// Positions \[rad\].
    pub position: Vec<f64>,
    /// Velocities [rad/s].
    pub velocity: Vec<f64>,
    /// Efforts (joint torques) [N m].
    pub effort: Vec<f64>,
}

impl Message for JointState {
    const TYPE: &'static str = "sensor_msgs/msg/JointState";
    const DEFINITION: &'static str = "std_msgs/Header header\nstring[] name\nfloat64[] position\n\
                                      float64[] velocity\nfloat64[] effort\n";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Header>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_string_sequence(&self.name);
        w.write_sequence(&self.position);
        w.write_sequence(&self.velocity);
        w.write_sequence(&self.effort);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            name: r.read_string_sequence()?,
            position: r.read_sequence()?,
            velocity: r.read_sequence()?,
            effort: r.read_sequence()?,
        })
    }
}

/// `sensor_msgs/msg/Imu`: orientation, angular velocity and linear acceleration, each with a
/// row-major 3×3 covariance. By ROS convention a covariance of all zeros means "unknown", and
/// element 0 set to −1 means the quantity is not provided.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Imu {
    /// When measured, and the IMU's frame.
    pub header: Header,
    /// Orientation of the IMU frame in a fixed frame.
    pub orientation: Quaternion,
    /// Covariance about x, y, z \[rad²\].
    pub orientation_covariance: [f64; 9],
    /// Angular velocity in the IMU frame [rad/s].
    pub angular_velocity: Vector3,
    /// Covariance [(rad/s)²].
    pub angular_velocity_covariance: [f64; 9],
    /// Linear acceleration in the IMU frame, gravity included [m/s²].
    pub linear_acceleration: Vector3,
    /// Covariance [(m/s²)²].
    pub linear_acceleration_covariance: [f64; 9],
}

impl Message for Imu {
    const TYPE: &'static str = "sensor_msgs/msg/Imu";
    const DEFINITION: &'static str = "std_msgs/Header header\n\
                                      geometry_msgs/Quaternion orientation\n\
                                      float64[9] orientation_covariance\n\
                                      geometry_msgs/Vector3 angular_velocity\n\
                                      float64[9] angular_velocity_covariance\n\
                                      geometry_msgs/Vector3 linear_acceleration\n\
                                      float64[9] linear_acceleration_covariance\n";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<Header>(), Definition::of::<Quaternion>(), Definition::of::<Vector3>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.orientation.write(w);
        w.write_array(&self.orientation_covariance);
        self.angular_velocity.write(w);
        w.write_array(&self.angular_velocity_covariance);
        self.linear_acceleration.write(w);
        w.write_array(&self.linear_acceleration_covariance);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            orientation: Quaternion::read(r)?,
            orientation_covariance: r.read_array()?,
            angular_velocity: Vector3::read(r)?,
            angular_velocity_covariance: r.read_array()?,
            linear_acceleration: Vector3::read(r)?,
            linear_acceleration_covariance: r.read_array()?,
        })
    }
}

/// `sensor_msgs/msg/PointField`: one named field of the points in a [`PointCloud2`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PointField {
    /// Field name; `x`, `y`, `z`, `intensity`, `rgb` are common.
    pub name: String,
    /// Byte offset of the field within a point.
    pub offset: u32,
    /// Element type, one of [`PointField::INT8`]..[`PointField::FLOAT64`].
    pub datatype: u8,
    /// Number of elements in the field.
    pub count: u32,
}

impl PointField {
    /// `int8` elements.
    pub const INT8: u8 = 1;
    /// `uint8` elements.
    pub const UINT8: u8 = 2;
    /// `int16` elements.
    pub const INT16: u8 = 3;
    /// `uint16` elements.
    pub const UINT16: u8 = 4;
    /// `int32` elements.
    pub const INT32: u8 = 5;
    /// `uint32` elements.
    pub const UINT32: u8 = 6;
    /// `float32` elements.
    pub const FLOAT32: u8 = 7;
    /// `float64` elements.
    pub const FLOAT64: u8 = 8;

    /// The fewest bytes a field occupies in CDR (empty name, no padding), to bound sequence
    /// lengths before allocating.
    const MIN_CDR_SIZE: usize = 4 + 4 + 1 + 4;
}

impl Message for PointField {
    const TYPE: &'static str = "sensor_msgs/msg/PointField";
    const DEFINITION: &'static str = "uint8 INT8 = 1\nuint8 UINT8 = 2\nuint8 INT16 = 3\n\
                                      uint8 UINT16 = 4\nuint8 INT32 = 5\nuint8 UINT32 = 6\n\
                                      uint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\n\
                                      string name\nuint32 offset\nuint8 datatype\nuint32 count\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write_string(&self.name);
        w.write(self.offset);
        w.write(self.datatype);
        w.write(self.count);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            name: r.read_string()?,
            offset: r.read()?,
            datatype: r.read()?,
            count: r.read()?,
        })
    }
}

/// `sensor_msgs/msg/PointCloud2`: points as rows of fixed-layout records in a byte buffer.
/// [`PointCloud2::from_xyz`] and [`PointCloud2::xyz`] handle the common case of `float32`
/// `x`, `y`, `z` fields.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud2 {
    /// When measured, and the points' frame.
    pub header: Header,
    /// Number of rows; 1 for an unordered cloud.
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The layout of one point.
    pub fields: Vec<PointField>,
    /// Byte order of `data`.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The points, `row_step × height` bytes.
    pub data: Vec<u8>,
    /// True if no point is invalid (NaN or infinite).
    pub is_dense: bool,
}

/// Why a [`PointCloud2`]'s `x`, `y`, `z` cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PointCloudError {
    /// No field has this name.
    #[error("point cloud has no field {name:?}")]
    MissingField {
        /// `x`, `y` or `z`.
        name: &'static str,
    },
    /// The field is not a single `float32`.
    #[error(
        "point cloud field {name:?} has datatype {datatype} and count {count}, expected one float32"
    )]
    NotFloat32 {
        /// `x`, `y` or `z`.
        name: &'static str,
        /// Its datatype.
        datatype: u8,
        /// Its element count.
        count: u32,
    },
    /// The field does not fit in `point_step`.
    #[error(
        "point cloud field {name:?} at offset {offset} does not fit in point_step {point_step}"
    )]
    FieldOutsidePoint {
        /// `x`, `y` or `z`.
        name: &'static str,
        /// Its offset.
        offset: u32,
        /// The cloud's point step.
        point_step: u32,
    },
    /// A row's points do not fit in `row_step`.
    #[error(
        "point cloud rows of {width} points of {point_step} bytes do not fit in row_step {row_step}"
    )]
    RowTooShort {
        /// Points per row.
        width: u32,
        /// Bytes per point.
        point_step: u32,
        /// Bytes per row.
        row_step: u32,
    },
    /// `data` is shorter than `row_step × height`.
    #[error("point cloud data has {len} bytes, its rows need {needed}")]
    DataTooShort {
        /// Bytes needed.
        needed: u64,
        /// Bytes present.
        len: usize,
    },
}

impl PointCloud2 {
    const XYZ: [&'static str; 3] = ["x", "y", "z"];

    /// An unordered cloud (height 1) of `float32` `x`, `y`, `z` points, 12 bytes each,
    /// little-endian; `is_dense` is true when every coordinate is finite.
    ///
    /// # Panics
    ///
    /// If the cloud would exceed `u32::MAX` bytes, which PointCloud2 cannot describe.
    pub fn from_xyz(header: Header, points: &[[f32; 3]]) -> Self {
        const POINT_STEP: u32 = 12;
        let width = u32::try_from(points.len()).ok();
        let Some((width, row_step)) =
            width.and_then(|width| Some((width, width.checked_mul(POINT_STEP)?)))
        else {
            panic!("{} points exceed PointCloud2's u32 row size", points.len());
        };
        let mut data = Vec::with_capacity(points.len() * 12);
        for point in points {
            for coordinate in point {
                data.extend_from_slice(&coordinate.to_le_bytes());
            }
        }
        let fields = Self::XYZ
            .iter()
            .zip(0u32..)
            .map(|(name, i)| PointField {
                name: (*name).to_owned(),
                offset: 4 * i,
                datatype: PointField::FLOAT32,
                count: 1,
            })
            .collect();
        Self {
            header,
            height: 1,
            width,
            fields,
            is_bigendian: false,
            point_step: POINT_STEP,
            row_step,
            data,
            is_dense: points.iter().flatten().all(|c| c.is_finite()),
        }
    }

    /// The points' `x`, `y`, `z`, row by row, whatever the layout (any offsets, other fields,
    /// padding, either byte order), provided the three fields are single `float32`s. The layout
    /// is checked here, so that iterating cannot fail.
    pub fn xyz(&self) -> Result<XyzPoints<'_>, PointCloudError> {
        let mut offsets = [0usize; 3];
        for (slot, name) in offsets.iter_mut().zip(Self::XYZ) {
            let field = self
                .fields
                .iter()
                .find(|field| field.name == name)
                .ok_or(PointCloudError::MissingField { name })?;
            if field.datatype != PointField::FLOAT32 || field.count != 1 {
                return Err(PointCloudError::NotFloat32 {
                    name,
                    datatype: field.datatype,
                    count: field.count,
                });
            }
            if u64::from(field.offset) + 4 > u64::from(self.point_step) {
                return Err(PointCloudError::FieldOutsidePoint {
                    name,
                    offset: field.offset,
                    point_step: self.point_step,
                });
            }
            *slot = field.offset as usize;
        }
        if u64::from(self.width) * u64::from(self.point_step) > u64::from(self.row_step) {
            return Err(PointCloudError::RowTooShort {
                width: self.width,
                point_step: self.point_step,
                row_step: self.row_step,
            });
        }
        let needed = u64::from(self.row_step) * u64::from(self.height);
        if needed > self.data.len() as u64 {
            return Err(PointCloudError::DataTooShort { needed, len: self.data.len() });
        }
        Ok(XyzPoints {
            cloud: self,
            offsets,
            next: 0,
            // Bounded by data.len() / point_step unless the cloud has zero-width rows.
            len: self.width as usize * self.height as usize,
        })
    }
}

/// Iterator over a [`PointCloud2`]'s `x`, `y`, `z`, from [`PointCloud2::xyz`].
#[derive(Debug, Clone)]
pub struct XyzPoints<'a> {
    cloud: &'a PointCloud2,
    offsets: [usize; 3],
    next: usize,
    len: usize,
}

impl Iterator for XyzPoints<'_> {
    type Item = [f32; 3];

    fn next(&mut self) -> Option<[f32; 3]> {
        if self.next >= self.len {
            return None;
        }
        let cloud = self.cloud;
        let width = cloud.width as usize;
        let start = (self.next / width) * cloud.row_step as usize
            + (self.next % width) * cloud.point_step as usize;
        self.next += 1;
        let mut point = [0.0; 3];
        for (coordinate, offset) in point.iter_mut().zip(self.offsets) {
            // In bounds: `xyz` checked offset + 4 <= point_step, width × point_step <= row_step
            // and row_step × height <= data.len().
            let bytes: [u8; 4] =
                cloud.data.get(start + offset..start + offset + 4)?.try_into().ok()?;
            *coordinate = if cloud.is_bigendian {
                f32::from_be_bytes(bytes)
            } else {
                f32::from_le_bytes(bytes)
            };
        }
        Some(point)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.len - self.next;
        (left, Some(left))
    }
}

impl ExactSizeIterator for XyzPoints<'_> {}

impl Message for PointCloud2 {
    const TYPE: &'static str = "sensor_msgs/msg/PointCloud2";
    const DEFINITION: &'static str = "std_msgs/Header header\nuint32 height\nuint32 width\n\
                                      PointField[] fields\nbool is_bigendian\n\
                                      uint32 point_step\nuint32 row_step\nuint8[] data\n\
                                      bool is_dense\n";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<Header>(), Definition::of::<PointField>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write(self.height);
        w.write(self.width);
        w.write_len(self.fields.len());
        for field in &self.fields {
            field.write(w);
        }
        w.write(self.is_bigendian);
        w.write(self.point_step);
        w.write(self.row_step);
        w.write_sequence(&self.data);
        w.write(self.is_dense);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let height = r.read()?;
        let width = r.read()?;
        let count = r.read_len(PointField::MIN_CDR_SIZE)?;
        let mut fields = Vec::with_capacity(count);
        for _ in 0..count {
            fields.push(PointField::read(r)?);
        }
        Ok(Self {
            header,
            height,
            width,
            fields,
            is_bigendian: r.read()?,
            point_step: r.read()?,
            row_step: r.read()?,
            data: r.read_sequence()?,
            is_dense: r.read()?,
        })
    }
}

/// `sensor_msgs/msg/CompressedImage`: an image in a compressed format (e.g. a camera frame, or a
/// [`crate::msg::visualization_msgs::Marker`]'s texture).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CompressedImage {
    /// When captured, and the camera's optical frame.
    pub header: Header,
    /// The encoding of `data`: `"jpeg"` or `"png"` (image_transport writes e.g.
    /// `"rgb8; jpeg compressed bgr8"`).
    pub format: String,
    /// The compressed image.
    pub data: Vec<u8>,
}

impl CompressedImage {
    /// The fewest bytes a compressed image occupies in CDR (empty strings and data, no padding).
    pub(crate) const MIN_CDR_SIZE: usize = 8 + 4 + 4 + 4;
}

impl Message for CompressedImage {
    const TYPE: &'static str = "sensor_msgs/msg/CompressedImage";
    const DEFINITION: &'static str = "std_msgs/Header header\nstring format\nuint8[] data\n";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Header>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_string(&self.format);
        w.write_sequence(&self.data);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { header: Header::read(r)?, format: r.read_string()?, data: r.read_sequence()? })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xyz_reads_back_what_from_xyz_wrote() {
        let points = [[1.0, 2.0, 3.0], [-4.5, 0.0, f32::NAN]];
        let cloud = PointCloud2::from_xyz(Header::default(), &points);
        assert_eq!((cloud.width, cloud.height, cloud.row_step, cloud.data.len()), (2, 1, 24, 24));
        assert!(!cloud.is_dense);
        let back: Vec<_> = cloud.xyz().unwrap().collect();
        assert_eq!(back.len(), 2);
        assert_eq!(back[0], points[0]);
        assert_eq!(back[1][..2], points[1][..2]);
        assert!(back[1][2].is_nan());
    }

    #[test]
    fn xyz_follows_offsets_padding_rows_and_byte_order() {
        // 2 × 2 organized cloud, big-endian, point = [pad u32, z, y, x], rows padded by 4 bytes.
        let fields = [("z", 4), ("y", 8), ("x", 12)]
            .map(|(name, offset)| PointField {
                name: name.into(),
                offset,
                datatype: PointField::FLOAT32,
                count: 1,
            })
            .to_vec();
        let mut data = Vec::new();
        for row in 0..2 {
            for col in 0..2 {
                let v = (10 * row + col) as f32;
                data.extend_from_slice(&[0; 4]);
                for c in [v + 0.3, v + 0.2, v + 0.1] {
                    data.extend_from_slice(&c.to_be_bytes());
                }
            }
            data.extend_from_slice(&[0xee; 4]);
        }
        let cloud = PointCloud2 {
            height: 2,
            width: 2,
            fields,
            is_bigendian: true,
            point_step: 16,
            row_step: 36,
            data,
            ..PointCloud2::default()
        };
        let xs: Vec<_> = cloud.xyz().unwrap().collect();
        assert_eq!(xs, [[0.1, 0.2, 0.3], [1.1, 1.2, 1.3], [10.1, 10.2, 10.3], [11.1, 11.2, 11.3]]);
    }

    #[test]
    fn xyz_rejects_bad_layouts() {
        let good = PointCloud2::from_xyz(Header::default(), &[[1.0, 2.0, 3.0]]);
        let mut cloud = good.clone();
        cloud.fields.remove(1);
        assert_eq!(cloud.xyz().err(), Some(PointCloudError::MissingField { name: "y" }));
        let mut cloud = good.clone();
        cloud.fields[2].datatype = PointField::FLOAT64;
        assert!(matches!(cloud.xyz(), Err(PointCloudError::NotFloat32 { name: "z", .. })));
        let mut cloud = good.clone();
        cloud.fields[2].offset = 9;
        assert!(matches!(cloud.xyz(), Err(PointCloudError::FieldOutsidePoint { name: "z", .. })));
        let mut cloud = good.clone();
        cloud.row_step = 11;
        assert!(matches!(cloud.xyz(), Err(PointCloudError::RowTooShort { .. })));
        let mut cloud = good.clone();
        cloud.height = u32::MAX;
        assert!(matches!(cloud.xyz(), Err(PointCloudError::DataTooShort { .. })));
        let mut cloud = good;
        cloud.data.pop();
        assert_eq!(cloud.xyz().err(), Some(PointCloudError::DataTooShort { needed: 12, len: 11 }));
    }
}
