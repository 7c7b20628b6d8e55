//! Helpers of the drivers' end-to-end tests: robot-sim and the driver as child processes in a
//! namespace of their own, and a probe node in the test process. Shared by lidar-stream's and
//! motor-command's tests (motor-command includes this file by path).

#![allow(dead_code)]

use ipc_types::{Heartbeat, Topic};
use runtime::{Context, Namespace, Shutdown, Subscriber};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Every wait is bounded by this generous watchdog, never asserted as a maximum.
pub const WATCHDOG: Duration = Duration::from_secs(30);

pub use testkit::repo;

pub fn unique_namespace(tag: &str) -> Namespace {
    // "ls" for lidar-stream, "mc" for motor-command: the crate whose test this is.
    let krate: String = env!("CARGO_PKG_NAME")
        .split('-')
        .filter_map(|w| w.chars().next())
        .collect();
    testkit::unique_namespace(&krate, tag)
}

/// robot-sim, built by `cargo test --workspace` (or `cargo build -p robot-sim`) next to this
/// crate's binaries: `target/<profile>/robot-sim`.
pub fn robot_sim_bin() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    // target/<profile>/deps/<test>-<hash>
    let profile_dir = exe.parent().and_then(Path::parent).unwrap();
    let bin = profile_dir.join("robot-sim");
    assert!(
        bin.exists(),
        "{} is missing: build it first with `cargo build -p robot-sim` (or `cargo test --workspace`)",
        bin.display()
    );
    bin
}

/// A child process killed (SIGKILL) when dropped, with its private state folder.
pub struct Proc {
    pub child: Child,
    _state: Option<tempfile::TempDir>,
}

impl Proc {
    pub fn spawn(program: &Path, args: &[&str]) -> Proc {
        let state = tempfile::tempdir().unwrap();
        let mut p = Proc::spawn_with_state(program, args, state.path());
        p._state = Some(state);
        p
    }

    /// With the state folder `dir` (the caller's: a restarted process finds it again).
    pub fn spawn_with_state(program: &Path, args: &[&str], dir: &Path) -> Proc {
        let child = Command::new(program)
            .args(args)
            .env(runtime::state::ENV, dir)
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        Proc {
            child,
            _state: None,
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// Sends SIGTERM and waits (under the watchdog) for the exit code.
    pub fn terminate(&mut self) -> i32 {
        nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(self.pid()),
            nix::sys::signal::Signal::SIGTERM,
        )
        .unwrap();
        let start = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s.code().unwrap_or(-1);
            }
            assert!(
                start.elapsed() < WATCHDOG,
                "watchdog: process did not exit after SIGTERM"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    pub fn is_running(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// robot-sim in the paper room, with its device links in a temporary run folder.
pub struct SimRig {
    pub sim: Proc,
    pub run_dir: tempfile::TempDir,
}

impl SimRig {
    pub fn start(ns: &Namespace, extra: &[&str]) -> SimRig {
        let run_dir = tempfile::tempdir().unwrap();
        let world = repo().join("deploy/worlds/paper-room.toml");
        let mut args = vec![
            "--world",
            world.to_str().unwrap(),
            "--run-dir",
            run_dir.path().to_str().unwrap(),
            "--namespace",
            ns.as_str(),
            "--seed",
            "3",
        ];
        args.extend_from_slice(extra);
        let sim = Proc::spawn(&robot_sim_bin(), &args);
        let rig = SimRig { sim, run_dir };
        wait_for("robot-sim never created its device links", || {
            rig.link("lidar").exists() && rig.link("base").exists()
        });
        rig
    }

    pub fn link(&self, device: &str) -> PathBuf {
        self.run_dir.path().join(device)
    }
}

pub fn wait_for(what: &str, done: impl FnMut() -> bool) {
    testkit::wait_for(what, WATCHDOG, done)
}

pub fn probe(ns: &Namespace) -> Context {
    Context::new(ns.clone(), "test-probe", None, Shutdown::manual()).unwrap()
}

/// Waits for the next valid sample of `sub` (copied out of shared memory).
pub fn next<T: Topic + Copy>(sub: &Subscriber<T>, what: &str) -> T {
    let start = Instant::now();
    loop {
        if let Some(s) = sub.receive().unwrap() {
            return *s.payload();
        }
        assert!(start.elapsed() < WATCHDOG, "watchdog: no {what}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// The newest heartbeat of `process` (waits for one if none is buffered).
pub fn heartbeat_of(sub: &Subscriber<Heartbeat>, process: &str) -> Heartbeat {
    let start = Instant::now();
    let mut newest = None;
    loop {
        while let Some(s) = sub.receive().unwrap() {
            if s.payload().process_name() == process {
                newest = Some(*s.payload());
            }
        }
        if let Some(hb) = newest {
            return hb;
        }
        assert!(
            start.elapsed() < WATCHDOG,
            "watchdog: no heartbeat of {process}"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

pub fn counter(hb: &Heartbeat, name: &str) -> u64 {
    hb.counters().find(|(k, _)| k == name).map_or(0, |(_, v)| v)
}
