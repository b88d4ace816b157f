//! [`RecorderThread`]: an [`McapRecorder`] on its own thread, fed by [`RecorderHandle`]s that
//! never wait for it.
//!
//! A handle encodes each message to CDR on the caller's thread, so the writer thread needs no
//! knowledge of message types, and passes the bytes through a bounded queue
//! ([`std::sync::mpsc::sync_channel`]) with `try_send`: a full queue drops the message and
//! counts it. The writer thread compresses, writes, flushes every
//! [`RecorderOptions::flush_every`] and hands each spent buffer back to the handle that sent it,
//! through that handle's own bounded return queue. A handle therefore allocates a buffer only
//! when none of its earlier ones has come back (its first messages, or when the writer thread
//! falls further behind than ever before) or when a message outgrows its buffer;
//! [`RecorderHandle::reserve`] allocates them at start-up instead, so that a control thread
//! never allocates. The return queue is per handle, rather than one pool for all, because a
//! shared pool needs a lock the control thread would either wait on or, with `try_lock`,
//! sometimes miss and allocate anyway: a per-handle queue has one consumer and never contends.

use super::{Channel, McapRecorder, RecorderError, RecordingSummary};
use crate::cdr::CdrWriter;
use crate::msg::Message;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How a [`RecorderThread`] queues and flushes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecorderOptions {
    /// Messages the queue to the writer thread holds; a write finding it full drops its message.
    /// It should cover the longest stall of the disk at the recording's message rate. At least
    /// 1 (0 is taken as 1: a queue without room would drop every message).
    pub queue_capacity: usize,
    /// How often the writer thread ends the current chunk and flushes the file to the operating
    /// system ([`McapRecorder::flush`]): a process killed without warning loses at most the
    /// messages of this last interval. Shorter means smaller chunks, which compress less well.
    /// [`Duration::MAX`] flushes only when a chunk fills ([`McapRecorder::CHUNK_SIZE`]).
    pub flush_every: Duration,
    /// Whether each flush also waits until the operating system has put the file on the disk
    /// ([`McapRecorder::sync`]), so that a power cut loses at most the last interval too: for a
    /// robot's recording, which should reconstruct an incident however it ended.
    pub sync: bool,
    /// Whether to refuse a file that exists ([`McapRecorder::create_new`]) rather than replace
    /// it: a robot's earlier recording is evidence, never overwritten by the next run.
    pub create_new: bool,
}

impl RecorderOptions {
    /// The default queue: about a second of a follower's messages (a few topics at 500 Hz to
    /// 1 kHz), so that a disk stalling for a second loses nothing.
    pub const DEFAULT_QUEUE_CAPACITY: usize = 4096;
    /// The default flush interval: a crash loses at most a second.
    pub const DEFAULT_FLUSH_EVERY: Duration = Duration::from_secs(1);
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            queue_capacity: Self::DEFAULT_QUEUE_CAPACITY,
            flush_every: Self::DEFAULT_FLUSH_EVERY,
            sync: false,
            create_new: false,
        }
    }
}

/// Why [`RecorderHandle::write`] dropped a message. Every drop is also counted
/// ([`RecorderHandle::dropped`], [`RecordingSummary::dropped`]), so a caller on a control thread
/// may ignore it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Dropped {
    /// The queue to the writer thread was full: the disk (or the thread) is not keeping up.
    #[error("recording queue full: message dropped")]
    QueueFull,
    /// Writing the file failed earlier ([`RecorderHandle::is_failed`]); the error comes from
    /// [`RecorderThread::finish`].
    #[error("recording failed: message dropped")]
    Failed,
    /// The recording was finished, or its thread panicked.
    #[error("recording stopped: message dropped")]
    Stopped,
    /// The channel belongs to another recording.
    #[error("channel belongs to another recording: message dropped")]
    ForeignChannel,
}

/// What the handles and the writer thread share.
#[derive(Debug)]
struct Shared {
    path: PathBuf,
    /// The [`McapRecorder`]'s id, which its [`Channel`]s carry.
    recorder: u64,
    queue_capacity: usize,
    dropped: AtomicU64,
    /// Set by the writer thread on its first error; handles then drop without queueing.
    failed: AtomicBool,
}

