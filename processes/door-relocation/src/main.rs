//! `door-relocation`: see the library documentation and `door-relocation --help`.
#![forbid(unsafe_code)]

use runtime::args::{CommonArgs, ConfigArgs};
use std::process::ExitCode;

/// The door EKF: initialised by vision, predicted with odometry, relocated with laser holes.
#[derive(Debug, clap::Parser)]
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
    let cli: Cli = runtime::process::parse_args("door-relocation");
    // The flag overrides the file, for --check-config too.
    let validate = |cfg: door_relocation::Config| {
        cfg.validate().map(|cfg| door_relocation::Config {
            no_relocation: cfg.no_relocation || cli.no_relocation,
            ..cfg
        })
    };
    runtime::process::run_with_config(
        "door-relocation",
        &cli.common,
        &cli.config,
        validate,
        |cfg, shutdown| door_relocation::run(cfg, cli.common.namespace.clone(), shutdown),
    )
}
