//! `door-vision`: the trinocular door detector (DESIGN.md sections 1, 3 and 5; the paper's
//! section 3) as a process around [`stages::door_vision::DoorVision`] (what the stage decides is
//! documented there).
//!
//! Reads `camera/trinocular` ([`TrinocularFrame`], 1 Hz from camera-capture), only the newest
//! frame on each wake (an older one would give an older door), with the rig of `--cameras`
//! (deploy/config/cameras.toml: the rig the frames were taken with). Writes `door/vision`
//! ([`ipc_types::DoorObservation`]) per frame, with the frame's trace plus this stage's
//! `received` and `published` stamps.
//!
//! Every frame logs one line (info) with what was found and the rejected jamb pairs counted by
//! reason (a pair too wide, no lintel, a closed door...), and each rejection with its numbers at
//! debug (`RUST_LOG=door_vision=debug`); the heartbeat counts frames, doors and rejections.
//!
//! Missed deadline (no frame for `frame_deadline_ms`): counted, the heartbeat says degraded;
//! nothing is published (door-relocation's estimate simply goes on with odometry and laser).
//! Invalid frames are dropped by the subscriber, logged and counted in `bad_input`, with the
//! frames the detector cannot use (also `unusable_frames`).
#![forbid(unsafe_code)]

pub use stages::door_vision::{Config, DoorVision};

use anyhow::anyhow;
use geometry::camera::Rig;
use ipc_types::{DoorObservation, ProcessState, Stage, Topic, TrinocularFrame};
use runtime::{
    Context, Deadline, Health, Namespace, Publisher, Shutdown, Subscriber, clock, wait_once,
};

/// The process name: the node, the heartbeat, the state folder.
pub const PROCESS: &str = "door-vision";

/// Runs the process until SIGTERM, SIGINT or SIGHUP (see the crate documentation).
pub fn run(cfg: Config, rig: Rig, namespace: Namespace, shutdown: Shutdown) -> anyhow::Result<()> {
    let ctx = Context::new(namespace, PROCESS, Some(Stage::DoorVision), shutdown)?;
    let frames = Subscriber::<TrinocularFrame>::new(&ctx)?;
    let mut doors = Publisher::<DoorObservation>::new(&ctx)?;
    let mut health = Health::new(&ctx)?;
    let mut vision = DoorVision::new(&cfg, &rig).map_err(|e| anyhow!("vision config: {e}"))?;
    let waitset = ctx.waitset()?;
    let _guard = waitset
        .attach_notification(frames.listener())
        .map_err(|e| anyhow!("attaching {} to the WaitSet: {e:?}", frames.service()))?;
    health.ready()?;
    tracing::info!(namespace = %ctx.namespace(), deadline_ms = cfg.frame_deadline_ms, "door-vision running");

    let mut deadline = Deadline::new(cfg.frame_deadline(), clock::now_ns());
    let mut last_found: Option<bool> = None;
    while !ctx.shutdown().requested() {
        let timeout = deadline.remaining(clock::now_ns()).min(Health::PERIOD);
        wait_once(&waitset, timeout, |_| {})?;
        if let Some(frame) = frames.latest()? {
            let received_ns = clock::now_ns();
            deadline.met(received_ns);
            let frame = frame.payload();
            ctx.tap_input(received_ns, frame);
            match vision.on_frame(received_ns, frame) {
                Ok(d) => {
                    doors.send(|o| d.fill(o))?;
                    health.count("frames", 1);
                    health.count("doors", u64::from(d.detection.door.is_some()));
                    health.count("rejected", d.detection.pattern.rejected as u64);
                    // One line when what the frames show changes (a door found, or lost),
                    // not one per frame.
                    let found = d.detection.door.is_some();
                    if last_found != Some(found) {
                        tracing::info!(frame = frame.frame_index, "{}", d.describe());
                    } else {
                        tracing::debug!(frame = frame.frame_index, "{}", d.describe());
                    }
                    last_found = Some(found);
                    for r in &d.detection.rejected {
                        tracing::debug!(frame = frame.frame_index, "rejected {r}");
                    }
                    health.set_state(ProcessState::Running, "");
                }
                Err(e) => {
                    health.count("unusable_frames", 1);
                    if health.counter("unusable_frames").is_power_of_two() {
                        tracing::warn!(reason = %e, total = health.counter("unusable_frames"),
                            "frame not usable");
                    }
                }
            }
        }
        if deadline.missed(clock::now_ns()) {
            health.missed_deadline(TrinocularFrame::SERVICE);
            health.set_state(
                ProcessState::Degraded,
                &format!(
                    "no {} within {} ms",
                    TrinocularFrame::SERVICE,
                    cfg.frame_deadline_ms
                ),
            );
        }
        // As in every process: what the subscriber dropped, plus the frames the detector refused.
        let unusable = health.counter("unusable_frames");
        health.set_counter("bad_input", frames.invalid() + unusable);
        health.tick()?;
    }
    health.stopping("stop signal")?;
    tracing::info!(
        frames = health.counter("frames"),
        doors = health.counter("doors"),
        "door-vision stopped"
    );
    Ok(())
}
