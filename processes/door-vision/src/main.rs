//! `door-vision`: see the library documentation and `door-vision --help`.
#![forbid(unsafe_code)]

use runtime::args::{CommonArgs, ConfigArgs};
use std::path::PathBuf;
use std::process::ExitCode;

/// Finds the open door in trinocular frames (camera/trinocular) and publishes it (door/vision).
#[derive(Debug, clap::Parser)]
#[command(name = "door-vision", version, about)]
struct Cli {
    /// The camera rig: intrinsics and mounting (deploy/config/cameras.toml); the shipped rig
    /// without it. It must be the rig the frames were taken with.
    #[arg(long, value_name = "FILE")]
    cameras: Option<PathBuf>,
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    config: ConfigArgs,
}

fn main() -> ExitCode {
    let cli: Cli = runtime::process::parse_args("door-vision");
    let cameras = cli.cameras.as_deref();
    // The rig is checked with the config, so --check-config and a bad file both exit 2.
    let validate = |cfg: door_vision::Config| -> Result<_, String> {
        runtime::config::load_rig(cameras).map_err(|e| e.to_string())?;
        cfg.validate().map_err(|e| e.to_string())
    };
    runtime::process::run_with_config(
        "door-vision",
        &cli.common,
        &cli.config,
        validate,
        |cfg, shutdown| {
            let rig = runtime::config::load_rig(cameras)?;
            door_vision::run(cfg, rig, cli.common.namespace.clone(), shutdown)
        },
    )
}
