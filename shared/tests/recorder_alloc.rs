//! Writing through a `RecorderHandle` allocates nothing on the writing thread once its buffers
//! are reserved: the proof the real-time rules ask for (docs/conventions.md, Real-time rules),
//! for the control thread that records. A test binary of its own, because it replaces the global
//! allocator.

// The follower's counting allocator, rather than a second copy of an `unsafe impl`.
mod common;
#[path = "../../follower/tests/support/counting_allocator.rs"]
mod counting_allocator;

use counting_allocator::allocations_in;
use std::time::Duration;
use tandem_shared::msg::Message;
use tandem_shared::msg::sensor_msgs::JointState;
use tandem_shared::recorder::{RecorderOptions, RecorderThread};

#[test]
fn a_handle_with_reserved_buffers_writes_without_allocating() {
    const MESSAGES: u64 = 200;
    let path =
        std::env::temp_dir().join(format!("tandem-shared-alloc-{}.mcap", std::process::id()));
    // The queue holds every message, so none is dropped whatever the writer thread's pace.
    let options = RecorderOptions {
        queue_capacity: 256,
        flush_every: Duration::from_millis(1),
        ..Default::default()
    };
    let recorder = RecorderThread::spawn(&path, options).unwrap();
    let handle = recorder.handle();
    let states = handle.channel::<JointState>("/joint_states").unwrap();
    let message = common::sample::<JointState>();
    // One buffer per message that can be in flight: whether or not the writer thread has
    // handed any back, every write finds one.
    handle.reserve(256, message.to_cdr().len());

    let allocations = allocations_in(|| {
        for t in 0..MESSAGES {
            handle.write(&states, t, &message).unwrap();
        }
    });
    assert_eq!(allocations, 0);

    let summary = recorder.finish().unwrap();
    std::fs::remove_file(&path).unwrap();
    assert_eq!(summary.messages_per_topic["/joint_states"], MESSAGES);
    assert_eq!(summary.dropped, 0);
}
