//! The full-screen console on a terminal: a thread of its own reads the keys and redraws ten
//! times a second from the shared state; the flight loop only writes that state.

use std::{
    io::{self, Stdout},
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
        mpsc::Sender,
    },
    thread::JoinHandle,
    time::{Duration, Instant},
};

use ratatui::{
    Terminal,
    backend::{Backend, CrosstermBackend},
    crossterm::{
        cursor,
        event::{self, Event, KeyCode, KeyEventKind, KeyModifiers},
        execute,
        terminal::{EnterAlternateScreen, LeaveAlternateScreen, disable_raw_mode, enable_raw_mode},
    },
};
use skein_station::OperatorCommand;

use crate::{
    keys::{Key, handle},
    model::ConsoleFeed,
    ui::draw,
};

/// How often the console redraws.
const FRAME: Duration = Duration::from_millis(100);
/// How long a key read waits.
const KEY_POLL: Duration = Duration::from_millis(20);

/// The console, running on the terminal until [`Console::finish`] (or drop).
pub struct Console {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<io::Result<()>>>,
    restored: bool,
}

fn key_of(code: KeyCode, modifiers: KeyModifiers) -> Option<Key> {
    match code {
        KeyCode::Char('c') if modifiers.contains(KeyModifiers::CONTROL) => Some(Key::Interrupt),
        KeyCode::Char(c) => Some(Key::Char(c)),
        KeyCode::Up => Some(Key::Up),
        KeyCode::Down => Some(Key::Down),
        KeyCode::Esc => Some(Key::Escape),
        _ => None,
    }
}

/// Draw `feed` on `terminal` and turn keys into `commands` until `stop`.
fn run<B: Backend>(
    terminal: &mut Terminal<B>,
    feed: &ConsoleFeed,
    commands: &Sender<OperatorCommand>,
    stop: &AtomicBool,
) -> io::Result<()>
where
    io::Error: From<B::Error>,
{
    let mut drawn = Instant::now() - FRAME;
    loop {
        let last = stop.load(Ordering::Relaxed);
        if last || drawn.elapsed() >= FRAME {
            let state = feed.state().clone();
            terminal.draw(|f| draw(f, &state))?;
            drawn = Instant::now();
        }
        if last {
            return Ok(());
        }
        if event::poll(KEY_POLL)?
            && let Event::Key(k) = event::read()?
            && k.kind != KeyEventKind::Release
            && let Some(key) = key_of(k.code, k.modifiers)
        {
            let sent = handle(&mut feed.state(), key);
            for c in sent {
                // The flight may be over already: nothing left to command.
                let _ = commands.send(c);
            }
        }
    }
}

fn restore(out: &mut Stdout) -> io::Result<()> {
    disable_raw_mode()?;
    execute!(out, LeaveAlternateScreen, cursor::Show)
}

impl Console {
    /// Take over the terminal (raw mode, alternate screen) and start drawing `feed`; keys go
    /// to `commands`.
    pub fn start(feed: ConsoleFeed, commands: Sender<OperatorCommand>) -> io::Result<Self> {
        enable_raw_mode()?;
        let mut out = io::stdout();
        if let Err(e) = execute!(out, EnterAlternateScreen, cursor::Hide) {
            let _ = restore(&mut out);
            return Err(e);
        }
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new().name("skein-console".into()).spawn(move || {
            let mut terminal = Terminal::new(CrosstermBackend::new(io::stdout()))?;
            run(&mut terminal, &feed, &commands, &flag)
        })?;
        Ok(Self { stop, thread: Some(thread), restored: false })
    }

    /// Draw a last frame, give the terminal back, and report the console's own error if it
    /// had one.
    pub fn finish(mut self) -> io::Result<()> {
        let result = self.shut();
        self.restored = true;
        result.and(restore(&mut io::stdout()))
    }

    fn shut(&mut self) -> io::Result<()> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(io::Error::other("the console thread panicked")),
            None => Ok(()),
        }
    }
}

impl Drop for Console {
    fn drop(&mut self) {
        if !self.restored {
            let _ = self.shut();
            let _ = restore(&mut io::stdout());
        }
    }
}

/// Render `feed` once into a `width` x `height` text screen (what a terminal would show):
/// for tests and the console benchmark.
pub fn render_text(feed: &ConsoleFeed, width: u16, height: u16) -> io::Result<String> {
    let mut terminal = Terminal::new(ratatui::backend::TestBackend::new(width, height)).map_err(io::Error::other)?;
    let state = feed.state().clone();
    terminal.draw(|f| draw(f, &state)).map_err(io::Error::other)?;
    let buffer = terminal.backend().buffer();
    let area = *buffer.area();
    let mut out = String::new();
    for y in 0..area.height {
        for x in 0..area.width {
            out.push_str(buffer[(x, y)].symbol());
        }
        out.push('\n');
    }
    Ok(out)
}
