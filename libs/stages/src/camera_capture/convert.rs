//! Pixel formats a V4L2 device delivers, and their conversion to the `TrinocularFrame` layout
//! (three 8-bit gray images of the rig's size, rows packed).
//!
//! Two uses, by what the device carries:
//! - a **frame grabber** with the three cameras on its R, G, B channels (DESIGN.md section 5):
//!   only the RGB formats keep the three channels apart ([`Layout::GRABBER`]);
//! - **one camera** per device: its gray level, taken straight from a GREY or YUYV image (the
//!   Y samples) or computed from a colour one with the BT.601 luma weights
//!   ([`Layout::CAMERA`]).
//!
//! Byte orders are those of the kernel's `pixfmt-rgb` and `pixfmt-yuyv` documentation. A row of
//! the device's buffer may be longer than its pixels (`bytesperline`, the stride).

use ipc_types::{CAMERAS, IMAGE_HEIGHT, IMAGE_PIXELS, IMAGE_WIDTH};

/// A packed pixel format this driver reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// `RGB3`: R, G, B.
    Rgb24,
    /// `BGR3`: B, G, R.
    Bgr24,
    /// `BX24`: X, R, G, B (the X byte is padding).
    Xrgb32,
    /// `YUYV`: Y0, U, Y1, V for two pixels.
    Yuyv,
    /// `GREY`: Y.
    Grey,
}

/// Why a buffer could not be converted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConvertError {
    #[error("the buffer holds {got} bytes, {need} are needed for {width}x{height} {layout}")]
    Short {
        got: usize,
        need: usize,
        width: usize,
        height: usize,
        layout: &'static str,
    },
    #[error("a stride of {stride} bytes is shorter than a {width}-pixel {layout} row")]
    Stride {
        stride: usize,
        width: usize,
        layout: &'static str,
    },
}

impl Layout {
    /// The formats a frame grabber may offer, in order of preference.
    pub const GRABBER: [Layout; 3] = [Layout::Rgb24, Layout::Bgr24, Layout::Xrgb32];
    /// The formats one camera may offer, in order of preference (gray first: no conversion).
    pub const CAMERA: [Layout; 5] = [
        Layout::Grey,
        Layout::Yuyv,
        Layout::Rgb24,
        Layout::Bgr24,
        Layout::Xrgb32,
    ];

    /// The V4L2 four-character code.
    pub fn fourcc(self) -> [u8; 4] {
        *match self {
            Layout::Rgb24 => b"RGB3",
            Layout::Bgr24 => b"BGR3",
            Layout::Xrgb32 => b"BX24",
            Layout::Yuyv => b"YUYV",
            Layout::Grey => b"GREY",
        }
    }

    pub fn from_fourcc(code: [u8; 4]) -> Option<Layout> {
        Layout::CAMERA.into_iter().find(|l| l.fourcc() == code)
    }

