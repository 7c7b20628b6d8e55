//! `lidar-stream`: see the library documentation and `lidar-stream --help`.
#![forbid(unsafe_code)]

use clap::Parser;
use runtime::args::{CommonArgs, ConfigArgs};
use std::path::PathBuf;
use std::process::ExitCode;

/// Streams the SCIP 2.0 laser on PORT to lidar/scan, reconnecting when the link fails.
#[derive(Debug, Parser)]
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
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return lidar_stream::usage_error("lidar-stream", e),
    };
    runtime::logging::init(cli.common.log_format);
    let cfg = match runtime::config::load_validated(
        cli.config.config.as_deref(),
        lidar_stream::Config::validate,
    ) {
        Ok(cfg) => cfg,
        Err(e) => {
            eprintln!("lidar-stream: {e}");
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
        .and_then(|shutdown| lidar_stream::run(cfg, port, cli.common.namespace, shutdown));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lidar-stream: {e:#}");
            ExitCode::FAILURE
        }
    }
}
