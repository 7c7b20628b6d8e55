//! The vision error model behind robot-sim's door hint (`DoorSource::Model`), the alternative
//! to the trinocular detector that the default manifests no longer use: the observed door pose
//! is the true one plus Gaussian noise with the paper's magnitudes, and `P0` is that noise's
//! covariance in the robot frame.

use crate::config::CameraConfig;
use geometry::{Matrix3, Pose2, wrap_angle};
use rand::Rng;
use rand_distr::StandardNormal;

/// A door seen by the (modelled) vision system, like the `door/vision` topic carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionObservation {
    /// Door centre and normal in the robot frame.
    pub door_in_robot: Pose2,
    /// `P0`: covariance of `door_in_robot` (x, y, phi), robot frame.
    pub covariance: Matrix3<f64>,
}

/// The covariance of a door observation at `door_in_robot`: `diag(depth^2, lateral^2, angle^2)`
/// in the frame of the viewing ray from the camera to the door centre, rotated into the robot
/// frame.
pub fn vision_covariance(door_in_robot: &Pose2, cfg: &CameraConfig) -> Matrix3<f64> {
    let cam = cfg.mount_pose().position();
    let alpha = (door_in_robot.y - cam.y).atan2(door_in_robot.x - cam.x);
    let (s, c) = alpha.sin_cos();
    let rot = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    let diag = Matrix3::from_diagonal(&geometry::Vector3::new(
        cfg.depth_sigma.powi(2),
        cfg.lateral_sigma.powi(2),
        cfg.angle_sigma_deg.to_radians().powi(2),
    ));
    rot * diag * rot.transpose()
}

/// True when the door centre lies within the camera's field of view and range. Occlusion is
/// not modelled.
pub fn door_visible(door_in_robot: &Pose2, cfg: &CameraConfig) -> bool {
    let in_cam = cfg.mount_pose().relative(door_in_robot);
    let bearing = in_cam.y.atan2(in_cam.x);
    in_cam.position().norm() <= cfg.max_range && bearing.abs() <= cfg.fov_deg.to_radians() / 2.0
}

/// Draws an observation of the door whose true pose in the robot frame is `door_in_robot`.
/// The reported `P0` is evaluated at the observed pose (what a real detector could compute).
pub fn observe_door<R: Rng + ?Sized>(
    door_in_robot: &Pose2,
    cfg: &CameraConfig,
    rng: &mut R,
) -> VisionObservation {
    let cam = cfg.mount_pose().position();
    let alpha = (door_in_robot.y - cam.y).atan2(door_in_robot.x - cam.x);
    let (s, c) = alpha.sin_cos();
    let depth = cfg.depth_sigma * rng.sample::<f64, _>(StandardNormal);
    let lateral = cfg.lateral_sigma * rng.sample::<f64, _>(StandardNormal);
    let angle = cfg.angle_sigma_deg.to_radians() * rng.sample::<f64, _>(StandardNormal);
    let observed = Pose2::new(
        door_in_robot.x + c * depth - s * lateral,
        door_in_robot.y + s * depth + c * lateral,
        wrap_angle(door_in_robot.theta + angle),
    );
    VisionObservation {
        door_in_robot: observed,
        covariance: vision_covariance(&observed, cfg),
    }
}
