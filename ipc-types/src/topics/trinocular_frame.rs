use super::{Header, Qos, Topic, Zeroable};
use crate::validate::Invalid;
use iceoryx2::prelude::ZeroCopySend;

pub const CAMERAS: usize = 3;
pub const IMAGE_WIDTH: usize = 640;
pub const IMAGE_HEIGHT: usize = 480;
pub const IMAGE_PIXELS: usize = IMAGE_WIDTH * IMAGE_HEIGHT;

/// Three synchronised 8-bit gray images, row-major, one per camera.
///
/// 900 KiB: publishers write it in place with [`crate::loan_zeroed`], never on the stack.
#[repr(C)]
#[derive(Debug, Clone, PartialEq, ZeroCopySend)]
#[type_name("robot::TrinocularFrame/v1")]
pub struct TrinocularFrame {
    pub header: Header,
    pub width: u32,
    pub height: u32,
    /// Counts frames since the grabber started (a gap means a dropped frame).
    pub frame_index: u64,
    pub image: [[u8; IMAGE_PIXELS]; CAMERAS],
}

// SAFETY: integers, floats and arrays of them only.
#[allow(unsafe_code)]
unsafe impl Zeroable for TrinocularFrame {}

const _: () = assert!(core::mem::size_of::<TrinocularFrame>() == 280 + 16 + CAMERAS * IMAGE_PIXELS);
const _: () = assert!(core::mem::align_of::<TrinocularFrame>() == 8);

impl Topic for TrinocularFrame {
    const SERVICE: &'static str = "camera/trinocular";
    const QOS: Qos = Qos {
        subscriber_buffer: 2,
        max_subscribers: 8,
        ..Qos::STREAM
    };

    fn header(&self) -> &Header {
        &self.header
    }

    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }

    fn validate(&self) -> Result<(), Invalid> {
        self.header.validate()?;
        if self.width as usize != IMAGE_WIDTH || self.height as usize != IMAGE_HEIGHT {
            return Err(Invalid::new("width", "image size is not 640x480"));
        }
        Ok(())
    }
}
