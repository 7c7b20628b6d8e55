//! Logging through `tracing-subscriber`: `RUST_LOG` filters (default `info`), `--log-format
//! json` for journald and log shippers, text otherwise. Logs go to stderr; stdout stays free for
//! a tool's output (`robotctl echo`). Text has colours only on a terminal: a file, a pipe or the
//! journal gets plain lines.

use std::io::IsTerminal as _;
use tracing_subscriber::EnvFilter;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum LogFormat {
    #[default]
    Text,
    Json,
}

/// Installs the global subscriber; a second call is ignored (tests start several contexts).
pub fn init(format: LogFormat) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
    };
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
}
