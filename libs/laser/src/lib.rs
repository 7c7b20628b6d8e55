//! Laser scan processing for reactive navigation and door relocation (DESIGN.md section 5,
//! "Scan correction" and "Hole detector"; the paper's laser sections).
//!
//! Pipeline, as the `scan-correction` process runs it on every `lidar/scan` (10 Hz):
//!
//! 1. [`ScanCorrector::correct`]: per-beam motion correction (deskew) with the constant body
//!    twist `(v, w)` from `odometry`. Input: the ranges in metres (`0` = no return), the
//!    [`ScanGeometry`] and the stamp of beam 0 (CLOCK_MONOTONIC ns, as `LidarScan.header`).
//!    Output: a [`CorrectedScan`], every beam in polar form in the laser frame at the time of
//!    the **last beam** (`CorrectedScan::stamp_ns`).
//! 2. [`ScanIntegrator::step`]: nearest point per sector of that scan, and of the last 10 scans
//!    re-expressed in the current laser frame through their odometry poses. Output: a
//!    [`SectorScan`] (laser frame) for `scan/sectors`.
//! 3. Once per second the corrected scan is the planar scan for `door-relocation`, which runs
//!    [`HoleDetector::detect`] with the EKF's predicted door: candidate [`Hole`]s with the door
//!    pose in the **robot** frame, the width and both flank beams (for the measurement noise).
//!
//! Pure: no I/O, no clock (stamps are inputs), no iceoryx2. Bad data (NaN ranges, non-finite
//! twist or pose) gives an error or an ignored beam, never a panic. Missed deadlines are the
//! caller's business: each call is independent except the integrator's bounded history, which
//! [`ScanIntegrator::reset`] drops after a gap.
#![forbid(unsafe_code)]

mod config;
mod deskew;
mod holes;
mod integrate;
mod sectors;
#[cfg(test)]
mod synth;

pub use config::{
    ConfigError, HoleConfig, IntegrationConfig, LaserConfig, LaserMount, ScanGeometry,
};
pub use deskew::{Beam, CorrectedScan, ScanCorrector, ScanError, Twist, extrapolate, motion_delta};
pub use holes::{Flank, Hole, HoleDetector, Opening};
pub use integrate::{PoseError, ScanIntegrator};
pub use sectors::{SectorLayout, SectorScan};
