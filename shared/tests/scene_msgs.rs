//! The types Foxglove draws a robot scene from: `tf2_msgs/TFMessage`,
//! `visualization_msgs/Marker(Array)` and their parts (`builtin_interfaces/Duration`,
//! `std_msgs/ColorRGBA`, `geometry_msgs/Transform(Stamped)`, `sensor_msgs/CompressedImage`,
//! `visualization_msgs/UVCoordinate`, `visualization_msgs/MeshFile`): what the shared suites
//! (`msg_codec.rs`, `decode_untrusted.rs`, `msg_schema.rs`, the fuzz target) do not check of
//! their samples in `common`: a full marker field for field, golden bytes derived by hand from
//! the CDR rules (see `tandem_shared::cdr`), oversized counts, the marker's default and
//! constants. rosbags decodes and re-encodes the samples in CI.

mod common;

use common::{full_marker, marker_array, tf_message};
use tandem_shared::cdr::{CdrError, CdrReader};
use tandem_shared::msg::Message;
use tandem_shared::msg::builtin_interfaces::{Duration, Time};
use tandem_shared::msg::geometry_msgs::{
    Point, Pose, Quaternion, Transform, TransformStamped, Vector3,
};
use tandem_shared::msg::sensor_msgs::CompressedImage;
use tandem_shared::msg::std_msgs::{ColorRGBA, Header};
use tandem_shared::msg::tf2_msgs::TFMessage;
use tandem_shared::msg::visualization_msgs::{Marker, MarkerArray, MeshFile};

#[test]
fn a_full_marker_and_a_tf_message_come_back_field_for_field() {
    let marker = full_marker();
    let back = Marker::from_cdr(&marker.to_cdr()).unwrap();
    assert_eq!(back.points, marker.points);
    assert_eq!(back.colors, marker.colors);
    assert_eq!(back.text, "Schritt ü");
    assert_eq!(back.texture.data.len(), 11);
    assert_eq!(back.mesh_file.data, b"solid foot\nendsolid");
    assert_eq!(back.uv_coordinates, marker.uv_coordinates);
    assert_eq!((back.marker_type, back.lifetime.nanosec), (Marker::LINE_STRIP, 500_000_000));
    assert_eq!(back, marker);

    let array = marker_array();
    assert_eq!(MarkerArray::from_cdr(&array.to_cdr()), Ok(array));

    let tf = tf_message();
    let back = TFMessage::from_cdr(&tf.to_cdr()).unwrap();
    assert_eq!(back.transforms.len(), 2);
    assert_eq!(back.transforms[1].child_frame_id, "imu_link");
    assert_eq!(back.transforms[1].transform.translation.x, -0.0625);
    assert_eq!(back, tf);
}

#[test]
fn oversized_counts_are_rejected_before_allocating() {
    // A TFMessage's body starts with the transform count; each transform takes at least 72
    // bytes (stamp 8, two string lengths 4 + 4, seven float64).
    let mut bytes = tf_message().to_cdr();
    bytes[4..8].copy_from_slice(&(u32::MAX / 72).to_le_bytes());
    assert!(matches!(
        TFMessage::from_cdr(&bytes),
        Err(CdrError::LengthTooLarge { offset: 4, length, .. }) if length == u32::MAX / 72
    ));
    // A marker array's count, against the fewest bytes a marker can take (186).
    let mut bytes = marker_array().to_cdr();
    let available = bytes.len() - 8;
    let count = (available / 186 + 1) as u32;
    bytes[4..8].copy_from_slice(&count.to_le_bytes());
    assert_eq!(
        MarkerArray::from_cdr(&bytes),
        Err(CdrError::LengthTooLarge {
            offset: 4,
            length: count,
            needed: u64::from(count) * 186,
            available
        })
    );
}

/// Encodes to `expected` and decodes back, with nothing left over.
fn check_golden<M: Message + PartialEq + std::fmt::Debug>(message: &M, expected: &[u8]) {
    assert_eq!(message.to_cdr(), expected, "{}", M::TYPE);
    let mut reader = CdrReader::new(expected).unwrap();
    assert_eq!(M::read(&mut reader).as_ref(), Ok(message), "{}", M::TYPE);
    assert_eq!(reader.remaining(), 0, "{}", M::TYPE);
}

// Offsets in the comments below are body offsets, counted from the byte after the 4-byte
// encapsulation header, which is where CDR measures alignment from.

#[test]
fn golden_duration() {
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00, // CDR_LE
        0xfe, 0xff, 0xff, 0xff, // 0: sec = -2 (int32, two's complement; 0 is 4-aligned)
        0x80, 0x17, 0xb4, 0x2c, // 4: nanosec = 750_000_000 = 0x2cb41780 (4 is 4-aligned)
    ];
    check_golden(&Duration { sec: -2, nanosec: 750_000_000 }, &expected);
}

