use super::{Header, Qos};
use crate::text::{FixedText, text_from_bytes, write};
use crate::validate::Invalid;
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

pub const MAX_NAME: usize = 32;
pub const MAX_REASON: usize = 96;
pub const MAX_COUNTERS: usize = 8;
const COUNTER_NAME: usize = 24;

/// A process's life-cycle state.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProcessState {
    Starting = 1,
    Running = 2,
    /// Running, but not doing its job (device lost, inputs missing): `reason` says why.
    Degraded = 3,
    Stopping = 4,
}

impl ProcessState {
    pub fn from_code(c: u8) -> Option<Self> {
        [
            Self::Starting,
            Self::Running,
            Self::Degraded,
            Self::Stopping,
        ]
        .into_iter()
        .find(|s| *s as u8 == c)
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Starting => "starting",
            Self::Running => "running",
            Self::Degraded => "degraded",
            Self::Stopping => "stopping",
        }
    }
}

/// A named event counter (bad frames, reconnects, missed deadlines, ...).
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
pub struct Counter {
    pub name: FixedText<COUNTER_NAME>,
    pub value: u64,
}

/// A process's sign of life, published by every process (10 Hz) on one shared service.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::Heartbeat/v1")]
pub struct Heartbeat {
    pub header: Header,
    pub process: FixedText<MAX_NAME>,
    pub pid: u32,
    /// [`ProcessState`] code.
    pub state: u8,
    pub _reserved: [u8; 3],
    /// Loop cycles completed since start.
    pub cycles: u64,
    pub counters_len: u32,
    pub _reserved2: u32,
    pub counter: [Counter; MAX_COUNTERS],
    /// Why the process is degraded or stopping, or its last notable event.
    pub reason: FixedText<MAX_REASON>,
}

const _: () = assert!(
    core::mem::size_of::<Heartbeat>()
        == 280 + MAX_NAME + 8 + 8 + 8 + 32 * MAX_COUNTERS + MAX_REASON
);
const _: () = assert!(core::mem::align_of::<Heartbeat>() == 8);

impl Heartbeat {
    pub fn process_name(&self) -> String {
        text_from_bytes(&self.process)
    }

    pub fn set_process_name(&mut self, name: &str) {
        write(&mut self.process, name);
    }

    pub fn reason_text(&self) -> String {
        text_from_bytes(&self.reason)
    }

    pub fn set_reason(&mut self, reason: &str) {
        write(&mut self.reason, reason);
    }

    pub fn state(&self) -> Option<ProcessState> {
        ProcessState::from_code(self.state)
    }

    /// The counters in use, as `(name, value)`.
    pub fn counters(&self) -> impl Iterator<Item = (String, u64)> + '_ {
        self.counter[..(self.counters_len as usize).min(MAX_COUNTERS)]
            .iter()
            .map(|c| (text_from_bytes(&c.name), c.value))
    }

    /// Sets a counter by name, adding it if there is room (extra counters are ignored).
    pub fn set_counter(&mut self, name: &str, value: u64) {
        let n = (self.counters_len as usize).min(MAX_COUNTERS);
        let mut probe: FixedText<COUNTER_NAME> = [0; COUNTER_NAME];
        write(&mut probe, name);
        if let Some(c) = self.counter[..n].iter_mut().find(|c| c.name == probe) {
            c.value = value;
        } else if n < MAX_COUNTERS {
            self.counter[n] = Counter { name: probe, value };
            self.counters_len = n as u32 + 1;
        }
    }
}

topic!(
    Heartbeat,
    "health",
    Qos {
        history: 0,
        // Every process publishes here; the supervisor must not lose one's beat to another's.
        subscriber_buffer: 64,
        max_publishers: 32,
        max_subscribers: 8,
        max_loans: 2,
    }
);

impl Heartbeat {
    fn check(&self) -> Result<(), Invalid> {
        self.state()
            .ok_or(Invalid::new("state", "unknown state code"))?;
        if self.process[0] == 0 {
            return Err(Invalid::new("process", "empty process name"));
        }
        if self.counters_len as usize > MAX_COUNTERS {
            return Err(Invalid::new("counters_len", "count exceeds capacity"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Topic;

    #[test]
    fn counters_are_set_by_name() {
        let mut hb = Heartbeat {
            header: Header::default(),
            process: [0; MAX_NAME],
            pid: 1,
            state: ProcessState::Running as u8,
            _reserved: [0; 3],
            cycles: 0,
            counters_len: 0,
            _reserved2: 0,
            counter: [Counter::default(); MAX_COUNTERS],
            reason: [0; MAX_REASON],
        };
        hb.set_process_name("lidar-stream");
        hb.set_counter("bad_frames", 3);
        hb.set_counter("reconnects", 1);
        hb.set_counter("bad_frames", 4);
        let c: Vec<_> = hb.counters().collect();
        assert_eq!(c, vec![("bad_frames".into(), 4), ("reconnects".into(), 1)]);
        for i in 0..20 {
            hb.set_counter(&format!("c{i}"), i);
        }
        assert_eq!(hb.counters().count(), MAX_COUNTERS);
        assert!(hb.validate().is_ok());
        hb.state = 9;
        assert!(hb.validate().is_err());
    }
}
