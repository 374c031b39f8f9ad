//! MCAP records parsed under our own bounds: every length read from the file is checked against
//! the bytes that hold it before anything is allocated or sliced from it, and a chunk is
//! decompressed into a buffer that grows with what actually comes out, up to a cap. The `mcap`
//! crate's readers reserve memory from lengths in the file (`docs/logs.md`, "Damaged files"),
//! so the reader does not hand it file bytes; the writer still is the `mcap` crate.

use std::{collections::BTreeMap, io::Read};

pub(crate) use mcap::records::op;

/// The most a chunk may hold uncompressed. Our writer closes a chunk at 1 MiB (or each
/// second), so a larger claim is damage; it bounds what one chunk can make us allocate.
pub(crate) const MAX_CHUNK_BYTES: u64 = 64 << 20;

/// Opcode (1 byte) and length (8 bytes) in front of every record.
pub(crate) const RECORD_HEAD: usize = 9;

/// Why a record could not be parsed.
pub(crate) type Bad = String;

/// A cursor over bytes that refuses to read past their end.
pub(crate) struct Bytes<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Bytes<'a> {
    /// A cursor at the start of `buf`.
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    /// Bytes not read yet.
    pub(crate) fn rest(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// The next `n` bytes, if there are that many.
    pub(crate) fn take(&mut self, n: u64) -> Result<&'a [u8], Bad> {
        let n = usize::try_from(n).ok().filter(|&n| n <= self.rest());
        let n = n.ok_or_else(|| format!("a length of {n:?} bytes where {} remain", self.rest()))?;
        let out = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], Bad> {
        let b = self.take(N as u64)?;
        b.try_into().map_err(|_| "short field".to_string())
    }

    pub(crate) fn u16(&mut self) -> Result<u16, Bad> {
        self.array().map(u16::from_le_bytes)
    }

    pub(crate) fn u32(&mut self) -> Result<u32, Bad> {
        self.array().map(u32::from_le_bytes)
    }

    pub(crate) fn u64(&mut self) -> Result<u64, Bad> {
        self.array().map(u64::from_le_bytes)
    }

    /// An MCAP string: `u32` byte length, then UTF-8.
    pub(crate) fn string(&mut self) -> Result<String, Bad> {
        let n = self.u32()?;
        let b = self.take(u64::from(n))?;
        String::from_utf8(b.to_vec()).map_err(|_| "a string that is not UTF-8".into())
    }

    /// An MCAP `Map<string, string>`: `u32` byte length, then key-value pairs filling it.
    pub(crate) fn string_map(&mut self) -> Result<BTreeMap<String, String>, Bad> {
        let n = self.u32()?;
        let mut inner = Bytes::new(self.take(u64::from(n))?);
        let mut out = BTreeMap::new();
        while inner.rest() > 0 {
            let (k, v) = (inner.string()?, inner.string()?);
            if out.insert(k, v).is_some() {
                return Err("a map with a duplicated key".into());
            }
        }
        Ok(out)
    }
}

/// One record: where it starts in its buffer, its opcode and its body.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Record<'a> {
    /// Offset of its opcode.
    pub at: usize,
    /// Opcode.
    pub op: u8,
    /// Body (after opcode and length).
    pub body: &'a [u8],
}

/// What comes next in a run of records.
pub(crate) enum Next<'a> {
    /// A whole record.
    Record(Record<'a>),
    /// The end of the buffer, exactly at a record boundary.
    End,
    /// A record cut off: its head, or `claimed` body bytes of which only `body` are there.
    Cut { at: usize, op: Option<u8>, claimed: u64, body: &'a [u8] },
}

/// The record at `*pos` in `buf`; advances `*pos` past it.
pub(crate) fn next_record<'a>(buf: &'a [u8], pos: &mut usize) -> Next<'a> {
    let at = *pos;
    let rest = &buf[at.min(buf.len())..];
    if rest.is_empty() {
        return Next::End;
    }
    let Some((head, body)) = rest.split_first_chunk::<RECORD_HEAD>() else {
        return Next::Cut { at, op: Some(rest[0]), claimed: 0, body: &[] };
    };
    let op = head[0];
    let mut len = [0; 8];
    len.copy_from_slice(&head[1..]);
    let claimed = u64::from_le_bytes(len);
    match usize::try_from(claimed).ok().filter(|&n| n <= body.len()) {
        Some(n) => {
            *pos = at + RECORD_HEAD + n;
            Next::Record(Record { at, op, body: &body[..n] })
        }
        None => Next::Cut { at, op: Some(op), claimed, body },
    }
}

/// A message record.
pub(crate) struct MessageRec<'a> {
    pub channel: u16,
    pub log_time: u64,
    pub data: &'a [u8],
}

/// A message record's body.
pub(crate) fn message(body: &[u8]) -> Result<MessageRec<'_>, Bad> {
    let mut b = Bytes::new(body);
    let channel = b.u16()?;
    let _sequence = b.u32()?;
    let log_time = b.u64()?;
    let _publish_time = b.u64()?;
    let data = b.take(b.rest() as u64)?;
    Ok(MessageRec { channel, log_time, data })
}

