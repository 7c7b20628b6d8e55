//! The harness of the end-to-end tests: the real supervisor on `deploy/sim.toml` in a fresh
//! namespace, run dir and state dir, an observer on `sim/ground_truth`, `door/estimate` and
//! `health` that records everything it sees, and a guard that stops every process it started,
//! whatever happens to the test.
#![allow(dead_code)]

use geometry::Pose2;
use ipc_types::{DoorEstimate, GroundTruth, Heartbeat, Stage, TraceEvent};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use runtime::{Context, Namespace, Shutdown, Subscriber};
use std::collections::BTreeMap;
use std::fs::OpenOptions;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The whole run may take this long (the mission alone takes about 45 s of real time). It is a
/// watchdog, not an assertion of a maximum: the machine is shared.
pub const WATCHDOG: Duration = Duration::from_secs(150);

/// The processes of `deploy/sim.toml`, in start order.
pub const PIPELINE: [&str; 8] = [
    "robot-sim",
    "camera-capture",
    "door-vision",
    "lidar-stream",
    "motor-command",
    "scan-correction",
    "door-relocation",
    "navigator",
];

/// The pipeline is heavy (seven processes and a simulator in real time on two cores): its tests
/// run one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

pub fn serial() -> MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// `target/debug` (or wherever this test executable lives): `target/debug/deps/<test>`'s
/// grandparent. Fails with the name of the first missing binary.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("locating the test executable");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("the test executable has no grandparent folder")
        .to_owned();
    for name in PIPELINE.iter().chain(&["supervisor"]) {
        let path = dir.join(name);
        assert!(
            path.is_file(),
            "missing binary `{name}` ({}): build the workspace binaries first \
             (`cargo build --workspace --bins`; `cargo test --workspace` does it)",
            path.display()
        );
    }
    dir
}

/// `t-e2e-<tag>-<pid>-<nanos>`: unique per test and per run, at most 48 characters.
pub fn unique_ns(tag: &str) -> String {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!("t-e2e-{tag}-{}-{nanos}", std::process::id())
}

pub fn deploy_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy")
}

/// Whether `pid` still exists (a zombie counts as existing).
pub fn alive(pid: u32) -> bool {
    kill(Pid::from_raw(pid as i32), None).is_ok()
}

pub fn signal(pid: u32, sig: Signal) {
    kill(Pid::from_raw(pid as i32), sig)
        .unwrap_or_else(|e| panic!("sending {sig} to pid {pid}: {e}"));
}

pub use stages::poses::pose2;

pub fn counter(hb: &Heartbeat, name: &str) -> Option<u64> {
    hb.counters().find(|(n, _)| n == name).map(|(_, v)| v)
}

/// When door-relocation published an estimate (its `published` trace stamp).
pub fn published_ns(e: &DoorEstimate) -> u64 {
    e.header
        .find(Stage::DoorRelocation, TraceEvent::Published)
        .unwrap_or(e.header.stamp_ns)
}

/// Ports are declared before the node: they drop first.
struct Observer {
    truth: Subscriber<GroundTruth>,
    estimates: Subscriber<DoorEstimate>,
    beats: Subscriber<Heartbeat>,
    ctx: Context,
}

/// A supervisor running `deploy/sim.toml`, and everything observed of its run.
pub struct Pipeline {
    pub ns: String,
    pub child: Child,
    pub bin_dir: PathBuf,
    pub log: PathBuf,
    pub started: Instant,
    obs: Option<Observer>,
    pub truths: Vec<(Instant, GroundTruth)>,
    pub estimates: Vec<(Instant, DoorEstimate)>,
    pub beats: Vec<(Instant, Heartbeat)>,
    /// Every pid seen in a heartbeat, with its process name.
    pub pids: BTreeMap<u32, String>,
    pub collision: bool,
    pub passed_door: Option<Instant>,
    // Removed last, after the processes are gone.
    pub run_dir: tempfile::TempDir,
    pub state_dir: tempfile::TempDir,
    _work: tempfile::TempDir,
}

impl Pipeline {
    /// Starts `supervisor --manifest deploy/sim.toml` (debug binaries) in a fresh namespace with
    /// its own run dir and `ROBOT_STATE_DIR`. The observer subscribes first, so it sees the first
    /// heartbeats.
    pub fn start(tag: &str) -> Pipeline {
        Self::start_with(tag, &deploy_dir().join("sim.toml"), false)
    }

    /// [`Self::start`] with another manifest.
    pub fn start_manifest(tag: &str, manifest: &Path) -> Pipeline {
        Self::start_with(tag, manifest, false)
    }

    /// [`Self::start`], every process tapping what it steps on and publishes into
    /// [`Self::tap_dir`] (`runtime::tap`).
    pub fn start_tapped(tag: &str) -> Pipeline {
        Self::start_with(tag, &deploy_dir().join("sim.toml"), true)
    }

