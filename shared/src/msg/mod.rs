//! The message types tandem exchanges and records, laid out exactly as ROS 2 Humble defines them
//! so that the bytes on the wire and in MCAP files are ordinary ROS 2 CDR (see [`crate::cdr`]):
//! Foxglove, `ros2 bag` and rosbags read them without tandem's code.
//!
//! One submodule per ROS package, one struct per `.msg` file, fields in the `.msg` file's order
//! with its primitive types (`float64` → `f64`, `uint32` → `u32`, `T[N]` → `[T; N]`,
//! `T[]` → `Vec<T>`). The standard types keep their ROS names; tandem's own types are in package
//! `tandem_msgs` ([`tandem_msgs`]). [`visualization_msgs`] and [`tf2_msgs`] carry the markers and
//! transforms Foxglove draws a robot scene from. The Unitree Go2's own packages, `unitree_go` (its low-level
//! command and state, [`unitree_go`]) and `unitree_api` (its RPC, [`unitree_api`]), follow the
//! Go2 SDK's IDL instead; what their fields mean is in [`crate::go2`].
//!
//! Every type implements [`Message`], which carries its ROS type name, its `.msg` definition and
//! its CDR codec. On DDS itself a type goes by a mangled name, [`dds_type_name`].

pub mod builtin_interfaces;
pub mod geometry_msgs;
pub mod nav_msgs;
pub mod sensor_msgs;
pub mod std_msgs;
pub mod tandem_msgs;
pub mod tf2_msgs;
pub mod unitree_api;
pub mod unitree_go;
pub mod visualization_msgs;

use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// A ROS 2 message type with its CDR codec and its definition.
///
/// The schema is composed at run time by [`Message::schema`] from each type's own definition
/// ([`Message::DEFINITION`]) and the types its fields use directly ([`Message::FIELD_TYPES`]),
/// rather than written out in full per type: each definition then exists once, and a type cannot
/// list a dependency's text that disagrees with the dependency's own.
pub trait Message: Sized {
    /// ROS 2 type name as MCAP and rosbag2 write it, e.g. `"sensor_msgs/msg/JointState"`.
    const TYPE: &'static str;

    /// This type's own `.msg` text: its fields (and constants) as in ROS 2 Humble, with field
    /// types spelled as in the `.msg` file (a type from the same package may omit the package).
    /// Comments are omitted from the standard types.
    const DEFINITION: &'static str;

    /// The message types this type's fields use directly (not those they use in turn), in any
    /// order.
    const FIELD_TYPES: &'static [Definition];

    /// Appends the message's CDR body (no encapsulation header) to `w`.
    fn write(&self, w: &mut CdrWriter);

    /// Reads the message's CDR body from `r`.
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError>;

    /// The complete `ros2msg` schema, as rosbag2 stores it in MCAP files (rosbag2's
    /// `docs/message_definition_encoding.md`): this type's definition, then the definition of
    /// every type it uses, directly or not, each once, each preceded by an empty line, a line of
    /// 80 `=` and a line `MSG: pkg/Type`. Dependencies come depth-first, each type's in
    /// alphabetical order, as rosbag2 orders them.
    fn schema() -> String {
        Definition::of::<Self>().schema()
    }

    /// The encapsulated CDR bytes (header `00 01 00 00`, then the body).
    fn to_cdr(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.write(&mut w);
        w.into_bytes()
    }

    /// Decodes encapsulated CDR bytes. Bytes after the message are ignored (CDR allows final
    /// padding); use [`CdrReader::finish`] to reject them.
    fn from_cdr(bytes: &[u8]) -> Result<Self, CdrError> {
        Self::read(&mut CdrReader::new(bytes)?)
    }
}

/// The DDS type name of ROS 2 type `ros_type`, by ROS 2's mangling, which the Go2 SDK's types
/// follow too: `"pkg/msg/Type"` is `"pkg::msg::dds_::Type_"` (so [`unitree_go::LowCmd`] is
/// `unitree_go::msg::dds_::LowCmd_` on the robot's DDS). A name without a `/` only gains the `_`.
pub fn dds_type_name(ros_type: &str) -> String {
    match ros_type.rsplit_once('/') {
        Some((namespace, name)) => format!("{}::dds_::{name}_", namespace.replace('/', "::")),
        None => format!("{ros_type}_"),
    }
}

/// A message type's name and definition without its Rust type: what composing a schema needs,
/// in a form that fits in a constant ([`Message::FIELD_TYPES`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Definition {
    /// [`Message::TYPE`].
    pub type_name: &'static str,
    /// [`Message::DEFINITION`].
    pub text: &'static str,
    /// [`Message::FIELD_TYPES`].
    pub field_types: &'static [Definition],
}

/// The line that separates definitions in a `ros2msg` schema.
pub const SCHEMA_SEPARATOR: &str =
    "================================================================================";

impl Definition {
    /// The definition of message type `M`.
    pub const fn of<M: Message>() -> Self {
        Self { type_name: M::TYPE, text: M::DEFINITION, field_types: M::FIELD_TYPES }
    }

    /// The complete `ros2msg` schema; see [`Message::schema`].
    pub fn schema(&self) -> String {
        let mut out = String::from(self.text);
        let mut seen = vec![self.type_name];
        append_dependencies(&mut out, self.field_types, &mut seen);
        out
    }
}

/// Appends the definitions of `field_types` and of the types they use, skipping those in `seen`.
fn append_dependencies(out: &mut String, field_types: &[Definition], seen: &mut Vec<&'static str>) {
    let mut sorted = field_types.to_vec();
    sorted.sort_by_key(|definition| definition.type_name);
    for definition in sorted {
        if seen.contains(&definition.type_name) {
            continue;
        }
        seen.push(definition.type_name);
        out.push('\n');
        out.push_str(SCHEMA_SEPARATOR);
        out.push_str("\nMSG: ");
        // `pkg/msg/Type` is written `pkg/Type`, as rosbag2 writes the types it finds in `.msg`
        // files.
        match definition.type_name.split_once("/msg/") {
            Some((package, name)) => {
                out.push_str(package);
                out.push('/');
                out.push_str(name);
            }
            None => out.push_str(definition.type_name),
        }
        out.push('\n');
        out.push_str(definition.text);
        append_dependencies(out, definition.field_types, seen);
    }
}

/// Writes a sequence of messages (`T[]` of a message type): the count, then each message.
fn write_message_sequence<M: Message>(w: &mut CdrWriter, messages: &[M]) {
    w.write_len(messages.len());
    for message in messages {
        message.write(w);
    }
}

/// Reads a sequence of messages. `min_cdr_size` is the fewest bytes one message can occupy
/// (see [`CdrReader::read_len`]), so a corrupt count is rejected before anything is allocated.
fn read_message_sequence<M: Message>(
    r: &mut CdrReader<'_>,
    min_cdr_size: usize,
) -> Result<Vec<M>, CdrError> {
    let count = r.read_len(min_cdr_size)?;
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        out.push(M::read(r)?);
    }
    Ok(out)
}
