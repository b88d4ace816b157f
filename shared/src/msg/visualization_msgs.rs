//! `visualization_msgs`: markers, the shapes, lines, text and meshes that Foxglove's 3D panel
//! (and RViz) draw in a scene.

use super::builtin_interfaces::Duration;
use super::geometry_msgs::{Point, Pose, Vector3};
use super::sensor_msgs::CompressedImage;
use super::std_msgs::{ColorRGBA, Header};
use super::{Definition, Message, read_message_sequence, write_message_sequence};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `visualization_msgs/msg/UVCoordinate`: a texture coordinate of one of a
/// [`Marker::TRIANGLE_LIST`]'s vertices.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UVCoordinate {
    /// Horizontal texture coordinate, 0 to 1 across the texture.
    pub u: f32,
    /// Vertical texture coordinate, 0 to 1 across the texture.
    pub v: f32,
}

impl UVCoordinate {
    /// The bytes a texture coordinate occupies in CDR, to bound sequence lengths before
    /// allocating.
    const MIN_CDR_SIZE: usize = 2 * 4;
}

impl Message for UVCoordinate {
    const TYPE: &'static str = "visualization_msgs/msg/UVCoordinate";
    const DEFINITION: &'static str = "float32 u\nfloat32 v\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write_array(&[self.u, self.v]);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [u, v] = r.read_array()?;
        Ok(Self { u, v })
    }
}

/// `visualization_msgs/msg/MeshFile`: a mesh file sent inside the message, for a
/// [`Marker::MESH_RESOURCE`] whose `mesh_resource` is not a URL the viewer can fetch.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MeshFile {
    /// The file's name; its extension (`.dae`, `.stl`, `.obj`, …) tells the viewer its format.
    pub filename: String,
    /// The file's contents.
    pub data: Vec<u8>,
}

impl MeshFile {
    /// The fewest bytes a mesh file occupies in CDR (empty name and data).
    const MIN_CDR_SIZE: usize = 4 + 4;
}

impl Message for MeshFile {
    const TYPE: &'static str = "visualization_msgs/msg/MeshFile";
    const DEFINITION: &'static str = "string filename\nuint8[] data\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write_string(&self.filename);
        w.write_sequence(&self.data);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { filename: r.read_string()?, data: r.read_sequence()? })
    }
}

/// `visualization_msgs/msg/Marker` (ROS 2 Humble): one shape to draw, identified by `ns` and `id`
/// so that a later marker with the same pair replaces or deletes it.
///
/// [`Default`] is an [`Marker::ARROW`] added with the identity pose, zero scale and a transparent
/// colour, shown until deleted; set the fields that matter:
///
/// ```
/// use tandem_shared::msg::geometry_msgs::Vector3;
/// use tandem_shared::msg::std_msgs::ColorRGBA;
/// use tandem_shared::msg::visualization_msgs::Marker;
///
/// let marker = Marker {
///     ns: "obstacles".into(),
///     marker_type: Marker::SPHERE,
///     scale: Vector3 { x: 0.2, y: 0.2, z: 0.2 },
///     color: ColorRGBA::new(1.0, 0.0, 0.0, 1.0),
///     ..Default::default()
/// };
/// assert_eq!(marker.pose.orientation.w, 1.0);
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Marker {
    /// When, and the frame `pose` is in.
    pub header: Header,
    /// Namespace: with `id`, identifies the marker.
    pub ns: String,
    /// Identifies the marker within `ns`.
    pub id: i32,
    /// The shape, one of [`Marker::ARROW`]..[`Marker::TRIANGLE_LIST`]. ROS calls this field
    /// `type`, a Rust keyword; CDR is positional, so the name is not on the wire.
    pub marker_type: i32,
    /// What to do: [`Marker::ADD`] (also [`Marker::MODIFY`]), [`Marker::DELETE`] or
    /// [`Marker::DELETEALL`].
    pub action: i32,
    /// The shape's pose in `header.frame_id`.
    pub pose: Pose,
    /// The shape's size \[m\]; what each component means depends on `marker_type`.
    pub scale: Vector3,
    /// The colour of the whole shape, unless `colors` gives one per point.
    pub color: ColorRGBA,
    /// How long the marker stays shown; zero is until deleted.
    pub lifetime: Duration,
    /// If true, the marker moves with its frame after it is drawn, rather than staying where
    /// the frame was at `header.stamp`.
    pub frame_locked: bool,
    /// The points of a line strip or list, cube, sphere or point list, or triangle list.
    pub points: Vec<Point>,
    /// One colour per point, or empty to use `color`.
    pub colors: Vec<ColorRGBA>,
    /// A texture's URI (e.g. `package://…`) for a [`Marker::TRIANGLE_LIST`], or empty.
    pub texture_resource: String,
    /// The texture itself, used when `texture_resource` is `embedded://…`.
    pub texture: CompressedImage,
    /// One texture coordinate per point, for a textured triangle list.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// The text of a [`Marker::TEXT_VIEW_FACING`].
    pub text: String,
    /// A mesh's URI (`package://…`, `file://…`, `http://…`, or `embedded://…` for
    /// `mesh_file`) for a [`Marker::MESH_RESOURCE`].
    pub mesh_resource: String,
    /// The mesh itself, for an `embedded://` `mesh_resource`.
    pub mesh_file: MeshFile,
    /// If true, the mesh is drawn with its own materials rather than `color`.
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// `marker_type`: an arrow along the pose's x axis, or from `points[0]` to `points[1]`.
    pub const ARROW: i32 = 0;
    /// `marker_type`: a box.
    pub const CUBE: i32 = 1;
    /// `marker_type`: a sphere (an ellipsoid if `scale` differs per axis).
    pub const SPHERE: i32 = 2;
    /// `marker_type`: a cylinder along the pose's z axis.
    pub const CYLINDER: i32 = 3;
    /// `marker_type`: a line through `points` in order; `scale.x` is its width.
    pub const LINE_STRIP: i32 = 4;
    /// `marker_type`: a line segment between each pair of `points`.
    pub const LINE_LIST: i32 = 5;
    /// `marker_type`: a cube at each of `points`.
    pub const CUBE_LIST: i32 = 6;
    /// `marker_type`: a sphere at each of `points`.
    pub const SPHERE_LIST: i32 = 7;
    /// `marker_type`: a square dot at each of `points`.
    pub const POINTS: i32 = 8;
    /// `marker_type`: `text`, always facing the viewer; `scale.z` is the height of a letter.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// `marker_type`: the mesh at `mesh_resource`.
    pub const MESH_RESOURCE: i32 = 10;
    /// `marker_type`: a triangle between each three `points`.
    pub const TRIANGLE_LIST: i32 = 11;
    /// `action`: add the marker, or replace the one with the same `ns` and `id`.
    pub const ADD: i32 = 0;
    /// `action`: the same as [`Marker::ADD`].
    pub const MODIFY: i32 = 0;
    /// `action`: delete the marker with this `ns` and `id`.
    pub const DELETE: i32 = 2;
    /// `action`: delete every marker.
    pub const DELETEALL: i32 = 3;

    /// The fewest bytes a marker occupies in CDR (empty strings and sequences, no padding):
    /// header 8 + 4, `ns` 4, `id`, `type`, `action` 3 × 4, pose 7 × 8, scale 3 × 8, colour 4 × 4,
    /// lifetime 8, `frame_locked` 1, `points` and `colors` counts 2 × 4, `texture_resource` 4,
    /// texture 8 + 4 + 4 + 4, `uv_coordinates` count 4, `text` and `mesh_resource` 2 × 4, mesh
    /// file 4 + 4, `mesh_use_embedded_materials` 1.
    const MIN_CDR_SIZE: usize = 8
        + 4
        + 4
        + 3 * 4
        + 7 * 8
        + 3 * 8
        + ColorRGBA::MIN_CDR_SIZE
        + 8
        + 1
        + 2 * 4
        + 4
        + CompressedImage::MIN_CDR_SIZE
        + 4
        + 2 * 4
        + MeshFile::MIN_CDR_SIZE
        + 1;
}

