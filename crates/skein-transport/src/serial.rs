//! A serial port as a non-blocking byte pipe (MAVLink telemetry radios, USB to a flight controller).

use std::{io::ErrorKind, time::Duration};

/// An open serial port; reads return what has arrived, never wait.
pub(crate) struct SerialPipe {
    port: Box<dyn serialport::SerialPort>,
}

impl std::fmt::Debug for SerialPipe {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialPipe").field("port", &self.port.name()).finish()
    }
}

impl SerialPipe {
    /// Open `path` at `baud`, 8N1, no flow control.
    pub fn open(path: &str, baud: u32) -> Result<Self, String> {
        let port = serialport::new(path, baud).timeout(Duration::ZERO).open().map_err(|e| e.to_string())?;
        Ok(Self { port })
    }

    /// Read what has arrived (0 bytes: nothing yet).
    pub fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let available = usize::try_from(self.port.bytes_to_read().map_err(std::io::Error::other)?).unwrap_or(0);
        if available == 0 {
            return Ok(0);
        }
        let n = available.min(buf.len());
        match self.port.read(&mut buf[..n]) {
            Ok(n) => Ok(n),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => Ok(0),
            Err(e) => Err(e),
        }
    }

    /// Write a whole frame.
    pub fn write(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.port.write_all(bytes)
    }
}
