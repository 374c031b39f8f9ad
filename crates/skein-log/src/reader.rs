//! Reading a flight log back, including one cut short by a crash or damaged on disk.
//!
//! Records are parsed by [`crate::scan`] under our own bounds, never by the `mcap` crate's
//! readers, which allocate from lengths in the file (`docs/logs.md`, "Damaged files").

use std::{
    collections::{BTreeMap, BTreeSet, HashMap, HashSet},
    fmt,
    path::Path,
};

use serde::de::DeserializeOwned;

use crate::{
    LogError,
    scan::{self, Next, Record, op},
};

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

/// Where reading stopped before the end of the log's data, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Truncation {
    /// Offset of the first byte not read (bytes).
    pub at_byte: u64,
    /// Size of the file (bytes).
    pub file_bytes: u64,
    /// Why reading stopped there.
    pub why: String,
}

impl fmt::Display for Truncation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "at byte {} of {}: {}", self.at_byte, self.file_bytes, self.why)
    }
}

/// A damaged part of a log that was skipped, reading going on after it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Offset of the damaged record (bytes).
    pub at_byte: u64,
    /// What was wrong and what was lost.
    pub what: String,
}

impl fmt::Display for Damage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "byte {}: {}", self.at_byte, self.what)
    }
}

/// A flight log read into memory.
#[derive(Debug, Clone, Default)]
pub struct LogReader {
    /// Every readable message, in log-time order of their chunks (file order, unless chunks
    /// were found out of order).
    pub messages: Vec<LogMessage>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// The header's profile (`skein` for skein's logs), if the header was read.
    pub profile: Option<String>,
    /// Why reading stopped before the end of the data, if it did (a file cut short by a crash
    /// ends like this).
    pub truncated: Option<Truncation>,
    /// Damaged parts skipped on the way (chunks failing their CRC, repeated chunks, ...).
    pub damaged: Vec<Damage>,
    /// Size of the file (bytes).
    pub file_bytes: u64,
    /// True if the file ends with an intact summary section and footer, as a finished log
    /// does (a log cut after its data has its data whole but not this).
    pub summary_intact: bool,
}

/// Messages of one chunk (or one record outside chunks), with the chunk's first log time.
struct Group {
    start_ns: u64,
    messages: Vec<LogMessage>,
}

/// The state of one pass over a file.
#[derive(Default)]
struct Walk {
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, (String, u16)>,
    groups: Vec<Group>,
    chunks_seen: HashSet<(u64, u64, u64, u32)>,
    /// Where the chunks start, from an intact summary's chunk indexes.
    chunk_starts: BTreeSet<usize>,
    orphans: usize,
    out: LogReader,
}

impl LogReader {
    /// Read `path`. A damaged or truncated file is not an error: everything readable is
    /// returned, `truncated` says where and why reading stopped early and `damaged` lists the
    /// parts skipped. CRCs of complete chunks are checked; of a partial last chunk, what
    /// still decompresses is returned unchecked.
    pub fn open(path: &Path) -> Result<Self, LogError> {
        let buf = std::fs::read(path).map_err(|e| LogError::Io(path.display().to_string(), e.to_string()))?;
        Self::from_bytes(&buf)
    }

    /// Read a log from memory; an error only if it is not an MCAP file at all.
    pub fn from_bytes(buf: &[u8]) -> Result<Self, LogError> {
        if !buf.starts_with(MAGIC) {
            return Err(LogError::Mcap("not an MCAP file (bad magic)".into()));
        }
        let mut walk = Walk { out: Self { file_bytes: buf.len() as u64, ..Self::default() }, ..Walk::default() };
        walk.summary(buf);
        walk.data(buf);
        Ok(walk.finish())
    }

    /// True if the whole data section was read and nothing in it was damaged.
    pub fn is_intact(&self) -> bool {
        self.truncated.is_none() && self.damaged.is_empty()
    }

    /// Messages on `topic`, in order.
    pub fn topic<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = &'a LogMessage> + 'a {
        self.messages.iter().filter(move |m| m.topic == topic)
    }

    /// Decode every message on `topic`.
    pub fn decode_all<T: DeserializeOwned>(&self, topic: &str) -> Result<Vec<T>, LogError> {
        self.topic(topic).map(|m| m.decode()).collect()
    }

    /// Log time of the first message (ns), if any.
    pub fn first_t_ns(&self) -> Option<u64> {
        self.messages.iter().map(|m| m.t_ns).min()
    }

    /// Log time of the last message (ns), if any.
    pub fn last_t_ns(&self) -> Option<u64> {
        self.messages.iter().map(|m| m.t_ns).max()
    }
}

impl Walk {
    fn damage(&mut self, at: usize, what: String) {
        self.out.damaged.push(Damage { at_byte: at as u64, what });
    }

    fn stop(&mut self, at: usize, why: String) {
        self.out.truncated = Some(Truncation { at_byte: at as u64, file_bytes: self.out.file_bytes, why });
    }

