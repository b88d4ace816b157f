//! Golden bytes, derived by hand from the CDR rules (see `tandem_shared::cdr`): the 4-byte
//! `CDR_LE` header, then each primitive little-endian and aligned to its size counted from the
//! byte after the header; strings as u32 length (NUL included), bytes, NUL; sequences as u32
//! count, then elements; fixed arrays as elements only. Offsets in comments are body offsets
//! (after the header). Each message must encode to exactly these bytes and decode back.

use tandem_shared::msg::Message;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{Quaternion, Vector3};
use tandem_shared::msg::sensor_msgs::{Imu, JointState};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs::{FootContacts, Heartbeat};

const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

// IEEE 754 doubles, little-endian.
const F64_0: [u8; 8] = [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00];
const F64_0_25: [u8; 8] = [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xd0, 0x3f]; // 0x3fd0…
const F64_0_5: [u8; 8] = [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xe0, 0x3f]; // 0x3fe0…
const F64_MINUS_0_5: [u8; 8] = [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xe0, 0xbf];
const F64_1: [u8; 8] = [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0x3f]; // 0x3ff0…
const F64_MINUS_1: [u8; 8] = [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0xbf];
const F64_2: [u8; 8] = [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x40]; // 0x4000…
const F64_MINUS_2: [u8; 8] = [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xc0];
const F64_10: [u8; 8] = [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x24, 0x40]; // 0x4024…
const F64_20: [u8; 8] = [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x34, 0x40]; // 0x4034…
const F64_30: [u8; 8] = [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x3e, 0x40]; // 0x403e…

/// Encodes to `expected` and decodes back, with nothing left over.
fn check_golden<M: Message + PartialEq + std::fmt::Debug>(message: &M, expected: &[u8]) {
    assert_eq!(message.to_cdr(), expected, "{}", M::TYPE);
    let mut reader = tandem_shared::cdr::CdrReader::new(expected).unwrap();
    assert_eq!(M::read(&mut reader).as_ref(), Ok(message), "{}", M::TYPE);
    assert_eq!(reader.remaining(), 0, "{}", M::TYPE);
}

#[test]
fn time() {
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00, // CDR_LE
        0xfe, 0xff, 0xff, 0xff, // 0: sec = -2 (int32, two's complement)
        0x00, 0x65, 0xcd, 0x1d, // 4: nanosec = 500_000_000 = 0x1dcd6500
    ];
    check_golden(&Time { sec: -2, nanosec: 500_000_000 }, &expected);
}

#[test]
fn header_with_frame_id() {
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00, // CDR_LE
        0x01, 0x00, 0x00, 0x00, // 0: stamp.sec = 1
        0x02, 0x00, 0x00, 0x00, // 4: stamp.nanosec = 2
        0x05, 0x00, 0x00, 0x00, // 8: frame_id length 5 = "base" + NUL
        b'b', b'a', b's', b'e', 0x00, // 12: "base\0"; no padding after the last field
    ];
    check_golden(&Header::new(Time { sec: 1, nanosec: 2 }, "base"), &expected);
}

#[test]
fn vector3() {
    let expected = [
        &CDR_LE[..],
        &F64_1,       // 0: x = 1.0 (offset 0 is 8-aligned)
        &F64_MINUS_2, // 8: y = -2.0
        &F64_0_5,     // 16: z = 0.5
    ]
    .concat();
    check_golden(&Vector3 { x: 1.0, y: -2.0, z: 0.5 }, &expected);
}

#[test]
fn joint_state_with_two_joints() {
    #[rustfmt::skip]
    let expected = [
        &CDR_LE[..],
        &[
            0x07, 0x00, 0x00, 0x00, // 0: header.stamp.sec = 7
            0x08, 0x00, 0x00, 0x00, // 4: header.stamp.nanosec = 8
            0x05, 0x00, 0x00, 0x00, // 8: frame_id length 5
            b'b', b'a', b's', b'e', 0x00, // 12: "base\0", ends at 17
            0x00, 0x00, 0x00,       // 17: padding to 20 for the u32 count
            0x02, 0x00, 0x00, 0x00, // 20: name count 2
            0x0d, 0x00, 0x00, 0x00, // 24: name[0] length 13 = 12 + NUL
        ],
        b"FL_hip_joint\0",          // 28..41
        &[
            0x00, 0x00, 0x00,       // 41: padding to 44
            0x0f, 0x00, 0x00, 0x00, // 44: name[1] length 15 = 14 + NUL
        ],
        b"FL_thigh_joint\0",        // 48..63
        &[
            0x00,                   // 63: padding to 64
            0x02, 0x00, 0x00, 0x00, // 64: position count 2, ends at 68
            0x00, 0x00, 0x00, 0x00, // 68: padding to 72 for the doubles
        ],
        &F64_0_5,                   // 72: position[0]
        &F64_MINUS_1,               // 80: position[1]
        &[0x02, 0x00, 0x00, 0x00],  // 88: velocity count 2, ends at 92
        &[0x00, 0x00, 0x00, 0x00],  // 92: padding to 96
        &F64_2,                     // 96: velocity[0]
        &F64_0_25,                  // 104: velocity[1]
        &[0x00, 0x00, 0x00, 0x00],  // 112: effort count 0; an empty sequence adds no padding
    ]
    .concat();
    let message = JointState {
        header: Header::new(Time { sec: 7, nanosec: 8 }, "base"),
        name: vec!["FL_hip_joint".into(), "FL_thigh_joint".into()],
        position: vec![0.5, -1.0],
        velocity: vec![2.0, 0.25],
        effort: vec![],
    };
    check_golden(&message, &expected);
}

