//! One sample of every message type, shared by the tests and `examples/write_sample_mcap.rs`.
//! Values are chosen to exercise the codec: odd-length strings (so padding follows them), empty
//! and non-empty sequences, negative and non-integer numbers, non-ASCII text.

#![allow(dead_code)]

pub(crate) mod decode_check;

use std::fmt::Debug;
use tandem_shared::msg::Message;
use tandem_shared::msg::builtin_interfaces::{Duration, Time};
use tandem_shared::msg::geometry_msgs::{
    Point, Pose, PoseStamped, PoseWithCovariance, Quaternion, Transform, TransformStamped, Twist,
    TwistStamped, TwistWithCovariance, Vector3, Wrench, WrenchStamped,
};
use tandem_shared::msg::nav_msgs::Odometry;
use tandem_shared::msg::sensor_msgs::{CompressedImage, Imu, JointState, PointCloud2, PointField};
use tandem_shared::msg::std_msgs::{ColorRGBA, Header};
use tandem_shared::msg::tandem_msgs::{
    CbfState, CommandReceived, FollowerStatus, FootContacts, GaitState, Heartbeat, JointCommand,
    Scalars, TickInput,
};
use tandem_shared::msg::tf2_msgs::TFMessage;
use tandem_shared::msg::visualization_msgs::{Marker, MarkerArray, MeshFile, UVCoordinate};
use tandem_shared::robot::JOINT_NAMES;

/// What the tests need of a message type; every type in `tandem_shared::msg` is one.
pub(crate) trait Sample: Message + Clone + Default + PartialEq + Debug {}
impl<M: Message + Clone + Default + PartialEq + Debug> Sample for M {}

/// Something done with each sample, generic over its type.
pub(crate) trait Visitor {
    /// Called once per message type with a topic name for it and a sample value.
    fn visit<M: Sample>(&mut self, topic: &str, sample: M);
}

/// `0.0, 0.1, 0.2, …` offset by `start`, as an array.
fn ramp<const N: usize>(start: f64) -> [f64; N] {
    std::array::from_fn(|i| start + 0.1 * i as f64)
}

pub(crate) fn header(frame_id: &str) -> Header {
    Header::new(Time { sec: 1_754_000_123, nanosec: 456_789_012 }, frame_id)
}

