use super::{Header, Qos};
use crate::validate::Invalid;
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

pub const CAMERAS: usize = 3;
pub const IMAGE_WIDTH: usize = 640;
pub const IMAGE_HEIGHT: usize = 480;
pub const IMAGE_PIXELS: usize = IMAGE_WIDTH * IMAGE_HEIGHT;

/// Three synchronised 8-bit gray images, row-major, one per camera.
///
/// 900 KiB: publishers write it in place with [`crate::loan_zeroed`], never on the stack.
#[repr(C)]
#[derive(Debug, Clone, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[type_name("robot::TrinocularFrame/v1")]
pub struct TrinocularFrame {
    pub header: Header,
    pub width: u32,
    pub height: u32,
    /// Counts frames since the grabber started (a gap means a dropped frame).
    pub frame_index: u64,
    pub image: [[u8; IMAGE_PIXELS]; CAMERAS],
}

const _: () = assert!(core::mem::size_of::<TrinocularFrame>() == 280 + 16 + CAMERAS * IMAGE_PIXELS);
const _: () = assert!(core::mem::align_of::<TrinocularFrame>() == 8);

topic!(
    TrinocularFrame,
    "camera/trinocular",
    Qos {
        subscriber_buffer: 2,
        max_subscribers: 8,
        ..Qos::STREAM
    }
);

impl TrinocularFrame {
    fn check(&self) -> Result<(), Invalid> {
        if self.width as usize != IMAGE_WIDTH || self.height as usize != IMAGE_HEIGHT {
            return Err(Invalid::new("width", "image size is not 640x480"));
        }
        Ok(())
    }
}
