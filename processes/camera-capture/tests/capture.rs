//! End-to-end tests of the `camera-capture` binary, each in a namespace of its own.
//!
//! They prove that
//! - `--source sim`: a frame published on `sim/frame_grabber` (interleaved RGB) comes out on
//!   `camera/trinocular` as three images, channel `i` as camera `i`, with the grabber's stamp
//!   and trace carried on plus this stage's `received` and `published` stamps, and the same
//!   grabbed frame is not published twice;
//! - `--source pgm:DIR`: recorded triplets are replayed pixel for pixel;
//! - a folder without triplets, a `v4l2:` node that is no camera, a wrong number of V4L2
//!   devices and a bad config fail at start with one line.
//!
//! No wall-clock maximum is asserted: every wait is a generous watchdog.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::*;
use runtime::{Context, Namespace, Publisher, Shutdown, Subscriber, clock, topic_ports};
use std::process::{Command, Stdio};
use std::time::Duration;
use testkit::Proc;

const WATCHDOG: Duration = Duration::from_secs(30);

fn unique_namespace(tag: &str) -> Namespace {
    testkit::unique_namespace("cc", tag)
}

fn command(ns: &Namespace, source: &str) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_camera-capture"));
    cmd.args(["--namespace", ns.as_str(), "--source", source, "--config"])
        .arg(testkit::repo().join("deploy/config/camera-capture.toml"))
        .stdin(Stdio::null());
    cmd
}

fn wait_for(what: &str, done: impl FnMut() -> bool) {
    testkit::wait_for(what, WATCHDOG, done)
}

fn pixel(p: usize, camera: usize, k: u64) -> u8 {
    ((p * 13 + camera * 85 + k as usize) % 256) as u8
}

#[test]
fn sim_source_splits_the_grabbed_frame_into_the_three_cameras() {
    let ns = unique_namespace("sim");
    let ctx = testkit::fixture(&ns, Some(Stage::RobotSim));
    let mut grabber = Publisher::<GrabbedFrame>::new(&ctx).unwrap();
    let frames = Subscriber::<TrinocularFrame>::new(&ctx).unwrap();
    let _capture = Proc(
        command(&ns, "sim")
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    );
    wait_for("camera-capture never subscribed to the grabber", || {
        topic_ports::<GrabbedFrame>(&ctx)
            .unwrap()
            .is_some_and(|(_, s)| s >= 1)
    });
    let stamp_ns = clock::now_ns();
    grabber
        .send(|g| {
            g.header.stamp_ns = stamp_ns;
            g.width = IMAGE_WIDTH as u32;
            g.height = IMAGE_HEIGHT as u32;
            g.frame_index = 7;
            for (k, b) in g.rgb.iter_mut().enumerate() {
                *b = pixel(k / 3, k % 3, 7);
            }
        })
        .unwrap();
    let mut got = None;
    wait_for("no camera/trinocular frame", || {
        got = frames.receive().unwrap();
        got.is_some()
    });
    let f = got.unwrap();
    let f = f.payload();
    assert_eq!(
        f.header.stamp_ns, stamp_ns,
        "the frame keeps its exposure time"
    );
    for c in 0..CAMERAS {
        for p in [0, 1, 641, IMAGE_PIXELS / 3, IMAGE_PIXELS - 1] {
            assert_eq!(f.image[c][p], pixel(p, c, 7), "camera {c} pixel {p}");
        }
    }
    let stages = testkit::trace(&f.header);
    assert_eq!(
        stages,
        [
            (Stage::RobotSim as u8, TraceEvent::Published as u8),
            (Stage::CameraCapture as u8, TraceEvent::Received as u8),
            (Stage::CameraCapture as u8, TraceEvent::Published as u8),
        ]
    );
    // The grabber delivers frame 7 again (a fresh stamp, as a driver re-sending its buffer
    // would): over two 1 Hz ticks it is not published twice. Frame 8 then is.
    let send = |grabber: &mut Publisher<GrabbedFrame>, index: u64| {
        grabber
            .send(|g| {
                g.header.stamp_ns = clock::now_ns();
                g.width = IMAGE_WIDTH as u32;
                g.height = IMAGE_HEIGHT as u32;
                g.frame_index = index;
            })
            .unwrap();
    };
    send(&mut grabber, 7);
    std::thread::sleep(Duration::from_millis(2500));
    assert!(
        frames.receive().unwrap().is_none(),
        "the same grabbed frame was published twice"
    );
    send(&mut grabber, 8);
    wait_for("frame 8 not published", || {
        frames.receive().unwrap().is_some()
    });
}

#[test]
fn pgm_source_replays_recorded_triplets() {
    let dir = tempfile::tempdir().unwrap();
    for c in 0..CAMERAS {
        testkit::write_pgm(
            &dir.path().join(format!("000001_{c}.pgm")),
            640,
            480,
            |x, y| pixel(y * 640 + x, c, 3),
        );
    }
    let ns = unique_namespace("pgm");
    let ctx = Context::new(ns.clone(), "fixture", None, Shutdown::manual()).unwrap();
    let frames = Subscriber::<TrinocularFrame>::new(&ctx).unwrap();
    let source = format!("pgm:{}", dir.path().display());
    let _capture = Proc(
        command(&ns, &source)
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    );
    let mut got = None;
    wait_for("no camera/trinocular frame", || {
        got = frames.receive().unwrap();
        got.is_some()
    });
    let f = got.unwrap();
    for c in 0..CAMERAS {
        assert!(
            f.payload().image[c]
                .iter()
                .enumerate()
                .all(|(p, &v)| v == pixel(p, c, 3)),
            "camera {c} differs from its file"
        );
    }
}

#[test]
fn unusable_sources_and_configs_fail_at_start_with_one_line() {
    let ns = unique_namespace("bad");
    let empty = tempfile::tempdir().unwrap();
    let bad_config = empty.path().join("bad.toml");
    std::fs::write(&bad_config, "rate_hz = 0.0\n").unwrap();
    let cases: [(Vec<String>, u8, &str); 5] = [
        (
            vec!["--source".into(), format!("pgm:{}", empty.path().display())],
            1,
            "no complete triplet",
        ),
        (
            vec!["--source".into(), "v4l2:/dev/null".into()],
            1,
            "/dev/null (not a V4L2 device) is not a video capture device",
        ),
        (
            vec!["--source".into(), "v4l2:/dev/video0,/dev/video1".into()],
            2,
            "2 devices; expected one (a frame grabber) or three",
        ),
        (vec!["--source".into(), "usb".into()], 2, "unknown source"),
        (
            vec![
                "--source".into(),
                "sim".into(),
                "--config".into(),
                bad_config.display().to_string(),
            ],
            2,
            "rate_hz",
        ),
    ];
    for (args, code, says) in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_camera-capture"))
            .args(["--namespace", ns.as_str()])
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(i32::from(code)),
            "{args:?}: {stderr}"
        );
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert_eq!(
            stderr
                .trim_end()
                .lines()
                .filter(|l| l.contains("camera-capture:"))
                .count(),
            1,
            "{stderr}"
        );
    }
}
