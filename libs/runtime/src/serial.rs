//! The serial port of a device driver (lidar-stream, motor-command): opened with a bound on how
//! long one read or write blocks, reads that return 0 when that bound passes (so the caller
//! checks for shutdown and ticks its heartbeat), and errors that name the port.
//!
//! It is the same `serialport` TTY on a real device (`/dev/ttyACM0`, a USB serial adapter) and
//! on the simulator's pseudo-terminals.
//!
//! Writes go straight to the tty through a second, non-blocking descriptor. `serialport`'s own
//! write first polls the port for `POLLOUT`, and the kernel's tty poll (`n_tty_poll`), finding
//! no input pending, waits for the tty's flip-buffer worker to hand over what arrived
//! (`flush_work`): an ordinary kernel thread, which a SCHED_FIFO driver then waits behind.
//! Traced with ftrace over 290 s of the simulated loop: 22 such waits right before
//! motor-command's writes, one of 3.1 ms. Only when the tty has no room (`EAGAIN`) does a
//! write fall back to `serialport`'s, which waits at most the timeout.

use serialport::{SerialPort, TTYPort};
use std::fs::File;
use std::io::{ErrorKind, Read, Write};
use std::os::fd::{AsRawFd, RawFd};
use std::os::unix::fs::OpenOptionsExt;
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

impl PortError {
    /// The device node is not there (unplugged, not enumerated yet): trying it again costs
    /// nothing, so a driver need not back off.
    pub fn is_absent(&self) -> bool {
        matches!(self, PortError::Open { source, .. }
            if matches!(source.kind(), serialport::ErrorKind::Io(std::io::ErrorKind::NotFound)))
    }
}

/// An open port with its name, for errors.
#[derive(Debug)]
pub struct Port {
    port: TTYPort,
    /// The same tty, write-only and non-blocking (see the module's documentation).
    writer: File,
    name: String,
}

impl Port {
    /// Opens `path` at `baud_rate` (8N1, no flow control); one read or write blocks at most
    /// `timeout`.
    pub fn open(path: &Path, baud_rate: u32, timeout: Duration) -> Result<Port, PortError> {
        let name = path.display().to_string();
        let open_error = |source| PortError::Open {
            port: name.clone(),
            source,
        };
        // Before `serialport`, which makes the port exclusive (TIOCEXCL) once open.
        let writer = File::options()
            .write(true)
            .custom_flags((nix::fcntl::OFlag::O_NONBLOCK | nix::fcntl::OFlag::O_NOCTTY).bits())
            .open(path)
            .map_err(|e| open_error(e.into()))?;
        let port = serialport::new(name.clone(), baud_rate)
            .timeout(timeout)
            .open_native()
            .map_err(open_error)?;
        Ok(Port { port, writer, name })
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

    /// Writes all of `bytes` into the tty (on its way to the wire, not necessarily on it).
    pub fn write_all(&mut self, mut bytes: &[u8]) -> Result<(), PortError> {
        let io_error = |source| PortError::Io {
            port: self.name.clone(),
            source,
        };
        while !bytes.is_empty() {
            match self.writer.write(bytes) {
                Ok(0) => return Err(self.closed()),
                Ok(n) => bytes = &bytes[n..],
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                // No room in the tty: wait for it, at most the timeout.
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    return self.port.write_all(bytes).map_err(io_error);
                }
                Err(e) => return Err(io_error(e)),
            }
        }
        Ok(())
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

    #[test]
    fn what_is_written_reaches_the_other_end_in_order() {
        let pty = nix::pty::openpty(None, None).unwrap();
        let slave = nix::unistd::ttyname(&pty.slave).unwrap();
        let mut port = Port::open(&slave, 9600, Duration::from_secs(10)).unwrap();
        // Far more than the tty holds (12 KiB on this kernel), read meanwhile: the direct
        // writes fill it, and the rest goes through the fallback, waiting for room.
        let sent: Vec<u8> = (0..1_000_000u32).map(|i| (i % 251) as u8).collect();
        let mut master = File::from(pty.master);
        let len = sent.len();
        let reader = std::thread::spawn(move || {
            let mut got = vec![0u8; len];
            master.read_exact(&mut got).map(|()| got)
        });
        port.write_all(&sent).unwrap();
        assert!(
            reader.join().unwrap().unwrap() == sent,
            "bytes lost or reordered"
        );
    }
}
