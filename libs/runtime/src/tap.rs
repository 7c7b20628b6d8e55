//! Stage taps: every sample a process hands to its step type, every event it steps on (a
//! missed deadline, a restored state, the bytes of a device) and every sample it publishes, in
//! the order they happened, written to `$ROBOT_TAP_DIR/<process>.tap` when that variable is set.
//! Off by default: a tap costs a copy of each sample (900 KiB per camera frame).
//!
//! A tap is what the process saw, with the time it gave its step, so that the step can be run
//! again offline on exactly those inputs (the equivalence test, `tests/tests/one_robot.rs`). The
//! loop only copies the bytes into a channel; a thread of its own writes them, and flushes
//! whenever it has caught up. [`Tap::close`] (on the context's drop) waits for it to finish.
//!
//! The file is a sequence of records, little-endian:
//!
//! ```text
//! kind u8 (1 input, 2 output, 3 event) | t_ns u64 | name_len u16 | name (UTF-8) | len u32 | bytes
//! ```
//!
//! `name` is the topic's service (without the namespace) for samples, the event's name for
//! events; `t_ns` is the time given to the step for inputs and events, the send time for outputs.
//! A restarted process appends to the same file: its first record is the event `start`.

use ipc_types::Topic;
use std::fs::{File, OpenOptions};
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::Duration;

/// The environment variable naming the folder of the taps.
pub const TAP_DIR_ENV: &str = "ROBOT_TAP_DIR";

/// The names of the events the processes tap, which the replay steps on.
pub mod events {
    /// A process started (every tap's first record, and again after each restart).
    pub const START: &str = "start";
    /// A saved state resumed at start (its JSON): door-relocation's tracker, motor-command's
    /// `odom` frame.
    pub const RESTORE: &str = "restore";
    /// motor-command: a new connection to the base ...
    pub const CONNECTED: &str = "connected";
    /// ... the bytes of one read of the port, at the read's time ...
    pub const SERIAL: &str = "serial";
    /// ... a velocity decision (`BaseControl::drive`).
    pub const DRIVE: &str = "drive";
    /// navigator: a missed deadline, stepped as the pilot's stop ...
    pub const DEADLINE: &str = "deadline";
    /// ... and the last stop, sent on the way out.
    pub const STOP: &str = "stop";
}

/// What a record is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A sample handed to the step.
    Input = 1,
    /// A sample published.
    Output = 2,
    /// Something else the step was given, with its bytes (possibly none).
    Event = 3,
}

impl Kind {
    fn from_code(c: u8) -> Option<Kind> {
        [Kind::Input, Kind::Output, Kind::Event]
            .into_iter()
            .find(|k| *k as u8 == c)
    }
}

/// One record of a tap.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    pub kind: Kind,
    pub t_ns: u64,
    pub name: String,
    pub bytes: Vec<u8>,
}

impl Record {
    /// The record's sample, when it is one of topic `T` of the right size.
    pub fn sample<T: Topic>(&self) -> Option<Box<T>> {
        (self.kind != Kind::Event && self.name == T::SERVICE)
            .then(|| T::boxed_from_bytes(&self.bytes))
            .flatten()
    }

    fn write(&self, out: &mut impl Write) -> std::io::Result<()> {
        let name = self.name.as_bytes();
        let name_len = u16::try_from(name.len()).unwrap_or(u16::MAX);
        let len = u32::try_from(self.bytes.len()).unwrap_or(u32::MAX);
        out.write_all(&[self.kind as u8])?;
        out.write_all(&self.t_ns.to_le_bytes())?;
        out.write_all(&name_len.to_le_bytes())?;
        out.write_all(&name[..usize::from(name_len)])?;
        out.write_all(&len.to_le_bytes())?;
        out.write_all(&self.bytes[..len as usize])
    }
}

enum Message {
    Record(Record),
    Close(Sender<()>),
}

/// The tap of one process: a handle on its writer thread (cheap to clone: ports share it).
#[derive(Debug, Clone)]
pub struct Tap {
    tx: Sender<Message>,
}

impl Tap {
    /// The tap of `process` when [`TAP_DIR_ENV`] names a folder (created if missing), else
    /// `None`. A tap that cannot be opened is logged and left off: it must not stop the robot.
    pub fn from_env(process: &str) -> Option<Tap> {
        let dir = std::env::var_os(TAP_DIR_ENV)?;
        let path = Path::new(&dir).join(format!("{process}.tap"));
        match Tap::open(&path) {
            Ok(tap) => {
                tracing::info!(path = %path.display(), "tapping every step input and output");
                Some(tap)
            }
            Err(e) => {
                tracing::warn!(path = %path.display(), error = %e, "tap not opened");
                None
            }
        }
    }

