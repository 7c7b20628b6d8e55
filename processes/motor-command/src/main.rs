//! `motor-command`: see the library documentation and `motor-command --help`.
#![forbid(unsafe_code)]

use clap::Parser;
use runtime::args::{CommonArgs, ConfigArgs};
use std::path::PathBuf;
use std::process::ExitCode;

/// Drives the P2OS base on PORT from motor/command (with a deadman) and publishes odometry.
#[derive(Debug, Parser)]
#[command(name = "motor-command", version, about)]
struct Cli {
    /// Serial port of the base, e.g. /dev/ttyUSB0 or robot-sim's RUN_DIR/base.
    #[arg(long, value_name = "PATH", required_unless_present = "check_config")]
    port: Option<PathBuf>,
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    config: ConfigArgs,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return motor_command::usage_error("motor-command", e),
    };
    runtime::logging::init(cli.common.log_format);
    let cfg = match runtime::config::load_validated(
        cli.config.config.as_deref(),
        motor_command::Config::validate,
    ) {
        Ok(cfg) => cfg,
        Err(e) => {
            eprintln!("motor-command: {e}");
            return ExitCode::from(2);
        }
    };
    if cli.config.check_config {
        print!("{}", cfg.to_toml());
        return ExitCode::SUCCESS;
    }
    let port = cli.port.unwrap_or_default();
    let result = runtime::Shutdown::install()
        .map_err(anyhow::Error::from)
        .and_then(|shutdown| motor_command::run(cfg, port, cli.common.namespace, shutdown));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("motor-command: {e:#}");
            ExitCode::FAILURE
        }
    }
}
