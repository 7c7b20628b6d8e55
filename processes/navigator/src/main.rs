//! `navigator`: see the library documentation and `navigator --help`.
#![forbid(unsafe_code)]

use runtime::args::{CommonArgs, ConfigArgs};
use std::process::ExitCode;

/// Drives toward the door: scan/sectors and door/estimate in, motor/command out (10 Hz).
#[derive(Debug, clap::Parser)]
#[command(name = "navigator", version, about)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    config: ConfigArgs,
}

fn main() -> ExitCode {
    let cli: Cli = runtime::process::parse_args("navigator");
    runtime::process::run_with_config(
        "navigator",
        &cli.common,
        &cli.config,
        navigator::Config::validate,
        |cfg, shutdown| navigator::run(cfg, cli.common.namespace.clone(), shutdown),
    )
}
