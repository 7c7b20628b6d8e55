//! `camera-capture`: the trinocular camera driver (DESIGN.md sections 1, 3 and 8; the paper's
//! section 3 rig, three gray cameras grabbed as the three channels of one RGB frame).
//!
//! Writes `camera/trinocular` ([`TrinocularFrame`], 900 KiB) at `rate_hz` (default 1 Hz), each
//! frame loaned zeroed in shared memory and filled in place (never built on the stack). The
//! header's `stamp_ns` is when the frame was exposed; the trace carries the source's stamps
//! (robot-sim's for `sim`) and this stage's `received` and `published`.
//!
//! Sources ([`Source`]):
//! - `sim`: reads `sim/frame_grabber` ([`GrabbedFrame`]), what robot-sim's emulated grabber
//!   delivers: one interleaved RGB frame whose channel `i` is camera `i`. At each tick the newest
//!   frame goes through [`stages::camera_capture::Capture`]: split into the three images, unless
//!   it was published already or is older than `max_frame_age_ms`.
//! - `pgm:DIR`: recorded triplets `NAME_0.pgm`, `NAME_1.pgm`, `NAME_2.pgm` (8-bit, 640x480), one
//!   triplet per tick in name order, starting over at the end when `pgm_loop` is set. An
//!   unreadable triplet is skipped, counted (`bad_input`) and logged with the file and reason.
//! - `v4l2:DEV` (an RGB frame grabber carrying the three cameras) or `v4l2:DEV0,DEV1,DEV2`
//!   (three cameras): real V4L2 devices, see [`v4l2`].
//!
//! No frame (the grabber stopped): nothing is published, the ticks without a frame are counted
//! (`no_frame`) and the heartbeat says degraded; door-vision then simply sees no new frame.
#![forbid(unsafe_code)]

mod pgm;
pub mod v4l2;

use anyhow::Context as _;
use ipc_types::{
    GrabbedFrame, IMAGE_HEIGHT, IMAGE_WIDTH, ProcessState, Stage, TraceEvent, TrinocularFrame,
};
use runtime::{Context, Health, Namespace, Publisher, Shutdown, Subscriber, clock};
use stages::camera_capture::{Capture, Ticker};
use std::path::PathBuf;
use std::str::FromStr;
use std::time::Duration;

pub use pgm::{PgmError, PgmTriplets};
pub use stages::camera_capture::Config;

/// The process name: the node, the heartbeat, the state folder.
pub const PROCESS: &str = "camera-capture";

/// Where frames come from (`--source`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    Sim,
    Pgm(PathBuf),
    V4l2(v4l2::Rig),
}

impl FromStr for Source {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let path = |p: &str, what: &str| {
            if p.is_empty() {
                Err(format!("{what} needs a path, e.g. `{what}:/path`"))
            } else {
                Ok(PathBuf::from(p))
            }
        };
        match s.split_once(':') {
            None if s == "sim" => Ok(Source::Sim),
            Some(("pgm", p)) => path(p, "pgm").map(Source::Pgm),
            Some(("v4l2", devices)) => v4l2::Rig::parse(devices).map(Source::V4l2),
            _ => Err(format!(
                "unknown source `{s}`: expected sim, pgm:DIR, v4l2:DEV or v4l2:DEV0,DEV1,DEV2"
            )),
        }
    }
}

/// What one tick did.
#[derive(Debug, Clone, PartialEq)]
enum Tick {
    Published,
    NoFrame(String),
}

/// A frame source opened for the run.
enum Opened {
    Sim {
        grabber: Box<Subscriber<GrabbedFrame>>,
        capture: Capture,
    },
    Pgm {
        triplets: PgmTriplets,
        frame_index: u64,
    },
    V4l2 {
        cameras: v4l2::V4l2,
        frame_index: u64,
    },
}

