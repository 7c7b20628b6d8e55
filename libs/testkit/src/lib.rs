//! What the tests of the process crates share (a dev-dependency only, never in a binary):
//! unique iceoryx2 namespaces, watchdog waits, children killed on drop, the repository's deploy
//! files, and the command-line contract every pipeline binary keeps (DESIGN.md section 8).
//!
//! Waits are watchdogs, never timing assertions: a test that waits too long fails naming what
//! it waited for.
#![forbid(unsafe_code)]
// Test support: a failed expectation is a panic naming it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::{Header, Stage};
use runtime::{Context, Namespace, Shutdown};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::fmt::Debug;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

/// The repository's root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A file under `deploy/`, e.g. `deploy("config/navigator.toml")`.
pub fn deploy(path: &str) -> PathBuf {
    repo().join("deploy").join(path)
}

/// A namespace no other test (of this run or a concurrent one) uses: `t-PREFIX-TAG-PID-NANOS`.
pub fn unique_namespace(prefix: &str, tag: &str) -> Namespace {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let name = format!("t-{prefix}-{tag}-{}-{nanos}", std::process::id());
    Namespace::new(&name).unwrap()
}

/// The test's own node in `ns`, playing `stage` (the stamps it writes) or none; its shutdown is
/// manual, so no signal handler is installed.
pub fn fixture(ns: &Namespace, stage: Option<Stage>) -> Context {
    Context::new(ns.clone(), "fixture", stage, Shutdown::manual()).unwrap()
}

/// The `(stage, event)` of every trace stamp of `header`, in order, to compare with
/// `[(Stage::X as u8, TraceEvent::Y as u8), ...]`.
pub fn trace(header: &Header) -> Vec<(u8, u8)> {
    header.stamps().iter().map(|s| (s.stage, s.event)).collect()
}

/// Polls `done` every millisecond until it holds; panics naming `what` after `watchdog`.
pub fn wait_for(what: &str, watchdog: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(
            start.elapsed() < watchdog,
            "watchdog ({watchdog:?}): {what}"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// A child process that is killed (SIGKILL) and reaped when dropped, so a failing test leaves
/// nothing running.
#[derive(Debug)]
pub struct Proc(pub Child);

impl Proc {
    pub fn spawn(cmd: &mut Command) -> Proc {
        Proc(
            cmd.spawn()
                .unwrap_or_else(|e| panic!("spawning {cmd:?}: {e}")),
        )
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Writes an 8-bit binary PGM (`P5`), the format recorded camera triplets come in.
pub fn write_pgm(path: &Path, width: usize, height: usize, pixel: impl Fn(usize, usize) -> u8) {
    let mut bytes = format!("P5\n{width} {height}\n255\n").into_bytes();
    bytes.extend(
        (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| pixel(x, y)),
    );
    std::fs::write(path, bytes).unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
}

/// Runs `bin` with `args` to completion (without `RUST_LOG`, so only errors reach stderr).
pub fn run(bin: &str, args: &[&str]) -> Output {
    Command::new(bin)
        .args(args)
        .env_remove("RUST_LOG")
        .output()
        .unwrap()
}

/// `log`, checked to carry no terminal escape code (logs to a non-terminal are plain text).
pub fn plain(log: String) -> String {
    assert!(
        !log.contains('\x1b'),
        "a log written to a file carries ANSI codes: {:?}",
        log.lines().find(|l| l.contains('\x1b'))
    );
    log
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `bin --config deploy/config/FILE --check-config` succeeds and prints the effective config,
/// which parses again to the file's, and the file documents exactly the defaults; without
/// `--config` the defaults pass too.
pub fn check_config_accepts_the_deploy_file<C>(bin: &str, file: &str)
where
    C: DeserializeOwned + Serialize + PartialEq + Debug + Default,
{
    let path = deploy(&format!("config/{file}"));
    let path_str = path.to_str().unwrap();
    let o = run(bin, &["--config", path_str, "--check-config"]);
    assert!(o.status.success(), "{path_str}: {}", stderr(&o));
    let printed = String::from_utf8(o.stdout).unwrap();
    let reparsed: C = toml::from_str(&printed).unwrap();
    let from_file: C = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(reparsed, from_file, "{file}: printed vs file");
    assert_eq!(reparsed, C::default(), "{file} documents the defaults");
    assert!(run(bin, &["--check-config"]).status.success());
}

/// Each of `bad` makes `bin` exit 2 with one line on stderr starting `NAME: `; `--help`
/// succeeds.
pub fn bad_arguments_are_one_line(bin: &str, name: &str, bad: &[&[&str]]) {
    for args in bad {
        let o = run(bin, args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = stderr(&o);
        assert_eq!(e.lines().count(), 1, "{args:?}: {e}");
        assert!(e.starts_with(&format!("{name}: ")), "{args:?}: {e}");
    }
    assert!(run(bin, &["--help"]).status.success());
}

/// `bin --config F --check-config` with F holding `contents` exits 2 with one line on stderr
/// containing each of `names` (the file and the key, say).
pub fn bad_config_is_one_line(bin: &str, contents: &str, names: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, contents).unwrap();
    let o = run(bin, &["--config", bad.to_str().unwrap(), "--check-config"]);
    assert_eq!(o.status.code(), Some(2), "{contents}");
    let e = stderr(&o);
    assert_eq!(e.lines().count(), 1, "{contents}: {e}");
    for n in names {
        assert!(e.contains(n), "{contents}: {e} lacks {n}");
    }
}