/// A channel record's body: its id, its schema's id and its topic.
pub(crate) fn channel(body: &[u8]) -> Result<(u16, u16, String), Bad> {
    let mut b = Bytes::new(body);
    let (id, schema) = (b.u16()?, b.u16()?);
    let topic = b.string()?;
    let _encoding = b.string()?;
    let _metadata = b.string_map()?;
    Ok((id, schema, topic))
}

/// A schema record's body: its id and name.
pub(crate) fn schema(body: &[u8]) -> Result<(u16, String), Bad> {
    let mut b = Bytes::new(body);
    let id = b.u16()?;
    let name = b.string()?;
    let _encoding = b.string()?;
    let n = b.u32()?;
    b.take(u64::from(n))?;
    if id == 0 {
        return Err("schema id 0".into());
    }
    Ok((id, name))
}

/// A metadata record's body: its name and entries.
pub(crate) fn metadata(body: &[u8]) -> Result<(String, BTreeMap<String, String>), Bad> {
    let mut b = Bytes::new(body);
    Ok((b.string()?, b.string_map()?))
}

/// A chunk record, whole or (at the end of a cut file) its first part.
pub(crate) struct ChunkRec<'a> {
    /// Log time of its first message.
    pub start_ns: u64,
    /// Log time of its last message.
    pub end_ns: u64,
    /// Size of its records uncompressed, as the chunk claims it.
    pub uncompressed_size: u64,
    /// CRC-32 of its records uncompressed (0: none).
    pub crc: u32,
    /// Compression (`zstd`, or empty for none).
    pub compression: String,
    /// The compressed records (in a cut chunk, as many as there are).
    pub records: &'a [u8],
}

/// A chunk record's body. `whole` is false for a chunk cut off by the end of the file: its
/// records may then be fewer than it claims.
pub(crate) fn chunk(body: &[u8], whole: bool) -> Result<ChunkRec<'_>, Bad> {
    let mut b = Bytes::new(body);
    let (start_ns, end_ns, uncompressed_size, crc) = (b.u64()?, b.u64()?, b.u64()?, b.u32()?);
    let compression = b.string()?;
    let claimed = b.u64()?;
    let records = if whole { b.take(claimed)? } else { b.take(claimed.min(b.rest() as u64))? };
    Ok(ChunkRec { start_ns, end_ns, uncompressed_size, crc, compression, records })
}

/// A chunk's records decompressed, and what went wrong on the way, if anything.
pub(crate) struct Decoded {
    /// What came out (at most the claimed size, at most [`MAX_CHUNK_BYTES`]).
    pub bytes: Vec<u8>,
    /// Why `bytes` are not the chunk's records as written (size, CRC, decoding, compression).
    pub problem: Option<String>,
}

/// Decompress `c`'s records, never past its claimed size or [`MAX_CHUNK_BYTES`]. The buffer
/// grows with the output, so a claimed size that lies costs only what really decompresses.
pub(crate) fn decompress(c: &ChunkRec<'_>) -> Decoded {
    let limit = c.uncompressed_size.min(MAX_CHUNK_BYTES);
    let mut bytes = Vec::new();
    let mut problem = match c.compression.as_str() {
        "" => {
            bytes.extend_from_slice(&c.records[..c.records.len().min(limit as usize)]);
            None
        }
        "zstd" => zstd_into(c.records, limit, &mut bytes).err(),
        other => Some(format!("compression {other:?}, which skein does not write")),
    };
    if c.uncompressed_size > MAX_CHUNK_BYTES {
        problem = Some(format!("it claims {} bytes uncompressed, more than a skein chunk holds", c.uncompressed_size));
    } else if problem.is_none() && bytes.len() as u64 != c.uncompressed_size {
        problem = Some(format!("{} bytes uncompressed where it claims {}", bytes.len(), c.uncompressed_size));
    }
    if problem.is_none() && c.crc != 0 {
        let crc = crc32fast::hash(&bytes);
        if crc != c.crc {
            problem = Some(format!("its CRC is {crc:08x}, not the {:08x} written", c.crc));
        }
    }
    Decoded { bytes, problem }
}

/// Decode zstd `src` into `out`, at most `limit` bytes; what decoded before an error is kept.
fn zstd_into(src: &[u8], limit: u64, out: &mut Vec<u8>) -> Result<(), String> {
    let mut decoder = zstd::stream::read::Decoder::with_buffer(src).map_err(|e| format!("zstd: {e}"))?;
    // Frames asking for a window over 64 MiB (chunks hold at most 1 MiB) are refused.
    decoder.window_log_max(26).map_err(|e| format!("zstd: {e}"))?;
    decoder.take(limit).read_to_end(out).map(|_| ()).map_err(|e| format!("zstd: {e}"))
}
