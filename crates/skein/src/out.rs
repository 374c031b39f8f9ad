//! Output that never panics nor changes what a command does: a reader that went away
//! (`skein fly | head`), a closed standard error or a full disk lose lines, not flights.

/// `println!` that never panics nor stops the command: a reader that went away (`| head`) or
/// a full disk must not change what a flight does or its exit code; the first failure is kept
/// for the end (see [`output_failure`]).
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::out::say_line(format_args!($($arg)*))
    };
}

/// `eprintln!` that never panics (standard error may be a closed pipe too).
macro_rules! tell {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// The first failure to write standard output, if any.
static OUTPUT_FAILURE: std::sync::Mutex<Option<std::io::Error>> = std::sync::Mutex::new(None);

/// Write one line to standard output, keeping the first failure.
pub(crate) fn say_line(args: std::fmt::Arguments<'_>) {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.write_all(b"\n")) {
        OUTPUT_FAILURE.lock().unwrap_or_else(std::sync::PoisonError::into_inner).get_or_insert(e);
    }
}

/// Why standard output could not be written, unless its reader just went away.
pub(crate) fn output_failure() -> Option<std::io::Error> {
    let failure = OUTPUT_FAILURE.lock().unwrap_or_else(std::sync::PoisonError::into_inner).take();
    failure.filter(|e| e.kind() != std::io::ErrorKind::BrokenPipe)
}

/// The process's log lines on standard error, de-duplicated as the flight's events are: the
/// first of a kind at once, its repeats counted and summed up at most every 5 s (a warning per
/// frame must not become thousands of lines).
pub(crate) struct Deduped;

/// The kinds of log line seen so far (200 at most) and when each was last shown.
static LOG_LINES: std::sync::Mutex<Option<skein_console::EventLog>> = std::sync::Mutex::new(None);

impl std::io::Write for Deduped {
    /// One call is one tracing event (tracing-subscriber writes each whole); never fails.
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let text = String::from_utf8_lossy(buf);
        let now_ns = u64::try_from(START.elapsed().as_nanos()).unwrap_or(u64::MAX);
        let mut lines = LOG_LINES.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let log = lines.get_or_insert_with(|| skein_console::EventLog::new(200, 5_000_000_000));
        for shown in dedup(log, now_ns, &text) {
            // Never fails: standard error may be a closed pipe.
            let _ = writeln!(std::io::stderr(), "{shown}");
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The lines of `text` to show now, the others counted in `log`.
fn dedup(log: &mut skein_console::EventLog, now_ns: u64, text: &str) -> Vec<String> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .filter_map(|line| {
            let (level, message) = split_log_line(line);
            log.push(now_ns, level, "log", message)
        })
        .collect()
}

/// When the process started (log lines are timed from it).
static START: std::sync::LazyLock<std::time::Instant> = std::sync::LazyLock::new(std::time::Instant::now);

/// A tracing line (`2026-12-17T09:39:06.577455Z  WARN target: message`) as its level and the
/// rest, the timestamp dropped.
fn split_log_line(line: &str) -> (skein_console::Level, &str) {
    use skein_console::Level;
    let rest = line.split_once(' ').map_or(line, |(_, r)| r).trim_start();
    let (word, after) = rest.split_once(' ').unwrap_or((rest, ""));
    let level = match word {
        "ERROR" => Level::Error,
        "WARN" => Level::Warning,
        _ => Level::Info,
    };
    if matches!(word, "ERROR" | "WARN" | "INFO" | "DEBUG" | "TRACE") {
        (level, after.trim_start())
    } else {
        (level, rest)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_lines_lose_their_timestamp_and_keep_their_level() {
        let (level, msg) =
            split_log_line("2026-12-17T09:39:06.577455Z  WARN skein_station::swarm::air: hold setpoint not sent");
        assert!(matches!(level, skein_console::Level::Warning));
        assert_eq!(msg, "skein_station::swarm::air: hold setpoint not sent");
    }

    #[test]
    fn a_warning_per_frame_is_one_line_then_a_count_every_five_seconds() {
        let mut log = skein_console::EventLog::new(200, 5_000_000_000);
        let mut shown = Vec::new();
        for k in 0..1000u64 {
            let line =
                format!("2026-12-17T09:39:{:02}.5Z  WARN skein_transport: frame {k} dropped: 0.{k} m off\n", k % 60);
            shown.extend(dedup(&mut log, k * 10_000_000, &line));
        }
        assert_eq!(shown.len(), 2, "{shown:?}");
        assert!(shown[0].starts_with("warn  log") && shown[0].ends_with("frame 0 dropped: 0.0 m off"), "{shown:?}");
        assert!(shown[1].contains("(500 more since)"), "{shown:?}");
        let other = dedup(&mut log, 10_000_000_000, "t  ERROR skein_station: controller task stopped");
        assert_eq!(other.len(), 1);
    }
}
