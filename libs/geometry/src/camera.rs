//! Calibrated pinhole cameras on the robot: the one camera model shared by the renderer
//! (`libs/sim`) and the trinocular reconstruction (`libs/vision`).
//!
//! Frames:
//! - robot: x forward, y left, z up (metres, the base centre on the floor);
//! - camera (optical): x right, y down, z along the optical axis;
//! - pixels: `u` to the right, `v` down, the centre of the top-left pixel at `(0, 0)`.
//!
//! The rig is read from `deploy/config/cameras.toml` ([`RigConfig`]) and validated into a
//! [`Rig`] of three [`Camera`]s, channel `i` of the frame grabber being camera `i`.

use nalgebra::{Matrix2x3, Matrix3, Rotation3, Vector2, Vector3};
use serde::Deserialize;

/// Pinhole intrinsics (no distortion: a real rig rectifies before this model applies).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pinhole {
    pub width: u32,
    pub height: u32,
    /// Focal lengths in pixels.
    pub fx: f64,
    pub fy: f64,
    /// Principal point in pixels.
    pub cx: f64,
    pub cy: f64,
}

/// One calibrated camera: intrinsics and its pose on the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub intrinsics: Pinhole,
    /// Optical centre in the robot frame.
    pub position: Vector3<f64>,
    /// Rotation taking camera-frame vectors to robot-frame vectors.
    pub rotation: Rotation3<f64>,
}

/// The camera frame of a camera with zero yaw, pitch and roll, in robot axes: optical axis
/// forward, image x to the robot's right, image y down.
fn optical_to_robot() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ))
}

impl Camera {
    /// A camera at `position` (robot frame) turned by `yaw` (about z, counter-clockwise),
    /// then `pitch` (positive looks down) and `roll` (about the optical axis), radians.
    pub fn new(
        intrinsics: Pinhole,
        position: Vector3<f64>,
        yaw: f64,
        pitch: f64,
        roll: f64,
    ) -> Self {
        let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), pitch)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), roll);
        Camera {
            intrinsics,
            position,
            rotation: turn * optical_to_robot(),
        }
    }

    /// `p` (robot frame) in the camera frame.
    pub fn to_camera(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.inverse_transform_vector(&(p - self.position))
    }

    /// The pixel where `p` (robot frame) projects, or `None` when it is not in front of the
    /// camera. The pixel may lie outside the image.
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        self.project_with_jacobian(p).map(|(uv, _)| uv)
    }

    /// The projection of `p` and its Jacobian `d(u, v) / d(p)` with `p` in the robot frame.
    pub fn project_with_jacobian(
        &self,
        p: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        let q = self.to_camera(p);
        if q.z <= 1e-9 {
            return None;
        }
        let k = &self.intrinsics;
        let iz = 1.0 / q.z;
        let uv = Vector2::new(k.fx * q.x * iz + k.cx, k.fy * q.y * iz + k.cy);
        let d_cam = Matrix2x3::new(
            k.fx * iz,
            0.0,
            -k.fx * q.x * iz * iz,
            0.0,
            k.fy * iz,
            -k.fy * q.y * iz * iz,
        );
        Some((uv, d_cam * self.rotation.inverse().matrix()))
    }

    /// The unit direction, in the robot frame, of the ray through pixel `(u, v)`.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        let k = &self.intrinsics;
        let d = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        (self.rotation * d).normalize()
    }

    /// True when pixel `(u, v)` lies inside the image (pixel centres span `0..width-1`).
    pub fn in_image(&self, uv: &Vector2<f64>) -> bool {
        let k = &self.intrinsics;
        uv.x >= -0.5 && uv.y >= -0.5 && uv.x < k.width as f64 - 0.5 && uv.y < k.height as f64 - 0.5
    }
}

/// The number of cameras in the rig (the frame grabber's three channels).
pub const RIG_CAMERAS: usize = 3;

/// The trinocular rig: camera `i` is channel `i` of the grabbed RGB frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rig {
    pub cameras: [Camera; RIG_CAMERAS],
}

/// One camera in `cameras.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// A name for logs ("left", "right", "top").
    pub name: String,
    pub intrinsics: Pinhole,
    /// Optical centre in the robot frame, metres.
    pub position_m: [f64; 3],
    #[serde(default)]
    pub yaw_deg: f64,
    #[serde(default)]
    pub pitch_deg: f64,
    #[serde(default)]
    pub roll_deg: f64,
}

/// The rig as `deploy/config/cameras.toml` writes it: `[[camera]]` three times.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigConfig {
    pub camera: Vec<CameraConfig>,
}

/// Why a rig configuration was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct RigError(String);

impl RigConfig {
    /// The rig the project ships (the values of `deploy/config/cameras.toml`): two cameras
    /// 0.30 m apart side by side and a third 0.25 m above their midpoint, all looking forward
    /// and level, so a segment parallel to one baseline is resolved by the other.
    pub fn standard() -> RigConfig {
        let intrinsics = Pinhole {
            width: 640,
            height: 480,
            fx: 450.0,
            fy: 450.0,
            cx: 319.5,
            cy: 239.5,
        };
        let camera = |name: &str, position_m| CameraConfig {
            name: name.into(),
            intrinsics,
            position_m,
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            roll_deg: 0.0,
        };
        RigConfig {
            camera: vec![
                camera("left", [0.10, 0.15, 1.10]),
                camera("right", [0.10, -0.15, 1.10]),
                camera("top", [0.10, 0.0, 1.35]),
            ],
        }
    }

