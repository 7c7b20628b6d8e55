//! Proves that `robotctl echo --json` prints exactly what another process published, field by
//! field, for every topic: this test process publishes known samples of each topic in a
//! namespace of its own, and compares robotctl's output lines with the samples' JSON form.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::*;
use robotctl::json::ToJson;
use runtime::{Context, Namespace, Publisher, topic_ports};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SAMPLES: u64 = 3;

/// Writes a valid sample whose every field depends on `k`.
trait Known: Topic + ToJson {
    fn fill(s: &mut Self, k: u64);
}

fn header(h: &mut Header, k: u64) {
    h.stamp_ns = 1_000_000 + k;
    h.stamp(Stage::LidarStream, TraceEvent::Acquired, 10 + k);
    h.stamp(Stage::ScanCorrection, TraceEvent::Published, 20 + k);
}

fn pose(k: u64, i: f64) -> topics::Pose {
    topics::Pose::new(k as f64 + i, -(k as f64) * 0.5 + i, 0.1 * i)
}

fn cov(k: u64) -> [f64; 9] {
    let d = 0.01 * (k + 1) as f64;
    [d, 0.001, 0.0, 0.001, d, 0.0, 0.0, 0.0, d * 0.1]
}

impl Known for LidarScan {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.device_stamp_ms = 100 * k as u32;
        s.count = MAX_BEAMS as u32;
        s.beam_dt_ns = 69_444;
        s.scan_period_ns = 100_000_000;
        s.first_angle_rad = -2.356;
        s.angle_step_rad = 0.004_363;
        s.min_range_m = 0.01;
        s.max_range_m = 6.5;
        for (i, r) in s.range_m.iter_mut().enumerate() {
            *r = ((i as u64 + k) % 649 + 1) as f32 * 0.01; // 0.01-6.49 m
        }
    }
}

impl Known for Odometry {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.pose_odom = pose(k, 0.3);
        s.v_mps = 0.25;
        s.w_radps = -0.1 * k as f64;
        s.battery_v = 12.5;
        s.flags = base_flags::MOTORS_ENABLED | ((k as u32 & 1) * base_flags::LEFT_STALL);
    }
}

impl Known for TrinocularFrame {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.width = IMAGE_WIDTH as u32;
        s.height = IMAGE_HEIGHT as u32;
        s.frame_index = k;
        for (c, img) in s.image.iter_mut().enumerate() {
            for (i, p) in img.iter_mut().enumerate() {
                *p = ((i + c * 7 + k as usize) % 251) as u8;
            }
        }
    }
}

impl Known for GrabbedFrame {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.width = IMAGE_WIDTH as u32;
        s.height = IMAGE_HEIGHT as u32;
        s.frame_index = k;
        for (i, p) in s.rgb.iter_mut().enumerate() {
            *p = ((i * 3 + k as usize) % 253) as u8;
        }
    }
}

impl Known for DoorObservation {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.door_in_robot = pose(k, 4.0);
        s.covariance = cov(k);
        s.width_m = 0.9;
        s.state = DoorState::Open as u8;
        s.source = DoorSource::Model as u8;
    }
}

impl Known for SectorScan {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.robot_in_odom = pose(k, 1.0);
        s.laser_in_robot = topics::Pose::new(0.15, 0.01 * k as f64, 0.0);
        s.sectors = 72;
        s.scans = 10;
        s.count = 700 + k as u32;
        for (i, p) in s.point[..s.count as usize].iter_mut().enumerate() {
            p.x_m = i as f32 * 0.01;
            p.y_m = -(k as f32);
        }
    }
}

impl Known for PlanarScan {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.robot_in_odom = pose(k, 2.0);
        s.laser_in_robot = topics::Pose::new(0.15, -0.01 * k as f64, 0.0);
        s.count = 1000 + k as u32;
        s.first_angle_rad = -2.0;
        s.angle_step_rad = 0.004;
        s.max_range_m = 6.5;
        for (i, r) in s.range_m[..s.count as usize].iter_mut().enumerate() {
            *r = (i % 7) as f32 * 0.5;
        }
    }
}

