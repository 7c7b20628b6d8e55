//! `scan-correction`: see the library documentation and `scan-correction --help`.
#![forbid(unsafe_code)]

use clap::Parser;
use runtime::args::{CommonArgs, ConfigArgs};
use std::process::ExitCode;

/// Motion-corrects laser scans and integrates them into sectors (scan/sectors, scan/planar).
#[derive(Debug, Parser)]
#[command(name = "scan-correction", version, about)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    config: ConfigArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    runtime::logging::init(cli.common.log_format);
    let cfg = match runtime::config::load_validated(
        cli.config.config.as_deref(),
        scan_correction::Config::validate,
    ) {
        Ok(cfg) => cfg,
        Err(e) => {
            eprintln!("scan-correction: {e}");
            return ExitCode::from(2);
        }
    };
    if cli.config.check_config {
        print!("{}", cfg.to_toml());
        return ExitCode::SUCCESS;
    }
    let result = runtime::Shutdown::install()
        .map_err(anyhow::Error::from)
        .and_then(|shutdown| scan_correction::run(cfg, cli.common.namespace, shutdown));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("scan-correction: {e:#}");
            ExitCode::FAILURE
        }
    }
}
