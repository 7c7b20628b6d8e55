//! `robotctl mission`: watches a running pipeline until the robot has passed the door (or
//! failed: a collision, the navigator giving up its search for a door, standing before a
//! closed door for [`CLOSED_DOOR_S`], the timeout), streaming a readable progress log, then
//! prints and writes the summary of the run:
//! passed or not, time, planar scans and relocations, the door estimate's error against the
//! simulator's ground truth, and the control loop's latency and period jitter from the trace
//! stamps, the longest gap between two commands, and every process's heartbeat counters (the
//! faults each saw, summed over its restarts). Exit 0 only on success.

use crate::latency::{Latency, LatencyHistogram, PERIOD_NS};
use anyhow::{Context as _, Result, bail};
use ipc_types::{
    DoorEstimate, DoorStatus, GroundTruth, Heartbeat, MotorCommand, Stage, TraceEvent,
};
use runtime::{Context, Subscriber, wait_once};
use stages::navigator::StopReason;
use stages::poses::pose2;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Success needs the robot to stand this close to its goal beyond the door (m), as its door
/// estimate places the goal: the navigator stops within `goal_tolerance_m` (0.15) of it. A robot
/// stopped for another reason just past the door line (a deadman stop) is 1 m short.
pub const GOAL_REACHED_M: f64 = 0.4;

/// A navigator stopped this long before a door it reports closed ends the mission.
pub const CLOSED_DOOR_S: f64 = 5.0;

#[derive(Debug, clap::Args)]
pub struct MissionArgs {
    /// Give up (failure) after this many seconds.
    #[arg(long, default_value_t = 180.0, value_name = "SECONDS", value_parser = crate::seconds)]
    pub timeout: f64,
    /// Write the summary as JSON here.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Seconds between two progress lines.
    #[arg(long, default_value_t = 5.0, value_name = "SECONDS", value_parser = crate::seconds)]
    pub progress: f64,
}

#[derive(Debug, Default, serde::Serialize)]
pub struct MissionSummary {
    pub success: bool,
    pub passed_door: bool,
    pub collision: bool,
    pub reason: String,
    /// Simulated seconds from the first command to the door line, and to the end.
    pub time_to_door_s: Option<f64>,
    pub time_s: f64,
    pub planar_scans: u32,
    pub relocations: u32,
    /// Distance to the goal in the robot's door estimate when the run ended, m.
    pub goal_distance_m: Option<f64>,
    /// Estimated vs true door position when the robot crossed the door line.
    pub door_error_m: Option<f64>,
    /// Laser scan read (lidar-stream `acquired`) to motor command published (navigator).
    pub latency_scan_to_command: Latency,
    /// Deviation of command-to-command intervals from the 100 ms period.
    pub period_jitter: Latency,
    /// Longest time between two motor commands (published stamps), ms.
    pub max_command_gap_ms: Option<f64>,
    /// Every heartbeat counter of every process that was not 0 at the end, summed over the
    /// process's restarts (a restarted process counts from 0 again): the faults it saw.
    pub counters: BTreeMap<String, BTreeMap<String, u64>>,
}

/// Heartbeat counters summed over restarts: a counter that goes down is a new process.
#[derive(Debug, Default)]
struct Counters {
    /// Per process and counter: (sum of earlier instances' last values, last value).
    seen: BTreeMap<String, BTreeMap<String, (u64, u64)>>,
}

impl Counters {
    fn observe(&mut self, b: &Heartbeat) {
        let process = self.seen.entry(b.process_name()).or_default();
        for (name, value) in b.counters() {
            let (base, last) = process.entry(name).or_default();
            if value < *last {
                *base += *last;
            }
            *last = value;
        }
    }

    fn totals(&self) -> BTreeMap<String, BTreeMap<String, u64>> {
        self.seen
            .iter()
            .map(|(p, c)| {
                let c: BTreeMap<String, u64> = c
                    .iter()
                    .map(|(n, (base, last))| (n.clone(), base + last))
                    .filter(|(_, v)| *v > 0)
                    .collect();
                (p.clone(), c)
            })
            .filter(|(_, c)| !c.is_empty())
            .collect()
    }
}

