//! STATUSTEXT in: chunks joined into texts ([`StatusTextAssembler`]), and repeats of the same text
//! folded into one line a second ([`TextRepeats`]). Pure: time is an argument.
//!
//! Chunking (common.xml, MAVLink 2 extension fields `id` and `chunk_seq`): `id` 0 is a text of one
//! chunk, shown at once; otherwise the chunks of a text share its `id`, numbered from 0, and the
//! chunk whose 50-byte field holds a NUL is the last. What senders do (read in their sources):
//! PX4 (`mavlink/streams/STATUSTEXT.hpp`) gives every text a new `id` (counting from 0, so also
//! one-chunk texts) and sends nothing after a last chunk that fills all 50 bytes, so a text of
//! exactly 50·k bytes never shows its end; ArduPilot (`GCS_Common.cpp` `send_textv`) uses `id` 0
//! for texts of up to 50 bytes and a non-zero one for longer texts, ending those with an empty
//! chunk when they fill their last one. So a text still open after [`STATUSTEXT_TIMEOUT_NS`], or
//! when a chunk of another text arrives, is given out as it is; chunks that never came show as
//! `…`. Such a text cannot be told apart from one whose NUL-terminated last chunk was lost.
//!
//! Texts are decoded as UTF-8 after joining (a chunk may end inside a character), invalid bytes
//! replaced by U+FFFD. Trailing whitespace and control characters are dropped (PX4 ends the texts
//! it also sends as events with a tab) and other control characters become spaces, so nothing a
//! vehicle sends can drive the operator's terminal.

use std::collections::BTreeMap;

use super::telemetry::StatusTextChunk;

/// A chunked text still open this long after its first chunk is given out as it is (ns).
pub const STATUSTEXT_TIMEOUT_NS: u64 = 1_000_000_000;
/// At most this many chunks make one text (autopilots' texts need a few): the chunk
/// numbered `STATUSTEXT_MAX_CHUNKS - 1` ends its text, and one numbered beyond is shown alone.
pub const STATUSTEXT_MAX_CHUNKS: u8 = 16;
/// Repeats of a text within this window are folded into one line (ns).
pub const TEXT_REPEAT_WINDOW_NS: u64 = 1_000_000_000;
/// Texts [`TextRepeats`] remembers at once; the oldest is let go when a new one comes.
pub const TEXT_REPEAT_MEMORY: usize = 16;

/// A whole text, joined from its chunks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StatusText {
    /// `MAV_SEVERITY` (0 emergency ... 7 debug), of its first chunk.
    pub severity: u8,
    /// The text, cleaned (see the module doc).
    pub text: String,
    /// Chunks that did not arrive (shown as `…` in `text`).
    pub missing_chunks: u8,
}

#[derive(Debug, Clone)]
struct Pending {
    id: u16,
    severity: u8,
    first_ns: u64,
    chunks: BTreeMap<u8, Vec<u8>>,
}

/// Joins STATUSTEXT chunks of one sender into texts.
#[derive(Debug, Clone, Default)]
pub struct StatusTextAssembler {
    pending: Option<Pending>,
}

impl StatusTextAssembler {
    /// An assembler with nothing open.
    pub fn new() -> Self {
        Self::default()
    }

    /// A chunk arrived at `t_ns`: append the texts it completes (or ends) to `out`.
    pub fn push(&mut self, t_ns: u64, chunk: &StatusTextChunk, out: &mut Vec<StatusText>) {
        let alone = chunk.id == 0 || chunk.chunk_seq >= STATUSTEXT_MAX_CHUNKS;
        let continues = !alone
            && self.pending.as_ref().is_some_and(|p| p.id == chunk.id && !p.chunks.contains_key(&chunk.chunk_seq));
        if !continues {
            self.flush(out);
        }
        if alone {
            out.push(StatusText { severity: chunk.severity, text: clean(chunk.bytes()), missing_chunks: 0 });
            return;
        }
        let p = self.pending.get_or_insert_with(|| Pending {
            id: chunk.id,
            severity: chunk.severity,
            first_ns: t_ns,
            chunks: BTreeMap::new(),
        });
        p.chunks.insert(chunk.chunk_seq, chunk.bytes().to_vec());
        if chunk.ends_message() || chunk.chunk_seq + 1 == STATUSTEXT_MAX_CHUNKS {
            self.flush(out);
        }
    }

