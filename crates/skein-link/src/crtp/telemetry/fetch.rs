//! Fetching one table of contents: its info (count and CRC), then, unless a table with that
//! CRC is cached, every item, several at a time.

use std::sync::Arc;

use super::inflight::{InFlight, Key};
use crate::crtp::{
    CrtpError, LogRequest, ParamRequest, Toc, TocCache, TocItem, TocKind, encode_log_request, encode_param_request,
};

/// How many times a fetch starts over (the table changed under it) before it gives up.
const MAX_RESTARTS: u32 = 3;

/// Where a fetch is.
#[derive(Debug)]
pub(super) enum Fetch {
    /// The info request is out.
    Info,
    /// Items are being fetched.
    Items {
        /// The table's CRC.
        crc: u32,
        /// Items received so far, by id.
        items: Vec<Option<TocItem>>,
    },
    /// Done.
    Done(Arc<Toc>),
    /// Given up, with the reason.
    Failed(String),
}

/// What one answer did to a fetch.
#[derive(Debug, PartialEq, Eq)]
pub(super) enum Progress {
    /// Nothing new (a duplicate, or not ours).
    None,
    /// An item or the info arrived.
    Some,
    /// The table is complete: from the cache (`true`) or fetched.
    Done {
        /// Found in the cache.
        cached: bool,
    },
    /// The fetch failed (see [`Fetch::Failed`]).
    Failed,
}

/// One table being fetched.
#[derive(Debug)]
pub(super) struct TocFetch {
    kind: TocKind,
    /// Where it is.
    pub(super) state: Fetch,
    restarts: u32,
}

/// The request packet for item `id` (or the info, `None`) of a table of `kind`.
fn request(kind: TocKind, id: Option<u16>) -> Result<Vec<u8>, CrtpError> {
    match (kind, id) {
        (TocKind::Log, None) => encode_log_request(&LogRequest::TocInfo),
        (TocKind::Log, Some(id)) => encode_log_request(&LogRequest::TocItem { id }),
        (TocKind::Param, None) => encode_param_request(&ParamRequest::TocInfo),
        (TocKind::Param, Some(id)) => encode_param_request(&ParamRequest::TocItem { id }),
    }
}

fn push(out: &mut InFlight, kind: TocKind, id: Option<u16>) {
    let key = id.map_or(Key::TocInfo(kind), |id| Key::TocItem(kind, id));
    if let Ok(packet) = request(kind, id) {
        out.push(key, packet);
    }
}

impl TocFetch {
    /// Start fetching the table of `kind`: its info request goes into `out`.
    pub(super) fn start(kind: TocKind, out: &mut InFlight) -> Self {
        push(out, kind, None);
        Self { kind, state: Fetch::Info, restarts: 0 }
    }

    /// The table, once done.
    pub(super) fn toc(&self) -> Option<&Arc<Toc>> {
        match &self.state {
            Fetch::Done(toc) => Some(toc),
            _ => None,
        }
    }

    /// The info arrived: take the table from `cache` or ask for every item.
    pub(super) fn info(&mut self, count: u16, crc: u32, cache: &TocCache, out: &mut InFlight) -> Progress {
        if !out.answered(Key::TocInfo(self.kind)) || !matches!(self.state, Fetch::Info) {
            return Progress::None;
        }
        if let Some(toc) = cache.get(self.kind, crc).filter(|t| t.items().len() == usize::from(count)) {
            self.state = Fetch::Done(toc);
            return Progress::Done { cached: true };
        }
        for id in 0..count {
            push(out, self.kind, Some(id));
        }
        self.state = Fetch::Items { crc, items: vec![None; usize::from(count)] };
        self.finish_if_complete()
    }

    /// An item arrived.
    pub(super) fn item(&mut self, item: TocItem, out: &mut InFlight) -> Progress {
        if !out.answered(Key::TocItem(self.kind, item.id)) {
            return Progress::None;
        }
        let Fetch::Items { items, .. } = &mut self.state else { return Progress::None };
        let Some(slot) = items.get_mut(usize::from(item.id)) else { return Progress::None };
        *slot = Some(item);
        self.finish_if_complete()
    }

