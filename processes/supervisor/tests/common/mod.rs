//! Helpers of the supervisor's integration tests: start a supervisor on a manifest in a fresh
//! namespace and run dir, observe heartbeats, ask the control service, read the log.
#![allow(dead_code)]

use ipc_types::{Heartbeat, SupervisedState, SupervisorRequest, SupervisorResponse};
use runtime::{Context, Namespace, Shutdown, Subscriber};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Generous: the machine is shared, nothing here asserts a maximum with it.
pub const WATCHDOG: Duration = Duration::from_secs(30);

pub fn unique_ns(tag: &str) -> String {
    format!("sv-{tag}-{}", std::process::id())
}

pub struct Sup {
    pub ns: String,
    pub dir: tempfile::TempDir,
    pub child: Child,
    pub log: PathBuf,
    pub ctx: Context,
    pub beats: Subscriber<Heartbeat>,
}

impl Sup {
    /// Writes `manifest` (fixtures are found next to the supervisor binary) and starts it.
    pub fn start(tag: &str, manifest: &str) -> Sup {
        Self::start_with(tag, manifest, &[], &[])
    }

    /// [`Sup::start`] under the command `wrapper` (e.g. `prlimit ...`, which then executes the
    /// supervisor), with `env` added to its environment.
    pub fn start_with(tag: &str, manifest: &str, wrapper: &[&str], env: &[(&str, &str)]) -> Sup {
        let ns = unique_ns(tag);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("manifest.toml");
        std::fs::write(&path, manifest).unwrap();
        let log = dir.path().join("supervisor.log");
        // The observer subscribes before the supervisor starts, so it sees the first beats.
        let ctx = Context::new(
            Namespace::new(&ns).unwrap(),
            "test-observer",
            None,
            Shutdown::manual(),
        )
        .unwrap();
        let beats = Subscriber::<Heartbeat>::new(&ctx).unwrap();
        let supervisor = env!("CARGO_BIN_EXE_supervisor");
        let mut cmd = match wrapper.split_first() {
            Some((program, args)) => {
                let mut c = Command::new(program);
                c.args(args).arg(supervisor);
                c
            }
            None => Command::new(supervisor),
        };
        let child = cmd
            .envs(env.iter().copied())
            .arg("--manifest")
            .arg(&path)
            .args(["--namespace", &ns, "--run-dir"])
            .arg(dir.path().join("run"))
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        Sup {
            ns,
            dir,
            child,
            log,
            ctx,
            beats,
        }
    }

    pub fn run_dir(&self) -> PathBuf {
        self.dir.path().join("run")
    }

    /// The supervisor's log so far; written to a file, it has no colour codes.
    pub fn log(&self) -> String {
        testkit::plain(std::fs::read_to_string(&self.log).unwrap_or_default())
    }

    /// Heartbeats received since the last call, as (name, pid, when).
    pub fn beats(&self) -> Vec<(String, u32, Instant)> {
        let mut out = Vec::new();
        while let Some(s) = self.beats.receive().unwrap() {
            out.push((s.payload().process_name(), s.payload().pid, Instant::now()));
        }
        out
    }

