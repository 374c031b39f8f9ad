//! Command strings of QTM RT: what a client sends, what QTM answers.
//!
//! QTM reads commands case-insensitively; qtm_rt sends them lowercase (`version 1.25`), the C++
//! SDK capitalised (`Version 1.25`, `GetParameters 6D`, `StreamFrames AllFrames 6D`).

/// QTM's first packet on a new connection (a command packet).
pub const WELCOME: &str = "QTM RT Interface connected";

/// Ask for the 6D parameters (an XML packet with the body names).
pub const GET_PARAMETERS_6D: &str = "GetParameters 6D";

/// Stop streaming.
pub const STREAM_FRAMES_STOP: &str = "StreamFrames Stop";

/// How often QTM streams frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamRate {
    /// Every frame QTM computes.
    AllFrames,
    /// At this rate (Hz).
    Frequency(u32),
    /// Every n-th frame.
    FrequencyDivisor(u32),
}

/// `Version M.m`: select the protocol version (QTM answers `Version set to M.m`).
pub fn version_command(major: u32, minor: u32) -> String {
    format!("Version {major}.{minor}")
}

/// The version in QTM's answer `Version set to M.m`, if it is one.
pub fn parse_version_set(response: &str) -> Option<(u32, u32)> {
    let rest = strip_prefix_ignore_case(response.trim(), "version set to ")?;
    parse_version(rest.trim())
}

/// `StreamFrames <rate> <components...>` over the command's TCP connection, e.g.
/// `StreamFrames AllFrames 6D`.
pub fn stream_frames(rate: StreamRate, components: &[&str]) -> String {
    let rate = match rate {
        StreamRate::AllFrames => "AllFrames".to_string(),
        StreamRate::Frequency(n) => format!("Frequency:{n}"),
        StreamRate::FrequencyDivisor(n) => format!("FrequencyDivisor:{n}"),
    };
    format!("StreamFrames {rate} {}", components.join(" "))
}

/// A client's command, as a server reads it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ClientCommand {
    /// `Version M.m`.
    Version(u32, u32),
    /// `GetParameters <parts...>` (parts lowercased).
    GetParameters(Vec<String>),
    /// `StreamFrames <rate> <components...>` (components lowercased); `None` rate when
    /// unreadable.
    StreamFrames {
        /// The rate.
        rate: Option<StreamRate>,
        /// The components, e.g. `["6d", "6dres"]`.
        components: Vec<String>,
    },
    /// `StreamFrames Stop`.
    StreamFramesStop,
    /// Anything else (trimmed).
    Other(String),
}

/// Parse a command string (case-insensitive, as QTM does).
pub fn parse_command(command: &str) -> ClientCommand {
    let lower = command.trim().to_ascii_lowercase();
    let mut words = lower.split_ascii_whitespace();
    match words.next() {
        Some("version") => match words.next().and_then(parse_version) {
            Some((major, minor)) => ClientCommand::Version(major, minor),
            None => ClientCommand::Other(command.trim().to_string()),
        },
        Some("getparameters") => ClientCommand::GetParameters(words.map(str::to_string).collect()),
        Some("streamframes") => {
            let rest: Vec<&str> = words.collect();
            if rest == ["stop"] {
                return ClientCommand::StreamFramesStop;
            }
            let (rate, used) = parse_rate(&rest);
            ClientCommand::StreamFrames { rate, components: rest[used..].iter().map(|s| s.to_string()).collect() }
        }
        _ => ClientCommand::Other(command.trim().to_string()),
    }
}

/// The rate at the start of `words` (lowercase) and how many words it took; accepts
/// `frequency:n` and the C++ SDK's `frequencydivisor: n`.
fn parse_rate(words: &[&str]) -> (Option<StreamRate>, usize) {
    let Some(first) = words.first() else { return (None, 0) };
    if *first == "allframes" {
        return (Some(StreamRate::AllFrames), 1);
    }
    let Some((name, value)) = first.split_once(':') else { return (None, 0) };
    let (value, used) = match (value, words.get(1)) {
        ("", Some(next)) => (*next, 2),
        _ => (value, 1),
    };
    let Ok(n) = value.parse::<u32>() else { return (None, used) };
    match name {
        "frequency" => (Some(StreamRate::Frequency(n)), used),
        "frequencydivisor" => (Some(StreamRate::FrequencyDivisor(n)), used),
        _ => (None, used),
    }
}

fn parse_version(s: &str) -> Option<(u32, u32)> {
    let (major, minor) = s.split_once('.')?;
    Some((major.parse().ok()?, minor.parse().ok()?))
}

fn strip_prefix_ignore_case<'a>(s: &'a str, prefix: &str) -> Option<&'a str> {
    let head = s.get(..prefix.len())?;
    head.eq_ignore_ascii_case(prefix).then(|| &s[prefix.len()..])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_round_trip_through_the_parser() {
        assert_eq!(parse_command(&version_command(1, 25)), ClientCommand::Version(1, 25));
        assert_eq!(parse_command("version 1.25"), ClientCommand::Version(1, 25));
        assert_eq!(parse_command(GET_PARAMETERS_6D), ClientCommand::GetParameters(vec!["6d".into()]));
        assert_eq!(
            parse_command(&stream_frames(StreamRate::FrequencyDivisor(2), &["6D", "6DRes"])),
            ClientCommand::StreamFrames {
                rate: Some(StreamRate::FrequencyDivisor(2)),
                components: vec!["6d".into(), "6dres".into()]
            }
        );
        assert_eq!(
            parse_command("StreamFrames FrequencyDivisor: 4 6D"),
            ClientCommand::StreamFrames { rate: Some(StreamRate::FrequencyDivisor(4)), components: vec!["6d".into()] }
        );
        assert_eq!(parse_command(STREAM_FRAMES_STOP), ClientCommand::StreamFramesStop);
        assert_eq!(parse_version_set("Version set to 1.25"), Some((1, 25)));
        assert_eq!(parse_version_set("Version NOT supported"), None);
        assert_eq!(parse_version_set("é"), None);
    }
}
