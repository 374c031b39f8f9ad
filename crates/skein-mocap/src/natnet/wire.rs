//! Little-endian readers and writers shared by the NatNet message modules. The reader never
//! indexes (every access is a checked `get`), so no input can make it panic, and every count
//! is checked against the bytes left before anything is allocated or looped over.

use super::{DecodeError, EncodeError};

/// Reads fields from a payload.
pub(super) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Offset of `buf` in the whole payload, for error messages.
    base: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `buf`.
    pub(super) fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0, base: 0 }
    }

    /// Offset in the payload.
    pub(super) fn offset(&self) -> usize {
        self.base + self.pos
    }

    /// Bytes not read yet.
    pub(super) fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    /// The next `n` bytes.
    pub(super) fn bytes(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let end = self.pos.checked_add(n);
        match end.and_then(|end| self.buf.get(self.pos..end)) {
            Some(b) => {
                self.pos += n;
                Ok(b)
            }
            None => Err(DecodeError::Truncated { at: self.offset(), needed: n - self.remaining().min(n) }),
        }
    }

    /// The bytes not read yet, without reading them.
    pub(super) fn peek_rest(&self) -> &'a [u8] {
        self.buf.get(self.pos..).unwrap_or_default()
    }

    /// The rest of the payload.
    pub(super) fn rest(&mut self) -> &'a [u8] {
        let b = self.buf.get(self.pos..).unwrap_or_default();
        self.pos = self.buf.len();
        b
    }

    /// Skips `n` bytes.
    pub(super) fn skip(&mut self, n: usize) -> Result<(), DecodeError> {
        self.bytes(n).map(|_| ())
    }

    /// A reader over the next `n` bytes (which this one skips).
    pub(super) fn sub(&mut self, n: usize) -> Result<Reader<'a>, DecodeError> {
        let base = self.offset();
        Ok(Reader { buf: self.bytes(n)?, pos: 0, base })
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.bytes(N)?);
        Ok(a)
    }

    /// One byte.
    pub(super) fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.array::<1>()?[0])
    }

    /// Four bytes as they are.
    pub(super) fn quad(&mut self) -> Result<[u8; 4], DecodeError> {
        self.array()
    }

    /// A `u16`.
    pub(super) fn u16(&mut self) -> Result<u16, DecodeError> {
        self.array().map(u16::from_le_bytes)
    }

    /// An `i16`.
    pub(super) fn i16(&mut self) -> Result<i16, DecodeError> {
        self.array().map(i16::from_le_bytes)
    }

    /// An `i32`.
    pub(super) fn i32(&mut self) -> Result<i32, DecodeError> {
        self.array().map(i32::from_le_bytes)
    }

    /// A `u32`.
    pub(super) fn u32(&mut self) -> Result<u32, DecodeError> {
        self.array().map(u32::from_le_bytes)
    }

    /// A `u64`.
    pub(super) fn u64(&mut self) -> Result<u64, DecodeError> {
        self.array().map(u64::from_le_bytes)
    }

    /// An `f32`.
    pub(super) fn f32(&mut self) -> Result<f32, DecodeError> {
        self.array().map(f32::from_le_bytes)
    }

    /// An `f64`.
    pub(super) fn f64(&mut self) -> Result<f64, DecodeError> {
        self.array().map(f64::from_le_bytes)
    }

    /// `N` consecutive `f32`s.
    pub(super) fn f32s<const N: usize>(&mut self) -> Result<[f32; N], DecodeError> {
        let mut a = [0f32; N];
        for v in &mut a {
            *v = self.f32()?;
        }
        Ok(a)
    }

    /// A NUL-terminated UTF-8 string.
    pub(super) fn cstr(&mut self) -> Result<String, DecodeError> {
        let at = self.offset();
        let rest = self.buf.get(self.pos..).unwrap_or_default();
        let len = rest.iter().position(|&b| b == 0).ok_or(DecodeError::Unterminated(at))?;
        let s = self.bytes(len + 1)?.get(..len).unwrap_or_default();
        String::from_utf8(s.to_vec()).map_err(|_| DecodeError::InvalidUtf8(at))
    }

    /// A string in a fixed field of `n` bytes, NUL-terminated inside it (bytes after the NUL
    /// are ignored).
    pub(super) fn fixed_str(&mut self, n: usize) -> Result<String, DecodeError> {
        let at = self.offset();
        let field = self.bytes(n)?;
        let len = field.iter().position(|&b| b == 0).ok_or(DecodeError::Unterminated(at))?;
        let s = field.get(..len).unwrap_or_default();
        String::from_utf8(s.to_vec()).map_err(|_| DecodeError::InvalidUtf8(at))
    }

    /// An `i32` count of elements at least `min_bytes` long each; refused when negative or
    /// when that many elements cannot fit in the bytes left.
    pub(super) fn count(&mut self, what: &'static str, min_bytes: usize) -> Result<usize, DecodeError> {
        let at = self.offset();
        let count = self.i32()?;
        let n = usize::try_from(count).map_err(|_| DecodeError::NegativeCount { what, count })?;
        let needed = n.saturating_mul(min_bytes);
        if needed > self.remaining() {
            return Err(DecodeError::Truncated { at, needed: needed - self.remaining() });
        }
        Ok(n)
    }

    /// A 4.1+ byte-size field: an `i32` from 0 to the bytes left.
    pub(super) fn size(&mut self) -> Result<usize, DecodeError> {
        let at = self.offset();
        let size = self.i32()?;
        match usize::try_from(size) {
            Ok(n) if n <= self.remaining() => Ok(n),
            _ => Err(DecodeError::BadSize { at, size }),
        }
    }
}

