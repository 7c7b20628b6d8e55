use super::trinocular_frame::{CAMERAS, IMAGE_HEIGHT, IMAGE_PIXELS, IMAGE_WIDTH};
use super::{Header, Qos};
use crate::validate::Invalid;
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Bytes of one interleaved RGB frame.
pub const RGB_BYTES: usize = CAMERAS * IMAGE_PIXELS;

/// What the simulated frame grabber delivers, in the form a real RGB grabber gives it: one
/// 640x480 frame, row-major, 3 bytes per pixel, channel `i` (R, G, B) carrying the gray image of
/// camera `i` of the rig. Only `robot-sim` publishes it and only `camera-capture --source sim`
/// reads it: the pipeline sees `camera/trinocular`.
///
/// 900 KiB: written in place with [`crate::loan_zeroed`], never on the stack.
#[repr(C)]
#[derive(Debug, Clone, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[type_name("robot::GrabbedFrame/v1")]
pub struct GrabbedFrame {
    /// `stamp_ns`: when the frame was exposed (the robot pose it shows).
    pub header: Header,
    pub width: u32,
    pub height: u32,
    /// Counts frames since the grabber started (a gap means a dropped frame).
    pub frame_index: u64,
    pub rgb: [u8; RGB_BYTES],
}

const _: () = assert!(core::mem::size_of::<GrabbedFrame>() == 280 + 16 + RGB_BYTES);
const _: () = assert!(core::mem::align_of::<GrabbedFrame>() == 8);

topic!(
    GrabbedFrame,
    "sim/frame_grabber",
    Qos {
        // A capture process started later gets the newest frame at once; capture only ever
        // wants the newest, tools (robotctl echo) may lag one frame.
        history: 1,
        subscriber_buffer: 2,
        max_publishers: 1,
        max_subscribers: 8,
        max_loans: 1,
    }
);

/// What an RGB frame grabber does with three synchronised cameras: byte `3 p + i` is pixel
/// `p` of camera `i` (camera-capture splits it back, `stages::camera_capture::convert`).
/// Only as many pixels as the shortest input holds are written (never a panic on a short one).
pub fn interleave_channels(images: [&[u8]; CAMERAS], rgb: &mut [u8]) {
    debug_assert!(images.iter().all(|i| i.len() * CAMERAS == rgb.len()));
    let [a, b, c] = images;
    for (((px, a), b), c) in rgb.chunks_exact_mut(CAMERAS).zip(a).zip(b).zip(c) {
        px[0] = *a;
        px[1] = *b;
        px[2] = *c;
    }
}

impl GrabbedFrame {
    fn check(&self) -> Result<(), Invalid> {
        if self.width as usize != IMAGE_WIDTH || self.height as usize != IMAGE_HEIGHT {
            return Err(Invalid::new("width", "frame size is not 640x480"));
        }
        Ok(())
    }
}
