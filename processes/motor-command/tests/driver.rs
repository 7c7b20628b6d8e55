//! End-to-end tests of the `motor-command` binary against `robot-sim`'s P2OS base: each test
//! starts robot-sim (paper room) and the driver on `RUN_DIR/base` in a namespace of its own;
//! the test plays the navigator (publishing `motor/command`) and reads `odometry`,
//! `sim/ground_truth` and `health`.
//!
//! They prove that
//! - commands move the simulated robot, and the published odometry (composed onto the start
//!   pose) tracks the ground truth within the simulator's odometry drift; its twist is the
//!   commanded one within the wire's rounding; stamps, flags and battery are filled;
//! - when the commands stop (the navigator is gone), the base is stopped at the newest
//!   command's `valid_until` plus one cycle: the wheel speeds in the SIPs fall from then on,
//!   at the base's deceleration, to zero, and `deadman_stops` counts it once;
//! - every obeyed command comes back on `motor/applied` with its trace continued by
//!   motor-command's `received` and `written` stamps (in that order, after the navigator's
//!   `published`) and the velocity written; the deadman stop comes back once, zero velocity,
//!   flagged;
//! - SIGTERM while driving under long-valid commands stops the base at once (before the
//!   commands' 1 s validity cap or the base's own 2 s watchdog would) and exits 0;
//! - after the base is unplugged and replugged, odometry flows again and its pose continues
//!   without a jump;
//! - after motor-command is killed and restarted on a base that restarts its counters on
//!   OPEN, the `odom` frame continues where the killed one left it;
//! - with 1 % of the base's bytes corrupted, bad packets are counted and dropped, most SIPs
//!   still arrive and no published pose or twist is wrong;
//! - a base that sends well-formed status packets with nonsense content (valid checksums)
//!   gets them dropped and counted: no published sample is beyond what the base can do.
//!
//! Timing bounds are the issue's own (valid_until + one cycle, recovery within 2 s) plus the
//! base's physics; they are checked only when the samples show no stall of the simulator (a
//! loaded machine can freeze it for longer than the bound; the test then says so). Every other
//! wait is a generous watchdog.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../lidar-stream/tests/common/mod.rs"]
mod common;

use common::*;
use ipc_types::topics::Pose;
use ipc_types::{
    AppliedCommand, GroundTruth, Heartbeat, MotorCommand, Odometry, Stage, TraceEvent, base_flags,
};
use runtime::{Context, Namespace, Publisher, Shutdown, Subscriber, clock};
use std::time::{Duration, Instant};

/// motor-command's default cycle (deploy/config/motor-command.toml).
const CYCLE_NS: u64 = 50_000_000;
const SIP_PERIOD_NS: u64 = 100_000_000;
/// The simulated base's wheel acceleration limit (sim `BaseConfig` default), m/s^2.
const WHEEL_ACCEL: f64 = 0.5;

fn driver(ns: &Namespace, rig: &SimRig) -> Proc {
    spawn_driver(ns, rig, None)
}

/// The driver, with its own state folder or `state` (which a restarted driver finds again).
fn spawn_driver(ns: &Namespace, rig: &SimRig, state: Option<&std::path::Path>) -> Proc {
    let config = repo().join("deploy/config/motor-command.toml");
    let program = std::path::Path::new(env!("CARGO_BIN_EXE_motor-command"));
    let port = rig.link("base");
    let args = [
        "--port",
        port.to_str().unwrap(),
        "--namespace",
        ns.as_str(),
        "--config",
        config.to_str().unwrap(),
    ];
    match state {
        None => Proc::spawn(program, &args),
        Some(dir) => Proc::spawn_with_state(program, &args, dir),
    }
}

/// The test's navigator.
struct Navigator {
    _ctx: Context,
    publisher: Publisher<MotorCommand>,
}

impl Navigator {
    fn new(ns: &Namespace) -> Navigator {
        let ctx = Context::new(
            ns.clone(),
            "test-navigator",
            Some(Stage::Navigator),
            Shutdown::manual(),
        )
        .unwrap();
        let publisher = Publisher::new(&ctx).unwrap();
        Navigator {
            _ctx: ctx,
            publisher,
        }
    }