    /// Appends to the tap file at `path`.
    pub fn open(path: &Path) -> std::io::Result<Tap> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        let (tx, rx) = channel();
        let path: PathBuf = path.to_owned();
        std::thread::Builder::new()
            .name("tap".into())
            .spawn(move || write_loop(&path, BufWriter::new(file), &rx))?;
        let tap = Tap { tx };
        tap.event(crate::clock::now_ns(), events::START, &[]);
        Ok(tap)
    }

    fn send(&self, kind: Kind, t_ns: u64, name: &str, bytes: &[u8]) {
        let _ = self.tx.send(Message::Record(Record {
            kind,
            t_ns,
            name: name.to_owned(),
            bytes: bytes.to_vec(),
        }));
    }

    /// A sample handed to the step at `t_ns`.
    pub fn input<T: Topic>(&self, t_ns: u64, sample: &T) {
        self.send(Kind::Input, t_ns, T::SERVICE, sample.bytes());
    }

    /// A sample published at `t_ns`.
    pub fn output<T: Topic>(&self, t_ns: u64, sample: &T) {
        self.send(Kind::Output, t_ns, T::SERVICE, sample.bytes());
    }

    /// An event given to the step at `t_ns`, with its bytes.
    pub fn event(&self, t_ns: u64, name: &str, bytes: &[u8]) {
        self.send(Kind::Event, t_ns, name, bytes);
    }

    /// Waits (up to 2 s) until everything sent so far is written.
    pub fn close(&self) {
        let (ack, done) = channel();
        if self.tx.send(Message::Close(ack)).is_ok() {
            let _ = done.recv_timeout(Duration::from_secs(2));
        }
    }
}

fn write_loop(path: &Path, mut out: BufWriter<File>, rx: &Receiver<Message>) {
    let mut failed = false;
    while let Ok(first) = rx.recv() {
        let mut next = Some(first);
        // Write what has come, then flush once caught up.
        while let Some(message) = next.take() {
            match message {
                Message::Record(r) => {
                    if !failed && let Err(e) = r.write(&mut out) {
                        tracing::warn!(path = %path.display(), error = %e, "tap write failed: tap off");
                        failed = true;
                    }
                }
                Message::Close(ack) => {
                    let _ = out.flush();
                    let _ = ack.send(());
                }
            }
            next = rx.try_recv().ok();
        }
        if !failed && let Err(e) = out.flush() {
            tracing::warn!(path = %path.display(), error = %e, "tap flush failed: tap off");
            failed = true;
        }
    }
    let _ = out.flush();
}

/// Why a tap file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("reading tap {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("tap {path}: record {index} is cut short or corrupt ({what})")]
    Corrupt {
        path: String,
        index: usize,
        what: &'static str,
    },
}

/// Every record of the tap file at `path`, in order.
pub fn read(path: &Path) -> Result<Vec<Record>, ReadError> {
    let io = |source| ReadError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut input = BufReader::new(File::open(path).map_err(io)?);
    let mut records = Vec::new();
    loop {
        let mut kind = [0u8; 1];
        match input.read_exact(&mut kind) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(records),
            Err(e) => return Err(io(e)),
        }
        let corrupt = |what| ReadError::Corrupt {
            path: path.display().to_string(),
            index: records.len(),
            what,
        };
        let kind = Kind::from_code(kind[0]).ok_or_else(|| corrupt("unknown kind"))?;
        let mut t = [0u8; 8];
        input.read_exact(&mut t).map_err(|_| corrupt("time"))?;
        let mut n = [0u8; 2];
        input
            .read_exact(&mut n)
            .map_err(|_| corrupt("name length"))?;
        let mut name = vec![0u8; usize::from(u16::from_le_bytes(n))];
        input.read_exact(&mut name).map_err(|_| corrupt("name"))?;
        let name = String::from_utf8(name).map_err(|_| corrupt("name not UTF-8"))?;
        let mut len = [0u8; 4];
        input.read_exact(&mut len).map_err(|_| corrupt("length"))?;
        let mut bytes = vec![0u8; u32::from_le_bytes(len) as usize];
        input.read_exact(&mut bytes).map_err(|_| corrupt("bytes"))?;
        records.push(Record {
            kind,
            t_ns: u64::from_le_bytes(t),
            name,
            bytes,
        });
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use ipc_types::Odometry;

    #[test]
    fn records_come_back_in_order_with_their_samples() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t/x.tap");
        let tap = Tap::open(&path).unwrap();
        let mut o = Odometry::boxed_zeroed();
        o.v_mps = 0.25;
        o.header.seq = 3;
        tap.input(10, &*o);
        tap.event(11, "deadline", &[]);
        o.v_mps = 0.5;
        tap.output(12, &*o);
        tap.close();
        let records = read(&path).unwrap();
        let kinds: Vec<(Kind, u64, &str)> = records
            .iter()
            .map(|r| (r.kind, r.t_ns, r.name.as_str()))
            .collect();
        assert_eq!(kinds[0].2, "start");
        assert_eq!(
            kinds[1..],
            [
                (Kind::Input, 10, "odometry"),
                (Kind::Event, 11, "deadline"),
                (Kind::Output, 12, "odometry")
            ]
        );
        assert_eq!(records[1].sample::<Odometry>().unwrap().v_mps, 0.25);
        assert_eq!(records[3].sample::<Odometry>().unwrap().v_mps, 0.5);
        assert!(records[2].sample::<Odometry>().is_none());
        // a cut file reads up to the cut and says where
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("record 3"), "{e}");
    }
}
