//! End-to-end tests of the `door-vision` binary, each in a namespace of its own: this test
//! process plays camera-capture with frames rendered by `sim` from known poses of paper-room.
//!
//! They prove that
//! - a frame with the exit door in view gives a `door/vision` observation from vision
//!   (`source = Vision`, open, the door's width) at the frame's exposure time, with the frame's
//!   trace carried on plus this stage's `received` / `published`, and a pose near the truth
//!   with a valid `P0`;
//! - a frame looking at a blank wall gives `source = None`;
//! - `--check-config` accepts the deploy files and a bad rig fails with one line (exit 2).
//!
//! No wall-clock maximum is asserted: every wait is a generous watchdog.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use geometry::camera::RigConfig;
use geometry::{Matrix3, Pose2, Vector3, wrap_angle};
use ipc_types::*;
use runtime::{Namespace, Publisher, Subscriber, clock, topic_ports};
use std::process::{Command, Stdio};
use std::time::Duration;
use testkit::Proc;

const WATCHDOG: Duration = Duration::from_secs(60);

fn unique_namespace(tag: &str) -> Namespace {
    testkit::unique_namespace("dv", tag)
}

fn wait_for(what: &str, done: impl FnMut() -> bool) {
    testkit::wait_for(what, WATCHDOG, done)
}

/// Renders paper-room from `robot` into a loaned `camera/trinocular` sample.
fn publish_view(frames: &mut Publisher<TrinocularFrame>, robot: Pose2, stamp_ns: u64) {
    let world = sim::World::load(testkit::deploy("worlds/paper-room.toml")).unwrap();
    let rig = RigConfig::standard().validate().unwrap();
    let mut renderer = sim::Renderer::new(&world, &rig, world.render_config()).unwrap();
    let mut rng = sim::Sim::auxiliary_rng(5, 0);
    frames
        .send(|f| {
            f.header.stamp_ns = stamp_ns;
            f.header
                .stamp(Stage::CameraCapture, TraceEvent::Received, stamp_ns);
            f.width = IMAGE_WIDTH as u32;
            f.height = IMAGE_HEIGHT as u32;
            let [a, b, c] = &mut f.image;
            renderer
                .render(robot, &mut rng, [&mut a[..], &mut b[..], &mut c[..]])
                .unwrap();
        })
        .unwrap();
}

fn next_observation(doors: &Subscriber<DoorObservation>) -> DoorObservation {
    let mut got = None;
    wait_for("no door/vision observation", || {
        got = doors.receive().unwrap().map(|s| *s.payload());
        got.is_some()
    });
    got.unwrap()
}

#[test]
fn frames_give_the_door_or_none() {
    let ns = unique_namespace("door");
    let ctx = testkit::fixture(&ns, Some(Stage::CameraCapture));
    let mut frames = Publisher::<TrinocularFrame>::new(&ctx).unwrap();
    let doors = Subscriber::<DoorObservation>::new(&ctx).unwrap();
    let _vision = Proc(
        Command::new(env!("CARGO_BIN_EXE_door-vision"))
            .args(["--namespace", ns.as_str(), "--config"])
            .arg(testkit::deploy("config/door-vision.toml"))
            .arg("--cameras")
            .arg(testkit::deploy("config/cameras.toml"))
            .stdin(Stdio::null())
            .spawn()
            .unwrap(),
    );
    wait_for("door-vision never subscribed", || {
        topic_ports::<TrinocularFrame>(&ctx)
            .unwrap()
            .is_some_and(|(_, s)| s >= 1)
    });

    // 4 m in front of the exit door (at x = 9, y = 2.5), facing it.
    let robot = Pose2::new(5.0, 2.4, 0.05);
    let world = sim::World::load(testkit::deploy("worlds/paper-room.toml")).unwrap();
    let truth = robot.relative(&world.target().pose);
    let stamp_ns = clock::now_ns();
    publish_view(&mut frames, robot, stamp_ns);
    let o = next_observation(&doors);
    assert_eq!(o.source(), Some(DoorSource::Vision), "{o:?}");
    assert_eq!(o.state(), Some(DoorState::Open));
    assert_eq!(
        o.header.stamp_ns, stamp_ns,
        "stamped at the frame's exposure"
    );
    let err =
        ((o.door_in_robot.x_m - truth.x).powi(2) + (o.door_in_robot.y_m - truth.y).powi(2)).sqrt();
    assert!(err < 0.15, "door at {:?}, truth {truth:?}", o.door_in_robot);
    let e = Vector3::new(
        o.door_in_robot.x_m - truth.x,
        o.door_in_robot.y_m - truth.y,
        wrap_angle(o.door_in_robot.theta_rad - truth.theta),
    );
    assert!(
        e.z.abs() < 0.05,
        "door normal {:?}, truth {truth:?}",
        o.door_in_robot
    );
    // P0 covers the error: chi-square, 3 dof, 0.999 (vision-eval's mean NEES is about 3).
    let p0 = Matrix3::from_row_slice(&o.covariance);
    let nees = (e.transpose() * p0.try_inverse().unwrap() * e)[0];
    assert!(nees < 16.27, "NEES {nees:.1}: error {e:?}, P0 {p0:?}");
    assert!(
        (o.width_m - world.target().width).abs() < 0.1,
        "width {}",
        o.width_m
    );
    assert!(o.validate().is_ok(), "{:?}", o.validate());
    let stages = testkit::trace(&o.header);
    assert_eq!(
        stages,
        [
            (Stage::CameraCapture as u8, TraceEvent::Received as u8),
            (Stage::CameraCapture as u8, TraceEvent::Published as u8),
            (Stage::DoorVision as u8, TraceEvent::Received as u8),
            (Stage::DoorVision as u8, TraceEvent::Published as u8),
        ]
    );

    // Facing the long side wall from 1 m: no door in view.
    publish_view(
        &mut frames,
        Pose2::new(4.0, 1.0, -std::f64::consts::FRAC_PI_2),
        clock::now_ns(),
    );
    let o = next_observation(&doors);
    assert_eq!(o.source(), Some(DoorSource::None), "{o:?}");
}

#[test]
fn check_config_accepts_the_deploy_files_and_rejects_a_bad_rig() {
    let out = Command::new(env!("CARGO_BIN_EXE_door-vision"))
        .arg("--config")
        .arg(testkit::deploy("config/door-vision.toml"))
        .arg("--cameras")
        .arg(testkit::deploy("config/cameras.toml"))
        .arg("--check-config")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("cameras.toml");
    let two = std::fs::read_to_string(testkit::deploy("config/cameras.toml")).unwrap();
    let two = &two[..two.rfind("[[camera]]").unwrap()];
    std::fs::write(&bad, two).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_door-vision"))
        .arg("--cameras")
        .arg(&bad)
        .arg("--check-config")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("cameras.toml") && err.contains("expected 3"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

#[test]
fn the_deployed_rig_is_the_standard_rig() {
    let text = std::fs::read_to_string(testkit::deploy("config/cameras.toml")).unwrap();
    let file: RigConfig = toml::from_str(&text).unwrap();
    assert_eq!(file, RigConfig::standard());
}