pub(crate) fn vector3(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

pub(crate) fn pose() -> Pose {
    Pose {
        position: Point { x: 1.5, y: -2.25, z: 0.3 },
        orientation: Quaternion { x: 0.0, y: 0.0, z: 0.382_683_432, w: 0.923_879_533 },
    }
}

pub(crate) fn twist() -> Twist {
    Twist { linear: vector3(0.4, -0.1, 0.0), angular: vector3(0.0, 0.0, 0.7) }
}

pub(crate) fn wrench() -> Wrench {
    Wrench { force: vector3(12.0, -3.5, 0.0), torque: vector3(0.0, 0.25, -1.0) }
}

/// How many message types `tandem_shared::msg` defines: [`visit_samples`] visits each once.
pub(crate) const MESSAGE_TYPES: usize = 37;

/// Calls `visitor` with one sample of every message type, each on its own topic.
pub(crate) fn visit_samples(visitor: &mut impl Visitor) {
    visitor.visit("/time", Time { sec: -3, nanosec: 999_999_999 });
    visitor.visit("/header", header("odom"));
    visitor.visit("/vector3", vector3(1.0, -2.0, 1e-300));
    visitor.visit("/point", Point { x: f64::MAX, y: -0.0, z: 3.0 });
    visitor.visit("/quaternion", pose().orientation);
    visitor.visit("/pose", pose());
    visitor.visit("/twist", twist());
    visitor.visit("/wrench", wrench());
    visitor.visit("/wrench_stamped", WrenchStamped { header: header("base"), wrench: wrench() });
    visitor.visit("/twist_stamped", TwistStamped { header: header("base"), twist: twist() });
    visitor.visit("/pose_stamped", PoseStamped { header: header("world"), pose: pose() });
    visitor
        .visit("/pose_with_covariance", PoseWithCovariance { pose: pose(), covariance: ramp(1.0) });
    visitor.visit(
        "/twist_with_covariance",
        TwistWithCovariance { twist: twist(), covariance: ramp(-2.0) },
    );
    visitor.visit(
        "/joint_states",
        JointState {
            header: header(""),
            name: JOINT_NAMES.iter().map(|&name| name.to_owned()).collect(),
            position: ramp::<12>(0.0).to_vec(),
            velocity: ramp::<12>(-1.0).to_vec(),
            effort: Vec::new(),
        },
    );
    visitor.visit(
        "/imu",
        Imu {
            header: header("imu_link"),
            orientation: pose().orientation,
            orientation_covariance: ramp(0.01),
            angular_velocity: vector3(0.01, -0.02, 0.7),
            angular_velocity_covariance: ramp(0.02),
            linear_acceleration: vector3(0.1, 0.0, 9.81),
            linear_acceleration_covariance: ramp(0.03),
        },
    );
    visitor.visit(
        "/point_field",
        PointField {
            name: "intensity".into(),
            offset: 12,
            datatype: PointField::FLOAT32,
            count: 1,
        },
    );
    visitor.visit(
        "/points",
        PointCloud2::from_xyz(header("lidar"), &[[1.0, 2.0, 3.0], [-0.5, 0.25, 8.0], [0.0; 3]]),
    );
    visitor.visit(
        "/odom",
        Odometry {
            header: header("odom"),
            child_frame_id: "base".into(),
            pose: PoseWithCovariance { pose: pose(), covariance: ramp(0.5) },
            twist: TwistWithCovariance { twist: twist(), covariance: ramp(0.25) },
        },
    );
    visitor.visit(
        "/foot_contacts",
        FootContacts {
            header: header("base"),
            in_contact: [true, false, false, true],
            force: [
                vector3(1.0, 2.0, 80.5),
                vector3(0.0, 0.0, 0.0),
                vector3(0.0, 0.0, 0.0),
                vector3(-1.0, 0.5, 75.0),
            ],
        },
    );
    visitor.visit(
        "/joint_command",
        JointCommand {
            header: header(""),
            position: ramp(0.0),
            velocity: ramp(1.0),
            effort: ramp(-1.0),
            kp: [20.0; 12],
            kd: [0.5; 12],
        },
    );
    visitor.visit(
        "/scalars",
        Scalars {
            header: header("größe"),
            name: vec!["admittance/vx".into(), "cbf/h".into(), "ü".into()],
            value: vec![0.125, -3.0, f64::INFINITY],
        },
    );
    visitor.visit(
        "/command_received",
        CommandReceived {
            header: header(""),
            sent_s: 12.5,
            vx: 0.5,
            vy: -0.25,
            yaw_rate: f64::MIN_POSITIVE,
            verdict: CommandReceived::VERDICT_FUTURE,
        },
    );
    visitor.visit(
        "/heartbeat",
        Heartbeat {
            header: header("leader"),
            sequence: u64::MAX - 1,
            round_trip_s: 0.000_25,
            session: u64::MAX,
        },
    );
    visitor.visit(
        "/follower_status",
        FollowerStatus {
            header: header(""),
            mode: FollowerStatus::MODE_LEADER_LOST,
            leader_alive: false,
            link_latency_s: -1.0,
            link_loss: 0.25,
            heartbeats_received: 1,
            heartbeats_missed: 2,
            commands_accepted: 3,
            commands_stale: 4,
            commands_out_of_order: 5,
            commands_rejected: 9,
            messages_malformed: 6,
            ticks: 7,
            ticks_over_budget: 8,
            tick_mean_s: 6.5e-5,
            tick_max_s: 1.1e-3,
            recording_failed: true,
            recording_dropped: 16,
            commands_future: 10,
            heartbeats_future: 11,
            leader_sessions: 12,
            robot_clock_resets: 13,
            sensors_refused: 14,
            clouds_dropped: 15,
            fallbacks: 17,
            mpc_solves: 18,
            mpc_failures: 19,
            mpc_posts_dropped: 20,
            qp_unconverged: 21,
            overloads: 22,
        },
    );
    visitor.visit(
        "/gait_state",
        GaitState {
            header: header("base"),
            period_s: 0.3,
            stance_fraction: 0.5,
            target_height_m: 0.27,
            stability_margin_m: -0.01,
            taps_branch: GaitState::BRANCH_UNSTABLE,
            scheduled_stance: [true, false, false, true],
            contact: [true, true, false, true],
        },
    );
    visitor.visit(
        "/cbf_state",
        CbfState {
            header: header("world"),
            has_obstacle: true,
            stale: false,
            distance_m: 0.35,
            obstacle: vector3(1.2, -0.4, 0.1),
            barrier: -0.05,
            correction_mps2: -1.5,
            points_in_crop: 524,
            points_self_filtered: 9,
        },
    );
    visitor.visit(
        "/tick_input",
        TickInput {
            header: header(""),
            time_s: 12.345_678_901_234,
            joint_position: ramp(-0.3),
            joint_velocity: ramp(1.5),
            joint_torque: ramp(-4.0),
            imu_orientation: Quaternion { x: 0.01, y: -0.02, z: 0.7, w: 0.714 },
            imu_angular_velocity: vector3(0.1, -0.2, 0.3),
            imu_specific_force: vector3(0.2, -0.1, 9.79),
            foot_force: [20.0, 21.0, 0.0, 19.5],
            motor_temperature_c: ramp(31.0),
            leader_command: vector3(0.4, -0.1, 0.25),
            leader_age_s: f64::INFINITY,
        },
    );
    visitor.visit("/duration", Duration { sec: -2, nanosec: 750_000_000 });
    visitor.visit("/color", ColorRGBA::new(1.0, 0.5, 0.0, 0.75));
    visitor.visit("/transform", transform_stamped("odom", "base", 1.5).transform);
    visitor.visit("/transform_stamped", transform_stamped("odom", "base", 1.5));
    visitor.visit("/tf", tf_message());
    visitor.visit("/compressed_image", texture());
    visitor.visit("/uv_coordinate", UVCoordinate { u: 0.25, v: 1.0 });
    visitor.visit("/mesh_file", mesh_file());
    visitor.visit("/marker", full_marker());
    visitor.visit("/markers", marker_array());
}

pub(crate) fn transform_stamped(parent: &str, child: &str, x: f64) -> TransformStamped {
    TransformStamped {
        header: header(parent),
        child_frame_id: child.into(),
        transform: Transform {
            translation: vector3(x, -0.25, 0.125),
            rotation: pose().orientation,
        },
    }
}

pub(crate) fn tf_message() -> TFMessage {
    TFMessage {
        transforms: vec![
            transform_stamped("odom", "base", 1.5),
            transform_stamped("base", "imu_link", -0.0625),
        ],
    }
}

pub(crate) fn texture() -> CompressedImage {
    // A PNG signature and a few more bytes: 11 bytes, so padding follows the data.
    let data = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x0d];
    CompressedImage { header: header("camera"), format: "png".into(), data }
}

