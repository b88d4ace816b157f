//! DDS, the Go2's own middleware, through RustDDS: a participant on one network interface and
//! domain, writers and readers of tandem's [`Message`] types on the robot's topics, and the
//! request/response calls of the robot's services ([`RpcClient`]).
//!
//! The bytes are tandem's own CDR codec's ([`crate::cdr`]): RustDDS carries them as they are
//! and writes the XCDR1 little-endian encapsulation (`00 01 00 00`) the robot's CycloneDDS
//! expects. Type names are the ROS 2 DDS mangling of the message's ROS type
//! ([`dds_type_name`]), e.g. `unitree_go::msg::dds_::LowCmd_`. QoS are the robot's: writers
//! RELIABLE (blocking at most 100 ms), KEEP_LAST(1), VOLATILE; readers BEST_EFFORT,
//! KEEP_LAST(1), VOLATILE, which matches any writer.
//!
//! Discovery: RustDDS multicasts SPDP on the chosen interface and also announces itself to the
//! well-known SPDP ports on 127.0.0.1, so participants on one host find each other on a
//! loopback without multicast.

use crate::cdr::{CdrError, CdrWriter, ENCAPSULATION_CDR_LE};
use crate::command::VelocityCommand;
use crate::msg::unitree_api::{Request, RequestHeader, RequestIdentity, RequestPolicy, Response};
use crate::msg::{Message, dds_type_name};
use rustdds::mio1::{Events, Interest, Poll, Token};
use rustdds::no_key::{Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter};
use rustdds::policy::{Durability, History};
use rustdds::{
    DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder,
    RepresentationIdentifier, TopicKind,
};
use std::marker::PhantomData;
use std::net::IpAddr;
use std::time::{Duration, Instant};

/// Why DDS failed.
#[derive(Debug, thiserror::Error)]
pub enum DdsError {
    /// The network interface does not exist or has no IPv4 address.
    #[error("network interface '{0}' not found, or it has no IPv4 address (see `ip addr`)")]
    NoInterface(String),
    /// RustDDS could not create the participant, a topic, a writer or a reader.
    #[error("DDS {what}: {message}")]
    Create {
        /// What was being made.
        what: String,
        /// RustDDS's message.
        message: String,
    },
    /// A sample could not be written.
    #[error("writing {topic}: {message}")]
    Write {
        /// The topic.
        topic: String,
        /// RustDDS's message.
        message: String,
    },
    /// A sample could not be read.
    #[error("reading {topic}: {message}")]
    Read {
        /// The topic.
        topic: String,
        /// What went wrong.
        message: String,
    },
    /// A sample's bytes are not the topic's type.
    #[error("{topic}: {source}")]
    Decode {
        /// The topic.
        topic: String,
        /// The codec's error.
        source: CdrError,
    },
    /// A thread could not start.
    #[error("cannot start a thread: {0}")]
    Thread(String),
}

/// Where to talk DDS.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DdsConfig {
    /// The domain: 0 on a real Go2, 1 for a simulated one.
    pub domain: u16,
    /// The one network interface to use, or every interface. RustDDS then multicasts,
    /// and tells its peers to reach it, only on that interface's IPv4 addresses; its unicast
    /// sockets still listen on every address (no peer learns of the others), and the kernel
    /// routes what it sends to a peer.
    pub interface: Option<String>,
}

/// A sample as RustDDS carries it: the CDR body after the encapsulation header.
#[derive(Debug, Clone)]
struct Raw {
    encoding: RepresentationIdentifier,
    body: rustdds::bytes::Bytes,
}

/// Hands RustDDS the bytes tandem's codec made, and back.
struct RawAdapter;

impl SerializerAdapter<Raw> for RawAdapter {
    type Error = std::io::Error;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &Raw) -> Result<rustdds::bytes::Bytes, Self::Error> {
        Ok(value.body.clone())
    }
}

static ENCODINGS: [RepresentationIdentifier; 1] = [RepresentationIdentifier::CDR_LE];

impl DeserializerAdapter<Raw> for RawAdapter {
    type Error = std::io::Error;
    type Decoded = Raw;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &ENCODINGS
    }
    fn transform_decoded(decoded: Raw) -> Raw {
        decoded
    }
}

#[derive(Clone)]
struct RawDecoder;

impl<'de> Decode<'de, Raw> for RawDecoder {
    type Error = std::io::Error;
    fn decode_bytes(
        self,
        input: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<Raw, Self::Error> {
        Ok(Raw { encoding, body: rustdds::bytes::Bytes::copy_from_slice(input) })
    }
}

impl DefaultDecoder<Raw> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: Self::Decoder = RawDecoder;
}

