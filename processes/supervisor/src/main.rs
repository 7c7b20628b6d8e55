//! `supervisor`: see `supervisor --help` and the crate documentation.
#![forbid(unsafe_code)]

use std::process::ExitCode;

fn main() -> ExitCode {
    let cli: supervisor::Cli = runtime::process::parse_args("supervisor");
    let _log = runtime::logging::init(cli.common.log_format);
    match supervisor::run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            runtime::logging::fatal("supervisor", &format!("{e:#}"));
            ExitCode::from(supervisor::exit_code(&e))
        }
    }
}
