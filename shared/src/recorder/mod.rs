//! Recording messages to MCAP files that ROS 2 tools open directly.
//!
//! The files follow MCAP's `ros2` profile, as rosbag2's MCAP storage plugin writes them: each
//! channel's schema is the message type's complete `ros2msg` definition
//! ([`crate::msg::Message::schema`]) named like `sensor_msgs/msg/JointState`, and messages are
//! encapsulated CDR ([`crate::cdr`]). Chunks are zstd-compressed. Foxglove, `ros2 bag` (with the
//! MCAP plugin) and rosbags read them.
//!
//! Two ways to record:
//!
//! * [`McapRecorder`] writes on the calling thread: for tools, tests and simulations, where a
//!   write that waits for compression or the disk costs nothing but time.
//! * [`RecorderThread`] gives an `McapRecorder` its own thread, for the long-running leader and
//!   follower processes. Their control threads write through a [`RecorderHandle`], which
//!   encodes the message, hands the bytes over through a bounded queue and never waits: a full
//!   queue drops the message and counts it (docs/conventions.md, Real-time rules). The writer
//!   thread ends a chunk and flushes the file every [`RecorderOptions::flush_every`], so that a
//!   process killed without warning (SIGKILL, the OOM killer, an abort) still leaves a file
//!   whose complete chunks a streaming reader ([`mcap::MessageStream`]) recovers; only the summary
//!   (the index at the end) and the last interval are missing. [`shutdown_flag`] lets a binary
//!   turn SIGINT and SIGTERM into a clean finish, summary included.

use crate::cdr::CdrWriter;
use crate::msg::Message;
use mcap::records::MessageHeader;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

mod shutdown;
mod thread;

pub use shutdown::{shutdown_flag, stop_flag};
pub use thread::{Dropped, RecorderHandle, RecorderOptions, RecorderThread};

/// Why recording failed. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The file could not be created.
    #[error("cannot create MCAP file {}: {source}", path.display())]
    Create {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The MCAP writer failed (usually an I/O error while writing, such as a full disk).
    #[error("cannot write MCAP file {}: {}", path.display(), describe(source))]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The MCAP library's error.
        source: mcap::McapError,
    },
    /// The last buffered bytes could not be written when finishing.
    #[error("cannot flush MCAP file {}: {source}", path.display())]
    Flush {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The recording thread could not be started.
    #[error("cannot start the recording thread for {}: {source}", path.display())]
    Spawn {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The recording thread is gone: [`RecorderThread::finish`] was called already, or the
    /// thread panicked (then the file may lack its summary).
    #[error("the recording thread for {} has stopped", path.display())]
    Stopped {
        /// The file.
        path: PathBuf,
    },
    /// [`McapRecorder::channel`] (or [`RecorderHandle::channel`]) was called twice for one topic.
    #[error("topic {topic} is already recorded in {}", path.display())]
    DuplicateTopic {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
    },
    /// A channel could not be advertised to the live view ([`McapRecorder::live`]).
    #[cfg(feature = "live")]
    #[error("recording {}: {source}", path.display())]
    Live {
        /// The file being written.
        path: PathBuf,
        /// Why.
        source: crate::live::LiveError,
    },
    /// A [`Channel`] from another recorder was passed to [`McapRecorder::write`]. (A
    /// [`RecorderHandle`] reports this as [`Dropped::ForeignChannel`] instead.)
    #[error("channel for topic {topic} does not belong to the recorder of {}", path.display())]
    ForeignChannel {
        /// The file being written.
        path: PathBuf,
        /// The channel's topic.
        topic: String,
    },
}

/// An MCAP error with the operating system's error it wraps, if any: the `mcap` crate's own
/// message for I/O errors does not say which (a full disk, a missing device).
fn describe(error: &mcap::McapError) -> String {
    // The MCAP library's own words and every cause under them: a failed write surfaces as an
    // I/O error or, inside a record, as a "parse" error whose cause is the I/O error (the
    // disk is full, the file too large), and the cause is what a user needs.
    let mut text = error.to_string();
    let mut cause = std::error::Error::source(error);
    while let Some(inner) = cause {
        text.push_str(&format!(": {inner}"));
        cause = inner.source();
    }
    text
}

/// A typed handle to one recorded topic, from [`McapRecorder::channel`] or
/// [`RecorderHandle::channel`]: writing a message of the wrong type to a topic does not compile.
/// A channel belongs to one recording; passing it to another is an error, not a silent write to
/// whichever topic happens to have the same index there.
pub struct Channel<M> {
    recorder: u64,
    index: usize,
    id: u16,
    topic: String,
    message: PhantomData<fn(&M)>,
}

impl<M> Channel<M> {
    /// The topic.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

// Manual impls: derives would needlessly require `M: Clone`/`M: Debug`.
impl<M> Clone for Channel<M> {
    fn clone(&self) -> Self {
        Self {
            recorder: self.recorder,
            index: self.index,
            id: self.id,
            topic: self.topic.clone(),
            message: PhantomData,
        }
    }
}

impl<M: Message> std::fmt::Debug for Channel<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Channel").field("topic", &self.topic).field("type", &M::TYPE).finish()
    }
}

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingSummary {
    /// The file written.
    pub path: PathBuf,
    /// Messages written per topic, including topics with none.
    pub messages_per_topic: BTreeMap<String, u64>,
    /// Messages given to a [`RecorderHandle`] that never reached the file: the queue was full,
    /// the recording had failed, or the channel belonged to another recording. Written plus
    /// dropped is every write made before finishing. Always 0 from [`McapRecorder::finish`],
    /// whose writes either succeed or return an error.
    pub dropped: u64,
}

