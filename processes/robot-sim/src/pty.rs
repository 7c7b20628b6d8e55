//! A serial device's port as the host sees it: a pseudo-terminal whose slave is reached through
//! a stable link (`DIR/lidar` -> `/dev/pts/N`), so the driver opens it exactly like
//! `/dev/ttyACM0`.

use anyhow::{Context as _, Result};
use nix::errno::Errno;
use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::pty::openpty;
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use std::os::fd::{AsFd, BorrowedFd, OwnedFd};
use std::path::{Path, PathBuf};

#[derive(Debug)]
pub struct VirtualPort {
    link: PathBuf,
    master: OwnedFd,
    /// Held open by the simulator so the device side never sees a hang-up while no host is
    /// attached (a real device keeps talking to a port nobody reads, too).
    _slave: OwnedFd,
    slave_path: PathBuf,
}

impl VirtualPort {
    /// Creates a pseudo-terminal in raw mode and points `link` at its slave.
    pub fn create(link: &Path) -> Result<VirtualPort> {
        let pty = openpty(None, None).context("opening a pseudo-terminal")?;
        let mut t = tcgetattr(&pty.slave).context("reading the pty's termios")?;
        // Raw: no echo, no CR/LF translation, bytes exactly as a serial line carries them.
        cfmakeraw(&mut t);
        tcsetattr(&pty.slave, SetArg::TCSANOW, &t).context("setting the pty raw")?;
        let flags = OFlag::from_bits_truncate(fcntl(&pty.master, FcntlArg::F_GETFL)?);
        fcntl(&pty.master, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK))
            .context("making the pty master non-blocking")?;
        let slave_path = nix::unistd::ttyname(&pty.slave).context("naming the pty slave")?;
        let tmp = link.with_extension("new");
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink(&slave_path, &tmp)
            .with_context(|| format!("linking {} to {}", tmp.display(), slave_path.display()))?;
        std::fs::rename(&tmp, link).with_context(|| format!("creating {}", link.display()))?;
        Ok(VirtualPort {
            link: link.to_owned(),
            master: pty.master,
            _slave: pty.slave,
            slave_path,
        })
    }

    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }

    pub fn fd(&self) -> BorrowedFd<'_> {
        self.master.as_fd()
    }

    /// Reads what the host wrote; 0 when nothing is pending.
    pub fn read(&self, buf: &mut [u8]) -> usize {
        match nix::unistd::read(&self.master, buf) {
            Ok(n) => n,
            Err(Errno::EAGAIN | Errno::EIO | Errno::EINTR) => 0,
            Err(e) => {
                tracing::warn!(port = %self.link.display(), error = %e, "pty read failed");
                0
            }
        }
    }

    /// Writes to the host without blocking; returns the bytes that did not fit (lost, as on a
    /// real serial line whose reader stopped reading).
    pub fn write(&self, mut bytes: &[u8]) -> usize {
        while !bytes.is_empty() {
            match nix::unistd::write(&self.master, bytes) {
                Ok(0) => break,
                Ok(n) => bytes = &bytes[n..],
                Err(Errno::EINTR) => continue,
                Err(_) => break,
            }
        }
        bytes.len()
    }
}

impl Drop for VirtualPort {
    /// Unplugging: the link goes away with the pty, so the host's port vanishes.
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.link);
    }
}
