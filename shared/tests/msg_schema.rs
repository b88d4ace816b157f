//! The `ros2msg` schemas: each starts with its type's own definition and holds exactly one
//! `MSG: pkg/Type` block for every type it uses, directly or not, found by parsing field types
//! out of the text the way a schema reader (rosbag2, rosbags, Foxglove) does.

mod common;

use common::{Sample, Visitor};
use std::collections::{BTreeMap, BTreeSet};
use tandem_shared::msg::geometry_msgs::PoseStamped;
use tandem_shared::msg::tf2_msgs::TFMessage;
use tandem_shared::msg::visualization_msgs::MarkerArray;
use tandem_shared::msg::{Definition, Message, SCHEMA_SEPARATOR};

const PRIMITIVES: [&str; 15] = [
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// `pkg/msg/Type` → `pkg/Type`.
fn short(type_name: &str) -> String {
    type_name.replacen("/msg/", "/", 1)
}

/// The message types a `.msg` text's fields use, as `pkg/Type`; `package` resolves names
/// without one. Constants (`TYPE NAME = VALUE`) are primitive and skipped.
fn field_types(text: &str, package: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap().trim();
        let mut tokens = line.split_whitespace();
        let (Some(typ), Some(name)) = (tokens.next(), tokens.next()) else {
            assert!(line.is_empty(), "not a field: {line:?}");
            continue;
        };
        // A constant may be written `NAME=VALUE` as well as `NAME = VALUE`.
        let name = name.split('=').next().unwrap();
        assert!(name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'), "{line:?}");
        let base = typ.split('[').next().unwrap();
        let base = base.split("<=").next().unwrap();
        if PRIMITIVES.contains(&base) {
            continue;
        }
        out.insert(if base.contains('/') { short(base) } else { format!("{package}/{base}") });
    }
    out
}

/// Splits a schema into its first text and its `MSG:` blocks, in order.
fn blocks(schema: &str) -> (String, Vec<(String, String)>) {
    let mut first = String::new();
    let mut blocks: Vec<(String, String)> = Vec::new();
    let mut lines = schema.lines();
    while let Some(line) = lines.next() {
        if line == SCHEMA_SEPARATOR {
            let header = lines.next().expect("a separator is followed by a MSG: line");
            let name = header.strip_prefix("MSG: ").expect("MSG: line");
            blocks.push((name.to_owned(), String::new()));
            continue;
        }
        let text = match blocks.last_mut() {
            Some((_, text)) => text,
            None => &mut first,
        };
        text.push_str(line);
        text.push('\n');
    }
    // rosbag2 puts an empty line before each separator.
    let trim = |text: &str| format!("{}\n", text.trim_end_matches('\n'));
    (trim(&first), blocks.into_iter().map(|(name, text)| (name, trim(&text))).collect())
}

/// Every definition reachable from the samples and the scene types, by short name.
fn all_definitions() -> BTreeMap<String, Definition> {
    struct Collect(BTreeMap<String, Definition>);
    fn add(out: &mut BTreeMap<String, Definition>, definition: Definition) {
        if let Some(known) = out.insert(short(definition.type_name), definition) {
            assert_eq!(known, definition, "one definition per type name");
        }
        for &nested in definition.field_types {
            add(out, nested);
        }
    }
    impl Visitor for Collect {
        fn visit<M: Sample>(&mut self, _topic: &str, _sample: M) {
            add(&mut self.0, Definition::of::<M>());
        }
    }
    let mut collect = Collect(BTreeMap::new());
    common::visit_samples(&mut collect);
    assert_eq!(collect.0.len(), common::MESSAGE_TYPES, "the samples cover every message type");
    collect.0
}

fn package(short_name: &str) -> &str {
    short_name.split('/').next().unwrap()
}

#[test]
fn every_schema_holds_exactly_the_types_it_uses() {
    let known = all_definitions();
    assert_eq!(known.len(), common::MESSAGE_TYPES);
    for (name, definition) in &known {
        let parts: Vec<_> = definition.type_name.split('/').collect();
        assert!(parts.len() == 3 && parts[1] == "msg", "{}", definition.type_name);

        // The declared field types are the ones the text uses.
        let declared: BTreeSet<_> =
            definition.field_types.iter().map(|nested| short(nested.type_name)).collect();
        assert_eq!(field_types(definition.text, package(name)), declared, "{name}");

        let schema = definition.schema();
        let (first, blocks) = blocks(&schema);
        assert_eq!(first, definition.text, "{name}: the schema starts with its own definition");

        // Each block is the named type's own definition, once.
        let mut listed = BTreeSet::new();
        for (block_name, text) in &blocks {
            assert!(listed.insert(block_name.clone()), "{name}: {block_name} listed twice");
            let nested = known.get(block_name).unwrap_or_else(|| panic!("unknown {block_name}"));
            assert_eq!(text, nested.text, "{name}: block {block_name}");
        }

        // The blocks are the transitive closure of the field types, parsed from the schema
        // itself, as a reader without tandem's code would resolve them.
        let by_name: BTreeMap<_, _> = blocks.iter().cloned().collect();
        let mut needed = BTreeSet::new();
        let mut pending: Vec<_> = field_types(&first, package(name)).into_iter().collect();
        while let Some(type_name) = pending.pop() {
            if needed.insert(type_name.clone()) {
                let text = by_name
                    .get(&type_name)
                    .unwrap_or_else(|| panic!("{name}: no MSG: {type_name} block"));
                pending.extend(field_types(text, package(&type_name)));
            }
        }
        assert_eq!(listed, needed, "{name}");
    }
}

#[test]
fn schemas_are_laid_out_as_rosbag2_writes_them() {
    // Dependencies depth-first, each type's in alphabetical order, each after an empty line.
    let expected = "\
std_msgs/Header header
Pose pose

================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation

================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z

================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1

================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id

================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";
    assert_eq!(PoseStamped::schema(), expected);
    assert_eq!(SCHEMA_SEPARATOR.len(), 80);
}

#[test]
fn the_tf_message_schema_holds_its_dependencies_as_rosbag2_writes_them() {
    // TransformStamped's own dependencies in alphabetical order (geometry_msgs/msg/Transform
    // before std_msgs/msg/Header), each followed depth-first by its own.
    let expected = "\
geometry_msgs/TransformStamped[] transforms

================================================================================
MSG: geometry_msgs/TransformStamped
std_msgs/Header header
string child_frame_id
Transform transform

================================================================================
MSG: geometry_msgs/Transform
Vector3 translation
Quaternion rotation

================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1

================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z

================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id

================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";
    assert_eq!(TFMessage::schema(), expected);
}

#[test]
fn the_marker_array_schema_lists_each_dependency_once() {
    let schema = MarkerArray::schema();
    let (_, blocks) = blocks(&schema);
    let names: Vec<_> = blocks.iter().map(|(name, _)| name.as_str()).collect();
    // Marker's field types sorted by full name, each followed by its own not yet listed (Pose
    // lists Point and Quaternion, so they do not come again after Vector3).
    assert_eq!(
        names,
        [
            "visualization_msgs/Marker",
            "builtin_interfaces/Duration",
            "geometry_msgs/Point",
            "geometry_msgs/Pose",
            "geometry_msgs/Quaternion",
            "geometry_msgs/Vector3",
            "sensor_msgs/CompressedImage",
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "std_msgs/ColorRGBA",
            "visualization_msgs/MeshFile",
            "visualization_msgs/UVCoordinate",
        ]
    );
    assert!(schema.contains("\nMSG: visualization_msgs/Marker\nint32 ARROW=0\n"));
}
