//! The whole simulated pipeline under the supervisor (`deploy/sim.toml`, debug binaries, real
//! time): live restart of every stage, and a clean stop on SIGTERM (DESIGN.md section 6, the
//! process contract). Both tests start a full pipeline; they run one at a time.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{Pipeline, alive, counter, published_ns, signal};
use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeState, NodeView};
use iceoryx2::prelude::CallbackProgression;
use iceoryx2::service::Service as _;
use ipc_types::{DoorStatus, Heartbeat, ProcessState};
use nix::sys::signal::Signal;
use runtime::{Ipc, clock};
use std::path::Path;
use std::time::{Duration, Instant};

/// The stages killed in turn, in this order.
const STAGES: [&str; 7] = [
    "camera-capture",
    "door-vision",
    "lidar-stream",
    "scan-correction",
    "door-relocation",
    "navigator",
    "motor-command",
];
/// Time between two kills.
const SPACING: Duration = Duration::from_millis(3500);
/// The bound on a restart is 1 s (kill to the first heartbeat of the new instance);
/// asserted with a 3x margin for a loaded two-core machine.
const RESTART_BOUND: Duration = Duration::from_secs(1);
const RESTART_ASSERT: Duration = Duration::from_secs(3);
/// The bound on the deadman is 0.5 s (navigator silent to the base commanded to stop);
/// asserted with a 3x margin.
const DEADMAN_BOUND: Duration = Duration::from_millis(500);
const DEADMAN_ASSERT: Duration = Duration::from_millis(1500);
/// The bound on a hung motor driver is 0.5 s plus the base's deceleration: SIGSTOP of
/// motor-command at speed to the base obeying a stop (the deceleration is the base's own);
/// asserted with a 3x margin.
const HANG_BOUND: Duration = Duration::from_millis(500);
const HANG_ASSERT: Duration = Duration::from_millis(1500);
/// The bound on a full stop is 2 s (SIGTERM to the supervisor until it and every child
/// are gone); asserted with a 2x margin.
const SHUTDOWN_BOUND: Duration = Duration::from_secs(2);
const SHUTDOWN_ASSERT: Duration = Duration::from_secs(4);
/// A resumed door estimate is within this of the last one before the kill (world frame).
const RESUME_TOLERANCE_M: f64 = 0.3;

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// The robot's true forward speed now.
fn speed(p: &Pipeline) -> f64 {
    p.last_truth().map_or(0.0, |g| g.v_mps)
}

/// Kills `name` with SIGKILL and waits for the first heartbeat of its new instance. Returns the
/// new pid and the kill-to-heartbeat time.
fn kill_and_wait_restart(p: &mut Pipeline, name: &str, old_pid: u32) -> (u32, Duration, Instant) {
    p.assert_ours(old_pid, name);
    let t_kill = Instant::now();
    signal(old_pid, Signal::SIGKILL);
    let (pid, at) = p.wait_for(
        &format!("a heartbeat of a new {name}"),
        Duration::from_secs(30),
        |p| {
            first_beat_since(p, t_kill, |hb| {
                hb.process_name() == name && hb.pid != old_pid
            })
        },
    );
    (pid, at.duration_since(t_kill), t_kill)
}

/// The pid and time of the first heartbeat since `since` that `matches`.
fn first_beat_since(
    p: &Pipeline,
    since: Instant,
    matches: impl Fn(&Heartbeat) -> bool,
) -> Option<(u32, Instant)> {
    p.beats
        .iter()
        .rev()
        .take_while(|(t, _)| *t >= since)
        .filter(|(_, hb)| matches(hb))
        .last()
        .map(|(t, hb)| (hb.pid, *t))
}

/// The heartbeat counter that shows a stage's output; door-relocation's resumption is checked
/// on its estimates instead ([`check_resumption`]).
fn output_counter(name: &str) -> Option<&'static str> {
    match name {
        "camera-capture" | "scan-correction" => Some("published"),
        "door-vision" => Some("frames"),
        "lidar-stream" => Some("scans"),
        "navigator" => Some("commands"),
        "motor-command" => Some("sips"),
        _ => None,
    }
}

