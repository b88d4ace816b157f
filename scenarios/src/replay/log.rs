//! Reading a recorded log in file order, each record with its byte offset, so that a bad or
//! cut-off file is reported where it goes wrong: MCAP's framing (an opcode, a 64-bit length, the
//! body) walked here, each record parsed and each chunk unpacked by the `mcap` crate.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Why a log cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Not an MCAP file.
    #[error("{} is not an MCAP file (it does not start with MCAP's magic bytes)", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The file ends inside a record: a recording cut off (a killed process, a full disk).
    #[error(
        "{} is truncated: the record at byte {offset} needs {needed} bytes, the file has {left} \
         more{}",
        path.display(),
        last.as_ref().map_or(String::new(), |(topic, ns)| format!(
            " (the last message read: {topic} at {:.6} s)",
            *ns as f64 * 1e-9
        ))
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Where the cut-off record starts.
        offset: u64,
        /// Its size, framing included.
        needed: u64,
        /// Bytes from there to the end.
        left: u64,
        /// The last message read before it, and its log time [ns].
        last: Option<(String, u64)>,
    },
    /// A record (or a chunk's contents) that does not parse.
    #[error("{}: the record at byte {offset}{}: {message}", path.display(), topic.as_ref().map_or(String::new(), |t| format!(" ({t})")))]
    Bad {
        /// The file.
        path: PathBuf,
        /// The record's offset (a chunk's, for a message inside one).
        offset: u64,
        /// The topic, when the bad record is a message of a known channel.
        topic: Option<String>,
        /// What is wrong.
        message: String,
    },
}

/// One message of the log.
pub struct LogMessage<'a> {
    /// Its topic.
    pub topic: &'a str,
    /// Its type's schema name (`tandem_msgs/msg/TickInput`).
    pub schema: &'a str,
    /// Its log time [ns].
    pub log_time: u64,
    /// Its bytes (encapsulated CDR).
    pub data: &'a [u8],
    /// The offset of the record holding it (its chunk's).
    pub offset: u64,
}

/// A channel's topic and schema name.
struct ChannelInfo {
    topic: String,
    schema: String,
}

const MAGIC: &[u8] = mcap::MAGIC;
use mcap::records::op;

/// A log's bytes, read whole.
pub struct Log {
    path: PathBuf,
    bytes: Vec<u8>,
}

impl Log {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Self, LogError> {
        let bytes = std::fs::read(path)
            .map_err(|source| LogError::Read { path: path.to_owned(), source })?;
        if !bytes.starts_with(MAGIC) {
            return Err(LogError::NotMcap { path: path.to_owned() });
        }
        Ok(Self { path: path.to_owned(), bytes })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The top-level records after the magic, each with its offset, opcode and body, up to the
    /// end of the data section; an error for one that runs past the file's end.
    fn records(&self) -> impl Iterator<Item = Result<(u64, u8, &[u8]), (u64, u64)>> {
        let bytes = &self.bytes;
        let mut at = MAGIC.len();
        let mut done = false;
        std::iter::from_fn(move || {
            if done || at >= bytes.len() {
                return None;
            }
            let offset = at as u64;
            let left = (bytes.len() - at) as u64;
            if left < 9 {
                done = true;
                return Some(Err((offset, 9)));
            }
            let opcode = bytes[at];
            let length = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().expect("8 bytes"));
            let needed = length.saturating_add(9);
            if needed > left {
                done = true;
                return Some(Err((offset, needed)));
            }
            let body = &bytes[at + 9..at + 9 + length as usize];
            at += needed as usize;
            if opcode == op::DATA_END || opcode == op::FOOTER {
                done = true;
            }
            Some(Ok((offset, opcode, body)))
        })
    }

    fn bad(&self, offset: u64, topic: Option<String>, message: impl std::fmt::Display) -> LogError {
        LogError::Bad { path: self.path.clone(), offset, topic, message: message.to_string() }
    }

    /// The metadata records, by name, in file order (a name may repeat: one per robot), up to
    /// where the file may be cut off.
    pub fn metadata(&self) -> Result<Vec<mcap::records::Metadata>, LogError> {
        let mut found = Vec::new();
        // A cut-off tail ends the search: [`Self::messages`] reports it, with the last message.
        for (offset, opcode, body) in self.records().map_while(Result::ok) {
            if opcode == op::METADATA {
                match mcap::read::parse_record(opcode, body) {
                    Ok(mcap::records::Record::Metadata(m)) => found.push(m),
                    Ok(_) => {}
                    Err(e) => return Err(self.bad(offset, None, e)),
                }
            }
        }
        Ok(found)
    }

    fn truncated(&self, offset: u64, needed: u64, last: Option<(String, u64)>) -> LogError {
        LogError::Truncated {
            path: self.path.clone(),
            offset,
            needed,
            left: self.bytes.len() as u64 - offset,
            last,
        }
    }

    /// Calls `visit` with every message in file order, with the topic and schema its channel
    /// names. Stops at the first error, `visit`'s included.
    pub fn messages<E: From<LogError>>(
        &self,
        mut visit: impl FnMut(&LogMessage<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut schemas: HashMap<u16, String> = HashMap::new();
        let mut channels: HashMap<u16, ChannelInfo> = HashMap::new();
        let mut last: Option<(String, u64)> = None;
        for record in self.records() {
            let (offset, opcode, body) =
                record.map_err(|(offset, needed)| self.truncated(offset, needed, last.clone()))?;
            if opcode == op::MESSAGE_INDEX {
                continue; // An index of the chunk before it: nothing new.
            }
            let record =
                mcap::read::parse_record(opcode, body).map_err(|e| self.bad(offset, None, e))?;
            let inner: Vec<mcap::records::Record<'_>> = match record {
                mcap::records::Record::Chunk { header, data } => {
                    mcap::read::ChunkReader::new(header, &data)
                        .and_then(|reader| reader.collect::<Result<Vec<_>, _>>())
                        .map_err(|e| self.bad(offset, None, format!("its chunk: {e}")))?
                        .into_iter()
                        .map(mcap::records::Record::into_owned)
                        .collect()
                }
                other => vec![other.into_owned()],
            };
            for record in inner {
                match record {
                    mcap::records::Record::Schema { header, .. } => {
                        schemas.insert(header.id, header.name);
                    }
                    mcap::records::Record::Channel(channel) => {
                        let schema = schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                        channels.insert(channel.id, ChannelInfo { topic: channel.topic, schema });
                    }
                    mcap::records::Record::Message { header, data } => {
                        let Some(channel) = channels.get(&header.channel_id) else {
                            return Err(self
                                .bad(
                                    offset,
                                    None,
                                    format!("a message of unknown channel {}", header.channel_id),
                                )
                                .into());
                        };
                        visit(&LogMessage {
                            topic: &channel.topic,
                            schema: &channel.schema,
                            log_time: header.log_time,
                            data: &data,
                            offset,
                        })?;
                        match &mut last {
                            Some((topic, time)) if *topic == channel.topic => {
                                *time = header.log_time
                            }
                            _ => last = Some((channel.topic.clone(), header.log_time)),
                        }
                    }
                    _ => {}
                }
            }
        }
        Ok(())
    }
}
