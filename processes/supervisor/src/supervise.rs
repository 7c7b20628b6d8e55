//! The supervision loop: start in dependency order, watch exits and heartbeats, restart by
//! policy, serve the control service, and stop everything in order on SIGTERM, SIGINT or
//! SIGHUP.
//!
//! One thread, one loop, woken every [`TICK`] and at once by SIGCHLD, SIGTERM, SIGINT and
//! SIGHUP (a signal interrupts the WaitSet wait). Children stop by themselves if the
//! supervisor dies ([`runtime::shutdown::SUPERVISOR_PID_ENV`]). Every event is logged with the
//! process name and the reason.

use crate::control::ControlServer;
use crate::manifest::{Manifest, Process, Ready, RestartPolicy};
use anyhow::{Context as _, Result};
use ipc_types::{
    Heartbeat, ProcessEntry, ProcessState, RequestKind, ResponseStatus, SupervisedState,
    SupervisorRequest, SupervisorResponse,
};
use nix::sys::signal::{Signal, killpg};
use nix::unistd::Pid;
use runtime::{Context, Health, Subscriber, wait_once};
use std::collections::VecDeque;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The loop period: the resolution of heartbeat deadlines, back-offs and control requests.
pub const TICK: Duration = Duration::from_millis(50);
/// A loop step this much later than the previous one means the supervisor itself stalled.
const STALL: Duration = Duration::from_millis(500);
/// A run at least this long after becoming ready resets the back-off to its initial value.
const STABLE_RUN: Duration = Duration::from_secs(1);

/// A running instance of a process.
#[derive(Debug)]
struct Instance {
    child: Child,
    pid: u32,
    started: Instant,
    ready_at: Option<Instant>,
    last_beat: Option<(Instant, Heartbeat)>,
    /// Why the supervisor killed it (hung), reported when it is reaped.
    killed_because: Option<String>,
    /// SIGTERM sent at, for a requested restart.
    term_sent: Option<Instant>,
}

impl Instance {
    fn signal(&self, sig: Signal) {
        // Each child leads its own process group: signal the group, so helpers it forked go too.
        if let Err(e) = killpg(Pid::from_raw(self.pid as i32), sig) {
            tracing::debug!(pid = self.pid, signal = ?sig, error = %e, "signal not delivered");
        }
    }
}

#[derive(Debug)]
struct Slot {
    spec: Process,
    binary: PathBuf,
    state: SupervisedState,
    instance: Option<Instance>,
    next_backoff: Duration,
    backoff_until: Option<Instant>,
    restarts: u32,
    /// Automatic restarts inside the restart-limit window.
    recent_restarts: VecDeque<Instant>,
    restart_requested: bool,
    reason: String,
}

#[derive(Debug)]
pub struct Supervisor {
    ctx: Context,
    slots: Vec<Slot>,
    stop_order: Vec<usize>,
    heartbeats: Subscriber<Heartbeat>,
    control: ControlServer,
    health: Health,
    started: Instant,
    run_dir: PathBuf,
    total_restarts: u64,
    hung_kills: u64,
    /// When the previous loop step ran, to notice the supervisor's own stalls.
    last_step: Option<Instant>,
    /// Set when a `stop_all_on_exit` process ended: the supervisor's exit code.
    exit_code: Option<u8>,
}

fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => match Signal::try_from(s) {
            Ok(sig) => format!("killed by {sig}"),
            Err(_) => format!("killed by signal {s}"),
        },
        _ => "ended".into(),
    }
}

fn ms(d: Duration) -> u64 {
    d.as_millis() as u64
}

