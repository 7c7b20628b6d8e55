//! `lidar-stream`: the driver of the SCIP 2.0 laser (Hokuyo URG/UTM class), DESIGN.md sections
//! 1, 3, 4 and 6.
//!
//! Writes `lidar/scan` ([`LidarScan`]) once per scan the sensor sends, at 10 Hz
//! ([`stream::PUBLISH_PERIOD_NS`]): a sensor turning faster than 600 rpm is asked (the `MD` scan
//! interval) to skip revolutions, e.g. three of four for a UTM-30LX at 2400 rpm. Also writes
//! `health` (10 Hz). Reads no topic: it blocks in the serial read (at most
//! [`device::READ_POLL`], so SIGTERM and the heartbeat are served in time).
//!
//! Start-up on every (re)connection, as real drivers do: `QT` (stop any stream left running,
//! drain the line), `SCIP2.0` (00 or 0E accepted), `TM2` (leave the time-adjust mode an earlier
//! host may have left the sensor in; 00, or 03 when it was not in it), `VV` (logged), `PP`
//! (steps, angular resolution, range limits, motor speed), `BM`, then `MD` continuous over
//! `AMIN..AMAX` with the scan interval above.
//!
//! Each scan's lines are verified by the checked [`protocols::scip::ReplyDecoder`] (line
//! sums, block lengths, echo against the request, no value above `DMAX`). Published samples
//! carry
//! - `header.stamp_ns`: the host time of the first beam, the sensor's 24-bit millisecond
//!   counter mapped onto `CLOCK_MONOTONIC` by [`clock::DeviceClock`] (minimum-latency offset
//!   over a sliding window, wrap and drift tolerant);
//! - `beam_dt_ns = 60 s / SCAN / ARES`, `scan_period_ns = 60 s / SCAN` (one revolution, from
//!   the real motor speed whatever the scan interval),
//!   `first_angle_rad = (AMIN - AFRT) * 2 pi / ARES`, `angle_step_rad = 2 pi / ARES`, the
//!   range limits, and `range_m` (code / 1000; codes below DMIN are 0, no return; a code
//!   above DMAX is line damage, its block lost);
//! - trace: `acquired` (the read that completed the scan), then `published`.
//!
//! A noisy line costs beams, not scans: a data line with a bad sum (or a lost or extra byte)
//! loses the ~21 beams it carries, which are published flagged lost (`LidarScan::lost`, range
//! 0, never guessed; `lost_beams` counts them); a scan left with fewer than
//! `min_valid_fraction` of its beams, or whose echo, status or timestamp line is damaged, is
//! dropped and counted (`bad_frames`). `lost_beams` on the heartbeat totals the lost beams.
//! During start-up a corrupted reply is asked for again at once ([`device::CORRUPT_RETRIES`]
//! times per command) instead of waiting out the reply timeout or starting over.
//!
//! Missed deadline and faults: nothing decodable for `scan_timeout_ms` (default 500 ms; a scan
//! with lost beams, or one dropped for too few, is decodable: the sensor is there), a port
//! that vanishes or fails, or `max_bad_frames_in_row` undecodable frames in a row (a garbage
//! stream) end the connection: it is logged, the heartbeat goes degraded with the reason, and
//! the port is reopened with a back-off (100 ms doubling to 1 s by default, reset by a session
//! that delivered scans) and the start-up redone. A port that is not there (unplugged) is
//! looked for again every `retry_initial_ms`, without back-off. `reconnects` counts every
//! reopening attempt (an unplugged port that stays away for a second counts several). Frames
//! dropped during start-up count as `bad_frames` too. Every connection has a fresh decoder and
//! clock estimate, so no byte from before a reconnect reaches a sample: nothing stale is ever
//! published.
//! Downstream, scan-correction's own deadline on `lidar/scan` sees the gap.
#![forbid(unsafe_code)]

pub mod device;

pub use stages::lidar_stream::{self as stream, Config, clock};

use anyhow::Context as _;
use device::{LinkError, ScanSink};
use ipc_types::{LidarScan, ProcessState, Stage};
use runtime::{Context, Health, Namespace, Publisher, Shutdown};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use stream::{DecodedScan, FrameError, ScanStream};

/// The process name: the node, the heartbeat, the state folder.
pub const PROCESS: &str = "lidar-stream";

/// Publishes verified scans and counts bad frames.
struct Sink<'a> {
    publisher: &'a mut Publisher<LidarScan>,
    health: &'a mut Health,
    published: u64,
}

