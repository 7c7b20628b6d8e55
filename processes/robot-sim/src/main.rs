//! `robot-sim`: see `robot-sim --help` and the crate documentation.
#![forbid(unsafe_code)]

use robot_sim::{Args, Outcome, check, exit_code, run};
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Args = runtime::process::parse_args("robot-sim");
    let _log = runtime::logging::init(args.common.log_format);
    let outcome = check(&args).and_then(|()| {
        let shutdown = runtime::Shutdown::install()?;
        run(&args, shutdown)
    });
    match &outcome {
        Ok(Outcome::Collision { t_s, pose }) => runtime::logging::fatal(
            "robot-sim",
            &format!(
                "collision at t = {t_s:.2} s, pose x = {:.3} m, y = {:.3} m, theta = {:.1} deg",
                pose.x,
                pose.y,
                pose.theta.to_degrees()
            ),
        ),
        Err(e) => runtime::logging::fatal("robot-sim", &format!("{e:#}")),
        Ok(_) => {}
    }
    ExitCode::from(exit_code(&outcome))
}
