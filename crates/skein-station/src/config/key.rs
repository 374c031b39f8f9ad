//! `[link] mavlink_key_file`: the MAVLink signing key of a flight, read from a file of its own.
//!
//! The file holds the 32-byte key as 64 hexadecimal digits (upper or lower case), optionally
//! surrounded by whitespace (a trailing newline): what `openssl rand -hex 32` writes. The key
//! never goes into the config, whose text every flight log keeps.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{ConfigError, FlightConfig};

/// The key, from the text of a key file.
pub fn parse_mavlink_key(text: &str) -> Result<[u8; 32], String> {
    let hex = text.trim();
    if hex.len() != 64 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        let what = if hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            format!("{} hex digits", hex.len())
        } else {
            "other characters".to_string()
        };
        return Err(format!("must hold the 32-byte key as 64 hex digits, found {what}"));
    }
    let mut key = [0u8; 32];
    for (i, byte) in key.iter_mut().enumerate() {
        let digits = &hex[2 * i..2 * i + 2];
        *byte = u8::from_str_radix(digits, 16).map_err(|e| e.to_string())?;
    }
    Ok(key)
}

/// Read the key file at `path`.
pub fn read_mavlink_key(path: &Path) -> Result<[u8; 32], String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    parse_mavlink_key(&text).map_err(|why| format!("{}: {why}", path.display()))
}

/// Where `mavlink_key_file` is in `text` (line and column, 1-based).
fn key_line_col(text: &str) -> Option<(usize, usize)> {
    #[derive(Deserialize)]
    struct File {
        link: Option<Link>,
    }
    #[derive(Deserialize)]
    struct Link {
        mavlink_key_file: Option<toml::Spanned<String>>,
    }
    let span = toml::from_str::<File>(text).ok()?.link?.mavlink_key_file?.span();
    let before = text.get(..span.start)?;
    Some((before.matches('\n').count() + 1, before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1))
}

impl FlightConfig {
    /// The key file's path, resolved against the config file's directory.
    pub fn mavlink_key_path(&self) -> Option<PathBuf> {
        let file = self.link.mavlink_key_file.as_ref()?;
        Some(self.dir.join(file))
    }

    /// The MAVLink signing key, read from `link.mavlink_key_file` now (`None` when the config
    /// names no file). Errors name the file, line and key.
    pub fn mavlink_key(&self) -> Result<Option<[u8; 32]>, ConfigError> {
        let Some(path) = self.mavlink_key_path() else { return Ok(None) };
        let key = read_mavlink_key(&path).map_err(|reason| ConfigError {
            line_col: key_line_col(&self.source_toml),
            ..ConfigError::new(&self.file, "link.mavlink_key_file", reason)
        })?;
        Ok(Some(key))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_file_holds_64_hex_digits() {
        let hex = "00112233445566778899aabbccddeeff00112233445566778899AABBCCDDEEFF\n";
        let key = parse_mavlink_key(hex).unwrap();
        assert_eq!((key[0], key[1], key[15], key[31]), (0x00, 0x11, 0xff, 0xff));
        assert!(parse_mavlink_key(&hex[..62]).unwrap_err().contains("found 62 hex digits"));
        assert!(parse_mavlink_key(&hex.replace('a', "g")).unwrap_err().contains("other characters"));
        assert!(parse_mavlink_key("").is_err());
    }

    #[test]
    fn the_key_files_place_in_the_config_is_found() {
        let text = "name = \"x\"\n[link]\nsetpoint_rate_hz = 50.0\nmavlink_key_file = \"k.hex\"\n";
        assert_eq!(key_line_col(text), Some((4, 20)));
        assert_eq!(key_line_col("[link]\n"), None);
    }
}
