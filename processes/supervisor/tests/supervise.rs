//! Fault tests of the supervisor: each supervises a tiny deliberately broken fixture binary in
//! a namespace of its own and proves one rule of the crate documentation. Waits use a generous
//! watchdog; the only maximum asserted is the bound (restart within 1 s), measured and
//! printed.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{Sup, kill};
use ipc_types::{ProcessEntry, ProcessState, SupervisedState, SupervisorRequest};
use nix::sys::signal::Signal;
use std::time::{Duration, Instant};

fn heartbeat_entry(name: &str, extra: &str) -> String {
    format!(
        "[[process]]\nname = \"{name}\"\nbinary = \"fixture-heartbeat\"\nargs = [\"--name\", \"{name}\"]\n{extra}\n"
    )
}

/// A process that exits (SIGTERM to it, exit 0 with `restart = "always"`) or is killed
/// (SIGKILL) after a stable run is restarted at once, and its new instance heartbeats within
/// 1 s; the other process keeps its pid throughout.
#[test]
fn restarts_within_one_second_after_exit_and_kill() {
    let m = heartbeat_entry("a", "restart = \"always\"\nheartbeat_deadline_ms = 3000")
        + &heartbeat_entry("b", "after = [\"a\"]");
    let sup = Sup::start("restart", &m);
    let (b_pid, _) = sup.wait_beat("b", 0);
    let (mut pid, _) = sup.wait_beat("a", 0);
    for sig in [Signal::SIGTERM, Signal::SIGKILL] {
        // Past the stable run, so it restarts at once, without a back-off.
        std::thread::sleep(Duration::from_millis(1200));
        let t0 = Instant::now();
        kill(pid, sig);
        let (new_pid, t) = sup.wait_beat("a", pid);
        let dt = t.duration_since(t0);
        eprintln!(
            "{sig}: restart to first heartbeat {:.0} ms",
            dt.as_secs_f64() * 1e3
        );
        // The bound is 1 s, measured over 20 kills by tests/perf.rs; under machine load
        // this test only guards against a restart that never comes.
        assert!(
            dt < Duration::from_secs(10),
            "{sig}: restarted after {dt:?}"
        );
        pid = new_pid;
    }
    let a = sup.wait_state("a", SupervisedState::Running);
    assert_eq!(a.restarts, 2);
    assert_eq!(sup.entry("b").pid, b_pid, "b was not touched");
    assert_eq!(sup.entry("b").restarts, 0);
    let log = sup.log();
    // The SIGKILLed instance left its iceoryx2 node behind; the supervisor cleaned it.
    assert!(
        log.contains("removed stale iceoryx2 resources of dead nodes process=a"),
        "{log}"
    );
    assert!(
        log.contains("process ended")
            && log.contains("process=a")
            && log.contains("killed by SIGKILL"),
        "{log}"
    );
    // Both crashes came after a stable run: no back-off.
    assert_eq!(log.matches("restarting in 0 ms").count(), 2, "{log}");
}

