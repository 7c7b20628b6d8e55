//! One V4L2 capture device, through the `v4l` crate: opened, its format negotiated, streaming
//! from a ring of mmap buffers, each frame dequeued with its driver timestamp.

use ipc_types::{IMAGE_HEIGHT, IMAGE_WIDTH};
use stages::camera_capture::convert::Layout;
use stages::camera_capture::stamp::{self, StampSource};
use std::io;
use std::path::{Path, PathBuf};
use std::time::Duration;
use v4l::buffer::{Flags, Type};
use v4l::capability::Flags as Caps;
use v4l::framesize::FrameSizeEnum;
use v4l::io::mmap::Stream;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture;
use v4l::{Device, FourCC};

/// Why a device cannot be used (now, or at all).
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    #[error("{dev}: no such device")]
    Missing { dev: String },
    #[error("{dev}: {what}: {source}")]
    Io {
        dev: String,
        what: &'static str,
        #[source]
        source: io::Error,
    },
    #[error("{dev}: no frame for {ms} ms")]
    Silent { dev: String, ms: u64 },
    #[error("{dev}: no first frame after starting the stream")]
    NoFirstFrame { dev: String },
    #[error("{dev} ({card}) is not a video capture device with streaming I/O")]
    NotCapture { dev: String, card: String },
    #[error(
        "{dev} ({card}) offers none of the formats read for {role} ({wanted}); it offers {offered}"
    )]
    NoFormat {
        dev: String,
        card: String,
        role: &'static str,
        wanted: String,
        offered: String,
    },
    #[error(
        "{dev} ({card}) cannot deliver the rig's {want_w}x{want_h} in {format}: it gave \
         {got_w}x{got_h}; its sizes are {sizes}"
    )]
    Size {
        dev: String,
        card: String,
        format: &'static str,
        want_w: usize,
        want_h: usize,
        got_w: u32,
        got_h: u32,
        sizes: String,
    },
}

impl DeviceError {
    /// What kind of error, for rate-limited logging of a repeated one.
    pub fn kind(&self) -> &'static str {
        match self {
            DeviceError::Missing { .. } => "missing",
            DeviceError::Io { what, .. } => what,
            DeviceError::Silent { .. } => "silent",
            DeviceError::NoFirstFrame { .. } => "no first frame",
            DeviceError::NotCapture { .. } => "not a capture device",
            DeviceError::NoFormat { .. } => "no format",
            DeviceError::Size { .. } => "size",
        }
    }

    /// An error that reopening cannot cure: the device is not what the rig needs.
    pub fn is_fatal(&self) -> bool {
        matches!(
            self,
            DeviceError::NotCapture { .. }
                | DeviceError::NoFormat { .. }
                | DeviceError::Size { .. }
        )
    }
}

/// An open, streaming device.
pub struct Camera {
    dev: String,
    // Declared before `device`: the stream stops and unmaps its buffers before the device
    // closes.
    stream: Stream<'static>,
    _device: Device,
    pub layout: Layout,
    /// Bytes from one row to the next in a buffer.
    pub stride: usize,
    pub card: String,
    last_sequence: Option<u32>,
    /// How long [`Camera::next`] waits for a frame once streaming.
    poll_ms: i32,
    /// Whether the stream is on (the first `next` turns it on).
    started: bool,
}

impl std::fmt::Debug for Camera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Camera")
            .field("dev", &self.dev)
            .field("layout", &self.layout)
            .field("stride", &self.stride)
            .field("card", &self.card)
            .finish()
    }
}

/// A dequeued frame, valid until the next call.
#[derive(Debug)]
pub struct Frame<'a> {
    pub bytes: &'a [u8],
    pub stamp_ns: u64,
    pub stamp_source: StampSource,
    pub dequeued_ns: u64,
    /// Frames the driver dropped since the previous one (a gap in its sequence numbers).
    pub dropped: u64,
    /// The driver flagged the buffer as corrupted.
    pub corrupted: bool,
}

fn fourcc_name(f: FourCC) -> String {
    String::from_utf8_lossy(&f.repr).into_owned()
}

