//! End-to-end tests of the `lidar-stream` binary against `robot-sim`'s SCIP 2.0 laser: each test
//! starts robot-sim (paper room, robot standing at its start) and the driver on `RUN_DIR/lidar`
//! in a namespace of its own, and reads `lidar/scan`, `sim/ground_truth` and `health`.
//!
//! They prove that
//! - decoded scans match the room's geometry: the beams toward the bottom wall (y = 0) and the
//!   side wall (y = 3.5) read the analytic distances from the true laser pose (robot pose from
//!   ground truth composed with the 0.15 m mount) within the simulator's 2.5 cm noise; angles,
//!   beam and scan periods are the sensor's; stamps are 100 ms apart in device time and never
//!   later than the read that completed the scan minus the scan's measuring time;
//! - with 1 % of the bytes corrupted, or lost (a full scan of 3393 bytes is then never intact:
//!   0.99^3393 = 1.6e-15), at least half of the scans still arrive, with the beams of the
//!   damaged data lines flagged lost, their other beams correct, and the link is never reopened;
//! - with 2e-5 of the bytes corrupted (P(scan intact) = (1 - 2e-5)^3393 = 0.934), at least
//!   80 % of the scans arrive (counted against the device's own clock) and every one is correct;
//! - an unplug of 1.5 s (`--unplug lidar@2+1.5`) costs at most 2 s without scans (asserted < 3 s);
//! - SIGTERM ends the driver with exit code 0.
//!
//! No wall-clock maximum is asserted except the issue's own recovery bound: every wait is a
//! generous watchdog.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::*;
use ipc_types::topics::Pose;
use ipc_types::{GroundTruth, Heartbeat, LidarScan, ProcessState, Stage, TraceEvent};
use runtime::Subscriber;
use std::f64::consts::PI;
use std::time::{Duration, Instant};

const MOUNT_X_M: f64 = 0.15;
/// The simulator's range noise is 2.5 cm (1 sigma); 0.1 m is 4 sigma.
const TOLERANCE_M: f64 = 0.1;

fn driver(ns: &runtime::Namespace, rig: &SimRig) -> Proc {
    let config = repo().join("deploy/config/lidar-stream.toml");
    Proc::spawn(
        std::path::Path::new(env!("CARGO_BIN_EXE_lidar-stream")),
        &[
            "--port",
            rig.link("lidar").to_str().unwrap(),
            "--namespace",
            ns.as_str(),
            "--config",
            config.to_str().unwrap(),
        ],
    )
}

fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI { w - 2.0 * PI } else { w }
}

/// Compares the beams that see the bottom wall (y = 0) and the side wall (y = 3.5) unobstructed
/// with their analytic ranges. Returns (beams checked, beams within tolerance, mean |error|).
fn wall_check(scan: &LidarScan, robot: Pose) -> (usize, usize, f64) {
    // The laser's height above the bottom wall; the wall ranges do not depend on its x.
    let ly = robot.y_m + robot.theta_rad.sin() * MOUNT_X_M;
    let (mut n, mut ok, mut sum) = (0, 0, 0.0);
    for (i, &r) in scan.ranges().iter().enumerate() {
        if scan.lost.contains(i) {
            continue;
        }
        let a = f64::from(scan.first_angle_rad) + i as f64 * f64::from(scan.angle_step_rad);
        let phi = wrap(robot.theta_rad + a).to_degrees();
        let expected = if (-120.0..=-30.0).contains(&phi) {
            // Bottom wall: the laser is 0.63 m above it; between -120 and -30 degrees the ray
            // meets it between x = 0.49 and x = 1.93, in front of everything else.
            -ly / phi.to_radians().sin()
        } else if (80.0..=95.0).contains(&phi) {
            // Side wall, clear of the bookshelf (x < 0.4) and of the cylinders.
            (3.5 - ly) / phi.to_radians().sin()
        } else {
            continue;
        };
        n += 1;
        let e = (f64::from(r) - expected).abs();
        if e < TOLERANCE_M {
            ok += 1;
            sum += e;
        }
    }
    (
        n,
        ok,
        if ok > 0 {
            sum / ok as f64
        } else {
            f64::INFINITY
        },
    )
}

/// A scan is correct if its geometry is the sensor's and its wall beams that were not lost on
/// the line are where the walls are (spurious returns, 0.2 % of the beams in the simulator,
/// allowed). `noisy`: on a noisy line half the beams may be lost.
fn assert_correct(scan: &LidarScan, robot: Pose, noisy: bool) {
    assert_eq!(scan.count, 1081);
    assert_eq!(scan.beam_dt_ns, 69_444);
    assert_eq!(scan.scan_period_ns, 100_000_000);
    assert!((f64::from(scan.first_angle_rad) + 0.75 * PI).abs() < 1e-6);
    assert!((f64::from(scan.angle_step_rad) - 0.25f64.to_radians()).abs() < 1e-7);
    assert_eq!((scan.min_range_m, scan.max_range_m), (0.02, 6.5));
    let (n, ok, mean) = wall_check(scan, robot);
    assert!(n > if noisy { 100 } else { 400 }, "{n} wall beams");
    assert!(
        ok as f64 >= 0.97 * n as f64,
        "only {ok} of {n} wall beams within {TOLERANCE_M} m"
    );
    assert!(mean < 0.03, "mean wall error {mean} m");
}

