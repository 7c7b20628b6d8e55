//! `supervisor`: starts the processes of a manifest in dependency order, restarts them by
//! policy, and stops them all in order on SIGTERM, SIGINT or SIGHUP (DESIGN.md sections 1, 6
//! and 8); if it is killed, its children stop by themselves. On the robot systemd does the same
//! job: `supervisor systemd` writes the units from the same manifest.
//!
//! - Manifest ([`manifest`]): top-level `bin_dir`, `install_dir`, `install_config_dir`,
//!   `namespace`, and `[[process]]` entries with `name`, `binary`, `args`, `env` (placeholders
//!   `{namespace}`, `{run_dir}`, `{manifest_dir}`), `after`, `ready` (`"heartbeat"`,
//!   `"started"` or `{ path = "..." }`), `restart` (`"always"`, `"on-failure"`, `"never"`),
//!   `backoff_ms`, `backoff_max_ms`, `restart_limit = { count, window_s }`,
//!   `heartbeat_deadline_ms` (0: none), `start_timeout_ms`, `stop_timeout_ms`, `role`
//!   (`"base"`, `"sim"`) and `stop_all_on_exit`; `--check` validates it, binaries included,
//!   runs each process given a `--config` with `--check-config` (every refusal reported, naming
//!   the process and the key), and prints the start order. A process starts once every process of its `after` is ready or
//!   has ended for good (as `Wants=` in the units: it then runs degraded without it).
//! - Supervision ([`supervise`]): one loop woken every 50 ms and at once by SIGCHLD. A process
//!   that exits or is killed is restarted by policy: at once if it had run for 1 s (so the
//!   control loop resumes within a cycle), else after its back-off (`backoff_ms`, 100 ms,
//!   doubling up to `backoff_max_ms`: only repeated crashes wait); more than `restart_limit.count` restarts in
//!   `restart_limit.window_s` and it is given up (`failed`). One that exits 2 (a bad argument
//!   or config, `runtime::process::USAGE_ERROR`) is not restarted at all. A process whose
//!   heartbeat is missing for `heartbeat_deadline_ms` is hung: SIGKILL, then restart. Stale iceoryx2
//!   resources of a dead node are cleaned before its restart.
//! - Stop: `role = "base"` first (the base is brought to a stop before its command source
//!   goes), then the rest in reverse start order, `role = "sim"` last; each SIGTERM, then SIGKILL
//!   after `stop_timeout_ms`.
//! - Exit code: 0 after a stop signal; the code of a `stop_all_on_exit` process that ended
//!   (1 if it was killed); 2 for a bad argument or manifest; 1 for any other failure.
//! - Topics: reads `health` (every process's [`ipc_types::Heartbeat`], by name and pid),
//!   publishes its own heartbeat there (10 Hz, `degraded` while a process has failed), and
//!   serves `{ns}/supervisor/control` ([`ipc_types::SupervisorRequest`]) for `robotctl status`
//!   and `robotctl restart NAME`.
//!
//! # Test fixtures
//!
//! The `fixture-*` binaries of this crate are not part of the robot: they are tiny,
//! deliberately broken programs that the integration tests supervise to prove each rule
//! (`fixture-crash-at-once`, `fixture-hang-after-start`, `fixture-ignore-sigterm`,
//! `fixture-stop-heartbeats`, and the well-behaved `fixture-heartbeat`). See [`fixture`].
#![forbid(unsafe_code)]

mod control;
#[doc(hidden)]
pub mod fixture;
pub mod manifest;
pub mod supervise;
pub mod systemd;

use anyhow::{Context as _, Result, bail};
use clap::{Parser, Subcommand};
use manifest::Manifest;
use runtime::CommonArgs;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug, Parser)]
#[command(
    name = "supervisor",
    version,
    about = "Start, watch and restart the processes of a manifest"
)]
#[command(subcommand_negates_reqs = true, args_conflicts_with_subcommands = true)]
pub struct Cli {
    /// The manifest, e.g. deploy/sim.toml.
    #[arg(long, value_name = "FILE", required = true)]
    pub manifest: Option<PathBuf>,
    /// `{run_dir}` of the manifest (robot-sim's device links); default: a fresh folder in /tmp.
    #[arg(long, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// Validate the manifest (binaries included, and each process's config file through its
    /// own `--check-config`), print the start order, and exit.
    #[arg(long)]
    pub check: bool,
    #[command(flatten)]
    pub common: CommonArgs,
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Write one systemd unit per process and robot.target, from the manifest.
    Systemd(systemd::SystemdArgs),
}