pub(crate) fn mesh_file() -> MeshFile {
    MeshFile { filename: "foot.stl".into(), data: b"solid foot\nendsolid".to_vec() }
}

/// A marker with every field set: a bool before a sequence of doubles, non-empty sequences of
/// three struct types, odd-length strings and byte arrays, non-ASCII text.
pub(crate) fn full_marker() -> Marker {
    Marker {
        header: header("odom"),
        ns: "path".into(),
        id: 7,
        marker_type: Marker::LINE_STRIP,
        action: Marker::ADD,
        pose: pose(),
        scale: vector3(0.05, 0.0, 0.0),
        color: ColorRGBA::new(0.0, 1.0, 0.0, 1.0),
        lifetime: Duration { sec: 1, nanosec: 500_000_000 },
        frame_locked: true,
        points: vec![Point { x: 0.0, y: 0.0, z: 0.0 }, Point { x: 1.0, y: -2.5, z: 0.3 }],
        colors: vec![ColorRGBA::new(1.0, 0.0, 0.0, 1.0), ColorRGBA::new(0.0, 0.0, 1.0, 0.5)],
        texture_resource: "embedded://foot".into(),
        texture: texture(),
        uv_coordinates: vec![UVCoordinate { u: 0.0, v: 0.0 }, UVCoordinate { u: 1.0, v: 0.5 }],
        text: "Schritt ü".into(),
        mesh_resource: "embedded://foot.stl".into(),
        mesh_file: mesh_file(),
        mesh_use_embedded_materials: true,
    }
}

/// A clearing marker, the full one and a label.
pub(crate) fn marker_array() -> MarkerArray {
    let clear = Marker { action: Marker::DELETEALL, ..Default::default() };
    let label = Marker {
        header: header("base"),
        ns: "labels".into(),
        marker_type: Marker::TEXT_VIEW_FACING,
        text: "tandem".into(),
        ..Default::default()
    };
    MarkerArray { markers: vec![clear, full_marker(), label] }
}

/// The sample of type `M`.
pub(crate) fn sample<M: Sample>() -> M {
    struct Find<M>(Option<M>);
    impl<M: Message> Visitor for Find<M> {
        fn visit<N: Sample>(&mut self, _topic: &str, sample: N) {
            if N::TYPE == M::TYPE {
                // Same type name, same type: decode the bytes as M.
                self.0 = M::from_cdr(&sample.to_cdr()).ok();
            }
        }
    }
    let mut find = Find(None);
    visit_samples(&mut find);
    find.0.expect("every message type has a sample")
}