    /// Schemas and channels from the summary section, if the file has an intact one: messages
    /// whose channel record was in a damaged chunk can then still be read.
    fn summary(&mut self, buf: &[u8]) {
        const FOOTER: usize = scan::RECORD_HEAD + 20;
        let Some(footer_at) = buf.len().checked_sub(MAGIC.len() + FOOTER).filter(|_| buf.ends_with(MAGIC)) else {
            return;
        };
        let mut pos = footer_at;
        let Next::Record(Record { op: op::FOOTER, body, .. }) = scan::next_record(buf, &mut pos) else { return };
        let mut b = scan::Bytes::new(body);
        let (Ok(start), Ok(_), Ok(crc)) = (b.u64(), b.u64(), b.u32()) else { return };
        let Some(start) = usize::try_from(start).ok().filter(|s| (MAGIC.len()..footer_at).contains(s)) else {
            return;
        };
        if crc != 0 && crc32fast::hash(&buf[start..footer_at + scan::RECORD_HEAD + 16]) != crc {
            return;
        }
        self.out.summary_intact = true;
        let mut pos = start;
        while let Next::Record(r) = scan::next_record(&buf[..footer_at], &mut pos) {
            if r.op == op::CHUNK_INDEX {
                // start and end time, then the chunk's offset.
                let mut b = scan::Bytes::new(r.body);
                let offset = b.u64().and_then(|_| b.u64()).and_then(|_| b.u64());
                self.chunk_starts.extend(offset.ok().and_then(|o| usize::try_from(o).ok()));
            } else {
                let _ = self.definition(r);
            }
        }
    }

    /// The first chunk the summary knows of after `at`, to go on reading from when the
    /// framing is lost there (a damaged length or opcode); the skip is noted as damage.
    fn resync(&mut self, at: usize, why: &str) -> Option<usize> {
        let next = *self.chunk_starts.range(at + 1..).next()?;
        self.damage(at, format!("{why}: skipped to the next chunk, at byte {next}"));
        Some(next)
    }