impl Shared {
    fn count_drop(&self) {
        self.dropped.fetch_add(1, Ordering::Relaxed);
    }

    fn stopped(&self) -> RecorderError {
        RecorderError::Stopped { path: self.path.clone() }
    }
}

/// A result the writer thread sends back for a channel registration.
type Registered = Result<(usize, u16), RecorderError>;

/// What goes through the queue to the writer thread.
enum Command {
    /// Register a topic; answered on `reply`.
    Channel {
        type_name: &'static str,
        schema: String,
        topic: String,
        reply: SyncSender<Registered>,
    },
    Message(Encoded),
    /// Write the summary and stop: sent by [`RecorderThread::finish`] (and its drop).
    Finish,
    /// Stall the writer thread until `resume` yields (or disconnects): lets a test fill the queue
    /// deterministically. `paused` says the thread has stopped taking commands.
    #[cfg(test)]
    Pause {
        paused: SyncSender<()>,
        resume: Receiver<()>,
    },
}

/// One message, encoded by a handle.
struct Encoded {
    /// The channel's index into the recorder's topics and its MCAP id.
    index: usize,
    id: u16,
    log_time_ns: u64,
    cdr: Vec<u8>,
    /// Where the writer thread returns `cdr` once written: the sending handle's return queue.
    spent: SyncSender<Vec<u8>>,
}

/// Writes messages to a [`RecorderThread`]'s file from any thread, never waiting for the
/// writer thread.
///
/// Clone it for each thread that records (a handle is [`Send`], not [`Sync`]: each owns the
/// queue of its spent buffers). Cloning allocates that queue, so clone at start-up, not per
/// message.
pub struct RecorderHandle {
    commands: SyncSender<Command>,
    /// Buffers of this handle's messages that the writer thread has written, for reuse.
    spent: Receiver<Vec<u8>>,
    spent_sender: SyncSender<Vec<u8>>,
    shared: Arc<Shared>,
}

impl std::fmt::Debug for RecorderHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecorderHandle")
            .field("path", &self.shared.path)
            .field("dropped", &self.dropped())
            .field("failed", &self.is_failed())
            .finish_non_exhaustive()
    }
}

impl Clone for RecorderHandle {
    fn clone(&self) -> Self {
        Self::new(self.commands.clone(), self.shared.clone())
    }
}

impl RecorderHandle {
    fn new(commands: SyncSender<Command>, shared: Arc<Shared>) -> Self {
        // No more of a handle's buffers can be in flight than the queue holds (plus the one
        // being written, which the writer frees if this is full).
        let (spent_sender, spent) = sync_channel(shared.queue_capacity);
        Self { commands, spent, spent_sender, shared }
    }

    /// Registers `topic` for messages of type `M`, as [`McapRecorder::channel`] does. Waits
    /// for the writer thread to answer, behind the messages queued before it: register at
    /// start-up, not on a control thread. The channel works with every handle of this
    /// recording.
    pub fn channel<M: Message>(&self, topic: &str) -> Result<Channel<M>, RecorderError> {
        let (reply, answer) = sync_channel(1);
        let command = Command::Channel {
            type_name: M::TYPE,
            schema: M::schema(),
            topic: topic.to_owned(),
            reply,
        };
        self.commands.send(command).map_err(|_| self.shared.stopped())?;
        let (index, id) = answer.recv().map_err(|_| self.shared.stopped())??;
        Ok(Channel {
            recorder: self.shared.recorder,
            index,
            id,
            topic: topic.to_owned(),
            message: PhantomData,
        })
    }

    /// Queues `message` on `channel`, logged (and published) at `log_time_ns` nanoseconds on
    /// the recording's clock, without waiting: if it cannot be queued it is dropped, counted
    /// and the reason returned. The message is encoded here, into a buffer the writer thread
    /// handed back; this allocates only if there is none (see [`Self::reserve`]) or the
    /// message is larger than the buffer.
    pub fn write<M: Message>(
        &self,
        channel: &Channel<M>,
        log_time_ns: u64,
        message: &M,
    ) -> Result<(), Dropped> {
        let queued = self.queue(channel, log_time_ns, message);
        if queued.is_err() {
            self.shared.count_drop();
        }
        queued
    }

