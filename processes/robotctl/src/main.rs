//! `robotctl`: inspect the running pipeline. See `robotctl --help`.
#![forbid(unsafe_code)]

use std::process::ExitCode;

fn main() -> ExitCode {
    runtime::process::end_on_closed_pipe();
    let cli: robotctl::Cli = runtime::process::parse_args("robotctl");
    let _log = runtime::logging::init(cli.common.log_format);
    match robotctl::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            runtime::logging::fatal("robotctl", &format!("{e:#}"));
            ExitCode::FAILURE
        }
    }
}