    /// The folder of the taps: `tap/` in the run folder.
    pub fn tap_dir(&self) -> PathBuf {
        self.run_dir.path().join("tap")
    }

    fn start_with(tag: &str, manifest: &Path, tapped: bool) -> Pipeline {
        let bin_dir = bin_dir();
        let ns = unique_ns(tag);
        let run_dir = tempfile::tempdir().expect("run dir");
        let state_dir = tempfile::tempdir().expect("state dir");
        let work = tempfile::tempdir().expect("work dir");
        let ctx = Context::new(
            Namespace::new(&ns).expect("namespace"),
            "e2e-observer",
            None,
            Shutdown::manual(),
        )
        .expect("observer node");
        let obs = Observer {
            truth: Subscriber::new(&ctx).expect("ground truth subscriber"),
            estimates: Subscriber::new(&ctx).expect("door estimate subscriber"),
            beats: Subscriber::new(&ctx).expect("health subscriber"),
            ctx,
        };
        let log = work.path().join("supervisor.log");
        let out = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .expect("log file");
        let err = out.try_clone().expect("log file");
        let mut command = Command::new(bin_dir.join("supervisor"));
        if tapped {
            command.env(runtime::tap::TAP_DIR_ENV, run_dir.path().join("tap"));
        } else {
            command.env_remove(runtime::tap::TAP_DIR_ENV);
        }
        let child = command
            .arg("--manifest")
            .arg(manifest)
            .args(["--namespace", &ns, "--run-dir"])
            .arg(run_dir.path())
            .env("ROBOT_STATE_DIR", state_dir.path())
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .env_remove("ROBOT_NAMESPACE")
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .expect("starting the supervisor");
        println!(
            "e2e: namespace {ns}, supervisor pid {}, binaries in {}",
            child.id(),
            bin_dir.display()
        );
        Pipeline {
            ns,
            child,
            bin_dir,
            log,
            started: Instant::now(),
            obs: Some(obs),
            truths: Vec::new(),
            estimates: Vec::new(),
            beats: Vec::new(),
            pids: BTreeMap::new(),
            collision: false,
            passed_door: None,
            run_dir,
            state_dir,
            _work: work,
        }
    }

    /// The supervisor's log (its children's included); written to a file, it has no colour
    /// codes.
    pub fn log_text(&self) -> String {
        testkit::plain(std::fs::read_to_string(&self.log).unwrap_or_default())
    }

    pub fn log_tail(&self, lines: usize) -> String {
        let text = self.log_text();
        let all: Vec<&str> = text.lines().collect();
        all[all.len().saturating_sub(lines)..].join("\n")
    }

    /// Reads everything the observer has received since the last call.
    pub fn poll(&mut self) {
        let Some(obs) = &self.obs else { return };
        let now = Instant::now();
        while let Some(s) = obs.beats.receive().expect("receiving health") {
            let hb = *s.payload();
            self.pids.entry(hb.pid).or_insert_with(|| hb.process_name());
            self.beats.push((now, hb));
        }
        while let Some(s) = obs.estimates.receive().expect("receiving door/estimate") {
            self.estimates.push((now, *s.payload()));
        }
        while let Some(s) = obs.truth.receive().expect("receiving sim/ground_truth") {
            let g = *s.payload();
            if g.flags & GroundTruth::COLLISION != 0 {
                self.collision = true;
            }
            if g.flags & GroundTruth::PASSED_DOOR != 0 && self.passed_door.is_none() {
                self.passed_door = Some(now);
            }
            self.truths.push((now, g));
        }
    }

    /// Drops the observer's ports and node.
    pub fn drop_observer(&mut self) {
        self.obs = None;
    }

