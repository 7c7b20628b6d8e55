//! `navigator`: see the library documentation and `navigator --help`.
#![forbid(unsafe_code)]

use clap::Parser;
use runtime::args::{CommonArgs, ConfigArgs};
use std::process::ExitCode;

/// Drives toward the door: scan/sectors and door/estimate in, motor/command out (10 Hz).
#[derive(Debug, Parser)]
#[command(name = "navigator", version, about)]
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
        navigator::Config::validate,
    ) {
        Ok(cfg) => cfg,
        Err(e) => {
            eprintln!("navigator: {e}");
            return ExitCode::from(2);
        }
    };
    if cli.config.check_config {
        print!("{}", cfg.to_toml());
        return ExitCode::SUCCESS;
    }
    let result = runtime::Shutdown::install()
        .map_err(anyhow::Error::from)
        .and_then(|shutdown| navigator::run(cfg, cli.common.namespace, shutdown));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("navigator: {e:#}");
            ExitCode::FAILURE
        }
    }
}
