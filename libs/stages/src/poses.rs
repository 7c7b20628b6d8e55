//! Between the topics' [`Pose`] (fixed layout) and [`Pose2`] (the SE(2) algebra). `ipc-types`
//! depends on iceoryx2 only, so the conversions live here, with the processes that use both;
//! and the one test of the `odometry` topic's continuity that its consumers share.

use geometry::{Pose2, wrap_angle};
use ipc_types::topics::{MAX_V_MPS, MAX_W_RADPS, Pose};

/// A topic's pose as a [`Pose2`].
pub fn pose2(p: &Pose) -> Pose2 {
    Pose2::new(p.x_m, p.y_m, p.theta_rad)
}

/// A [`Pose2`] as a topic's pose.
pub fn pose(p: &Pose2) -> Pose {
    Pose::new(p.x, p.y, p.theta)
}

/// A heading change larger than this plus [`MAX_W_RADPS`] per second between two odometry
/// poses is a jump (0.5 rad).
pub const MAX_TURN_JUMP_RAD: f64 = 0.5;

/// Whether the odometry went from `from` to `to` in `dt_s` by more than the base can drive or
/// turn: by more than `max_jump_m` plus [`MAX_V_MPS`] (2 m/s, the fastest any motor command
/// may ask) per second in position, or [`MAX_TURN_JUMP_RAD`] plus [`MAX_W_RADPS`] (2 pi rad/s)
/// per second in heading. Such a jump means the odometry source restarted (a rebooted base),
/// not motion. A turn jump is seen only between samples less than about 0.4 s apart (1.13 rad
/// at 10 Hz), since the heading difference is wrapped to at most pi.
pub fn odometry_jumped(from: &Pose2, to: &Pose2, dt_s: f64, max_jump_m: f64) -> bool {
    let dt_s = dt_s.max(0.0);
    let moved = (to.position() - from.position()).norm();
    let turned = wrap_angle(to.theta - from.theta).abs();
    moved > max_jump_m + MAX_V_MPS * dt_s || turned > MAX_TURN_JUMP_RAD + MAX_W_RADPS * dt_s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jump_is_more_than_the_base_can_drive_or_turn() {
        let from = Pose2::new(1.0, 1.0, 3.0);
        let cases = [
            // (to, dt_s, jumped)
            (Pose2::new(1.1, 1.0, 3.0), 0.1, false),
            (Pose2::new(2.1, 1.0, 3.0), 0.1, false),
            (Pose2::new(2.3, 1.0, 3.0), 0.1, true),
            (Pose2::new(5.5, 1.0, 3.0), 2.0, false),
            (Pose2::new(0.0, 0.0, 0.0), 0.1, true),
            // across +-pi: 0.4 rad, not 2 pi - 0.4
            (Pose2::new(1.0, 1.0, -2.883), 0.1, false),
            (Pose2::new(1.0, 1.0, 3.0 - 1.2), 0.1, true),
            (Pose2::new(1.0, 1.0, 3.0 - 1.2), 0.2, false),
        ];
        for (to, dt_s, jumped) in cases {
            assert_eq!(
                odometry_jumped(&from, &to, dt_s, 1.0),
                jumped,
                "{to:?} {dt_s}"
            );
        }
    }

    #[test]
    fn the_conversions_keep_every_field() {
        let p = geometry::Pose2::new(1.5, -2.0, 0.25);
        let t = super::pose(&p);
        assert_eq!((t.x_m, t.y_m, t.theta_rad), (1.5, -2.0, 0.25));
        assert_eq!(super::pose2(&t), p);
    }
}
