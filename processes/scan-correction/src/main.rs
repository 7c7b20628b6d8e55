//! `scan-correction`: see the library documentation and `scan-correction --help`.
#![forbid(unsafe_code)]

use runtime::args::{CommonArgs, ConfigArgs};
use std::process::ExitCode;

/// Motion-corrects laser scans and integrates them into sectors (scan/sectors, scan/planar).
#[derive(Debug, clap::Parser)]
#[command(name = "scan-correction", version, about)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    config: ConfigArgs,
}

fn main() -> ExitCode {
    let cli: Cli = runtime::process::parse_args("scan-correction");
    runtime::process::run_with_config(
        "scan-correction",
        &cli.common,
        &cli.config,
        scan_correction::Config::validate,
        |cfg, shutdown| scan_correction::run(cfg, cli.common.namespace.clone(), shutdown),
    )
}
