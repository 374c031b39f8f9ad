//! Requests the client has sent or will send, and their retries: at most a window of them
//! travel at once; one not answered within its deadline is sent again, with the deadline
//! doubling up to [`MAX_RETRY_NS`]. Nothing is ever given up: a drone that comes back is
//! asked again.

use std::collections::VecDeque;

use crate::crtp::TocKind;

/// The longest wait before a request is sent again (ns).
pub(super) const MAX_RETRY_NS: u64 = 1_000_000_000;

/// What an answer is matched by (as cflib's `expected_reply` patterns).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(super) enum Key {
    /// A table's info.
    TocInfo(TocKind),
    /// One item of a table.
    TocItem(TocKind, u16),
    /// A log control command on a block (the reset's block id is 0).
    LogControl {
        /// The command.
        command: u8,
        /// The block.
        block_id: u8,
    },
    /// A parameter read.
    ParamRead(u16),
    /// A parameter write.
    ParamWrite(u16),
}

impl Key {
    /// A TOC request (counted apart: the cache saves these).
    pub(super) fn is_toc(self) -> bool {
        matches!(self, Self::TocInfo(_) | Self::TocItem(..))
    }
}

#[derive(Debug)]
struct Sent {
    key: Key,
    packet: Vec<u8>,
    due_ns: u64,
    attempts: u32,
}

/// What [`InFlight::transmit`] sent.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub(super) struct Sends {
    /// Packets handed out.
    pub packets: u64,
    /// Of which TOC requests.
    pub toc: u64,
    /// Of which sent again.
    pub retries: u64,
    /// The most attempts any request has had so far.
    pub max_attempts: u32,
}

/// The requests of one client.
#[derive(Debug)]
pub(super) struct InFlight {
    waiting: VecDeque<(Key, Vec<u8>)>,
    sent: Vec<Sent>,
    window: usize,
    retry_ns: u64,
}

impl InFlight {
    /// At most `window` requests travelling at once; the first retry after `retry_ns`.
    pub(super) fn new(window: usize, retry_ns: u64) -> Self {
        Self { waiting: VecDeque::new(), sent: Vec::new(), window: window.max(1), retry_ns: retry_ns.max(1) }
    }

    /// Queue `packet`, answered by `key`; ignored if a request with that key is already queued
    /// or travelling.
    pub(super) fn push(&mut self, key: Key, packet: Vec<u8>) {
        if !self.has(key) {
            self.waiting.push_back((key, packet));
        }
    }

    /// A request with `key` is queued or travelling.
    pub(super) fn has(&self, key: Key) -> bool {
        self.sent.iter().any(|s| s.key == key) || self.waiting.iter().any(|(k, _)| *k == key)
    }

    /// The answer to `key` arrived: forget the request. False if none was out (a duplicate
    /// answer to a request sent twice, or an answer to someone else's request).
    pub(super) fn answered(&mut self, key: Key) -> bool {
        let before = self.sent.len();
        self.sent.retain(|s| s.key != key);
        before != self.sent.len()
    }

    /// Forget every request whose key `drop` picks (queued or travelling).
    pub(super) fn cancel(&mut self, drop: impl Fn(Key) -> bool) {
        self.sent.retain(|s| !drop(s.key));
        self.waiting.retain(|(k, _)| !drop(*k));
    }

    /// Nothing queued or travelling.
    #[cfg(test)]
    pub(super) fn is_idle(&self) -> bool {
        self.sent.is_empty() && self.waiting.is_empty()
    }

    /// Append to `out` the requests due at `t_ns`: those past their deadline again, then
    /// queued ones while the window has room.
    pub(super) fn transmit(&mut self, t_ns: u64, out: &mut Vec<Vec<u8>>) -> Sends {
        let mut sends = Sends::default();
        for s in &mut self.sent {
            if t_ns >= s.due_ns {
                s.attempts += 1;
                s.due_ns = t_ns.saturating_add(backoff(self.retry_ns, s.attempts));
                out.push(s.packet.clone());
                sends.packets += 1;
                sends.retries += 1;
                sends.toc += u64::from(s.key.is_toc());
            }
            sends.max_attempts = sends.max_attempts.max(s.attempts);
        }
        while self.sent.len() < self.window {
            let Some((key, packet)) = self.waiting.pop_front() else { break };
            out.push(packet.clone());
            sends.packets += 1;
            sends.toc += u64::from(key.is_toc());
            self.sent.push(Sent { key, packet, due_ns: t_ns.saturating_add(self.retry_ns), attempts: 1 });
        }
        sends
    }
}

/// The wait after the `attempts`-th sending: `retry_ns`, doubled each time, at most
/// [`MAX_RETRY_NS`] (or `retry_ns` if that is longer).
fn backoff(retry_ns: u64, attempts: u32) -> u64 {
    let doubled = retry_ns.saturating_mul(1 << attempts.saturating_sub(1).min(16));
    doubled.min(MAX_RETRY_NS.max(retry_ns))
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_window_bounds_what_travels_and_answers_make_room() {
        let mut f = InFlight::new(2, 200 * MS);
        for id in 0..4 {
            f.push(Key::TocItem(TocKind::Log, id), vec![u8::try_from(id).unwrap()]);
        }
        f.push(Key::TocItem(TocKind::Log, 0), vec![99]);
        let mut out = Vec::new();
        let s = f.transmit(0, &mut out);
        assert_eq!((out, s.packets, s.toc, s.retries), (vec![vec![0], vec![1]], 2, 2, 0));
        assert!(f.answered(Key::TocItem(TocKind::Log, 0)));
        assert!(!f.answered(Key::TocItem(TocKind::Log, 0)), "a duplicate answer");
        let mut out = Vec::new();
        f.transmit(10 * MS, &mut out);
        assert_eq!(out, vec![vec![2]]);
        assert!(!f.is_idle());
    }

    #[test]
    fn unanswered_requests_are_sent_again_with_a_growing_wait() {
        let mut f = InFlight::new(8, 200 * MS);
        f.push(Key::ParamRead(3), vec![7]);
        let mut times = Vec::new();
        for t in (0..5_000).step_by(10) {
            let mut out = Vec::new();
            if f.transmit(t * MS, &mut out).packets > 0 {
                times.push(t);
            }
        }
        assert_eq!(times, [0, 200, 600, 1400, 2400, 3400, 4400], "200, 400, 800, then 1 s");
        f.cancel(|k| matches!(k, Key::ParamRead(_)));
        assert!(f.is_idle());
    }
}