/// Waits for the new instance `pid` of `name` to count output (a heartbeat beating is not yet
/// work resumed); returns the time from the kill.
fn wait_output(p: &mut Pipeline, name: &str, pid: u32, t_kill: Instant) -> Option<Duration> {
    let c = output_counter(name)?;
    let (_, at) = p.wait_for(
        &format!("the new {name} to count {c}"),
        Duration::from_secs(30),
        |p| {
            first_beat_since(p, t_kill, |hb| {
                hb.pid == pid && counter(hb, c).is_some_and(|v| v > 0)
            })
        },
    );
    Some(at.duration_since(t_kill))
}

/// Live restart of every stage, during one run to the door.
///
/// Proves, with the real binaries under the supervisor on `deploy/sim.toml`:
/// - each of camera-capture, door-vision, lidar-stream, scan-correction, door-relocation and
///   navigator, killed with SIGKILL while the robot drives (motor-command: hung, below), is restarted by
///   the supervisor and beats again (a heartbeat from a new pid) within the 1 s (measured and printed; asserted < 3 s),
///   and then works again: its heartbeat counts output (frames, scans, commands, SIPs; the
///   time is printed);
/// - door-relocation resumes its saved tracker: the first estimate of the new instance carries
///   at least the planar scans and relocations of the last one before the kill, its door (in the
///   world, through the ground-truth pose at the estimate's stamp) is within 0.3 m of the last
///   one, and the process logs "resumed the saved tracker state" (it did not restart from the
///   vision's first observation);
/// - while the navigator is down, motor-command's deadman stops the base within the issue's
///   0.5 s (the navigator is frozen with SIGSTOP first so that it stays silent: a SIGKILLed
///   navigator restarts in about the 300 ms its last command is valid for, which would race the
///   deadman; motor-command's `deadman_stops` counter must rise in its heartbeat, asserted
///   < 1.5 s, measured up to the heartbeat that shows it, so up to 0.1 s late; then the navigator
///   gets its SIGKILL);
/// - motor-command, frozen with SIGSTOP at speed (hung, not dead), is found hung by the
///   supervisor (300 ms without a heartbeat), killed and restarted, and the base begins to stop
///   within the 0.5 s (printed; asserted < 1.5 s): the new driver stops the base before
///   its handshake, then takes over;
/// - and through all of it the robot never collides and still passes the door.
#[test]
fn live_restart_of_every_stage() {
    let _serial = common::serial();
    let mut p = Pipeline::start("rst");
    p.wait_for(
        "the first heartbeat of every process",
        Duration::from_secs(60),
        |p| {
            common::PIPELINE
                .iter()
                .all(|n| p.pid_of(n).is_some())
                .then_some(())
        },
    );
    p.wait_for(
        "the robot to move (ground truth v > 0.1 m/s)",
        Duration::from_secs(90),
        |p| p.moving().then_some(()),
    );
    println!(
        "e2e: robot moving {:.1} s after the start",
        secs(p.started.elapsed())
    );

    let mut restarts = Vec::new();
    let mut outputs = Vec::new();
    let mut deadman = None;
    let mut hang = None;
    let mut last_kill: Option<Instant> = None;
    for name in STAGES {
        if let Some(t) = last_kill {
            p.idle(SPACING.saturating_sub(t.elapsed()));
        }
        if p.passed_door.is_none() && !p.wait_soft(Duration::from_secs(20), |p| p.moving()) {
            println!("e2e: the robot is not moving before killing {name}; killing anyway");
        }
        // The pid is taken right before the signal, so it is the instance running now.
        let current = |p: &Pipeline| p.pid_of(name).expect("a heartbeat of the process");
        match name {
            "door-relocation" => {
                // Something worth resuming: a tracked door the laser has corrected at least
                // once (usually about 15-25 s into the run), so that a restart from vision's
                // observation could not pass for a resumption. On a slow run, a tracked door with a
                // planar scan behind it has to do.
                let tracked = |min_relocations: u32| {
                    move |p: &Pipeline| {
                        p.estimates.last().is_some_and(|(_, e)| {
                            e.status() != Some(DoorStatus::Unknown)
                                && e.planar_scans > 0
                                && e.relocations >= min_relocations
                        })
                    }
                };
                if !p.wait_soft(Duration::from_secs(45), tracked(1)) {
                    println!(
                        "NOTE: no relocation yet; killing door-relocation with a predicted door"
                    );
                    p.wait_for(
                        "a tracked door estimate with a planar scan",
                        Duration::from_secs(30),
                        |p| tracked(0)(p).then_some(()),
                    );
                }
                let resumed_before = p
                    .log_text()
                    .matches("resumed the saved tracker state")
                    .count();
                let v = speed(&p);
                let old_pid = current(&p);
                let kill_ns = clock::now_ns();
                let (pid, dt, t_kill) = kill_and_wait_restart(&mut p, name, old_pid);
                restarts.push((name, old_pid, pid, dt, v, secs(t_kill - p.started)));
                check_resumption(&mut p, kill_ns, resumed_before);
                outputs.push(None);
            }
            "navigator" => {
                let dm = |p: &Pipeline| {
                    p.last_beat("motor-command")
                        .and_then(|(_, hb)| counter(hb, "deadman_stops"))
                        .expect("motor-command's deadman_stops counter")
                };
                let before = dm(&p);
                let v = speed(&p);
                let old_pid = current(&p);
                p.assert_ours(old_pid, name);
                let t_stop = Instant::now();
                signal(old_pid, Signal::SIGSTOP);
                let dt_deadman = p.wait_for(
                    "motor-command's deadman stop while the navigator is frozen",
                    Duration::from_secs(10),
                    |p| {
                        let (t, hb) = p.last_beat("motor-command")?;
                        (*t >= t_stop && counter(hb, "deadman_stops")? > before)
                            .then(|| t.duration_since(t_stop))
                    },
                );
                // The SIGKILL follows at once: a longer freeze would only test the supervisor's
                // hang detection (2 s), which is not the point here.
                let v_deadman = speed(&p);
                deadman = Some((dt_deadman, v, v_deadman, before, dm(&p)));
                let (pid, dt, t_kill) = kill_and_wait_restart(&mut p, name, old_pid);
                restarts.push((name, old_pid, pid, dt, v, secs(t_kill - p.started)));
                outputs.push(wait_output(&mut p, name, pid, t_kill));
            }
            "motor-command" => {
                // Hung, not killed: the supervisor finds it hung (no heartbeat for 300 ms),
                // kills it and restarts it, and the new instance's first act stops the base.
                let v = speed(&p);
                let old_pid = current(&p);
                p.assert_ours(old_pid, name);
                let t_stop = Instant::now();
                signal(old_pid, Signal::SIGSTOP);
                let (pid, at) = p.wait_for(
                    "a heartbeat of a new motor-command after the hang",
                    Duration::from_secs(30),
                    |p| {
                        first_beat_since(p, t_stop, |hb| {
                            hb.process_name() == name && hb.pid != old_pid
                        })
                    },
                );
                // The base obeys a stop: it decelerates (by 0.03 m/s, a third of the 0.1 s
                // truth period at 0.5 m/s^2, beyond its noise) or is at rest. It does not stay
                // at rest: the new driver's handshake follows and the navigator's commands
                // resume.
                let stopping = p.wait_for(
                    "the base stopping after motor-command hung",
                    Duration::from_secs(10),
                    |p| {
                        p.truths
                            .iter()
                            .filter(|(t, _)| *t >= t_stop)
                            .find(|(_, g)| {
                                g.v_mps.abs() < (v.abs() - 0.03).max(0.01)
                                    || (g.v_mps.abs() < 0.01 && g.w_radps.abs() < 0.02)
                            })
                            .map(|(t, _)| t.duration_since(t_stop))
                    },
                );
                hang = Some((stopping, v));
                restarts.push((
                    name,
                    old_pid,
                    pid,
                    at.duration_since(t_stop),
                    v,
                    secs(t_stop - p.started),
                ));
                outputs.push(wait_output(&mut p, name, pid, t_stop));
            }
            _ => {
                let v = speed(&p);
                let old_pid = current(&p);
                let (pid, dt, t_kill) = kill_and_wait_restart(&mut p, name, old_pid);
                restarts.push((name, old_pid, pid, dt, v, secs(t_kill - p.started)));
                outputs.push(wait_output(&mut p, name, pid, t_kill));
            }
        }
        last_kill = Some(Instant::now());
    }

    let passed = p.wait_for(
        "the robot to pass the door (GroundTruth PASSED_DOOR)",
        common::WATCHDOG,
        |p| p.passed_door,
    );
    assert!(!p.collision, "collision; log tail:\n{}", p.log_tail(80));

    println!("\n== live restart ({})", p.ns);
    for ((name, old, new, dt, v, at), out) in restarts.iter().zip(&outputs) {
        let out = out.map_or("resumption checked".to_owned(), |d| {
            format!("first output {:6.3} s", secs(d))
        });
        println!(
            "{name:16} pid {old:>7} -> {new:>7}  kill to first heartbeat {:6.3} s, {out}  (killed at {at:5.1} s, v {v:.2} m/s)",
            secs(*dt)
        );
    }
    let (dt_deadman, v_nav, v_deadman, before, after) = deadman.expect("the navigator was stopped");
    println!(
        "deadman          navigator silent to deadman_stops {before} -> {after}: {:.3} s (true v {v_nav:.2} m/s when frozen, {v_deadman:.2} m/s then)",
        secs(dt_deadman)
    );
    let (dt_stop, v_hang) = hang.expect("motor-command was hung");
    println!(
        "hung driver      motor-command frozen at {v_hang:.2} m/s to the base decelerating: {:.3} s",
        secs(dt_stop)
    );
    println!(
        "passed the door  {:.1} s after the start",
        secs(passed.duration_since(p.started))
    );

    // Restarts the test did not cause: a hung kill under load is reported, a crash fails.
    let killed: Vec<String> = restarts
        .iter()
        .map(|(_, old, _, _, _, _)| format!(" pid={old} "))
        .collect();
    let log = p.log_text();
    let unexpected: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("process ended") && !killed.iter().any(|k| l.contains(k.as_str())))
        .collect();
    for line in &unexpected {
        println!("NOTE: a restart the test did not cause: {line}");
    }
    let crashes: Vec<&&str> = unexpected.iter().filter(|l| !l.contains("hung:")).collect();
    assert!(
        crashes.is_empty(),
        "processes ended on their own during the run:\n{}",
        crashes
            .iter()
            .map(|l| l.to_string())
            .collect::<Vec<_>>()
            .join("\n")
    );

    for (name, _, _, dt, _, _) in &restarts {
        if *dt > RESTART_BOUND {
            println!(
                "NOTE: {name} took {:.3} s, over the issue's {:.1} s bound (machine load?)",
                secs(*dt),
                secs(RESTART_BOUND)
            );
        }
        assert!(
            *dt < RESTART_ASSERT,
            "{name} restarted in {:.3} s (issue bound {:.1} s, asserted < {:.1} s)",
            secs(*dt),
            secs(RESTART_BOUND),
            secs(RESTART_ASSERT)
        );
    }
    if dt_deadman > DEADMAN_BOUND {
        println!(
            "NOTE: the deadman took {:.3} s, over the issue's {:.1} s bound",
            secs(dt_deadman),
            secs(DEADMAN_BOUND)
        );
    }
    if dt_stop > HANG_BOUND {
        println!(
            "NOTE: the base began to stop {:.3} s after motor-command hung, over the issue's {:.1} s",
            secs(dt_stop),
            secs(HANG_BOUND)
        );
    }
    assert!(
        dt_stop < HANG_ASSERT,
        "the base began to stop {:.3} s after motor-command hung (issue bound {:.1} s, asserted < {:.1} s)",
        secs(dt_stop),
        secs(HANG_BOUND),
        secs(HANG_ASSERT)
    );
    assert!(
        dt_deadman < DEADMAN_ASSERT,
        "deadman stop {:.3} s after the navigator went silent (issue bound {:.1} s, asserted < {:.1} s)",
        secs(dt_deadman),
        secs(DEADMAN_BOUND),
        secs(DEADMAN_ASSERT)
    );
}

