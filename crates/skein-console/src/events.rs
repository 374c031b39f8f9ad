//! Events, de-duplicated: a warning repeated every frame is counted, not printed a thousand
//! times. Pure: time is an argument.
//!
//! Two events are the same when they come from the same source, at the same level, with the
//! same message once its numbers are blanked (`jump of 0.613 m rejected` and `jump of 0.619 m
//! rejected` are one event). The first of a kind is shown at once; repeats are counted, and a
//! kind that repeated is shown again with its count once `summary_every_ns` has passed since it
//! was last shown.

use std::collections::VecDeque;

/// How serious an event is (the station's `EventLevel`, kept separate so this stays pure).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// Routine.
    Info,
    /// Handled by the ladder.
    Warning,
    /// Needs attention.
    Error,
}

impl Level {
    /// The level's word as printed.
    pub fn as_str(self) -> &'static str {
        match self {
            Level::Info => "info",
            Level::Warning => "warn",
            Level::Error => "ERROR",
        }
    }
}

/// One kind of event and how often it came.
#[derive(Debug, Clone, PartialEq)]
pub struct EventEntry {
    /// When it first came (ns).
    pub first_ns: u64,
    /// When it last came (ns).
    pub last_ns: u64,
    /// Level.
    pub level: Level,
    /// Where from (a drone's name, `station`).
    pub source: String,
    /// The last message of this kind, numbers and all.
    pub message: String,
    /// How many times it came.
    pub count: u64,
    /// The count when it was last shown.
    shown_count: u64,
    /// When it was last shown (ns).
    shown_ns: u64,
    key: String,
}

impl EventEntry {
    /// The event as one line: `12.34 s  warn  cf2  mocap: jump of 0.619 m rejected  (x37)`.
    pub fn line(&self, t0_ns: u64) -> String {
        let t = self.last_ns.saturating_sub(t0_ns) as f64 * 1e-9;
        let times = if self.count > 1 { format!("  (x{})", self.count) } else { String::new() };
        format!("{t:8.2} s  {:<5}  {:<8}  {}{times}", self.level.as_str(), self.source, self.message)
    }
}

/// The de-duplicated event log: the newest kinds first, at most `capacity` kinds.
#[derive(Debug, Clone)]
pub struct EventLog {
    entries: VecDeque<EventEntry>,
    capacity: usize,
    summary_every_ns: u64,
}

/// `message` with every run of digits (and the decimal points and signs in it) blanked.
fn key_of(level: Level, source: &str, message: &str) -> String {
    let mut out = format!("{level:?}|{source}|");
    let mut in_number = false;
    for c in message.chars() {
        let numeric = c.is_ascii_digit() || (in_number && (c == '.' || c == 'e'));
        if numeric {
            if !in_number {
                out.push('#');
            }
        } else {
            out.push(c);
        }
        in_number = numeric;
    }
    out
}

impl EventLog {
    /// A log of at most `capacity` kinds that repeats a repeated kind every `summary_every_ns`.
    pub fn new(capacity: usize, summary_every_ns: u64) -> Self {
        Self { entries: VecDeque::new(), capacity: capacity.max(1), summary_every_ns }
    }

    /// Take an event at `t_ns`; returns the line to print now, if any (the first of its kind,
    /// or a repeat whose summary is due).
    pub fn push(&mut self, t_ns: u64, level: Level, source: &str, message: &str) -> Option<String> {
        let key = key_of(level, source, message);
        let line = match self.entries.iter().position(|e| e.key == key) {
            Some(i) => {
                let mut e = self.entries.remove(i)?;
                e.count += 1;
                e.last_ns = t_ns;
                e.message = message.to_string();
                let due = t_ns.saturating_sub(e.shown_ns) >= self.summary_every_ns;
                let line = due.then(|| {
                    let repeats = e.count - e.shown_count;
                    e.shown_count = e.count;
                    e.shown_ns = t_ns;
                    format!("{}  ({repeats} more since)", e.message)
                });
                self.entries.push_front(e);
                line
            }
            None => {
                let e = EventEntry {
                    first_ns: t_ns,
                    last_ns: t_ns,
                    level,
                    source: source.to_string(),
                    message: message.to_string(),
                    count: 1,
                    shown_count: 1,
                    shown_ns: t_ns,
                    key,
                };
                self.entries.push_front(e);
                self.entries.truncate(self.capacity);
                Some(message.to_string())
            }
        };
        line.map(|l| format!("{:<5} {:<8} {l}", level.as_str(), source))
    }

    /// The kinds, newest first.
    pub fn entries(&self) -> impl Iterator<Item = &EventEntry> {
        self.entries.iter()
    }

    /// Warnings and errors from `source` since `since_ns`.
    pub fn warnings_of(&self, source: &str, since_ns: u64) -> u64 {
        self.entries
            .iter()
            .filter(|e| e.source == source && e.level >= Level::Warning && e.last_ns >= since_ns)
            .map(|e| e.count)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn a_repeated_warning_is_counted_not_printed() {
        let mut log = EventLog::new(100, 5 * S);
        let first = log.push(0, Level::Warning, "cf2", "mocap: jump of 0.613 m rejected");
        assert_eq!(first.as_deref(), Some("warn  cf2      mocap: jump of 0.613 m rejected"));
        for k in 1..1000u64 {
            let msg = format!("mocap: jump of 0.{} m rejected", 600 + k % 100);
            assert_eq!(log.push(k * S / 1000, Level::Warning, "cf2", &msg), None, "repeat {k}");
        }
        assert_eq!(log.entries().count(), 1);
        let e = log.entries().next().unwrap();
        assert_eq!(e.count, 1000);
        assert!(e.line(0).ends_with("(x1000)"), "{}", e.line(0));
        // Five seconds on, the repeat is shown once with what came since.
        let again = log.push(5 * S, Level::Warning, "cf2", "mocap: jump of 0.611 m rejected").unwrap();
        assert!(again.ends_with("(1000 more since)"), "{again}");
        assert_eq!(log.warnings_of("cf2", 0), 1001);
        assert_eq!(log.warnings_of("cf1", 0), 0);
    }

    #[test]
    fn other_sources_levels_and_words_are_other_events() {
        let mut log = EventLog::new(2, S);
        assert!(log.push(0, Level::Warning, "cf1", "mocap: stale").is_some());
        assert!(log.push(1, Level::Warning, "cf2", "mocap: stale").is_some());
        assert!(log.push(2, Level::Error, "cf2", "mocap: stale").is_some());
        assert!(log.push(3, Level::Error, "cf2", "mocap: fresh").is_some());
        assert_eq!(log.entries().count(), 2, "the oldest kinds go");
        assert_eq!(log.entries().next().unwrap().message, "mocap: fresh");
    }

    #[test]
    fn numbers_are_blanked_words_are_kept() {
        assert_eq!(key_of(Level::Info, "a", "round 12: x 1.5e3 y -2"), "Info|a|round #: x # y -#");
        assert_eq!(key_of(Level::Info, "a", "cf10 flying"), "Info|a|cf# flying");
    }
}
