//! The supervisor's control service (request-response, not a pub-sub topic): `robotctl status`
//! asks for the state of every supervised process, `robotctl restart NAME` restarts one.
//!
//! The service is `{namespace}/supervisor/control` ([`SupervisorRequest::SERVICE`]); the
//! supervisor is its only server, every `robotctl` call a short-lived client. Both types obey the
//! layout rules of the crate (fixed capacity, `u8` codes, versioned type names).

use super::heartbeat::Counter;
use super::{MAX_COUNTERS, MAX_NAME, MAX_REASON};
use crate::text::{FixedText, text_from_bytes, write};
use crate::validate::Invalid;
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Processes one supervisor can report on (and so supervise: manifests are limited to this).
pub const MAX_PROCESSES: usize = 16;

/// The control service's settings, defined once for the server and every client.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControlQos {
    pub max_servers: usize,
    pub max_clients: usize,
    pub max_active_requests_per_client: usize,
    pub max_response_buffer_size: usize,
}

/// What a request asks for.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RequestKind {
    Status = 1,
    Restart = 2,
}

impl RequestKind {
    pub fn from_code(c: u8) -> Option<Self> {
        [Self::Status, Self::Restart]
            .into_iter()
            .find(|k| *k as u8 == c)
    }
}

/// A request to the supervisor: `Status`, or `Restart` of the process `name`.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::SupervisorRequest/v1")]
pub struct SupervisorRequest {
    /// [`RequestKind`] code.
    pub kind: u8,
    pub _reserved: [u8; 7],
    /// The process to restart (empty for `Status`).
    pub name: FixedText<MAX_NAME>,
}

const _: () = assert!(core::mem::size_of::<SupervisorRequest>() == 8 + MAX_NAME);
const _: () = assert!(core::mem::align_of::<SupervisorRequest>() == 1);

impl SupervisorRequest {
    /// The service name below the namespace. The only place this literal is written.
    pub const SERVICE: &'static str = "supervisor/control";
    pub const QOS: ControlQos = ControlQos {
        max_servers: 1,
        max_clients: 16,
        max_active_requests_per_client: 2,
        max_response_buffer_size: 2,
    };

    pub fn status() -> Self {
        SupervisorRequest {
            kind: RequestKind::Status as u8,
            _reserved: [0; 7],
            name: [0; MAX_NAME],
        }
    }

    pub fn restart(name: &str) -> Self {
        let mut r = SupervisorRequest {
            kind: RequestKind::Restart as u8,
            ..Self::status()
        };
        write(&mut r.name, name);
        r
    }

    pub fn kind(&self) -> Option<RequestKind> {
        RequestKind::from_code(self.kind)
    }

    pub fn name_text(&self) -> String {
        text_from_bytes(&self.name)
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        match self.kind() {
            None => Err(Invalid::new("kind", "unknown request code")),
            Some(RequestKind::Restart) if self.name[0] == 0 => {
                Err(Invalid::new("name", "restart without a process name"))
            }
            Some(_) => Ok(()),
        }
    }
}

/// A supervised process's state, as the supervisor sees it.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SupervisedState {
    /// Not started yet: a dependency is not ready.
    Waiting = 1,
    /// Started, its ready condition not met yet.
    Starting = 2,
    Running = 3,
    /// Exited or killed, waiting out its restart back-off.
    Backoff = 4,
    /// SIGTERM sent, waiting for it to exit.
    Stopping = 5,
    /// Exited and not restarted by its policy.
    Exited = 6,
    /// Restart limit reached, or it cannot be started: given up until `robotctl restart`.
    Failed = 7,
}

impl SupervisedState {
    pub const ALL: [SupervisedState; 7] = [
        Self::Waiting,
        Self::Starting,
        Self::Running,
        Self::Backoff,
        Self::Stopping,
        Self::Exited,
        Self::Failed,
    ];

    pub fn from_code(c: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as u8 == c)
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Waiting => "waiting",
            Self::Starting => "starting",
            Self::Running => "running",
            Self::Backoff => "backoff",
            Self::Stopping => "stopping",
            Self::Exited => "exited",
            Self::Failed => "failed",
        }
    }
}

/// One supervised process in a status response.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
pub struct ProcessEntry {
    pub name: FixedText<MAX_NAME>,
    /// 0 when no instance runs.
    pub pid: u32,
    /// [`SupervisedState`] code.
    pub state: u8,
    /// The process's own [`crate::ProcessState`] code from its last heartbeat, 0 for none.
    pub heartbeat_state: u8,
    pub _reserved: [u8; 2],
    /// Since the current instance was started; 0 when none runs.
    pub uptime_ms: u64,
    /// Starts after the first one (automatic and requested).
    pub restarts: u32,
    pub counters_len: u32,
    /// Age of the last heartbeat of the current instance; `u64::MAX` when none was seen.
    pub heartbeat_age_ms: u64,
    /// Sum of the counters of the last heartbeat (bad input, missed deadlines, reconnects...).
    pub counters_total: u64,
    /// The counters of the last heartbeat.
    pub counter: [Counter; MAX_COUNTERS],
    /// The supervisor's last event for this process (why it was restarted, why it failed).
    pub reason: FixedText<MAX_REASON>,
}

const _: () = assert!(
    core::mem::size_of::<ProcessEntry>()
        == MAX_NAME + 16 + 8 + 8 + 8 + 32 * MAX_COUNTERS + MAX_REASON
);
const _: () = assert!(core::mem::align_of::<ProcessEntry>() == 8);