/// The first estimate of the new door-relocation continues the last one of the old.
fn check_resumption(p: &mut Pipeline, kill_ns: u64, resumed_before: usize) {
    // Published 50 ms after the SIGKILL: the old instance cannot have sent it.
    let (_, first) = p.wait_for(
        "the first door estimate of the new door-relocation",
        Duration::from_secs(20),
        |p| {
            p.estimates
                .iter()
                .find(|(_, e)| published_ns(e) > kill_ns + 50_000_000)
                .copied()
        },
    );
    let (_, last) = *p
        .estimates
        .iter()
        .rev()
        .find(|(_, e)| published_ns(e) < kill_ns)
        .expect("an estimate before the kill");
    let status = |e: &ipc_types::DoorEstimate| e.status().map_or("?".into(), |s| format!("{s:?}"));
    assert_ne!(
        first.status(),
        Some(DoorStatus::Unknown),
        "door-relocation restarted without its tracker (status Unknown); last before the kill: {} planar {} relocations {}; log tail:\n{}",
        status(&last),
        last.planar_scans,
        last.relocations,
        p.log_tail(60)
    );
    let before = p
        .door_in_world(&last)
        .expect("ground truth before the kill");
    let after = p
        .door_in_world(&first)
        .expect("ground truth after the restart");
    let jump = ((after.x - before.x).powi(2) + (after.y - before.y).powi(2)).sqrt();
    println!(
        "door-relocation  resumed, first estimate {:.3} s after the kill: planar {} -> {}, relocations {} -> {}, status {} -> {}, door (world) ({:.3}, {:.3}) -> ({:.3}, {:.3}): {:.3} m apart",
        clock::seconds_between(kill_ns, published_ns(&first)),
        last.planar_scans,
        first.planar_scans,
        last.relocations,
        first.relocations,
        status(&last),
        status(&first),
        before.x,
        before.y,
        after.x,
        after.y,
        jump
    );
    assert!(
        first.planar_scans >= last.planar_scans && first.relocations >= last.relocations,
        "counters went back: planar {} -> {}, relocations {} -> {}",
        last.planar_scans,
        first.planar_scans,
        last.relocations,
        first.relocations
    );
    assert!(
        jump < RESUME_TOLERANCE_M,
        "the resumed door is {jump:.3} m from the last one before the kill (tolerance {RESUME_TOLERANCE_M} m)"
    );
    // The state it resumed from is the run's own, under the test's ROBOT_STATE_DIR.
    let saved = p
        .state_dir
        .path()
        .join(&p.ns)
        .join("door-relocation")
        .join("tracker.json");
    assert!(
        saved.is_file(),
        "no saved tracker state at {}",
        saved.display()
    );
    // The process says so in its log (the supervisor's log carries its children's).
    let logged = p.wait_soft(Duration::from_secs(5), |p| {
        p.log_text()
            .matches("resumed the saved tracker state")
            .count()
            > resumed_before
    });
    assert!(
        logged,
        "door-relocation did not log \"resumed the saved tracker state\"; log tail:\n{}",
        p.log_tail(60)
    );
}

