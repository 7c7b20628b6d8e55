//! Real-time settings end to end: a manifest's `realtime` table reaches the process through the
//! supervisor's environment (`ROBOT_RT_*`), and the process applies it at start
//! (`runtime::process::apply_realtime`, the same call as every pipeline binary's).
//!
//! "Not permitted" is made deterministic rather than hoped for: the supervisor runs under
//! `prlimit` (RLIMIT_RTPRIO 0, RLIMIT_MEMLOCK 64 KiB) and, where the test holds the
//! capabilities that override those limits (root, as in CI), under `setpriv` without
//! CAP_SYS_NICE and CAP_IPC_LOCK. The permitted path is tested with what this machine permits.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::Sup;
use ipc_types::SupervisedState;
use std::process::Command;

const CAP_IPC_LOCK: u32 = 14;
const CAP_SYS_NICE: u32 = 23;
const CAP_SETPCAP: u32 = 8;

fn has_capability(cap: u32) -> bool {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let hex = status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .unwrap();
    u64::from_str_radix(hex.trim(), 16).unwrap() & (1 << cap) != 0
}

/// The command prefix under which SCHED_FIFO and mlockall are not permitted, or `None` when
/// this machine cannot make it so (capabilities held but no way to drop them).
fn unprivileged() -> Option<Vec<&'static str>> {
    let mut w = vec!["prlimit", "--rtprio=0:0", "--memlock=65536:65536", "--"];
    if has_capability(CAP_SYS_NICE) || has_capability(CAP_IPC_LOCK) {
        if !has_capability(CAP_SETPCAP) {
            return None;
        }
        w.extend(["setpriv", "--bounding-set=-sys_nice,-ipc_lock", "--"]);
    }
    let tools = w.iter().filter(|a| matches!(**a, "prlimit" | "setpriv"));
    for tool in tools {
        if Command::new(tool).arg("--version").output().is_err() {
            assert!(
                std::env::var_os("CI").is_none(),
                "{tool} (util-linux) is missing, and CI must run the realtime tests"
            );
            return None;
        }
    }
    Some(w)
}

fn fixture(name: &str, extra: &str) -> String {
    format!(
        "[[process]]\nname = \"{name}\"\nbinary = \"fixture-heartbeat\"\nargs = [\"--name\", \"{name}\"]\n{extra}\n"
    )
}

/// A required setting that is not permitted fails the start: the process exits 1 with one line
/// naming each refused setting and what to raise; the supervisor (stop_all_on_exit) exits with
/// that code. The CPU pinning, which is permitted, was applied before.
#[test]
fn required_settings_not_permitted_fail_the_start_with_the_reason() {
    let Some(wrapper) = unprivileged() else {
        eprintln!("SKIPPED: cannot drop CAP_SYS_NICE/CAP_IPC_LOCK here");
        return;
    };
    let m = fixture(
        "rt",
        "ready = \"started\"\nrestart = \"never\"\nstop_all_on_exit = true\n\
         realtime = { cpus = [0], fifo_priority = 40, mlockall = true }",
    );
    let mut sup = Sup::start_with("rt-required", &m, &wrapper, &[]);
    let code = sup.wait_exit();
    let log = sup.log();
    assert_eq!(code, Some(1), "{log}");
    let want = "rt: realtime: SCHED_FIFO priority 40 not permitted (EPERM): raise RLIMIT_RTPRIO \
                (it is 0; systemd LimitRTPRIO=) or run with CAP_SYS_NICE; mlockall not permitted: \
                RLIMIT_MEMLOCK is 65536 bytes";
    assert!(log.contains(want), "{log}");
    assert!(log.contains("systemd LimitMEMLOCK=infinity"), "{log}");
    assert!(
        log.contains("realtime settings applied applied=cpus 0"),
        "{log}"
    );
    assert!(
        log.contains("process=rt") && log.contains("exited with code 1"),
        "{log}"
    );
}

/// `mode = "best-effort"`: the refused settings are reported in one warning and the process
/// runs on (heartbeats, `running`). Also: a `ROBOT_RT_*` variable in the supervisor's own
/// environment never reaches a child (it would fail the start as malformed).
#[test]
fn best_effort_warns_once_and_runs() {
    let Some(wrapper) = unprivileged() else {
        eprintln!("SKIPPED: cannot drop CAP_SYS_NICE/CAP_IPC_LOCK here");
        return;
    };
    let m = fixture(
        "rt",
        "realtime = { fifo_priority = 40, mlockall = true, mode = \"best-effort\" }",
    ) + &fixture("plain", "");
    let mut sup = Sup::start_with("rt-best", &m, &wrapper, &[("ROBOT_RT_CPUS", "not-a-cpu")]);
    let (pid, _) = sup.wait_beat("rt", 0);
    sup.wait_beat("plain", 0);
    // A few more beats: still the same instance, still one warning.
    std::thread::sleep(std::time::Duration::from_millis(500));
    let e = sup.wait_state("rt", SupervisedState::Running);
    assert_eq!((e.pid, e.restarts), (pid, 0));
    assert_eq!(sup.entry("plain").restarts, 0);
    let log = sup.log();
    let warnings = log
        .matches("realtime settings not applied (best-effort: running without them)")
        .count();
    assert_eq!(warnings, 1, "{log}");
    assert!(
        log.contains("SCHED_FIFO priority 40 not permitted (EPERM)")
            && log.contains("mlockall not permitted"),
        "{log}"
    );
    assert!(!log.contains("ROBOT_RT_CPUS"), "{log}");
    let (code, _) = sup.terminate();
    assert_eq!(code, Some(0), "{}", sup.log());
}

