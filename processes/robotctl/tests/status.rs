//! Proves the client side of `robotctl status [--json]` and `robotctl restart NAME`: this test
//! process plays the supervisor's control service in a namespace of its own, answers with known
//! entries, and checks what robotctl asked and printed (every field of the JSON form, the
//! restart request naming exactly the process, the wait for its new pid), and the clear error
//! when no supervisor runs in a namespace. The live supervisor side is proven by the
//! supervisor crate's tests. Without a supervisor, `status` from heartbeats, `info` and `list`
//! run against ports this test opens.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::*;
use runtime::{Context, Ipc, Namespace, Shutdown};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

type Server = iceoryx2::port::server::Server<Ipc, SupervisorRequest, (), SupervisorResponse, ()>;

fn server(ctx: &Context) -> (Server, impl Sized) {
    let full = ctx.namespace().service(SupervisorRequest::SERVICE);
    let name: iceoryx2::prelude::ServiceName = full.as_str().try_into().unwrap();
    let q = SupervisorRequest::QOS;
    let factory = ctx
        .node()
        .service_builder(&name)
        .request_response::<SupervisorRequest, SupervisorResponse>()
        .max_servers(q.max_servers)
        .max_clients(q.max_clients)
        .max_active_requests_per_client(q.max_active_requests_per_client)
        .max_response_buffer_size(q.max_response_buffer_size)
        .open_or_create()
        .unwrap();
    (factory.server_builder().create().unwrap(), factory)
}

fn entry(name: &str, pid: u32, state: SupervisedState) -> ProcessEntry {
    let mut e = ProcessEntry::default();
    e.set_name(name);
    e.pid = pid;
    e.state = state as u8;
    e
}

fn response(entries: &[ProcessEntry]) -> SupervisorResponse {
    let mut r = SupervisorResponse {
        supervisor_pid: 4242,
        supervisor_uptime_ms: 12_345,
        count: entries.len() as u32,
        ..SupervisorResponse::default()
    };
    r.process[..entries.len()].copy_from_slice(entries);
    r
}

fn robotctl(ns: &str, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_robotctl"))
        .args(["--namespace", ns])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Serves requests with `answer` until the child exits; returns its output and the requests.
fn serve(
    server: &Server,
    mut child: Child,
    mut answer: impl FnMut(&SupervisorRequest) -> SupervisorResponse,
) -> (std::process::Output, Vec<SupervisorRequest>) {
    let start = Instant::now();
    let mut seen = Vec::new();
    while child.try_wait().unwrap().is_none() {
        while let Some(req) = server.receive().unwrap() {
            seen.push(*req.payload());
            let r = answer(req.payload());
            req.loan_uninit().unwrap().write_payload(r).send().unwrap();
        }
        assert!(start.elapsed() < Duration::from_secs(30), "robotctl hangs");
        std::thread::sleep(Duration::from_millis(5));
    }
    (child.wait_with_output().unwrap(), seen)
}

#[test]
fn status_json_shows_every_field() {
    let ns = format!("rs-status-{}", std::process::id());
    let ctx = Context::new(
        Namespace::new(&ns).unwrap(),
        "fake-supervisor",
        None,
        Shutdown::manual(),
    )
    .unwrap();
    let (server, _factory) = server(&ctx);
    let mut lidar = entry("lidar-stream", 101, SupervisedState::Running);
    lidar.heartbeat_state = ProcessState::Degraded as u8;
    lidar.uptime_ms = 5000;
    lidar.restarts = 2;
    lidar.heartbeat_age_ms = 40;
    lidar.counters_total = 7;
    lidar.counter[0].name[..10].copy_from_slice(b"bad_frames");
    lidar.counter[0].value = 7;
    lidar.counters_len = 1;
    lidar.set_reason("killed by SIGKILL after 5000 ms; restarting in 100 ms");
    let mut nav = entry("navigator", 0, SupervisedState::Failed);
    nav.set_reason("restart limit reached");
    let canned = response(&[lidar, nav]);

    let (out, seen) = serve(&server, robotctl(&ns, &["status", "--json"]), |_| canned);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(seen.len(), 1);
    assert_eq!(seen[0].kind(), Some(RequestKind::Status));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["namespace"], ns.as_str());
    assert_eq!(v["supervisor_pid"], 4242);
    assert_eq!(v["supervisor_uptime_ms"], 12_345);
    let p = &v["processes"];
    assert_eq!(p.as_array().unwrap().len(), 2);
    assert_eq!(p[0]["name"], "lidar-stream");
    assert_eq!(p[0]["pid"], 101);
    assert_eq!(p[0]["state"], "running");
    assert_eq!(p[0]["heartbeat_state"], "degraded");
    assert_eq!(p[0]["uptime_ms"], 5000);
    assert_eq!(p[0]["restarts"], 2);
    assert_eq!(p[0]["heartbeat_age_ms"], 40);
    assert_eq!(p[0]["counters_total"], 7);
    assert_eq!(p[0]["counters"]["bad_frames"], 7);
    assert_eq!(
        p[0]["reason"],
        "killed by SIGKILL after 5000 ms; restarting in 100 ms"
    );
    assert_eq!(p[1]["state"], "failed");
    assert!(
        p[1]["pid"].is_null()
            && p[1]["heartbeat_age_ms"].is_null()
            && p[1]["heartbeat_state"].is_null()
    );

    let (out, _) = serve(&server, robotctl(&ns, &["status"]), |_| canned);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("PROCESS")
            && text.contains("lidar-stream")
            && text.contains("restart limit reached"),
        "{text}"
    );
}

