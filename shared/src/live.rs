//! The live view (`--live`): a recording's messages served to Foxglove as they are written, over
//! Foxglove's WebSocket protocol (its own SDK, the `foxglove` crate), with the same topics,
//! schemas and bytes as the MCAP file.
//!
//! [`LiveServer::start`] opens the server; [`crate::recorder::McapRecorder::live`] attaches its
//! [`LiveSink`] to a recording, which then advertises each of its channels (topic, `ros2msg`
//! schema, `cdr` encoding) and publishes each message it writes, at the message's log time. The recording stays the one MCAP
//! writer: the server writes no file of its own.
//!
//! What it never does:
//!
//! * **Slow the writer.** A message is published only while a client is subscribed to its
//!   channel; it is then copied into a reused buffer and handed to the server's own thread
//!   (`tandem-live`) through a bounded queue with `try_send`. A full queue drops the message and
//!   counts it ([`LiveServer::dropped`]). Beyond it, the SDK keeps a bounded backlog per client
//!   and drops a slow client's oldest messages.
//! * **Take anything from a client.** The server advertises no capability: a client cannot
//!   publish, call services, read or set parameters or fetch assets, and the SDK answers every
//!   such request with an error status.
//! * **Listen beyond the machine in the clear.** [`LiveOptions::address`] defaults to loopback;
//!   any other address needs [`LiveOptions::tls`] and then only accepts `wss://`. TLS
//!   authenticates the server to its viewers, not viewers to it: anyone who reaches the port can
//!   watch. Prefer loopback and an SSH tunnel on a shared network.

use foxglove::websocket::{ChannelView, Client, ServerListener, TlsIdentity};
use foxglove::{
    Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};
use std::collections::HashMap;
use std::net::{Ipv4Addr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

/// Where the live view listens, and how.
#[derive(Clone, PartialEq, Eq)]
pub struct LiveOptions {
    /// The address to listen on; port 0 picks a free one ([`LiveServer::url`] tells which).
    pub address: SocketAddr,
    /// The server's certificate and key, required for a non-loopback address.
    pub tls: Option<LiveTls>,
    /// The name the server gives itself to clients (Foxglove shows it).
    pub name: String,
}

impl std::fmt::Debug for LiveOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveOptions")
            .field("address", &self.address)
            .field("tls", &self.tls.is_some())
            .field("name", &self.name)
            .finish()
    }
}

impl LiveOptions {
    /// Foxglove's usual port.
    pub const DEFAULT_PORT: u16 = 8765;
    /// The default address: loopback, Foxglove's usual port.
    pub const DEFAULT_ADDRESS: SocketAddr =
        SocketAddr::new(std::net::IpAddr::V4(Ipv4Addr::LOCALHOST), Self::DEFAULT_PORT);
}

/// A PEM certificate and its PKCS#8 PEM key (what `tandem-leader pki issue` writes).
#[derive(Clone, PartialEq, Eq)]
pub struct LiveTls {
    /// The certificate, PEM.
    pub cert_pem: Vec<u8>,
    /// Its private key, PKCS#8 PEM.
    pub key_pem: Vec<u8>,
}

impl LiveTls {
    /// Reads a certificate and key from files, naming the one that cannot be read.
    pub fn read(cert: &std::path::Path, key: &std::path::Path) -> Result<Self, LiveError> {
        let read = |path: &std::path::Path| {
            std::fs::read(path).map_err(|source| LiveError::Read { path: path.to_owned(), source })
        };
        Ok(Self { cert_pem: read(cert)?, key_pem: read(key)? })
    }
}

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// A non-loopback address without a certificate.
    #[error(
        "--live {0}: serving beyond loopback needs TLS (a certificate and key); use a loopback \
         address and an SSH tunnel, or give the certificate"
    )]
    NeedsTls(SocketAddr),
    /// A certificate or key file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The server could not start: the port is taken, the certificate is not PEM, ...
    #[error("--live {address}: cannot start the Foxglove WebSocket server: {source}")]
    Start {
        /// The address.
        address: SocketAddr,
        /// The SDK's error.
        source: foxglove::FoxgloveError,
    },
    /// A channel could not be advertised.
    #[error("cannot advertise {topic} to the live view: {source}")]
    Channel {
        /// The topic.
        topic: String,
        /// The SDK's error.
        source: foxglove::FoxgloveError,
    },
    /// The publishing thread could not be started.
    #[error("cannot start the live view's thread: {0}")]
    Spawn(std::io::Error),
}