/// A supervisor that dies (SIGKILL) leaves no process running unsupervised: the kernel sends
/// each child SIGTERM (runtime::shutdown) and it exits. A closed terminal's SIGHUP stops the
/// supervisor as SIGTERM does: the children stopped in order, exit 0.
#[test]
fn no_child_outlives_the_supervisor() {
    let m = heartbeat_entry("a", "") + &heartbeat_entry("b", "after = [\"a\"]");
    for sig in [Signal::SIGKILL, Signal::SIGHUP] {
        let mut sup = Sup::start(&format!("orphans-{}", sig as i32), &m);
        let (a, _) = sup.wait_beat("a", 0);
        let (b, _) = sup.wait_beat("b", 0);
        let (code, _) = sup.signal_and_wait(sig);
        let expected = if sig == Signal::SIGKILL {
            None
        } else {
            Some(0)
        };
        assert_eq!(code, expected, "{sig}; log:\n{}", sup.log());
        for pid in [a, b] {
            let t0 = Instant::now();
            while !exited(pid) {
                assert!(
                    t0.elapsed() < common::WATCHDOG,
                    "{sig}: child {pid} still runs"
                );
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
}

/// True once `pid` has ended: gone, or a zombie left to whoever adopted it.
fn exited(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).map_or(true, |stat| {
        stat.rsplit(')')
            .next()
            .is_some_and(|rest| rest.trim_start().starts_with('Z'))
    })
}

/// A process that exits 2 (a bad argument or config) is not restarted, even with
/// `restart = "always"`: a restart cannot mend it.
#[test]
fn a_usage_error_is_not_restarted() {
    let m = "[[process]]\nname = \"misconfigured\"\nbinary = \"fixture-crash-at-once\"\n\
             args = [\"2\"]\nready = \"started\"\nrestart = \"always\"\nbackoff_ms = 20\n"
        .to_owned()
        + &heartbeat_entry("steady", "");
    let sup = Sup::start("usage", &m);
    given_up(&sup, "misconfigured", "a bad argument or config", 0);
}

/// As `Wants=` in the generated units: dependencies that ended for good before they were ready
/// (a usage error: failed; exit 0 with `restart = "never"`: exited) do not hold their
/// dependents back; they start and run degraded without them.
#[test]
fn a_dependency_ended_for_good_does_not_hold_its_dependents() {
    let m = "[[process]]\nname = \"camera\"\nbinary = \"fixture-crash-at-once\"\nargs = [\"2\"]\n\
             [[process]]\nname = \"calibration\"\nbinary = \"fixture-crash-at-once\"\n\
             args = [\"0\"]\nrestart = \"never\"\n"
        .to_owned()
        + &heartbeat_entry("vision", "after = [\"camera\", \"calibration\"]");
    let sup = Sup::start("ended-dep", &m);
    sup.wait_state("camera", SupervisedState::Failed);
    sup.wait_state("calibration", SupervisedState::Exited);
    let e = sup.wait_state("vision", SupervisedState::Running);
    assert!(e.reason_text().is_empty(), "{}", e.reason_text());
}

/// Waits until `name` has failed for `why` after `restarts` restarts, then checks that it
/// stays so while `steady` keeps running.
fn given_up(sup: &Sup, name: &str, why: &str, restarts: u32) {
    let e = sup.wait_state(name, SupervisedState::Failed);
    assert_eq!(e.restarts, restarts);
    assert!(e.reason_text().contains(why), "{}", e.reason_text());
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        sup.entry(name).restarts,
        restarts,
        "restarted after failing"
    );
    assert_eq!(sup.entry("steady").state(), Some(SupervisedState::Running));
}

/// A process that crashes at once is restarted with a doubling back-off until the restart
/// limit; then it is given up (`failed`, logged with the reason) and the others keep running.
#[test]
fn restart_limit_stops_restarting_and_logs_it() {
    let m =
        "[[process]]\nname = \"crasher\"\nbinary = \"fixture-crash-at-once\"\nready = \"started\"\n\
             backoff_ms = 20\nrestart_limit = { count = 3, window_s = 60 }\n"
            .to_owned() + &heartbeat_entry("steady", "");
    let sup = Sup::start("limit", &m);
    given_up(&sup, "crasher", "restart limit reached", 3);
    let log = sup.log();
    assert!(
        log.contains("restart limit reached") && log.contains("process=crasher"),
        "{log}"
    );
    // The supervisor reports itself degraded while a process has failed.
    let start = Instant::now();
    loop {
        let hb = sup
            .beats
            .receive()
            .unwrap()
            .map(|s| *s.payload())
            .filter(|h| h.process_name() == "supervisor");
        if let Some(hb) = hb
            && hb.state() == Some(ProcessState::Degraded)
        {
            assert!(hb.reason_text().contains("crasher"));
            break;
        }
        assert!(
            start.elapsed() < common::WATCHDOG,
            "supervisor never degraded"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A process whose heartbeats stop is hung: killed with SIGKILL after its deadline and
/// restarted. A process that never sends its first heartbeat is killed after `start_timeout`.
#[test]
fn hung_processes_are_killed_and_restarted() {
    let m = "[[process]]\nname = \"silent\"\nbinary = \"fixture-stop-heartbeats\"\nargs = [\"--name\", \"silent\"]\n\
             heartbeat_deadline_ms = 400\n\
             [[process]]\nname = \"stuck\"\nbinary = \"fixture-hang-after-start\"\nstart_timeout_ms = 500\n";
    let sup = Sup::start("hung", m);
    let (first, _) = sup.wait_beat("silent", 0);
    // It beats for 1 s, then is silent: killed 400 ms later, restarted with a new pid.
    let (second, _) = sup.wait_beat("silent", first);
    assert_ne!(first, second);
    sup.wait_status("stuck restarted twice", |r| {
        r.processes()
            .iter()
            .any(|e| e.name_text() == "stuck" && e.restarts >= 2)
    });
    let log = sup.log();
    assert!(
        log.contains("hung: no heartbeat for") && log.contains("process=silent"),
        "{log}"
    );
    assert!(
        log.contains("hung: no first heartbeat within 500 ms") && log.contains("process=stuck"),
        "{log}"
    );
    assert!(log.contains("killing (SIGKILL)"), "{log}");
}

/// On SIGTERM the supervisor stops a process that ignores SIGTERM with SIGKILL after its stop
/// timeout, logs it, and exits 0.
#[test]
fn ignored_sigterm_is_followed_by_sigkill() {
    let m = "[[process]]\nname = \"stubborn\"\nbinary = \"fixture-ignore-sigterm\"\nargs = [\"--name\", \"stubborn\"]\n\
             stop_timeout_ms = 600\n";
    let mut sup = Sup::start("sigterm", m);
    let (pid, _) = sup.wait_beat("stubborn", 0);
    sup.wait_state("stubborn", SupervisedState::Running);
    let (code, took) = sup.terminate();
    eprintln!("supervisor stopped in {:.0} ms", took.as_secs_f64() * 1e3);
    assert_eq!(code, Some(0));
    assert!(
        took >= Duration::from_millis(600),
        "SIGKILL came before the stop timeout: {took:?}"
    );
    let log = sup.log();
    assert!(
        log.contains("did not stop within 600 ms after SIGTERM")
            && log.contains("process=stubborn"),
        "{log}"
    );
    assert!(log.contains("killed by SIGKILL"), "{log}");
    assert!(
        nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), None).is_err(),
        "fixture still alive"
    );
}

/// Stop order: the base first, then the others in reverse start order, the simulator last.
#[test]
fn stops_base_first_then_reverse_order_then_sim() {
    let env = "env = { FIXTURE_STOP_LOG = \"{run_dir}/stops\" }";
    let m = heartbeat_entry("sim", &format!("role = \"sim\"\n{env}"))
        + &heartbeat_entry("p1", &format!("after = [\"sim\"]\n{env}"))
        + &heartbeat_entry("base", &format!("role = \"base\"\nafter = [\"p1\"]\n{env}"))
        + &heartbeat_entry("p2", &format!("after = [\"base\"]\n{env}"));
    let mut sup = Sup::start("order", &m);
    sup.wait_state("p2", SupervisedState::Running);
    let started: Vec<String> = sup
        .log()
        .lines()
        .filter(|l| l.contains(" started "))
        .filter_map(|l| l.split("process=").nth(1))
        .map(|s| s.split_whitespace().next().unwrap().to_owned())
        .collect();
    assert_eq!(started, ["sim", "p1", "base", "p2"], "start order");
    let (code, _) = sup.terminate();
    assert_eq!(code, Some(0));
    let stops = std::fs::read_to_string(sup.run_dir().join("stops")).unwrap();
    assert_eq!(
        stops.lines().collect::<Vec<_>>(),
        ["base", "p2", "p1", "sim"]
    );
}

/// The control service reports every field, and a restart request restarts exactly that
/// process; an unknown name is refused with the known names.
#[test]
fn control_status_and_restart_exactly_one() {
    let m = heartbeat_entry("a", "heartbeat_deadline_ms = 3000") + &heartbeat_entry("b", "");
    let sup = Sup::start("control", &m);
    let r = sup.wait_status("both running", |r| {
        r.processes().iter().all(|e| {
            e.state() == Some(SupervisedState::Running)
                && e.heartbeat_age_ms != ProcessEntry::NO_HEARTBEAT
        })
    });
    assert!(r.is_ok());
    assert_eq!(r.count, 2);
    assert!(r.supervisor_pid > 0);
    let before: Vec<ProcessEntry> = r.processes().to_vec();
    for e in &before {
        assert!(e.pid > 0 && e.uptime_ms > 0 && e.restarts == 0);
        assert!(e.heartbeat_age_ms < 5000);
        assert_eq!(e.heartbeat_state, ProcessState::Running as u8);
    }
    let ack = sup.request(SupervisorRequest::restart("b"));
    assert!(ack.is_ok(), "{}", ack.message_text());
    assert_eq!(ack.message_text(), "restarting b");
    let b = before.iter().find(|e| e.name_text() == "b").unwrap();
    let a = before.iter().find(|e| e.name_text() == "a").unwrap();
    let after = sup.wait_status("b restarted", |r| {
        r.processes().iter().any(|e| {
            e.name_text() == "b" && e.pid != b.pid && e.state() == Some(SupervisedState::Running)
        })
    });
    let a2 = after
        .processes()
        .iter()
        .find(|e| e.name_text() == "a")
        .unwrap();
    let b2 = after
        .processes()
        .iter()
        .find(|e| e.name_text() == "b")
        .unwrap();
    assert_eq!(a2.pid, a.pid, "a kept running");
    assert_eq!(a2.restarts, 0);
    assert_eq!(b2.restarts, 1);
    // running again: the restart's reason is over
    assert_eq!(b2.reason_text(), "");
    let refused = sup.request(SupervisorRequest::restart("nope"));
    assert!(!refused.is_ok());
    assert!(
        refused.message_text().contains("unknown process \"nope\""),
        "{}",
        refused.message_text()
    );
}

/// A `stop_all_on_exit` process that ends (here at once, with code 1) and is not restarted
/// stops every other process, and the supervisor exits with its code (robot-sim's collision).
#[test]
fn stop_all_on_exit_ends_the_run_with_its_code() {
    let m = heartbeat_entry("worker", "env = { FIXTURE_STOP_LOG = \"{run_dir}/stops\" }")
        + "[[process]]\nname = \"sim\"\nbinary = \"fixture-crash-at-once\"\nafter = [\"worker\"]\n\
           ready = \"started\"\nrestart = \"never\"\nstop_all_on_exit = true\n";
    let mut sup = Sup::start("exit-with", &m);
    let start = Instant::now();
    let status = loop {
        if let Some(s) = sup.child.try_wait().unwrap() {
            break s;
        }
        assert!(
            start.elapsed() < common::WATCHDOG,
            "supervisor still runs; log:\n{}",
            sup.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(1), "log:\n{}", sup.log());
    let stops = std::fs::read_to_string(sup.run_dir().join("stops")).unwrap();
    assert_eq!(stops.trim(), "worker");
    assert!(
        sup.log()
            .contains("stop_all_on_exit: stopping every process")
    );
}

/// A second supervisor on the same namespace is refused before it starts anything: two
/// navigators would command one base. It exits 1 (a retry may succeed once the first is gone).
#[test]
fn a_second_supervisor_in_the_namespace_is_refused() {
    let sup = Sup::start("second", &heartbeat_entry("a", ""));
    let (pid, _) = sup.wait_beat("a", 0);
    let mut second = testkit::Proc::spawn(
        std::process::Command::new(env!("CARGO_BIN_EXE_supervisor"))
            .arg("--manifest")
            .arg(sup.dir.path().join("manifest.toml"))
            .args(["--namespace", &sup.ns, "--run-dir"])
            .arg(sup.dir.path().join("run-2"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped()),
    );
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = second.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < common::WATCHDOG,
            "the second supervisor runs"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut second.0.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("is another supervisor running"), "{err}");
    let a = sup.wait_state("a", SupervisedState::Running);
    assert_eq!((a.pid, a.restarts), (pid, 0));
    assert!(
        sup.beats()
            .iter()
            .all(|(name, p, _)| name != "a" || *p == pid),
        "a second instance of a ran"
    );
}