#[test]
fn restart_asks_for_exactly_that_process_and_waits_for_its_new_pid() {
    let ns = format!("rs-restart-{}", std::process::id());
    let ctx = Context::new(
        Namespace::new(&ns).unwrap(),
        "fake-supervisor",
        None,
        Shutdown::manual(),
    )
    .unwrap();
    let (server, _factory) = server(&ctx);
    let a = entry("a", 10, SupervisedState::Running);
    let mut restarted = false;
    let mut statuses = 0;
    let (out, seen) = serve(&server, robotctl(&ns, &["restart", "b"]), |req| {
        match req.kind() {
            Some(RequestKind::Restart) => {
                restarted = true;
                let mut r = response(&[a, entry("b", 20, SupervisedState::Stopping)]);
                r.set_message("restarting b");
                r
            }
            _ if !restarted => response(&[a, entry("b", 20, SupervisedState::Running)]),
            _ => {
                statuses += 1;
                // The new instance shows up on the third status request after the restart.
                let b = if statuses < 3 {
                    entry("b", 0, SupervisedState::Backoff)
                } else {
                    entry("b", 21, SupervisedState::Running)
                };
                response(&[a, b])
            }
        }
    });
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let restarts: Vec<_> = seen
        .iter()
        .filter(|r| r.kind() == Some(RequestKind::Restart))
        .collect();
    assert_eq!(restarts.len(), 1);
    assert_eq!(restarts[0].name_text(), "b");
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        "restarted b: pid 20 -> 21"
    );

    // A process that is not running (failed) is started by the request itself, so the
    // supervisor's answer already carries the new pid, as the real one does.
    let mut restarted = false;
    let (out, _) = serve(&server, robotctl(&ns, &["restart", "b"]), |req| {
        let b = match req.kind() {
            Some(RequestKind::Restart) => {
                restarted = true;
                entry("b", 30, SupervisedState::Starting)
            }
            _ if restarted => entry("b", 30, SupervisedState::Running),
            _ => entry("b", 0, SupervisedState::Failed),
        };
        response(&[a, b])
    });
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        "restarted b: pid 30 (it was not running)"
    );

    // A refusal is reported with the supervisor's reason.
    let (out, _) = serve(&server, robotctl(&ns, &["restart", "zz"]), |_| {
        let mut r = SupervisorResponse {
            status: ResponseStatus::Error as u8,
            ..SupervisorResponse::default()
        };
        r.set_message("unknown process \"zz\"; the processes are: a, b");
        r
    });
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown process \"zz\""));
}

#[test]
fn restart_without_a_supervisor_is_a_clear_error() {
    let ns = format!("rs-none-{}", std::process::id());
    let out = robotctl(&ns, &["restart", "navigator"])
        .wait_with_output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("no supervisor runs in namespace {ns}")),
        "{err}"
    );
}

