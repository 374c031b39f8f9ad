//! Tables of contents (TOC), protocol v2, shared by the log (port 5) and parameter (port 2)
//! subsystems on their channel 0 (`log.c` `logTOCProcess`, `param_logic.c`
//! `paramTOCProcess`; cflib `toc.py` `TocFetcher`, used from protocol 4 on).
//!
//! - `GET_INFO_V2` `[3]` answers `[3][u16 count][u32 crc]`, and on the log port two more
//!   bytes, the firmware's limits `[u8 max blocks][u8 max ops]`.
//! - `GET_ITEM_V2` `[2][u16 id]` answers `[2][u16 id][u8 type][group]\0[name]\0`, or `[2]`
//!   alone for an id past the end. Log items carry the type code alone (`type & 0x0F`);
//!   parameter items the whole metadata byte (type, bit 4 extended, bit 5 core, bit 6 read-only).
//!
//! The CRC is the firmware's hash of its whole table: a table with a known CRC need not be
//! fetched again ([`TocCache`]). Names are ISO-8859-1, as cflib decodes them.

use std::{collections::HashMap, sync::Arc};

use super::{CrtpError, MAX_PAYLOAD, ValueType};

/// Command: an item of the table (v2).
pub(super) const CMD_GET_ITEM_V2: u8 = 2;
/// Command: the table's size and CRC (v2).
pub(super) const CMD_GET_INFO_V2: u8 = 3;
/// The channel of the TOC on both ports.
pub(super) const TOC_CHANNEL: u8 = 0;

/// Parameter metadata: extended type information available (`PARAM_EXTENDED`).
pub const PARAM_FLAG_EXTENDED: u8 = 0x10;
/// Parameter metadata: a core parameter (`PARAM_CORE`), kept stable across firmware versions.
pub const PARAM_FLAG_CORE: u8 = 0x20;
/// Parameter metadata: read-only (`PARAM_RONLY`).
pub const PARAM_FLAG_READ_ONLY: u8 = 0x40;
/// Parameter metadata: a group entry (`PARAM_GROUP`), never sent as an item.
const PARAM_FLAG_GROUP: u8 = 0x80;

/// Which subsystem a table belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TocKind {
    /// Log variables (port 5).
    Log,
    /// Parameters (port 2).
    Param,
}

impl TocKind {
    /// Its CRTP port.
    pub fn port(self) -> u8 {
        match self {
            Self::Log => super::PORT_LOG,
            Self::Param => super::PORT_PARAM,
        }
    }

    /// A short name (`log`, `param`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Log => "log",
            Self::Param => "param",
        }
    }
}

/// One entry of a table: a log variable or a parameter.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct TocItem {
    /// Its id (its index among the variables of the table).
    pub id: u16,
    /// The type byte as sent: a log type code (1-8), or a parameter's metadata byte (type code
    /// in bits 3:0, [`PARAM_FLAG_EXTENDED`], [`PARAM_FLAG_CORE`], [`PARAM_FLAG_READ_ONLY`]).
    pub type_code: u8,
    /// Group name (`pm`, `stateEstimate`, ...).
    pub group: String,
    /// Name within the group (`vbat`, `x`, ...).
    pub name: String,
}

impl TocItem {
    /// Its type, for a table of `kind`.
    pub fn value_type(&self, kind: TocKind) -> Option<ValueType> {
        match kind {
            TocKind::Log => ValueType::from_log_code(self.type_code),
            TocKind::Param => ValueType::from_param_code(self.type_code),
        }
    }

    /// `group.name`.
    pub fn full_name(&self) -> String {
        format!("{}.{}", self.group, self.name)
    }

    /// A read-only parameter.
    pub fn read_only(&self) -> bool {
        self.type_code & PARAM_FLAG_READ_ONLY != 0
    }
}

/// A whole table as fetched: every item, ids `0..count` in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Toc {
    kind: TocKind,
    crc: u32,
    items: Vec<TocItem>,
}

