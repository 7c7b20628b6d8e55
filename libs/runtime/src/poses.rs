//! Between the topics' [`Pose`] (fixed layout) and [`Pose2`] (the SE(2) algebra). `ipc-types`
//! depends on iceoryx2 only, so the conversions live here, with the processes that use both.

use geometry::Pose2;
use ipc_types::topics::Pose;

/// A topic's pose as a [`Pose2`].
pub fn pose2(p: &Pose) -> Pose2 {
    Pose2::new(p.x_m, p.y_m, p.theta_rad)
}

/// A [`Pose2`] as a topic's pose.
pub fn pose(p: &Pose2) -> Pose {
    Pose::new(p.x, p.y, p.theta)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_conversions_keep_every_field() {
        let p = geometry::Pose2::new(1.5, -2.0, 0.25);
        let t = super::pose(&p);
        assert_eq!((t.x_m, t.y_m, t.theta_rad), (1.5, -2.0, 0.25));
        assert_eq!(super::pose2(&t), p);
    }
}
