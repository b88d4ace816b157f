//! `tf2_msgs`: the transform tree as tf2 broadcasts it on `/tf` and `/tf_static`.

use super::geometry_msgs::TransformStamped;
use super::{Definition, Message, read_message_sequence, write_message_sequence};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `tf2_msgs/msg/TFMessage`: a batch of transforms, each from its `header.frame_id` to its
/// `child_frame_id`. Foxglove's 3D panel builds its frame tree from these on `/tf` (transforms
/// that change) and `/tf_static` (transforms that do not, published once).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TFMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl Message for TFMessage {
    const TYPE: &'static str = "tf2_msgs/msg/TFMessage";
    const DEFINITION: &'static str = "geometry_msgs/TransformStamped[] transforms\n";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<TransformStamped>()];

    fn write(&self, w: &mut CdrWriter) {
        write_message_sequence(w, &self.transforms);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { transforms: read_message_sequence(r, TransformStamped::MIN_CDR_SIZE)? })
    }
}
