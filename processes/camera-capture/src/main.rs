//! `camera-capture`: see the library documentation and `camera-capture --help`.
#![forbid(unsafe_code)]

use runtime::args::{CommonArgs, ConfigArgs};
use std::process::ExitCode;

/// Captures trinocular frames (three gray cameras) from SOURCE to camera/trinocular.
#[derive(Debug, clap::Parser)]
#[command(name = "camera-capture", version, about)]
struct Cli {
    /// Where frames come from: `sim` (robot-sim's frame grabber); `pgm:DIR` (recorded triplets
    /// NAME_0.pgm, NAME_1.pgm, NAME_2.pgm, in name order); `v4l2:DEV`, a V4L2 RGB frame grabber
    /// carrying cameras 0, 1, 2 on its R, G, B channels; or `v4l2:DEV0,DEV1,DEV2`, one V4L2
    /// camera per device (GREY, YUYV, RGB24, BGR24 or XRGB32 at 640x480).
    #[arg(long, value_name = "SOURCE", required_unless_present = "check_config")]
    source: Option<camera_capture::Source>,
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    config: ConfigArgs,
}

fn main() -> ExitCode {
    let cli: Cli = runtime::process::parse_args("camera-capture");
    let source = cli.source.clone().unwrap_or(camera_capture::Source::Sim);
    runtime::process::run_with_config(
        "camera-capture",
        &cli.common,
        &cli.config,
        camera_capture::Config::validate,
        |cfg, shutdown| camera_capture::run(cfg, source, cli.common.namespace.clone(), shutdown),
    )
}