/// The robot's writer QoS.
fn writer_qos() -> QosPolicies {
    QosPolicyBuilder::new()
        .reliable(rustdds::Duration::from_millis(100))
        .history(History::KeepLast { depth: 1 })
        .durability(Durability::Volatile)
        .build()
}

/// The robot's reader QoS.
fn reader_qos() -> QosPolicies {
    QosPolicyBuilder::new()
        .best_effort()
        .history(History::KeepLast { depth: 1 })
        .durability(Durability::Volatile)
        .build()
}

fn create(what: impl Into<String>) -> impl FnOnce(rustdds::dds::CreateError) -> DdsError {
    let what = what.into();
    move |e| DdsError::Create { what, message: e.to_string() }
}

/// The IPv4 addresses of interface `name`.
fn interface_addresses(name: &str) -> Result<Vec<IpAddr>, DdsError> {
    let addresses: Vec<IpAddr> = netdev::get_interfaces()
        .into_iter()
        .filter(|interface| interface.name == name)
        .flat_map(|interface| interface.ipv4.into_iter().map(|net| IpAddr::V4(net.addr())))
        .collect();
    if addresses.is_empty() {
        return Err(DdsError::NoInterface(name.into()));
    }
    Ok(addresses)
}

/// One DDS participant.
pub struct Participant {
    participant: DomainParticipant,
}

impl Participant {
    /// Joins `config`'s domain on its interface.
    pub fn new(config: &DdsConfig) -> Result<Self, DdsError> {
        let mut builder = DomainParticipantBuilder::new(config.domain);
        if let Some(name) = &config.interface {
            builder = builder.with_only_networks(interface_addresses(name)?);
        }
        let participant = builder.build().map_err(|e| DdsError::Create {
            what: format!("participant on domain {}", config.domain),
            message: e.to_string(),
        })?;
        Ok(Self { participant })
    }

    fn topic<M: Message>(&self, name: &str, qos: &QosPolicies) -> Result<rustdds::Topic, DdsError> {
        self.participant
            .create_topic(name.into(), dds_type_name(M::TYPE), qos, TopicKind::NoKey)
            .map_err(create(format!("topic {name}")))
    }

    /// A writer of `M` on `topic`.
    pub fn writer<M: Message>(&self, topic: &str) -> Result<Writer<M>, DdsError> {
        let qos = writer_qos();
        let dds_topic = self.topic::<M>(topic, &qos)?;
        let publisher = self
            .participant
            .create_publisher(&qos)
            .map_err(create(format!("publisher of {topic}")))?;
        let writer = publisher
            .create_datawriter_no_key::<Raw, RawAdapter>(&dds_topic, Some(qos))
            .map_err(create(format!("writer of {topic}")))?;
        Ok(Writer { writer, topic: topic.into(), buffer: CdrWriter::new(), _message: PhantomData })
    }

    /// A reader of `M` on `topic`.
    pub fn reader<M: Message>(&self, topic: &str) -> Result<Reader<M>, DdsError> {
        let qos = reader_qos();
        let dds_topic = self.topic::<M>(topic, &qos)?;
        let subscriber = self
            .participant
            .create_subscriber(&qos)
            .map_err(create(format!("subscriber of {topic}")))?;
        let mut reader = subscriber
            .create_datareader_no_key::<Raw, RawAdapter>(&dds_topic, Some(qos))
            .map_err(create(format!("reader of {topic}")))?;
        let poll = Poll::new().map_err(|e| DdsError::Create {
            what: format!("poll of {topic}"),
            message: e.to_string(),
        })?;
        poll.registry().register(&mut reader, Token(0), Interest::READABLE).map_err(|e| {
            DdsError::Create { what: format!("poll of {topic}"), message: e.to_string() }
        })?;
        Ok(Reader {
            reader,
            poll,
            events: Events::with_capacity(4),
            topic: topic.into(),
            _message: PhantomData,
        })
    }
}

/// Writes `M` samples on one topic.
pub struct Writer<M> {
    writer: rustdds::no_key::DataWriter<Raw, RawAdapter>,
    topic: String,
    buffer: CdrWriter,
    _message: PhantomData<fn(&M)>,
}

