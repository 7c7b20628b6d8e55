//! Small state files that must survive a process restart (a SIGKILL included).
//!
//! They live under `$ROBOT_STATE_DIR`, one folder per namespace and process. Writes are atomic
//! (write a temporary file, then rename), so a kill mid-write leaves the previous state.
//!
//! The state outlives a process, not the machine: sequence numbers continue after a restart, a
//! door estimate is relative to odometry that starts again at boot. So it belongs in memory
//! (tmpfs): the default is `/dev/shm/robot-state`, and the systemd units point it to the
//! service's `RuntimeDirectory` (`/run/robot`, kept across restarts). A [`JsonState`] does not
//! rely on that alone: its file carries the kernel's boot id and the state's format, and one
//! from another boot or format is not resumed. On a disk the rename
//! makes ext4 flush the file: door-relocation's save, in its loop, then took 3.2 ms on average
//! and 120 ms at worst, against 0.1 ms and 0.6 ms in `/dev/shm` (120 s runs of the simulated
//! pipeline, `max_save_us` in its stop line).

use crate::Namespace;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex};

pub const ENV: &str = "ROBOT_STATE_DIR";
const DEFAULT_DIR: &str = "/dev/shm/robot-state";

/// The state folder of one process.
#[derive(Debug, Clone)]
pub struct StateStore {
    dir: PathBuf,
}

impl StateStore {
    pub fn new(namespace: &Namespace, process: &str) -> Self {
        let root = std::env::var_os(ENV)
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(DEFAULT_DIR));
        StateStore {
            dir: root.join(namespace.as_str()).join(process),
        }
    }

    pub fn at(dir: impl Into<PathBuf>) -> Self {
        StateStore { dir: dir.into() }
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, key: &str) -> PathBuf {
        self.dir.join(key.replace('/', "_"))
    }

    /// Atomically replaces the state `key`.
    pub fn save(&self, key: &str, contents: &str) -> std::io::Result<()> {
        std::fs::create_dir_all(&self.dir)?;
        let path = self.path(key);
        // The key's whole name: `odometry.json` and `odometry.seq` must not share a temporary.
        let mut tmp = path.clone().into_os_string();
        tmp.push(".tmp");
        std::fs::write(&tmp, contents)?;
        std::fs::rename(&tmp, &path)
    }

    /// The state `key`, if it was saved before.
    pub fn load(&self, key: &str) -> Option<String> {
        std::fs::read_to_string(self.path(key)).ok()
    }
}

/// The kernel's id of this boot (`/proc/sys/kernel/random/boot_id`); empty where there is none,
/// and then a state's boot is not checked.
fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|s| s.trim().to_owned())
        .unwrap_or_default()
}

/// A [`JsonState`] file: the state, with what says whether it may be resumed.
#[derive(serde::Serialize, serde::Deserialize)]
struct Envelope<B, T> {
    /// The state's format ([`JsonState::new`]); 0 in the files written before there was one.
    #[serde(default)]
    format: u32,
    #[serde(default)]
    boot_id: B,
    state: T,
}

/// Why a saved [`JsonState`] is not resumed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StateError {
    #[error("unreadable: {0}")]
    Unreadable(String),
    #[error("of format {saved}, this version reads format {expected}")]
    Format { saved: u32, expected: u32 },
    #[error("from another boot (boot id {saved}, now {now})")]
    OtherBoot { saved: String, now: String },
}

/// One JSON state saved under `key`, with what the saves cost (for the process's stop line).
///
/// The file holds `{"format": F, "boot_id": "...", "state": ...}`: `format` is the caller's
/// number for the state's layout and meaning (raised when either changes), so a state another
/// version wrote is refused instead of misread.
#[derive(Debug)]
pub struct JsonState {
    store: StateStore,
    key: &'static str,
    format: u32,
    boot_id: String,
    /// What a failed save loses, for its warning: "a restart would ...".
    loss: &'static str,
    pub saves: u64,
    pub errors: u64,
    pub total_us: u64,
    pub max_us: u64,
}

