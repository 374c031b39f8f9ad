//! Where a dotted key is in a config's text, and every section's type errors at once.

use serde::de::DeserializeOwned;
use toml::de::{DeTable, DeValue, ValueDeserializer};

use super::ConfigError;

/// 1-based line and column of byte `at` of `text`.
pub(super) fn line_col(text: &str, at: usize) -> (usize, usize) {
    let before = &text[..floor_char(text, at.min(text.len()))];
    (before.matches('\n').count() + 1, before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1)
}

fn floor_char(text: &str, mut at: usize) -> usize {
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    at
}

/// Segments of a dotted key: `drones[2].goal` is `drones`, `[2]`, `goal`.
fn segments(key: &str) -> Vec<&str> {
    let mut out = Vec::new();
    for part in key.split('.') {
        let (name, rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if !name.is_empty() {
            out.push(name);
        }
        out.extend(rest.split_inclusive(']').filter(|s| !s.is_empty()));
    }
    out
}

/// Line and column of `key`'s value (or of the deepest table on its path that exists).
pub(super) fn locate(text: &str, key: &str) -> Option<(usize, usize)> {
    let root = DeTable::parse(text).ok()?;
    let mut value: Option<&toml::Spanned<DeValue<'_>>> = None;
    let mut table = Some(root.get_ref());
    let mut span = None;
    for seg in segments(key) {
        let next = match (seg.strip_prefix('[').and_then(|s| s.strip_suffix(']')), value) {
            (Some(i), Some(v)) => match v.get_ref() {
                DeValue::Array(a) => i.parse::<usize>().ok().and_then(|i| a.get(i)),
                _ => None,
            },
            (None, _) => table.and_then(|t| t.get(seg)),
            _ => None,
        };
        let Some(next) = next else { break };
        span = Some(next.span());
        table = match next.get_ref() {
            DeValue::Table(t) => Some(t),
            _ => None,
        };
        value = Some(next);
    }
    span.map(|s| line_col(text, s.start))
}

/// The type errors of one value, deserialised as `T`, its keys under `prefix`.
pub(super) fn type_errors<T: DeserializeOwned>(
    file: &str,
    text: &str,
    prefix: &str,
    value: &toml::Spanned<DeValue<'_>>,
) -> Option<ConfigError> {
    let de = ValueDeserializer::from(value.clone());
    let e = serde_path_to_error::deserialize::<_, T>(de).err()?;
    let inner = e.path().to_string();
    let key = match inner.as_str() {
        "." => prefix.to_string(),
        p if p.starts_with('[') => format!("{prefix}{p}"),
        p => format!("{prefix}.{p}"),
    };
    let at = e.inner().span().map(|s| s.start).unwrap_or(value.span().start);
    Some(ConfigError {
        file: file.into(),
        key,
        line_col: Some(line_col(text, at)),
        reason: e.inner().message().trim().into(),
        also: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str =
        "name = \"x\"\n[mpc]\nh_s = 0.2\n[[drones]]\nname = \"a\"\n[[drones]]\nname = \"b\"\ngoal = [1, 2, 3]\n";

    #[test]
    fn keys_are_found_down_tables_and_arrays() {
        assert_eq!(segments("drones[1].goal"), ["drones", "[1]", "goal"]);
        assert_eq!(segments("sitl.mocap_faults[0][1]"), ["sitl", "mocap_faults", "[0]", "[1]"]);
        assert_eq!(locate(TEXT, "mpc.h_s"), Some((3, 7)));
        assert_eq!(locate(TEXT, "drones[1].goal"), Some((8, 8)));
        assert_eq!(locate(TEXT, "drones[0].name"), Some((5, 8)));
        // A key that is not written (a default) points at its table.
        assert_eq!(locate(TEXT, "mpc.eta").map(|l| l.0), locate(TEXT, "mpc").map(|l| l.0));
        assert_eq!(locate(TEXT, "bus.drop_prob"), None);
    }
}
