//! `scan-correction`: motion correction and multi-scan integration of the laser (DESIGN.md
//! section 5, "Scan correction"), as a process around [`stages::scan_correction::Correction`]
//! (what the stage decides is documented there).
//!
//! Reads:
//! - `lidar/scan` ([`LidarScan`], 10 Hz): the trigger. Waited for with a deadline
//!   (`scan_deadline_ms`, default 150 ms).
//! - `odometry` ([`Odometry`], 10 Hz): drained on every wake before the scans, so a scan is
//!   corrected with every odometry sample that arrived before it.
//!
//! Writes `scan/sectors` ([`SectorScan`], every corrected scan, 10 Hz) and `scan/planar`
//! ([`PlanarScan`], every `planar_every`-th, default 1 Hz), in place in shared memory, with the
//! scan's trace plus this stage's `received` and `published` stamps.
//!
//! A scan the stage does not correct (no odometry, stale odometry, too few returns) is counted
//! by reason (`no_odometry`, `stale_odometry`, `few_returns`, `uncorrectable`), logged (rate
//! limited) and the heartbeat says degraded until scans flow again.
//!
//! Missed deadline (no scan for `scan_deadline_ms`): counted in the heartbeat
//! (`missed_deadlines`), state degraded. Nothing is published, so the navigator's own deadline
//! on `scan/sectors` stops the robot.
//!
//! Invalid samples are dropped by the subscribers, logged, and counted as `bad_input`. No
//! allocation and no file I/O per scan (unless a tap is on, `ROBOT_TAP_DIR`).
#![forbid(unsafe_code)]

pub use stages::scan_correction::{Config, Correction, Skip};

use anyhow::{Context as _, anyhow};
use ipc_types::{LidarScan, Odometry, PlanarScan, ProcessState, SectorScan, Stage, Topic};
use runtime::logging::RateLimited;
use runtime::{
    Context, Deadline, Health, Namespace, Publisher, Shutdown, Subscriber, clock, wait_once,
};

/// The process name: the node, the heartbeat, the state folder.
pub const PROCESS: &str = "scan-correction";

/// Runs the process until SIGTERM, SIGINT or SIGHUP (see the crate documentation).
pub fn run(cfg: Config, namespace: Namespace, shutdown: Shutdown) -> anyhow::Result<()> {
    let ctx = Context::new(namespace, PROCESS, Some(Stage::ScanCorrection), shutdown)?;
    let scans = Subscriber::<LidarScan>::new(&ctx)?;
    let odometry = Subscriber::<Odometry>::new(&ctx)?;
    let mut sectors_out = Publisher::<SectorScan>::new(&ctx)?;
    let mut planar_out = Publisher::<PlanarScan>::new(&ctx)?;
    let mut health = Health::new(&ctx)?;
    let waitset = ctx.waitset()?;
    let _scan_guard = waitset
        .attach_notification(scans.listener())
        .map_err(|e| anyhow!("attaching {} to the WaitSet: {e:?}", scans.service()))?;
    let _odometry_guard = waitset
        .attach_notification(odometry.listener())
        .map_err(|e| anyhow!("attaching {} to the WaitSet: {e:?}", odometry.service()))?;
    let mut correction = Correction::new(&cfg).context("laser config")?;
    let mut skipped = RateLimited::default();
    health.ready()?;
    tracing::info!(
        namespace = %ctx.namespace(),
        deadline_ms = cfg.scan_deadline_ms,
        planar_every = cfg.planar_every,
        "scan-correction running"
    );

    let mut deadline = Deadline::new(cfg.scan_deadline(), clock::now_ns());
    // The first pass does not wait: the topics' history is there at once, so a restarted
    // scan-correction corrects the last `lidar/scan` it holds rather than waiting for the next one.
    let mut first = true;
    while !ctx.shutdown().requested() {
        if !std::mem::take(&mut first) {
            let timeout = deadline.remaining(clock::now_ns()).min(Health::PERIOD);
            wait_once(&waitset, timeout, |_| {})?;
        }
        while let Some(o) = odometry.receive()? {
            ctx.tap_input(clock::now_ns(), o.payload());
            if correction.on_odometry(o.payload()) {
                tracing::warn!(
                    "odometry went back in time or jumped (base restarted?): history and integration reset"
                );
            }
        }
        while let Some(scan) = scans.receive()? {
            let received_ns = clock::now_ns();
            deadline.met(received_ns);
            let scan = scan.payload();
            ctx.tap_input(received_ns, scan);
            match correction.on_scan(received_ns, scan) {
                Ok(c) => {
                    sectors_out.send(|s| c.fill_sectors(s))?;
                    health.count("published", 1);
                    if c.planar_due {
                        let mut dropped = 0;
                        planar_out.send(|p| dropped = c.fill_planar(p))?;
                        tracing::debug!(dropped, "planar scan published");
                    }
                    health.set_state(ProcessState::Running, "");
                }
                Err(why) => {
                    let counter = why.counter();
                    health.count(counter, 1);
                    if skipped.should_log(counter) {
                        tracing::warn!(reason = %why, total = health.counter(counter), "scan not published");
                    }
                    health.set_state(ProcessState::Degraded, why.summary());
                }
            }
        }
        if deadline.missed(clock::now_ns()) {
            health.missed_deadline(LidarScan::SERVICE);
            health.set_state(
                ProcessState::Degraded,
                &format!(
                    "no {} within {} ms",
                    LidarScan::SERVICE,
                    cfg.scan_deadline_ms
                ),
            );
        }
        health.set_counter("bad_input", scans.invalid() + odometry.invalid());
        health.tick()?;
    }
    health.stopping("stop signal")?;
    tracing::info!(
        published = health.counter("published"),
        "scan-correction stopped"
    );
    Ok(())
}
