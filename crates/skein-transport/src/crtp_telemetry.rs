//! What Crazyflie links (`udp://`, `radio://`) add around the pure
//! [`skein_link::crtp::telemetry::TelemetryClient`]: the tables of contents kept across links
//! and runs ([`TocStore`], one JSON file per table, as cflib's `TocCache` keeps
//! `%08X.json`), and [`LinkTelemetry`], which a link's `poll` feeds with what arrives and asks
//! for what to send.

use std::{
    path::{Path, PathBuf},
    sync::{Arc, Mutex, MutexGuard},
};

use serde::{Deserialize, Serialize};
use skein_link::{
    Telemetry,
    crtp::{
        Toc, TocCache, TocItem, TocKind,
        telemetry::{Incoming, TelemetryClient, TelemetryConfig, TelemetryError},
    },
};

/// How Crazyflie links use the log and parameter subsystems.
#[derive(Debug, Clone, PartialEq)]
pub struct CrtpOptions {
    /// Log blocks, their rates and the parameters to set at connection; `None`: no telemetry
    /// (nothing is sent on ports 2 and 5).
    pub telemetry: Option<TelemetryConfig>,
    /// Where fetched tables are kept across runs (see [`TocStore::default_dir`]); `None`: in
    /// memory only, shared by the links of one [`crate::Transports`].
    pub toc_cache_dir: Option<PathBuf>,
}

impl Default for CrtpOptions {
    fn default() -> Self {
        Self { telemetry: Some(TelemetryConfig::default()), toc_cache_dir: None }
    }
}

/// Tables of contents known to every link that shares this store (clones share it), and,
/// with a directory, kept in `log-XXXXXXXX.json` / `param-XXXXXXXX.json` files (CRC in hex)
/// so that a second connection, in this run or the next, need not fetch them.
#[derive(Debug, Clone, Default)]
pub struct TocStore {
    cache: Arc<Mutex<TocCache>>,
    dir: Option<PathBuf>,
}

/// One table as a file holds it.
#[derive(Debug, Serialize, Deserialize)]
struct TocFile {
    kind: String,
    crc: u32,
    items: Vec<ItemFile>,
}

#[derive(Debug, Serialize, Deserialize)]
struct ItemFile {
    id: u16,
    #[serde(rename = "type")]
    type_code: u8,
    group: String,
    name: String,
}

impl TocStore {
    /// A store in memory only.
    pub fn in_memory() -> Self {
        Self::default()
    }

    /// A store kept in `dir`: every table file already there is loaded (files that do not
    /// parse, or whose name does not match their content, are skipped with a warning); the
    /// directory is created when the first table is saved.
    pub fn persistent(dir: impl Into<PathBuf>) -> Self {
        let dir = dir.into();
        let mut cache = TocCache::new();
        if let Ok(entries) = std::fs::read_dir(&dir) {
            for path in entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "json")) {
                match load(&path) {
                    Ok(toc) => cache.insert(Arc::new(toc)),
                    Err(why) => tracing::warn!(file = %path.display(), %why, "CRTP TOC cache file skipped"),
                }
            }
        }
        Self { cache: Arc::new(Mutex::new(cache)), dir: Some(dir) }
    }

    /// The user's cache directory for tables: `$XDG_CACHE_HOME/skein/crtp-toc`, else
    /// `$HOME/.cache/skein/crtp-toc`; `None` without either variable.
    pub fn default_dir() -> Option<PathBuf> {
        let base = std::env::var_os("XDG_CACHE_HOME")
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").filter(|v| !v.is_empty()).map(|h| PathBuf::from(h).join(".cache")))?;
        Some(base.join("skein").join("crtp-toc"))
    }

    /// Its directory, if it keeps files.
    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    fn lock(&self) -> MutexGuard<'_, TocCache> {
        self.cache.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The tables known now.
    pub fn snapshot(&self) -> TocCache {
        self.lock().clone()
    }

    /// Tables known.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    /// No table known.
    pub fn is_empty(&self) -> bool {
        self.lock().is_empty()
    }

    /// Remember `toc`, and write its file if the store has a directory (written to a
    /// temporary file, then renamed, so a reader never sees half a table).
    ///
    /// # Errors
    /// The directory or file could not be written (the table is still kept in memory).
    pub fn save(&self, toc: &Arc<Toc>) -> std::io::Result<()> {
        self.lock().insert(toc.clone());
        let Some(dir) = &self.dir else { return Ok(()) };
        std::fs::create_dir_all(dir)?;
        let file = TocFile {
            kind: toc.kind().name().into(),
            crc: toc.crc(),
            items: toc
                .items()
                .iter()
                .map(|i| ItemFile { id: i.id, type_code: i.type_code, group: i.group.clone(), name: i.name.clone() })
                .collect(),
        };
        let json = serde_json::to_vec_pretty(&file).map_err(std::io::Error::other)?;
        let path = dir.join(file_name(toc.kind(), toc.crc()));
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, json)?;
        std::fs::rename(&tmp, &path)
    }
}

