//! How a flight is watched from the terminal: the full-screen console when standard output and
//! input are a terminal (and `--no-console` is not given), else plain, de-duplicated event
//! lines on standard error.

use std::{
    io::IsTerminal,
    sync::mpsc::{Receiver, Sender},
};

use anyhow::{Context, Result};
use skein_console::{Console, ConsoleFeed, ConsoleState, Level, PlainEvents};
use skein_station::{FlightConfig, OperatorCommand, observer::FlightObserver};

/// Whether to draw the console.
pub(crate) fn wants_console(no_console: bool) -> bool {
    !no_console && std::io::stdout().is_terminal() && std::io::stdin().is_terminal()
}

/// The feed a console of `cfg` starts from.
pub(crate) fn feed_of(cfg: &FlightConfig) -> ConsoleFeed {
    let names: Vec<String> = cfg.drones.iter().map(|d| d.name.clone()).collect();
    ConsoleFeed::new(ConsoleState::new(&cfg.name, &names, cfg.mpc.r_min_m, cfg.mpc.z_scale))
}

/// The terminal side of a flight.
pub(crate) enum Watch {
    /// The console: its feed (the flight's observer), the console, and the commands its keys send.
    Console(ConsoleFeed, Console, Option<Receiver<OperatorCommand>>),
    /// Plain lines.
    Plain(PlainEvents),
}

impl Watch {
    /// Start watching a flight of `cfg`: the console on `feed` when `console`, else plain lines
    /// (info events too when `verbose`).
    pub(crate) fn start(console: Option<ConsoleFeed>, verbose: bool) -> Result<Self> {
        let Some(feed) = console else {
            return Ok(Watch::Plain(PlainEvents::new(if verbose { Level::Info } else { Level::Warning })));
        };
        let (tx, rx): (Sender<OperatorCommand>, Receiver<OperatorCommand>) = std::sync::mpsc::channel();
        // Raw mode turns Ctrl-C into a key (the console's); SIGTERM still comes as a signal.
        skein_station::fly::forward_signals_in_thread(tx.clone());
        let console = Console::start(feed.clone(), tx).context("starting the console (try --no-console)")?;
        Ok(Watch::Console(feed, console, Some(rx)))
    }

    /// The observer to hand the flight, and the commands to take (console only).
    pub(crate) fn parts(&mut self) -> (&mut dyn FlightObserver, Option<Receiver<OperatorCommand>>) {
        match self {
            Watch::Console(feed, _, rx) => (feed, rx.take()),
            Watch::Plain(p) => (p, None),
        }
    }

    /// Stop watching: give the terminal back before the summary is printed.
    pub(crate) fn finish(self) -> Result<()> {
        match self {
            Watch::Console(_, console, _) => console.finish().context("closing the console"),
            Watch::Plain(_) => Ok(()),
        }
    }
}