impl Supervisor {
    /// Resolves every binary (so a missing one fails before anything starts) and opens the ports.
    pub fn new(
        ctx: Context,
        manifest: &Manifest,
        exe_dir: &std::path::Path,
        run_dir: PathBuf,
    ) -> Result<Self> {
        let mut slots = Vec::with_capacity(manifest.processes.len());
        for p in &manifest.processes {
            let binary = manifest.resolve_binary(p, exe_dir)?;
            slots.push(Slot {
                spec: p.clone(),
                binary,
                state: SupervisedState::Waiting,
                instance: None,
                next_backoff: p.backoff,
                backoff_until: None,
                restarts: 0,
                recent_restarts: VecDeque::new(),
                restart_requested: false,
                reason: String::new(),
            });
        }
        let heartbeats = Subscriber::<Heartbeat>::new(&ctx)?;
        let control = ControlServer::new(&ctx)?;
        let health = Health::new(&ctx)?;
        Ok(Supervisor {
            stop_order: manifest.stop_order(),
            ctx,
            slots,
            heartbeats,
            control,
            health,
            started: Instant::now(),
            run_dir,
            total_restarts: 0,
            hung_kills: 0,
            last_step: None,
            exit_code: None,
        })
    }

    /// Supervises until SIGTERM, SIGINT or SIGHUP (or the end of a `stop_all_on_exit` process),
    /// then stops every process in stop order. Returns the exit code: 0, or the ending
    /// process's code.
    pub fn run(mut self) -> Result<u8> {
        // SIGCHLD only needs to interrupt the wait, so an exit is handled at once, not next tick.
        let sigchld = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        signal_hook::flag::register(signal_hook::consts::SIGCHLD, sigchld)
            .context("installing the SIGCHLD handler")?;
        let waitset = self.ctx.waitset()?;
        let _tick = waitset
            .attach_interval(TICK)
            .map_err(|e| anyhow::anyhow!("attaching the tick to the WaitSet: {e:?}"))?;
        self.health.ready()?;
        tracing::info!(
            namespace = %self.ctx.namespace(),
            run_dir = %self.run_dir.display(),
            processes = self.slots.len(),
            "supervisor running"
        );
        while !self.ctx.shutdown().requested() {
            self.step(Instant::now());
            self.health.tick()?;
            wait_once(&waitset, TICK, |_| {})?;
        }
        tracing::info!("stop requested: stopping every process");
        let _ = self.health.stopping("stopping every process");
        self.stop_all();
        tracing::info!("supervisor stopped");
        Ok(self.exit_code.unwrap_or(0))
    }

    fn step(&mut self, now: Instant) {
        // A stalled supervisor (or machine) has read no heartbeats meanwhile: that gap is not
        // the processes' fault, so their heartbeat clocks move on by it rather than every
        // process being killed as hung at once.
        if let Some(prev) = self.last_step.replace(now) {
            let gap = now.duration_since(prev);
            if gap > STALL {
                tracing::warn!(
                    gap_ms = ms(gap),
                    "supervisor stalled: the gap does not count against heartbeats"
                );
                for inst in self.slots.iter_mut().filter_map(|s| s.instance.as_mut()) {
                    if let Some((t, _)) = &mut inst.last_beat {
                        *t += gap;
                    }
                    if let Some(t) = &mut inst.ready_at {
                        *t += gap;
                    }
                }
            }
        }
        self.reap(now);
        self.read_heartbeats(now);
        for i in 0..self.slots.len() {
            self.advance(i, now);
        }
        while let Some(request) = self.control.next_request() {
            let response = self.handle(request.payload(), now);
            request.respond(response);
        }
        self.update_health();
    }

    /// Reaps exited children and decides, by policy, whether and when they restart.
    fn reap(&mut self, now: Instant) {
        for i in 0..self.slots.len() {
            let slot = &mut self.slots[i];
            let Some(inst) = &mut slot.instance else {
                continue;
            };
            let status = match inst.child.try_wait() {
                Ok(Some(s)) => s,
                Ok(None) => continue,
                Err(e) => {
                    tracing::error!(process = %slot.spec.name, pid = inst.pid, error = %e, "waitpid failed");
                    continue;
                }
            };
            let Some(inst) = slot.instance.take() else {
                continue;
            };
            self.on_exit(i, inst, status, now);
        }
    }

