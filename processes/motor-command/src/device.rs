//! The serial side of the base: opening the port, the SYNC handshake, commands on the wire.

use iceoryx2::prelude::{FileDescriptor, FileDescriptorBased, SynchronousMultiplexing};
use protocols::p2os::{Command, HostDecoder, P2osError, RobotIdentity, ServerPacket};
use runtime::serial::{Port, PortError};
use runtime::{Health, Shutdown};
use std::os::fd::AsRawFd;
use std::path::Path;
use std::time::{Duration, Instant};

/// Longest a single read or write blocks: reads only happen when the WaitSet saw data.
const IO_TIMEOUT: Duration = Duration::from_millis(5);

/// Why a connection ended.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(transparent)]
    Port(#[from] PortError),
    #[error("no SYNC handshake with the base on {port} after {attempts} attempts")]
    NoSync { port: String, attempts: u32 },
    #[error("no usable status packet from {port} for {ms} ms")]
    Timeout { port: String, ms: u64 },
    #[error("{count} bad or implausible packets in a row from {port}: garbage stream")]
    Garbage { port: String, count: u32 },
    #[error("encoding a command: {0}")]
    Encode(#[from] P2osError),
    #[error("{0}")]
    Runtime(#[from] runtime::Error),
    #[error("waiting on the WaitSet: {0}")]
    Wait(String),
    #[error("shutdown requested")]
    Shutdown,
}

/// Opens the base's port; one read or write blocks at most [`IO_TIMEOUT`].
pub fn open(path: &Path, baud_rate: u32) -> Result<Port, LinkError> {
    Ok(Port::open(path, baud_rate, IO_TIMEOUT)?)
}

/// What the base's port does beyond bytes.
pub trait BasePort {
    /// One P2OS command on the wire.
    fn send(&mut self, command: &Command) -> Result<(), LinkError>;
    /// The port's descriptor, to attach to a WaitSet.
    fn readiness(&self) -> Option<PortReadiness>;
    /// Zero velocity, motors off, server closed: best effort, for shutdown and lost links.
    fn stop_base(&mut self) -> Result<(), LinkError>;
}

impl BasePort for Port {
    fn send(&mut self, command: &Command) -> Result<(), LinkError> {
        Ok(self.write_all(&command.encode()?)?)
    }

    fn readiness(&self) -> Option<PortReadiness> {
        FileDescriptor::non_owning_new(self.as_raw_fd()).map(PortReadiness)
    }

    fn stop_base(&mut self) -> Result<(), LinkError> {
        for c in [
            Command::Vel(0),
            Command::RotVel(0),
            Command::Enable(false),
            Command::Close,
        ] {
            self.send(&c)?;
        }
        self.flush();
        Ok(())
    }
}

/// The port's file descriptor as a WaitSet attachment (non-owning: the [`Port`] closes it).
#[derive(Debug)]
pub struct PortReadiness(FileDescriptor);

impl FileDescriptorBased for PortReadiness {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.0
    }
}

impl SynchronousMultiplexing for PortReadiness {}

/// The SYNC0/1/2 handshake, with retries; returns the robot's identity.
///
/// A server left open by an earlier session reads SYNC0 as `PULSE` and never answers, so a
/// `CLOSE` goes first (ignored by a server waiting for SYNC0), and again before each retry.
/// Before the first, the base is stopped ([`BasePort::stop_base`]): a server left open by a
/// driver that hung or was killed still drives on its last command, and this is the new
/// driver's first act on the wire.
pub fn handshake(
    port: &mut Port,
    timeout: Duration,
    attempts: u32,
    health: &mut Health,
    shutdown: &Shutdown,
) -> Result<RobotIdentity, LinkError> {
    let mut buf = vec![0u8; 4096];
    port.stop_base()?;
    for attempt in 1..=attempts {
        port.send(&Command::Close)?;
        // Let the server act on it, and drop the SIPs of the old session still in flight.
        let settle = Instant::now() + Duration::from_millis(30);
        while Instant::now() < settle {
            port.read(&mut buf)?;
        }
        port.discard_input();
        let mut decoder = HostDecoder::new();
        let mut step = |port: &mut Port,
                        command: Command,
                        want: fn(&ServerPacket) -> bool|
         -> Result<Option<ServerPacket>, LinkError> {
            port.send(&command)?;
            let deadline = Instant::now() + timeout;
            while Instant::now() < deadline {
                if shutdown.requested() {
                    return Err(LinkError::Shutdown);
                }
                let n = port.read(&mut buf)?;
                decoder.push(&buf[..n]);
                while let Some(packet) = decoder.next_packet() {
                    if let Ok(p) = packet
                        && want(&p)
                    {
                        return Ok(Some(p));
                    }
                }
                let _ = health.tick();
            }
            Ok(None)
        };
        if step(port, Command::Sync0, |p| *p == ServerPacket::SyncEcho(0))?.is_none() {
            tracing::debug!(attempt, "no SYNC0 echo");
            continue;
        }
        if step(port, Command::Sync1, |p| *p == ServerPacket::SyncEcho(1))?.is_none() {
            tracing::debug!(attempt, "no SYNC1 echo");
            continue;
        }
        match step(port, Command::Sync2, |p| {
            matches!(p, ServerPacket::Identity(_) | ServerPacket::SyncEcho(2))
        })? {
            Some(ServerPacket::Identity(id)) => return Ok(id),
            Some(_) => return Ok(RobotIdentity::default()),
            None => tracing::debug!(attempt, "no SYNC2 reply"),
        }
    }
    Err(LinkError::NoSync {
        port: port.name().to_owned(),
        attempts,
    })
}
