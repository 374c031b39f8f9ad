//! Deterministic damage to real MCAP files, for the mutation tests of the log reader and of
//! `skein report` (included by `crates/skein/tests/damaged_logs.rs` too).

#![allow(dead_code)]

/// The kinds of damage, each a seed's `seed % KINDS.len()`.
pub const KINDS: [Kind; 7] = [
    Kind::Flip,
    Kind::RandomBytes,
    Kind::Truncate,
    Kind::HugeLength,
    Kind::SwapChunks,
    Kind::DuplicateChunk,
    Kind::Mixed,
];

/// One kind of damage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    /// 1 to 8 bits flipped anywhere after the magic.
    Flip,
    /// A run of 1 to 64 random bytes.
    RandomBytes,
    /// Cut at a random point (some just around a record boundary, some in the first bytes).
    Truncate,
    /// A length field set huge: a record's, or a chunk's sizes or compression string length.
    HugeLength,
    /// Two chunks swapped.
    SwapChunks,
    /// A chunk copied in again, after itself or at another record boundary.
    DuplicateChunk,
    /// A flip, a huge length and a cut together.
    Mixed,
}

/// SplitMix64: a small deterministic generator.
pub struct Rng(u64);

impl Rng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0xdead_beef)
    }

    /// The next 64 random bits.
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    /// A huge length: from just past 4 GiB to `u64::MAX`, some all ones.
    pub fn huge(&mut self) -> u64 {
        match self.below(4) {
            0 => u64::MAX,
            1 => u64::MAX - self.below(16) as u64,
            _ => (1 << 32) + (self.next() >> 1),
        }
    }
}

/// One top-level record of a file: where it starts, its opcode, where it ends.
#[derive(Debug, Clone, Copy)]
pub struct Rec {
    pub start: usize,
    pub op: u8,
    pub end: usize,
}

/// The top-level records of an intact MCAP file, magic to footer.
pub fn layout(buf: &[u8]) -> Vec<Rec> {
    let mut out = Vec::new();
    let mut pos = 8;
    while pos + 9 <= buf.len() {
        let op = buf[pos];
        let len = u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().unwrap()) as usize;
        out.push(Rec { start: pos, op, end: pos + 9 + len });
        pos += 9 + len;
        if op == 0x02 {
            break;
        }
    }
    out
}

fn chunks(recs: &[Rec]) -> Vec<Rec> {
    recs.iter().copied().filter(|r| r.op == 0x06).collect()
}

fn flip(buf: &mut [u8], rng: &mut Rng) {
    for _ in 0..1 + rng.below(8) {
        let at = 8 + rng.below(buf.len() - 8);
        buf[at] ^= 1 << rng.below(8);
    }
}

fn random_bytes(buf: &mut [u8], rng: &mut Rng) {
    let at = 8 + rng.below(buf.len() - 8);
    let n = (1 + rng.below(64)).min(buf.len() - at);
    for b in &mut buf[at..at + n] {
        *b = rng.next() as u8;
    }
}

fn truncate(buf: &mut Vec<u8>, recs: &[Rec], rng: &mut Rng) {
    let at = if rng.below(8) == 0 {
        rng.below(24)
    } else if rng.below(2) == 0 {
        rng.below(buf.len())
    } else {
        let r = recs[rng.below(recs.len())];
        (r.start + rng.below(32)).saturating_sub(16)
    };
    buf.truncate(at.min(buf.len()));
}

fn huge_length(buf: &mut [u8], recs: &[Rec], rng: &mut Rng) {
    let chunk = chunks(recs);
    let (field, width) = if !chunk.is_empty() && rng.below(2) == 0 {
        let body = chunk[rng.below(chunk.len())].start + 9;
        let compression = u32::from_le_bytes(buf[body + 28..body + 32].try_into().unwrap()) as usize;
        match rng.below(3) {
            0 => (body + 16, 8),               // uncompressed size
            1 => (body + 28, 4),               // compression string length
            _ => (body + 32 + compression, 8), // records length
        }
    } else {
        (recs[rng.below(recs.len())].start + 1, 8)
    };
    buf[field..field + width].copy_from_slice(&rng.huge().to_le_bytes()[..width]);
}

fn swap_chunks(buf: &mut Vec<u8>, recs: &[Rec], rng: &mut Rng) {
    let chunk = chunks(recs);
    if chunk.len() < 2 {
        return flip(buf, rng);
    }
    let i = rng.below(chunk.len() - 1);
    let j = i + 1 + rng.below(chunk.len() - 1 - i);
    let (a, b) = (chunk[i], chunk[j]);
    let mut out = buf[..a.start].to_vec();
    out.extend_from_slice(&buf[b.start..b.end]);
    out.extend_from_slice(&buf[a.end..b.start]);
    out.extend_from_slice(&buf[a.start..a.end]);
    out.extend_from_slice(&buf[b.end..]);
    *buf = out;
}

fn duplicate_chunk(buf: &mut Vec<u8>, recs: &[Rec], rng: &mut Rng) {
    let chunk = chunks(recs);
    if chunk.is_empty() {
        return flip(buf, rng);
    }
    let c = chunk[rng.below(chunk.len())];
    let at = if rng.below(2) == 0 { c.end } else { recs[rng.below(recs.len())].start };
    let copy = buf[c.start..c.end].to_vec();
    buf.splice(at..at, copy);
}

/// The base file damaged by seed `seed`, and the kind of damage.
pub fn mutate(base: &[u8], recs: &[Rec], seed: u64) -> (Kind, Vec<u8>) {
    let kind = KINDS[(seed % KINDS.len() as u64) as usize];
    let mut rng = Rng::new(seed);
    let mut buf = base.to_vec();
    match kind {
        Kind::Flip => flip(&mut buf, &mut rng),
        Kind::RandomBytes => random_bytes(&mut buf, &mut rng),
        Kind::Truncate => truncate(&mut buf, recs, &mut rng),
        Kind::HugeLength => huge_length(&mut buf, recs, &mut rng),
        Kind::SwapChunks => swap_chunks(&mut buf, recs, &mut rng),
        Kind::DuplicateChunk => duplicate_chunk(&mut buf, recs, &mut rng),
        Kind::Mixed => {
            flip(&mut buf, &mut rng);
            huge_length(&mut buf, recs, &mut rng);
            truncate(&mut buf, recs, &mut rng);
        }
    }
    (kind, buf)
}
