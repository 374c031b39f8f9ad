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

/// A writer that drops what it cannot write: log lines to a closed standard error are lost,
/// never a panic (tracing-subscriber reports a failed write with `eprintln!`).
pub(crate) struct Lossy<W>(pub(crate) W);

impl<W: std::io::Write> std::io::Write for Lossy<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        Ok(self.0.write(buf).unwrap_or(buf.len()))
    }

    fn flush(&mut self) -> std::io::Result<()> {
        let _ = self.0.flush();
        Ok(())
    }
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
