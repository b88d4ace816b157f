//! `std_msgs`: the header every stamped message starts with, and colours.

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

/// `std_msgs/msg/ColorRGBA`: a colour, each component in `0.0..=1.0`; `a` is opacity (0 is
/// transparent, so the all-zero [`Default`] draws nothing).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ColorRGBA {
    /// Red.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Alpha (opacity).
    pub a: f32,
}

impl ColorRGBA {
    /// The colour `(r, g, b)` with opacity `a`.
    pub const fn new(r: f32, g: f32, b: f32, a: f32) -> Self {
        Self { r, g, b, a }
    }

    /// The fewest bytes a colour occupies in CDR, to bound sequence lengths before allocating.
    pub(crate) const MIN_CDR_SIZE: usize = 4 * 4;
}

impl Message for ColorRGBA {
    const TYPE: &'static str = "std_msgs/msg/ColorRGBA";
    const DEFINITION: &'static str = "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write_array(&[self.r, self.g, self.b, self.a]);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [r, g, b, a] = r.read_array()?;
        Ok(Self { r, g, b, a })
    }
}
