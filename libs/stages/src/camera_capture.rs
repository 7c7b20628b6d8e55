//! camera-capture's step (DESIGN.md sections 1 and 3): when a frame is due, and the
//! `camera/trinocular` sample made of a grabbed RGB frame.
//!
//! [`Ticker`] gives the frame times at `rate_hz`; [`Capture::on_grabbed`] turns the newest
//! `sim/frame_grabber` frame (what an RGB frame grabber delivers: channel `i` is camera `i`)
//! into the three images ([`convert::Layout::split_into`]), unless it was already published or is
//! older than `max_frame_age_ms`. The sample carries the grabber's trace plus this stage's
//! `received` stamp, and `header.stamp_ns` is the exposure time.

//!
//! A real rig's frames (camera-capture's `v4l2` source) go through the pure parts of its
//! driver here: [`convert`] (the V4L2 pixel formats to the three gray images), [`stamp`] (driver
//! timestamps on the robot clock) and [`triplet`] (the newest images per camera, and the
//! triplet of them to publish).

pub mod convert;
pub mod stamp;
pub mod triplet;

use crate::config::{ConfigError, require};
use ipc_types::{GrabbedFrame, IMAGE_HEIGHT, IMAGE_WIDTH, Stage, TraceEvent, TrinocularFrame};
use serde::{Deserialize, Serialize};

/// `deploy/config/camera-capture.toml`. Every key is optional; the defaults are documented on
/// each field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Frames published per second (default 1.0: vision gives the initial door pose, it does
    /// not close the control loop).
    pub rate_hz: f64,
    /// `sim` and `v4l2`: a frame (a triplet) older than this at a tick is stale and not
    /// published (default 1500 ms).
    pub max_frame_age_ms: u64,
    /// `pgm`: start over at the first triplet after the last (default true); otherwise the
    /// process stops publishing and reports degraded.
    pub pgm_loop: bool,
    /// `v4l2`: the driver's buffer ring, per device (default 4: one being filled, one being
    /// read, two spare for a slow reader).
    pub v4l2_buffers: u32,
    /// `v4l2` with three cameras: the largest spread of the three exposure times in a triplet
    /// (default 20 ms, under one frame of free-running 30 fps cameras; hardware-triggered
    /// cameras stay well inside it).
    pub v4l2_max_skew_ms: u64,
    /// `v4l2`: a device that delivers no frame for this long is closed and reopened (default
    /// 2000 ms).
    pub v4l2_frame_timeout_ms: u64,
    /// `v4l2`: the first wait before reopening a lost device, doubling up to `retry_max_ms`
    /// (defaults 100 ms and 2000 ms, as the serial drivers).
    pub retry_initial_ms: u64,
    pub retry_max_ms: u64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            rate_hz: 1.0,
            max_frame_age_ms: 1500,
            pgm_loop: true,
            v4l2_buffers: 4,
            v4l2_max_skew_ms: 20,
            v4l2_frame_timeout_ms: 2000,
            retry_initial_ms: 100,
            retry_max_ms: 2000,
        }
    }
}

impl Config {
    pub fn validate(self) -> Result<Self, ConfigError> {
        require(
            self.rate_hz.is_finite() && (0.01..=30.0).contains(&self.rate_hz),
            "rate_hz",
            "must be 0.01 to 30",
        )?;
        require(
            (1..=60_000).contains(&self.max_frame_age_ms),
            "max_frame_age_ms",
            "must be 1 to 60000",
        )?;
        require(
            (2..=32).contains(&self.v4l2_buffers),
            "v4l2_buffers",
            "must be 2 to 32",
        )?;
        require(
            self.v4l2_max_skew_ms <= 1000,
            "v4l2_max_skew_ms",
            "must be 0 to 1000",
        )?;
        require(
            (100..=60_000).contains(&self.v4l2_frame_timeout_ms),
            "v4l2_frame_timeout_ms",
            "must be 100 to 60000",
        )?;
        require(
            (1..=60_000).contains(&self.retry_initial_ms),
            "retry_initial_ms",
            "must be 1 to 60000",
        )?;
        require(
            (self.retry_initial_ms..=600_000).contains(&self.retry_max_ms),
            "retry_max_ms",
            "must be at least retry_initial_ms and at most 600000",
        )?;
        Ok(self)
    }

    /// The time between two frames.
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }
}

/// The frame times at a fixed rate: due once per period, never in a burst after a stall.
#[derive(Debug, Clone)]
pub struct Ticker {
    period_ns: u64,
    next_ns: Option<u64>,
}

impl Ticker {
    pub fn new(cfg: &Config) -> Self {
        Ticker {
            period_ns: cfg.period_ns().max(1),
            next_ns: None,
        }
    }