/// Files under `root` whose name or (for files up to 1 MiB) content mentions `needle`.
///
/// With `node_contents` false, files of iceoryx2's `nodes` folder are checked by name only:
/// iceoryx2 tells a live node from a dead one by a POSIX record lock on a file there, and POSIX
/// drops every lock a process holds on a file when that process closes any descriptor of it. So
/// reading the files of this process's own (observer) node would make it look dead, and the
/// supervisor's clean-up would then remove its ports under it.
fn files_mentioning(root: &Path, needle: &str, node_contents: bool) -> Vec<String> {
    let mut found = Vec::new();
    let mut stack = vec![root.to_owned()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            let Ok(meta) = entry.metadata() else { continue };
            if meta.is_dir() {
                stack.push(path);
                continue;
            }
            let named = path.to_string_lossy().contains(needle);
            let is_node_file = path.components().any(|c| c.as_os_str() == "nodes");
            let inside = (node_contents || !is_node_file)
                && meta.len() <= 1 << 20
                && std::fs::read(&path)
                    .is_ok_and(|bytes| bytes.windows(needle.len()).any(|w| w == needle.as_bytes()));
            if named || inside {
                found.push(path.display().to_string());
            }
        }
    }
    found
}

/// iceoryx2 services and nodes of the namespace (`NS/...` services, `NS-...` nodes).
fn iceoryx2_leftovers(ns: &str) -> (Vec<String>, Vec<String>) {
    let config = Config::global_config();
    let mut services = Vec::new();
    Ipc::list(config, |s| {
        let name = s.static_details.name().as_str();
        if name.starts_with(&format!("{ns}/")) {
            services.push(name.to_owned());
        }
        CallbackProgression::Continue
    })
    .expect("listing the iceoryx2 services");
    let mut nodes = Vec::new();
    Node::<Ipc>::list(config, |state| {
        let (kind, details) = match &state {
            NodeState::Alive(v) => ("alive", v.details().clone()),
            NodeState::Dead(v) => ("dead", v.details().clone()),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {
                return CallbackProgression::Continue;
            }
        };
        if let Some(d) = details
            && d.name().as_str().starts_with(&format!("{ns}-"))
        {
            nodes.push(format!(
                "{} ({kind}, pid {:?})",
                d.name().as_str(),
                d.process_id()
            ));
        }
        CallbackProgression::Continue
    })
    .expect("listing the iceoryx2 nodes");
    (services, nodes)
}