    /// The kernel's name for the format.
    pub fn name(self) -> &'static str {
        match self {
            Layout::Rgb24 => "RGB24",
            Layout::Bgr24 => "BGR24",
            Layout::Xrgb32 => "XRGB32",
            Layout::Yuyv => "YUYV",
            Layout::Grey => "GREY",
        }
    }

    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Layout::Rgb24 | Layout::Bgr24 => 3,
            Layout::Xrgb32 => 4,
            Layout::Yuyv => 2,
            Layout::Grey => 1,
        }
    }

    /// Where R, G and B sit in a pixel, for the RGB formats.
    fn rgb_offsets(self) -> Option<[usize; 3]> {
        match self {
            Layout::Rgb24 => Some([0, 1, 2]),
            Layout::Bgr24 => Some([2, 1, 0]),
            Layout::Xrgb32 => Some([1, 2, 3]),
            Layout::Yuyv | Layout::Grey => None,
        }
    }

    /// The rows of a `IMAGE_WIDTH x IMAGE_HEIGHT` image in `buf`, `stride` bytes apart.
    fn rows(self, buf: &[u8], stride: usize) -> Result<impl Iterator<Item = &[u8]>, ConvertError> {
        let row = IMAGE_WIDTH * self.bytes_per_pixel();
        if stride < row {
            return Err(ConvertError::Stride {
                stride,
                width: IMAGE_WIDTH,
                layout: self.name(),
            });
        }
        let need = stride * (IMAGE_HEIGHT - 1) + row;
        if buf.len() < need {
            return Err(ConvertError::Short {
                got: buf.len(),
                need,
                width: IMAGE_WIDTH,
                height: IMAGE_HEIGHT,
                layout: self.name(),
            });
        }
        Ok((0..IMAGE_HEIGHT).map(move |r| &buf[r * stride..r * stride + row]))
    }

    /// A grabber's frame: channel R to camera 0, G to camera 1, B to camera 2 (what an RGB
    /// frame grabber carrying three gray cameras delivers, DESIGN.md section 5; robot-sim's
    /// emulated one too).
    pub fn split_into(
        self,
        buf: &[u8],
        stride: usize,
        images: [&mut [u8; IMAGE_PIXELS]; CAMERAS],
    ) -> Result<(), ConvertError> {
        let Some(offsets) = self.rgb_offsets() else {
            // Not reachable through negotiation, which offers grabbers only GRABBER formats.
            return Err(ConvertError::Stride {
                stride,
                width: IMAGE_WIDTH,
                layout: self.name(),
            });
        };
        let bpp = self.bytes_per_pixel();
        let mut images = images;
        for (r, row) in self.rows(buf, stride)?.enumerate() {
            let out = r * IMAGE_WIDTH..(r + 1) * IMAGE_WIDTH;
            for (cam, image) in images.iter_mut().enumerate() {
                let o = offsets[cam];
                for (px, dst) in row.chunks_exact(bpp).zip(&mut image[out.clone()]) {
                    *dst = px[o];
                }
            }
        }
        Ok(())
    }

    /// One camera's frame as its gray level.
    pub fn luma_into(
        self,
        buf: &[u8],
        stride: usize,
        image: &mut [u8; IMAGE_PIXELS],
    ) -> Result<(), ConvertError> {
        let bpp = self.bytes_per_pixel();
        for (r, row) in self.rows(buf, stride)?.enumerate() {
            let out = &mut image[r * IMAGE_WIDTH..(r + 1) * IMAGE_WIDTH];
            match self.rgb_offsets() {
                Some([ro, go, bo]) => {
                    for (px, dst) in row.chunks_exact(bpp).zip(out) {
                        *dst = luma(px[ro], px[go], px[bo]);
                    }
                }
                None => {
                    // GREY: every byte is a Y; YUYV: every other byte, from the first.
                    for (y, dst) in row.iter().step_by(bpp).zip(out) {
                        *dst = *y;
                    }
                }
            }
        }
        Ok(())
    }
}