    /// Whether a frame is due at `now_ns` (the first call is). A caller that fell behind by
    /// more than a period (a stalled machine) keeps the rate from now instead of catching up.
    pub fn due(&mut self, now_ns: u64) -> bool {
        let next = *self.next_ns.get_or_insert(now_ns);
        if now_ns < next {
            return false;
        }
        let mut following = next + self.period_ns;
        if following < now_ns {
            following = now_ns + self.period_ns;
        }
        self.next_ns = Some(following);
        true
    }

    /// When the next frame is due (now, before the first).
    pub fn next_ns(&self) -> Option<u64> {
        self.next_ns
    }
}

/// Why a tick published nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoFrame {
    NotNew,
    Stale,
}

impl NoFrame {
    pub fn reason(self) -> &'static str {
        match self {
            NoFrame::NotNew => "no new frame from the cameras",
            NoFrame::Stale => "the cameras' newest frame is stale",
        }
    }
}

/// The step of camera-capture's `sim` source: which grabbed frames become `camera/trinocular`.
#[derive(Debug, Clone)]
pub struct Capture {
    max_frame_age_ns: u64,
    last_index: Option<u64>,
    published: u64,
}

/// A grabbed frame to publish.
#[derive(Debug)]
pub struct Captured<'a> {
    grabbed: &'a GrabbedFrame,
    received_ns: u64,
    frame_index: u64,
}

impl Captured<'_> {
    /// Writes the three images into a (zeroed) `camera/trinocular` sample.
    pub fn fill(&self, f: &mut TrinocularFrame) {
        let g = self.grabbed;
        f.header.continue_trace(&g.header);
        f.header
            .stamp(Stage::CameraCapture, TraceEvent::Received, self.received_ns);
        f.header.stamp_ns = g.header.stamp_ns;
        f.width = IMAGE_WIDTH as u32;
        f.height = IMAGE_HEIGHT as u32;
        f.frame_index = self.frame_index;
        // The sample is the grabber's own, checked 640x480 by its validation: it always splits.
        let _ = convert::Layout::Rgb24.split_into(&g.rgb, IMAGE_WIDTH * 3, f.image.each_mut());
    }
}

impl Capture {
    pub fn new(cfg: &Config) -> Self {
        Capture {
            max_frame_age_ns: cfg.max_frame_age_ms * 1_000_000,
            last_index: None,
            published: 0,
        }
    }

    /// The newest grabbed frame at a tick at `now_ns`: the frame to publish, unless it was
    /// published already or is stale.
    pub fn on_grabbed<'a>(
        &mut self,
        now_ns: u64,
        g: &'a GrabbedFrame,
    ) -> Result<Captured<'a>, NoFrame> {
        if self.last_index == Some(g.frame_index) {
            return Err(NoFrame::NotNew);
        }
        if now_ns.saturating_sub(g.header.stamp_ns) > self.max_frame_age_ns {
            return Err(NoFrame::Stale);
        }
        self.last_index = Some(g.frame_index);
        let frame_index = self.published;
        self.published += 1;
        Ok(Captured {
            grabbed: g,
            received_ns: now_ns,
            frame_index,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use ipc_types::Topic;

    #[test]
    fn config_defaults_are_valid_and_bad_values_name_the_field() {
        Config::default().validate().unwrap();
        let bad = Config {
            rate_hz: 0.0,
            ..Config::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .starts_with("rate_hz")
        );
    }

    #[test]
    fn the_ticker_keeps_its_rate_and_does_not_burst() {
        let mut t = Ticker::new(&Config::default());
        let s = 1_000_000_000;
        assert!(t.due(5 * s));
        assert!(!t.due(5 * s + 1));
        assert!(t.due(6 * s));
        // stalled for 3.5 s: one frame now, the next a period later
        assert!(t.due(10 * s + s / 2));
        assert!(!t.due(11 * s));
        assert!(t.due(11 * s + s / 2));
    }

    #[test]
    fn a_grabbed_frame_is_published_once_and_not_when_stale() {
        let mut c = Capture::new(&Config::default());
        let mut g = GrabbedFrame::boxed_zeroed();
        g.frame_index = 4;
        g.header.stamp_ns = 1_000_000_000;
        g.rgb[3 * 10 + 2] = 77;
        let out = c.on_grabbed(1_200_000_000, &g).unwrap();
        let mut f = TrinocularFrame::boxed_zeroed();
        out.fill(&mut f);
        assert_eq!((f.frame_index, f.header.stamp_ns), (0, 1_000_000_000));
        assert_eq!(f.image[2][10], 77);
        assert_eq!(
            c.on_grabbed(1_300_000_000, &g).unwrap_err(),
            NoFrame::NotNew
        );
        g.frame_index = 5;
        assert_eq!(c.on_grabbed(2_600_000_000, &g).unwrap_err(), NoFrame::Stale);
    }
}
