//! `robotctl`: the operator's tool for a running pipeline (DESIGN.md section 8).
//!
//! - `robotctl echo SERVICE [--count N] [--json]` prints the samples of one topic, every field
//!   included, one JSON object per line with `--json`.
//! - `robotctl hz SERVICE` and `robotctl bw SERVICE [--window N] [--duration S]` show a topic's
//!   rate (mean, min, max, std dev of the intervals) and bandwidth as it arrives (see [`rate`]).
//! - `robotctl list` shows the namespace's topics with their publisher and subscriber counts.
//! - `robotctl mission [--json FILE]` watches a simulated run until the robot has passed the
//!   door, and prints the run's summary (see [`mission`]).
//! - `robotctl experiment --world FILE [--seeds N] [--no-relocation] [--json FILE] [--plot F.svg]
//!   [--config-dir DIR] [--cameras FILE] [--vision detector|model] [--threads N]` runs the paper's
//!   experiment in this process on simulated time, with the stages' step types (see
//!   [`experiment`]).
//! - `robotctl mission-config --world FILE --out DIR [--config-dir DIR]` writes the config
//!   folder a world's `[mission]` runs with (see [`mission_config`]).
//! - `robotctl latency [--duration S] [--json FILE] [--perfetto FILE]` profiles the live control
//!   loop from the trace stamps, stage by stage and hop by hop (see [`latency`]).
//! - `robotctl vision-eval --world FILE --poses N [--seed S] [--json FILE]` measures the door
//!   detector on rendered views against the simulator's truth (see [`vision_eval`]).
//! - `robotctl status [--json]` and `robotctl restart NAME` talk to the supervisor (see [`status`]).
//!
//! It reads topics only; it never publishes on a pipeline topic.
#![forbid(unsafe_code)]

mod echo;
pub mod experiment;
mod info;
pub mod json;
pub mod latency;
mod list;
pub mod mission;
pub mod mission_config;
pub mod rate;
pub mod status;
pub mod vision_eval;

use anyhow::Result;
use clap::{Parser, Subcommand};
use runtime::CommonArgs;
use std::time::Duration;

/// Parses a `SECONDS` argument: a positive number that a [`Duration`] can hold, so that every
/// later conversion is safe (clap reports a bad value as a usage error, exit 2).
pub fn seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("expected a number of seconds, not {s:?}"))?;
    match Duration::try_from_secs_f64(v) {
        Ok(d) if !d.is_zero() => Ok(v),
        Err(_) if v > 0.0 => Err(format!("{s} seconds is more than a duration can hold")),
        _ => Err(format!("expected a positive number of seconds, not {s}")),
    }
}

#[derive(Debug, Parser)]
#[command(
    name = "robotctl",
    version,
    about = "Inspect the running robot pipeline"
)]
pub struct Cli {
    #[command(flatten)]
    pub common: CommonArgs,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the samples of a topic as they arrive.
    Echo(echo::EchoArgs),
    /// A topic's rate as it arrives: mean, min, max and std dev of the intervals.
    Hz(rate::RateArgs),
    /// A topic's bandwidth as it arrives (bytes per second).
    Bw(rate::RateArgs),
    /// List every service of the namespace: pattern, nodes, publishers and subscribers.
    List,
    /// A topic's type, layout, QoS, and its publishers and subscribers with their processes.
    Info(info::InfoArgs),
    /// Show the processes: the supervisor's view, or without one (systemd) their heartbeats.
    Status(status::StatusArgs),
    /// Restart one process of the supervisor while the others keep running.
    Restart(status::RestartArgs),
    /// Profile the live control loop from the trace stamps: per stage, per hop, end to end.
    Latency(latency::LatencyArgs),
    /// Watch a running simulated pipeline until the robot passes the door; print the summary.
    Mission(mission::MissionArgs),
    /// Run the closed loop in this process on simulated time, over many seeds (Monte Carlo).
    Experiment(experiment::ExperimentArgs),
    /// Write the config folder a world's `[mission]` runs with (for `run-sim.sh --world`).
    MissionConfig(mission_config::MissionConfigArgs),
    /// Measure the trinocular door detector on rendered views of worlds against their truth.
    VisionEval(vision_eval::VisionEvalArgs),
}

pub fn run(cli: Cli) -> Result<()> {
    if let Command::Experiment(args) = &cli.command {
        // In-process and on simulated time: no node, no namespace.
        return experiment::run(args);
    }
    if let Command::VisionEval(args) = &cli.command {
        // In-process too: renders and detects, no IPC.
        return vision_eval::run(args);
    }
    if let Command::MissionConfig(args) = &cli.command {
        return mission_config::run(args);
    }
    let shutdown = runtime::Shutdown::install()?;
    let process = format!("robotctl-{}", std::process::id());
    let ctx = runtime::Context::new(cli.common.namespace, &process, None, shutdown)?;
    match cli.command {
        Command::Echo(args) => echo::run(&ctx, &args),
        Command::Hz(args) => rate::run(&ctx, &args, false),
        Command::Bw(args) => rate::run(&ctx, &args, true),
        Command::List => list::run(&ctx),
        Command::Info(args) => info::run(&ctx, &args),
        Command::Mission(args) => mission::run(&ctx, &args),
        Command::Latency(args) => latency::run(&ctx, &args),
        Command::Status(args) => status::status(&ctx, &args),
        Command::Restart(args) => status::restart(&ctx, &args),
        Command::Experiment(_) | Command::VisionEval(_) | Command::MissionConfig(_) => Ok(()),
    }
}

/// Calls `$body` with `$T` bound to the payload type of the service named `$service`, or
/// evaluates `$unknown` when no topic has that name.
#[macro_export]
macro_rules! with_topic {
    ($service:expr, $T:ident => $body:expr, _ => $unknown:expr) => {{
        use ipc_types::*;
        let s: &str = $service;
        if s == LidarScan::SERVICE {
            type $T = LidarScan;
            $body
        } else if s == Odometry::SERVICE {
            type $T = Odometry;
            $body
        } else if s == TrinocularFrame::SERVICE {
            type $T = TrinocularFrame;
            $body
        } else if s == DoorObservation::SERVICE {
            type $T = DoorObservation;
            $body
        } else if s == SectorScan::SERVICE {
            type $T = SectorScan;
            $body
        } else if s == PlanarScan::SERVICE {
            type $T = PlanarScan;
            $body
        } else if s == DoorEstimate::SERVICE {
            type $T = DoorEstimate;
            $body
        } else if s == MotorCommand::SERVICE {
            type $T = MotorCommand;
            $body
        } else if s == AppliedCommand::SERVICE {
            type $T = AppliedCommand;
            $body
        } else if s == Heartbeat::SERVICE {
            type $T = Heartbeat;
            $body
        } else if s == GroundTruth::SERVICE {
            type $T = GroundTruth;
            $body
        } else if s == GrabbedFrame::SERVICE {
            type $T = GrabbedFrame;
            $body
        } else {
            $unknown
        }
    }};
}

#[cfg(test)]
mod tests {
    #[test]
    fn seconds_are_positive_and_fit_a_duration() {
        assert_eq!(super::seconds("2.5"), Ok(2.5));
        assert_eq!(super::seconds("1e-3"), Ok(1e-3));
        for (bad, why) in [
            ("0", "positive"),
            ("-1", "positive"),
            ("1e-300", "positive"),
            ("nan", "positive"),
            ("inf", "more than a duration"),
            ("1e20", "more than a duration"),
            ("ten", "a number of seconds"),
        ] {
            let e = super::seconds(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
    }
}