    /// A schema or channel record; false if `r` is neither.
    fn definition(&mut self, r: Record<'_>) -> Result<bool, scan::Bad> {
        match r.op {
            op::SCHEMA => {
                let (id, name) = scan::schema(r.body)?;
                self.schemas.insert(id, name);
            }
            op::CHANNEL => {
                let (id, schema, topic) = scan::channel(r.body)?;
                self.channels.insert(id, (topic, schema));
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// The data section, record by record, until its end, the end of the file or lost framing
    /// (where an intact summary says where the next chunk starts, reading goes on from there).
    fn data(&mut self, buf: &[u8]) {
        let mut pos = MAGIC.len();
        loop {
            match scan::next_record(buf, &mut pos) {
                Next::End => return self.stop(pos, "the file ends before the end of its data".into()),
                Next::Cut { at, op, claimed, body } => {
                    match self.resync(at, "a record runs past the end of the file") {
                        Some(next) => pos = next,
                        None => return self.cut(buf, at, op, claimed, body),
                    }
                }
                Next::Record(r) if r.op == op::DATA_END || r.op == op::FOOTER => return self.data_end(buf, r),
                Next::Record(r) if !(op::HEADER..=op::DATA_END).contains(&r.op) => {
                    match self.resync(r.at, &format!("a record of unknown type 0x{:02x}", r.op)) {
                        Some(next) => pos = next,
                        None => return self.stop(r.at, format!("a record of unknown type 0x{:02x}: damage", r.op)),
                    }
                }
                Next::Record(r) => self.record(r),
            }
        }
    }

    /// One whole record of the data section.
    fn record(&mut self, r: Record<'_>) {
        let result = match r.op {
            op::HEADER => scan::Bytes::new(r.body).string().map(|p| {
                self.out.profile.get_or_insert(p);
            }),
            op::METADATA => scan::metadata(r.body).map(|(name, entries)| {
                self.out.metadata.insert(name, entries);
            }),
            op::MESSAGE => self.message(r.body).map(|m| {
                let start_ns = m.as_ref().map_or(0, |m| m.t_ns);
                self.groups.push(Group { start_ns, messages: m.into_iter().collect() });
            }),
            op::CHUNK => scan::chunk(r.body, true).map(|c| self.chunk(r.at, &c)),
            op::MESSAGE_INDEX
            | op::CHUNK_INDEX
            | op::ATTACHMENT
            | op::ATTACHMENT_INDEX
            | op::STATISTICS
            | op::METADATA_INDEX
            | op::SUMMARY_OFFSET => Ok(()),
            _ => self.definition(r).map(|_| ()),
        };
        if let Err(e) = result {
            self.damage(r.at, format!("record 0x{:02x} skipped: {e}", r.op));
        }
    }

    /// A message record, linked to its channel; `None` if its channel is unknown.
    fn message(&mut self, body: &[u8]) -> Result<Option<LogMessage>, scan::Bad> {
        let m = scan::message(body)?;
        let Some((topic, schema)) = self.channels.get(&m.channel) else {
            self.orphans += 1;
            return Ok(None);
        };
        Ok(Some(LogMessage {
            topic: topic.clone(),
            schema: self.schemas.get(schema).cloned().unwrap_or_default(),
            t_ns: m.log_time,
            data: m.data.to_vec(),
        }))
    }

    /// A whole chunk: its records if it decompresses to what it claims with its CRC; else
    /// (or if it repeats a chunk already read) skipped as damage.
    fn chunk(&mut self, at: usize, c: &scan::ChunkRec<'_>) {
        if !self.chunks_seen.insert((c.start_ns, c.end_ns, c.uncompressed_size, c.crc)) {
            return self.damage(at, "a chunk repeating an earlier one, skipped".into());
        }
        let decoded = scan::decompress(c);
        if let Some(why) = decoded.problem {
            return self.damage(at, format!("chunk skipped ({} bytes): {why}", c.records.len()));
        }
        if let Err(why) = self.chunk_records(c.start_ns, &decoded.bytes, true) {
            self.damage(at, format!("chunk read in part: {why}"));
        }
    }

    /// The records inside a chunk, up to the first that is cut off (`Err`, if `whole`).
    fn chunk_records(&mut self, start_ns: u64, bytes: &[u8], whole: bool) -> Result<usize, String> {
        let (mut pos, mut messages, mut problem) = (0, Vec::new(), None);
        loop {
            match scan::next_record(bytes, &mut pos) {
                Next::Record(r) if r.op == op::MESSAGE => match self.message(r.body) {
                    Ok(m) => messages.extend(m),
                    Err(e) => problem = Some(format!("message at {}: {e}", r.at)),
                },
                Next::Record(r) => {
                    if let Err(e) = self.definition(r) {
                        problem = Some(format!("record at {}: {e}", r.at));
                    }
                }
                Next::End => break,
                Next::Cut { at, .. } => {
                    if whole {
                        problem = Some(format!("its record at {at} runs past its end"));
                    }
                    break;
                }
            }
        }
        let n = messages.len();
        if n > 0 {
            // Ordered by the messages' own times: the chunk header's start time is outside
            // the chunk's CRC, and a flipped bit there must not misplace the chunk.
            let start_ns = messages.iter().map(|m| m.t_ns).min().unwrap_or(start_ns);
            self.groups.push(Group { start_ns, messages });
        }
        problem.map_or(Ok(n), Err)
    }

    /// A record cut off by the end of the file (or by a damaged length pointing past it).
    fn cut(&mut self, buf: &[u8], at: usize, op: Option<u8>, claimed: u64, body: &[u8]) {
        let why = if buf.ends_with(MAGIC) && claimed > body.len() as u64 {
            format!("a record claims {claimed} bytes, past the end of the file (a damaged length)")
        } else {
            "the file ends inside a record".into()
        };
        if op != Some(op::CHUNK) {
            return self.stop(at, why);
        }
        let Ok(c) = scan::chunk(body, false) else { return self.stop(at, why) };
        if !self.chunks_seen.insert((c.start_ns, c.end_ns, c.uncompressed_size, c.crc)) {
            return self.stop(at, format!("{why}: a chunk repeating an earlier one"));
        }
        let decoded = scan::decompress(&c);
        let read = self.chunk_records(c.start_ns, &decoded.bytes, false).unwrap_or(0);
        let checked = if decoded.problem.is_none() { "its CRC checks" } else { "unchecked" };
        let why = why.replace("inside a record", "inside a chunk");
        self.stop(at, format!("{why}; {read} of its messages read ({checked})"));
    }

    /// The data end record: the data section's CRC is checked if no damage was found already.
    fn data_end(&mut self, buf: &[u8], r: Record<'_>) {
        if r.op == op::FOOTER {
            return self.damage(r.at, "no data end record before the footer".into());
        }
        let Ok(saved) = scan::Bytes::new(r.body).u32() else {
            return self.damage(r.at, "a data end record too short for its CRC".into());
        };
        if saved != 0 && self.out.damaged.is_empty() && crc32fast::hash(&buf[..r.at]) != saved {
            self.damage(r.at, "the data section's CRC does not match: a record outside the chunks is damaged".into());
        }
    }

    /// The messages, in order, with notes on what was lost or out of place.
    fn finish(mut self) -> LogReader {
        if self.orphans > 0 {
            let what = format!("{} messages on channels never defined (lost with a damaged part)", self.orphans);
            self.damage(0, what);
        }
        if self.groups.windows(2).any(|w| w[1].start_ns < w[0].start_ns) {
            self.damage(0, "chunks out of time order, put back in order".into());
            self.groups.sort_by_key(|g| g.start_ns);
        }
        self.out.messages = self.groups.into_iter().flat_map(|g| g.messages).collect();
        self.out
    }
}