/// Builds a payload.
#[derive(Default)]
pub(super) struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    /// The payload written so far.
    pub(super) fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    /// Raw bytes.
    pub(super) fn bytes(&mut self, b: &[u8]) {
        self.buf.extend_from_slice(b);
    }

    /// One byte.
    pub(super) fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `u16`.
    pub(super) fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }

    /// An `i16`.
    pub(super) fn i16(&mut self, v: i16) {
        self.bytes(&v.to_le_bytes());
    }

    /// An `i32`.
    pub(super) fn i32(&mut self, v: i32) {
        self.bytes(&v.to_le_bytes());
    }

    /// A `u32`.
    pub(super) fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }

    /// A `u64`.
    pub(super) fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }

    /// An `f32`.
    pub(super) fn f32(&mut self, v: f32) {
        self.bytes(&v.to_le_bytes());
    }

    /// An `f64`.
    pub(super) fn f64(&mut self, v: f64) {
        self.bytes(&v.to_le_bytes());
    }

    /// Consecutive `f32`s.
    pub(super) fn f32s(&mut self, v: &[f32]) {
        for x in v {
            self.f32(*x);
        }
    }

    /// A NUL-terminated string.
    pub(super) fn cstr(&mut self, what: &'static str, s: &str) -> Result<(), EncodeError> {
        if s.as_bytes().contains(&0) {
            return Err(EncodeError::NulInString(what));
        }
        self.bytes(s.as_bytes());
        self.u8(0);
        Ok(())
    }

    /// A string in a fixed field of `n` bytes, NUL-padded.
    pub(super) fn fixed_str(&mut self, what: &'static str, s: &str, n: usize) -> Result<(), EncodeError> {
        let len = s.len();
        if len >= n {
            return Err(EncodeError::StringTooLong { what, len, max: n.saturating_sub(1) });
        }
        self.cstr(what, s)?;
        self.buf.resize(self.buf.len() + (n - len - 1), 0);
        Ok(())
    }

    /// An element count as `i32`.
    pub(super) fn count(&mut self, what: &'static str, n: usize) -> Result<(), EncodeError> {
        self.i32(i32::try_from(n).map_err(|_| EncodeError::TooMany(what))?);
        Ok(())
    }

    /// Starts a 4.1+ byte-size field (a placeholder closed by [`Writer::end_size`]).
    pub(super) fn begin_size(&mut self) -> usize {
        let at = self.buf.len();
        self.i32(0);
        at
    }

    /// Writes the byte count since `begin_size` returned `at` into its placeholder.
    pub(super) fn end_size(&mut self, at: usize) -> Result<(), EncodeError> {
        let n = self.buf.len().saturating_sub(at + 4);
        let size = i32::try_from(n).map_err(|_| EncodeError::TooLong(n))?;
        if let Some(field) = self.buf.get_mut(at..at + 4) {
            field.copy_from_slice(&size.to_le_bytes());
        }
        Ok(())
    }
}