    /// Give out a text left open for [`STATUSTEXT_TIMEOUT_NS`] (call at every poll).
    pub fn tick(&mut self, t_ns: u64, out: &mut Vec<StatusText>) {
        if self.pending.as_ref().is_some_and(|p| t_ns.saturating_sub(p.first_ns) >= STATUSTEXT_TIMEOUT_NS) {
            self.flush(out);
        }
    }

    /// A text is open, waiting for chunks.
    pub fn is_open(&self) -> bool {
        self.pending.is_some()
    }

    fn flush(&mut self, out: &mut Vec<StatusText>) {
        let Some(p) = self.pending.take() else { return };
        let last = p.chunks.keys().next_back().copied().unwrap_or(0);
        let mut bytes = Vec::new();
        let mut missing = 0u8;
        for seq in 0..=last {
            match p.chunks.get(&seq) {
                Some(b) => bytes.extend_from_slice(b),
                None => {
                    missing += 1;
                    bytes.extend_from_slice("…".as_bytes());
                }
            }
        }
        out.push(StatusText { severity: p.severity, text: clean(&bytes), missing_chunks: missing });
    }
}

/// UTF-8 (lossy), trailing whitespace and controls dropped, other controls blanked.
fn clean(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(bytes);
    let trimmed = text.trim_end_matches(|c: char| c.is_whitespace() || c.is_control());
    trimmed.chars().map(|c| if c.is_control() { ' ' } else { c }).collect()
}

#[derive(Debug, Clone)]
struct Recent {
    severity: u8,
    text: String,
    window_start_ns: u64,
    repeats: u32,
}

/// Folds repeats: a text is passed on at once; the same text (and severity) again within
/// [`TEXT_REPEAT_WINDOW_NS`] is only counted, and when the window closes the count goes out as one
/// line `"TEXT (xN)"`: said N more times since the line before it. While the text keeps coming,
/// a new window opens at each such line, so a text repeated forever makes one line a second; a
/// window that closes without repeats forgets the text.
#[derive(Debug, Clone, Default)]
pub struct TextRepeats {
    recent: Vec<Recent>,
}

impl TextRepeats {
    /// Nothing remembered.
    pub fn new() -> Self {
        Self::default()
    }

    /// `text` arrived at `t_ns`: appends to `out` the lines of windows that closed, then the text
    /// itself unless it repeats one seen within the window.
    pub fn offer(&mut self, t_ns: u64, severity: u8, text: String, out: &mut Vec<(u8, String)>) {
        self.tick(t_ns, out);
        if let Some(r) = self.recent.iter_mut().find(|r| r.severity == severity && r.text == text) {
            r.repeats = r.repeats.saturating_add(1);
            return;
        }
        if self.recent.len() >= TEXT_REPEAT_MEMORY {
            let oldest = self.recent.remove(0);
            summary(&oldest, out);
        }
        out.push((severity, text.clone()));
        self.recent.push(Recent { severity, text, window_start_ns: t_ns, repeats: 0 });
    }

    /// Close the windows that are over at `t_ns`, appending their `(xN)` lines (call at every poll).
    pub fn tick(&mut self, t_ns: u64, out: &mut Vec<(u8, String)>) {
        self.recent.retain_mut(|r| {
            if t_ns.saturating_sub(r.window_start_ns) < TEXT_REPEAT_WINDOW_NS {
                return true;
            }
            if r.repeats == 0 {
                return false;
            }
            summary(r, out);
            r.window_start_ns = t_ns;
            r.repeats = 0;
            true
        });
    }
}

fn summary(r: &Recent, out: &mut Vec<(u8, String)>) {
    if r.repeats > 0 {
        out.push((r.severity, format!("{} (x{})", r.text, r.repeats)));
    }
}