fn subscribers(
    ctx: &runtime::Context,
) -> (
    Subscriber<LidarScan>,
    Subscriber<GroundTruth>,
    Subscriber<Heartbeat>,
) {
    (
        Subscriber::new(ctx).unwrap(),
        Subscriber::new(ctx).unwrap(),
        Subscriber::new(ctx).unwrap(),
    )
}

/// Scans arriving within `for_how_long` (after the first one).
fn collect(scans: &Subscriber<LidarScan>, for_how_long: Duration) -> Vec<LidarScan> {
    let mut out = vec![next(scans, "first scan")];
    let start = Instant::now();
    while start.elapsed() < for_how_long {
        while let Some(s) = scans.receive().unwrap() {
            out.push(*s.payload());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    out
}

#[test]
fn scans_match_the_ground_truth_geometry_and_sigterm_exits_0() {
    let ns = unique_namespace("geom");
    let ctx = probe(&ns);
    let (scans, truth, _health) = subscribers(&ctx);
    let rig = SimRig::start(&ns, &[]);
    let mut lidar = driver(&ns, &rig);
    let robot = next(&truth, "ground truth").robot_in_world;
    // The robot stands at the world's start.
    assert!((robot.x_m - 0.7).abs() < 1e-6 && (robot.y_m - 0.6).abs() < 1e-6);
    assert!((robot.theta_rad - 10f64.to_radians()).abs() < 1e-6);

    let got = collect(&scans, Duration::from_millis(2500));
    assert!(got.len() >= 15, "{} scans", got.len());
    for s in &got {
        assert_correct(s, robot, false);
        let acquired = s
            .header
            .find(Stage::LidarStream, TraceEvent::Acquired)
            .unwrap();
        let published = s
            .header
            .find(Stage::LidarStream, TraceEvent::Published)
            .unwrap();
        assert_eq!(s.header.stamps().len(), 2);
        assert!(acquired <= published);
        // The first beam is at least the scan's measuring time (1080 beams) before the read
        // that completed it, less the 1 ms resolution of the device clock.
        assert!(
            s.header.stamp_ns + 1080 * 69_444 <= acquired + 1_000_000,
            "{s:?}"
        );
    }
    for (k, w) in got.windows(2).enumerate() {
        // Consecutive scans: a multiple of 100 ms apart on the device clock (within its 1 ms
        // truncation).
        let dev = protocols::scip::timestamp_delta_ms(w[0].device_stamp_ms, w[1].device_stamp_ms);
        let off_grid = (dev + 50) % 100;
        assert!(
            (48..=52).contains(&off_grid),
            "device stamps {} -> {}",
            w[0].device_stamp_ms,
            w[1].device_stamp_ms
        );
        // In host time the same, within the clock's resolution, once the offset estimate has
        // settled (until then it may only drop, towards a lower-latency observation).
        let host = w[1].header.stamp_ns as i64 - w[0].header.stamp_ns as i64;
        let dev_ns = i64::from(dev) * 1_000_000;
        assert!(
            host > 0 && host <= dev_ns + 2_000_000,
            "host {host} ns, device {dev} ms"
        );
        if k + 1 >= lidar_stream::clock::WARM_UP as usize {
            assert!(
                (host - dev_ns).abs() <= 2_000_000,
                "host {host} ns, device {dev} ms"
            );
        }
        assert!(w[1].header.seq > w[0].header.seq);
    }
    let (n, ok, mean) = wall_check(&got[0], robot);
    eprintln!(
        "wall beams: {ok}/{n} within {TOLERANCE_M} m, mean error {:.1} mm",
        mean * 1000.0
    );
    assert_eq!(lidar.terminate(), 0);
}

/// One bad or lost byte in a hundred: scans keep coming with their damaged beams flagged, the
/// link is never reopened (data keeps arriving), and what is published is right.
#[test]
fn one_percent_noise_still_delivers_scans_without_reconnecting() {
    for (name, fault) in [("c1pc", "--corrupt-rate"), ("d1pc", "--drop-rate")] {
        let ns = unique_namespace(name);
        let ctx = probe(&ns);
        let (scans, truth, health) = subscribers(&ctx);
        let rig = SimRig::start(&ns, &[fault, "0.01"]);
        let mut lidar = driver(&ns, &rig);
        let robot = next(&truth, "ground truth").robot_in_world;
        let got = collect(&scans, Duration::from_secs(3));
        let hb = std::iter::from_fn(|| health.receive().unwrap())
            .filter(|hb| hb.payload().process_name() == lidar_stream::PROCESS)
            .last()
            .map(|hb| *hb.payload())
            .unwrap();
        let (first, last) = (got.first().unwrap(), got.last().unwrap());
        let span_ms =
            protocols::scip::timestamp_delta_ms(first.device_stamp_ms, last.device_stamp_ms);
        let expected = span_ms / 100 + 1;
        let lost: u32 = got.iter().map(|s| s.lost_beams).sum();
        eprintln!(
            "{fault} 0.01: {} of {expected} scans, {:.1} % of their beams lost; bad_frames {}, \
             reconnects {}, state {:?}",
            got.len(),
            100.0 * f64::from(lost) / (got.len() * 1081) as f64,
            counter(&hb, "bad_frames"),
            counter(&hb, "reconnects"),
            hb.state(),
        );
        assert_eq!(scans.invalid(), 0, "an invalid sample was published");
        for s in &got {
            assert_correct(s, robot, true);
        }
        assert!(
            got.len() as f64 >= 0.5 * f64::from(expected),
            "{fault}: {} of {expected} scans",
            got.len()
        );
        assert!(lost > 0 && counter(&hb, "lost_beams") > 0);
        assert_eq!(
            counter(&hb, "reconnects"),
            0,
            "{fault}: the link was reopened"
        );
        assert_eq!(hb.state(), Some(ProcessState::Running));
        assert!(lidar.is_running());
        assert_eq!(lidar.terminate(), 0);
    }
}

#[test]
fn rare_corruption_loses_few_scans_and_publishes_none_wrong() {
    let ns = unique_namespace("c2e5");
    let ctx = probe(&ns);
    let (scans, truth, _health) = subscribers(&ctx);
    let rig = SimRig::start(&ns, &["--corrupt-rate", "0.00002"]);
    let _lidar = driver(&ns, &rig);
    let robot = next(&truth, "ground truth").robot_in_world;
    let got = collect(&scans, Duration::from_secs(4));
    assert_eq!(scans.invalid(), 0);
    for s in &got {
        assert_correct(s, robot, true);
    }
    let (first, last) = (got.first().unwrap(), got.last().unwrap());
    let span_ms = protocols::scip::timestamp_delta_ms(first.device_stamp_ms, last.device_stamp_ms);
    let expected = span_ms / 100 + 1;
    let ratio = got.len() as f64 / f64::from(expected);
    eprintln!(
        "corruption 2e-5: {} of {expected} scans arrived ({:.1} %)",
        got.len(),
        ratio * 100.0
    );
    assert!(expected >= 30, "only {expected} scans in the window");
    assert!(ratio >= 0.8, "{} of {expected} scans arrived", got.len());
}

#[test]
fn a_short_unplug_costs_little_more_than_itself() {
    let ns = unique_namespace("unplug");
    let ctx = probe(&ns);
    let (scans, truth, health) = subscribers(&ctx);
    // Unplugged 2 s after robot-sim's start, for 1.5 s.
    let rig = SimRig::start(&ns, &["--unplug", "lidar@2+1.5"]);
    let _lidar = driver(&ns, &rig);
    let gt = next(&truth, "ground truth");
    let robot = gt.robot_in_world;
    // robot-sim's start in host time: its truth is stamped at sim time `sim_time_ns` (the sim
    // runs in real time, a physics step of 10 ms behind at most).
    let sim_start_ns = gt.header.stamp_ns - gt.sim_time_ns;
    let replug_ns = sim_start_ns + 3_500_000_000;

    let mut got: Vec<LidarScan> = Vec::new();
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < WATCHDOG,
            "watchdog: no scans after the replug"
        );
        while let Some(s) = scans.receive().unwrap() {
            got.push(*s.payload());
        }
        let after = got.iter().filter(|s| s.header.stamp_ns > replug_ns).count();
        if after >= 5 {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    for s in &got {
        assert_correct(s, robot, false);
    }
    let acquired = |s: &LidarScan| {
        s.header
            .find(Stage::LidarStream, TraceEvent::Acquired)
            .unwrap()
    };
    let before = got.iter().filter(|s| acquired(s) < replug_ns).count();
    let last_before = got
        .iter()
        .map(acquired)
        .filter(|&t| t < replug_ns)
        .max()
        .unwrap();
    let first_after = got.iter().map(acquired).find(|&t| t > replug_ns).unwrap();
    let recovery_s = (first_after - replug_ns) as f64 * 1e-9;
    let without_s = (first_after - last_before) as f64 * 1e-9;
    let hb = heartbeat_of(&health, lidar_stream::PROCESS);
    eprintln!(
        "unplug lidar@2+1.5: {before} scans before, first scan {recovery_s:.3} s after the replug, \
         {without_s:.3} s without scans, reconnects {}",
        counter(&hb, "reconnects")
    );
    assert!(before > 0, "no scans before the unplug");
    assert!(counter(&hb, "reconnects") >= 1);
    // The bound: a 1.5 s unplug costs at most 2 s without scans (the absent port is
    // looked for every 100 ms, not at a back-off grown to 1 s). Asserted with a margin for a
    // loaded machine: 3 s.
    assert!(
        without_s < 3.0,
        "{without_s:.3} s without scans for a 1.5 s unplug"
    );
}