impl Message for Marker {
    const TYPE: &'static str = "visualization_msgs/msg/Marker";
    const DEFINITION: &'static str = "\
int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3
std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked
geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors
string texture_resource
sensor_msgs/CompressedImage texture
UVCoordinate[] uv_coordinates
string text
string mesh_resource
MeshFile mesh_file
bool mesh_use_embedded_materials
";
    const FIELD_TYPES: &'static [Definition] = &[
        Definition::of::<Header>(),
        Definition::of::<Pose>(),
        Definition::of::<Vector3>(),
        Definition::of::<ColorRGBA>(),
        Definition::of::<Duration>(),
        Definition::of::<Point>(),
        Definition::of::<CompressedImage>(),
        Definition::of::<UVCoordinate>(),
        Definition::of::<MeshFile>(),
    ];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_string(&self.ns);
        w.write(self.id);
        w.write(self.marker_type);
        w.write(self.action);
        self.pose.write(w);
        self.scale.write(w);
        self.color.write(w);
        self.lifetime.write(w);
        w.write(self.frame_locked);
        write_message_sequence(w, &self.points);
        write_message_sequence(w, &self.colors);
        w.write_string(&self.texture_resource);
        self.texture.write(w);
        write_message_sequence(w, &self.uv_coordinates);
        w.write_string(&self.text);
        w.write_string(&self.mesh_resource);
        self.mesh_file.write(w);
        w.write(self.mesh_use_embedded_materials);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            ns: r.read_string()?,
            id: r.read()?,
            marker_type: r.read()?,
            action: r.read()?,
            pose: Pose::read(r)?,
            scale: Vector3::read(r)?,
            color: ColorRGBA::read(r)?,
            lifetime: Duration::read(r)?,
            frame_locked: r.read()?,
            points: read_message_sequence(r, Point::MIN_CDR_SIZE)?,
            colors: read_message_sequence(r, ColorRGBA::MIN_CDR_SIZE)?,
            texture_resource: r.read_string()?,
            texture: CompressedImage::read(r)?,
            uv_coordinates: read_message_sequence(r, UVCoordinate::MIN_CDR_SIZE)?,
            text: r.read_string()?,
            mesh_resource: r.read_string()?,
            mesh_file: MeshFile::read(r)?,
            mesh_use_embedded_materials: r.read()?,
        })
    }
}

/// `visualization_msgs/msg/MarkerArray`: several markers at once, as Foxglove and RViz expect
/// them on a marker topic.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarkerArray {
    /// The markers, applied in order.
    pub markers: Vec<Marker>,
}

impl Message for MarkerArray {
    const TYPE: &'static str = "visualization_msgs/msg/MarkerArray";
    const DEFINITION: &'static str = "Marker[] markers\n";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Marker>()];

    fn write(&self, w: &mut CdrWriter) {
        write_message_sequence(w, &self.markers);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { markers: read_message_sequence(r, Marker::MIN_CDR_SIZE)? })
    }
}