/// Under systemd there is no supervisor: `status` finds the processes from their nodes and
/// heartbeats. Here one process beats (degraded, with a reason and a counter) and one has a
/// node but sends no heartbeat (as a hung one would).
#[test]
fn status_without_a_supervisor_shows_the_processes_from_their_heartbeats() {
    let ns = Namespace::new(&format!("rs-hb-{}", std::process::id())).unwrap();
    let beating = Context::new(ns.clone(), "fake-navigator", None, Shutdown::manual()).unwrap();
    let _silent = Context::new(ns.clone(), "silent-one", None, Shutdown::manual()).unwrap();
    let mut health = runtime::Health::new(&beating).unwrap();
    health.ready().unwrap();
    health.set_state(ProcessState::Degraded, "no planar scan for 300 ms");
    health.set_counter("missed_deadlines", 7);
    for json in [true, false] {
        let args: &[&str] = if json {
            &["status", "--json", "--window", "1"]
        } else {
            &["status", "--window", "1"]
        };
        let mut child = robotctl(ns.as_str(), args);
        let start = Instant::now();
        while child.try_wait().unwrap().is_none() {
            health.tick().unwrap();
            assert!(start.elapsed() < Duration::from_secs(30), "robotctl hangs");
            std::thread::sleep(Duration::from_millis(20));
        }
        let out = child.wait_with_output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let pid = std::process::id();
        if json {
            let v: serde_json::Value = serde_json::from_str(&text).unwrap();
            assert_eq!(v["source"], "heartbeats");
            assert!(v["supervisor_pid"].is_null());
            let procs = v["processes"].as_array().unwrap();
            assert_eq!(procs.len(), 2, "{v}");
            let nav = &procs[0];
            assert_eq!(nav["name"], "fake-navigator");
            assert_eq!(nav["pid"], pid);
            assert_eq!(nav["state"], "degraded");
            assert_eq!(nav["reason"], "no planar scan for 300 ms");
            assert_eq!(nav["counters"]["missed_deadlines"], 7);
            assert!(nav["heartbeat_age_ms"].as_u64().unwrap() < 10_000);
            let silent = &procs[1];
            assert_eq!(silent["name"], "silent-one");
            assert_eq!(silent["pid"], pid);
            assert_eq!(silent["state"], "silent");
            assert!(silent["heartbeat_age_ms"].is_null());
        } else {
            let lines: Vec<&str> = text.lines().collect();
            assert!(
                lines[0].starts_with(&format!("no supervisor in namespace {ns}: 2 processes")),
                "{text}"
            );
            assert!(lines[2].starts_with("fake-navigator ") && lines[2].contains(" degraded "));
            assert!(lines[2].ends_with("no planar scan for 300 ms"), "{text}");
            assert!(lines[3].starts_with("silent-one ") && lines[3].contains(" silent "));
        }
    }
}

/// `info` names each port's process, and `list` shows every service of the namespace in
/// aligned columns, whatever the name length.
#[test]
fn info_names_the_ports_processes_and_list_is_aligned() {
    let ns = Namespace::new(&format!(
        "rs-info-with-a-long-namespace-{}",
        std::process::id()
    ))
    .unwrap();
    let producer = Context::new(ns.clone(), "producer", None, Shutdown::manual()).unwrap();
    let consumer = Context::new(ns.clone(), "consumer", None, Shutdown::manual()).unwrap();
    let _publisher = runtime::Publisher::<LidarScan>::new(&producer).unwrap();
    let _subscriber = runtime::Subscriber::<LidarScan>::new(&consumer).unwrap();

    let out = robotctl(ns.as_str(), &["info", "lidar/scan", "--json"])
        .wait_with_output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pid = std::process::id();
    assert_eq!(v["service"], format!("{ns}/lidar/scan"));
    assert_eq!(v["type"], "LidarScan");
    assert_eq!(v["size_bytes"], size_of::<LidarScan>());
    assert_eq!(
        v["qos"]["subscriber_buffer"],
        LidarScan::QOS.subscriber_buffer
    );
    assert_eq!(
        v["publishers"],
        serde_json::json!([{"process": "producer", "pid": pid, "buffer": null}])
    );
    assert_eq!(
        v["subscribers"],
        serde_json::json!([{"process": "consumer", "pid": pid,
            "buffer": LidarScan::QOS.subscriber_buffer}])
    );
    let unknown = robotctl(ns.as_str(), &["info", "no/such"])
        .wait_with_output()
        .unwrap();
    assert!(!unknown.status.success());
    assert!(String::from_utf8_lossy(&unknown.stderr).contains("unknown topic no/such"));

    let out = robotctl(ns.as_str(), &["list"]).wait_with_output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    // every row's columns start where the header's do
    let header = lines[0];
    let starts: Vec<usize> = ["PATTERN", "NODES"]
        .iter()
        .map(|c| header.find(c).unwrap())
        .collect();
    for l in &lines[1..] {
        assert_eq!(l.len(), header.len(), "{text}");
        for s in &starts {
            assert_eq!(&l[s - 2..*s], "  ", "{l}");
        }
    }
    let row = |name: &str, pattern: &str| {
        lines
            .iter()
            .find(|l| l.starts_with(&format!("{ns}/{name} ")) && l.contains(pattern))
            .unwrap_or_else(|| panic!("no {name} {pattern} in\n{text}"))
            .split_whitespace()
            .collect::<Vec<_>>()
    };
    assert_eq!(row("lidar/scan", "publish-subscribe")[2..], ["2", "1", "1"]);
    assert!(row("lidar/scan", " event ")[1] == "event");
    assert_eq!(row("odometry", "not created")[1..3], ["not", "created"]);
}
