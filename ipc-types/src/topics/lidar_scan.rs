use super::{Header, Qos, check_count, check_finite_f32};
use crate::validate::{Invalid, check_finite};
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Beams of the largest scan: 1081 steps over 270 degrees (Hokuyo UTM-30LX class).
pub const MAX_BEAMS: usize = 1081;

/// One laser scan as read from the device, in the laser frame, not motion corrected.
///
/// `header.stamp_ns` is the host time of the first beam; beam `i` was measured at
/// `stamp_ns + i * beam_dt_ns`. Published by lidar-stream at 10 Hz: a sensor turning faster
/// sends only every n-th revolution.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::LidarScan/v1")]
pub struct LidarScan {
    pub header: Header,
    /// The sensor's own 24-bit millisecond counter at the scan (for diagnostics).
    pub device_stamp_ms: u32,
    /// Beams in use in `range_m`.
    pub count: u32,
    /// Time between two consecutive beams.
    pub beam_dt_ns: u32,
    /// Duration of one revolution; samples are further apart when revolutions are skipped.
    pub scan_period_ns: u32,
    /// Angle of beam 0 in the laser frame (counter-clockwise, 0 = forward).
    pub first_angle_rad: f32,
    /// Angle between consecutive beams (positive: counter-clockwise order).
    pub angle_step_rad: f32,
    pub min_range_m: f32,
    pub max_range_m: f32,
    /// Range of each beam; 0 means no return (out of range, or an error code from the device).
    pub range_m: [f32; MAX_BEAMS],
    pub _reserved: u32,
}

const _: () = assert!(core::mem::size_of::<LidarScan>() == 280 + 32 + 4 * MAX_BEAMS + 4);
const _: () = assert!(core::mem::align_of::<LidarScan>() == 8);

impl LidarScan {
    /// The beams in use.
    pub fn ranges(&self) -> &[f32] {
        &self.range_m[..(self.count as usize).min(MAX_BEAMS)]
    }
}

topic!(LidarScan, "lidar/scan", Qos::STREAM);

impl LidarScan {
    fn check(&self) -> Result<(), Invalid> {
        let n = check_count("count", self.count, MAX_BEAMS)?;
        if n == 0 {
            return Err(Invalid::new("count", "empty scan"));
        }
        check_finite(
            "geometry",
            &[
                self.first_angle_rad.into(),
                self.angle_step_rad.into(),
                self.min_range_m.into(),
                self.max_range_m.into(),
            ],
        )?;
        if self.angle_step_rad == 0.0 {
            return Err(Invalid::new("angle_step_rad", "zero angular step"));
        }
        // Motion correction places each beam at its own time.
        if self.beam_dt_ns == 0 {
            return Err(Invalid::new("beam_dt_ns", "zero time between beams"));
        }
        if self.scan_period_ns == 0 {
            return Err(Invalid::new("scan_period_ns", "zero scan period"));
        }
        if !(self.max_range_m > 0.0
            && self.min_range_m >= 0.0
            && self.min_range_m < self.max_range_m)
        {
            return Err(Invalid::new("max_range_m", "range limits out of order"));
        }
        check_finite_f32("range_m", &self.range_m[..n])?;
        if self.range_m[..n].iter().any(|&r| r < 0.0) {
            return Err(Invalid::new("range_m", "negative range"));
        }
        // The publisher turns readings outside the limits into 0, no return.
        let limits = self.min_range_m..=self.max_range_m;
        if self.range_m[..n]
            .iter()
            .any(|r| *r != 0.0 && !limits.contains(r))
        {
            return Err(Invalid::new("range_m", "range outside the sensor's limits"));
        }
        Ok(())
    }
}
