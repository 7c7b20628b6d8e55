//! Logging through `tracing-subscriber`: `RUST_LOG` filters (default `info`).
//!
//! `--log-format`:
//! - `text` (the default): lines on stderr, with colours only on a terminal (a file, a pipe or
//!   the journal gets plain lines);
//! - `json`: one JSON object per line on stderr, for log shippers;
//! - `journald`: native journal entries (`tracing-journald`), the level as `PRIORITY`, each
//!   field as a journal field (`F_REASON=...`), the process as `SYSLOG_IDENTIFIER`. The
//!   generated systemd units choose it. Without a reachable journal it falls back to `json` on
//!   stderr and says so.
//!
//! stdout stays free for a tool's output (`robotctl echo`). A fatal error ([`fatal`]) is logged
//! in the same format: a `NAME: reason` line in text, an `ERROR` event otherwise.
//!
//! Lines for stderr go through `tracing-appender`'s non-blocking writer: a thread of its own
//! writes them, so a full stderr (a log reader that stalls, a pipe nobody drains) never blocks
//! the loop. While stderr cannot take them, up to [`BUFFERED_LINES`] wait and later ones are
//! dropped; a closed stderr drops them all. The thread starts in [`init`], before the process
//! takes its real-time settings, so it keeps the normal scheduling class and every CPU.

use std::io::{IsTerminal as _, Write as _};
use std::sync::OnceLock;
use tracing_subscriber::EnvFilter;
use tracing_subscriber::layer::SubscriberExt as _;
use tracing_subscriber::util::SubscriberInitExt as _;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum LogFormat {
    #[default]
    Text,
    Json,
    Journald,
}

/// The format [`init`] installed (after a journald fallback, `Json`).
static INSTALLED: OnceLock<LogFormat> = OnceLock::new();

fn filter() -> EnvFilter {
    EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"))
}

/// Lines waiting for a stderr that does not take them before later ones are dropped.
pub const BUFFERED_LINES: usize = 4096;

/// Keeps the log writer's thread; dropping it writes out the lines still waiting (for at most
/// about a second). Hold it for the life of the process.
#[must_use = "dropping the guard stops the log writer"]
#[derive(Debug)]
pub struct LogGuard {
    _writer: Option<tracing_appender::non_blocking::WorkerGuard>,
}

/// Installs the global subscriber; a second call is ignored (tests start several contexts).
pub fn init(format: LogFormat) -> LogGuard {
    let (writer, guard) = tracing_appender::non_blocking::NonBlockingBuilder::default()
        .lossy(true)
        .buffered_lines_limit(BUFFERED_LINES)
        .thread_name("log-writer")
        .finish(std::io::stderr());
    // A log line that cannot be written (stderr closed: a reader that went away, `| head`) is
    // dropped. tracing-subscriber would report it with eprintln!, which panics on that same
    // closed stderr and, with panic = abort, kills the process.
    let fmt = || {
        tracing_subscriber::fmt()
            .with_env_filter(filter())
            .with_ansi(std::io::stderr().is_terminal())
            .with_writer(writer.clone())
            .log_internal_errors(false)
    };
    let (installed, fallback) = match format {
        LogFormat::Text => (fmt().try_init().is_ok(), None),
        LogFormat::Json => (fmt().json().flatten_event(true).try_init().is_ok(), None),
        LogFormat::Journald => match tracing_journald::layer() {
            Ok(journal) => (
                tracing_subscriber::registry()
                    .with(filter())
                    .with(journal)
                    .try_init()
                    .is_ok(),
                None,
            ),
            Err(e) => (fmt().json().flatten_event(true).try_init().is_ok(), Some(e)),
        },
    };
    if installed {
        let _ = INSTALLED.set(if fallback.is_some() {
            LogFormat::Json
        } else {
            format
        });
    }
    if let Some(e) = fallback {
        tracing::warn!(reason = %e, "journald is not reachable: logging JSON to stderr");
    }
    LogGuard {
        _writer: installed.then_some(guard),
    }
}

/// Logs the error a process stops with, in the format in use: `NAME: message` on stderr for
/// text (or before [`init`], or when `RUST_LOG` filters errors out), an `ERROR` event for json
/// and journald.
pub fn fatal(name: &str, message: &str) {
    // RUST_LOG may filter errors out: the reason a process stops is never lost.
    let structured = !matches!(INSTALLED.get(), None | Some(LogFormat::Text))
        && tracing::enabled!(tracing::Level::ERROR);
    if structured {
        tracing::error!(process = name, "{message}");
    } else {
        // Not eprintln!: it panics when stderr is closed.
        let _ = writeln!(std::io::stderr(), "{name}: {message}");
    }
}

/// Decides when a repeated condition is logged: when it changes, and then at the 1st, 2nd,
/// 4th, 8th... occurrence, so that a long outage does not flood the journal.
#[derive(Debug, Default)]
pub struct RateLimited {
    last: Option<&'static str>,
    total: u64,
}

impl RateLimited {
    /// Counts one occurrence of `what`; whether to log it.
    pub fn should_log(&mut self, what: &'static str) -> bool {
        self.total += 1;
        let log = self.last != Some(what) || self.total.is_power_of_two();
        self.last = Some(what);
        log
    }

    /// Occurrences counted so far.
    pub fn total(&self) -> u64 {
        self.total
    }
}
