//! `navigator`: reactive potential-field navigation through the door (DESIGN.md section 5,
//! "Navigation") as a process around [`stages::navigator::Pilot`] (what the stage decides,
//! and why it stops, is documented there).
//!
//! Triggered by `scan/sectors` ([`SectorScan`], 10 Hz) with a deadline (`deadline_ms`, default
//! 150 ms). On every wake it hands the newest `door/estimate` ([`DoorEstimate`], 10 Hz) and
//! `odometry` ([`Odometry`], 10 Hz) and every `door/vision` verdict ([`DoorObservation`], per
//! camera frame: the search waits for still frames) to the pilot, then the newest scan, and
//! publishes the cycle's `motor/command` ([`MotorCommand`]) with the scan's trace plus this
//! stage's `received` and `published` stamps.
//!
//! A scan the pilot finds older than the deadline when it arrives is counted (`stale_scans`,
//! logged at powers of two) and not driven on: the deadline runs on. A missed deadline
//! publishes the pilot's stop at once (`missed_deadlines`). Each stop reason is logged when it
//! first appears and shown in the heartbeat; invalid inputs are dropped by the subscribers and
//! counted as `bad_input`. motor-command's deadman stops the base anyway once a command
//! expires, so a dead navigator never leaves the robot driving.
//!
//! The navigator keeps no state file: a restart while searching begins the search anew (its
//! `give_up_s` included); a door known to door-relocation is driven to at once.
#![forbid(unsafe_code)]

pub use stages::navigator::{Config, Decision, OnSectors, Outcome, Pilot, StopReason};

use anyhow::anyhow;
use ipc_types::{
    DoorEstimate, DoorObservation, MotorCommand, Odometry, ProcessState, SectorScan, Stage, Topic,
};
use runtime::{
    Context, Deadline, Health, Namespace, Publisher, Shutdown, Subscriber, clock, wait_once,
};

pub const PROCESS: &str = "navigator";

use runtime::tap::events::{DEADLINE as DEADLINE_EVENT, STOP as STOP_EVENT};

pub fn run(cfg: Config, namespace: Namespace, shutdown: Shutdown) -> anyhow::Result<()> {
    let ctx = Context::new(namespace, PROCESS, Some(Stage::Navigator), shutdown)?;
    let sectors = Subscriber::<SectorScan>::new(&ctx)?;
    let estimates = Subscriber::<DoorEstimate>::new(&ctx)?;
    let odometry = Subscriber::<Odometry>::new(&ctx)?;
    // Not attached to the WaitSet: the verdicts matter at the next scan only.
    let verdicts = Subscriber::<DoorObservation>::new(&ctx)?;
    let mut commands = Publisher::<MotorCommand>::new(&ctx)?;
    let mut health = Health::new(&ctx)?;
    let waitset = ctx.waitset()?;
    let attach_err = |s: &str, e| anyhow!("attaching {s} to the WaitSet: {e:?}");
    let _scan_guard = waitset
        .attach_notification(sectors.listener())
        .map_err(|e| attach_err(sectors.service(), e))?;
    let _estimate_guard = waitset
        .attach_notification(estimates.listener())
        .map_err(|e| attach_err(estimates.service(), e))?;
    let _odometry_guard = waitset
        .attach_notification(odometry.listener())
        .map_err(|e| attach_err(odometry.service(), e))?;
    let mut pilot = Pilot::new(&cfg);
    let mut last_reason: Option<Outcome> = None;
    health.ready()?;
    tracing::info!(namespace = %ctx.namespace(), deadline_ms = cfg.deadline_ms, "navigator running");

    let mut deadline = Deadline::new(cfg.deadline(), clock::now_ns());
    // The first pass does not wait: the topics' history is there at once, so a restarted
    // navigator commands on the last `scan/sectors` it holds rather than waiting for the next one.
    let mut first = true;
    while !ctx.shutdown().requested() {
        if !std::mem::take(&mut first) {
            let timeout = deadline.remaining(clock::now_ns()).min(Health::PERIOD);
            wait_once(&waitset, timeout, |_| {})?;
        }
        if let Some(e) = estimates.latest()? {
            ctx.tap_input(clock::now_ns(), e.payload());
            pilot.on_estimate(e.payload());
        }
        if let Some(o) = odometry.latest()? {
            ctx.tap_input(clock::now_ns(), o.payload());
            pilot.on_odometry(o.payload());
        }
        while let Some(v) = verdicts.receive()? {
            ctx.tap_input(clock::now_ns(), v.payload());
            pilot.on_observation(v.payload());
        }
        if let Some(scan) = sectors.latest()? {
            let received = clock::now_ns();
            let scan = scan.payload();
            ctx.tap_input(received, scan);
            match pilot.on_sectors(received, scan) {
                OnSectors::Command(c) => {
                    deadline.met(received);
                    commands.send(|m| c.fill(m))?;
                    report(&mut health, c.decision.outcome, &mut last_reason);
                }
                OnSectors::Stale { age_ns } => {
                    health.count("stale_scans", 1);
                    let total = health.counter("stale_scans");
                    if total.is_power_of_two() {
                        tracing::warn!(
                            age_ms = age_ns / 1_000_000,
                            total,
                            "scan/sectors older than the deadline: ignored"
                        );
                    }
                }
            }
        }
        let now = clock::now_ns();
        if deadline.missed(now) {
            ctx.tap_event(now, DEADLINE_EVENT, &[]);
            let stop = pilot.on_missed_deadline(now);
            commands.send(|m| stop.fill(m))?;
            health.missed_deadline(SectorScan::SERVICE);
            report(
                &mut health,
                Outcome::Stopped(StopReason::MissedDeadline),
                &mut last_reason,
            );
        }
        health.set_counter(
            "bad_input",
            sectors.invalid() + estimates.invalid() + odometry.invalid() + verdicts.invalid(),
        );
        health.tick()?;
    }
    // A last stop on the way out; motor-command's deadman would stop the base anyway.
    let now = clock::now_ns();
    ctx.tap_event(now, STOP_EVENT, &[]);
    let stop = pilot.stop(now);
    commands.send(|m| stop.fill(m))?;
    health.stopping("stop signal")?;
    Ok(())
}

/// Heartbeat state and reason of a cycle (counted: `commands` driving or searching, a stop by
/// its reason); a stop or a search step is logged when it first appears.
fn report(health: &mut Health, outcome: Outcome, last: &mut Option<Outcome>) {
    match outcome {
        Outcome::Driving(_) | Outcome::Searching(_) => {
            health.count("commands", 1);
            health.set_state(ProcessState::Running, &outcome.to_string());
            let was_searching = matches!(last, Some(Outcome::Searching(_)));
            if matches!(outcome, Outcome::Searching(_)) && !was_searching {
                tracing::info!("no door to drive to: searching");
            }
        }
        Outcome::Stopped(reason) => {
            if reason != StopReason::MissedDeadline {
                health.count(reason.counter(), 1);
            }
            // On a change, rate limited per reason (1st, 2nd, 4th... time): a noisy input
            // flips between driving and a deadline stop every few cycles.
            let times = health.counter(if reason == StopReason::MissedDeadline {
                "missed_deadlines"
            } else {
                reason.counter()
            });
            if *last != Some(outcome) && times.is_power_of_two() {
                tracing::warn!(reason = %reason, times, "commanding a stop");
            }
            health.set_state(ProcessState::Degraded, &reason.to_string());
        }
    }
    *last = Some(outcome);
}