    /// Polls until `cond` gives a value. Fails (with the log) after `limit`, when the whole run
    /// exceeds [`WATCHDOG`], on a collision, or when the supervisor exits.
    pub fn wait_for<T>(
        &mut self,
        what: &str,
        limit: Duration,
        mut cond: impl FnMut(&mut Pipeline) -> Option<T>,
    ) -> T {
        let start = Instant::now();
        loop {
            self.poll();
            if let Some(v) = cond(self) {
                return v;
            }
            self.check_alive(what);
            assert!(
                start.elapsed() < limit && self.started.elapsed() < WATCHDOG,
                "timed out ({:.1} s, run {:.1} s) waiting for {what}; log tail:\n{}",
                start.elapsed().as_secs_f64(),
                self.started.elapsed().as_secs_f64(),
                self.log_tail(80)
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Like [`Self::wait_for`] but gives up quietly after `limit`: `false` then.
    pub fn wait_soft(&mut self, limit: Duration, mut cond: impl FnMut(&Pipeline) -> bool) -> bool {
        let start = Instant::now();
        while start.elapsed() < limit {
            self.poll();
            if cond(self) {
                return true;
            }
            self.check_alive("the run to go on");
            std::thread::sleep(Duration::from_millis(2));
        }
        false
    }

    /// Polls for `d`.
    pub fn idle(&mut self, d: Duration) {
        let _ = self.wait_soft(d, |_| false);
    }

    fn check_alive(&mut self, what: &str) {
        assert!(
            !self.collision,
            "the robot collided (while waiting for {what}); log tail:\n{}",
            self.log_tail(80)
        );
        if let Some(status) = self.child.try_wait().expect("waitpid on the supervisor") {
            panic!(
                "the supervisor exited ({status}) while waiting for {what}; log tail:\n{}",
                self.log_tail(80)
            );
        }
    }

    /// The newest heartbeat of `name`.
    pub fn last_beat(&self, name: &str) -> Option<&(Instant, Heartbeat)> {
        self.beats
            .iter()
            .rev()
            .find(|(_, hb)| hb.process_name() == name)
    }

    pub fn pid_of(&self, name: &str) -> Option<u32> {
        self.last_beat(name).map(|(_, hb)| hb.pid)
    }

    pub fn last_truth(&self) -> Option<&GroundTruth> {
        self.truths.last().map(|(_, g)| g)
    }

    /// The robot drives forward (ground truth v > 0.1 m/s).
    pub fn moving(&self) -> bool {
        self.last_truth().is_some_and(|g| g.v_mps > 0.1)
    }

    /// The ground truth closest in time (`header.stamp_ns`, both `CLOCK_MONOTONIC`) to `stamp_ns`.
    pub fn truth_at(&self, stamp_ns: u64) -> Option<&GroundTruth> {
        self.truths
            .iter()
            .map(|(_, g)| g)
            .min_by_key(|g| g.header.stamp_ns.abs_diff(stamp_ns))
    }

    /// An estimate's door in the world: `robot_in_world (+) door_in_robot`, with the robot pose
    /// of the ground truth closest to the estimate's stamp.
    pub fn door_in_world(&self, e: &DoorEstimate) -> Option<Pose2> {
        let g = self.truth_at(e.header.stamp_ns)?;
        Some(pose2(&g.robot_in_world).compose(&pose2(&e.door_in_robot)))
    }

    /// Fails unless `pid` runs our binary `name` (never signal a recycled pid).
    pub fn assert_ours(&self, pid: u32, name: &str) {
        let exe = std::fs::read_link(format!("/proc/{pid}/exe")).ok();
        let ours = self.bin_dir.join(name).display().to_string();
        // A binary rebuilt during the run shows as "PATH (deleted)".
        let is_ours = exe
            .as_ref()
            .is_some_and(|e| e.display().to_string().trim_end_matches(" (deleted)") == ours);
        assert!(
            is_ours,
            "pid {pid} is not {name} of this run (its executable: {exe:?})"
        );
    }

    /// SIGTERM to the supervisor, SIGKILL after `grace`; then SIGKILL to any process of the run
    /// still alive (identified by pid and by its executable being one of ours).
    pub fn stop(&mut self, grace: Duration) {
        self.obs = None;
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = kill(Pid::from_raw(self.child.id() as i32), Signal::SIGTERM);
            let t0 = Instant::now();
            while self.child.try_wait().ok().flatten().is_none() && t0.elapsed() < grace {
                std::thread::sleep(Duration::from_millis(10));
            }
            if self.child.try_wait().ok().flatten().is_none() {
                let _ = self.child.kill();
                let _ = self.child.wait();
            }
        }
        for (&pid, name) in &self.pids {
            let exe = std::fs::read_link(format!("/proc/{pid}/exe")).ok();
            if alive(pid) && exe.is_some_and(|e| e.starts_with(&self.bin_dir)) {
                eprintln!("e2e: killing leftover {name} (pid {pid})");
                let _ = kill(Pid::from_raw(pid as i32), Signal::SIGKILL);
            }
        }
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(10));
        // The log goes with the temporary folder, unless the test failed or it is asked for.
        let keep = std::env::var_os("E2E_LOG_DIR")
            .map(PathBuf::from)
            .or_else(|| std::thread::panicking().then(std::env::temp_dir));
        if let Some(dir) = keep {
            let to = dir.join(format!("{}.log", self.ns));
            match std::fs::create_dir_all(&dir).and_then(|()| std::fs::copy(&self.log, &to)) {
                Ok(_) => eprintln!("e2e: the run's log is kept in {}", to.display()),
                Err(e) => eprintln!("e2e: cannot keep the log in {}: {e}", to.display()),
            }
        }
    }
}
