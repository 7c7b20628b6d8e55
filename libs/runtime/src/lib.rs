//! Process plumbing shared by every pipeline process (DESIGN.md sections 3, 4 and 6).
//!
//! - [`Context`]: the iceoryx2 node of one process in one namespace, with stale resources of
//!   dead nodes cleaned at start, the shutdown flag and the process identity.
//! - [`Publisher`] / [`Subscriber`]: typed ports of a [`ipc_types::Topic`], each pub-sub service
//!   paired with an event service of the same name: `publish` sends then notifies, subscribers
//!   block in a [`WaitSet`], and every received sample is validated (invalid ones are counted
//!   and logged, never handed out).
//! - [`wait_once`]: one wake-up of the WaitSet loop, bounded by the input's [`Deadline`];
//!   [`Health`]: the heartbeat publisher with the bad-input counters, missed-deadline reports
//!   and the systemd watchdog ping.
//! - [`process`]: a binary's life in one place (one-line usage errors, config, `--check-config`,
//!   exit codes) and the reconnect [`process::Backoff`] of the device drivers.
//! - [`realtime`]: CPU affinity, `SCHED_FIFO` and `mlockall` from the `ROBOT_RT_*` variables
//!   that the supervisor and the systemd units set from the manifest, applied at start.
//! - [`serial`]: the device drivers' serial port, with errors that name it.
//! - [`Shutdown`]: SIGINT/SIGTERM/SIGHUP through signal-hook, and the supervisor's death;
//!   [`logging`]: tracing-subscriber set-up; [`systemd`]: `READY=1` and watchdog notification
//!   (no-ops without `NOTIFY_SOCKET`); [`config`]: TOML config loading with errors that name
//!   the file; [`clock`]: `CLOCK_MONOTONIC`; [`tap`]: with `ROBOT_TAP_DIR` set, every sample a
//!   process hands to its step and publishes, recorded for the stages' equivalence test.
//!
//! No algorithm lives here, and nothing here knows a specific topic.
#![forbid(unsafe_code)]

pub mod args;
pub mod clock;
pub mod config;
mod context;
mod deadline;
mod health;
pub mod introspect;
pub mod logging;
mod namespace;
mod ports;
pub mod process;
pub mod realtime;
pub mod serial;
pub mod shutdown;
pub mod state;
pub mod systemd;
pub mod tap;

pub use args::CommonArgs;
pub use context::Context;
pub use deadline::Deadline;
pub use health::Health;
pub use iceoryx2::prelude::{CallbackProgression, WaitSet, WaitSetAttachmentId, WaitSetGuard};
pub use namespace::Namespace;
pub use ports::{
    Endpoint, Publisher, Received, Subscriber, topic_endpoints, topic_ports, wait_once,
};
pub use shutdown::Shutdown;

/// The iceoryx2 service flavour of the whole project: inter-process.
pub type Ipc = iceoryx2::service::ipc::Service;

/// Failures of the plumbing. Every variant names the service, port or file concerned.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("invalid namespace {0:?}: {1}")]
    Namespace(String, &'static str),
    #[error("creating the iceoryx2 node {name}: {reason}")]
    Node { name: String, reason: String },
    #[error("opening service {service}: {reason}")]
    Service { service: String, reason: String },
    #[error("creating a {port} on {service}: {reason}")]
    Port {
        service: String,
        port: &'static str,
        reason: String,
    },
    #[error("publishing on {service}: {reason}")]
    Publish { service: String, reason: String },
    #[error("receiving from {service}: {reason}")]
    Receive { service: String, reason: String },
    #[error("waiting on the WaitSet: {0}")]
    Wait(String),
    #[error("installing the signal handlers: {0}")]
    Signal(#[source] std::io::Error),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
