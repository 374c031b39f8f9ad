//! Reading a flight log back, including one cut short by a crash.

use std::{collections::BTreeMap, path::Path};

use mcap::read::{LinearReader, MessageStream, Options};
use serde::de::DeserializeOwned;

use crate::LogError;

/// The bytes every MCAP file starts (and ends) with.
const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// One message: topic, log time (ns) and its JSON payload.
#[derive(Debug, Clone, PartialEq)]
pub struct LogMessage {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Log time (ns).
    pub t_ns: u64,
    /// The JSON payload.
    pub data: Vec<u8>,
}

impl LogMessage {
    /// Decode the payload.
    pub fn decode<T: DeserializeOwned>(&self) -> Result<T, LogError> {
        serde_json::from_slice(&self.data).map_err(|e| LogError::Decode(self.topic.clone(), e.to_string()))
    }
}

/// A flight log read into memory.
#[derive(Debug, Clone, Default)]
pub struct LogReader {
    /// Every readable message, in file order.
    pub messages: Vec<LogMessage>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Why reading stopped early, if it did (a file cut short by a crash ends like this).
    pub truncated: Option<String>,
}

impl LogReader {
    /// Read `path`. A damaged or truncated tail is not an error: everything before it is
    /// returned and `truncated` says why reading stopped. CRCs of complete chunks are checked;
    /// of a partial last chunk, what still decompresses is returned unchecked.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        let buf = std::fs::read(path).map_err(|e| LogError::Io(path.display().to_string(), e.to_string()))?;
        Self::from_bytes(&buf)
    }

    /// Read a log from memory.
    pub fn from_bytes(buf: &[u8]) -> Result<Self, LogError> {
        if !buf.starts_with(MAGIC) {
            return Err(LogError::Mcap("not an MCAP file (bad magic)".into()));
        }
        let options = Options::IgnoreEndMagic | Options::ValidateChunkCrcs;
        let mut out = Self::default();
        let stream = MessageStream::new_with_options(buf, options).map_err(|e| LogError::Mcap(e.to_string()))?;
        for m in stream {
            match m {
                Ok(m) => out.messages.push(LogMessage {
                    topic: m.channel.topic.clone(),
                    schema: m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                    t_ns: m.log_time,
                    data: m.data.into_owned(),
                }),
                Err(e) => {
                    out.truncated = Some(e.to_string());
                    break;
                }
            }
        }
        let records = LinearReader::new_with_options(buf, Options::IgnoreEndMagic.into())
            .map_err(|e| LogError::Mcap(e.to_string()))?;
        for r in records {
            match r {
                Ok(mcap::records::Record::Metadata(m)) => {
                    out.metadata.insert(m.name, m.metadata);
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
        Ok(out)
    }

    /// Messages on `topic`, in order.
    pub fn topic<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = &'a LogMessage> + 'a {
        self.messages.iter().filter(move |m| m.topic == topic)
    }

    /// Decode every message on `topic`.
    pub fn decode_all<T: DeserializeOwned>(&self, topic: &str) -> Result<Vec<T>, LogError> {
        self.topic(topic).map(|m| m.decode()).collect()
    }

    /// Log time of the last message (ns), if any.
    pub fn last_t_ns(&self) -> Option<u64> {
        self.messages.iter().map(|m| m.t_ns).max()
    }
}