/// Why items do not make a table.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TocError {
    /// The items' ids are not `0..n` in order.
    #[error("item {index} has id {id}")]
    BadId {
        /// Position in the list.
        index: usize,
        /// Its id.
        id: u16,
    },
    /// An item's type is not one of the table's kind.
    #[error("{name}: type code {type_code:#04x} is not a {kind:?} type")]
    BadType {
        /// The table's kind.
        kind: TocKind,
        /// The item's name.
        name: String,
        /// Its code.
        type_code: u8,
    },
    /// Two items with the same name.
    #[error("{0} appears twice")]
    Duplicate(String),
}

impl Toc {
    /// A table of `kind` with CRC `crc` from its items, which must have ids `0..n` in order,
    /// valid types and distinct names.
    ///
    /// # Errors
    /// [`TocError`] naming the first item that does not fit.
    pub fn new(kind: TocKind, crc: u32, items: Vec<TocItem>) -> Result<Self, TocError> {
        let mut seen = std::collections::HashSet::with_capacity(items.len());
        for (index, item) in items.iter().enumerate() {
            if usize::from(item.id) != index {
                return Err(TocError::BadId { index, id: item.id });
            }
            if !valid_type(kind, item.type_code) {
                let (name, type_code) = (item.full_name(), item.type_code);
                return Err(TocError::BadType { kind, name, type_code });
            }
            if !seen.insert((item.group.as_str(), item.name.as_str())) {
                return Err(TocError::Duplicate(item.full_name()));
            }
        }
        Ok(Self { kind, crc, items })
    }

    /// Its kind.
    pub fn kind(&self) -> TocKind {
        self.kind
    }

    /// The firmware's CRC of the table.
    pub fn crc(&self) -> u32 {
        self.crc
    }

    /// Every item, by id.
    pub fn items(&self) -> &[TocItem] {
        &self.items
    }

    /// The item called `full_name` (`group.name`).
    pub fn find(&self, full_name: &str) -> Option<&TocItem> {
        let (group, name) = full_name.split_once('.')?;
        self.items.iter().find(|i| i.group == group && i.name == name)
    }

    /// The item with id `id`.
    pub fn get(&self, id: u16) -> Option<&TocItem> {
        self.items.get(usize::from(id))
    }
}

/// Tables already fetched, by kind and CRC: a table whose CRC is known is not fetched again.
/// In memory only; a transport may persist its tables and preload them with [`TocCache::insert`].
#[derive(Debug, Clone, Default)]
pub struct TocCache {
    tables: HashMap<(TocKind, u32), Arc<Toc>>,
}

impl TocCache {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// The table of `kind` with `crc`, if known.
    pub fn get(&self, kind: TocKind, crc: u32) -> Option<Arc<Toc>> {
        self.tables.get(&(kind, crc)).cloned()
    }

    /// Remember `toc` (replacing a table of the same kind and CRC).
    pub fn insert(&mut self, toc: Arc<Toc>) {
        self.tables.insert((toc.kind(), toc.crc()), toc);
    }

    /// Tables known.
    pub fn len(&self) -> usize {
        self.tables.len()
    }

    /// No table known.
    pub fn is_empty(&self) -> bool {
        self.tables.is_empty()
    }

    /// Every table known.
    pub fn tables(&self) -> impl Iterator<Item = &Arc<Toc>> {
        self.tables.values()
    }
}

/// A type byte a table of `kind` may carry.
fn valid_type(kind: TocKind, code: u8) -> bool {
    match kind {
        TocKind::Log => (1..=8).contains(&code),
        TocKind::Param => code & PARAM_FLAG_GROUP == 0 && ValueType::from_param_code(code).is_some(),
    }
}

/// The payload of an item answer (after the header byte).
pub(super) fn encode_item(kind: TocKind, item: &TocItem) -> Result<Vec<u8>, CrtpError> {
    if !valid_type(kind, item.type_code) {
        return Err(CrtpError::UnknownType { port: kind.port(), channel: TOC_CHANNEL, kind: item.type_code });
    }
    let mut p = vec![CMD_GET_ITEM_V2];
    p.extend_from_slice(&item.id.to_le_bytes());
    p.push(item.type_code);
    for (field, text) in [("group", &item.group), ("name", &item.name)] {
        for c in text.chars() {
            match u8::try_from(u32::from(c)) {
                Ok(b) if b != 0 => p.push(b),
                _ => return Err(CrtpError::BadText { field }),
            }
        }
        p.push(0);
    }
    if p.len() > MAX_PAYLOAD {
        return Err(CrtpError::BadLength { expected: MAX_PAYLOAD, got: p.len() });
    }
    Ok(p)
}