    fn queue<M: Message>(
        &self,
        channel: &Channel<M>,
        log_time_ns: u64,
        message: &M,
    ) -> Result<(), Dropped> {
        if channel.recorder != self.shared.recorder {
            return Err(Dropped::ForeignChannel);
        }
        if self.shared.failed.load(Ordering::Relaxed) {
            return Err(Dropped::Failed);
        }
        let mut cdr = CdrWriter::from_buffer(self.spent.try_recv().unwrap_or_default());
        message.write(&mut cdr);
        let encoded = Encoded {
            index: channel.index,
            id: channel.id,
            log_time_ns,
            cdr: cdr.into_bytes(),
            spent: self.spent_sender.clone(),
        };
        match self.commands.try_send(Command::Message(encoded)) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(command)) => {
                if let Command::Message(encoded) = command {
                    // Keep the buffer for the next message; the queue of spent buffers has
                    // room for every buffer this handle can have out.
                    let _ = self.spent_sender.try_send(encoded.cdr);
                }
                Err(Dropped::QueueFull)
            }
            Err(TrySendError::Disconnected(_)) => Err(Dropped::Stopped),
        }
    }

    /// Allocates up to `buffers` message buffers of `bytes` each (encapsulation header
    /// included: [`Message::to_cdr`]'s length) for this handle's later writes, so that
    /// [`Self::write`] allocates nothing even while the writer thread is behind: call it at
    /// start-up from the thread that will write, with as many buffers as messages may be in
    /// flight (at most the queue's capacity, which is also the most a handle keeps) and the
    /// largest message's size.
    pub fn reserve(&self, buffers: usize, bytes: usize) {
        for _ in 0..buffers.min(self.shared.queue_capacity) {
            if self.spent_sender.try_send(Vec::with_capacity(bytes)).is_err() {
                break; // Holds as many as it can already.
            }
        }
    }

    /// Messages dropped so far by every handle of this recording and by its writer thread.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Whether writing the file has failed (a disk full, say): every later message is dropped,
    /// and [`RecorderThread::finish`] returns the error. Cheap enough to poll from a control
    /// loop that wants to report it at once.
    pub fn is_failed(&self) -> bool {
        self.shared.failed.load(Ordering::Relaxed)
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.shared.path
    }
}

/// An [`McapRecorder`] on its own thread (named [`RecorderThread::THREAD_NAME`]), written to
/// through [`RecorderHandle`]s.
///
/// The writer thread flushes every [`RecorderOptions::flush_every`], so a process that dies
/// leaves a file whose complete chunks a streaming reader recovers. End with
/// [`RecorderThread::finish`], which writes the summary; dropping the recorder finishes too
/// (reporting nothing), so that an early return or a panic unwinding through its owner still
/// leaves a complete file. For SIGINT and SIGTERM, see [`super::shutdown_flag`].
pub struct RecorderThread {
    commands: SyncSender<Command>,
    shared: Arc<Shared>,
    /// `None` once finished.
    thread: Option<JoinHandle<Result<RecordingSummary, RecorderError>>>,
}

impl std::fmt::Debug for RecorderThread {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecorderThread")
            .field("path", &self.shared.path)
            .field("dropped", &self.dropped())
            .finish_non_exhaustive()
    }
}

impl RecorderThread {
    /// The writer thread's name, as `top -H` and debuggers show it (15 bytes, Linux's limit).
    pub const THREAD_NAME: &'static str = "tandem-recorder";

    /// Creates (or truncates, unless [`RecorderOptions::create_new`]) the file at `path`, on the
    /// calling thread so that failing to create it is reported here, and starts the writer
    /// thread.
    pub fn spawn(path: impl AsRef<Path>, options: RecorderOptions) -> Result<Self, RecorderError> {
        Self::start(Self::create(path.as_ref(), options)?, options)
    }

    fn create(path: &Path, options: RecorderOptions) -> Result<McapRecorder, RecorderError> {
        match options.create_new {
            true => McapRecorder::create_new(path),
            false => McapRecorder::create(path),
        }
    }