impl JsonState {
    pub fn new(store: StateStore, key: &'static str, format: u32, loss: &'static str) -> Self {
        JsonState {
            store,
            key,
            format,
            boot_id: boot_id(),
            loss,
            saves: 0,
            errors: 0,
            total_us: 0,
            max_us: 0,
        }
    }

    pub fn store(&self) -> &StateStore {
        &self.store
    }

    /// The saved state, if there is one: an error when it is unreadable, of another format or
    /// from another boot.
    pub fn load<T: serde::de::DeserializeOwned>(&self) -> Option<Result<T, StateError>> {
        let json = self.store.load(self.key)?;
        Some(self.decode(&json))
    }

    fn decode<T: serde::de::DeserializeOwned>(&self, json: &str) -> Result<T, StateError> {
        let unreadable = |e: serde_json::Error| StateError::Unreadable(e.to_string());
        // The header first: a state of another format need not parse as this one.
        let head: Envelope<String, Option<serde::de::IgnoredAny>> =
            serde_json::from_str(json).map_err(unreadable)?;
        if head.format != self.format {
            return Err(StateError::Format {
                saved: head.format,
                expected: self.format,
            });
        }
        if !self.boot_id.is_empty() && head.boot_id != self.boot_id {
            return Err(StateError::OtherBoot {
                saved: head.boot_id,
                now: self.boot_id.clone(),
            });
        }
        let whole: Envelope<String, T> = serde_json::from_str(json).map_err(unreadable)?;
        Ok(whole.state)
    }

    /// Serialises and writes `value` (atomically); a failure is counted and logged (at powers
    /// of two), never fatal.
    pub fn save<T: serde::Serialize>(&mut self, value: &T) {
        let t = std::time::Instant::now();
        let envelope = Envelope {
            format: self.format,
            boot_id: self.boot_id.as_str(),
            state: value,
        };
        let written = serde_json::to_string(&envelope)
            .map_err(|e| e.to_string())
            .and_then(|json| self.store.save(self.key, &json).map_err(|e| e.to_string()));
        match written {
            Ok(()) => {
                let us = t.elapsed().as_micros() as u64;
                self.saves += 1;
                self.total_us += us;
                self.max_us = self.max_us.max(us);
            }
            Err(e) => {
                self.errors += 1;
                if self.errors.is_power_of_two() {
                    tracing::warn!(dir = %self.store.dir().display(), key = self.key, error = %e,
                        total = self.errors, "cannot save the state: a restart would {}", self.loss);
                }
            }
        }
    }
}

/// A [`JsonState`] written on a thread of its own, out of the realtime class
/// ([`crate::realtime::background`]), so that a loop that saves often never waits on the file
/// system: [`Self::offer`] replaces the value waiting to be written (a slow write drops the
/// values offered meanwhile, never the newest), and [`Self::finish`] (or dropping it) writes
/// the newest before it returns.
pub struct JsonWriter<T> {
    slot: Arc<(Mutex<Slot<T>>, Condvar)>,
    thread: Option<std::thread::JoinHandle<JsonState>>,
}

struct Slot<T> {
    value: Option<T>,
    closed: bool,
}

impl<T: serde::Serialize + Send + 'static> JsonWriter<T> {
    pub fn spawn(mut state: JsonState) -> std::io::Result<Self> {
        let slot = Arc::new((
            Mutex::new(Slot {
                value: None,
                closed: false,
            }),
            Condvar::new(),
        ));
        let shared = slot.clone();
        let thread = std::thread::Builder::new()
            .name("state-writer".into())
            .spawn(move || {
                if let Err(e) = crate::realtime::background() {
                    tracing::warn!(error = %e, "the state writer keeps the loop's scheduling");
                }
                let (lock, ready) = &*shared;
                loop {
                    let value = {
                        let mut s = lock.lock().unwrap_or_else(|e| e.into_inner());
                        while s.value.is_none() && !s.closed {
                            s = ready.wait(s).unwrap_or_else(|e| e.into_inner());
                        }
                        match s.value.take() {
                            Some(v) => v,
                            None => return state,
                        }
                    };
                    state.save(&value);
                }
            })?;
        Ok(JsonWriter {
            slot,
            thread: Some(thread),
        })
    }

    /// Hands `value` to the writer (a lock held only to swap it in).
    pub fn offer(&self, value: T) {
        let (lock, ready) = &*self.slot;
        lock.lock().unwrap_or_else(|e| e.into_inner()).value = Some(value);
        ready.notify_one();
    }

    /// Writes what is waiting, stops the thread and returns the saves' counts and costs.
    pub fn finish(mut self) -> Option<JsonState> {
        self.close()
    }
}