impl Known for DoorEstimate {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.door_in_robot = pose(k, 3.0);
        s.covariance = cov(k);
        s.goal_in_robot = pose(k, 4.0);
        s.robot_in_odom = pose(k, 0.0);
        s.width_m = 0.9;
        s.last_mahalanobis_d2 = 1.5 + k as f64;
        s.planar_scans = 10 + k as u32;
        s.holes_seen = 5;
        s.relocations = 4;
        s.status = DoorStatus::Open as u8;
    }
}

impl Known for MotorCommand {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.v_mps = 0.2 + 0.01 * k as f64;
        s.w_radps = -0.3;
        s.valid_until_ns = 5_000_000_000 + k;
    }
}

impl Known for AppliedCommand {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.header
            .stamp(Stage::MotorCommand, TraceEvent::Written, 30 + k);
        s.v_mps = 0.1 * k as f64;
        s.w_radps = 0.2;
        s.deadman = 0;
    }
}

impl Known for Heartbeat {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.set_process_name("fixture-process");
        s.pid = 4242;
        s.state = ProcessState::Degraded as u8;
        s.cycles = 100 * k;
        s.set_counter("bad_frames", k);
        s.set_counter("reconnects", 2);
        s.set_reason("port /dev/ttyACM0 vanished");
    }
}

impl Known for GroundTruth {
    fn fill(s: &mut Self, k: u64) {
        header(&mut s.header, k);
        s.robot_in_world = pose(k, 5.0);
        s.door_in_world = pose(0, 9.0);
        s.v_mps = 0.3;
        s.w_radps = 0.0;
        s.sim_time_ns = 1_000_000_000 * k;
        s.flags = GroundTruth::PASSED_DOOR;
    }
}

fn unique_namespace(tag: &str) -> Namespace {
    testkit::unique_namespace("rc-echo", tag)
}

