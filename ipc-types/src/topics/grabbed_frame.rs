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

/// Splits an interleaved RGB frame (`rgb.len() == 3 * pixels`) into the gray images of the
/// three cameras: byte `3 p + i` is pixel `p` of camera `i`. Any RGB grabber's buffer in this
/// layout can be split with it. A shorter buffer fills only the pixels it holds.
pub fn split_channels(rgb: &[u8], images: &mut [[u8; IMAGE_PIXELS]; CAMERAS]) {
    debug_assert_eq!(rgb.len(), RGB_BYTES);
    let [a, b, c] = images;
    for (((px, a), b), c) in rgb
        .chunks_exact(CAMERAS)
        .zip(a.iter_mut())
        .zip(b.iter_mut())
        .zip(c.iter_mut())
    {
        *a = px[0];
        *b = px[1];
        *c = px[2];
    }
}

/// The inverse of [`split_channels`]: what a grabber does with three synchronised cameras.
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn channel_i_of_the_grabbed_frame_is_camera_i() {
        let mut rgb = vec![0u8; RGB_BYTES];
        for (k, b) in rgb.iter_mut().enumerate() {
            // Pixel p, channel i -> a value that names both.
            let (p, i) = (k / 3, k % 3);
            *b = ((p * 7 + i * 101) % 256) as u8;
        }
        // On the heap: three images are 900 KiB.
        let mut storage = vec![[0u8; IMAGE_PIXELS]; CAMERAS];
        let images: &mut [[u8; IMAGE_PIXELS]; CAMERAS] = (&mut storage[..]).try_into().unwrap();
        split_channels(&rgb, images);
        for (i, image) in images.iter().enumerate() {
            for p in [0, 1, 639, 640, IMAGE_PIXELS / 2, IMAGE_PIXELS - 1] {
                assert_eq!(
                    image[p],
                    ((p * 7 + i * 101) % 256) as u8,
                    "camera {i} pixel {p}"
                );
            }
        }
        let mut back = vec![0u8; RGB_BYTES];
        interleave_channels([&images[0], &images[1], &images[2]], &mut back);
        assert_eq!(back, rgb);
    }
}