impl RecordingSummary {
    /// Messages written on all topics.
    pub fn total_messages(&self) -> u64 {
        self.messages_per_topic.values().sum()
    }
}

/// Per-topic bookkeeping.
#[derive(Debug)]
struct TopicState {
    topic: String,
    type_name: &'static str,
    messages: u64,
}

/// Distinguishes recorders so that a [`Channel`] cannot be used with the wrong one.
static NEXT_RECORDER_ID: AtomicU64 = AtomicU64::new(0);

/// Writes typed messages to one MCAP file.
///
/// Open channels with [`McapRecorder::channel`], write with [`McapRecorder::write`] and end with
/// [`McapRecorder::finish`], which writes the summary and index. A recorder dropped without
/// `finish` still tries to finish the file, but cannot report failure.
///
/// Compression runs on the calling thread (zstd's worker threads are off), so recording never
/// starts threads of its own; [`RecorderThread`] gives it its own thread when writes must not
/// stall a loop.
pub struct McapRecorder {
    id: u64,
    path: PathBuf,
    /// The file again, to sync what the writer has flushed.
    file: File,
    writer: mcap::Writer<BufWriter<File>>,
    /// Schema id and text per message type, so channels of one type share one schema record.
    schemas: HashMap<&'static str, (u16, String)>,
    /// Index into `topics` per topic name.
    topic_index: HashMap<String, usize>,
    topics: Vec<TopicState>,
    /// Reused for every message, so that writing allocates nothing once it has grown.
    buffer: CdrWriter,
    /// The live view this recording feeds, if any ([`Self::live`]).
    #[cfg(feature = "live")]
    live: Option<crate::live::LiveSink>,
}

impl std::fmt::Debug for McapRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapRecorder")
            .field("path", &self.path)
            .field("topics", &self.topics)
            .finish_non_exhaustive()
    }
}

impl McapRecorder {
    /// Uncompressed bytes per chunk: large enough to compress well, small enough that a crash
    /// loses little (readers can recover complete chunks of an unfinished file).
    pub const CHUNK_SIZE: u64 = 1 << 20;