    fn on_exit(&mut self, i: usize, inst: Instance, status: ExitStatus, now: Instant) {
        let failed = !status.success() || inst.killed_because.is_some();
        let what = match &inst.killed_because {
            Some(why) => format!("{why}; {}", describe(status)),
            None => describe(status),
        };
        let ran = now.duration_since(inst.started);
        if failed {
            // A killed process leaves its iceoryx2 node behind; clean it before the restart
            // reopens the services (the restarted process cleans too, this makes it certain).
            let cleaned = self.ctx.cleanup_dead_nodes();
            if cleaned > 0 {
                tracing::info!(process = %self.slots[i].spec.name, cleaned, "removed stale iceoryx2 resources of dead nodes");
            }
        }
        let slot = &mut self.slots[i];
        let name = slot.spec.name.clone();
        if slot.restart_requested {
            slot.restart_requested = false;
            tracing::info!(process = %name, pid = inst.pid, reason = %what, "stopped for the requested restart");
            slot.reason = "restarted on request".into();
            self.spawn(i, now);
            return;
        }
        let usage_error = inst.killed_because.is_none()
            && status.code() == Some(i32::from(runtime::process::USAGE_ERROR));
        let restart = !usage_error
            && match slot.spec.restart {
                RestartPolicy::Always => true,
                RestartPolicy::OnFailure => failed,
                RestartPolicy::Never => false,
            };
        if !restart {
            slot.state = if failed {
                SupervisedState::Failed
            } else {
                SupervisedState::Exited
            };
            slot.reason = if usage_error {
                format!(
                    "{what}; not restarted: a bad argument or config, which a restart does not mend"
                )
            } else {
                format!(
                    "{what}; not restarted (restart = \"{}\")",
                    slot.spec.restart.name()
                )
            };
            if failed {
                tracing::error!(process = %name, pid = inst.pid, reason = %slot.reason, "process failed");
            } else {
                tracing::info!(process = %name, pid = inst.pid, reason = %slot.reason, "process exited");
            }
            if slot.spec.stop_all_on_exit {
                let code = status.code().map_or(1, |c| c.clamp(0, 255) as u8);
                tracing::info!(process = %name, exit_code = code, "stop_all_on_exit: stopping every process");
                self.exit_code = Some(code);
                self.ctx.shutdown().request();
            }
            return;
        }
        let limit = slot.spec.restart_limit;
        let window = Duration::from_secs(limit.window_s);
        while slot
            .recent_restarts
            .front()
            .is_some_and(|t| now.duration_since(*t) > window)
        {
            slot.recent_restarts.pop_front();
        }
        if slot.recent_restarts.len() >= limit.count as usize {
            slot.state = SupervisedState::Failed;
            slot.reason = format!(
                "{what}; restart limit reached ({} restarts in {} s): not restarting",
                limit.count, limit.window_s
            );
            tracing::error!(process = %name, pid = inst.pid, reason = %slot.reason, "restart limit reached");
            return;
        }
        slot.recent_restarts.push_back(now);
        let stable = inst
            .ready_at
            .is_some_and(|r| now.duration_since(r) >= STABLE_RUN);
        // A crash after a stable run restarts at once: the control loop resumes within a
        // cycle. Only repeated crashes back off (backoff_ms, doubling to backoff_max_ms).
        let delay = if stable {
            slot.next_backoff = slot.spec.backoff;
            Duration::ZERO
        } else {
            let d = slot.next_backoff;
            slot.next_backoff = (slot.next_backoff * 2).min(slot.spec.backoff_max);
            d
        };
        slot.backoff_until = Some(now + delay);
        slot.state = SupervisedState::Backoff;
        slot.reason = format!(
            "{what} after {} ms; restarting in {} ms",
            ms(ran),
            ms(delay)
        );
        tracing::warn!(process = %name, pid = inst.pid, reason = %slot.reason, "process ended");
    }