/// What the sink, the publishing thread and the server's listener count.
#[derive(Debug, Default)]
struct Counters {
    published: AtomicU64,
    dropped: AtomicU64,
    /// Channel subscriptions held by clients now.
    subscriptions: AtomicUsize,
}

impl ServerListener for Counters {
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        self.subscriptions.fetch_add(1, Ordering::Relaxed);
    }

    fn on_unsubscribe(&self, _client: Client, _channel: ChannelView) {
        self.subscriptions.fetch_sub(1, Ordering::Relaxed);
    }
}

/// The queue of spent buffers: its sending end (for the publishing thread) and its receiving
/// end (for the sink).
type BufferQueue = (SyncSender<Vec<u8>>, Receiver<Vec<u8>>);

/// One message on its way to the server.
struct Outgoing {
    channel: Arc<RawChannel>,
    log_time_ns: u64,
    bytes: Vec<u8>,
}

/// A running live view. Stopping it ([`LiveServer::stop`], or dropping it) closes every client's
/// connection.
pub struct LiveServer {
    context: Arc<Context>,
    handle: Option<WebSocketServerHandle>,
    url: String,
    queue: Option<SyncSender<Outgoing>>,
    spent: Option<BufferQueue>,
    counters: Arc<Counters>,
    thread: Option<JoinHandle<()>>,
    /// Shared with the sink, to tell whether it is gone.
    sink_token: Arc<()>,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("url", &self.url)
            .field("published", &self.published())
            .field("dropped", &self.dropped())
            .finish_non_exhaustive()
    }
}

impl LiveServer {
    /// Messages the queue to the publishing thread holds: a second of a follower's messages.
    pub const QUEUE_CAPACITY: usize = 4096;
    /// The publishing thread's name (15 bytes, Linux's limit).
    pub const THREAD_NAME: &'static str = "tandem-live";

    /// Starts the server: binds, and serves in the SDK's own runtime.
    pub fn start(options: &LiveOptions) -> Result<Self, LiveError> {
        let address = options.address;
        if !address.ip().is_loopback() && options.tls.is_none() {
            return Err(LiveError::NeedsTls(address));
        }
        let context = Context::new();
        let counters = Arc::new(Counters::default());
        let mut server = WebSocketServer::new()
            .context(&context)
            .name(options.name.clone())
            .bind(address.ip().to_string(), address.port())
            // Read-only: no client publishing, services, parameters, assets or playback.
            .capabilities([])
            .listener(counters.clone());
        if let Some(tls) = &options.tls {
            server =
                server.tls(TlsIdentity { cert: tls.cert_pem.clone(), key: tls.key_pem.clone() });
        }
        let handle =
            server.start_blocking().map_err(|source| LiveError::Start { address, source })?;
        let scheme = if options.tls.is_some() { "wss" } else { "ws" };
        let host = match address.ip() {
            std::net::IpAddr::V6(ip) => format!("[{ip}]"),
            ip => ip.to_string(),
        };
        let url = format!("{scheme}://{host}:{}", handle.port());
        let (queue, outgoing) = sync_channel::<Outgoing>(Self::QUEUE_CAPACITY);
        let (spent_sender, spent) = sync_channel::<Vec<u8>>(Self::QUEUE_CAPACITY);
        let thread = {
            let counters = counters.clone();
            let spent_sender = spent_sender.clone();
            std::thread::Builder::new()
                .name(Self::THREAD_NAME.to_owned())
                .spawn(move || publish(&outgoing, &spent_sender, &counters))
                .map_err(LiveError::Spawn)?
        };
        Ok(Self {
            context,
            handle: Some(handle),
            url,
            queue: Some(queue),
            spent: Some((spent_sender, spent)),
            counters,
            thread: Some(thread),
            sink_token: Arc::new(()),
        })
    }

    /// Where clients connect: `ws://HOST:PORT`, or `wss://` with TLS.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The sink to attach to one recording. A server has one: a second call returns `None`.
    pub fn sink(&mut self) -> Option<LiveSink> {
        let (spent_sender, spent) = self.spent.take()?;
        Some(LiveSink {
            context: self.context.clone(),
            queue: self.queue.clone()?,
            spent,
            spent_sender,
            channels: Vec::new(),
            schemas: HashMap::new(),
            counters: self.counters.clone(),
            _token: self.sink_token.clone(),
        })
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.handle.as_ref().map_or(0, |h| h.client_count())
    }

    /// Channel subscriptions the clients hold now: a run that waits for its viewer polls it.
    pub fn subscriptions(&self) -> usize {
        self.counters.subscriptions.load(Ordering::Relaxed)
    }