fn round_trip<T: Known>(ctx: &Context) {
    let mut publisher = Publisher::<T>::new(ctx).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_robotctl"))
        .args(["--namespace", ctx.namespace().as_str(), "echo", T::SERVICE])
        .args(["--json", "--count", &SAMPLES.to_string(), "--timeout", "30"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();

    // Publish only once robotctl's subscriber is connected (watchdog, not a timing assertion).
    let watchdog = Instant::now();
    while topic_ports::<T>(ctx)
        .unwrap()
        .is_none_or(|(_, subs)| subs == 0)
    {
        assert!(
            watchdog.elapsed() < Duration::from_secs(30),
            "robotctl never subscribed to {}",
            T::SERVICE
        );
        std::thread::sleep(Duration::from_millis(20));
    }

    let mut expected = Vec::new();
    for k in 0..SAMPLES {
        let mut json = Value::Null;
        let seq = publisher
            .send(|s| {
                T::fill(s, k);
                assert!(
                    s.validate().is_ok(),
                    "fixture of {} invalid: {:?}",
                    T::SERVICE,
                    s.validate()
                );
                json = s.to_json();
            })
            .unwrap();
        json["header"]["seq"] = seq.into();
        expected.push(json);
        std::thread::sleep(Duration::from_millis(5));
    }

    let lines: Vec<Value> = BufReader::new(child.stdout.take().unwrap())
        .lines()
        .map(|l| serde_json::from_str(&l.unwrap()).unwrap())
        .collect();
    assert!(
        child.wait().unwrap().success(),
        "robotctl echo {} failed",
        T::SERVICE
    );
    assert_eq!(lines.len(), SAMPLES as usize, "{}", T::SERVICE);
    for (got, want) in lines.iter().zip(&expected) {
        let (got, want) = (got.as_object().unwrap(), want.as_object().unwrap());
        assert_eq!(
            got.keys().collect::<Vec<_>>(),
            want.keys().collect::<Vec<_>>()
        );
        for (field, value) in want {
            // Compare arrays element by element, so a failure names the index, not 1081 values.
            match (&got[field], value) {
                (Value::Array(g), Value::Array(w)) => {
                    assert_eq!(g.len(), w.len(), "{} field {field} length", T::SERVICE);
                    for (i, (g, w)) in g.iter().zip(w).enumerate() {
                        assert_eq!(g, w, "{} field {field}[{i}]", T::SERVICE);
                    }
                }
                (g, w) => assert_eq!(g, w, "{} field {field}", T::SERVICE),
            }
        }
    }
}

#[test]
fn echo_prints_exactly_what_was_published_on_every_topic() {
    let ctx = testkit::fixture(&unique_namespace("echo"), None);
    round_trip::<LidarScan>(&ctx);
    round_trip::<Odometry>(&ctx);
    round_trip::<TrinocularFrame>(&ctx);
    round_trip::<DoorObservation>(&ctx);
    round_trip::<SectorScan>(&ctx);
    round_trip::<PlanarScan>(&ctx);
    round_trip::<DoorEstimate>(&ctx);
    round_trip::<MotorCommand>(&ctx);
    round_trip::<AppliedCommand>(&ctx);
    round_trip::<Heartbeat>(&ctx);
    round_trip::<GroundTruth>(&ctx);
    round_trip::<GrabbedFrame>(&ctx);
}

#[test]
fn bad_arguments_fail_with_one_line() {
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_robotctl"))
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let ns = unique_namespace("args");
    let (code, err) = run(&["--namespace", ns.as_str(), "echo", "no/such/topic"]);
    assert_eq!(code, Some(1));
    assert!(err.contains("unknown service \"no/such/topic\""), "{err}");
    let (code, err) = run(&["--namespace", ns.as_str(), "echo", "lidar/scan"]);
    assert_eq!(code, Some(1));
    assert!(err.contains("does not exist"), "{err}");
    let (code, err) = run(&["--namespace", "bad/ns", "list"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("invalid namespace"), "{err}");
    testkit::bad_arguments_are_one_line(
        env!("CARGO_BIN_EXE_robotctl"),
        "robotctl",
        &[
            &["--bogus"],
            &["systemd"],
            &["list", "--namespace", "bad/ns"],
            &["echo"],
            &["echo", "lidar/scan", "--count", "0"],
        ],
    );
}

/// `--quiet` takes every sample and prints only the count at the end.
#[test]
fn quiet_echo_counts_the_samples() {
    let ctx = testkit::fixture(&unique_namespace("quiet"), None);
    let mut publisher = Publisher::<Odometry>::new(&ctx).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_robotctl"))
        .args([
            "--namespace",
            ctx.namespace().as_str(),
            "echo",
            Odometry::SERVICE,
        ])
        .args(["--quiet", "--count", "3", "--timeout", "30"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let watchdog = Instant::now();
    while topic_ports::<Odometry>(&ctx)
        .unwrap()
        .is_none_or(|(_, subs)| subs == 0)
    {
        assert!(
            watchdog.elapsed() < Duration::from_secs(30),
            "robotctl never subscribed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    for k in 0..3 {
        publisher.send(|s| Odometry::fill(s, k)).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        text.trim_end(),
        format!("{}: 3 samples", ctx.namespace().service(Odometry::SERVICE))
    );
}

/// `robotctl ... | head -1`: a reader that goes away ends robotctl by SIGPIPE, like any Unix
/// tool, not by a panic in `println!`.
#[test]
fn output_into_a_closed_pipe_ends_by_sigpipe() {
    use std::os::unix::process::ExitStatusExt as _;
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let deploy = concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy");
    let world = format!("{deploy}/worlds/paper-room.toml");
    let config = format!("{deploy}/config");
    let o = Command::new(env!("CARGO_BIN_EXE_robotctl"))
        .args(["experiment", "--world", &world, "--seeds", "1"])
        .args(["--config-dir", &config])
        .stdout(writer)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.signal(), Some(13), "{:?}: {err}", o.status);
    assert!(!err.contains("panicked"), "{err}");
}
