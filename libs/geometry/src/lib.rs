//! Planar geometry shared by every algorithm crate.
//!
//! - [`Pose2`]: an SE(2) pose `(x, y, theta)` with the Smith-Self-Cheeseman compounding
//!   operators `(+)` ([`Pose2::compose`]) and `(-)` ([`Pose2::inverse`]), and their Jacobians
//!   `J1+`, `J2+` and `J-` exactly as written in DESIGN.md section 5.
//! - [`wrap_angle`]: angles to `(-pi, pi]`.
//! - [`chi2`]: chi-square quantiles for the Mahalanobis gates (1 to 3 degrees of freedom).
//! - [`camera`]: calibrated pinhole cameras on the robot and the trinocular rig.
//!
//! Pure: no I/O, no clock, no allocation.
#![forbid(unsafe_code)]

pub mod camera;
pub mod chi2;
mod pose;

pub use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
pub use pose::{Pose2, wrap_angle};

/// True when `m` is symmetric (within `tol`, relative to its largest entry) and positive
/// semi-definite. Used to validate covariances crossing a process boundary.
pub fn is_covariance(m: &Matrix3<f64>, tol: f64) -> bool {
    if m.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let scale = m.amax().max(1.0);
    if (m - m.transpose()).amax() > tol * scale {
        return false;
    }
    let sym = (m + m.transpose()) * 0.5;
    sym.symmetric_eigenvalues()
        .iter()
        .all(|&l| l >= -tol * scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covariance_check_accepts_psd_and_rejects_the_rest() {
        assert!(is_covariance(&Matrix3::identity(), 1e-9));
        assert!(is_covariance(&Matrix3::zeros(), 1e-9));
        let asym = Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(!is_covariance(&asym, 1e-9));
        let indefinite = Matrix3::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(!is_covariance(&indefinite, 1e-9));
        let mut nan = Matrix3::identity();
        nan[(1, 1)] = f64::NAN;
        assert!(!is_covariance(&nan, 1e-9));
    }
}
