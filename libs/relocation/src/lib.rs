//! Door relocation: an EKF that tracks the target door's pose in the current robot frame
//! (DESIGN.md section 5, "Door EKF"; the paper's relocation section).
//!
//! - State: `x = (x, y, phi)`, the door centre and its normal (pointing through the door) in the
//!   robot frame, with covariance `Sigma`; initialised from vision (`door/vision`, `x0`, `P0`).
//! - Predict on every `odometry` sample (10 Hz): `x' = (-)u (+) x`,
//!   `Sigma' = A Sigma A^T + B Q B^T`, `Q` from the alpha odometry model ([`OdometryNoise`]).
//!   Deviation: the state also carries the two systematic odometry errors ([`OdometryBias`],
//!   considered, not estimated),
//!   which make the heading error correlated over time; see [`DoorEkf`] for the augmented
//!   equations. With zero bias sigmas the filter is exactly DESIGN.md's.
//!   [`spmodel`] holds the paper's equivalent `P + F Q F^T` form, the tests' reference.
//! - Update on every `scan/planar` (1 Hz): each laser hole (from `laser::HoleDetector`) becomes a
//!   [`DoorMeasurement`] with `R` propagated from the flanks' range and bearing noise; the
//!   candidate with the smallest Mahalanobis `D^2` is accepted if `D^2 <= chi2(3, p)`, Joseph
//!   update. No match: the prediction stands.
//! - [`DoorTracker`] adds the door status (unknown / open / closed / lost), the goal beyond the
//!   door (`door (+) (d, 0, 0)`), and [`TrackerState`], a serde-able snapshot to resume from
//!   after a restart. Its output is what `door-relocation` publishes on `door/estimate` (10 Hz).
//!
//! Pure: no I/O, no clock, no iceoryx2. Invalid input (non-finite poses, non-PSD covariances)
//! is rejected with an error and leaves the state untouched; a missed planar scan is simply no
//! update (the covariance keeps growing with odometry until `Lost`).
#![forbid(unsafe_code)]

mod config;
#[cfg(test)]
mod consistency;
mod ekf;
mod measurement;
pub mod spmodel;
mod tracker;

pub use config::{
    ConfigError, LaserNoise, OdometryBias, OdometryNoise, RelocationConfig, RotTransRot,
    StatusConfig,
};
pub use ekf::{
    DoorEkf, EkfError, Gated, Matrix5, UpdateOutcome, align_normal, predict_mean,
    prediction_jacobians,
};
pub use measurement::{DoorMeasurement, Flank, MeasurementError, door_pose_from_flanks};
pub use tracker::{
    BiasState, DoorStatus, DoorTracker, DoorView, ScanOutcome, TrackerState, door_normal,
    point_on_normal,
};