pub fn run(ctx: &Context, args: &MissionArgs) -> Result<()> {
    let truth = Subscriber::<GroundTruth>::new(ctx)?;
    let estimates = Subscriber::<DoorEstimate>::new(ctx)?;
    let commands = Subscriber::<MotorCommand>::new(ctx)?;
    let beats = Subscriber::<Heartbeat>::new(ctx)?;
    let waitset = ctx.waitset()?;
    let _tick = waitset
        .attach_interval(Duration::from_millis(50))
        .map_err(|e| anyhow::anyhow!("attaching an interval to the WaitSet: {e:?}"))?;

    let mut latency = LatencyHistogram::new()?;
    let mut jitter = LatencyHistogram::new()?;
    let mut summary = MissionSummary::default();
    let mut last_truth: Option<GroundTruth> = None;
    let mut last_estimate: Option<DoorEstimate> = None;
    let mut last_command_ns: Option<u64> = None;
    let mut states: BTreeMap<String, String> = BTreeMap::new();
    let mut counters = Counters::default();
    let mut max_gap_ns = None::<u64>;
    let mut still_since: Option<Instant> = None;
    let mut closed_since: Option<Instant> = None;
    let mut navigator_reason = String::new();
    let start = Instant::now();
    let mut next_progress = Duration::ZERO;
    println!(
        "mission: watching namespace {} (timeout {:.0} s)",
        ctx.namespace(),
        args.timeout
    );

    let reason = loop {
        if ctx.shutdown().requested() {
            break "interrupted".to_owned();
        }
        if start.elapsed().as_secs_f64() > args.timeout {
            break format!("timeout after {:.0} s", args.timeout);
        }
        wait_once(&waitset, Duration::from_millis(100), |_| {})?;
        while let Some(b) = beats.receive()? {
            let b = b.payload();
            counters.observe(b);
            let state = b.state().map_or("?", |s| s.name()).to_owned();
            let line = if b.reason_text().is_empty() {
                state
            } else {
                format!("{state} ({})", b.reason_text())
            };
            let name = b.process_name();
            if name == "navigator" {
                navigator_reason = b.reason_text();
            }
            if states.get(&name) != Some(&line) {
                println!("[{:6.1} s] {name}: {line}", start.elapsed().as_secs_f64());
                states.insert(name, line);
            }
        }
        if let Some(e) = estimates.latest()? {
            last_estimate = Some(*e.payload());
        }
        while let Some(c) = commands.receive()? {
            let h = &c.payload().header;
            if let (Some(acq), Some(pubd)) = (
                h.find(Stage::LidarStream, TraceEvent::Acquired),
                h.find(Stage::Navigator, TraceEvent::Published),
            ) {
                latency.record_ns(pubd.saturating_sub(acq));
            }
            if let Some(pubd) = h.find(Stage::Navigator, TraceEvent::Published) {
                if let Some(prev) = last_command_ns {
                    let gap = pubd.saturating_sub(prev);
                    jitter.record_ns(gap.abs_diff(PERIOD_NS));
                    max_gap_ns = max_gap_ns.max(Some(gap));
                }
                last_command_ns = Some(pubd);
            }
        }
        while let Some(g) = truth.receive()? {
            let g = *g.payload();
            if g.flags & GroundTruth::COLLISION != 0 {
                summary.collision = true;
            }
            if g.flags & GroundTruth::PASSED_DOOR != 0 && !summary.passed_door {
                summary.passed_door = true;
                summary.time_to_door_s = Some(g.sim_time_ns as f64 * 1e-9);
                if let Some(e) = &last_estimate {
                    let est = pose2(&g.robot_in_world).compose(&pose2(&e.door_in_robot));
                    let door = pose2(&g.door_in_world);
                    summary.door_error_m = Some((est.position() - door.position()).norm());
                }
                println!(
                    "[{:6.1} s] the robot crossed the door line at t = {:.1} s (door estimate error {})",
                    start.elapsed().as_secs_f64(),
                    g.sim_time_ns as f64 * 1e-9,
                    summary
                        .door_error_m
                        .map_or("unknown".into(), |e| format!("{e:.3} m"))
                );
            }
            last_truth = Some(g);
        }
        if summary.collision {
            break "collision".to_owned();
        }
        if navigator_reason.starts_with(StopReason::NO_DOOR_FOUND) {
            break navigator_reason.trim_start_matches("stopped: ").to_owned();
        }
        if navigator_reason == StopReason::DoorClosed.to_string() {
            let since = *closed_since.get_or_insert_with(Instant::now);
            if since.elapsed().as_secs_f64() >= CLOSED_DOOR_S {
                break "door closed".to_owned();
            }
        } else {
            closed_since = None;
        }
        let Some(g) = &last_truth else { continue };
        summary.time_s = g.sim_time_ns as f64 * 1e-9;
        if start.elapsed() >= next_progress {
            next_progress += Duration::from_secs_f64(args.progress.max(0.5));
            let (status, reloc, planar) =
                last_estimate.as_ref().map_or(("none".into(), 0, 0), |e| {
                    (
                        e.status()
                            .map_or("?".into(), |s| format!("{s:?}").to_lowercase()),
                        e.relocations,
                        e.planar_scans,
                    )
                });
            println!(
                "[{:6.1} s] t = {:5.1} s  robot ({:5.2}, {:5.2}) m  v {:4.2} m/s  door {status}  relocations {reloc}/{planar}",
                start.elapsed().as_secs_f64(),
                summary.time_s,
                g.robot_in_world.x_m,
                g.robot_in_world.y_m,
                g.v_mps
            );
        }
        // Done once the robot has passed the door and stands still at its goal.
        // Only an estimate the navigator drives to has a goal (not unknown, closed or lost).
        summary.goal_distance_m = last_estimate
            .filter(|e| matches!(e.status(), Some(DoorStatus::Predicted | DoorStatus::Open)))
            .map(|e| pose2(&e.goal_in_robot).position().norm());
        let at_goal = summary.goal_distance_m.is_some_and(|d| d <= GOAL_REACHED_M);
        if summary.passed_door && at_goal && g.v_mps.abs() < 0.01 && g.w_radps.abs() < 0.02 {
            let since = *still_since.get_or_insert_with(Instant::now);
            if since.elapsed() > Duration::from_secs(1) {
                summary.success = true;
                break "passed the door and reached the goal".to_owned();
            }
        } else {
            still_since = None;
        }
    };
    if let Some(e) = &last_estimate {
        summary.planar_scans = e.planar_scans;
        summary.relocations = e.relocations;
    }
    summary.reason = reason;
    summary.latency_scan_to_command = latency.summary();
    summary.period_jitter = jitter.summary();
    summary.max_command_gap_ms = max_gap_ns.map(|g| g as f64 * 1e-6);
    summary.counters = counters.totals();

    let s = &summary;
    println!("\n== mission summary ({})", ctx.namespace());
    println!(
        "result                  {}",
        if s.success { "SUCCESS" } else { "FAILURE" }
    );
    println!("reason                  {}", s.reason);
    println!("passed the door         {}", s.passed_door);
    println!(
        "goal distance           {}",
        s.goal_distance_m
            .map_or("-".into(), |d| format!("{d:.2} m (estimated)"))
    );
    println!(
        "time                    {:.1} s (door line at {})",
        s.time_s,
        s.time_to_door_s.map_or("-".into(), |t| format!("{t:.1} s"))
    );
    println!("planar scans            {}", s.planar_scans);
    println!("relocations             {}", s.relocations);
    println!(
        "door estimate error     {}",
        s.door_error_m.map_or("-".into(), |e| format!("{e:.3} m"))
    );
    let l = &s.latency_scan_to_command;
    println!(
        "scan read -> command    p50 {:.0} us  p99 {:.0} us  max {:.0} us  ({} commands)",
        l.p50_us, l.p99_us, l.max_us, l.count
    );
    let j = &s.period_jitter;
    println!(
        "period jitter (100 ms)  p50 {:.0} us  p99 {:.0} us  max {:.0} us",
        j.p50_us, j.p99_us, j.max_us
    );
    println!(
        "longest command gap     {}",
        s.max_command_gap_ms
            .map_or("-".into(), |g| format!("{g:.0} ms"))
    );
    println!("counters (over restarts)");
    for (process, c) in &s.counters {
        let list: Vec<String> = c.iter().map(|(n, v)| format!("{n} {v}")).collect();
        println!("  {process:<20} {}", list.join(", "));
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&summary)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
        println!("summary written to {}", path.display());
    }
    if summary.success {
        Ok(())
    } else {
        bail!("mission failed: {}", summary.reason)
    }
}