    /// Gives `recorder` its own thread, as [`Self::spawn`] does with the file it creates: for a
    /// recording that starts with more than channels (metadata, a live view:
    /// [`McapRecorder::metadata`], [`McapRecorder::live`]). `options.create_new` is not used
    /// (the file exists already).
    pub fn start(recorder: McapRecorder, options: RecorderOptions) -> Result<Self, RecorderError> {
        let shared = Arc::new(Shared {
            path: recorder.path().to_owned(),
            recorder: recorder.id,
            queue_capacity: options.queue_capacity.max(1),
            dropped: AtomicU64::new(0),
            failed: AtomicBool::new(false),
        });
        let (commands, queue) = sync_channel(shared.queue_capacity);
        let writer = Writer {
            recorder,
            queue,
            shared: shared.clone(),
            flush_every: options.flush_every,
            sync: options.sync,
            error: None,
            unflushed: false,
        };
        let thread = std::thread::Builder::new()
            .name(Self::THREAD_NAME.to_owned())
            .spawn(move || writer.run())
            .map_err(|source| RecorderError::Spawn { path: shared.path.clone(), source })?;
        Ok(Self { commands, shared, thread: Some(thread) })
    }

    /// A new handle for writing, one per recording thread.
    pub fn handle(&self) -> RecorderHandle {
        RecorderHandle::new(self.commands.clone(), self.shared.clone())
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.shared.path
    }

    /// Messages dropped so far ([`RecorderHandle::dropped`]).
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Writes every message queued so far, then the summary and index, stops the writer
    /// thread and reports what the file holds, drops included. Waits for the disk. A write
    /// that failed earlier on the writer thread is returned here (the first error, if several).
    ///
    /// Handles outliving the recording drop their messages as [`Dropped::Stopped`]; a message
    /// queued by another thread in the instant the writer thread stops may be lost uncounted.
    pub fn finish(mut self) -> Result<RecordingSummary, RecorderError> {
        match self.thread.take() {
            Some(thread) => self.stop(thread),
            None => Err(self.shared.stopped()),
        }
    }

    fn stop(
        &self,
        thread: JoinHandle<Result<RecordingSummary, RecorderError>>,
    ) -> Result<RecordingSummary, RecorderError> {
        // Queued behind every message sent so far. Failing to send means the thread is gone
        // already; joining says how it ended.
        let _ = self.commands.send(Command::Finish);
        let mut summary = thread.join().map_err(|_| self.shared.stopped())??;
        summary.dropped = self.dropped();
        Ok(summary)
    }
}

impl Drop for RecorderThread {
    /// Finishes the file if [`RecorderThread::finish`] was not called, ignoring errors.
    fn drop(&mut self) {
        if let Some(thread) = self.thread.take() {
            let _ = self.stop(thread);
        }
    }
}

/// The writer thread's state.
struct Writer {
    recorder: McapRecorder,
    queue: Receiver<Command>,
    shared: Arc<Shared>,
    flush_every: Duration,
    sync: bool,
    /// The first error; once set, nothing more is written and every message is dropped.
    error: Option<RecorderError>,
    /// Whether a message was written since the last flush: an idle recording does not flush.
    unflushed: bool,
}

impl Writer {
    fn run(mut self) -> Result<RecordingSummary, RecorderError> {
        // `None`: never (an interval too long to represent).
        let mut next_flush = Instant::now().checked_add(self.flush_every);
        loop {
            let command = match next_flush {
                Some(deadline) => {
                    self.queue.recv_timeout(deadline.saturating_duration_since(Instant::now()))
                }
                None => self.queue.recv().map_err(|_| RecvTimeoutError::Disconnected),
            };
            match command {
                Ok(Command::Message(message)) => self.write(message),
                Ok(Command::Channel { type_name, schema, topic, reply }) => {
                    // The handle may have gone; then nobody needs the answer.
                    let _ = reply.send(self.recorder.register(type_name, || schema, &topic));
                }
                // Disconnected cannot happen while the RecorderThread holds a sender, which it
                // drops only after sending Finish; treated the same for robustness.
                Ok(Command::Finish) | Err(RecvTimeoutError::Disconnected) => break,
                #[cfg(test)]
                Ok(Command::Pause { paused, resume }) => {
                    let _ = paused.send(());
                    let _ = resume.recv();
                }
                Err(RecvTimeoutError::Timeout) => {}
            }
            // Checked after every command too, so that a steady stream of messages, which
            // never lets recv_timeout time out, still flushes on time.
            if let Some(deadline) = next_flush
                && Instant::now() >= deadline
            {
                self.flush();
                next_flush = Instant::now().checked_add(self.flush_every);
            }
        }
        self.finish()
    }

