//! Throughput of the CDR codec on the messages that cross the network every tick: the leader's
//! command (`geometry_msgs/TwistStamped`), its heartbeat (`tandem_msgs/Heartbeat`), the robot
//! port's joint states (12 joints) and IMU, and one LiDAR cloud of 20,000 points
//! (`sensor_msgs/PointCloud2`).
//!
//! `cargo bench -p tandem-shared --bench codec`
//!
//! Each message is one group, reported in bytes/s of its encoding (header included): `encode`
//! into a warm writer (no allocation), `decode` into a new value (which allocates its strings and
//! sequences, as the subscriber does), and `memcpy`, a copy of the same number of bytes into a
//! warm buffer, the machine's speed to read the other two against on a loaded machine.

#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use tandem_shared::cdr::CdrWriter;
use tandem_shared::msg::Message;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{Quaternion, Twist, TwistStamped, Vector3};
use tandem_shared::msg::sensor_msgs::{Imu, JointState, PointCloud2};
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::tandem_msgs::Heartbeat;
use tandem_shared::robot::JOINT_NAMES;

fn header(frame_id: &str) -> Header {
    Header::new(Time { sec: 1_754_000_123, nanosec: 456_789_012 }, frame_id)
}

/// `count` values spread over `[-scale, scale]`, so that no two floats encode alike.
fn spread(count: usize, scale: f64) -> Vec<f64> {
    (0..count).map(|i| scale * (2.0 * i as f64 / count as f64 - 1.0)).collect()
}

/// A cloud on a sphere of radius 3 m around the LiDAR, 100 rings of 200 points.
fn cloud() -> PointCloud2 {
    let points: Vec<[f32; 3]> = (0..20_000)
        .map(|i| {
            let elevation = (i / 200) as f32 / 100.0 * 1.5 - 0.75;
            let azimuth = (i % 200) as f32 / 200.0 * std::f32::consts::TAU;
            let (se, ce) = elevation.sin_cos();
            let (sa, ca) = azimuth.sin_cos();
            [3.0 * ce * ca, 3.0 * ce * sa, 3.0 * se]
        })
        .collect();
    PointCloud2::from_xyz(header("lidar"), &points)
}

fn bench_message<M: Message>(c: &mut Criterion, name: &str, message: &M) {
    let encoded = message.to_cdr();
    let mut group = c.benchmark_group(format!("codec {name} ({} bytes)", encoded.len()));
    group.throughput(Throughput::Bytes(encoded.len() as u64));
    let mut writer = CdrWriter::with_capacity(encoded.len());
    group.bench_function("encode", |b| {
        b.iter(|| {
            writer.clear();
            black_box(message).write(&mut writer);
            black_box(writer.as_bytes().len())
        })
    });
    group.bench_function("decode", |b| b.iter(|| M::from_cdr(black_box(&encoded))));
    let mut copy = vec![0u8; encoded.len()];
    group.bench_function("memcpy (reference)", |b| {
        b.iter(|| {
            copy.copy_from_slice(black_box(&encoded));
            black_box(copy.as_ptr())
        })
    });
    group.finish();
}

fn codec(c: &mut Criterion) {
    let command = TwistStamped {
        header: header("base"),
        twist: Twist {
            linear: Vector3 { x: 0.5, y: -0.1, z: 0.0 },
            angular: Vector3 { x: 0.0, y: 0.0, z: 0.3 },
        },
    };
    bench_message(c, "TwistStamped", &command);

    let heartbeat =
        Heartbeat { header: header("leader"), sequence: 1_234_567, round_trip_s: 4e-4, session: 7 };
    bench_message(c, "Heartbeat", &heartbeat);

    let joints = JointState {
        header: header(""),
        name: JOINT_NAMES.iter().map(|&name| name.to_owned()).collect(),
        position: spread(12, 1.5),
        velocity: spread(12, 10.0),
        effort: spread(12, 20.0),
    };
    bench_message(c, "JointState (12 joints)", &joints);

    let imu = Imu {
        header: header("imu"),
        orientation: Quaternion { x: 0.01, y: -0.02, z: 0.38, w: 0.92 },
        orientation_covariance: [0.0; 9],
        angular_velocity: Vector3 { x: 0.01, y: -0.02, z: 0.7 },
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: Vector3 { x: 0.1, y: 0.0, z: 9.81 },
        linear_acceleration_covariance: [0.0; 9],
    };
    bench_message(c, "Imu", &imu);

    bench_message(c, "PointCloud2 (20,000 points)", &cloud());
}

criterion_group!(benches, codec);
criterion_main!(benches);
