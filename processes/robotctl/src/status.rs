//! `robotctl status` and `robotctl restart NAME`: requests to the supervisor's control service
//! `{ns}/supervisor/control` (see [`ipc_types::SupervisorRequest`]), with a timeout; `restart`
//! is a clear error when no supervisor runs in the namespace.
//!
//! Without a supervisor (under systemd, or processes started by hand) `status` shows the
//! processes of the namespace as their heartbeats and iceoryx2's node records give them: each
//! live node (its process name and pid) with the state, reason and age of the last heartbeat
//! heard within `--window`; a node that sent none is `silent` (hung, or stopped by a signal).

use anyhow::{Result, anyhow, bail};
use ipc_types::{
    Heartbeat, ProcessEntry, ProcessState, SupervisedState, SupervisorRequest, SupervisorResponse,
    Topic as _,
};
use runtime::{Context, Ipc};
use serde_json::{Value, json};
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// One JSON object: the supervisor and every process it supervises.
    #[arg(long)]
    pub json: bool,
    /// Give up when the supervisor does not answer within this many seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = 2.0, value_parser = crate::seconds)]
    pub timeout: f64,
    /// Without a supervisor: listen to the heartbeats (10 Hz) this long.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.5, value_parser = crate::seconds)]
    pub window: f64,
}

#[derive(Debug, clap::Args)]
pub struct RestartArgs {
    /// The process to restart, as `robotctl status` names it.
    pub name: String,
    /// Give up when the new instance is not running within this many seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = 10.0, value_parser = crate::seconds)]
    pub timeout: f64,
}

/// The namespace's control service.
fn control_service(ctx: &Context) -> Result<iceoryx2::prelude::ServiceName> {
    let full = ctx.namespace().service(SupervisorRequest::SERVICE);
    full.as_str()
        .try_into()
        .map_err(|e| anyhow!("service name {full}: {e:?}"))
}

/// Whether a supervisor serves the namespace's control service.
fn supervisor_runs(ctx: &Context) -> Result<bool> {
    use iceoryx2::prelude::MessagingPattern;
    use iceoryx2::service::Service as _;
    let name = control_service(ctx)?;
    Ipc::does_exist(
        &name,
        ctx.node().config(),
        MessagingPattern::RequestResponse,
    )
    .map_err(|e| anyhow!("looking up {name}: {e:?}"))
}

