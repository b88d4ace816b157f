//! `std_msgs`: the header every stamped message starts with.

use super::builtin_interfaces::Time;
use super::{Definition, Message};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `std_msgs/msg/Header`: when the data was measured and in which frame it is expressed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Header {
    /// When the data was measured (for a command: when it was issued).
    pub stamp: Time,
    /// The coordinate frame of the data, e.g. `"base"`; empty if none.
    pub frame_id: String,
}

impl Header {
    /// A header stamped `stamp` in frame `frame_id`.
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
        Self { stamp, frame_id: frame_id.into() }
    }
}

impl Message for Header {
    const TYPE: &'static str = "std_msgs/msg/Header";
    const DEFINITION: &'static str = "builtin_interfaces/Time stamp\nstring frame_id\n";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<Time>()];

    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.write_string(&self.frame_id);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { stamp: Time::read(r)?, frame_id: r.read_string()? })
    }
}