impl<T> JsonWriter<T> {
    fn close(&mut self) -> Option<JsonState> {
        let (lock, ready) = &*self.slot;
        lock.lock().unwrap_or_else(|e| e.into_inner()).closed = true;
        ready.notify_one();
        self.thread.take()?.join().ok()
    }
}

impl<T> std::fmt::Debug for JsonWriter<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("JsonWriter").finish_non_exhaustive()
    }
}

impl<T> Drop for JsonWriter<T> {
    fn drop(&mut self) {
        self.close();
    }
}

/// Sequence numbers that keep increasing across restarts without a file write per sample.
///
/// The publisher reserves blocks of [`SeqReservation::BLOCK`] numbers: the end of the
/// reservation is saved before any number of it is used, and a restarted publisher starts at
/// the saved end. Numbers reserved and not used before a crash are skipped, so a restart shows
/// as a gap. [`Self::take`], on the publishing path, writes only when nothing is reserved;
/// [`Self::reserve_ahead`], called once the sample is out, extends the reservation by a block
/// when half of it is used. So the write is never between a sample's stamps: in `/dev/shm` it
/// made the control loop's stages take 0.2-1.9 ms at every thousandth sample (10-minute run),
/// against their medians of 15-78 us.
#[derive(Debug)]
pub struct SeqReservation {
    store: StateStore,
    key: String,
    next: u64,
    reserved_until: u64,
    warned: bool,
}

impl SeqReservation {
    pub const BLOCK: u64 = 1000;

    pub fn open(namespace: &Namespace, process: &str, service: &str) -> Self {
        Self::in_store(StateStore::new(namespace, process), service)
    }

    pub fn in_store(store: StateStore, service: &str) -> Self {
        let key = format!("{service}.seq");
        let start = match store.load(&key).map(|s| s.trim().parse::<u64>()) {
            Some(Ok(n)) => n,
            Some(Err(e)) => {
                tracing::warn!(key = %key, error = %e, "sequence state unreadable: numbering restarts at 0");
                0
            }
            None => 0,
        };
        SeqReservation {
            store,
            key,
            next: start,
            reserved_until: start,
            warned: false,
        }
    }

    /// The next number; saves a reservation first only if none is left.
    pub fn take(&mut self) -> u64 {
        if self.next >= self.reserved_until {
            self.reserve(self.next.saturating_add(Self::BLOCK));
        }
        let seq = self.next;
        self.next = self.next.saturating_add(1);
        seq
    }

    /// Extends the reservation by a block once half of it is used (or none is made yet).
    pub fn reserve_ahead(&mut self) {
        if self.reserved_until.saturating_sub(self.next) <= Self::BLOCK / 2 {
            self.reserve(
                self.reserved_until
                    .max(self.next)
                    .saturating_add(Self::BLOCK),
            );
        }
    }