/// An item answer's payload after the command byte: `[u16 id][type][group]\0[name]\0`.
pub(super) fn decode_item(kind: TocKind, rest: &[u8]) -> Result<TocItem, CrtpError> {
    let Some((id, rest)) = rest.split_first_chunk::<2>() else {
        return Err(CrtpError::BadLength { expected: 6, got: rest.len() + 1 });
    };
    let Some((&type_code, names)) = rest.split_first() else {
        return Err(CrtpError::BadLength { expected: 6, got: 3 });
    };
    if !valid_type(kind, type_code) {
        return Err(CrtpError::UnknownType { port: kind.port(), channel: TOC_CHANNEL, kind: type_code });
    }
    let text = |b: &[u8]| b.iter().map(|&c| char::from(c)).collect::<String>();
    let parts: Vec<&[u8]> = names.split(|&b| b == 0).collect();
    match parts[..] {
        [group, name, []] => {
            Ok(TocItem { id: u16::from_le_bytes(*id), type_code, group: text(group), name: text(name) })
        }
        _ => Err(CrtpError::BadText { field: "group and name" }),
    }
}

/// Payload of an info answer's common part: `[3][u16 count][u32 crc]`.
pub(super) fn encode_info(count: u16, crc: u32) -> Vec<u8> {
    let mut p = vec![CMD_GET_INFO_V2];
    p.extend_from_slice(&count.to_le_bytes());
    p.extend_from_slice(&crc.to_le_bytes());
    p
}

/// `(count, crc)` of an info answer's first 6 bytes after the command.
pub(super) fn decode_info(rest: &[u8]) -> Option<(u16, u32)> {
    let (count, rest) = rest.split_first_chunk::<2>()?;
    let (crc, _) = rest.split_first_chunk::<4>()?;
    Some((u16::from_le_bytes(*count), u32::from_le_bytes(*crc)))
}

/// A TOC request's payload: `[3]` or `[2][u16 id]`.
pub(super) fn encode_request(item: Option<u16>) -> Vec<u8> {
    match item {
        None => vec![CMD_GET_INFO_V2],
        Some(id) => {
            let [lo, hi] = id.to_le_bytes();
            vec![CMD_GET_ITEM_V2, lo, hi]
        }
    }
}