impl ScanSink for Sink<'_> {
    fn scan(&mut self, stream: &ScanStream, scan: &DecodedScan) -> Result<(), LinkError> {
        self.publisher.send(|s| scan.fill(stream.geometry(), s))?;
        self.published += 1;
        let lost = scan.scan.lost_count() as u64;
        if lost > 0 {
            self.health.count("lost_beams", lost);
        }
        if self.published == 1 {
            self.health.set_state(ProcessState::Running, "");
            tracing::info!("scans flowing");
        }
        self.health.count("scans", 1);
        Ok(())
    }

    fn bad_frame(&mut self, why: &FrameError) {
        self.health.count("bad_frames", 1);
        let total = self.health.counter("bad_frames");
        // Rate limited: a garbage stream gives ten a second.
        if total.is_power_of_two() {
            tracing::warn!(reason = %why, total, "bad frame dropped");
        }
    }

    fn tick(&mut self) -> Result<(), LinkError> {
        Ok(self.health.tick()?)
    }
}

/// Runs the driver on `port` until SIGTERM, SIGINT or SIGHUP (see the crate documentation).
pub fn run(
    cfg: Config,
    port: PathBuf,
    namespace: Namespace,
    shutdown: Shutdown,
) -> anyhow::Result<()> {
    let ctx = Context::new(namespace, PROCESS, Some(Stage::LidarStream), shutdown)?;
    let mut publisher = Publisher::<LidarScan>::new(&ctx).context("lidar/scan publisher")?;
    let mut health = Health::new(&ctx)?;
    for counter in ["scans", "bad_frames", "lost_beams", "reconnects"] {
        health.set_counter(counter, 0);
    }
    health.ready()?;
    health.set_state(
        ProcessState::Degraded,
        &format!("connecting to {}", port.display()),
    );
    tracing::info!(namespace = %ctx.namespace(), port = %port.display(), "lidar-stream running");

    let mut backoff = runtime::process::Backoff::new(
        Duration::from_millis(cfg.retry_initial_ms),
        Duration::from_millis(cfg.retry_max_ms),
    );
    let shutdown = ctx.shutdown().clone();
    while !shutdown.requested() {
        let (why, delivered) = session(&cfg, &port, &mut publisher, &mut health, &shutdown);
        match why {
            LinkError::Shutdown => break,
            LinkError::Publish(e) => return Err(e).context("publishing lidar/scan"),
            why => {
                if delivered {
                    backoff.reset();
                }
                // An unplugged sensor is looked for at the first retry's pace, so it streams
                // again within that of its return; a sensor that is there but fails backs off.
                let delay = match &why {
                    LinkError::Port(e) if e.is_absent() => {
                        Duration::from_millis(cfg.retry_initial_ms)
                    }
                    _ => backoff.next_delay(),
                };
                health.count("reconnects", 1);
                tracing::warn!(reason = %why, retry_in_ms = delay.as_millis() as u64,
                    reconnects = health.counter("reconnects"), "laser link lost; reopening");
                health.set_state(ProcessState::Degraded, &why.to_string());
                pause(delay, &mut health, &shutdown)?;
            }
        }
    }
    health.stopping("stop signal")?;
    tracing::info!(
        scans = health.counter("scans"),
        bad_frames = health.counter("bad_frames"),
        reconnects = health.counter("reconnects"),
        "lidar-stream stopped"
    );
    Ok(())
}

/// One connection: open, start up, stream. Returns why it ended and whether scans flowed.
fn session(
    cfg: &Config,
    path: &Path,
    publisher: &mut Publisher<LidarScan>,
    health: &mut Health,
    shutdown: &Shutdown,
) -> (LinkError, bool) {
    let mut port = match device::open(path, cfg.baud_rate) {
        Ok(p) => p,
        Err(e) => return (e, false),
    };
    let started = match device::start(&mut port, cfg, health, shutdown) {
        Ok(s) => s,
        Err(e) => {
            device::stop(&mut port);
            return (e, false);
        }
    };
    let mut sink = Sink {
        publisher,
        health,
        published: 0,
    };
    let why = device::stream(&mut port, started, cfg, shutdown, &mut sink);
    device::stop(&mut port);
    (why, sink.published > 0)
}

/// Sleeps `delay` in heartbeat-sized steps, so the process stays visibly alive and stoppable.
fn pause(delay: Duration, health: &mut Health, shutdown: &Shutdown) -> anyhow::Result<()> {
    let end = Instant::now() + delay;
    while !shutdown.requested() {
        let left = end.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        std::thread::sleep(left.min(Duration::from_millis(20)));
        health.tick()?;
    }
    Ok(())
}
