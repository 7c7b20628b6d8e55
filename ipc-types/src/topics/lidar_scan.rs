use super::{Header, Qos, check_count, check_finite_f32};
use crate::validate::{Invalid, check_finite};
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Beams of the largest scan: 1081 steps over 270 degrees (Hokuyo UTM-30LX class).
pub const MAX_BEAMS: usize = 1081;

/// Words of a [`BeamMask`]: one bit per beam.
pub const BEAM_MASK_WORDS: usize = MAX_BEAMS.div_ceil(64);

/// One flag per beam of a scan: bit `i % 64` of word `i / 64` is beam `i`.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
pub struct BeamMask {
    pub words: [u64; BEAM_MASK_WORDS],
}

impl BeamMask {
    /// Whether beam `i` is flagged (`false` beyond the mask).
    pub fn contains(&self, i: usize) -> bool {
        self.words
            .get(i / 64)
            .is_some_and(|w| w & (1 << (i % 64)) != 0)
    }

    /// Flags beam `i`; beams beyond [`MAX_BEAMS`] are ignored.
    pub fn insert(&mut self, i: usize) {
        if let Some(w) = self.words.get_mut(i / 64) {
            *w |= 1 << (i % 64);
        }
    }

    /// Flags beams `range` (clipped to the mask).
    pub fn insert_range(&mut self, range: core::ops::Range<usize>) {
        for i in range {
            self.insert(i);
        }
    }

    pub fn clear(&mut self) {
        self.words = [0; BEAM_MASK_WORDS];
    }

    /// Flagged beams.
    pub fn count(&self) -> u32 {
        self.words.iter().map(|w| w.count_ones()).sum()
    }

    /// No flag at or beyond beam `n` (the beams in use), and `count` flags below it.
    pub(crate) fn check(&self, field: &'static str, n: usize, count: u32) -> Result<(), Invalid> {
        let beyond = (n..BEAM_MASK_WORDS * 64).any(|i| self.contains(i));
        if beyond {
            return Err(Invalid::new(field, "flag on a beam not in use"));
        }
        if self.count() != count {
            return Err(Invalid::new(
                field,
                "flag count differs from the stated count",
            ));
        }
        Ok(())
    }
}

/// One laser scan as read from the device, in the laser frame, not motion corrected.
///
/// `header.stamp_ns` is the host time of the first beam; beam `i` was measured at
/// `stamp_ns + i * beam_dt_ns`. Published by lidar-stream at 10 Hz: a sensor turning faster
/// sends only every n-th revolution.
///
/// A beam in `lost` is unknown: its data was damaged on the line. Its range is 0 but it is
/// not a "no return": a consumer must not take it as free space (an opening, a door).
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::LidarScan/v2")]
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
    /// Range of each beam; 0 means no return (out of range, or an error code from the device),
    /// unless the beam is in `lost`.
    pub range_m: [f32; MAX_BEAMS],
    /// Beams in `lost`.
    pub lost_beams: u32,
    /// Beams whose range is unknown (range 0): damaged on the line, never guessed.
    pub lost: BeamMask,
}

const _: () = assert!(
    core::mem::size_of::<LidarScan>() == 280 + 32 + 4 * MAX_BEAMS + 4 + 8 * BEAM_MASK_WORDS
);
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
        self.lost.check("lost", n, self.lost_beams)?;
        if (0..n).any(|i| self.lost.contains(i) && self.range_m[i] != 0.0) {
            return Err(Invalid::new("range_m", "a lost beam has a range"));
        }
        if self.lost_beams as usize == n {
            return Err(Invalid::new("lost_beams", "every beam lost"));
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