#[test]
fn golden_color() {
    // Four float32, each 4-aligned and each 4 bytes, so no padding anywhere.
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00, // CDR_LE
        0x00, 0x00, 0x80, 0x3f, // 0: r = 1.0 = 0x3f800000
        0x00, 0x00, 0x00, 0x3f, // 4: g = 0.5 = 0x3f000000
        0x00, 0x00, 0x00, 0x00, // 8: b = 0.0
        0x00, 0x00, 0x80, 0x3e, // 12: a = 0.25 = 0x3e800000
    ];
    const COLOR: ColorRGBA = ColorRGBA::new(1.0, 0.5, 0.0, 0.25); // `new` is const
    check_golden(&COLOR, &expected);
}

#[test]
fn golden_transform_stamped_aligns_the_doubles_after_the_strings() {
    #[rustfmt::skip]
    let expected = [
        &[
            0x00, 0x01, 0x00, 0x00, // CDR_LE
            0x01, 0x00, 0x00, 0x00, // 0: header.stamp.sec = 1
            0x02, 0x00, 0x00, 0x00, // 4: header.stamp.nanosec = 2
            0x05, 0x00, 0x00, 0x00, // 8: header.frame_id length 5 = "odom" + NUL
            b'o', b'd', b'o', b'm', 0x00, // 12..17: "odom\0"
            0x00, 0x00, 0x00,       // 17: padding to 20, the next multiple of 4, for the length
            0x04, 0x00, 0x00, 0x00, // 20: child_frame_id length 4 = "imu" + NUL
            b'i', b'm', b'u', 0x00, // 24..28: "imu\0"
            0x00, 0x00, 0x00, 0x00, // 28: padding to 32, the next multiple of 8, for a float64
        ][..],
        &[0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0x3f], // 32: translation.x = 1.0
        &[0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xc0], // 40: translation.y = -2.0
        &[0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xe0, 0x3f], // 48: translation.z = 0.5
        &[0x00; 8],                                        // 56: rotation.x = 0.0
        &[0x00; 8],                                        // 64: rotation.y = 0.0
        &[0x00; 8],                                        // 72: rotation.z = 0.0
        &[0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0x3f], // 80: rotation.w = 1.0, ends at 88
    ]
    .concat();
    let message = TransformStamped {
        header: Header::new(Time { sec: 1, nanosec: 2 }, "odom"),
        child_frame_id: "imu".into(),
        transform: Transform {
            translation: Vector3 { x: 1.0, y: -2.0, z: 0.5 },
            rotation: Quaternion::IDENTITY,
        },
    };
    check_golden(&message, &expected);
}

#[test]
fn marker_default_is_the_identity_pose_and_nothing_else() {
    let marker = Marker::default();
    assert_eq!(marker.pose, Pose { position: Point::default(), orientation: Quaternion::IDENTITY });
    assert_eq!(marker.pose.orientation.w, 1.0);
    let expected = Marker {
        header: Header::new(Time::default(), ""),
        ns: String::new(),
        id: 0,
        marker_type: Marker::ARROW,
        action: Marker::ADD,
        pose: Pose::default(),
        scale: Vector3 { x: 0.0, y: 0.0, z: 0.0 },
        color: ColorRGBA::new(0.0, 0.0, 0.0, 0.0),
        lifetime: Duration { sec: 0, nanosec: 0 },
        frame_locked: false,
        points: Vec::new(),
        colors: Vec::new(),
        texture_resource: String::new(),
        texture: CompressedImage::default(),
        uv_coordinates: Vec::new(),
        text: String::new(),
        mesh_resource: String::new(),
        mesh_file: MeshFile::default(),
        mesh_use_embedded_materials: false,
    };
    assert_eq!(marker, expected);
    assert_eq!(Transform::default().rotation, Quaternion::IDENTITY);
}

/// The Rust constants are the ones the `.msg` text declares, in its order.
#[test]
fn marker_constants_match_the_definition() {
    let rust = [
        ("ARROW", Marker::ARROW),
        ("CUBE", Marker::CUBE),
        ("SPHERE", Marker::SPHERE),
        ("CYLINDER", Marker::CYLINDER),
        ("LINE_STRIP", Marker::LINE_STRIP),
        ("LINE_LIST", Marker::LINE_LIST),
        ("CUBE_LIST", Marker::CUBE_LIST),
        ("SPHERE_LIST", Marker::SPHERE_LIST),
        ("POINTS", Marker::POINTS),
        ("TEXT_VIEW_FACING", Marker::TEXT_VIEW_FACING),
        ("MESH_RESOURCE", Marker::MESH_RESOURCE),
        ("TRIANGLE_LIST", Marker::TRIANGLE_LIST),
        ("ADD", Marker::ADD),
        ("MODIFY", Marker::MODIFY),
        ("DELETE", Marker::DELETE),
        ("DELETEALL", Marker::DELETEALL),
    ];
    let declared: Vec<(&str, i32)> = Marker::DEFINITION
        .lines()
        .filter_map(|line| line.strip_prefix("int32 ")?.split_once('='))
        .map(|(name, value)| (name, value.parse().unwrap()))
        .collect();
    assert_eq!(declared, rust.to_vec());
}
