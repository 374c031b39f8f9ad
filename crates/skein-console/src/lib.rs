//! The operator's console (`skein fly`, `skein sim --realtime`): a full-screen terminal view of
//! the flight drawn with ratatui, and keys that command it through the supervisors.
//!
//! - a row per drone: supervisor state and why, position, distance to its plan, mocap rate and
//!   age, link quality, loss and round trip, battery, last solve time, recent warnings;
//! - a swarm line: round, flight time, closest pair against r_min, solver median and p99;
//! - the events, de-duplicated ([`EventLog`]: a repeated warning is counted, not printed a
//!   thousand times), newest first;
//! - the keys ([`keys::HELP`]): land all, emergency stop all (confirmed), select a drone and land,
//!   stop (confirmed), hold or resume it, quit (= land all, then exit); Ctrl-C lands all, a second
//!   Ctrl-C stops all.
//!
//! [`ConsoleFeed`] is the flight observer that keeps the shared [`ConsoleState`]; [`Console`]
//! draws it on its own thread. Without a terminal, [`PlainEvents`] prints the same
//! de-duplicated events as lines.

mod events;
pub mod keys;
mod model;
mod terminal;
mod ui;

pub use events::{EventEntry, EventLog, Level};
pub use model::{Confirm, ConsoleFeed, ConsoleState, DroneRow, LogWriter, PlainEvents, SwarmLine};
pub use terminal::{Console, render_text};
pub use ui::swarm_line;