    /// Messages handed to the server so far.
    pub fn published(&self) -> u64 {
        self.counters.published.load(Ordering::Relaxed)
    }

    /// Messages dropped because the queue to the server was full.
    pub fn dropped(&self) -> u64 {
        self.counters.dropped.load(Ordering::Relaxed)
    }

    /// Stops serving and closes every connection. Called once the recording has finished
    /// (its sink dropped), it first hands the SDK every message still queued; otherwise the
    /// publishing thread is left to end with the sink.
    pub fn stop(mut self) {
        self.shut_down();
    }

    fn shut_down(&mut self) {
        self.queue = None;
        let sink_gone = self.spent.take().is_some() || self.sink_dropped();
        if let Some(thread) = self.thread.take()
            && sink_gone
        {
            let _ = thread.join();
        }
        if let Some(handle) = self.handle.take() {
            handle.stop().wait_blocking();
        }
    }

    /// Whether the sink handed out has been dropped.
    fn sink_dropped(&self) -> bool {
        Arc::strong_count(&self.sink_token) == 1
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shut_down();
    }
}

/// The publishing thread: hands each message to the SDK, which queues it for each subscribed
/// client, and returns the buffer for reuse.
fn publish(outgoing: &Receiver<Outgoing>, spent: &SyncSender<Vec<u8>>, counters: &Counters) {
    while let Ok(Outgoing { channel, log_time_ns, bytes }) = outgoing.recv() {
        channel.log_with_meta(&bytes, PartialMetadata::with_log_time(log_time_ns));
        counters.published.fetch_add(1, Ordering::Relaxed);
        let _ = spent.try_send(bytes);
    }
}

/// A recording's end of the live view: advertises its channels and publishes its messages
/// without ever waiting (see the module's documentation).
pub struct LiveSink {
    context: Arc<Context>,
    queue: SyncSender<Outgoing>,
    /// Buffers the publishing thread has finished with.
    spent: Receiver<Vec<u8>>,
    spent_sender: SyncSender<Vec<u8>>,
    /// Per recording channel (its index), the server's channel.
    channels: Vec<Arc<RawChannel>>,
    /// Per message type, its schema as advertised.
    schemas: HashMap<&'static str, Schema>,
    counters: Arc<Counters>,
    _token: Arc<()>,
}

impl std::fmt::Debug for LiveSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveSink").field("channels", &self.channels.len()).finish_non_exhaustive()
    }
}

impl LiveSink {
    /// Advertises the recording's next channel (index [`Self::channels`]): `topic`, of ROS 2
    /// type `type_name` (`sensor_msgs/msg/Imu`) with its `ros2msg` definition `schema`, as
    /// encapsulated CDR: what the MCAP file's channel and schema records say.
    pub(crate) fn advertise(
        &mut self,
        topic: &str,
        type_name: &'static str,
        schema: impl FnOnce() -> String,
    ) -> Result<(), LiveError> {
        let schema = self
            .schemas
            .entry(type_name)
            .or_insert_with(|| Schema::new(type_name, "ros2msg", schema().into_bytes()))
            .clone();
        let channel = self
            .context
            .channel_builder(topic)
            .message_encoding("cdr")
            .schema(schema)
            .build_raw()
            .map_err(|source| LiveError::Channel { topic: topic.to_owned(), source })?;
        self.channels.push(channel);
        Ok(())
    }

    /// Channels advertised so far.
    pub(crate) fn channels(&self) -> usize {
        self.channels.len()
    }

    /// Publishes the encoded message `cdr` of channel `index` at `log_time_ns`, if a client is
    /// subscribed to it: copied into a buffer the publishing thread returned (allocating only
    /// while none has come back) and queued without waiting; a full queue drops it, counted.
    pub(crate) fn publish(&self, index: usize, log_time_ns: u64, cdr: &[u8]) {
        let Some(channel) = self.channels.get(index) else { return };
        if !channel.has_sinks() {
            return;
        }
        let mut bytes = self.spent.try_recv().unwrap_or_default();
        bytes.clear();
        bytes.extend_from_slice(cdr);
        let outgoing = Outgoing { channel: channel.clone(), log_time_ns, bytes };
        match self.queue.try_send(outgoing) {
            Ok(()) => {}
            Err(TrySendError::Full(outgoing) | TrySendError::Disconnected(outgoing)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                let _ = self.spent_sender.try_send(outgoing.bytes);
            }
        }
    }
}