    fn write(&mut self, message: Encoded) {
        let Encoded { index, id, log_time_ns, cdr, spent } = message;
        if self.error.is_some() {
            self.shared.count_drop();
        } else {
            match self.recorder.write_encoded(index, id, log_time_ns, &cdr) {
                Ok(()) => self.unflushed = true,
                Err(error) => {
                    self.shared.count_drop();
                    self.fail(error);
                }
            }
        }
        // If the handle is gone (or, impossibly, its queue is full), the buffer is freed here.
        let _ = spent.try_send(cdr);
    }

    fn flush(&mut self) {
        if self.unflushed && self.error.is_none() {
            let flushed = self.recorder.flush();
            let synced = flushed.and_then(|()| match self.sync {
                true => self.recorder.sync(),
                false => Ok(()),
            });
            match synced {
                Ok(()) => self.unflushed = false,
                Err(error) => self.fail(error),
            }
        }
    }

    /// Keeps the first error and tells the handles to stop queueing. Nothing is retried: after
    /// a failed write the MCAP writer's state is unknown, and a disk that filled up rarely
    /// empties by itself.
    fn fail(&mut self, error: RecorderError) {
        self.shared.failed.store(true, Ordering::Relaxed);
        self.error.get_or_insert(error);
    }

    fn finish(self) -> Result<RecordingSummary, RecorderError> {
        let Self { recorder, queue, shared, error, .. } = self;
        // Whatever is still queued came after Finish, from other threads' handles: counted as
        // dropped (registrations see their reply channel close: Stopped).
        while let Ok(command) = queue.try_recv() {
            if let Command::Message(_) = command {
                shared.count_drop();
            }
        }
        drop(queue);
        // Finished even after an error, in case the file can still take its summary; the
        // first error is what matters.
        let finished = recorder.finish();
        match error {
            Some(error) => Err(error),
            None => finished,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::sensor_msgs::Imu;

    #[test]
    fn a_full_queue_drops_and_counts_without_blocking() {
        let path = std::env::temp_dir()
            .join(format!("tandem-shared-queue-full-{}.mcap", std::process::id()));
        let options =
            RecorderOptions { queue_capacity: 2, flush_every: Duration::MAX, ..Default::default() };
        let recorder = RecorderThread::spawn(&path, options).unwrap();
        let handle = recorder.handle();
        let imu = handle.channel::<Imu>("/imu").unwrap();

        // Once the writer thread reports itself paused, it has taken the pause off the queue,
        // which is then empty and stays unread: exactly two messages fit.
        let (paused_sender, paused) = sync_channel(1);
        let (resume, resume_receiver) = sync_channel(1);
        recorder
            .commands
            .send(Command::Pause { paused: paused_sender, resume: resume_receiver })
            .unwrap();
        paused.recv().unwrap();
        assert_eq!(handle.write(&imu, 1, &Imu::default()), Ok(()));
        assert_eq!(handle.write(&imu, 2, &Imu::default()), Ok(()));
        for t in 3..8 {
            assert_eq!(handle.write(&imu, t, &Imu::default()), Err(Dropped::QueueFull));
        }
        assert_eq!(handle.dropped(), 5);
        assert_eq!(recorder.dropped(), 5);

        resume.send(()).unwrap();
        let summary = recorder.finish().unwrap();
        assert_eq!(summary.total_messages(), 2);
        assert_eq!(summary.dropped, 5);
        assert_eq!(handle.write(&imu, 9, &Imu::default()), Err(Dropped::Stopped));
        assert_eq!(handle.dropped(), 6, "drops after finishing still count on the handle");

        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let times: Vec<u64> =
            mcap::MessageStream::new(&bytes).unwrap().map(|m| m.unwrap().log_time).collect();
        assert_eq!(times, [1, 2], "the queued messages, not the dropped ones");
    }
}
