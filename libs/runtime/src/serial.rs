//! The serial port of a device driver (lidar-stream, motor-command): opened with a bound on how
//! long one read or write blocks, reads that return 0 when that bound passes (so the caller
//! checks for shutdown and ticks its heartbeat), and errors that name the port.
//!
//! It is the same `serialport` TTY on a real device (`/dev/ttyACM0`, a USB serial adapter) and
//! on the simulator's pseudo-terminals.

use serialport::{SerialPort, TTYPort};
use std::io::{ErrorKind, Read, Write};
use std::os::fd::{AsRawFd, RawFd};
use std::path::Path;
use std::time::Duration;

/// Why the port cannot be used (any more).
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    #[error("opening {port}: {source}")]
    Open {
        port: String,
        #[source]
        source: serialport::Error,
    },
    #[error("port {port}: {source}")]
    Io {
        port: String,
        #[source]
        source: std::io::Error,
    },
    #[error("port {port} closed by the device")]
    Closed { port: String },
}

/// An open port with its name, for errors.
#[derive(Debug)]
pub struct Port {
    port: TTYPort,
    name: String,
}

impl Port {
    /// Opens `path` at `baud_rate` (8N1, no flow control); one read or write blocks at most
    /// `timeout`.
    pub fn open(path: &Path, baud_rate: u32, timeout: Duration) -> Result<Port, PortError> {
        let name = path.display().to_string();
        let port = serialport::new(name.clone(), baud_rate)
            .timeout(timeout)
            .open_native()
            .map_err(|source| PortError::Open {
                port: name.clone(),
                source,
            })?;
        Ok(Port { port, name })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The error of a port whose device went away.
    pub fn closed(&self) -> PortError {
        PortError::Closed {
            port: self.name.clone(),
        }
    }

    pub fn write_all(&mut self, bytes: &[u8]) -> Result<(), PortError> {
        self.port.write_all(bytes).map_err(|source| PortError::Io {
            port: self.name.clone(),
            source,
        })
    }

    /// One read: `Ok(0)` when nothing came within the timeout (or a signal arrived); end of
    /// file is [`PortError::Closed`].
    pub fn read(&mut self, buf: &mut [u8]) -> Result<usize, PortError> {
        match self.port.read(buf) {
            Ok(0) => Err(self.closed()),
            Ok(n) => Ok(n),
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::TimedOut | ErrorKind::Interrupted | ErrorKind::WouldBlock
                ) =>
            {
                Ok(0)
            }
            Err(source) => Err(PortError::Io {
                port: self.name.clone(),
                source,
            }),
        }
    }

    /// Waits until the written bytes left, best effort (so a stop is on the wire before the
    /// process exits).
    pub fn flush(&mut self) {
        let _ = self.port.flush();
    }

    /// Discards what the device sent and nobody read yet, best effort.
    pub fn discard_input(&mut self) {
        let _ = self.port.clear(serialport::ClearBuffer::Input);
    }
}

/// The descriptor, to wait for input in a WaitSet.
impl AsRawFd for Port {
    fn as_raw_fd(&self) -> RawFd {
        self.port.as_raw_fd()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_missing_device_is_named() {
        let e = Port::open(
            Path::new("/nonexistent/ttyUSB9"),
            115_200,
            Duration::from_millis(5),
        )
        .unwrap_err();
        assert!(matches!(e, PortError::Open { .. }));
        assert!(
            e.to_string().starts_with("opening /nonexistent/ttyUSB9: "),
            "{e}"
        );
    }
}