/// What this machine permits is applied, as the kernel reports it for the running process:
/// the CPU pinning (`Cpus_allowed_list`), SCHED_FIFO and its priority (`/proc/PID/stat`),
/// locked memory (`VmLck`), and the wake-up latency request (the process holds the PM QoS
/// device open, and the machine's bound is at most the value asked for).
#[test]
fn permitted_settings_are_applied_to_the_process() {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let allowed = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .unwrap()
        .trim()
        .to_owned();
    let cpu = allowed
        .split([',', '-'])
        .next()
        .unwrap()
        .parse::<usize>()
        .unwrap();
    let (rtprio, _) =
        nix::sys::resource::getrlimit(nix::sys::resource::Resource::RLIMIT_RTPRIO).unwrap();
    let fifo = has_capability(CAP_SYS_NICE) || rtprio >= 10;
    let (memlock, _) =
        nix::sys::resource::getrlimit(nix::sys::resource::Resource::RLIMIT_MEMLOCK).unwrap();
    let lock = has_capability(CAP_IPC_LOCK) || memlock == nix::sys::resource::RLIM_INFINITY;
    let qos = runtime::realtime::CPU_DMA_LATENCY;
    let wake = std::fs::OpenOptions::new().write(true).open(qos).is_ok();
    let mut table = format!("cpus = [{cpu}]");
    if fifo {
        table.push_str(", fifo_priority = 10");
    }
    if lock {
        table.push_str(", mlockall = true");
    }
    if wake {
        table.push_str(", wake_latency_us = 9");
    }
    eprintln!("testing realtime = {{ {table} }} (what this machine permits)");
    let m = fixture("rt", &format!("realtime = {{ {table} }}"));
    let mut sup = Sup::start("rt-applied", &m);
    let (pid, _) = sup.wait_beat("rt", 0);
    let proc_status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let field = |name: &str| {
        proc_status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .unwrap()
            .trim()
            .to_owned()
    };
    assert_eq!(field("Cpus_allowed_list:"), cpu.to_string());
    if fifo {
        // Fields after the parenthesised command name: policy is field 41, rt_priority 40.
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
        let after_name = &stat[stat.rfind(')').unwrap() + 2..];
        let fields: Vec<&str> = after_name.split(' ').collect();
        let (rt_priority, policy) = (fields[40 - 3], fields[41 - 3]);
        assert_eq!((policy, rt_priority), ("1", "10"), "SCHED_FIFO is policy 1");
    }
    if lock {
        let locked_kb: u64 = field("VmLck:")
            .trim_end_matches("kB")
            .trim()
            .parse()
            .unwrap();
        assert!(locked_kb > 0, "VmLck {locked_kb} kB");
    }
    if wake {
        let held = std::fs::read_dir(format!("/proc/{pid}/fd"))
            .unwrap()
            .filter_map(|fd| std::fs::read_link(fd.ok()?.path()).ok())
            .any(|target| target == std::path::Path::new(qos));
        assert!(held, "the process does not hold {qos} open");
        let bound = runtime::realtime::WakeLatency::current(std::path::Path::new(qos)).unwrap();
        assert!(
            (0..=9).contains(&bound),
            "bound {bound} us while 9 us is held"
        );
    }
    assert!(
        sup.log().contains("realtime settings applied"),
        "{}",
        sup.log()
    );
    let (code, _) = sup.terminate();
    assert_eq!(code, Some(0), "{}", sup.log());
}

/// A malformed variable is a configuration error: exit 2, one line naming it.
#[test]
fn malformed_variables_exit_2_with_the_variable() {
    let o = Command::new(env!("CARGO_BIN_EXE_fixture-heartbeat"))
        .env("ROBOT_RT_FIFO", "high")
        .env("ROBOT_NAMESPACE", common::unique_ns("rt-bad"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert_eq!(
        stderr.trim(),
        "fixture-heartbeat: realtime: ROBOT_RT_FIFO=\"high\": expected a priority 1..99"
    );
}
