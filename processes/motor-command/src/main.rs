//! `motor-command`: see the library documentation and `motor-command --help`.
#![forbid(unsafe_code)]

use runtime::args::{CommonArgs, ConfigArgs};
use std::path::PathBuf;
use std::process::ExitCode;

/// Drives the P2OS base on PORT from motor/command (with a deadman) and publishes odometry.
#[derive(Debug, clap::Parser)]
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
    let cli: Cli = runtime::process::parse_args("motor-command");
    let port = cli.port.clone().unwrap_or_default();
    runtime::process::run_with_config(
        "motor-command",
        &cli.common,
        &cli.config,
        motor_command::Config::validate,
        |cfg, shutdown| {
            motor_command::run(cfg, port.clone(), cli.common.namespace.clone(), shutdown)
        },
    )
}