/// A TOC request's payload: `Ok(None)` for info, `Ok(Some(id))` for an item.
pub(super) fn decode_request(port: u8, payload: &[u8]) -> Result<Option<u16>, CrtpError> {
    match payload {
        [CMD_GET_INFO_V2] => Ok(None),
        [CMD_GET_ITEM_V2, lo, hi] => Ok(Some(u16::from_le_bytes([*lo, *hi]))),
        [CMD_GET_INFO_V2, ..] => Err(CrtpError::BadLength { expected: 1, got: payload.len() }),
        [CMD_GET_ITEM_V2, ..] => Err(CrtpError::BadLength { expected: 3, got: payload.len() }),
        [kind, ..] => Err(CrtpError::UnknownType { port, channel: TOC_CHANNEL, kind: *kind }),
        [] => Err(CrtpError::BadLength { expected: 1, got: 0 }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(id: u16, type_code: u8, group: &str, name: &str) -> TocItem {
        TocItem { id, type_code, group: group.into(), name: name.into() }
    }

    #[test]
    fn item_layout_and_round_trip() {
        let vbat = item(3, 7, "pm", "vbat");
        let p = encode_item(TocKind::Log, &vbat).unwrap();
        assert_eq!(p, [&[2u8, 3, 0, 7][..], b"pm\0vbat\0"].concat());
        assert_eq!(decode_item(TocKind::Log, &p[1..]), Ok(vbat));
        let ro = item(0x0102, 0x08 | PARAM_FLAG_READ_ONLY | PARAM_FLAG_CORE, "firmware", "revision0");
        let p = encode_item(TocKind::Param, &ro).unwrap();
        assert_eq!(&p[..4], [2, 2, 1, 0x68]);
        assert_eq!(decode_item(TocKind::Param, &p[1..]), Ok(ro.clone()));
        assert!(ro.read_only());
        assert_eq!(ro.value_type(TocKind::Param), Some(ValueType::U8));
    }

    #[test]
    fn items_that_cannot_travel_are_refused() {
        assert!(matches!(encode_item(TocKind::Log, &item(0, 9, "a", "b")), Err(CrtpError::UnknownType { .. })));
        assert!(matches!(encode_item(TocKind::Param, &item(0, 0x88, "a", "b")), Err(CrtpError::UnknownType { .. })));
        assert_eq!(encode_item(TocKind::Log, &item(0, 1, "a\0", "b")), Err(CrtpError::BadText { field: "group" }));
        assert_eq!(encode_item(TocKind::Log, &item(0, 1, "a", "é€")), Err(CrtpError::BadText { field: "name" }));
        let long = "n".repeat(24);
        assert!(matches!(encode_item(TocKind::Log, &item(0, 1, "ab", &long)), Err(CrtpError::BadLength { .. })));
        assert_eq!(
            decode_item(TocKind::Log, &[0, 0, 1, b'a', 0, b'b']),
            Err(CrtpError::BadText { field: "group and name" })
        );
        assert!(decode_item(TocKind::Log, &[0, 0, 1, b'a', 0, b'b', 0, 0]).is_err(), "a third string");
        assert!(decode_item(TocKind::Log, &[0]).is_err());
        // Latin-1 survives.
        let latin = item(1, 1, "gr\u{e9}", "x");
        assert_eq!(decode_item(TocKind::Log, &encode_item(TocKind::Log, &latin).unwrap()[1..]), Ok(latin));
    }

    #[test]
    fn requests() {
        assert_eq!(encode_request(None), [3]);
        assert_eq!(encode_request(Some(0x1234)), [2, 0x34, 0x12]);
        assert_eq!(decode_request(5, &[2, 0x34, 0x12]), Ok(Some(0x1234)));
        assert_eq!(decode_request(5, &[3]), Ok(None));
        assert!(decode_request(5, &[3, 0]).is_err());
        assert!(decode_request(5, &[2, 1]).is_err());
        assert_eq!(decode_request(2, &[0]), Err(CrtpError::UnknownType { port: 2, channel: 0, kind: 0 }));
        assert!(decode_request(2, &[]).is_err());
    }

    #[test]
    fn tables_check_ids_types_and_names() {
        let items = vec![item(0, 7, "pm", "vbat"), item(1, 4, "pm", "state")];
        let toc = Toc::new(TocKind::Log, 0xDEAD_BEEF, items.clone()).unwrap();
        assert_eq!(toc.find("pm.state").map(|i| i.id), Some(1));
        assert_eq!(toc.find("pm.nothing"), None);
        assert_eq!(toc.find("nodot"), None);
        assert_eq!(toc.get(0).map(TocItem::full_name).as_deref(), Some("pm.vbat"));
        let swapped = vec![items[1].clone(), items[0].clone()];
        assert_eq!(Toc::new(TocKind::Log, 0, swapped), Err(TocError::BadId { index: 0, id: 1 }));
        let twice = vec![item(0, 7, "pm", "vbat"), item(1, 7, "pm", "vbat")];
        assert_eq!(Toc::new(TocKind::Log, 0, twice), Err(TocError::Duplicate("pm.vbat".into())));
        assert!(
            matches!(Toc::new(TocKind::Param, 0, items), Err(TocError::BadType { .. })),
            "7 is F64 but 4 is no param type"
        );
        let mut cache = TocCache::new();
        cache.insert(Arc::new(toc));
        assert!(cache.get(TocKind::Log, 0xDEAD_BEEF).is_some());
        assert!(cache.get(TocKind::Param, 0xDEAD_BEEF).is_none(), "keyed by kind too");
        assert_eq!(cache.len(), 1);
    }
}
