//! The life of a process binary, written once for all of them (STYLE.md: a thin `main`): parse
//! the arguments with one-line errors, initialise logging, load and validate the config
//! (`--check-config` prints it), apply the real-time settings ([`crate::realtime`]), install the
//! signal handlers, run, and map the outcome to the exit code: 0 done, 1 failed (a required
//! real-time setting refused included), 2 bad arguments or config.

use crate::Shutdown;
use crate::args::{CommonArgs, ConfigArgs};
use std::process::ExitCode;
use std::time::Duration;

/// Parses the command line; `--help` and `--version` print and exit 0, anything wrong prints
/// one line `NAME: reason` and exits 2. `NAME --print-completions SHELL` (bash, zsh, fish,
/// elvish, powershell) and `NAME --print-man` print the binary's shell completions and man page,
/// written from the same clap definition as its `--help` (`scripts/install-robot.sh` installs
/// them), and exit 0.
pub fn parse_args<T: clap::Parser>(name: &str) -> T {
    // Arguments that are not UTF-8 are left to clap, which reports them.
    let args: Vec<String> = std::env::args_os()
        .skip(1)
        .take(3)
        .map(|a| a.into_string().ok())
        .collect::<Option<_>>()
        .unwrap_or_default();
    match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["--print-man"] => std::process::exit(print_man::<T>(name)),
        ["--print-completions", shell] => std::process::exit(print_completions::<T>(name, shell)),
        _ => {}
    }
    match T::try_parse() {
        Ok(args) => args,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                e.exit();
            }
            eprintln!("{name}: {}", one_line(&e.to_string()));
            std::process::exit(2);
        }
    }
}

fn print_man<T: clap::CommandFactory>(name: &str) -> i32 {
    let mut out = std::io::stdout().lock();
    match clap_mangen::Man::new(T::command()).render(&mut out) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("{name}: writing the man page: {e}");
            1
        }
    }
}

fn print_completions<T: clap::CommandFactory>(name: &str, shell: &str) -> i32 {
    use clap::ValueEnum as _;
    let Ok(shell) = clap_complete::Shell::from_str(shell, true) else {
        eprintln!(
            "{name}: --print-completions: unknown shell {shell:?}: expected bash, zsh, fish, \
             elvish or powershell"
        );
        return i32::from(USAGE_ERROR);
    };
    clap_complete::generate(shell, &mut T::command(), name, &mut std::io::stdout());
    0
}

/// For command-line tools whose output is read by a pipe (`robotctl experiment ... | head`):
/// a reader that goes away ends the process as it ends any Unix tool, by SIGPIPE's default
/// action, where Rust's ignored SIGPIPE made the next `println!` panic. Not for the
/// supervisor or the robot processes, which must outlive a closed log pipe.
pub fn end_on_closed_pipe() {
    let always = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    // Fails only for a signal signal-hook does not know; SIGPIPE it does.
    let _ = signal_hook::flag::register_conditional_default(signal_hook::consts::SIGPIPE, always);
}

/// clap's error text without its usage block, on one line.
fn one_line(text: &str) -> String {
    let parts: Vec<&str> = text
        .lines()
        .take_while(|l| !l.starts_with("Usage:"))
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
        .collect();
    parts.join(" ").trim_start_matches("error: ").to_owned()
}

/// The exit code of a bad argument or config (clap's too). A restart cannot mend one, so the
/// supervisor and the generated systemd units do not restart a process that exits with it.
pub const USAGE_ERROR: u8 = 2;

/// Runs a process that has a config file: logging, the config (defaults without `--config`),
/// `--check-config`, the real-time settings, signal handlers, then `run(cfg, shutdown)`.
pub fn run_with_config<C, E>(
    name: &str,
    common: &CommonArgs,
    config: &ConfigArgs,
    validate: impl FnOnce(C) -> Result<C, E>,
    run: impl FnOnce(C, Shutdown) -> anyhow::Result<()>,
) -> ExitCode
where
    C: serde::de::DeserializeOwned + serde::Serialize + Default,
    E: std::fmt::Display,
{
    let _log = crate::logging::init(common.log_format);
    // Every line of this process names it: the processes of a supervisor share its stderr.
    let _named = tracing::info_span!("process", name).entered();
    let cfg = match crate::config::load_validated(config.config.as_deref(), validate) {
        Ok(cfg) => cfg,
        Err(e) => {
            crate::logging::fatal(name, &e.to_string());
            return ExitCode::from(USAGE_ERROR);
        }
    };
    if config.check_config {
        match toml::to_string(&cfg) {
            Ok(text) => print!("{text}"),
            Err(e) => eprintln!("{name}: cannot print the config: {e}"),
        }
        return ExitCode::SUCCESS;
    }
    if let Err(code) = apply_realtime(name) {
        return code;
    }
    match Shutdown::install()
        .map_err(anyhow::Error::from)
        .and_then(|shutdown| run(cfg, shutdown))
    {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            crate::logging::fatal(name, &format!("{e:#}"));
            ExitCode::FAILURE
        }
    }
}

/// Applies the real-time settings the supervisor or the systemd unit asked for in the
/// environment ([`crate::realtime`]). Call it from the main thread before the process's own
/// threads start (only the log writer is older, and keeps the normal class). On failure it prints `NAME: realtime: reason` and returns the exit code: 2 for a
/// malformed variable, 1 for a required setting that is not permitted.
pub fn apply_realtime(name: &str) -> Result<(), ExitCode> {
    let result = crate::realtime::Settings::from_env()
        .map_err(|e| (e, ExitCode::from(USAGE_ERROR)))
        .and_then(|s| crate::realtime::apply(&s).map_err(|e| (e, ExitCode::FAILURE)));
    result.map_err(|(e, code)| {
        crate::logging::fatal(name, &e.to_string());
        code
    })
}

/// Reopening delays of a device link: `initial`, doubling, capped at `max`; back to `initial`
/// after a connection that delivered data.
#[derive(Debug, Clone)]
pub struct Backoff {
    initial: Duration,
    max: Duration,
    next: Duration,
}

impl Backoff {
    pub fn new(initial: Duration, max: Duration) -> Backoff {
        Backoff {
            initial,
            max,
            next: initial,
        }
    }

    pub fn next_delay(&mut self) -> Duration {
        let d = self.next;
        self.next = (self.next * 2).min(self.max);
        d
    }

    pub fn reset(&mut self) {
        self.next = self.initial;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_to_the_cap_and_resets() {
        let ms = Duration::from_millis;
        let mut b = Backoff::new(ms(100), ms(1000));
        let got: Vec<_> = (0..6).map(|_| b.next_delay()).collect();
        assert_eq!(
            got,
            [ms(100), ms(200), ms(400), ms(800), ms(1000), ms(1000)]
        );
        b.reset();
        assert_eq!(b.next_delay(), ms(100));
    }

    #[test]
    fn usage_errors_fit_on_one_line() {
        let text = "error: unexpected argument '--x' found\n\n  tip: to pass '--x' as a value, use '-- --x'\n\nUsage: navigator [OPTIONS]\n\nFor more information, try '--help'.\n";
        assert_eq!(
            one_line(text),
            "unexpected argument '--x' found tip: to pass '--x' as a value, use '-- --x'"
        );
        // A bad value has no usage block, only the closing hint.
        let text = "error: invalid value 'a/b' for '--namespace <NAMESPACE>': invalid\n\nFor more information, try '--help'.\n";
        assert_eq!(
            one_line(text),
            "invalid value 'a/b' for '--namespace <NAMESPACE>': invalid"
        );
    }
}