impl<M: Message> Writer<M> {
    /// Encodes and writes one sample. The encoding reuses one buffer; the sample RustDDS keeps
    /// (until a reliable reader has it) is a copy of its own, the one allocation per write.
    pub fn write(&mut self, message: &M) -> Result<(), DdsError> {
        self.buffer.clear();
        message.write(&mut self.buffer);
        let body = &self.buffer.as_bytes()[ENCAPSULATION_CDR_LE.len()..];
        let sample = Raw {
            encoding: RepresentationIdentifier::CDR_LE,
            body: rustdds::bytes::Bytes::copy_from_slice(body),
        };
        self.writer
            .write(sample, None)
            .map_err(|e| DdsError::Write { topic: self.topic.clone(), message: e.to_string() })
    }
}

/// Reads `M` samples from one topic.
pub struct Reader<M> {
    reader: rustdds::no_key::DataReader<Raw, RawAdapter>,
    poll: Poll,
    events: Events,
    topic: String,
    _message: PhantomData<fn() -> M>,
}

impl<M: Message> Reader<M> {
    /// The next sample if one has come, without waiting.
    pub fn take(&mut self) -> Result<Option<M>, DdsError> {
        let sample = self
            .reader
            .take_next_sample()
            .map_err(|e| DdsError::Read { topic: self.topic.clone(), message: e.to_string() })?;
        let Some(sample) = sample else { return Ok(None) };
        let raw = sample.into_value();
        let mut bytes = Vec::with_capacity(4 + raw.body.len());
        bytes.extend_from_slice(&raw.encoding.to_bytes());
        bytes.extend_from_slice(&[0, 0]);
        bytes.extend_from_slice(&raw.body);
        M::from_cdr(&bytes)
            .map(Some)
            .map_err(|source| DdsError::Decode { topic: self.topic.clone(), source })
    }

    /// The next sample, waiting at most `timeout` for one.
    pub fn wait(&mut self, timeout: Duration) -> Result<Option<M>, DdsError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(message) = self.take()? {
                return Ok(Some(message));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            // Edge-triggered: a wake-up means samples came; `take` drains them one by one.
            self.poll.poll(&mut self.events, Some(left)).map_err(|e| DdsError::Read {
                topic: self.topic.clone(),
                message: e.to_string(),
            })?;
        }
    }
}

/// Why a service call failed.
#[derive(Debug, thiserror::Error)]
pub enum RpcError {
    /// DDS.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// No response in time.
    #[error("{service} did not answer API {api_id} within {timeout_s} s")]
    Timeout {
        /// The service.
        service: String,
        /// The call.
        api_id: i64,
        /// How long it waited [s].
        timeout_s: f64,
    },
    /// The service answered with an error code.
    #[error("{service} answered API {api_id} with status {code}")]
    Status {
        /// The service.
        service: String,
        /// The call.
        api_id: i64,
        /// The code (0 is success).
        code: i32,
    },
    /// The answer's data is not what the call returns.
    #[error("malformed answer: {0}")]
    Malformed(String),
}

/// Calls one of the robot's services (`rt/api/<service>/request` and `…/response`): each
/// request carries a fresh identity, and only the response with that identity and API id
/// answers it.
pub struct RpcClient {
    service: String,
    requests: Writer<Request>,
    responses: Reader<Response>,
    next_id: i64,
}

impl RpcClient {
    /// A client of `service` on `participant`.
    pub fn new(participant: &Participant, service: &str) -> Result<Self, DdsError> {
        let requests = participant.writer(&crate::go2::request_topic(service))?;
        let responses = participant.reader(&crate::go2::response_topic(service))?;
        // Identities unique across restarts of the caller, as the vendor's clients make them.
        let next_id = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(1, |d| d.as_nanos() as i64);
        Ok(Self { service: service.into(), requests, responses, next_id })
    }

    /// Calls `api_id` with the JSON `parameter` without waiting: the request, with a fresh
    /// identity, asks for no answer (`noreply`) and is written once. For a stream of calls in
    /// which each supersedes the last (the sport service's Move at the command rate): a request
    /// lost before the service matched, or on the way, is made good by the next.
    pub fn send(&mut self, api_id: i64, parameter: &str) -> Result<(), DdsError> {
        self.next_id += 1;
        let request = Request {
            header: RequestHeader {
                identity: RequestIdentity { id: self.next_id, api_id },
                policy: RequestPolicy { noreply: true, ..RequestPolicy::default() },
                ..RequestHeader::default()
            },
            parameter: parameter.into(),
            binary: Vec::new(),
        };
        self.requests.write(&request)
    }

