//! Shared code of the test fixtures (`src/bin/fixture-*.rs`): tiny deliberately broken
//! programs the integration tests supervise. Not part of the robot.
//!
//! Every fixture takes `--name NAME` (its heartbeat process name, default the binary's name)
//! and the namespace from `ROBOT_NAMESPACE`, as the supervisor sets it. When `FIXTURE_STOP_LOG`
//! names a file, a fixture that stops on SIGTERM appends its name to it, so tests see the order.

use runtime::{Context, Health, Namespace, Shutdown};
use std::io::Write;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// How a heartbeat fixture misbehaves.
#[derive(Debug, Clone, Copy, Default)]
pub struct Behaviour {
    /// Keep running after SIGTERM (until SIGKILL).
    pub ignore_sigterm: bool,
    /// Stop publishing heartbeats after this long, but keep running.
    pub beats_for: Option<Duration>,
}

/// The `--name` argument, or `default`.
pub fn name_arg(default: &str) -> String {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == "--name")
        .and_then(|i| args.get(i + 1).cloned())
        .unwrap_or_else(|| default.to_owned())
}

/// Publishes heartbeats at 10 Hz as a pipeline process does, misbehaving as told.
pub fn heartbeat_process(default_name: &str, behaviour: Behaviour) -> ExitCode {
    let name = name_arg(default_name);
    let _log = runtime::logging::init(runtime::logging::LogFormat::Text);
    // As every pipeline process does at start (runtime::process::run_with_config).
    if let Err(code) = runtime::process::apply_realtime(&name) {
        return code;
    }
    match run(&name, behaviour) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(name: &str, behaviour: Behaviour) -> anyhow::Result<()> {
    let ns = std::env::var(Namespace::ENV).unwrap_or_else(|_| Namespace::DEFAULT.to_owned());
    let shutdown = Shutdown::install()?;
    let ctx = Context::new(Namespace::new(&ns)?, name, None, shutdown)?;
    let mut health = Health::new(&ctx)?;
    let waitset = ctx.waitset()?;
    let _tick = waitset
        .attach_interval(Health::PERIOD)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    health.ready()?;
    let start = Instant::now();
    let mut warned = false;
    loop {
        if ctx.shutdown().requested() {
            if !behaviour.ignore_sigterm {
                break;
            }
            if !warned {
                tracing::warn!("ignoring SIGTERM (fixture)");
                warned = true;
            }
        }
        let beating = behaviour.beats_for.is_none_or(|d| start.elapsed() < d);
        if beating {
            health.tick()?;
        }
        runtime::wait_once(&waitset, Health::PERIOD, |_| {})?;
    }
    if let Ok(path) = std::env::var("FIXTURE_STOP_LOG") {
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)?;
        writeln!(f, "{name}")?;
    }
    let _ = health.stopping("SIGTERM");
    Ok(())
}