    /// Checks the values and builds the rig: exactly three cameras, finite values, positive
    /// focal lengths, the principal point inside the image, and optical centres not collinear
    /// (otherwise the third camera cannot resolve segments parallel to the baseline).
    pub fn validate(&self) -> Result<Rig, RigError> {
        if self.camera.len() != RIG_CAMERAS {
            return Err(RigError(format!(
                "expected {RIG_CAMERAS} [[camera]] entries, found {}",
                self.camera.len()
            )));
        }
        let mut cams = Vec::with_capacity(RIG_CAMERAS);
        for (i, c) in self.camera.iter().enumerate() {
            let at = format!("camera[{i}] ({})", c.name);
            let k = &c.intrinsics;
            let values = [k.fx, k.fy, k.cx, k.cy, c.yaw_deg, c.pitch_deg, c.roll_deg];
            if values.iter().chain(&c.position_m).any(|v| !v.is_finite()) {
                return Err(RigError(format!("{at}: every value must be finite")));
            }
            if k.width == 0 || k.height == 0 || k.fx <= 0.0 || k.fy <= 0.0 {
                return Err(RigError(format!(
                    "{at}: image size and focal lengths must be positive"
                )));
            }
            if !(0.0..k.width as f64).contains(&k.cx) || !(0.0..k.height as f64).contains(&k.cy) {
                return Err(RigError(format!(
                    "{at}: the principal point lies outside the image"
                )));
            }
            cams.push(Camera::new(
                *k,
                Vector3::from(c.position_m),
                c.yaw_deg.to_radians(),
                c.pitch_deg.to_radians(),
                c.roll_deg.to_radians(),
            ));
        }
        let (a, b, c) = (cams[0].position, cams[1].position, cams[2].position);
        let normal = (b - a).cross(&(c - a));
        if normal.norm() < 1e-3 {
            return Err(RigError(
                "the three optical centres are (nearly) collinear: the third camera must be off the baseline"
                    .into(),
            ));
        }
        Ok(Rig {
            cameras: [cams[0], cams[1], cams[2]],
        })
    }
}

impl Default for RigConfig {
    fn default() -> Self {
        RigConfig::standard()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> Rig {
        RigConfig::standard().validate().unwrap()
    }

    #[test]
    fn a_point_ahead_projects_to_the_principal_point() {
        let cam = rig().cameras[0];
        let p = cam.position + Vector3::new(3.0, 0.0, 0.0);
        let uv = cam.project(&p).unwrap();
        assert!((uv - Vector2::new(319.5, 239.5)).norm() < 1e-9);
        // Left of the camera is image left (smaller u), above is image top (smaller v).
        let uv = cam.project(&(p + Vector3::new(0.0, 0.5, 0.5))).unwrap();
        assert!(uv.x < 319.5 && uv.y < 239.5);
        assert!(
            cam.project(&(cam.position - Vector3::new(1.0, 0.0, 0.0)))
                .is_none()
        );
    }

    #[test]
    fn ray_and_projection_are_inverse() {
        let mut cfg = RigConfig::standard();
        cfg.camera[2].yaw_deg = 12.0;
        cfg.camera[2].pitch_deg = 7.0;
        cfg.camera[2].roll_deg = -3.0;
        let cam = cfg.validate().unwrap().cameras[2];
        for (u, v) in [(10.0, 20.0), (319.5, 239.5), (600.0, 470.0)] {
            let p = cam.position + cam.ray(u, v) * 4.2;
            let uv = cam.project(&p).unwrap();
            assert!((uv - Vector2::new(u, v)).norm() < 1e-9, "{uv} vs {u},{v}");
        }
    }

    #[test]
    fn projection_jacobian_matches_finite_differences() {
        let mut cfg = RigConfig::standard();
        cfg.camera[1].yaw_deg = -20.0;
        cfg.camera[1].pitch_deg = 5.0;
        let cam = cfg.validate().unwrap().cameras[1];
        let p = Vector3::new(3.0, -1.0, 1.7);
        let (_, j) = cam.project_with_jacobian(&p).unwrap();
        let h = 1e-6;
        for k in 0..3 {
            let mut dp = Vector3::zeros();
            dp[k] = h;
            let num =
                (cam.project(&(p + dp)).unwrap() - cam.project(&(p - dp)).unwrap()) / (2.0 * h);
            assert!(
                (num - j.column(k)).norm() < 1e-5,
                "column {k}: {num} vs {}",
                j.column(k)
            );
        }
    }

    #[test]
    fn bad_rigs_are_rejected_with_a_reason() {
        let mut two = RigConfig::standard();
        two.camera.pop();
        assert!(
            two.validate()
                .unwrap_err()
                .to_string()
                .contains("expected 3")
        );
        let mut collinear = RigConfig::standard();
        collinear.camera[2].position_m = [0.10, 0.0, 1.10];
        assert!(
            collinear
                .validate()
                .unwrap_err()
                .to_string()
                .contains("collinear")
        );
        let mut nan = RigConfig::standard();
        nan.camera[0].intrinsics.fx = f64::NAN;
        assert!(
            nan.validate()
                .unwrap_err()
                .to_string()
                .contains("camera[0] (left)")
        );
    }
}
