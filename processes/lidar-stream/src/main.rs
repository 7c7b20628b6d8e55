//! `lidar-stream`: see the library documentation and `lidar-stream --help`.
#![forbid(unsafe_code)]

use runtime::args::{CommonArgs, ConfigArgs};
use std::path::PathBuf;
use std::process::ExitCode;

/// Streams the SCIP 2.0 laser on PORT to lidar/scan, reconnecting when the link fails.
#[derive(Debug, clap::Parser)]
#[command(name = "lidar-stream", version, about)]
struct Cli {
    /// Serial port of the laser, e.g. /dev/ttyACM0 or robot-sim's RUN_DIR/lidar.
    #[arg(long, value_name = "PATH", required_unless_present = "check_config")]
    port: Option<PathBuf>,
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    config: ConfigArgs,
}

fn main() -> ExitCode {
    let cli: Cli = runtime::process::parse_args("lidar-stream");
    let port = cli.port.clone().unwrap_or_default();
    runtime::process::run_with_config(
        "lidar-stream",
        &cli.common,
        &cli.config,
        lidar_stream::Config::validate,
        |cfg, shutdown| {
            lidar_stream::run(cfg, port.clone(), cli.common.namespace.clone(), shutdown)
        },
    )
}