    /// Calls `api_id` with the JSON `parameter`, waiting at most `timeout` for the answer; a
    /// non-zero status is an error.
    pub fn call(
        &mut self,
        api_id: i64,
        parameter: &str,
        timeout: Duration,
    ) -> Result<Response, RpcError> {
        self.next_id += 1;
        let id = self.next_id;
        let request = Request {
            header: RequestHeader {
                identity: RequestIdentity { id, api_id },
                ..RequestHeader::default()
            },
            parameter: parameter.into(),
            binary: Vec::new(),
        };
        let deadline = Instant::now() + timeout;
        // The service may not have matched our writer yet: the request goes out again until
        // an answer comes.
        let mut sent_at = None::<Instant>;
        loop {
            if sent_at.is_none_or(|at| at.elapsed() >= Duration::from_millis(200)) {
                self.requests.write(&request)?;
                sent_at = Some(Instant::now());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(RpcError::Timeout {
                    service: self.service.clone(),
                    api_id,
                    timeout_s: timeout.as_secs_f64(),
                });
            }
            let wait = left.min(Duration::from_millis(50));
            // Responses to others' calls, or malformed ones, are not ours.
            let Ok(Some(response)) = self.responses.wait(wait) else { continue };
            let identity = &response.header.identity;
            if identity.id != id || identity.api_id != api_id {
                continue;
            }
            let code = response.header.status.code;
            if code != 0 {
                return Err(RpcError::Status { service: self.service.clone(), api_id, code });
            }
            return Ok(response);
        }
    }
}

/// How long a service call made by these helpers waits for its answer.
pub const CALL_TIMEOUT: Duration = Duration::from_secs(2);

/// The motion switcher's active mode, `""` when none is (the vendor controller released):
/// CheckMode's `name`.
pub fn motion_switcher_mode(switcher: &mut RpcClient) -> Result<String, RpcError> {
    let response = switcher.call(crate::go2::MOTION_SWITCHER_CHECK_MODE, "{}", CALL_TIMEOUT)?;
    let data: serde_json::Value = serde_json::from_str(&response.data)
        .map_err(|e| RpcError::Malformed(format!("CheckMode data {:?}: {e}", response.data)))?;
    Ok(data.get("name").and_then(|name| name.as_str()).unwrap_or_default().to_owned())
}

/// The sport request for `command`: Move with the SDK's SportClient parameters (`x` forward
/// [m/s], `y` leftward [m/s], `z` yaw rate [rad/s], in the robot's base frame), or StopMove for
/// a command that is not finite, which is never sent.
pub fn sport_request(command: VelocityCommand) -> (i64, String) {
    if !command.is_finite() {
        return (crate::go2::SPORT_STOP_MOVE, "{}".to_owned());
    }
    let parameter = serde_json::json!({ "x": command.vx, "y": command.vy, "z": command.yaw_rate });
    (crate::go2::SPORT_MOVE, parameter.to_string())
}

/// The velocity a sport request asks for, as the robot reads it: Move's `x`, `y`, `z`,
/// StopMove's zero; `None` for another request, or a Move whose parameter is not three finite
/// numbers.
pub fn sport_command(request: &Request) -> Option<VelocityCommand> {
    match request.header.identity.api_id {
        crate::go2::SPORT_MOVE => {
            let p: serde_json::Value = serde_json::from_str(&request.parameter).ok()?;
            let axis = |name: &str| p.get(name).and_then(serde_json::Value::as_f64);
            let command = VelocityCommand { vx: axis("x")?, vy: axis("y")?, yaw_rate: axis("z")? };
            command.is_finite().then_some(command)
        }
        crate::go2::SPORT_STOP_MOVE => Some(VelocityCommand::STOP),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::unitree_api::RequestHeader;

    fn request(api_id: i64, parameter: &str) -> Request {
        let mut header = RequestHeader::default();
        header.identity.api_id = api_id;
        Request { header, parameter: parameter.into(), binary: Vec::new() }
    }

    #[test]
    fn a_move_reads_back_as_the_velocity_it_was_made_from() {
        let command = VelocityCommand { vx: 0.4, vy: -0.1, yaw_rate: 0.25 };
        let (api_id, parameter) = sport_request(command);
        assert_eq!(api_id, crate::go2::SPORT_MOVE);
        assert_eq!(sport_command(&request(api_id, &parameter)), Some(command));
        let stop = sport_request(VelocityCommand { vx: f64::NAN, ..command });
        assert_eq!(sport_command(&request(stop.0, &stop.1)), Some(VelocityCommand::STOP));
        assert_eq!(sport_command(&request(crate::go2::SPORT_MOVE, r#"{"x":1}"#)), None);
        assert_eq!(sport_command(&request(crate::go2::SPORT_DAMP, "{}")), None);
    }
}
