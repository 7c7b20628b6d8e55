//! The gate on the real geometry of `deploy/worlds/paper-room.toml`: seen from points along the
//! way to the exit, the exit door's hole is accepted, and the room's second opening (the side
//! doorway next to the exit: the right width, but 90 degrees off and 1.5 m away) is rejected,
//! even with the estimate as uncertain as it gets before the first relocation.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use geometry::{Matrix3, Pose2};
use nalgebra::Vector2;
use relocation::{DoorEkf, DoorMeasurement, Flank, RelocationConfig};
use std::path::Path;

/// A jamb point of the world as the laser at `robot (+) mount` sees it.
fn flank(robot: &Pose2, mount: &Pose2, p: Vector2<f64>) -> Flank {
    let in_laser = robot.compose(mount).inverse_transform_point(p);
    Flank::new(in_laser.norm(), in_laser.y.atan2(in_laser.x))
}

#[test]
fn exit_accepted_side_doorway_rejected_along_the_way() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds/paper-room.toml");
    let world = sim::World::load(&path).unwrap();
    let exit = world.target();
    let decoy = world
        .doors()
        .iter()
        .find(|d| !d.target && d.open)
        .expect("paper-room has a second opening");
    let cfg = RelocationConfig::default();
    let mount = Pose2::new(0.15, 0.0, 0.0);

    for robot in [
        Pose2::new(4.5, 2.0, 0.1),
        Pose2::new(5.5, 2.3, 0.0),
        Pose2::new(6.5, 2.5, 0.2),
        Pose2::new(7.0, 2.4, -0.1),
    ] {
        // The prediction: the true exit in the robot frame, uncertain by 20 cm and 6 degrees.
        let x = robot.relative(&exit.pose);
        let p = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.04, 0.04, 0.011));
        let ekf = DoorEkf::new(x, p, &cfg).unwrap();
        let seen = |d: &sim::Door| {
            let [a, b] = d.jambs;
            DoorMeasurement::from_flanks(
                flank(&robot, &mount, a),
                flank(&robot, &mount, b),
                &mount,
                &cfg.laser,
            )
            .unwrap()
        };
        let good = ekf.gate(&seen(exit)).unwrap();
        let bad = ekf.gate(&seen(decoy)).unwrap();
        let gate = cfg.gate().unwrap();
        assert!(
            good.d2 <= gate,
            "exit rejected from {robot:?}: D^2 {}",
            good.d2
        );
        assert!(
            bad.d2 > gate * 10.0,
            "side doorway not clearly rejected from {robot:?}: D^2 {}",
            bad.d2
        );
        // Offered both, the update takes the exit.
        let mut ekf = ekf;
        let out = ekf.update(&[seen(decoy), seen(exit)]);
        assert_eq!(out.matched, Some(1), "from {robot:?}");
    }
}
