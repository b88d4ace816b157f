//! Writes an MCAP file with one message of every tandem message type, each on its own topic,
//! for checking the files against an independent reader (the scene types of `tf2_msgs` and
//! `visualization_msgs`, and their parts, are sampled here, [`visit_scene_samples`]):
//!
//! ```sh
//! cargo run -p tandem-shared --example write_sample_mcap -- /tmp/sample.mcap
//! python3 tests/python/check_cdr.py /tmp/sample.mcap
//! ```

// The samples the tests use, so that the peer check sees the same values.
#[path = "../tests/common/mod.rs"]
mod common;

use common::{Sample, Visitor};
use std::process::ExitCode;
use tandem_shared::msg::builtin_interfaces::Duration;
use tandem_shared::msg::geometry_msgs::{Point, Transform, TransformStamped};
use tandem_shared::msg::sensor_msgs::CompressedImage;
use tandem_shared::msg::std_msgs::ColorRGBA;
use tandem_shared::msg::tf2_msgs::TFMessage;
use tandem_shared::msg::visualization_msgs::{Marker, MarkerArray, MeshFile, UVCoordinate};
use tandem_shared::recorder::{McapRecorder, RecorderError};

struct Record {
    recorder: McapRecorder,
    log_time_ns: u64,
    result: Result<(), RecorderError>,
}

impl Visitor for Record {
    fn visit<M: Sample>(&mut self, topic: &str, sample: M) {
        if self.result.is_ok() {
            self.log_time_ns += 1_000_000;
            let log_time_ns = self.log_time_ns;
            self.result = self
                .recorder
                .channel::<M>(topic)
                .and_then(|channel| self.recorder.write(&channel, log_time_ns, &sample));
        }
    }
}

fn transform_stamped(parent: &str, child: &str, x: f64) -> TransformStamped {
    TransformStamped {
        header: common::header(parent),
        child_frame_id: child.into(),
        transform: Transform {
            translation: common::vector3(x, -0.25, 0.125),
            rotation: common::pose().orientation,
        },
    }
}

fn texture() -> CompressedImage {
    // A PNG signature and a few more bytes: 11 bytes, so padding follows the data.
    let data = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x0d];
    CompressedImage { header: common::header("camera"), format: "png".into(), data }
}

fn mesh_file() -> MeshFile {
    MeshFile { filename: "foot.stl".into(), data: b"solid foot\nendsolid".to_vec() }
}

/// One sample of each scene type (which `common::visit_samples` does not have yet), with the
/// codec's awkward cases: a bool before a sequence of doubles, odd-length strings and byte
/// arrays, empty and non-empty sequences of structs, non-ASCII text.
fn visit_scene_samples(visitor: &mut impl Visitor) {
    visitor.visit("/duration", Duration { sec: -2, nanosec: 750_000_000 });
    visitor.visit("/color", ColorRGBA::new(1.0, 0.5, 0.0, 0.75));
    visitor.visit("/transform", transform_stamped("odom", "base", 1.5).transform);
    visitor.visit("/transform_stamped", transform_stamped("odom", "base", 1.5));
    visitor.visit(
        "/tf",
        TFMessage {
            transforms: vec![
                transform_stamped("odom", "base", 1.5),
                transform_stamped("base", "imu_link", -0.0625),
            ],
        },
    );
    visitor.visit("/compressed_image", texture());
    visitor.visit("/uv_coordinate", UVCoordinate { u: 0.25, v: 1.0 });
    visitor.visit("/mesh_file", mesh_file());
    let line = Marker {
        header: common::header("odom"),
        ns: "path".into(),
        id: 7,
        marker_type: Marker::LINE_STRIP,
        action: Marker::ADD,
        pose: common::pose(),
        scale: common::vector3(0.05, 0.0, 0.0),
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
    };
    visitor.visit("/marker", line.clone());
    let clear = Marker { action: Marker::DELETEALL, ..Default::default() };
    let label = Marker {
        header: common::header("base"),
        ns: "labels".into(),
        marker_type: Marker::TEXT_VIEW_FACING,
        text: "tandem".into(),
        ..Default::default()
    };
    visitor.visit("/markers", MarkerArray { markers: vec![clear, line, label] });
}

fn main() -> ExitCode {
    let mut args = std::env::args_os().skip(1);
    let (Some(path), None) = (args.next(), args.next()) else {
        eprintln!("usage: write_sample_mcap OUTPUT.mcap");
        return ExitCode::from(2);
    };
    let run = || -> Result<_, RecorderError> {
        let recorder = McapRecorder::create(&path)?;
        let mut record =
            Record { recorder, log_time_ns: 1_754_000_000_000_000_000, result: Ok(()) };
        common::visit_samples(&mut record);
        visit_scene_samples(&mut record);
        record.result?;
        record.recorder.finish()
    };
    match run() {
        Ok(summary) => {
            println!(
                "wrote {} messages on {} topics to {}",
                summary.total_messages(),
                summary.messages_per_topic.len(),
                summary.path.display()
            );
            ExitCode::SUCCESS
        }
        Err(error) => {
            eprintln!("write_sample_mcap: {error}");
            ExitCode::FAILURE
        }
    }
}