    fn read_heartbeats(&mut self, now: Instant) {
        loop {
            let sample = match self.heartbeats.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(error = %e, "reading heartbeats");
                    break;
                }
            };
            let hb = *sample.payload();
            let name = hb.process_name();
            // By name, and by pid: beats of a previous instance still buffered are not this one's.
            if let Some(inst) = self
                .slots
                .iter_mut()
                .find(|s| s.spec.name == name)
                .and_then(|s| s.instance.as_mut())
                .filter(|inst| inst.pid == hb.pid)
            {
                inst.last_beat = Some((now, hb));
            }
        }
    }

    /// Moves one slot along: start when its dependencies run, detect readiness and hangs,
    /// escalate a requested stop, restart after the back-off.
    fn advance(&mut self, i: usize, now: Instant) {
        match self.slots[i].state {
            SupervisedState::Waiting => {
                // As systemd's Wants= in the generated units: a dependency that ended for good
                // (failed, or exited without a restart) does not hold its dependents back; they
                // start and wait (degraded) for its samples, like any consumer with a deadline.
                let pending: Vec<&str> = self.slots[i]
                    .spec
                    .after
                    .iter()
                    .filter(|d| {
                        !self.slots.iter().any(|s| {
                            &s.spec.name == *d
                                && matches!(
                                    s.state,
                                    SupervisedState::Running
                                        | SupervisedState::Exited
                                        | SupervisedState::Failed
                                )
                        })
                    })
                    .map(String::as_str)
                    .collect();
                if pending.is_empty() {
                    self.slots[i].reason.clear();
                    self.spawn(i, now);
                } else {
                    self.slots[i].reason = format!("waiting for {}", pending.join(", "));
                }
            }
            SupervisedState::Backoff => {
                if self.slots[i].backoff_until.is_none_or(|t| now >= t) {
                    self.spawn(i, now);
                }
            }
            SupervisedState::Starting => {
                let slot = &mut self.slots[i];
                let Some(inst) = &mut slot.instance else {
                    return;
                };
                let ready = match &slot.spec.ready {
                    Ready::Started => true,
                    Ready::Heartbeat => inst.last_beat.is_some(),
                    Ready::Path(p) => p.exists(),
                };
                if ready {
                    inst.ready_at = Some(now);
                    slot.state = SupervisedState::Running;
                    // Why the last instance ended no longer holds (the log keeps it; the
                    // restart count shows there was one).
                    slot.reason.clear();
                    tracing::info!(process = %slot.spec.name, pid = inst.pid,
                        after_ms = ms(now.duration_since(inst.started)), "ready");
                } else if slot.spec.ready != Ready::Started
                    && inst.killed_because.is_none()
                    && let Some(t) = slot.spec.start_timeout
                    && now.duration_since(inst.started) > t
                {
                    let why = match &slot.spec.ready {
                        Ready::Path(p) => {
                            format!("hung: {} not there within {} ms", p.display(), ms(t))
                        }
                        _ => format!("hung: no first heartbeat within {} ms", ms(t)),
                    };
                    tracing::warn!(process = %slot.spec.name, pid = inst.pid, reason = %why, "killing (SIGKILL)");
                    inst.signal(Signal::SIGKILL);
                    inst.killed_because = Some(why);
                    self.hung_kills += 1;
                }
            }
            SupervisedState::Running => {
                let slot = &mut self.slots[i];
                let Some(inst) = &mut slot.instance else {
                    return;
                };
                if let Some(deadline) = slot.spec.heartbeat_deadline
                    && inst.killed_because.is_none()
                {
                    let last = inst
                        .last_beat
                        .as_ref()
                        .map(|(t, _)| *t)
                        .or(inst.ready_at)
                        .unwrap_or(inst.started);
                    let age = now.duration_since(last);
                    if age > deadline {
                        let why = format!(
                            "hung: no heartbeat for {} ms (deadline {} ms)",
                            ms(age),
                            ms(deadline)
                        );
                        tracing::warn!(process = %slot.spec.name, pid = inst.pid, reason = %why, "killing (SIGKILL)");
                        inst.signal(Signal::SIGKILL);
                        inst.killed_because = Some(why);
                        self.hung_kills += 1;
                    }
                }
            }
            SupervisedState::Stopping => {
                let slot = &mut self.slots[i];
                if let Some(inst) = &mut slot.instance
                    && inst.killed_because.is_none()
                    && inst
                        .term_sent
                        .is_some_and(|t| now.duration_since(t) > slot.spec.stop_timeout)
                {
                    let why = format!(
                        "did not stop within {} ms after SIGTERM",
                        ms(slot.spec.stop_timeout)
                    );
                    tracing::warn!(process = %slot.spec.name, pid = inst.pid, reason = %why, "killing (SIGKILL)");
                    inst.signal(Signal::SIGKILL);
                    inst.killed_because = Some(why);
                }
            }
            SupervisedState::Exited | SupervisedState::Failed => {}
        }
    }

    fn spawn(&mut self, i: usize, now: Instant) {
        let ns = self.ctx.namespace().to_string();
        let slot = &mut self.slots[i];
        let first = slot.restarts == 0 && slot.state == SupervisedState::Waiting;
        let mut cmd = Command::new(&slot.binary);
        cmd.args(&slot.spec.args)
            .env(runtime::Namespace::ENV, &ns)
            // The child stops when the supervisor dies (runtime::shutdown). The kernel ties
            // that to the thread that started the child: this loop, the main thread.
            .env(
                runtime::shutdown::SUPERVISOR_PID_ENV,
                std::process::id().to_string(),
            )
            // The supervisor's own systemd notification belongs to it, not to its children.
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .env_remove("WATCHDOG_PID")
            .envs(&slot.spec.env);
        // The child applies its real-time settings itself (runtime::realtime); only the
        // manifest's, never ones the supervisor happened to inherit.
        for var in runtime::realtime::ENV_VARS {
            cmd.env_remove(var);
        }
        cmd.envs(slot.spec.realtime.to_env())
            .stdin(Stdio::null())
            // Own process group: a terminal's Ctrl-C reaches only the supervisor, which then
            // stops the children in order (the base first) instead of all at once.
            .process_group(0);
        match cmd.spawn() {
            Ok(child) => {
                let pid = child.id();
                if !first {
                    slot.restarts += 1;
                    self.total_restarts += 1;
                }
                tracing::info!(process = %slot.spec.name, pid, binary = %slot.binary.display(),
                    restarts = slot.restarts, "started");
                slot.instance = Some(Instance {
                    child,
                    pid,
                    started: now,
                    ready_at: None,
                    last_beat: None,
                    killed_because: None,
                    term_sent: None,
                });
                slot.state = SupervisedState::Starting;
                slot.backoff_until = None;
            }
            Err(e) => {
                slot.state = SupervisedState::Failed;
                slot.reason = format!("cannot start {}: {e}", slot.binary.display());
                tracing::error!(process = %slot.spec.name, reason = %slot.reason, "start failed");
            }
        }
    }

    fn handle(&mut self, request: &SupervisorRequest, now: Instant) -> SupervisorResponse {
        match request.kind() {
            Some(RequestKind::Status) => self.status(now),
            Some(RequestKind::Restart) => {
                let name = request.name_text();
                let Some(i) = self.slots.iter().position(|s| s.spec.name == name) else {
                    let known: Vec<_> = self.slots.iter().map(|s| s.spec.name.as_str()).collect();
                    return crate::control::error_response(&format!(
                        "unknown process {name:?}; the processes are: {}",
                        known.join(", ")
                    ));
                };
                tracing::info!(process = %name, reason = "requested by robotctl", "restart");
                let slot = &mut self.slots[i];
                slot.recent_restarts.clear();
                slot.next_backoff = slot.spec.backoff;
                match &mut slot.instance {
                    Some(inst) if slot.state != SupervisedState::Stopping => {
                        inst.signal(Signal::SIGTERM);
                        inst.term_sent = Some(now);
                        slot.state = SupervisedState::Stopping;
                        slot.restart_requested = true;
                    }
                    Some(_) => slot.restart_requested = true,
                    None => {
                        // The reason it stopped (failed, given up) no longer holds.
                        slot.reason = "restarted on request".into();
                        self.spawn(i, now);
                    }
                }
                let mut r = self.status(now);
                r.set_message(&format!("restarting {name}"));
                r
            }
            None => crate::control::error_response("unknown request"),
        }
    }

    fn status(&self, now: Instant) -> SupervisorResponse {
        let mut r = SupervisorResponse {
            status: ResponseStatus::Ok as u8,
            supervisor_pid: std::process::id(),
            supervisor_uptime_ms: ms(now.duration_since(self.started)),
            count: self.slots.len().min(ipc_types::MAX_PROCESSES) as u32,
            ..SupervisorResponse::default()
        };
        for (e, slot) in r.process.iter_mut().zip(&self.slots) {
            *e = ProcessEntry::default();
            e.set_name(&slot.spec.name);
            e.state = slot.state as u8;
            e.restarts = slot.restarts;
            e.set_reason(&slot.reason);
            if let Some(inst) = &slot.instance {
                e.pid = inst.pid;
                e.uptime_ms = ms(now.duration_since(inst.started));
                if let Some((t, hb)) = &inst.last_beat {
                    e.heartbeat_age_ms = ms(now.duration_since(*t));
                    e.heartbeat_state = hb.state;
                    e.counters_len = hb.counters_len.min(ipc_types::MAX_COUNTERS as u32);
                    e.counter = hb.counter;
                    e.counters_total = hb.counters().map(|(_, v)| v).sum();
                }
            }
        }
        r
    }

    fn update_health(&mut self) {
        self.health.set_counter("restarts", self.total_restarts);
        self.health.set_counter("hung_kills", self.hung_kills);
        let failed: Vec<&str> = self
            .slots
            .iter()
            .filter(|s| s.state == SupervisedState::Failed)
            .map(|s| s.spec.name.as_str())
            .collect();
        if failed.is_empty() {
            self.health.set_state(ProcessState::Running, "");
        } else {
            self.health.set_state(
                ProcessState::Degraded,
                &format!("failed: {}", failed.join(", ")),
            );
        }
    }

    /// Stops every process in stop order, one at a time: SIGTERM, then SIGKILL after its
    /// `stop_timeout`.
    fn stop_all(&mut self) {
        for &i in &self.stop_order.clone() {
            let slot = &mut self.slots[i];
            let Some(mut inst) = slot.instance.take() else {
                continue;
            };
            let name = &slot.spec.name;
            let t0 = Instant::now();
            tracing::info!(process = %name, pid = inst.pid, reason = "supervisor stopping", "stopping (SIGTERM)");
            inst.signal(Signal::SIGTERM);
            let mut killed = false;
            let status = loop {
                match inst.child.try_wait() {
                    Ok(Some(s)) => break Some(s),
                    Ok(None) => {}
                    Err(e) => {
                        tracing::error!(process = %name, error = %e, "waitpid failed");
                        break None;
                    }
                }
                if !killed && t0.elapsed() > slot.spec.stop_timeout {
                    tracing::warn!(process = %name, pid = inst.pid,
                        reason = %format!("did not stop within {} ms after SIGTERM", ms(slot.spec.stop_timeout)),
                        "killing (SIGKILL)");
                    inst.signal(Signal::SIGKILL);
                    killed = true;
                }
                std::thread::sleep(Duration::from_millis(5));
            };
            slot.state = SupervisedState::Exited;
            if let Some(s) = status {
                tracing::info!(process = %name, pid = inst.pid, reason = %describe(s),
                    after_ms = ms(t0.elapsed()), "stopped");
            }
        }
        let cleaned = self.ctx.cleanup_dead_nodes();
        if cleaned > 0 {
            tracing::info!(cleaned, "removed stale iceoryx2 resources of dead nodes");
        }
    }
}
