//! `--source v4l2:DEV` and `v4l2:DEV0,DEV1,DEV2`: frames from real V4L2 devices.
//!
//! - `v4l2:DEV`: the rig's RGB frame grabber, whose R, G and B channels carry cameras 0, 1 and 2
//!   (DESIGN.md section 5). Formats RGB24, BGR24, XRGB32.
//! - `v4l2:DEV0,DEV1,DEV2`: three cameras, camera `i` on `DEVi`, each monochrome or colour
//!   (GREY, YUYV, RGB24, BGR24, XRGB32; a colour one gives its BT.601 luma). A triplet is made
//!   of the images nearest in time whose driver stamps lie within `v4l2_max_skew_ms`.
//!
//! Each device has its own capture thread: it opens the device at the rig's 640x480, streams
//! from `v4l2_buffers` mmap buffers, converts each frame ([`stages::camera_capture::convert`]) with its exposure time on
//! the robot clock ([`stages::camera_capture::stamp`]) into the newest images of its camera ([`stages::camera_capture::triplet`]). A device that
//! goes away (unplugged, `ENODEV`) or stays silent for `v4l2_frame_timeout_ms` is reopened after
//! a back-off doubling from `retry_initial_ms` to `retry_max_ms`, as the serial drivers do; the
//! heartbeat says degraded, naming the device and why, until it streams again. A device that is
//! not what the rig needs (not a capture device, none of the formats, not 640x480) stops the
//! process with an error naming the device and what it lacks.
//!
//! At each tick the main thread publishes the newest triplet not yet published, unless it is
//! older than `max_frame_age_ms`. Its trace has this stage's `acquired` (the exposure) and
//! `received` (the last of the three left its driver) stamps.

mod device;

use device::Camera;
pub use device::{DeviceError, video_nodes};
use ipc_types::{CAMERAS, TrinocularFrame};
use runtime::{Publisher, Shutdown, clock};
use stages::camera_capture::Config;
use stages::camera_capture::NoFrame;
use stages::camera_capture::convert::Layout;
use stages::camera_capture::stamp::StampSource;
use stages::camera_capture::triplet::{self, Rings};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The devices of `--source v4l2:...`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Rig {
    /// One RGB frame grabber carrying the three cameras.
    Grabber(PathBuf),
    /// One device per camera.
    Cameras([PathBuf; CAMERAS]),
}

impl Rig {
    /// Parses what follows `v4l2:`.
    pub fn parse(devices: &str) -> Result<Rig, String> {
        let paths: Vec<&str> = devices.split(',').map(str::trim).collect();
        if paths.iter().any(|p| p.is_empty()) {
            return Err(format!(
                "v4l2:{devices}: a device path is empty; expected v4l2:DEV (a frame grabber) or \
                 v4l2:DEV0,DEV1,DEV2 (three cameras)"
            ));
        }
        match paths[..] {
            [grabber] => Ok(Rig::Grabber(grabber.into())),
            [a, b, c] => Ok(Rig::Cameras([a.into(), b.into(), c.into()])),
            _ => Err(format!(
                "v4l2:{devices}: {} devices; expected one (a frame grabber) or three (one per \
                 camera)",
                paths.len()
            )),
        }
    }

    fn devices(&self) -> Vec<(PathBuf, Role)> {
        match self {
            Rig::Grabber(p) => vec![(p.clone(), Role::Grabber)],
            Rig::Cameras(ps) => ps
                .iter()
                .enumerate()
                .map(|(i, p)| (p.clone(), Role::Camera(i)))
                .collect(),
        }
    }