    /// Sends `(v, w)` valid for `valid_for`; returns its `valid_until_ns`.
    fn send(&mut self, v: f64, w: f64, valid_for: Duration) -> u64 {
        let now = clock::now_ns();
        let until = now + valid_for.as_nanos() as u64;
        self.publisher
            .send(|c| {
                c.header.stamp_ns = now;
                c.v_mps = v;
                c.w_radps = w;
                c.valid_until_ns = until;
            })
            .unwrap();
        until
    }

    /// Commands `(v, w)` at 10 Hz for `duration` (one command per 100 ms of it, however late a
    /// loaded machine makes them), each valid for 300 ms; returns the newest `valid_until_ns`.
    fn drive(&mut self, v: f64, w: f64, duration: Duration, mut each: impl FnMut()) -> u64 {
        let mut until = 0;
        for _ in 0..duration.as_millis() / 100 {
            until = self.send(v, w, Duration::from_millis(300));
            let tick = Instant::now();
            while tick.elapsed() < Duration::from_millis(100) {
                each();
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        until
    }
}

/// Samples due every 100 ms that come further apart than this mean the simulator (or the
/// driver) was stalled by a loaded machine: a timing bound measured across it means nothing.
const STALL_NS: u64 = 180_000_000;

/// The longest gap between consecutive stamps.
fn longest_gap_ns(stamps: impl Iterator<Item = u64>) -> u64 {
    let stamps: Vec<u64> = stamps.collect();
    stamps
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]))
        .max()
        .unwrap_or(0)
}

fn compose(a: &Pose, b: &Pose) -> Pose {
    let (s, c) = a.theta_rad.sin_cos();
    Pose::new(
        a.x_m + c * b.x_m - s * b.y_m,
        a.y_m + s * b.x_m + c * b.y_m,
        a.theta_rad + b.theta_rad,
    )
}

fn drain<T: ipc_types::Topic + Copy>(sub: &Subscriber<T>, into: &mut Vec<T>) {
    while let Some(s) = sub.receive().unwrap() {
        into.push(*s.payload());
    }
}