/// Runs the process until SIGTERM, SIGINT or SIGHUP (see the crate documentation).
pub fn run(
    cfg: Config,
    source: Source,
    namespace: Namespace,
    shutdown: Shutdown,
) -> anyhow::Result<()> {
    let ctx = Context::new(namespace, PROCESS, Some(Stage::CameraCapture), shutdown)?;
    let mut opened = match &source {
        Source::Sim => Opened::Sim {
            grabber: Box::new(Subscriber::<GrabbedFrame>::new(&ctx)?),
            capture: Capture::new(&cfg),
        },
        Source::Pgm(dir) => Opened::Pgm {
            triplets: PgmTriplets::open(dir, cfg.pgm_loop)
                .with_context(|| format!("opening pgm source {}", dir.display()))?,
            frame_index: 0,
        },
        Source::V4l2(rig) => Opened::V4l2 {
            cameras: v4l2::V4l2::start(rig, &cfg, ctx.shutdown())?,
            frame_index: 0,
        },
    };
    let mut frames = Publisher::<TrinocularFrame>::new(&ctx)?;
    let mut health = Health::new(&ctx)?;
    let mut ticker = Ticker::new(&cfg);
    health.ready()?;
    tracing::info!(namespace = %ctx.namespace(), ?source, rate_hz = cfg.rate_hz, "camera-capture running");

    while !ctx.shutdown().requested() {
        if ticker.due(clock::now_ns()) {
            let tick = match &mut opened {
                Opened::Sim { grabber, capture } => {
                    publish_grabbed(&ctx, grabber, capture, &mut frames)?
                }
                Opened::Pgm {
                    triplets,
                    frame_index,
                } => publish_pgm(triplets, &mut frames, frame_index, &mut health)?,
                Opened::V4l2 {
                    cameras,
                    frame_index,
                } => match cameras.tick(&mut frames, frame_index)? {
                    v4l2::Outcome::Published => Tick::Published,
                    v4l2::Outcome::NoFrame(why) => Tick::NoFrame(why),
                },
            };
            match tick {
                Tick::Published => {
                    health.count("published", 1);
                    health.set_state(ProcessState::Running, "");
                }
                Tick::NoFrame(why) => {
                    health.count("no_frame", 1);
                    health.set_state(ProcessState::Degraded, &why);
                }
            }
        }
        match &opened {
            Opened::Sim { grabber, .. } => health.set_counter("bad_input", grabber.invalid()),
            Opened::V4l2 { cameras, .. } => {
                let c = cameras.counters();
                health.set_counter("frames", c.frames);
                health.set_counter("dropped", c.dropped);
                health.set_counter("bad_input", c.bad_frames);
                health.set_counter("dequeue_stamps", c.dequeue_stamps);
                health.set_counter("reconnects", c.reconnects);
            }
            Opened::Pgm { .. } => {}
        }
        health.tick()?;
        let left_ns = ticker
            .next_ns()
            .map_or(0, |next| next.saturating_sub(clock::now_ns()));
        std::thread::sleep(Duration::from_nanos(left_ns).min(Health::PERIOD));
    }
    health.stopping("stop signal")?;
    tracing::info!(
        published = health.counter("published"),
        "camera-capture stopped"
    );
    Ok(())
}

fn publish_grabbed(
    ctx: &Context,
    grabber: &Subscriber<GrabbedFrame>,
    capture: &mut Capture,
    frames: &mut Publisher<TrinocularFrame>,
) -> anyhow::Result<Tick> {
    let Some(grabbed) = grabber.latest()? else {
        return Ok(Tick::NoFrame("no frame from the grabber yet".into()));
    };
    let received_ns = clock::now_ns();
    ctx.tap_input(received_ns, grabbed.payload());
    match capture.on_grabbed(received_ns, grabbed.payload()) {
        Ok(captured) => {
            frames.send(|f| captured.fill(f))?;
            Ok(Tick::Published)
        }
        Err(why) => Ok(Tick::NoFrame(why.reason().into())),
    }
}

fn publish_pgm(
    triplets: &mut PgmTriplets,
    frames: &mut Publisher<TrinocularFrame>,
    frame_index: &mut u64,
    health: &mut Health,
) -> anyhow::Result<Tick> {
    let Some(next) = triplets.next_paths() else {
        return Ok(Tick::NoFrame("end of the pgm recording".into()));
    };
    let received_ns = clock::now_ns();
    let outcome = frames.publish(|f| {
        for (path, image) in next.iter().zip(f.image.iter_mut()) {
            pgm::read_into(path, image)?;
        }
        f.header
            .stamp(Stage::CameraCapture, TraceEvent::Received, received_ns);
        f.header.stamp_ns = received_ns;
        f.width = IMAGE_WIDTH as u32;
        f.height = IMAGE_HEIGHT as u32;
        f.frame_index = *frame_index;
        Ok::<(), PgmError>(())
    })?;
    match outcome {
        Ok(_) => {
            *frame_index += 1;
            Ok(Tick::Published)
        }
        Err(e) => {
            health.count("bad_input", 1);
            let total = health.counter("bad_input");
            if total.is_power_of_two() {
                tracing::warn!(reason = %e, total, "pgm triplet skipped");
            }
            Ok(Tick::NoFrame("a pgm triplet could not be read".into()))
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn sources_parse_and_bad_ones_say_why() {
        assert_eq!("sim".parse::<Source>().unwrap(), Source::Sim);
        assert_eq!(
            "pgm:/data/run1".parse::<Source>().unwrap(),
            Source::Pgm("/data/run1".into())
        );
        assert_eq!(
            "v4l2:/dev/video0".parse::<Source>().unwrap(),
            Source::V4l2(v4l2::Rig::Grabber("/dev/video0".into()))
        );
        assert!(
            "v4l2:"
                .parse::<Source>()
                .unwrap_err()
                .contains("a device path is empty")
        );
        assert!(
            "pgm:"
                .parse::<Source>()
                .unwrap_err()
                .contains("needs a path")
        );
        assert!(
            "usb"
                .parse::<Source>()
                .unwrap_err()
                .contains("unknown source")
        );
    }
}