    /// Waits for a heartbeat of `name` whose pid is not `not_pid`; returns its pid and when.
    pub fn wait_beat(&self, name: &str, not_pid: u32) -> (u32, Instant) {
        let start = Instant::now();
        loop {
            for (n, pid, t) in self.beats() {
                if n == name && pid != not_pid {
                    return (pid, t);
                }
            }
            assert!(
                start.elapsed() < WATCHDOG,
                "no heartbeat of {name} (pid != {not_pid}); log:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    pub fn request(&self, req: SupervisorRequest) -> SupervisorResponse {
        request(&self.ctx, req)
    }

    pub fn status(&self) -> SupervisorResponse {
        self.request(SupervisorRequest::status())
    }

    pub fn entry(&self, name: &str) -> ipc_types::ProcessEntry {
        *self
            .status()
            .processes()
            .iter()
            .find(|e| e.name_text() == name)
            .unwrap()
    }

    /// Waits until `cond` holds on the status, or fails with the log.
    pub fn wait_status(
        &self,
        what: &str,
        cond: impl Fn(&SupervisorResponse) -> bool,
    ) -> SupervisorResponse {
        let start = Instant::now();
        loop {
            if let Some(r) = try_request(&self.ctx, SupervisorRequest::status())
                && cond(&r)
            {
                return r;
            }
            assert!(
                start.elapsed() < WATCHDOG,
                "timed out waiting for {what}; log:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn wait_state(&self, name: &str, state: SupervisedState) -> ipc_types::ProcessEntry {
        let r = self.wait_status(&format!("{name} {}", state.name()), |r| {
            r.processes()
                .iter()
                .any(|e| e.name_text() == name && e.state() == Some(state))
        });
        *r.processes()
            .iter()
            .find(|e| e.name_text() == name)
            .unwrap()
    }

    /// Waits for the supervisor to exit by itself; returns its exit code.
    pub fn wait_exit(&mut self) -> Option<i32> {
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s.code();
            }
            assert!(
                t0.elapsed() < WATCHDOG,
                "supervisor did not exit; log:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// SIGTERM to the supervisor; waits for its exit; returns its exit code and how long it took.
    pub fn terminate(&mut self) -> (Option<i32>, Duration) {
        self.signal_and_wait(nix::sys::signal::Signal::SIGTERM)
    }

    /// `sig` to the supervisor; waits for its end; returns its exit code (none if the signal
    /// killed it) and how long it took.
    pub fn signal_and_wait(&mut self, sig: nix::sys::signal::Signal) -> (Option<i32>, Duration) {
        let t0 = Instant::now();
        nix::sys::signal::kill(nix::unistd::Pid::from_raw(self.child.id() as i32), sig).unwrap();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return (s.code(), t0.elapsed());
            }
            assert!(
                t0.elapsed() < WATCHDOG,
                "supervisor did not stop; log:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for Sup {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = nix::sys::signal::kill(
                nix::unistd::Pid::from_raw(self.child.id() as i32),
                nix::sys::signal::Signal::SIGTERM,
            );
            let start = Instant::now();
            while self.child.try_wait().ok().flatten().is_none() && start.elapsed() < WATCHDOG {
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
}

/// One request to the control service; `None` while no supervisor answers yet.
pub fn try_request(ctx: &Context, req: SupervisorRequest) -> Option<SupervisorResponse> {
    let full = ctx.namespace().service(SupervisorRequest::SERVICE);
    let name: iceoryx2::prelude::ServiceName = full.as_str().try_into().unwrap();
    let q = SupervisorRequest::QOS;
    let service = ctx
        .node()
        .service_builder(&name)
        .request_response::<SupervisorRequest, SupervisorResponse>()
        .max_servers(q.max_servers)
        .max_clients(q.max_clients)
        .max_active_requests_per_client(q.max_active_requests_per_client)
        .max_response_buffer_size(q.max_response_buffer_size)
        .open()
        .ok()?;
    let client = service.client_builder().create().ok()?;
    let pending = client.send_copy(req).ok()?;
    if pending.number_of_server_connections() == 0 {
        return None;
    }
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(5) {
        if let Some(r) = pending.receive().ok()? {
            let r = *r.payload();
            r.validate().unwrap();
            return Some(r);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    None
}

pub fn request(ctx: &Context, req: SupervisorRequest) -> SupervisorResponse {
    let start = Instant::now();
    loop {
        if let Some(r) = try_request(ctx, req) {
            return r;
        }
        assert!(start.elapsed() < WATCHDOG, "the supervisor does not answer");
        std::thread::sleep(Duration::from_millis(20));
    }
}

pub fn kill(pid: u32, sig: nix::sys::signal::Signal) {
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), sig).unwrap();
}