/// `log-XXXXXXXX.json` or `param-XXXXXXXX.json`.
fn file_name(kind: TocKind, crc: u32) -> String {
    format!("{}-{crc:08X}.json", kind.name())
}

/// One table file.
fn load(path: &Path) -> Result<Toc, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let file: TocFile = serde_json::from_slice(&bytes).map_err(|e| e.to_string())?;
    let kind = match file.kind.as_str() {
        "log" => TocKind::Log,
        "param" => TocKind::Param,
        other => return Err(format!("unknown kind {other:?}")),
    };
    if path.file_name().and_then(|n| n.to_str()) != Some(file_name(kind, file.crc).as_str()) {
        return Err("file name does not match its kind and CRC".into());
    }
    let items = file
        .items
        .into_iter()
        .map(|i| TocItem { id: i.id, type_code: i.type_code, group: i.group, name: i.name })
        .collect();
    Toc::new(kind, file.crc, items).map_err(|e| e.to_string())
}

/// A link's telemetry client, if it runs one, and the store its tables go to.
#[derive(Debug)]
pub(crate) struct LinkTelemetry {
    client: Option<TelemetryClient>,
    store: TocStore,
    packets: Vec<Vec<u8>>,
}

impl LinkTelemetry {
    /// A client for `config` (none for `None`) that starts from the tables in `store`.
    pub(crate) fn new(config: Option<TelemetryConfig>, store: TocStore) -> Result<Self, TelemetryError> {
        let client = config.map(|c| TelemetryClient::new(c, store.snapshot())).transpose()?;
        Ok(Self { client, store, packets: Vec::new() })
    }

    /// The client, if the link runs one.
    pub(crate) fn client(&self) -> Option<&TelemetryClient> {
        self.client.as_ref()
    }

    /// The client, mutably.
    pub(crate) fn client_mut(&mut self) -> Option<&mut TelemetryClient> {
        self.client.as_mut()
    }

    /// A packet from the drone at `t_ns`.
    pub(crate) fn incoming(&mut self, t_ns: u64, packet: &[u8], out: &mut Vec<Telemetry>) -> Incoming {
        self.client.as_mut().map_or(Incoming::Other, |c| c.handle(t_ns, packet, out))
    }

    /// The packets to send at `t_ns`; saves the tables fetched since the last call.
    pub(crate) fn outgoing(&mut self, t_ns: u64, out: &mut Vec<Telemetry>) -> std::vec::Drain<'_, Vec<u8>> {
        if let Some(c) = self.client.as_mut() {
            c.transmit(t_ns, &mut self.packets, out);
            for toc in c.take_new_tocs() {
                if let Err(e) = self.store.save(&toc) {
                    tracing::warn!(error = %e, kind = toc.kind().name(), "CRTP TOC not saved");
                }
            }
        }
        self.packets.drain(..)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toc(kind: TocKind, crc: u32) -> Arc<Toc> {
        let items = vec![TocItem {
            id: 0,
            type_code: if kind == TocKind::Log { 7 } else { 0x28 },
            group: "pm".into(),
            name: "v\u{e9}".into(),
        }];
        Arc::new(Toc::new(kind, crc, items).unwrap())
    }

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("skein-toc-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn tables_survive_a_restart_through_their_files() {
        let dir = temp_dir("restart");
        let store = TocStore::persistent(&dir);
        assert!(store.is_empty());
        store.save(&toc(TocKind::Log, 0xAB)).unwrap();
        store.save(&toc(TocKind::Param, 0xAB)).unwrap();
        assert!(dir.join("log-000000AB.json").exists() && dir.join("param-000000AB.json").exists());
        let again = TocStore::persistent(&dir);
        assert_eq!(again.len(), 2);
        assert_eq!(again.snapshot().get(TocKind::Log, 0xAB), Some(toc(TocKind::Log, 0xAB)));
        std::fs::write(dir.join("log-00000001.json"), b"{not json").unwrap();
        std::fs::write(dir.join("log-00000002.json"), std::fs::read(dir.join("log-000000AB.json")).unwrap()).unwrap();
        assert_eq!(TocStore::persistent(&dir).len(), 2, "a broken file and a misnamed one are skipped");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn clones_share_and_memory_stores_write_nothing() {
        let store = TocStore::in_memory();
        let other = store.clone();
        other.save(&toc(TocKind::Log, 1)).unwrap();
        assert_eq!((store.len(), store.dir()), (1, None));
    }

    #[test]
    fn no_config_no_client() {
        let mut t = LinkTelemetry::new(None, TocStore::in_memory()).unwrap();
        assert!(t.client().is_none());
        assert_eq!(t.outgoing(0, &mut Vec::new()).count(), 0);
        assert_eq!(t.incoming(0, &[0x5C, 3], &mut Vec::new()), Incoming::Other);
        let bad = TelemetryConfig { state_period_ms: 3, ..TelemetryConfig::default() };
        assert!(LinkTelemetry::new(Some(bad), TocStore::in_memory()).is_err());
    }
}
