//! Speed of the supervisor, measured and printed (run with `--nocapture` to see the figures):
//! the restart time (SIGKILL to the new instance's first heartbeat) over 20 kills, and the
//! supervisor's own CPU use while it idles with a few children, against the bounds
//! (restart within 1 s, idle under 1 % of a core). Wall-clock figures depend on the machine's
//! load, so these are measurements run on demand, not part of the suite:
//! `cargo test -p supervisor --test perf -- --ignored --nocapture`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{Sup, kill};
use ipc_types::SupervisedState;
use nix::sys::signal::Signal;
use std::time::{Duration, Instant};

fn entry(name: &str) -> String {
    format!(
        "[[process]]\nname = \"{name}\"\nbinary = \"fixture-heartbeat\"\nargs = [\"--name\", \"{name}\"]\nrestart = \"always\"\nheartbeat_deadline_ms = 3000\nrestart_limit = {{ count = 100, window_s = 60 }}\n"
    )
}

#[test]
#[ignore = "a measurement, not a test: cargo test -p supervisor --test perf -- --ignored --nocapture"]
fn restart_time_over_20_kills() {
    let sup = Sup::start("perf-restart", &(entry("victim") + &entry("bystander")));
    let (mut pid, _) = sup.wait_beat("victim", 0);
    let mut times_ms = Vec::new();
    for _ in 0..20 {
        // Past the stable run (1 s after ready), so each restart waits the initial back-off.
        std::thread::sleep(Duration::from_millis(1100));
        let t0 = Instant::now();
        kill(pid, Signal::SIGKILL);
        let (new_pid, t) = sup.wait_beat("victim", pid);
        times_ms.push(t.duration_since(t0).as_secs_f64() * 1e3);
        pid = new_pid;
    }
    let mut sorted = times_ms.clone();
    sorted.sort_by(f64::total_cmp);
    let p50 = sorted[sorted.len() / 2];
    let max = sorted[sorted.len() - 1];
    eprintln!(
        "restart (SIGKILL -> first heartbeat of the new instance) over {} kills: p50 {p50:.0} ms, min {:.0} ms, max {max:.0} ms (back-off 100 ms included)",
        sorted.len(),
        sorted[0]
    );
    assert!(max < 1000.0, "a restart took {max:.0} ms: {times_ms:?}");
    assert_eq!(sup.entry("bystander").restarts, 0);
}

/// utime + stime of a process, in clock ticks (fields 14 and 15 of /proc/PID/stat).
fn cpu_ticks(pid: u32) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // The command name may contain spaces; fields are counted after its closing parenthesis.
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    f[11].parse::<u64>().unwrap() + f[12].parse::<u64>().unwrap()
}

#[test]
#[ignore = "a measurement, not a test: cargo test -p supervisor --test perf -- --ignored --nocapture"]
fn supervisor_idles_under_one_percent_of_a_core() {
    let m: String = (1..=4).map(|k| entry(&format!("idle{k}"))).collect();
    let sup = Sup::start("perf-idle", &m);
    for k in 1..=4 {
        sup.wait_state(&format!("idle{k}"), SupervisedState::Running);
    }
    std::thread::sleep(Duration::from_secs(1));
    let getconf = std::process::Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .unwrap();
    let ticks_per_s: f64 = String::from_utf8_lossy(&getconf.stdout)
        .trim()
        .parse()
        .unwrap();
    let pid = sup.child.id();
    let (c0, t0) = (cpu_ticks(pid), Instant::now());
    std::thread::sleep(Duration::from_secs(10));
    let (c1, dt) = (cpu_ticks(pid), t0.elapsed().as_secs_f64());
    let percent = (c1 - c0) as f64 / ticks_per_s / dt * 100.0;
    eprintln!(
        "supervisor idle with 4 children: {percent:.2} % of a core ({} ticks of 1/{ticks_per_s} s in {dt:.1} s)",
        c1 - c0
    );
    assert!(
        percent < 1.0,
        "supervisor uses {percent:.2} % of a core while idle"
    );
}
