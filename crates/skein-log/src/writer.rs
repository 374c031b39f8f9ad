//! Writing a flight log: one MCAP file, zstd chunks with CRCs, closed at least once a second.

use std::{
    collections::{BTreeMap, HashMap},
    fs::File,
    io::BufWriter,
    path::{Path, PathBuf},
    time::{Duration, Instant},
};

use mcap::{Compression, WriteOptions, Writer, records::MessageHeader};
use serde::Serialize;

use crate::{LogError, SchemaId};

/// Chunks are closed at least this often (wall time), so a killed station loses at most
/// this much of its log.
pub const FLUSH_EVERY: Duration = Duration::from_secs(1);

/// An open flight log. A write error is kept, reported once by [`LogWriter::error`], and
/// turns later writes into no-ops: the flight goes on without its log.
pub struct LogWriter {
    path: PathBuf,
    writer: Option<Writer<BufWriter<File>>>,
    schemas: HashMap<SchemaId, u16>,
    channels: HashMap<String, (u16, u32)>,
    last_flush: Instant,
    error: Option<LogError>,
    messages: u64,
}

impl LogWriter {
    /// Create (or truncate) the file at `path`, creating its directory.
    pub fn create(path: &Path) -> Result<Self, LogError> {
        let io = |e: std::io::Error| LogError::Io(path.display().to_string(), e.to_string());
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let file = File::create(path).map_err(io)?;
        let writer = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            // Compress on the writing thread: worker threads would take cores from the solvers.
            .compression_threads(0)
            .profile("skein")
            .library(concat!("skein ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| LogError::Mcap(e.to_string()))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer: Some(writer),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            last_flush: Instant::now(),
            error: None,
            messages: 0,
        })
    }

    /// Where the log is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The first write error, if any (the log stopped there).
    pub fn error(&self) -> Option<&LogError> {
        self.error.as_ref()
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Write an MCAP metadata record.
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) {
        let record = mcap::records::Metadata { name: name.to_string(), metadata: entries };
        self.with_writer(|w| w.write_metadata(&record));
    }

    /// Write `msg` as JSON on `topic` (registered with `schema` on first use) at `t_ns`.
    pub fn write<T: Serialize>(&mut self, topic: &str, schema: SchemaId, t_ns: u64, msg: &T) {
        if self.writer.is_none() {
            return;
        }
        match serde_json::to_vec(msg) {
            Ok(data) => self.write_json(topic, schema, t_ns, &data),
            Err(e) => self.fail(LogError::Encode(topic.to_string(), e.to_string())),
        }
    }

    /// Write an already encoded JSON message.
    pub fn write_json(&mut self, topic: &str, schema: SchemaId, t_ns: u64, data: &[u8]) {
        if self.writer.is_none() {
            return;
        }
        let Some(channel_id) = self.channel(topic, schema) else { return };
        let Some(entry) = self.channels.get_mut(topic) else { return };
        entry.1 = entry.1.wrapping_add(1);
        let header = MessageHeader { channel_id, sequence: entry.1, log_time: t_ns, publish_time: t_ns };
        self.with_writer(|w| w.write_to_known_channel(&header, data));
        self.messages += 1;
        if self.last_flush.elapsed() >= FLUSH_EVERY {
            self.flush();
        }
    }

    /// Close the open chunk and push everything to the file.
    pub fn flush(&mut self) {
        self.last_flush = Instant::now();
        self.with_writer(|w| w.flush());
    }

    /// Finish the file (summary, indexes, end magic).
    pub fn finish(mut self) -> Result<u64, LogError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let Some(mut w) = self.writer.take() else { return Ok(self.messages) };
        w.finish().map_err(|e| LogError::Mcap(e.to_string()))?;
        Ok(self.messages)
    }

    fn channel(&mut self, topic: &str, schema: SchemaId) -> Option<u16> {
        if let Some((id, _)) = self.channels.get(topic) {
            return Some(*id);
        }
        let schema_id = match self.schemas.get(&schema) {
            Some(id) => *id,
            None => {
                let data = schema.json_schema().to_string();
                let id = self.with_writer(|w| w.add_schema(schema.name(), "jsonschema", data.as_bytes()))?;
                self.schemas.insert(schema, id);
                id
            }
        };
        let id = self.with_writer(|w| w.add_channel(schema_id, topic, "json", &BTreeMap::new()))?;
        self.channels.insert(topic.to_string(), (id, 0));
        Some(id)
    }

    fn with_writer<R>(&mut self, f: impl FnOnce(&mut Writer<BufWriter<File>>) -> mcap::McapResult<R>) -> Option<R> {
        let w = self.writer.as_mut()?;
        match f(w) {
            Ok(r) => Some(r),
            Err(e) => {
                self.fail(LogError::Mcap(e.to_string()));
                None
            }
        }
    }

    fn fail(&mut self, e: LogError) {
        if self.error.is_none() {
            self.error = Some(e);
        }
        // Stop writing without finishing the file: what was flushed stays readable.
        if let Some(w) = self.writer.take() {
            drop(w.into_inner());
        }
    }
}