    /// Creates (or truncates) the file at `path` and writes the MCAP header.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecorderError> {
        Self::open(path.as_ref(), File::options().write(true).create(true).truncate(true))
    }

    /// As [`McapRecorder::create`], but refuses a file that exists (the error says so): an
    /// earlier recording is never overwritten. Atomic: two runs given one path cannot both
    /// write it.
    pub fn create_new(path: impl AsRef<Path>) -> Result<Self, RecorderError> {
        Self::open(path.as_ref(), File::options().write(true).create_new(true))
    }

    fn open(path: &Path, options: &std::fs::OpenOptions) -> Result<Self, RecorderError> {
        let path = path.to_path_buf();
        let create_error = |source| RecorderError::Create { path: path.clone(), source };
        let file = options.open(&path).map_err(create_error)?;
        let synced = file.try_clone().map_err(create_error)?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .chunk_size(Some(Self::CHUNK_SIZE))
            .create(BufWriter::new(file))
            .map_err(|source| RecorderError::Mcap { path: path.clone(), source })?;
        Ok(Self {
            id: NEXT_RECORDER_ID.fetch_add(1, Ordering::Relaxed),
            path,
            file: synced,
            writer,
            schemas: HashMap::new(),
            topic_index: HashMap::new(),
            topics: Vec::new(),
            buffer: CdrWriter::new(),
            #[cfg(feature = "live")]
            live: None,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Registers `topic` for messages of type `M`. The type's schema is written once, however
    /// many topics use it. Registering a topic twice is an error.
    pub fn channel<M: Message>(&mut self, topic: &str) -> Result<Channel<M>, RecorderError> {
        let (index, id) = self.register(M::TYPE, M::schema, topic)?;
        Ok(self.typed_channel(index, id, topic))
    }

    /// [`Self::channel`] without the message type, for the recording thread, which receives the
    /// type's name and schema as data. `schema` is only called for a type not seen before.
    /// Returns the index into `topics` and the MCAP channel id.
    fn register(
        &mut self,
        type_name: &'static str,
        schema: impl FnOnce() -> String,
        topic: &str,
    ) -> Result<(usize, u16), RecorderError> {
        if self.topic_index.contains_key(topic) {
            return Err(RecorderError::DuplicateTopic {
                path: self.path.clone(),
                topic: topic.to_owned(),
            });
        }
        let schema_id = match self.schemas.get(type_name) {
            Some(&(id, _)) => id,
            None => {
                let text = schema();
                let id = self
                    .writer
                    .add_schema(type_name, "ros2msg", text.as_bytes())
                    .map_err(|source| self.mcap_error(source))?;
                self.schemas.insert(type_name, (id, text));
                id
            }
        };
        let id = self
            .writer
            .add_channel(schema_id, topic, "cdr", &BTreeMap::new())
            .map_err(|source| self.mcap_error(source))?;
        let index = self.topics.len();
        self.topics.push(TopicState { topic: topic.to_owned(), type_name, messages: 0 });
        self.topic_index.insert(topic.to_owned(), index);
        #[cfg(feature = "live")]
        self.advertise_live()?;
        Ok((index, id))
    }

    /// Feeds the live view `sink` from now on: every channel, registered already or later, is
    /// advertised to it, and every message written is published to it as well (the same bytes,
    /// at the same log time) while a client watches.
    #[cfg(feature = "live")]
    pub fn live(&mut self, sink: crate::live::LiveSink) -> Result<(), RecorderError> {
        self.live = Some(sink);
        self.advertise_live()
    }

    /// Advertises to the live view the channels it has not seen yet.
    #[cfg(feature = "live")]
    fn advertise_live(&mut self) -> Result<(), RecorderError> {
        let Some(live) = &mut self.live else { return Ok(()) };
        for topic in &self.topics[live.channels()..] {
            let schema = &self.schemas[topic.type_name].1;
            live.advertise(&topic.topic, topic.type_name, || schema.clone())
                .map_err(|source| RecorderError::Live { path: self.path.clone(), source })?;
        }
        Ok(())
    }

    /// The typed channel for what [`Self::register`] returned.
    fn typed_channel<M>(&self, index: usize, id: u16, topic: &str) -> Channel<M> {
        Channel { recorder: self.id, index, id, topic: topic.to_owned(), message: PhantomData }
    }

    /// Writes `message` on `channel`, logged (and published) at `log_time_ns` nanoseconds on
    /// the recording's clock. The message's sequence number is its index on the channel.
    pub fn write<M: Message>(
        &mut self,
        channel: &Channel<M>,
        log_time_ns: u64,
        message: &M,
    ) -> Result<(), RecorderError> {
        if channel.recorder != self.id || channel.index >= self.topics.len() {
            return Err(RecorderError::ForeignChannel {
                path: self.path.clone(),
                topic: channel.topic.clone(),
            });
        }
        self.buffer.clear();
        message.write(&mut self.buffer);
        write_message(
            &mut self.writer,
            &mut self.topics[channel.index],
            channel.id,
            log_time_ns,
            self.buffer.as_bytes(),
        )
        .map_err(|source| self.mcap_error(source))?;
        #[cfg(feature = "live")]
        if let Some(live) = &self.live {
            live.publish(channel.index, log_time_ns, self.buffer.as_bytes());
        }
        Ok(())
    }

    /// Writes an already encoded message on the channel at `index` (into `topics`) with MCAP id
    /// `id`; both come from [`Self::register`] of this recorder.
    fn write_encoded(
        &mut self,
        index: usize,
        id: u16,
        log_time_ns: u64,
        cdr: &[u8],
    ) -> Result<(), RecorderError> {
        write_message(&mut self.writer, &mut self.topics[index], id, log_time_ns, cdr)
            .map_err(|source| self.mcap_error(source))?;
        #[cfg(feature = "live")]
        if let Some(live) = &self.live {
            live.publish(index, log_time_ns, cdr);
        }
        Ok(())
    }

    /// Writes a metadata record `name` (MCAP's key-value records, which readers list apart from
    /// the messages): what the recording was made with.
    pub fn metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), RecorderError> {
        let metadata = mcap::records::Metadata { name: name.to_owned(), metadata: entries };
        self.writer.write_metadata(&metadata).map_err(|source| self.mcap_error(source))
    }

    /// Ends the current chunk and hands everything written so far to the operating system, so
    /// that if the process then dies, even by SIGKILL, a streaming reader recovers every message
    /// written before the flush. It does not `fsync`: what the OS has not yet put on the disk is
    /// still lost if the computer loses power. Flushing often makes smaller chunks, which
    /// compress less well.
    pub fn flush(&mut self) -> Result<(), RecorderError> {
        self.writer.flush().map_err(|source| self.mcap_error(source))
    }

    /// Waits until the operating system has put what was flushed on the disk (`fdatasync`), so
    /// that it survives a power cut too.
    pub fn sync(&mut self) -> Result<(), RecorderError> {
        self.file
            .sync_data()
            .map_err(|source| RecorderError::Flush { path: self.path.clone(), source })
    }

    /// Writes the summary and index, flushes the file and reports what it holds.
    pub fn finish(mut self) -> Result<RecordingSummary, RecorderError> {
        self.writer.finish().map_err(|source| self.mcap_error(source))?;
        let Self { path, writer, topics, .. } = self;
        writer.into_inner().into_inner().map_err(|error| RecorderError::Flush {
            path: path.clone(),
            source: error.into_error(),
        })?;
        let messages_per_topic =
            topics.into_iter().map(|state| (state.topic, state.messages)).collect();
        Ok(RecordingSummary { path, messages_per_topic, dropped: 0 })
    }

    fn mcap_error(&self, source: mcap::McapError) -> RecorderError {
        RecorderError::Mcap { path: self.path.clone(), source }
    }
}

/// Writes one encoded message and counts it on its topic.
fn write_message(
    writer: &mut mcap::Writer<BufWriter<File>>,
    topic: &mut TopicState,
    channel_id: u16,
    log_time_ns: u64,
    cdr: &[u8],
) -> Result<(), mcap::McapError> {
    // MCAP's sequence is 32 bits; wrapping after 4 G messages is what publishers do.
    let header = MessageHeader {
        channel_id,
        sequence: topic.messages as u32,
        log_time: log_time_ns,
        publish_time: log_time_ns,
    };
    writer.write_to_known_channel(&header, cdr)?;
    topic.messages += 1;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_names_its_cause_however_the_mcap_library_wraps_it() {
        let too_large = || std::io::Error::from_raw_os_error(27); // EFBIG
        for source in [
            mcap::McapError::Io(too_large()),
            mcap::McapError::Parse(binrw::Error::Io(too_large())),
        ] {
            let error = RecorderError::Mcap { path: "/tmp/run.mcap".into(), source };
            let text = error.to_string();
            assert!(text.contains("File too large") && text.contains("/tmp/run.mcap"), "{text}");
        }
    }
}
