//! `unitree_api`: the request and response of Unitree's RPC over DDS, laid out as the Go2 SDK's
//! IDL defines them. A client publishes a [`Request`] on `rt/api/<service>/request` and matches
//! the [`Response`]s on `rt/api/<service>/response` by [`RequestIdentity::id`]
//! ([`crate::go2::request_topic`], [`crate::go2::response_topic`]).

use super::{Definition, Message};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `unitree_api/msg/RequestIdentity`: which call this is, and of which API.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct RequestIdentity {
    /// Unique per call (the Python SDK uses a monotonic clock's nanoseconds); the response
    /// carries it back.
    pub id: i64,
    /// The API called, e.g. [`crate::go2::MOTION_SWITCHER_RELEASE_MODE`].
    pub api_id: i64,
}

impl Message for RequestIdentity {
    const TYPE: &'static str = "unitree_api/msg/RequestIdentity";
    const DEFINITION: &'static str = "int64 id\nint64 api_id\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write(self.id);
        w.write(self.api_id);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { id: r.read()?, api_id: r.read()? })
    }
}

/// `unitree_api/msg/RequestLease`: the lease the call holds; 0 for none.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct RequestLease {
    /// The lease; the SDK's clients send 0.
    pub id: i64,
}

impl Message for RequestLease {
    const TYPE: &'static str = "unitree_api/msg/RequestLease";
    const DEFINITION: &'static str = "int64 id\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write(self.id);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { id: r.read()? })
    }
}

/// `unitree_api/msg/RequestPolicy`: how the service should treat the call.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct RequestPolicy {
    /// Priority; the SDK's clients send 0.
    pub priority: i32,
    /// True if the caller wants no response.
    pub noreply: bool,
}

impl Message for RequestPolicy {
    const TYPE: &'static str = "unitree_api/msg/RequestPolicy";
    const DEFINITION: &'static str = "int32 priority\nbool noreply\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write(self.priority);
        w.write(self.noreply);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { priority: r.read()?, noreply: r.read()? })
    }
}

/// `unitree_api/msg/RequestHeader`: a call's identity, lease and policy.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct RequestHeader {
    /// Which call, of which API.
    pub identity: RequestIdentity,
    /// The lease held.
    pub lease: RequestLease,
    /// How to treat the call.
    pub policy: RequestPolicy,
}

impl Message for RequestHeader {
    const TYPE: &'static str = "unitree_api/msg/RequestHeader";
    const DEFINITION: &'static str =
        "RequestIdentity identity\nRequestLease lease\nRequestPolicy policy\n";
    const FIELD_TYPES: &'static [Definition] = &[
        Definition::of::<RequestIdentity>(),
        Definition::of::<RequestLease>(),
        Definition::of::<RequestPolicy>(),
    ];

    fn write(&self, w: &mut CdrWriter) {
        self.identity.write(w);
        self.lease.write(w);
        self.policy.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            identity: RequestIdentity::read(r)?,
            lease: RequestLease::read(r)?,
            policy: RequestPolicy::read(r)?,
        })
    }
}

/// `unitree_api/msg/Request`: one call to a service.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash)]
pub struct Request {
    /// The call's identity, lease and policy.
    pub header: RequestHeader,
    /// The arguments as JSON, e.g. `{}` or `{"name": "normal"}`.
    pub parameter: String,
    /// Binary arguments; empty for the sport and motion switcher services.
    pub binary: Vec<u8>,
}

impl Message for Request {
    const TYPE: &'static str = "unitree_api/msg/Request";
    const DEFINITION: &'static str = "RequestHeader header\nstring parameter\nuint8[] binary\n";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<RequestHeader>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_string(&self.parameter);
        w.write_sequence(&self.binary);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: RequestHeader::read(r)?,
            parameter: r.read_string()?,
            binary: r.read_sequence()?,
        })
    }
}

/// `unitree_api/msg/ResponseStatus`: whether the call succeeded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct ResponseStatus {
    /// 0 on success, otherwise an error code.
    pub code: i32,
}

impl Message for ResponseStatus {
    const TYPE: &'static str = "unitree_api/msg/ResponseStatus";
    const DEFINITION: &'static str = "int32 code\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write(self.code);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { code: r.read()? })
    }
}

/// `unitree_api/msg/ResponseHeader`: which call this answers, and how it went.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct ResponseHeader {
    /// The request's identity, echoed; a response whose `api_id` is not the request's is not its
    /// answer.
    pub identity: RequestIdentity,
    /// The outcome.
    pub status: ResponseStatus,
}

impl Message for ResponseHeader {
    const TYPE: &'static str = "unitree_api/msg/ResponseHeader";
    const DEFINITION: &'static str = "RequestIdentity identity\nResponseStatus status\n";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<RequestIdentity>(), Definition::of::<ResponseStatus>()];

    fn write(&self, w: &mut CdrWriter) {
        self.identity.write(w);
        self.status.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { identity: RequestIdentity::read(r)?, status: ResponseStatus::read(r)? })
    }
}

/// `unitree_api/msg/Response`: a service's answer to one [`Request`].
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash)]
pub struct Response {
    /// The call answered, and its outcome.
    pub header: ResponseHeader,
    /// The result as JSON, e.g. `{"form": "0", "name": ""}` from the motion switcher's CheckMode.
    pub data: String,
    /// Binary results.
    pub binary: Vec<u8>,
}

impl Message for Response {
    const TYPE: &'static str = "unitree_api/msg/Response";
    const DEFINITION: &'static str = "ResponseHeader header\nstring data\nuint8[] binary\n";
    const FIELD_TYPES: &'static [Definition] = &[Definition::of::<ResponseHeader>()];

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_string(&self.data);
        w.write_sequence(&self.binary);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: ResponseHeader::read(r)?,
            data: r.read_string()?,
            binary: r.read_sequence()?,
        })
    }
}