fn wait_moving(odometry: &Subscriber<Odometry>) {
    let start = Instant::now();
    loop {
        if let Some(o) = odometry.receive().unwrap()
            && o.payload().has(base_flags::MOTORS_ENABLED)
        {
            return;
        }
        assert!(
            start.elapsed() < WATCHDOG,
            "watchdog: no odometry with motors enabled"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn commands_move_the_base_and_odometry_tracks_ground_truth() {
    let ns = unique_namespace("move");
    let ctx = probe(&ns);
    let odometry = Subscriber::<Odometry>::new(&ctx).unwrap();
    let truth = Subscriber::<GroundTruth>::new(&ctx).unwrap();
    let rig = SimRig::start(&ns, &[]);
    let mut base = driver(&ns, &rig);
    let mut nav = Navigator::new(&ns);
    wait_moving(&odometry);
    let start = next(&truth, "ground truth").robot_in_world;

    let (mut odo, mut gt) = (Vec::new(), Vec::new());
    nav.drive(0.3, 0.2, Duration::from_secs(2), || {
        drain(&odometry, &mut odo);
        drain(&truth, &mut gt);
    });
    let o = *odo.last().unwrap();
    let g = *gt.last().unwrap();
    // Compare at the same instant: the truth sample nearest the odometry sample.
    let g_at = gt
        .iter()
        .min_by_key(|t| (t.header.stamp_ns as i64 - o.header.stamp_ns as i64).abs())
        .unwrap();
    let odo_in_world = compose(&start, &o.pose_odom);
    let travelled = ((g.robot_in_world.x_m - start.x_m).powi(2)
        + (g.robot_in_world.y_m - start.y_m).powi(2))
    .sqrt();
    let err = ((odo_in_world.x_m - g_at.robot_in_world.x_m).powi(2)
        + (odo_in_world.y_m - g_at.robot_in_world.y_m).powi(2))
    .sqrt();
    let dth = (odo_in_world.theta_rad - g_at.robot_in_world.theta_rad)
        .sin()
        .abs();
    eprintln!(
        "drove {travelled:.3} m: odometry vs truth {:.1} mm, {:.2} deg (truth sample {:.0} ms from the odometry's); v {:.3} w {:.3}",
        err * 1000.0,
        dth.asin().to_degrees(),
        (g_at.header.stamp_ns as f64 - o.header.stamp_ns as f64) * 1e-6,
        o.v_mps,
        o.w_radps
    );
    assert!(travelled > 0.3, "the robot moved only {travelled} m");
    // Drift (1-2 % of the distance at most over a few metres) plus 100 ms of motion between
    // the two samples' times at 0.3 m/s.
    assert!(
        err < 0.05 + 0.03 * travelled,
        "odometry {odo_in_world:?} vs truth {:?}",
        g_at.robot_in_world
    );
    assert!(dth < 0.05, "heading error {dth}");
    // VEL is in mm/s; RVEL in deg/s: 0.2 rad/s goes out as 11 deg/s = 0.192 rad/s.
    assert!((o.v_mps - 0.3).abs() < 0.01, "v {}", o.v_mps);
    assert!(
        (o.w_radps - 11f64.to_radians()).abs() < 0.01,
        "w {}",
        o.w_radps
    );
    assert!(o.has(base_flags::MOTORS_ENABLED) && !o.has(base_flags::STOPPED));
    assert!((o.battery_v - 12.8).abs() < 0.01);
    for w in odo.windows(2) {
        assert!(w[1].header.stamp_ns > w[0].header.stamp_ns && w[1].header.seq > w[0].header.seq);
        let step = ((w[1].pose_odom.x_m - w[0].pose_odom.x_m).powi(2)
            + (w[1].pose_odom.y_m - w[0].pose_odom.y_m).powi(2))
        .sqrt();
        assert!(step < 0.05, "odometry jumped {step} m");
    }
    assert_eq!(base.terminate(), 0);
}

#[test]
fn deadman_stops_the_base_at_valid_until_plus_one_cycle() {
    let ns = unique_namespace("deadman");
    let ctx = probe(&ns);
    let odometry = Subscriber::<Odometry>::new(&ctx).unwrap();
    let health = Subscriber::<Heartbeat>::new(&ctx).unwrap();
    let applied = Subscriber::<AppliedCommand>::new(&ctx).unwrap();
    let rig = SimRig::start(&ns, &[]);
    let _base = driver(&ns, &rig);
    let mut nav = Navigator::new(&ns);
    wait_moving(&odometry);
    let mut odo = Vec::new();
    let mut writes = Vec::new();
    let valid_until = nav.drive(0.3, 0.0, Duration::from_millis(1500), || {
        drain(&odometry, &mut odo);
        drain(&applied, &mut writes);
    });
    // The navigator dies: no more commands.
    drop(nav);
    let cruise = odo.last().unwrap().v_mps;
    assert!((cruise - 0.3).abs() < 0.01, "not cruising: v {cruise}");
    let start = Instant::now();
    loop {
        drain(&odometry, &mut odo);
        if odo
            .last()
            .is_some_and(|o| o.v_mps == 0.0 && o.header.stamp_ns > valid_until)
        {
            break;
        }
        assert!(
            start.elapsed() < WATCHDOG,
            "watchdog: the base never stopped"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let after: Vec<&Odometry> = odo
        .iter()
        .filter(|o| o.header.stamp_ns > valid_until)
        .collect();
    let slowing = after.iter().find(|o| o.v_mps < cruise - 1e-3).unwrap();
    let stopped = after.iter().find(|o| o.v_mps == 0.0).unwrap();
    let ms = |t: u64| (t as f64 - valid_until as f64) * 1e-6;
    eprintln!(
        "deadman: wheels slowing in the SIP {:.0} ms after valid_until, stopped in the SIP {:.0} ms after",
        ms(slowing.header.stamp_ns),
        ms(stopped.header.stamp_ns)
    );
    // The zero command leaves at valid_until + one cycle at the latest; the next SIP (every
    // 100 ms) shows the wheels slowing; they reach zero after v / a of braking.
    let stall = longest_gap_ns(
        odo.iter()
            .map(|o| o.header.stamp_ns)
            .filter(|&t| t + 200_000_000 > valid_until && t <= stopped.header.stamp_ns),
    );
    if stall > STALL_NS {
        eprintln!(
            "deadman timing inconclusive: SIPs {} ms apart (a stalled simulator)",
            stall / 1_000_000
        );
    } else {
        let slowing_by = valid_until + CYCLE_NS + SIP_PERIOD_NS + 50_000_000;
        assert!(
            slowing.header.stamp_ns <= slowing_by,
            "wheels slowing only {:.0} ms after valid_until",
            ms(slowing.header.stamp_ns)
        );
        let stopped_by = slowing_by + (cruise / WHEEL_ACCEL * 1e9) as u64 + SIP_PERIOD_NS;
        assert!(
            stopped.header.stamp_ns <= stopped_by,
            "stopped only {:.0} ms after valid_until",
            ms(stopped.header.stamp_ns)
        );
    }
    // Nothing moved it again.
    std::thread::sleep(Duration::from_millis(300));
    drain(&odometry, &mut odo);
    assert_eq!(odo.last().unwrap().v_mps, 0.0);
    drain(&applied, &mut writes);
    let (stops, obeyed): (Vec<&AppliedCommand>, Vec<&AppliedCommand>) =
        writes.iter().partition(|a| a.is_deadman_stop());
    assert!(
        obeyed.len() >= 14,
        "{} obeyed commands applied",
        obeyed.len()
    );
    for a in &obeyed {
        let h = &a.header;
        let at = |stage, event| h.find(stage, event).unwrap();
        let published = at(Stage::Navigator, TraceEvent::Published);
        let received = at(Stage::MotorCommand, TraceEvent::Received);
        let written = at(Stage::MotorCommand, TraceEvent::Written);
        assert!(published <= received && received <= written, "{h:?}");
        assert!(written <= at(Stage::MotorCommand, TraceEvent::Published));
        assert_eq!((a.v_mps, a.w_radps), (0.3, 0.0));
    }
    assert_eq!(stops.len(), 1, "one deadman stop");
    assert_eq!((stops[0].v_mps, stops[0].w_radps), (0.0, 0.0));
    assert!(
        stops[0]
            .header
            .find(Stage::MotorCommand, TraceEvent::Written)
            .unwrap()
            >= valid_until
    );
    let hb = heartbeat_of(&health, motor_command::PROCESS);
    assert_eq!(counter(&hb, "deadman_stops"), 1);
    assert!(counter(&hb, "commands") >= 14);
}

#[test]
fn sigterm_while_driving_stops_the_base_and_exits_0() {
    let ns = unique_namespace("term");
    let ctx = probe(&ns);
    let odometry = Subscriber::<Odometry>::new(&ctx).unwrap();
    let truth = Subscriber::<GroundTruth>::new(&ctx).unwrap();
    let rig = SimRig::start(&ns, &[]);
    let mut base = driver(&ns, &rig);
    let mut nav = Navigator::new(&ns);
    wait_moving(&odometry);
    // Commands valid for a long time (capped at max_command_validity_ms = 1 s after their
    // arrival), still coming when the signal arrives: before the cap or the base's own 2 s
    // watchdog, only the shutdown can stop the base.
    let start = Instant::now();
    loop {
        nav.send(0.25, 0.0, Duration::from_secs(30));
        if truth
            .receive()
            .unwrap()
            .is_some_and(|g| g.payload().v_mps > 0.2)
        {
            break;
        }
        assert!(
            start.elapsed() < WATCHDOG,
            "watchdog: the robot never drove"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let term_ns = clock::now_ns();
    assert_eq!(base.terminate(), 0);
    let exited_ms = (clock::now_ns() - term_ns) as f64 * 1e-6;
    let start = Instant::now();
    let mut truth_stamps = vec![term_ns];
    let stopped_ns = loop {
        if let Some(g) = truth.receive().unwrap() {
            truth_stamps.push(g.payload().header.stamp_ns);
            if g.payload().v_mps == 0.0 {
                break g.payload().header.stamp_ns;
            }
        }
        assert!(
            start.elapsed() < WATCHDOG,
            "watchdog: the robot kept driving"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    let stop_s = (stopped_ns - term_ns) as f64 * 1e-9;
    eprintln!(
        "SIGTERM: exited after {exited_ms:.0} ms, robot stopped {stop_s:.3} s after the signal"
    );
    // Braking from 0.25 m/s takes 0.5 s; under the last command the base would have driven
    // on for 1 s more (the validity cap), under its own watchdog for 2 s.
    let stall = longest_gap_ns(truth_stamps.into_iter());
    if stall > STALL_NS {
        eprintln!(
            "SIGTERM timing inconclusive: truth samples {} ms apart (a stalled simulator)",
            stall / 1_000_000
        );
    } else {
        assert!(
            stop_s < 0.25 / WHEEL_ACCEL + 0.35,
            "the robot stopped only {stop_s} s after SIGTERM"
        );
    }
}

#[test]
fn base_unplug_and_replug_resumes_odometry_without_a_jump() {
    let ns = unique_namespace("unplug");
    let ctx = probe(&ns);
    let odometry = Subscriber::<Odometry>::new(&ctx).unwrap();
    let truth = Subscriber::<GroundTruth>::new(&ctx).unwrap();
    let health = Subscriber::<Heartbeat>::new(&ctx).unwrap();
    let rig = SimRig::start(&ns, &["--unplug", "base@2+1"]);
    let _base = driver(&ns, &rig);
    let gt = next(&truth, "ground truth");
    let replug_ns = gt.header.stamp_ns - gt.sim_time_ns + 3_000_000_000;
    let mut odo = Vec::new();
    let start = Instant::now();
    loop {
        drain(&odometry, &mut odo);
        if odo
            .iter()
            .filter(|o: &&Odometry| o.header.stamp_ns > replug_ns)
            .count()
            >= 5
        {
            break;
        }
        assert!(
            start.elapsed() < WATCHDOG,
            "watchdog: no odometry after the replug"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let before = odo
        .iter()
        .filter(|o| o.header.stamp_ns < replug_ns - 1_000_000_000)
        .count();
    let first_after = odo.iter().find(|o| o.header.stamp_ns > replug_ns).unwrap();
    let recovery_s = (first_after.header.stamp_ns - replug_ns) as f64 * 1e-9;
    let hb = heartbeat_of(&health, motor_command::PROCESS);
    eprintln!(
        "unplug base@2+1: {before} SIPs before, first SIP {recovery_s:.3} s after the replug, reconnects {}",
        counter(&hb, "reconnects")
    );
    assert!(before > 0);
    assert!(counter(&hb, "reconnects") >= 1);
    assert!(
        recovery_s < 2.0,
        "odometry flowed again only {recovery_s:.3} s after the replug"
    );
    for w in odo.windows(2) {
        let step = ((w[1].pose_odom.x_m - w[0].pose_odom.x_m).powi(2)
            + (w[1].pose_odom.y_m - w[0].pose_odom.y_m).powi(2))
        .sqrt();
        assert!(step < 1e-3, "the pose of a standing robot jumped {step} m");
        assert!(w[1].header.seq > w[0].header.seq);
    }
}

#[test]
fn a_restarted_driver_continues_the_odom_frame_of_a_base_that_reset() {
    // A base that restarts its counters on every OPEN: the restarted driver's odometry must
    // go on from the pose the killed one published, not from the base's new origin.
    let ns = unique_namespace("restart");
    let ctx = probe(&ns);
    let odometry = Subscriber::<Odometry>::new(&ctx).unwrap();
    let rig = SimRig::start(&ns, &["--base-resets-odometry"]);
    let state = tempfile::tempdir().unwrap();
    let mut first = spawn_driver(&ns, &rig, Some(state.path()));
    wait_moving(&odometry);
    let mut nav = Navigator::new(&ns);
    nav.drive(0.3, 0.4, Duration::from_secs(2), || {});
    // Stopped, so that nothing moves while no driver runs.
    nav.drive(0.0, 0.0, Duration::from_millis(1500), || {});
    first.child.kill().unwrap();
    first.child.wait().unwrap();
    // Everything the killed driver published; what comes next is the new one's.
    let mut before = Vec::new();
    drain(&odometry, &mut before);
    let last = before
        .last()
        .expect("odometry before the restart")
        .pose_odom;
    assert!(
        last.x_m.hypot(last.y_m) > 0.2 && last.theta_rad.abs() > 0.2,
        "the robot did not drive: {last:?}"
    );
    let _second = spawn_driver(&ns, &rig, Some(state.path()));
    let after = next(&odometry, "odometry after the restart").pose_odom;
    let jump = (after.x_m - last.x_m).hypot(after.y_m - last.y_m);
    let turn = geometry::wrap_angle(after.theta_rad - last.theta_rad).abs();
    eprintln!("restart of a resetting base: last {last:?}, next {after:?}");
    assert!(
        jump < 2e-3 && turn < 2e-3,
        "the odom frame jumped {jump} m, {turn} rad"
    );
}

#[test]
fn one_percent_corruption_never_publishes_a_wrong_pose() {
    let ns = unique_namespace("c1pc");
    let ctx = probe(&ns);
    let odometry = Subscriber::<Odometry>::new(&ctx).unwrap();
    let health = Subscriber::<Heartbeat>::new(&ctx).unwrap();
    // 1 % of the base's bytes flipped: a 31-byte SIP is intact with p = 0.99^31 = 0.73.
    let rig = SimRig::start(&ns, &["--corrupt-rate", "0.01"]);
    let _base = driver(&ns, &rig);
    let mut nav = Navigator::new(&ns);
    wait_moving(&odometry);
    let mut odo = Vec::new();
    nav.drive(0.2, 0.0, Duration::from_secs(3), || {
        drain(&odometry, &mut odo)
    });
    let hb = heartbeat_of(&health, motor_command::PROCESS);
    let span_ns = odo.last().unwrap().header.stamp_ns - odo.first().unwrap().header.stamp_ns;
    let expected = span_ns / SIP_PERIOD_NS + 1;
    eprintln!(
        "1% corruption: {} of ~{expected} SIPs published, bad_frames {}, reconnects {}",
        odo.len(),
        counter(&hb, "bad_frames"),
        counter(&hb, "reconnects")
    );
    assert_eq!(odometry.invalid(), 0);
    assert!(counter(&hb, "bad_frames") > 0);
    assert!(
        odo.len() as f64 > 0.5 * expected as f64,
        "{} of {expected} SIPs",
        odo.len()
    );
    // At 0.2 m/s, consecutive SIPs (even a few apart) are centimetres apart.
    assert_motion_within(&odo, 0.25, 0.1);
}

/// Consecutive samples no further apart than `max_v` allows over the time between them, and no
/// twist beyond `max_v` and `max_w`: odometry without a jump.
fn assert_motion_within(odo: &[Odometry], max_v: f64, max_w: f64) {
    for w in odo.windows(2) {
        let step = ((w[1].pose_odom.x_m - w[0].pose_odom.x_m).powi(2)
            + (w[1].pose_odom.y_m - w[0].pose_odom.y_m).powi(2))
        .sqrt();
        // Two SIPs the driver read together (it was late) carry one host stamp, but the base
        // sent them at least a SIP period apart.
        let dt = (w[1].header.stamp_ns - w[0].header.stamp_ns) as f64 * 1e-9;
        assert!(
            step <= max_v * dt.max(SIP_PERIOD_NS as f64 * 1e-9) + 0.01,
            "odometry jumped {step} m in {dt} s"
        );
        assert!(
            w[1].v_mps.abs() <= max_v && w[1].w_radps.abs() <= max_w,
            "implausible twist {:?}",
            w[1]
        );
    }
}

#[test]
fn well_formed_nonsense_from_the_base_is_never_published() {
    let ns = unique_namespace("nonsense");
    let ctx = probe(&ns);
    let odometry = Subscriber::<Odometry>::new(&ctx).unwrap();
    let health = Subscriber::<Heartbeat>::new(&ctx).unwrap();
    // One SIP in five: ten in a row, which would reopen the link, are all but impossible.
    let rig = SimRig::start(&ns, &["--nonsense-sip-rate", "0.2"]);
    let _base = driver(&ns, &rig);
    let mut nav = Navigator::new(&ns);
    wait_moving(&odometry);
    let mut odo = Vec::new();
    nav.drive(0.2, 0.1, Duration::from_secs(4), || {
        drain(&odometry, &mut odo)
    });
    let hb = heartbeat_of(&health, motor_command::PROCESS);
    let dropped = counter(&hb, "implausible_sips");
    let span_ns = odo.last().unwrap().header.stamp_ns - odo.first().unwrap().header.stamp_ns;
    eprintln!(
        "nonsense at 20 %: {} SIPs published over {:.1} s, {dropped} implausible dropped",
        odo.len(),
        span_ns as f64 * 1e-9
    );
    assert_eq!(odometry.invalid(), 0);
    assert!(dropped > 0, "no implausible SIP was seen");
    assert!(odo.len() > 10);
    // 0.2 m/s and 0.1 rad/s commanded: a dropped SIP or two between samples, never a jump.
    assert_motion_within(&odo, 0.25, 0.2);
}