/// Sends one request and waits for the answer.
pub fn request(
    ctx: &Context,
    req: SupervisorRequest,
    timeout: Duration,
) -> Result<SupervisorResponse> {
    let full = ctx.namespace().service(SupervisorRequest::SERVICE);
    let no_supervisor = || {
        anyhow!(
            "no supervisor runs in namespace {} (service {full} has no server); start one with `supervisor --manifest FILE --namespace {}`",
            ctx.namespace(),
            ctx.namespace()
        )
    };
    if !supervisor_runs(ctx)? {
        return Err(no_supervisor());
    }
    let name = control_service(ctx)?;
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
        .map_err(|e| anyhow!("opening {full}: {e:?}"))?;
    let client = service
        .client_builder()
        .create()
        .map_err(|e| anyhow!("creating a client of {full}: {e:?}"))?;
    let pending = client
        .send_copy(req)
        .map_err(|e| anyhow!("sending to {full}: {e:?}"))?;
    if pending.number_of_server_connections() == 0 {
        return Err(no_supervisor());
    }
    let start = Instant::now();
    loop {
        if let Some(r) = pending
            .receive()
            .map_err(|e| anyhow!("receiving from {full}: {e:?}"))?
        {
            let resp = *r.payload();
            resp.validate()
                .map_err(|e| anyhow!("invalid response from {full}: {e}"))?;
            return Ok(resp);
        }
        if start.elapsed() > timeout {
            bail!(
                "the supervisor of namespace {} did not answer on {full} within {:.1} s",
                ctx.namespace(),
                timeout.as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn state_name(e: &ProcessEntry) -> &'static str {
    e.state().map_or("?", SupervisedState::name)
}

pub fn entry_json(e: &ProcessEntry) -> Value {
    let counters: serde_json::Map<String, Value> =
        e.counters().map(|(k, v)| (k, Value::from(v))).collect();
    json!({
        "name": e.name_text(),
        "pid": (e.pid != 0).then_some(e.pid),
        "state": state_name(e),
        "heartbeat_state": ProcessState::from_code(e.heartbeat_state).map(ProcessState::name),
        "uptime_ms": e.uptime_ms,
        "restarts": e.restarts,
        "heartbeat_age_ms": (e.heartbeat_age_ms != ProcessEntry::NO_HEARTBEAT).then_some(e.heartbeat_age_ms),
        "counters_total": e.counters_total,
        "counters": counters,
        "reason": e.reason_text(),
    })
}

pub fn status(ctx: &Context, args: &StatusArgs) -> Result<()> {
    if !supervisor_runs(ctx)? {
        return from_heartbeats(ctx, args);
    }
    let r = request(
        ctx,
        SupervisorRequest::status(),
        Duration::from_secs_f64(args.timeout),
    )?;
    if !r.is_ok() {
        bail!("supervisor: {}", r.message_text());
    }
    if args.json {
        let v = json!({
            "namespace": ctx.namespace().as_str(),
            "supervisor_pid": r.supervisor_pid,
            "supervisor_uptime_ms": r.supervisor_uptime_ms,
            "processes": r.processes().iter().map(entry_json).collect::<Vec<_>>(),
        });
        println!("{v}");
        return Ok(());
    }
    println!(
        "supervisor pid {} in namespace {}, up {:.1} s",
        r.supervisor_pid,
        ctx.namespace(),
        r.supervisor_uptime_ms as f64 / 1000.0
    );
    println!(
        "{:<18} {:>7} {:<9} {:<9} {:>9} {:>8} {:>8} {:>8}  REASON",
        "PROCESS", "PID", "STATE", "HEALTH", "UPTIME_S", "RESTARTS", "HB_AGE", "COUNTERS"
    );
    for e in r.processes() {
        let pid = if e.pid == 0 {
            "-".into()
        } else {
            e.pid.to_string()
        };
        let age = if e.heartbeat_age_ms == ProcessEntry::NO_HEARTBEAT {
            "-".into()
        } else {
            format!("{} ms", e.heartbeat_age_ms)
        };
        let health = ProcessState::from_code(e.heartbeat_state).map_or("-", ProcessState::name);
        println!(
            "{:<18} {:>7} {:<9} {:<9} {:>9.1} {:>8} {:>8} {:>8}  {}",
            e.name_text(),
            pid,
            state_name(e),
            health,
            e.uptime_ms as f64 / 1000.0,
            e.restarts,
            age,
            e.counters_total,
            e.reason_text()
        );
    }
    Ok(())
}

/// Asks for the restart, then waits until a new instance of the process is running. The old
/// pid is read before the request: a process that is not running (failed, in back-off) is
/// started by the request itself, so the answer already shows the new one.
pub fn restart(ctx: &Context, args: &RestartArgs) -> Result<()> {
    let timeout = Duration::from_secs_f64(args.timeout);
    let find = |r: &SupervisorResponse| {
        r.processes()
            .iter()
            .find(|e| e.name_text() == args.name)
            .copied()
    };
    let old_pid = find(&request(ctx, SupervisorRequest::status(), timeout)?).map_or(0, |e| e.pid);
    let ack = request(ctx, SupervisorRequest::restart(&args.name), timeout)?;
    if !ack.is_ok() {
        bail!("supervisor refused: {}", ack.message_text());
    }
    let start = Instant::now();
    loop {
        let r = request(ctx, SupervisorRequest::status(), timeout)?;
        if let Some(e) = find(&r)
            && e.pid != 0
            && e.pid != old_pid
            && e.state() == Some(SupervisedState::Running)
        {
            if old_pid == 0 {
                println!(
                    "restarted {}: pid {} (it was not running)",
                    args.name, e.pid
                );
            } else {
                println!("restarted {}: pid {old_pid} -> {}", args.name, e.pid);
            }
            return Ok(());
        }
        if start.elapsed() > timeout {
            bail!(
                "{} did not come back within {:.1} s (see `robotctl status`)",
                args.name,
                timeout.as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// One process as its node and heartbeats show it.
#[derive(Debug)]
struct Seen {
    process: String,
    pid: i32,
    beat: Option<Box<Heartbeat>>,
}

/// `status` without a supervisor (see the module documentation).
fn from_heartbeats(ctx: &Context, args: &StatusArgs) -> Result<()> {
    let beats = runtime::Subscriber::<Heartbeat>::new(ctx)?;
    let end = Instant::now() + Duration::from_secs_f64(args.window);
    let mut heard: Vec<Box<Heartbeat>> = Vec::new();
    while Instant::now() < end && !ctx.shutdown().requested() {
        while let Some(r) = beats.receive()? {
            let b = r.payload();
            heard.retain(|h| !(h.pid == b.pid && h.process == b.process));
            let mut copy = Heartbeat::boxed_zeroed();
            (*copy).clone_from(b);
            heard.push(copy);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut seen: Vec<Seen> = runtime::introspect::nodes(ctx)?
        .into_iter()
        // other robotctl instances are tools, not processes of the pipeline
        .filter(|n| !n.process.starts_with("robotctl-"))
        .map(|n| Seen {
            process: n.process,
            pid: n.pid,
            beat: None,
        })
        .collect();
    for b in heard {
        let (name, pid) = (b.process_name(), b.pid as i32);
        match seen.iter_mut().find(|s| s.pid == pid && s.process == name) {
            Some(s) => s.beat = Some(b),
            None => seen.push(Seen {
                process: name,
                pid,
                beat: Some(b),
            }),
        }
    }
    seen.sort_by(|a, b| a.process.cmp(&b.process).then(a.pid.cmp(&b.pid)));
    let now = runtime::clock::now_ns();
    let age_ms = |b: &Heartbeat| now.saturating_sub(b.header.stamp_ns) / 1_000_000;
    let state = |s: &Seen| {
        s.beat
            .as_ref()
            .map_or("silent", |b| b.state().map_or("?", ProcessState::name))
    };
    if args.json {
        let processes: Vec<Value> = seen
            .iter()
            .map(|s| {
                let b = s.beat.as_deref();
                json!({
                    "name": s.process,
                    "pid": s.pid,
                    "state": state(s),
                    "heartbeat_age_ms": b.map(age_ms),
                    "cycles": b.map(|b| b.cycles),
                    "counters": b.map(|b| b.counters().map(|(k, v)| (k, Value::from(v))).collect::<serde_json::Map<_, _>>()),
                    "reason": b.map(Heartbeat::reason_text),
                })
            })
            .collect();
        println!(
            "{}",
            json!({
                "namespace": ctx.namespace().as_str(),
                "supervisor_pid": null,
                "source": "heartbeats",
                "processes": processes,
            })
        );
        return Ok(());
    }
    println!(
        "no supervisor in namespace {}: {} processes from their nodes and heartbeats ({:.1} s)",
        ctx.namespace(),
        seen.len(),
        args.window
    );
    let width = seen
        .iter()
        .map(|s| s.process.len())
        .max()
        .unwrap_or(0)
        .max(7);
    println!(
        "{:<width$} {:>7} {:<9} {:>8} {:>10} {:>8}  REASON",
        "PROCESS", "PID", "STATE", "HB_AGE", "CYCLES", "COUNTERS"
    );
    for s in &seen {
        let b = s.beat.as_deref();
        println!(
            "{:<width$} {:>7} {:<9} {:>8} {:>10} {:>8}  {}",
            s.process,
            s.pid,
            state(s),
            b.map_or("-".into(), |b| format!("{} ms", age_ms(b))),
            b.map_or("-".into(), |b| b.cycles.to_string()),
            b.map_or("-".into(), |b| b
                .counters()
                .map(|(_, v)| v)
                .sum::<u64>()
                .to_string()),
            b.map_or_else(
                || "no heartbeat within the window".to_owned(),
                Heartbeat::reason_text
            )
        );
    }
    Ok(())
}