/// The folder of the running executable: default home of the manifest's binaries.
pub fn exe_dir() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the supervisor executable")?;
    Ok(exe.parent().unwrap_or(Path::new("/")).to_owned())
}

/// The exit code of an error: [`runtime::process::USAGE_ERROR`] (2, as for a bad argument) when
/// the manifest is at fault, which no retry mends; 1 for a failure while running.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    if e.downcast_ref::<manifest::ManifestError>().is_some()
        || e.downcast_ref::<manifest::ManifestErrors>().is_some()
    {
        runtime::process::USAGE_ERROR
    } else {
        1
    }
}

/// Runs the command; returns the process exit code.
pub fn run(cli: Cli) -> Result<u8> {
    if let Some(Command::Systemd(args)) = &cli.command {
        return systemd::run(args).map(|()| 0);
    }
    let Some(path) = &cli.manifest else {
        bail!("--manifest FILE is required");
    };
    let ns = cli.common.namespace.clone();
    let run_dir = match &cli.run_dir {
        Some(d) => std::path::absolute(d).unwrap_or_else(|_| d.clone()),
        None => std::env::temp_dir().join(format!("robot-run-{ns}-{}", std::process::id())),
    };
    let manifest = Manifest::load(path, Some(ns.as_str()), &run_dir)?;
    let exe_dir = exe_dir()?;
    if cli.check {
        let mut errors = Vec::new();
        let mut order = String::new();
        for (k, p) in manifest.processes.iter().enumerate() {
            let bin = match manifest.resolve_binary(p, &exe_dir) {
                Ok(b) => {
                    if let Err(reason) = check_config(&b, p) {
                        errors.push(manifest.error(Some(&p.name), reason));
                    }
                    b.display().to_string()
                }
                Err(e) => {
                    errors.push(e);
                    format!("{} (missing)", p.binary)
                }
            };
            let after = if p.after.is_empty() {
                String::new()
            } else {
                format!("  (after {})", p.after.join(", "))
            };
            let _ = writeln!(
                order,
                "{:>2}. {:<18} {bin} {}{after}",
                k + 1,
                p.name,
                p.args.join(" ")
            );
        }
        if !errors.is_empty() {
            return Err(manifest::ManifestErrors(errors).into());
        }
        print_out(&format!(
            "{}: valid; start order:\n{order}",
            manifest.path.display()
        ))?;
        return Ok(0);
    }
    std::fs::create_dir_all(&run_dir)
        .with_context(|| format!("creating the run dir {}", run_dir.display()))?;
    let supervise = || -> Result<u8> {
        let shutdown = runtime::Shutdown::install()?;
        let ctx = runtime::Context::new(ns, "supervisor", None, shutdown)?;
        supervise::Supervisor::new(ctx, &manifest, &exe_dir, run_dir.clone())?.run()
    };
    let code = supervise();
    if cli.run_dir.is_none() {
        // The fresh folder was ours, also when starting failed (another supervisor); an
        // explicit --run-dir is the caller's to keep.
        let _ = std::fs::remove_dir_all(&run_dir);
    }
    code
}

/// Runs `p`'s binary with its arguments plus `--check-config`, when it is given a config file
/// (`--config`): the process's own validation of the file it would start with. The error names
/// what the process said (its config errors name the key).
fn check_config(bin: &std::path::Path, p: &manifest::Process) -> Result<(), String> {
    if !p.args.iter().any(|a| a == "--config") {
        return Ok(());
    }
    let out = std::process::Command::new(bin)
        .args(&p.args)
        .arg("--check-config")
        .envs(&p.env)
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| format!("cannot run {} --check-config: {e}", bin.display()))?;
    if out.status.success() {
        return Ok(());
    }
    let said = String::from_utf8_lossy(&out.stderr);
    Err(format!(
        "--check-config refused its config ({}): {}",
        out.status,
        said.trim()
    ))
}

/// Writes `text` to stdout. A reader that went away (`supervisor --check | head`) is not an
/// error: the supervisor keeps SIGPIPE ignored, so that a closed log pipe cannot kill it.
pub(crate) fn print_out(text: &str) -> Result<()> {
    use std::io::Write as _;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("writing to stdout"),
        _ => Ok(()),
    }
}