    fn reserve(&mut self, until: u64) {
        self.reserved_until = until;
        let saved = self.store.save(&self.key, &until.to_string());
        if let Err(e) = saved
            && !self.warned
        {
            tracing::warn!(dir = %self.store.dir().display(), error = %e,
                "cannot save the sequence reservation: seq restarts from 0 after a restart");
            self.warned = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_writer_saves_the_newest_value_before_it_finishes() {
        let dir = tempfile::tempdir().unwrap();
        let store = StateStore::at(dir.path());
        let state = |key| JsonState::new(store.clone(), key, 1, "lose it");
        let writer = JsonWriter::spawn(state("n.json")).unwrap();
        for n in 0..1000u32 {
            writer.offer(n);
        }
        let saved = writer.finish().unwrap();
        assert_eq!(state("n.json").load::<u32>(), Some(Ok(999)));
        assert_eq!(saved.errors, 0);
        // Dropped without finishing: the newest is written too.
        let writer = JsonWriter::spawn(state("m.json")).unwrap();
        writer.offer(7u32);
        drop(writer);
        assert_eq!(state("m.json").load::<u32>(), Some(Ok(7)));
    }

    #[test]
    fn a_state_of_another_format_or_boot_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let store = StateStore::at(dir.path());
        let mut v1 = JsonState::new(store.clone(), "s.json", 1, "lose it");
        assert_eq!(v1.load::<[f64; 2]>(), None);
        v1.save(&[1.5, 2.5]);
        assert_eq!(v1.load::<[f64; 2]>(), Some(Ok([1.5, 2.5])));
        let v2 = JsonState::new(store.clone(), "s.json", 2, "lose it");
        assert_eq!(
            v2.load::<[f64; 2]>(),
            Some(Err(StateError::Format {
                saved: 1,
                expected: 2
            }))
        );
        // A file from before the envelope is format 0, whatever it holds.
        store.save("s.json", r#"{"raw": [1, 2]}"#).unwrap();
        assert_eq!(
            v1.load::<[f64; 2]>(),
            Some(Err(StateError::Format {
                saved: 0,
                expected: 1
            }))
        );
        store.save("s.json", "{").unwrap();
        assert!(matches!(
            v1.load::<[f64; 2]>(),
            Some(Err(StateError::Unreadable(_)))
        ));
        // Right format and boot, wrong shape.
        let now = boot_id();
        let wrong = format!(r#"{{"format": 1, "boot_id": "{now}", "state": "x"}}"#);
        store.save("s.json", &wrong).unwrap();
        assert!(matches!(
            v1.load::<[f64; 2]>(),
            Some(Err(StateError::Unreadable(_)))
        ));
        if now.is_empty() {
            eprintln!("no boot id on this machine: the boot check is not tested");
            return;
        }
        let other = format!(r#"{{"format": 1, "boot_id": "not-{now}", "state": [1.5, 2.5]}}"#);
        store.save("s.json", &other).unwrap();
        assert_eq!(
            v1.load::<[f64; 2]>(),
            Some(Err(StateError::OtherBoot {
                saved: format!("not-{now}"),
                now
            }))
        );
    }

    #[test]
    fn sequence_continues_after_a_restart() {
        let dir = tempfile::tempdir().unwrap();
        let store = StateStore::at(dir.path());
        let mut a = SeqReservation::in_store(store.clone(), "lidar/scan");
        let first: Vec<u64> = (0..5).map(|_| a.take()).collect();
        assert_eq!(first, vec![0, 1, 2, 3, 4]);
        drop(a); // a crash: nothing more is saved
        let mut b = SeqReservation::in_store(store.clone(), "lidar/scan");
        let after = b.take();
        assert!(after > 4, "restarted at {after}");
        for _ in 0..(2 * SeqReservation::BLOCK) {
            b.take();
        }
        let last = b.take();
        let mut c = SeqReservation::in_store(store, "lidar/scan");
        assert!(c.take() > last);
    }

    #[test]
    fn reserving_ahead_keeps_the_write_out_of_take() {
        let dir = tempfile::tempdir().unwrap();
        let store = StateStore::at(dir.path());
        let saved = || -> Option<u64> { store.load("lidar/scan.seq")?.trim().parse().ok() };
        let mut r = SeqReservation::in_store(store.clone(), "lidar/scan");
        r.reserve_ahead();
        for _ in 0..(3 * SeqReservation::BLOCK) {
            let before = saved();
            let seq = r.take();
            assert_eq!(saved(), before, "take wrote the reservation at {seq}");
            assert!(
                before.is_some_and(|b| b > seq),
                "{seq} used beyond {before:?}"
            );
            r.reserve_ahead();
        }
        drop(r);
        let mut after = SeqReservation::in_store(store.clone(), "lidar/scan");
        assert!(after.take() >= 3 * SeqReservation::BLOCK);
    }

    #[test]
    fn state_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let store = StateStore::at(dir.path().join("x"));
        assert_eq!(store.load("door"), None);
        store.save("door", "1 2 3").unwrap();
        store.save("door", "4 5 6").unwrap();
        assert_eq!(store.load("door").as_deref(), Some("4 5 6"));
    }
}