    /// How long a triplet's stamps may spread.
    fn max_skew_ns(&self, cfg: &Config) -> u64 {
        match self {
            Rig::Grabber(_) => 0,
            Rig::Cameras(_) => cfg.v4l2_max_skew_ms * 1_000_000,
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Role {
    Grabber,
    Camera(usize),
}

impl Role {
    fn formats(self) -> &'static [Layout] {
        match self {
            Role::Grabber => &Layout::GRABBER,
            Role::Camera(_) => &Layout::CAMERA,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Role::Grabber => "a frame grabber",
            Role::Camera(_) => "a camera",
        }
    }
}

/// Counts kept by the capture threads, for the heartbeat.
#[derive(Debug, Default, Clone, Copy)]
pub struct Counters {
    /// Frames dequeued and converted.
    pub frames: u64,
    /// Frames the drivers dropped (gaps in their sequence numbers).
    pub dropped: u64,
    /// Frames flagged corrupted by a driver or too short to convert; not used.
    pub bad_frames: u64,
    /// Frames stamped at dequeue because the driver's stamp was not on the robot clock.
    pub dequeue_stamps: u64,
    pub reconnects: u64,
}

#[derive(Debug)]
struct Shared {
    rings: Rings,
    /// Per device: why it is not streaming (None while it is).
    down: Vec<Option<String>>,
    fatal: Option<String>,
    counters: Counters,
}

/// The running capture threads and what they share with the main thread.
#[derive(Debug)]
pub struct V4l2 {
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    max_age_ns: u64,
}

/// What a tick found.
#[derive(Debug)]
pub enum Outcome {
    Published,
    NoFrame(String),
}

impl V4l2 {
    /// Starts one capture thread per device of `rig`.
    pub fn start(rig: &Rig, cfg: &Config, shutdown: &Shutdown) -> anyhow::Result<V4l2> {
        let devices = rig.devices();
        let shared = Arc::new(Mutex::new(Shared {
            rings: Rings::new(2, rig.max_skew_ns(cfg)),
            down: devices
                .iter()
                .map(|(p, _)| Some(format!("opening {}", p.display())))
                .collect(),
            fatal: None,
            counters: Counters::default(),
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        for (index, (path, role)) in devices.into_iter().enumerate() {
            let worker = Worker {
                index,
                path,
                role,
                cfg: cfg.clone(),
                shared: shared.clone(),
                stop: stop.clone(),
                shutdown: shutdown.clone(),
            };
            threads.push(
                std::thread::Builder::new()
                    .name(format!("v4l2-{index}"))
                    .spawn(move || worker.run())?,
            );
        }
        Ok(V4l2 {
            shared,
            stop,
            threads,
            max_age_ns: cfg.max_frame_age_ms * 1_000_000,
        })
    }

    fn lock(&self) -> MutexGuard<'_, Shared> {
        // A capture thread that panicked while holding the lock left consistent data (each
        // write is a swap or a plain store): keep using it.
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn counters(&self) -> Counters {
        self.lock().counters
    }

    /// Publishes the newest triplet not yet published, if one is fresh (see the module
    /// documentation). An error is a device the rig cannot use, or a publish failure.
    pub fn tick(
        &mut self,
        frames: &mut Publisher<TrinocularFrame>,
        frame_index: &mut u64,
    ) -> anyhow::Result<Outcome> {
        let mut shared = self.lock();
        if let Some(fatal) = &shared.fatal {
            anyhow::bail!("{fatal}");
        }
        let t = match triplet::due(&shared.rings, clock::now_ns(), self.max_age_ns) {
            Ok(t) => t,
            Err(NoFrame::NotNew) => {
                // A device that is down says why there is nothing new.
                let why = shared.down.iter().flatten().next().cloned();
                return Ok(Outcome::NoFrame(
                    why.unwrap_or_else(|| NoFrame::NotNew.reason().into()),
                ));
            }
            Err(stale) => return Ok(Outcome::NoFrame(stale.reason().into())),
        };
        let exposure_ns = triplet::exposure_ns(&t);
        frames.send(|f| triplet::fill(&t, *frame_index, f))?;
        shared.rings.mark_published(exposure_ns);
        *frame_index += 1;
        Ok(Outcome::Published)
    }
}

/// What [`probe`] saw of a device.
#[derive(Debug)]
pub struct Probe {
    pub card: String,
    pub format: &'static str,
    pub stride: usize,
    /// The frames dequeued and converted: their stamps on the robot clock, in order.
    pub stamps_ns: Vec<u64>,
    /// How many of them carried a driver stamp on the robot clock.
    pub driver_stamps: usize,
}

/// Why [`probe`] got no frames.
#[derive(Debug, thiserror::Error)]
pub enum ProbeError {
    /// The node is not a camera the rig can use (a UVC metadata node, a codec, another size).
    #[error("{0}")]
    Unusable(DeviceError),
    /// A camera the rig could use failed.
    #[error("{0}")]
    Failed(String),
}

/// Opens `path` as one camera (any of [`Layout::CAMERA`]) and converts `frames` frames through
/// the capture threads' own calls and poll time: what the hardware test checks on a machine
/// with a `/dev/video*`.
pub fn probe(path: &std::path::Path, frames: usize) -> Result<Probe, ProbeError> {
    let failed = |e: &dyn std::fmt::Display| ProbeError::Failed(e.to_string());
    let mut camera = Camera::open(
        path,
        &Layout::CAMERA,
        "a camera",
        Config::default().v4l2_buffers,
        POLL,
        Duration::from_millis(Config::default().v4l2_frame_timeout_ms),
    )
    .map_err(|e| {
        if e.is_fatal() {
            ProbeError::Unusable(e)
        } else {
            failed(&e)
        }
    })?;
    let mut image = triplet::blank();
    let mut probe = Probe {
        card: camera.card.clone(),
        format: camera.layout.name(),
        stride: camera.stride,
        stamps_ns: Vec::new(),
        driver_stamps: 0,
    };
    let (layout, stride) = (camera.layout, camera.stride);
    let silent_after = Duration::from_millis(Config::default().v4l2_frame_timeout_ms);
    let mut last_frame = Instant::now();
    while probe.stamps_ns.len() < frames {
        let Some(frame) = camera
            .next(clock::now_ns, MAX_DRIVER_LATENCY_NS)
            .map_err(|e| failed(&e))?
        else {
            if last_frame.elapsed() > silent_after {
                return Err(failed(&format!(
                    "{}: no frame for {silent_after:?}",
                    path.display()
                )));
            }
            continue;
        };
        last_frame = Instant::now();
        layout
            .luma_into(frame.bytes, stride, &mut image)
            .map_err(|e| failed(&format!("{}: {e}", path.display())))?;
        probe.stamps_ns.push(frame.stamp_ns);
        probe.driver_stamps += usize::from(frame.stamp_source == StampSource::Driver);
    }
    Ok(probe)
}

impl Drop for V4l2 {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// How long one dequeue waits, so a thread notices a stop request in time.
const POLL: Duration = Duration::from_millis(100);
/// A driver stamp older than this at dequeue is not believed (see [`stages::camera_capture::stamp`]).
const MAX_DRIVER_LATENCY_NS: u64 = 1_000_000_000;

/// One device's capture thread.
struct Worker {
    index: usize,
    path: PathBuf,
    role: Role,
    cfg: Config,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    shutdown: Shutdown,
}

impl Worker {
    fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed) || self.shutdown.requested()
    }

    fn lock(&self) -> MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn run(self) {
        let mut backoff = runtime::process::Backoff::new(
            Duration::from_millis(self.cfg.retry_initial_ms),
            Duration::from_millis(self.cfg.retry_max_ms),
        );
        let mut scratch: [_; CAMERAS] = std::array::from_fn(|_| triplet::blank());
        let mut first = true;
        let mut warnings = runtime::logging::RateLimited::default();
        while !self.stopping() {
            let why = match Camera::open(
                &self.path,
                self.role.formats(),
                self.role.name(),
                self.cfg.v4l2_buffers,
                POLL,
                Duration::from_millis(self.cfg.v4l2_frame_timeout_ms),
            ) {
                Err(e) if e.is_fatal() => {
                    tracing::error!(device = %self.path.display(), reason = %e, "camera unusable");
                    self.lock().fatal = Some(e.to_string());
                    return;
                }
                Err(e) => e,
                Ok(mut camera) => {
                    tracing::info!(device = camera.name(), card = %camera.card,
                        format = camera.layout.name(), stride = camera.stride,
                        buffers = self.cfg.v4l2_buffers, "camera streaming");
                    self.lock().down[self.index] = None;
                    let (why, delivered) = self.stream(&mut camera, &mut scratch);
                    if delivered {
                        backoff.reset();
                    }
                    why
                }
            };
            if self.stopping() {
                break;
            }
            let delay = backoff.next_delay();
            {
                let mut shared = self.lock();
                shared.counters.reconnects += u64::from(!first);
                shared.down[self.index] = Some(why.to_string());
                self.forget(&mut shared);
            }
            if warnings.should_log(why.kind()) {
                let what = if first {
                    "camera not available; retrying"
                } else {
                    "camera lost; reopening"
                };
                tracing::warn!(reason = %why, retry_in_ms = delay.as_millis() as u64, "{what}");
            }
            first = false;
            let end = Instant::now() + delay;
            while !self.stopping() && Instant::now() < end {
                std::thread::sleep(POLL.min(end.saturating_duration_since(Instant::now())));
            }
        }
    }

    /// This device's images are no longer current.
    fn forget(&self, shared: &mut Shared) {
        match self.role {
            Role::Grabber => (0..CAMERAS).for_each(|c| shared.rings.clear(c)),
            Role::Camera(c) => shared.rings.clear(c),
        }
    }

    /// Streams until the device fails, falls silent, or the process stops. Returns why it
    /// ended and whether any frame came.
    fn stream(
        &self,
        camera: &mut Camera,
        scratch: &mut [Box<[u8; ipc_types::IMAGE_PIXELS]>; CAMERAS],
    ) -> (DeviceError, bool) {
        let silent_after = Duration::from_millis(self.cfg.v4l2_frame_timeout_ms);
        let mut last_frame = Instant::now();
        let mut delivered = false;
        let (layout, stride) = (camera.layout, camera.stride);
        loop {
            if self.stopping() {
                return (
                    DeviceError::Silent {
                        dev: camera.name().to_owned(),
                        ms: 0,
                    },
                    delivered,
                );
            }
            let frame = match camera.next(clock::now_ns, MAX_DRIVER_LATENCY_NS) {
                Ok(Some(f)) => f,
                Ok(None) if last_frame.elapsed() < silent_after => continue,
                Ok(None) => {
                    return (
                        DeviceError::Silent {
                            dev: camera.name().to_owned(),
                            ms: self.cfg.v4l2_frame_timeout_ms,
                        },
                        delivered,
                    );
                }
                Err(e) => return (e, delivered),
            };
            last_frame = Instant::now();
            let converted = if frame.corrupted {
                Err("the driver flagged the buffer corrupted".to_owned())
            } else {
                match self.role {
                    Role::Grabber => {
                        layout.split_into(frame.bytes, stride, scratch.each_mut().map(|b| &mut **b))
                    }
                    Role::Camera(c) => layout.luma_into(frame.bytes, stride, &mut scratch[c]),
                }
                .map_err(|e| e.to_string())
            };
            let mut shared = self.lock();
            let c = &mut shared.counters;
            c.dropped += frame.dropped;
            c.dequeue_stamps += u64::from(frame.stamp_source == StampSource::Dequeue);
            match converted {
                Ok(()) => {
                    c.frames += 1;
                    delivered = true;
                    let cams = match self.role {
                        Role::Grabber => 0..CAMERAS,
                        Role::Camera(c) => c..c + 1,
                    };
                    for cam in cams {
                        shared.rings.push(
                            cam,
                            frame.stamp_ns,
                            frame.dequeued_ns,
                            &mut scratch[cam],
                        );
                    }
                }
                Err(why) => {
                    c.bad_frames += 1;
                    let total = c.bad_frames;
                    drop(shared);
                    // Rate limited (1st, 2nd, 4th...): a bad camera repeats at its frame rate.
                    if total.is_power_of_two() {
                        tracing::warn!(device = camera.name(), reason = %why, total, "frame skipped");
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn one_device_is_a_grabber_three_are_cameras_anything_else_says_why() {
        assert_eq!(
            Rig::parse("/dev/video0").unwrap(),
            Rig::Grabber("/dev/video0".into())
        );
        assert_eq!(
            Rig::parse("/dev/a, /dev/b,/dev/c").unwrap(),
            Rig::Cameras(["/dev/a".into(), "/dev/b".into(), "/dev/c".into()])
        );
        let two = Rig::parse("/dev/a,/dev/b").unwrap_err();
        assert!(two.contains("2 devices"), "{two}");
        let empty = Rig::parse("/dev/a,,/dev/c").unwrap_err();
        assert!(empty.contains("empty"), "{empty}");
    }

    #[test]
    fn a_missing_device_is_retried_and_named() {
        let cfg = Config {
            retry_initial_ms: 10,
            retry_max_ms: 20,
            ..Config::default()
        };
        let rig = Rig::parse("/nonexistent/video9").unwrap();
        let v = V4l2::start(&rig, &cfg, &Shutdown::manual()).unwrap();
        let deadline = Instant::now() + Duration::from_secs(20);
        while v.counters().reconnects < 2 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(v.counters().reconnects >= 2, "the device is retried");
        let shared = v.lock();
        assert_eq!(shared.fatal, None);
        let why = shared.down[0].clone().unwrap();
        assert!(why.contains("/nonexistent/video9: no such device"), "{why}");
    }

    #[test]
    fn a_node_that_is_not_a_camera_stops_the_process_naming_it() {
        let rig = Rig::parse("/dev/null").unwrap();
        let mut v = V4l2::start(&rig, &Config::default(), &Shutdown::manual()).unwrap();
        let deadline = Instant::now() + Duration::from_secs(20);
        while v.lock().fatal.is_none() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        let fatal = v.lock().fatal.clone().unwrap();
        assert_eq!(
            fatal,
            "/dev/null (not a V4L2 device) is not a video capture device with streaming I/O"
        );
        drop(v.threads.drain(..));
    }
}
