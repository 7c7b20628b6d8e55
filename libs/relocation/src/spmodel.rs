//! The paper's SPmodel form of the prediction, kept as the reference the filter is checked
//! against (the filter itself runs the additive form of [`crate::DoorEkf`]).
//!
//! In the SPmodel a location is an estimate and a *differential* in its own frame:
//! `x = x_hat (+) d`, with `P = Cov(d)`. With the odometry increment written
//! `u = d_u (+) u_hat` (`d_u`, covariance `Q_d`, in the frame of robot k, the base of `u`),
//! `x' = (-)u (+) x = (-)d_u (+) x_hat' (+) d` and to first order
//!
//! ```text
//! d' = d - F d_u,   F = J^-1(x_hat') J^-1(u_hat),   P' = P + F Q_d F^T      (paper, eq. 5)
//! ```
//!
//! with `J(x) = [[c, -s, y], [s, c, -x], [0, 0, 1]]` the Jacobian of the relative transformation
//! (the SE(2) adjoint: `x (+) e (+) (-)x ~ J(x) e`) and `J^-1(x) = J((-)x)`.
//!
//! The two parameterisations are related by `Sigma = G P G^T`, `G = J2+(x_hat)` (since
//! `x_hat (+) d ~ x_hat + J2+(x_hat) d`), and `Q = H Q_d H^T`, `H = J1+(0, u_hat)`.

use geometry::{Matrix3, Pose2};

/// `J(x) = [[c, -s, y], [s, c, -x], [0, 0, 1]]`.
pub fn j_relative(x: &Pose2) -> Matrix3<f64> {
    let (s, c) = x.theta.sin_cos();
    Matrix3::new(c, -s, x.y, s, c, -x.x, 0.0, 0.0, 1.0)
}

/// `J^-1(x) = J((-)x)`.
pub fn j_relative_inv(x: &Pose2) -> Matrix3<f64> {
    j_relative(&x.inverse())
}

/// SPmodel prediction: `(x_hat', P')` from the door `(x_hat, P)` (differential covariance)
/// and the increment `(u_hat, Q_d)` (differential covariance in robot k's frame).
pub fn predict(
    x_hat: &Pose2,
    p: &Matrix3<f64>,
    u_hat: &Pose2,
    q_d: &Matrix3<f64>,
) -> (Pose2, Matrix3<f64>) {
    let x_pred = u_hat.inverse().compose(x_hat);
    let f = j_relative_inv(&x_pred) * j_relative_inv(u_hat);
    (x_pred, p + f * q_d * f.transpose())
}

/// `G = J2+(x_hat)`: differential covariance to additive, `Sigma = G P G^T`.
pub fn to_additive(x_hat: &Pose2) -> Matrix3<f64> {
    x_hat.j2_compose()
}

/// `H = J1+(0, u_hat)`: differential odometry covariance (robot k frame) to additive,
/// `Q = H Q_d H^T`.
pub fn odometry_to_additive(u_hat: &Pose2) -> Matrix3<f64> {
    Pose2::IDENTITY.j1_compose(u_hat)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RelocationConfig;
    use crate::ekf::DoorEkf;
    use crate::measurement::DoorMeasurement;
    use geometry::Vector3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_cov(rng: &mut ChaCha8Rng, scale: f64) -> Matrix3<f64> {
        let m = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0)) * scale;
        m * m.transpose() + Matrix3::identity() * scale * scale * 0.01
    }

    /// The additive prediction and the paper's SPmodel prediction, started from the same
    /// uncertainty, give the same covariance (mapped with `G`) and the same Mahalanobis
    /// distance for any measurement, over random doors, motions and covariances.
    #[test]
    fn additive_and_spmodel_forms_agree() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        // the design's 3-state filter (no odometry-bias states)
        let cfg = RelocationConfig {
            odometry_bias: crate::OdometryBias::NONE,
            ..RelocationConfig::default()
        };
        let (mut worst_cov, mut worst_d2) = (0.0f64, 0.0f64);
        for _ in 0..500 {
            let x = Pose2::new(
                rng.random_range(-6.0..6.0),
                rng.random_range(-6.0..6.0),
                rng.random_range(-3.1..3.1),
            );
            let u = Pose2::new(
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                rng.random_range(-1.0..1.0),
            );
            let p_d = random_cov(&mut rng, 0.2);
            let q_d = random_cov(&mut rng, 0.05);
            let g = to_additive(&x);
            let h = odometry_to_additive(&u);
            let sigma0 = g * p_d * g.transpose();
            let q = h * q_d * h.transpose();

            let mut ekf = DoorEkf::new(x, sigma0, &cfg).unwrap();
            ekf.predict(&u, &q).unwrap();
            let (x_sp, p_sp) = predict(&x, &p_d, &u, &q_d);
            assert!(x_sp.difference(&ekf.door()).amax() < 1e-12);
            let g1 = to_additive(&x_sp);
            let sigma_sp = g1 * p_sp * g1.transpose();
            worst_cov = worst_cov.max((sigma_sp - ekf.covariance()).amax() / sigma_sp.amax());

            // a measurement near the prediction; the SPmodel sees its differential
            // G^-1 nu with covariance G^-1 R G^-T
            let nu = Vector3::new(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
            );
            let r = random_cov(&mut rng, 0.05);
            let zp = ekf.door();
            let m = DoorMeasurement::new(Pose2::new(zp.x + nu.x, zp.y + nu.y, zp.theta + nu.z), r)
                .unwrap();
            let d2_add = ekf.gate(&m).unwrap().d2;
            let g1_inv = g1.try_inverse().unwrap();
            let nu_d = g1_inv * ekf.gate(&m).unwrap().innovation;
            let s_d = p_sp + g1_inv * r * g1_inv.transpose();
            let d2_sp = nu_d.dot(&(s_d.try_inverse().unwrap() * nu_d));
            worst_d2 = worst_d2.max((d2_add - d2_sp).abs() / d2_add.max(1e-9));
        }
        assert!(worst_cov < 1e-9, "covariance relative error {worst_cov}");
        assert!(worst_d2 < 1e-7, "D^2 relative error {worst_d2}");
    }

    #[test]
    fn j_inverse_is_the_inverse() {
        let x = Pose2::new(1.3, -0.4, 2.2);
        let e = j_relative(&x) * j_relative_inv(&x) - Matrix3::identity();
        assert!(e.amax() < 1e-12);
        // x (+) e (+) (-)x ~ J(x) e for a small e
        let small = Pose2::new(1e-6, -2e-6, 1.5e-6);
        let lhs = x.compose(&small).compose(&x.inverse()).to_vector();
        let rhs = j_relative(&x) * small.to_vector();
        assert!((lhs - rhs).amax() < 1e-11);
    }
}