    /// The firmware has no item with an id we asked for: its table is not the one its info
    /// described (it changed, or the info was someone else's). Start over.
    pub(super) fn no_such_item(&mut self, out: &mut InFlight) -> Progress {
        if !matches!(self.state, Fetch::Items { .. }) {
            return Progress::None;
        }
        let kind = self.kind;
        out.cancel(|k| k == Key::TocInfo(kind) || matches!(k, Key::TocItem(k2, _) if k2 == kind));
        self.restarts += 1;
        if self.restarts > MAX_RESTARTS {
            self.state = Fetch::Failed(format!("{} TOC: items missing after {MAX_RESTARTS} restarts", kind.name()));
            return Progress::Failed;
        }
        push(out, kind, None);
        self.state = Fetch::Info;
        Progress::Some
    }

    fn finish_if_complete(&mut self) -> Progress {
        let Fetch::Items { crc, items } = &self.state else { return Progress::None };
        if items.iter().any(Option::is_none) {
            return Progress::Some;
        }
        let items = items.iter().flatten().cloned().collect();
        match Toc::new(self.kind, *crc, items) {
            Ok(toc) => {
                self.state = Fetch::Done(Arc::new(toc));
                Progress::Done { cached: false }
            }
            Err(e) => {
                self.state = Fetch::Failed(format!("{} TOC unusable: {e}", self.kind.name()));
                Progress::Failed
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(id: u16, name: &str) -> TocItem {
        TocItem { id, type_code: 7, group: "g".into(), name: name.into() }
    }

    fn sent(f: &mut InFlight) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        f.transmit(0, &mut out);
        out
    }

    #[test]
    fn fetches_every_item_then_hits_the_cache() {
        let mut out = InFlight::new(8, 1);
        let mut f = TocFetch::start(TocKind::Log, &mut out);
        assert_eq!(sent(&mut out), vec![vec![0x5C, 3]]);
        assert_eq!(f.info(2, 0xAB, &TocCache::new(), &mut out), Progress::Some);
        assert_eq!(sent(&mut out), vec![vec![0x5C, 2, 0, 0], vec![0x5C, 2, 1, 0]]);
        assert_eq!(f.item(item(1, "b"), &mut out), Progress::Some);
        assert_eq!(f.item(item(1, "b"), &mut out), Progress::None, "twice");
        assert_eq!(f.item(item(0, "a"), &mut out), Progress::Done { cached: false });
        let toc = f.toc().unwrap().clone();
        assert_eq!((toc.crc(), toc.items().len()), (0xAB, 2));
        let mut cache = TocCache::new();
        cache.insert(toc);
        let mut again = TocFetch::start(TocKind::Log, &mut out);
        sent(&mut out);
        assert_eq!(again.info(2, 0xAB, &cache, &mut out), Progress::Done { cached: true });
        assert!(out.is_idle(), "no item asked for");
    }

    #[test]
    fn a_table_that_changes_underneath_is_fetched_again_then_given_up() {
        let mut out = InFlight::new(8, 1);
        let mut f = TocFetch::start(TocKind::Param, &mut out);
        sent(&mut out);
        for _ in 0..MAX_RESTARTS {
            assert_eq!(f.info(3, 1, &TocCache::new(), &mut out), Progress::Some);
            assert_eq!(f.no_such_item(&mut out), Progress::Some);
            assert_eq!(sent(&mut out), vec![vec![0x2C, 3]], "asks for the info again");
        }
        f.info(3, 1, &TocCache::new(), &mut out);
        assert_eq!(f.no_such_item(&mut out), Progress::Failed);
        assert!(matches!(f.state, Fetch::Failed(_)));
    }

    #[test]
    fn an_empty_table_is_done_at_once_and_a_bad_one_fails() {
        let mut out = InFlight::new(8, 1);
        let mut f = TocFetch::start(TocKind::Log, &mut out);
        sent(&mut out);
        assert_eq!(f.info(0, 5, &TocCache::new(), &mut out), Progress::Done { cached: false });
        let mut f = TocFetch::start(TocKind::Log, &mut out);
        sent(&mut out);
        f.info(2, 6, &TocCache::new(), &mut out);
        sent(&mut out);
        f.item(item(0, "same"), &mut out);
        assert_eq!(f.item(item(1, "same"), &mut out), Progress::Failed);
    }
}