/// BT.601 luma, in integer arithmetic (weights 77, 150, 29 of 256), rounded.
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    ((77 * u32::from(r) + 150 * u32::from(g) + 29 * u32::from(b) + 128) >> 8) as u8
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    /// Three test images, each with its own pattern, so a channel swap cannot go unnoticed.
    fn cameras() -> [Vec<u8>; CAMERAS] {
        [0, 1, 2].map(|cam| {
            (0..IMAGE_PIXELS)
                .map(|i| ((i % IMAGE_WIDTH) * (cam + 1) + (i / IMAGE_WIDTH) * 7 + cam * 50) as u8)
                .collect()
        })
    }

    /// A buffer laid out as the kernel documents `layout`, rows `stride` bytes apart (the padding
    /// filled with 0xEE, which must never show up in an image).
    fn buffer(layout: Layout, stride: usize, pixel: impl Fn(usize) -> Vec<u8>) -> Vec<u8> {
        let mut buf = vec![0xEE; stride * IMAGE_HEIGHT];
        for r in 0..IMAGE_HEIGHT {
            let mut row = Vec::new();
            for c in 0..IMAGE_WIDTH {
                row.extend(pixel(r * IMAGE_WIDTH + c));
            }
            if layout == Layout::Yuyv {
                // pixel() gave (Y, chroma) per pixel: the U of even pixels, the V of odd ones
                assert_eq!(row.len(), IMAGE_WIDTH * 2);
            }
            buf[r * stride..r * stride + row.len()].copy_from_slice(&row);
        }
        buf
    }

    fn boxed() -> [Box<[u8; IMAGE_PIXELS]>; CAMERAS] {
        std::array::from_fn(|_| Box::new([0; IMAGE_PIXELS]))
    }

    fn each(images: &mut [Box<[u8; IMAGE_PIXELS]>; CAMERAS]) -> [&mut [u8; IMAGE_PIXELS]; CAMERAS] {
        images.each_mut().map(|b| &mut **b)
    }

    #[test]
    fn a_grabber_frame_splits_into_its_three_cameras_in_every_rgb_format() {
        let cams = cameras();
        for layout in Layout::GRABBER {
            let stride = IMAGE_WIDTH * layout.bytes_per_pixel() + 64;
            let buf = buffer(layout, stride, |i| {
                let (r, g, b) = (cams[0][i], cams[1][i], cams[2][i]);
                match layout {
                    Layout::Rgb24 => vec![r, g, b],
                    Layout::Bgr24 => vec![b, g, r],
                    Layout::Xrgb32 => vec![0xEE, r, g, b],
                    _ => unreachable!(),
                }
            });
            let mut images = boxed();
            layout.split_into(&buf, stride, each(&mut images)).unwrap();
            for cam in 0..CAMERAS {
                assert!(images[cam][..] == cams[cam][..], "{layout:?} camera {cam}");
            }
        }
    }

    #[test]
    fn a_camera_frame_becomes_its_gray_level_in_every_format() {
        let gray = &cameras()[1];
        for layout in Layout::CAMERA {
            let stride = IMAGE_WIDTH * layout.bytes_per_pixel() + 2;
            let buf = buffer(layout, stride, |i| {
                let y = gray[i];
                match layout {
                    Layout::Grey => vec![y],
                    Layout::Yuyv => vec![y, if i % 2 == 0 { 0x40 } else { 0xC0 }],
                    Layout::Rgb24 | Layout::Bgr24 => vec![y, y, y],
                    Layout::Xrgb32 => vec![0xEE, y, y, y],
                }
            });
            let mut image = Box::new([0; IMAGE_PIXELS]);
            layout.luma_into(&buf, stride, &mut image).unwrap();
            assert!(image[..] == gray[..], "{layout:?}");
        }
    }

    #[test]
    fn luma_weighs_green_most_and_keeps_gray_and_the_extremes() {
        assert_eq!(luma(0, 0, 0), 0);
        assert_eq!(luma(255, 255, 255), 255);
        assert_eq!(luma(90, 90, 90), 90);
        assert!(luma(0, 200, 0) > luma(200, 0, 0) && luma(200, 0, 0) > luma(0, 0, 200));
        assert_eq!(luma(255, 0, 0), 77);
    }

    #[test]
    fn short_buffers_and_strides_are_errors_not_panics() {
        let mut image = Box::new([0; IMAGE_PIXELS]);
        let err = Layout::Grey
            .luma_into(&[0; 100], IMAGE_WIDTH, &mut image)
            .unwrap_err();
        assert!(err.to_string().contains("holds 100 bytes"), "{err}");
        let err = Layout::Rgb24
            .split_into(&vec![0; IMAGE_PIXELS * 3], IMAGE_WIDTH, each(&mut boxed()))
            .unwrap_err();
        assert!(err.to_string().contains("stride of 640"), "{err}");
        // the last row needs no padding after it
        let stride = IMAGE_WIDTH + 16;
        let exact = stride * (IMAGE_HEIGHT - 1) + IMAGE_WIDTH;
        Layout::Grey
            .luma_into(&vec![1; exact], stride, &mut image)
            .unwrap();
    }

    #[test]
    fn the_simulated_grabber_round_trips_through_the_split() {
        let cams = cameras();
        let mut rgb = vec![0u8; ipc_types::RGB_BYTES];
        ipc_types::interleave_channels([&cams[0], &cams[1], &cams[2]], &mut rgb);
        let mut images = boxed();
        Layout::Rgb24
            .split_into(&rgb, IMAGE_WIDTH * 3, each(&mut images))
            .unwrap();
        for cam in 0..CAMERAS {
            assert!(images[cam][..] == cams[cam][..], "camera {cam}");
        }
    }

    #[test]
    fn fourcc_codes_round_trip() {
        for layout in Layout::CAMERA {
            assert_eq!(Layout::from_fourcc(layout.fourcc()), Some(layout));
        }
        assert_eq!(Layout::from_fourcc(*b"MJPG"), None);
    }
}
