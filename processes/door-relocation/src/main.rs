//! `door-relocation`: see the library documentation and `door-relocation --help`.
#![forbid(unsafe_code)]

use clap::Parser;
use runtime::args::{CommonArgs, ConfigArgs};
use std::process::ExitCode;

/// The door EKF: initialised by vision, predicted with odometry, relocated with laser holes.
#[derive(Debug, Parser)]
#[command(name = "door-relocation", version, about)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    config: ConfigArgs,
    /// Predict with odometry only, never correct with the laser (overrides the config).
    #[arg(long)]
    no_relocation: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    runtime::logging::init(cli.common.log_format);
    let cfg = match runtime::config::load_validated(
        cli.config.config.as_deref(),
        door_relocation::Config::validate,
    ) {
        Ok(cfg) => door_relocation::Config {
            no_relocation: cfg.no_relocation || cli.no_relocation,
            ..cfg
        },
        Err(e) => {
            eprintln!("door-relocation: {e}");
            return ExitCode::from(2);
        }
    };
    if cli.config.check_config {
        print!("{}", cfg.to_toml());
        return ExitCode::SUCCESS;
    }
    let result = runtime::Shutdown::install()
        .map_err(anyhow::Error::from)
        .and_then(|shutdown| door_relocation::run(cfg, cli.common.namespace, shutdown));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("door-relocation: {e:#}");
            ExitCode::FAILURE
        }
    }
}