#[test]
fn imu_aligns_the_quaternion_after_the_header_string() {
    let mut orientation_covariance = [0.0; 9];
    orientation_covariance[0] = -1.0; // ROS: "orientation not provided"
    let mut linear_acceleration_covariance = [0.0; 9];
    linear_acceleration_covariance[0] = 0.25;
    linear_acceleration_covariance[4] = 0.25;
    linear_acceleration_covariance[8] = 0.5;
    let message = Imu {
        header: Header::new(Time { sec: 0, nanosec: 0 }, "imu_link"),
        orientation: Quaternion::IDENTITY,
        orientation_covariance,
        angular_velocity: Vector3 { x: 0.5, y: -0.5, z: 0.25 },
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: Vector3 { x: 0.0, y: 0.0, z: 10.0 },
        linear_acceleration_covariance,
    };
    #[rustfmt::skip]
    let expected = [
        &CDR_LE[..],
        &[
            0x00, 0x00, 0x00, 0x00, // 0: header.stamp.sec = 0
            0x00, 0x00, 0x00, 0x00, // 4: header.stamp.nanosec = 0
            0x09, 0x00, 0x00, 0x00, // 8: frame_id length 9 = "imu_link" + NUL
        ],
        b"imu_link\0",              // 12..21
        &[0x00, 0x00, 0x00],        // 21: padding to 24, the next multiple of 8
        &F64_0, &F64_0, &F64_0,     // 24: orientation x, y, z
        &F64_1,                     // 48: orientation w
        &F64_MINUS_1,               // 56: orientation_covariance[0]
        &F64_0, &F64_0, &F64_0, &F64_0, &F64_0, &F64_0, &F64_0, &F64_0, // 64..128: [1..9]
        &F64_0_5, &F64_MINUS_0_5, &F64_0_25, // 128: angular_velocity
        &F64_0, &F64_0, &F64_0, &F64_0, &F64_0, &F64_0, &F64_0, &F64_0, &F64_0, // 152..224
        &F64_0, &F64_0, &F64_10,    // 224: linear_acceleration
        &F64_0_25, &F64_0, &F64_0,  // 248: linear_acceleration_covariance row 0
        &F64_0, &F64_0_25, &F64_0,  // 272: row 1
        &F64_0, &F64_0, &F64_0_5,   // 296: row 2, ends at 320
    ]
    .concat();
    assert_eq!(expected.len(), 4 + 320);
    check_golden(&message, &expected);
}

#[test]
fn foot_contacts_pads_the_forces_after_the_bool_array() {
    let message = FootContacts {
        header: Header::new(Time { sec: 5, nanosec: 6 }, ""),
        in_contact: [true, false, true, true],
        force: [
            Vector3 { x: 0.0, y: 0.0, z: 10.0 },
            Vector3 { x: 0.0, y: 0.0, z: 0.0 },
            Vector3 { x: 0.0, y: 0.0, z: 20.0 },
            Vector3 { x: 0.5, y: -0.5, z: 30.0 },
        ],
    };
    #[rustfmt::skip]
    let expected = [
        &CDR_LE[..],
        &[
            0x05, 0x00, 0x00, 0x00, // 0: header.stamp.sec = 5
            0x06, 0x00, 0x00, 0x00, // 4: header.stamp.nanosec = 6
            0x01, 0x00, 0x00, 0x00, // 8: frame_id length 1 (the empty string's NUL)
            0x00,                   // 12: NUL
            0x01, 0x00, 0x01, 0x01, // 13: in_contact = [true, false, true, true], no count
            0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // 17: 7 bytes of padding to 24
        ],
        &F64_0, &F64_0, &F64_10,        // 24: force[FL]
        &F64_0, &F64_0, &F64_0,         // 48: force[FR]
        &F64_0, &F64_0, &F64_20,        // 72: force[RL]
        &F64_0_5, &F64_MINUS_0_5, &F64_30, // 96: force[RR], ends at 120
    ]
    .concat();
    assert_eq!(expected.len(), 4 + 120);
    check_golden(&message, &expected);
}

#[test]
fn heartbeat_aligns_its_sequence_after_the_frame_id() {
    let message = Heartbeat {
        header: Header::new(Time { sec: 7, nanosec: 8 }, "ld"),
        sequence: 0x0102_0304_0506_0708,
        round_trip_s: 0.5,
        session: 0x1112_1314_1516_1718,
    };
    #[rustfmt::skip]
    let expected = [
        &CDR_LE[..],
        &[
            0x07, 0x00, 0x00, 0x00, // 0: header.stamp.sec = 7
            0x08, 0x00, 0x00, 0x00, // 4: header.stamp.nanosec = 8
            0x03, 0x00, 0x00, 0x00, // 8: frame_id length 3 = "ld" + NUL
            b'l', b'd', 0x00,       // 12: "ld\0"
            0x00,                   // 15: 1 byte of padding to 16
            0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01, // 16: sequence (uint64)
        ],
        &F64_0_5, // 24: round_trip_s
        &[0x18, 0x17, 0x16, 0x15, 0x14, 0x13, 0x12, 0x11], // 32: session (uint64), ends at 40
    ]
    .concat();
    assert_eq!(expected.len(), 4 + 40);
    check_golden(&message, &expected);
}