impl Camera {
    /// Opens `path`, negotiates the first of `wanted` it offers at the rig's image size, and
    /// prepares `buffers` mmap buffers. The first frame may take `first_frame` (a camera's
    /// start-up); after it, [`Camera::next`] waits at most `poll` for one.
    pub fn open(
        path: &Path,
        wanted: &[Layout],
        role: &'static str,
        buffers: u32,
        poll: Duration,
        first_frame: Duration,
    ) -> Result<Camera, DeviceError> {
        let dev = path.display().to_string();
        let io_err = |what| {
            let dev = dev.clone();
            move |source: io::Error| DeviceError::Io { dev, what, source }
        };
        let device = Device::with_path(path).map_err(|e| match e.kind() {
            io::ErrorKind::NotFound => DeviceError::Missing { dev: dev.clone() },
            _ => io_err("opening")(e),
        })?;
        let caps = device.query_caps().map_err(|e| match e.raw_os_error() {
            // ENOTTY: the node answers no V4L2 request at all
            Some(25) => DeviceError::NotCapture {
                dev: dev.clone(),
                card: "not a V4L2 device".into(),
            },
            _ => io_err("querying capabilities")(e),
        })?;
        let card = caps.card.clone();
        if !caps
            .capabilities
            .contains(Caps::VIDEO_CAPTURE | Caps::STREAMING)
        {
            return Err(DeviceError::NotCapture { dev, card });
        }
        let offered = device
            .enum_formats()
            .map_err(io_err("listing formats"))?
            .into_iter()
            .map(|d| d.fourcc)
            .collect::<Vec<_>>();
        let Some(layout) = wanted
            .iter()
            .copied()
            .find(|l| offered.contains(&FourCC::new(&l.fourcc())))
        else {
            return Err(DeviceError::NoFormat {
                dev,
                card,
                role,
                wanted: names(wanted.iter().map(|l| l.name().to_owned())),
                offered: names(offered.into_iter().map(fourcc_name)),
            });
        };
        let mut format = device.format().map_err(io_err("reading the format"))?;
        format.width = IMAGE_WIDTH as u32;
        format.height = IMAGE_HEIGHT as u32;
        format.fourcc = FourCC::new(&layout.fourcc());
        let format = device
            .set_format(&format)
            .map_err(io_err("setting the format"))?;
        if format.fourcc != FourCC::new(&layout.fourcc()) {
            return Err(DeviceError::NoFormat {
                dev,
                card,
                role,
                wanted: layout.name().to_owned(),
                offered: format!("{} when asked for it", fourcc_name(format.fourcc)),
            });
        }
        if (format.width, format.height) != (IMAGE_WIDTH as u32, IMAGE_HEIGHT as u32) {
            return Err(DeviceError::Size {
                dev,
                card,
                format: layout.name(),
                want_w: IMAGE_WIDTH,
                want_h: IMAGE_HEIGHT,
                got_w: format.width,
                got_h: format.height,
                sizes: sizes(&device, layout),
            });
        }
        let stride = (format.stride as usize).max(IMAGE_WIDTH * layout.bytes_per_pixel());
        let mut stream = Stream::with_buffers(&device, Type::VideoCapture, buffers)
            .map_err(io_err("allocating the mmap buffers"))?;
        // The stream's own wait bounds the first frame only: later ones are waited for in
        // `next`, before the stream is asked (see there).
        stream.set_timeout(first_frame);
        Ok(Camera {
            dev,
            stream,
            _device: device,
            layout,
            stride,
            card,
            last_sequence: None,
            poll_ms: i32::try_from(poll.as_millis()).unwrap_or(i32::MAX),
            started: false,
        })
    }

    /// The next frame; `Ok(None)` when none came within the poll time.
    ///
    /// The `v4l` stream hands the previous buffer back to the driver at the start of each
    /// `next()`, also after a `next()` that timed out and so dequeued nothing: the same buffer
    /// would then be queued twice, which the driver refuses (EINVAL). So once streaming, this
    /// polls the device itself and calls `next()` only when a frame is ready; a `next()` that
    /// still times out (the first frame did not come) ends the stream as a silent device.
    pub fn next(
        &mut self,
        now_ns: impl Fn() -> u64,
        max_latency_ns: u64,
    ) -> Result<Option<Frame<'_>>, DeviceError> {
        if self.started {
            let ready = self
                .stream
                .handle()
                .poll(nix::poll::PollFlags::POLLIN.bits(), self.poll_ms)
                .map_err(|source| DeviceError::Io {
                    dev: self.dev.clone(),
                    what: "waiting for a frame",
                    source,
                })?;
            if ready == 0 {
                return Ok(None);
            }
        }
        self.started = true;
        let (bytes, meta) = match self.stream.next() {
            Ok(f) => f,
            Err(e) if e.kind() == io::ErrorKind::TimedOut => {
                return Err(DeviceError::NoFirstFrame {
                    dev: self.dev.clone(),
                });
            }
            Err(source) => {
                return Err(DeviceError::Io {
                    dev: self.dev.clone(),
                    what: "dequeuing a frame",
                    source,
                });
            }
        };
        let dequeued_ns = now_ns();
        let monotonic = meta.flags & Flags::TIMESTAMP_MASK == Flags::TIMESTAMP_MONOTONIC;
        let driver_ns = stamp::timeval_ns(meta.timestamp.sec, meta.timestamp.usec);
        let (stamp_ns, stamp_source) =
            stamp::exposure_ns(driver_ns, monotonic, dequeued_ns, max_latency_ns);
        let dropped = self.last_sequence.map_or(0, |last| {
            u64::from(meta.sequence.wrapping_sub(last).saturating_sub(1))
        });
        self.last_sequence = Some(meta.sequence);
        let used = (meta.bytesused as usize).min(bytes.len());
        Ok(Some(Frame {
            bytes: &bytes[..used],
            stamp_ns,
            stamp_source,
            dequeued_ns,
            dropped,
            corrupted: meta.flags.contains(Flags::ERROR),
        }))
    }

    pub fn name(&self) -> &str {
        &self.dev
    }
}

fn names(items: impl Iterator<Item = String>) -> String {
    let v: Vec<String> = items.collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}

/// The frame sizes a device lists for `layout`, for the error that says it lacks the rig's.
fn sizes(device: &Device, layout: Layout) -> String {
    let Ok(sizes) = device.enum_framesizes(FourCC::new(&layout.fourcc())) else {
        return "not listed".into();
    };
    names(sizes.into_iter().map(|s| match s.size {
        FrameSizeEnum::Discrete(d) => format!("{}x{}", d.width, d.height),
        FrameSizeEnum::Stepwise(s) => format!(
            "{}-{}x{}-{}",
            s.min_width, s.max_width, s.min_height, s.max_height
        ),
    }))
}

/// The V4L2 capture devices of this machine (`/dev/video*`), for the hardware test and errors.
pub fn video_nodes() -> Vec<PathBuf> {
    let mut nodes: Vec<PathBuf> = std::fs::read_dir("/dev")
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("video"))
        })
        .collect();
    nodes.sort();
    nodes
}