/// SIGTERM to the supervisor mid-run stops everything cleanly.
///
/// Proves, with the real binaries under the supervisor on `deploy/sim.toml`, while the robot
/// drives:
/// - the supervisor and every child (pids from their heartbeats; `kill(pid, 0)` on each) are gone
///   within the 2 s of the SIGTERM (measured and printed; asserted < 4 s), the supervisor
///   with exit code 0;
/// - the base is stopped: motor-command logs "base stopped, motors disabled, connection closed"
///   and its last heartbeat says `stopping` (it sends zero velocity, `ENABLE 0` and `CLOSE`
///   before that beat). The simulator's last ground-truth speed is printed, not asserted:
///   robot-sim is stopped last, but only about 0.1 s after motor-command, usually before its next
///   10 Hz sample could show the base slowing down;
/// - nothing of the run stays in iceoryx2: once the test has dropped its own ports and node,
///   `Service::list` shows no service named `NS/...` and `Node::list` no node `NS-...`, alive or
///   dead; and no file under `/dev/shm` or `/tmp/iceoryx2` mentions the namespace, in its name
///   or its content. iceoryx2 0.10 names those files by hashes (services by the hash of their
///   name, nodes by their id), so no file name ever shows the namespace; but a service's static
///   config under `/tmp/iceoryx2/services` holds its name in plain text (and a node's details its
///   name), so the content check does see the run's files: the test prints how many mentioned
///   the namespace while the pipeline ran (19 to 27 here). The service and node lists stay the
///   authoritative check.
#[test]
fn sigterm_to_the_supervisor_stops_everything_cleanly() {
    let _serial = common::serial();
    let mut p = Pipeline::start("term");
    p.wait_for(
        "the first heartbeat of every process",
        Duration::from_secs(60),
        |p| {
            common::PIPELINE
                .iter()
                .all(|n| p.pid_of(n).is_some())
                .then_some(())
        },
    );
    p.wait_for(
        "the robot to move (ground truth v > 0.1 m/s)",
        Duration::from_secs(90),
        |p| p.moving().then_some(()),
    );
    p.idle(Duration::from_secs(1));
    let roots = [Path::new("/dev/shm"), Path::new("/tmp/iceoryx2")];
    let mentioned_running: usize = roots
        .iter()
        .map(|r| files_mentioning(r, &p.ns, false).len())
        .sum();
    let (services_running, nodes_running) = iceoryx2_leftovers(&p.ns);

    let sup_pid = p.child.id();
    let children: Vec<(String, u32)> = common::PIPELINE
        .iter()
        .map(|n| (n.to_string(), p.pid_of(n).expect("a heartbeat")))
        .collect();
    let v_at_term = p.last_truth().map_or(0.0, |g| g.v_mps);
    let t0 = Instant::now();
    signal(sup_pid, Signal::SIGTERM);
    let mut exit = None;
    let shutdown = loop {
        p.poll();
        if exit.is_none() {
            exit = p.child.try_wait().expect("waitpid on the supervisor");
        }
        if exit.is_some() && children.iter().all(|(_, pid)| !alive(*pid)) {
            break t0.elapsed();
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "still running 30 s after SIGTERM: supervisor {}, {:?}; log tail:\n{}",
            if exit.is_some() { "exited" } else { "alive" },
            children
                .iter()
                .filter(|(_, pid)| alive(*pid))
                .collect::<Vec<_>>(),
            p.log_tail(60)
        );
        std::thread::sleep(Duration::from_millis(1));
    };
    p.poll();
    let status = exit.expect("the supervisor's exit status");
    let mc_pid = children
        .iter()
        .find(|(n, _)| n == "motor-command")
        .map(|(_, pid)| *pid)
        .expect("motor-command's pid");
    let mc_last = p
        .beats
        .iter()
        .rev()
        .find(|(_, hb)| hb.pid == mc_pid)
        .map(|(_, hb)| *hb)
        .expect("a heartbeat of motor-command");
    let v_last = p.last_truth().map_or(f64::NAN, |g| g.v_mps);

    p.drop_observer();
    let mut leftovers = iceoryx2_leftovers(&p.ns);
    let t_list = Instant::now();
    while (!leftovers.0.is_empty() || !leftovers.1.is_empty())
        && t_list.elapsed() < Duration::from_secs(2)
    {
        std::thread::sleep(Duration::from_millis(50));
        leftovers = iceoryx2_leftovers(&p.ns);
    }
    let files: Vec<String> = roots
        .iter()
        .flat_map(|r| files_mentioning(r, &p.ns, true))
        .collect();

    println!("\n== SIGTERM to the supervisor ({})", p.ns);
    println!(
        "shutdown         {:.3} s from SIGTERM until the supervisor ({status}) and {} children were gone",
        secs(shutdown),
        children.len()
    );
    println!(
        "base             motor-command's last heartbeat: {} ({}); ground truth v {v_at_term:.3} m/s at SIGTERM, last {v_last:.3} m/s",
        mc_last.state().map_or("?", |s| s.name()),
        mc_last.reason_text()
    );
    println!(
        "iceoryx2         while running: {} services, {} nodes of the namespace, {mentioned_running} files mentioning it; after: {} services, {} nodes, {} files",
        services_running.len(),
        nodes_running.len(),
        leftovers.0.len(),
        leftovers.1.len(),
        files.len()
    );

    assert!(
        status.success(),
        "the supervisor exited with {status}; log tail:\n{}",
        p.log_tail(60)
    );
    if shutdown > SHUTDOWN_BOUND {
        println!(
            "NOTE: the shutdown took {:.3} s, over the issue's {:.1} s bound",
            secs(shutdown),
            secs(SHUTDOWN_BOUND)
        );
    }
    assert!(
        shutdown < SHUTDOWN_ASSERT,
        "everything stopped {:.3} s after SIGTERM (issue bound {:.1} s, asserted < {:.1} s); log tail:\n{}",
        secs(shutdown),
        secs(SHUTDOWN_BOUND),
        secs(SHUTDOWN_ASSERT),
        p.log_tail(60)
    );
    assert!(
        p.log_text()
            .contains("base stopped, motors disabled, connection closed"),
        "motor-command did not log that it stopped the base; log tail:\n{}",
        p.log_tail(60)
    );
    assert_eq!(
        mc_last.state(),
        Some(ProcessState::Stopping),
        "motor-command's last heartbeat is not `stopping` (it did not stop the base?); log tail:\n{}",
        p.log_tail(60)
    );
    assert!(
        !services_running.is_empty() && !nodes_running.is_empty(),
        "the listing saw nothing of the namespace while it ran: the leftover check would prove nothing"
    );
    assert!(
        leftovers.0.is_empty() && leftovers.1.is_empty(),
        "iceoryx2 resources of the run left behind: services {:?}, nodes {:?}",
        leftovers.0,
        leftovers.1
    );
    assert!(
        files.is_empty(),
        "files mentioning the namespace left behind: {files:?}"
    );
}