impl Default for ProcessEntry {
    fn default() -> Self {
        ProcessEntry {
            name: [0; MAX_NAME],
            pid: 0,
            state: 0,
            heartbeat_state: 0,
            _reserved: [0; 2],
            uptime_ms: 0,
            restarts: 0,
            counters_len: 0,
            heartbeat_age_ms: Self::NO_HEARTBEAT,
            counters_total: 0,
            counter: [Counter::default(); MAX_COUNTERS],
            reason: [0; MAX_REASON],
        }
    }
}

impl ProcessEntry {
    pub const NO_HEARTBEAT: u64 = u64::MAX;

    pub fn name_text(&self) -> String {
        text_from_bytes(&self.name)
    }

    pub fn set_name(&mut self, name: &str) {
        write(&mut self.name, name);
    }

    pub fn reason_text(&self) -> String {
        text_from_bytes(&self.reason)
    }

    pub fn set_reason(&mut self, reason: &str) {
        write(&mut self.reason, reason);
    }

    pub fn state(&self) -> Option<SupervisedState> {
        SupervisedState::from_code(self.state)
    }

    /// The counters in use, as `(name, value)`.
    pub fn counters(&self) -> impl Iterator<Item = (String, u64)> + '_ {
        self.counter[..(self.counters_len as usize).min(MAX_COUNTERS)]
            .iter()
            .map(|c| (text_from_bytes(&c.name), c.value))
    }

    fn validate(&self) -> Result<(), Invalid> {
        self.state()
            .ok_or(Invalid::new("process.state", "unknown state code"))?;
        if self.heartbeat_state != 0
            && crate::ProcessState::from_code(self.heartbeat_state).is_none()
        {
            return Err(Invalid::new(
                "process.heartbeat_state",
                "unknown state code",
            ));
        }
        if self.name[0] == 0 {
            return Err(Invalid::new("process.name", "empty process name"));
        }
        if self.counters_len as usize > MAX_COUNTERS {
            return Err(Invalid::new(
                "process.counters_len",
                "count exceeds capacity",
            ));
        }
        Ok(())
    }
}

/// Whether the request was carried out.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResponseStatus {
    Ok = 1,
    /// Refused; `message` says why (unknown process, shutting down, invalid request).
    Error = 2,
}

/// The supervisor's answer: an ack or an error with a message, and the status of every process
/// (for `Restart` too, so the caller sees the pid it must wait to change).
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::SupervisorResponse/v1")]
pub struct SupervisorResponse {
    /// [`ResponseStatus`] code.
    pub status: u8,
    pub _reserved: [u8; 3],
    pub supervisor_pid: u32,
    pub supervisor_uptime_ms: u64,
    pub count: u32,
    pub _reserved2: u32,
    pub message: FixedText<MAX_REASON>,
    pub process: [ProcessEntry; MAX_PROCESSES],
}

const _: () = assert!(
    core::mem::size_of::<SupervisorResponse>()
        == 24 + MAX_REASON + MAX_PROCESSES * core::mem::size_of::<ProcessEntry>()
);
const _: () = assert!(core::mem::align_of::<SupervisorResponse>() == 8);

impl Default for SupervisorResponse {
    fn default() -> Self {
        SupervisorResponse {
            status: ResponseStatus::Ok as u8,
            _reserved: [0; 3],
            supervisor_pid: 0,
            supervisor_uptime_ms: 0,
            count: 0,
            _reserved2: 0,
            message: [0; MAX_REASON],
            process: [ProcessEntry::default(); MAX_PROCESSES],
        }
    }
}

impl SupervisorResponse {
    pub fn is_ok(&self) -> bool {
        self.status == ResponseStatus::Ok as u8
    }

    pub fn message_text(&self) -> String {
        text_from_bytes(&self.message)
    }

    pub fn set_message(&mut self, message: &str) {
        write(&mut self.message, message);
    }

    /// The entries in use.
    pub fn processes(&self) -> &[ProcessEntry] {
        &self.process[..(self.count as usize).min(MAX_PROCESSES)]
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        if self.status != ResponseStatus::Ok as u8 && self.status != ResponseStatus::Error as u8 {
            return Err(Invalid::new("status", "unknown status code"));
        }
        if self.count as usize > MAX_PROCESSES {
            return Err(Invalid::new("count", "count exceeds capacity"));
        }
        self.processes().iter().try_for_each(ProcessEntry::validate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_and_responses_validate() {
        assert!(SupervisorRequest::status().validate().is_ok());
        let r = SupervisorRequest::restart("navigator");
        assert_eq!(r.kind(), Some(RequestKind::Restart));
        assert_eq!(r.name_text(), "navigator");
        assert!(r.validate().is_ok());
        let empty = SupervisorRequest::restart("");
        assert_eq!(
            empty.validate().unwrap_err().reason,
            "restart without a process name"
        );
        let bad = SupervisorRequest {
            kind: 9,
            ..SupervisorRequest::status()
        };
        assert_eq!(bad.validate().unwrap_err().reason, "unknown request code");

        let mut resp = SupervisorResponse::default();
        assert!(resp.validate().is_ok());
        resp.count = 1;
        assert_eq!(resp.validate().unwrap_err().reason, "unknown state code");
        resp.process[0].state = SupervisedState::Running as u8;
        assert_eq!(resp.validate().unwrap_err().reason, "empty process name");
        resp.process[0].set_name("lidar-stream");
        assert!(resp.validate().is_ok());
        resp.process[0].heartbeat_state = 42;
        assert!(resp.validate().is_err());
        resp.process[0].heartbeat_state = 0;
        resp.count = MAX_PROCESSES as u32 + 1;
        assert_eq!(
            resp.validate().unwrap_err().reason,
            "count exceeds capacity"
        );
    }
}
