//! The flags every process shares (DESIGN.md section 8).

use crate::Namespace;
use crate::logging::LogFormat;
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Prefix of every service name, so several robots or tests share a machine.
    // Global: a command with subcommands (robotctl) takes it after the subcommand too.
    #[arg(long, global = true, env = Namespace::ENV, default_value = Namespace::DEFAULT, value_parser = parse_namespace)]
    pub namespace: Namespace,

    /// Log format: `text` lines on stderr (colour only on a terminal), `json` lines on stderr for
    /// log shippers, or `journald` entries with levels and fields (what the generated systemd
    /// units use; JSON on stderr when no journal is reachable). Filter with RUST_LOG.
    #[arg(long, global = true, value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

/// The config flags of a process that has a config file.
#[derive(Debug, Clone, clap::Args)]
pub struct ConfigArgs {
    /// TOML config file; the documented defaults apply without it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,

    /// Load and validate the config, print it, and exit (0 when valid).
    #[arg(long)]
    pub check_config: bool,
}

fn parse_namespace(s: &str) -> Result<Namespace, String> {
    Namespace::new(s).map_err(|e| e.to_string())
}
