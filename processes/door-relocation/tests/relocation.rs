//! End-to-end tests of the `door-relocation` binary: each test starts it in a namespace (and a
//! state folder) of its own and plays vision, the base and scan-correction from this process
//! with a `sim` run in the paper room: the robot drives toward the exit door on drifting
//! odometry, one vision fix at the start (two agreeing observations), a motion-free planar scan
//! every second.
//!
//! They prove that
//! - an estimate is published for every odometry sample, with the odometry's trace carried on
//!   and the stage's stamps, and with relocation the laser holes pull the estimate onto the
//!   true door (relocations > 0, status open, error small), while with `--no-relocation` no
//!   update happens (relocations = 0) though the scans are counted;
//! - after a SIGKILL mid-run and a restart, the first estimate continues the last one (the
//!   saved state is resumed and predicted to the new odometry), not the vision fix;
//! - invalid input is counted, never fatal; SIGTERM exits 0; `--check-config` accepts the deploy
//!   file.
//!
//! No wall-clock maximum is asserted: every wait is a generous watchdog. The process is driven
//! in lockstep (one odometry sample, then its estimate), so the runs are deterministic.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use geometry::{Pose2, Vector2};
use ipc_types::*;
use rand_distr::{Distribution, Normal};
use runtime::{Context, Namespace, Publisher, Shutdown, Subscriber, clock, topic_ports};
use sim::{Sim, SimConfig, World};
use stages::poses::pose2;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use testkit::Proc;

const WATCHDOG: Duration = Duration::from_secs(30);
const SEED: u64 = 3;

fn unique_namespace(tag: &str) -> Namespace {
    testkit::unique_namespace("dr", tag)
}

fn spawn(ns: &Namespace, state: &Path, extra: &[&str]) -> Proc {
    Proc(
        Command::new(env!("CARGO_BIN_EXE_door-relocation"))
            .args(["--namespace", ns.as_str(), "--config"])
            .arg(testkit::repo().join("deploy/config/door-relocation.toml"))
            .args(extra)
            .env(runtime::state::ENV, state)
            .stdin(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    )
}

fn wait_for(what: &str, done: impl FnMut() -> bool) {
    testkit::wait_for(what, WATCHDOG, done)
}

/// Waits until the process has subscribed to its three inputs.
fn wait_ready(ctx: &Context) {
    fn subscribed<T: Topic>(ctx: &Context) -> bool {
        topic_ports::<T>(ctx)
            .unwrap()
            .is_some_and(|(_, subs)| subs > 0)
    }
    wait_for("door-relocation never subscribed", || {
        subscribed::<Odometry>(ctx)
            && subscribed::<PlanarScan>(ctx)
            && subscribed::<DoorObservation>(ctx)
    });
}

/// The test's stand-ins for motor-command, scan-correction and door-vision around a simulator.
struct Rig {
    sim: Sim,
    /// Stamps are `base_ns + sim time`; the base is in the past, so that stamps stay behind the
    /// wall clock however fast the lockstep runs (a saved state is only resumed if it is not
    /// from the future).
    base_ns: u64,
    rng: rand_chacha::ChaCha8Rng,
    odometry: Publisher<Odometry>,
    planar: Publisher<PlanarScan>,
    vision: Publisher<DoorObservation>,
    estimates: Subscriber<DoorEstimate>,
    observer: Context,
    _contexts: [Context; 3],
    waypoints: Vec<Vector2<f64>>,
    cycle: u64,
    observed: bool,
    /// (sim time, odometry pose) of the previous odometry sample.
    prev: Option<(f64, Pose2)>,
}

/// What one 0.1 s cycle published and got back.
#[derive(Debug, Clone, Copy)]
struct Cycle {
    odom_pose: Pose2,
    stamp_ns: u64,
    /// The true door in the true robot frame at the sample's time.
    door_truth: Pose2,
    estimate: DoorEstimate,
}

impl Rig {
    fn new(ns: &Namespace) -> Rig {
        let world = World::load(testkit::repo().join("deploy/worlds/paper-room.toml")).unwrap();
        let cfg = SimConfig::from_world(&world);
        let sim = Sim::new(world, SEED, &cfg).unwrap();
        let ctx = |name: &str, stage: Stage| {
            Context::new(ns.clone(), name, Some(stage), Shutdown::manual()).unwrap()
        };
        let base = ctx("fake-base", Stage::MotorCommand);
        let scans = ctx("fake-scans", Stage::ScanCorrection);
        let vision = ctx("fake-vision", Stage::DoorVision);
        let observer = Context::new(ns.clone(), "observer", None, Shutdown::manual()).unwrap();
        Rig {
            sim,
            base_ns: clock::now_ns() - 20_000_000_000,
            rng: Sim::auxiliary_rng(SEED, 7),
            odometry: Publisher::new(&base).unwrap(),
            planar: Publisher::new(&scans).unwrap(),
            vision: Publisher::new(&vision).unwrap(),
            estimates: Subscriber::new(&observer).unwrap(),
            observer,
            _contexts: [base, scans, vision],
            // around the cylinders, to a point 1.2 m in front of the exit
            waypoints: vec![Vector2::new(2.0, 2.1), Vector2::new(7.8, 2.45)],
            cycle: 0,
            observed: false,
            prev: None,
        }
    }

    fn ns_at(&self, t_s: f64) -> u64 {
        self.base_ns + (t_s * 1e9).round() as u64
    }

    /// Steers the true robot along the waypoints (the test's own navigator).
    fn steer(&mut self) {
        let p = self.sim.true_pose();
        while self
            .waypoints
            .first()
            .is_some_and(|w| (w - p.position()).norm() < 0.25)
        {
            self.waypoints.remove(0);
        }
        let Some(w) = self.waypoints.first() else {
            self.sim.set_command(0.0, 0.0);
            return;
        };
        let d = w - p.position();
        let err = geometry::wrap_angle(d.y.atan2(d.x) - p.theta);
        let v = if err.abs() < 0.4 { 0.5 } else { 0.05 };
        self.sim.set_command(v, (2.0 * err).clamp(-1.0, 1.0));
    }

    /// A motion-free planar scan (as scan-correction would produce it) from the true laser pose
    /// at sim time `t`, tagged with the odometry pose of that time.
    fn publish_planar(&mut self, t: f64, odom: Pose2) {
        let lc = self.sim.laser().config().clone();
        let laser = self.sim.pose_at(t).compose(&lc.mount_pose());
        let noise = Normal::new(0.0, lc.range_sigma).unwrap();
        let mut ranges = vec![0.0f32; lc.beams];
        for (i, r) in ranges.iter_mut().enumerate() {
            let a = laser.theta + lc.beam_angle_rad(i);
            if let Some(d) = self
                .sim
                .laser()
                .cast(laser.position(), a.cos(), a.sin(), lc.max_range)
            {
                let d = d + noise.sample(&mut self.rng);
                if d > lc.min_range && d < lc.max_range {
                    *r = d as f32;
                }
            }
        }
        let stamp = self.ns_at(t);
        self.planar
            .send(|s| {
                s.header.stamp_ns = stamp;
                s.robot_in_odom = Pose::new(odom.x, odom.y, odom.theta);
                let mount = lc.mount_pose();
                s.laser_in_robot = Pose::new(mount.x, mount.y, mount.theta);
                s.count = ranges.len() as u32;
                s.first_angle_rad = lc.first_angle_deg.to_radians() as f32;
                s.angle_step_rad = lc.step_deg().to_radians() as f32;
                s.max_range_m = lc.max_range as f32;
                s.range_m[..ranges.len()].copy_from_slice(&ranges);
            })
            .unwrap();
    }

    /// The estimate for the odometry sample stamped `stamp_ns`.
    fn estimate_for(&self, stamp_ns: u64) -> DoorEstimate {
        let mut got = None;
        wait_for(&format!("no estimate for odometry {stamp_ns}"), || {
            while let Some(e) = self.estimates.receive().unwrap() {
                if e.payload().header.stamp_ns == stamp_ns {
                    got = Some(*e.payload());
                }
            }
            got.is_some()
        });
        got.unwrap()
    }

    /// 0.1 s: drive, every second a planar scan of the previous odometry time (so the process
    /// must re-express it), the odometry sample, its estimate; the vision fix once, at the
    /// first cycle, stamped at that sample's time. With `alive = false` the process is dead:
    /// inputs are published but nothing is awaited.
    fn step(&mut self, alive: bool) -> Option<Cycle> {
        self.steer();
        self.sim.step(0.1);
        self.cycle += 1;
        if self.cycle.is_multiple_of(10)
            && let Some((t, pose)) = self.prev
        {
            self.publish_planar(t, pose);
        }
        let o = self.sim.odometry();
        let stamp_ns = self.ns_at(o.t_s);
        self.odometry
            .send(|s| {
                s.header.stamp_ns = stamp_ns;
                s.header
                    .stamp(Stage::MotorCommand, TraceEvent::Acquired, stamp_ns);
                s.pose_odom = Pose::new(o.pose.x, o.pose.y, o.pose.theta);
                s.v_mps = o.v;
                s.w_radps = o.w;
                s.battery_v = 12.0;
                s.flags = base_flags::MOTORS_ENABLED;
            })
            .unwrap();
        self.prev = Some((o.t_s, o.pose));
        let door_truth = self.sim.door_in_robot();
        if !alive {
            return None;
        }
        let estimate = self.estimate_for(stamp_ns);
        // The vision fix: two frames' worth (two draws of the error model), since the process
        // starts tracking once two observations agree (`confirm_observations`).
        if !self.observed {
            for _ in 0..2 {
                let Some(obs) = self.sim.observe_door() else {
                    break;
                };
                self.observed = true;
                self.vision
                    .send(|v| {
                        v.header.stamp_ns = stamp_ns;
                        v.door_in_robot = Pose::new(
                            obs.door_in_robot.x,
                            obs.door_in_robot.y,
                            obs.door_in_robot.theta,
                        );
                        v.covariance
                            .copy_from_slice(obs.covariance.transpose().as_slice());
                        v.width_m = 0.9;
                        v.state = DoorState::Open as u8;
                        v.source = DoorSource::Model as u8;
                    })
                    .unwrap();
            }
        }
        Some(Cycle {
            odom_pose: o.pose,
            stamp_ns,
            door_truth,
            estimate,
        })
    }
}

fn door_error(c: &Cycle) -> f64 {
    (pose2(&c.estimate.door_in_robot).position() - c.door_truth.position()).norm()
}

/// Runs the whole approach; returns every cycle.
fn approach(extra: &[&str]) -> Vec<Cycle> {
    let ns = unique_namespace("run");
    let state = tempfile::tempdir().unwrap();
    let mut rig = Rig::new(&ns);
    let _proc = spawn(&ns, state.path(), extra);
    wait_ready(&rig.observer);
    let cycles: Vec<Cycle> = (0..160).map(|_| rig.step(true).unwrap()).collect();
    if std::env::var_os("DR_DEBUG").is_some() {
        for (k, c) in cycles
            .iter()
            .enumerate()
            .filter(|(k, _)| k.is_multiple_of(10))
        {
            eprintln!(
                "{k:3} truth-door {:?} err {:.3} scans {} holes {} reloc {} status {:?} d2 {:.2} pose {:?}",
                c.door_truth,
                door_error(c),
                c.estimate.planar_scans,
                c.estimate.holes_seen,
                c.estimate.relocations,
                c.estimate.status(),
                c.estimate.last_mahalanobis_d2,
                rig.sim.true_pose()
            );
        }
    }
    cycles
}

fn check_trace(c: &Cycle) {
    let h = &c.estimate.header;
    assert_eq!(
        h.find(Stage::MotorCommand, TraceEvent::Acquired),
        Some(c.stamp_ns)
    );
    let rx = h.find(Stage::DoorRelocation, TraceEvent::Received).unwrap();
    let tx = h
        .find(Stage::DoorRelocation, TraceEvent::Published)
        .unwrap();
    assert!(h.find(Stage::MotorCommand, TraceEvent::Published).unwrap() <= rx && rx <= tx);
}

#[test]
fn relocation_pulls_the_estimate_onto_the_door_and_no_relocation_does_not() {
    let with = approach(&[]);
    let without = approach(&["--no-relocation"]);
    for run in [&with, &without] {
        for c in run {
            check_trace(c);
            assert!(c.estimate.validate().is_ok());
            assert_eq!(pose2(&c.estimate.robot_in_odom), c.odom_pose);
        }
        // the vision fix is taken at the end of cycle 1: cycle 1's estimate has no door yet
        assert_eq!(run[0].estimate.status(), Some(DoorStatus::Unknown));
        assert_eq!(run[1].estimate.status(), Some(DoorStatus::Predicted));
        assert_eq!(run[1].estimate.last_mahalanobis_d2, f64::MAX);
    }
    let (w, wo) = (with.last().unwrap(), without.last().unwrap());
    let drift = (w.odom_pose.position() - without.last().unwrap().odom_pose.position()).norm();
    assert!(drift < 1e-9, "both runs must see the same odometry");
    eprintln!(
        "after {:.1} s: relocation {} of {} planar scans ({} holes), door error {:.3} m, d2 {:.2}; \
         without: {} scans, door error {:.3} m",
        with.len() as f64 * 0.1,
        w.estimate.relocations,
        w.estimate.planar_scans,
        w.estimate.holes_seen,
        door_error(w),
        w.estimate.last_mahalanobis_d2,
        wo.estimate.planar_scans,
        door_error(wo),
    );
    assert!(w.estimate.relocations >= 3, "{:?}", w.estimate);
    assert_eq!(w.estimate.status(), Some(DoorStatus::Open));
    assert!(w.estimate.last_mahalanobis_d2 <= 11.35);
    assert!(
        door_error(w) < 0.12,
        "door error with relocation {}",
        door_error(w)
    );
    assert_eq!(wo.estimate.relocations, 0);
    assert!(wo.estimate.planar_scans >= 10);
    assert_eq!(wo.estimate.status(), Some(DoorStatus::Predicted));
    assert!(
        door_error(wo) > door_error(w),
        "relocation must beat dead reckoning: {} vs {}",
        door_error(w),
        door_error(wo)
    );
}

/// SIGKILL after a few relocations, five odometry samples the dead process never sees, a
/// restart: the first estimate is the last one predicted through the odometry in between.
#[test]
fn restart_after_sigkill_continues_the_estimate() {
    let ns = unique_namespace("kill");
    let state = tempfile::tempdir().unwrap();
    let mut rig = Rig::new(&ns);
    let mut proc = spawn(&ns, state.path(), &[]);
    wait_ready(&rig.observer);
    let mut last = None;
    for _ in 0..95 {
        last = rig.step(true);
    }
    let before = last.unwrap();
    assert!(before.estimate.relocations >= 2, "{:?}", before.estimate);
    proc.0.kill().unwrap(); // SIGKILL
    proc.0.wait().unwrap();
    for _ in 0..5 {
        rig.step(false);
    }
    let _proc = spawn(&ns, state.path(), &[]);
    wait_ready(&rig.observer);
    let after = rig.step(true).unwrap();

    // what a process that never died would have: the last estimate, predicted through the
    // odometry increment from its pose to the new one
    let u = before.odom_pose.relative(&after.odom_pose);
    let expect = u.inverse().compose(&pose2(&before.estimate.door_in_robot));
    let got = pose2(&after.estimate.door_in_robot);
    eprintln!(
        "restart: expected {expect:?}, got {got:?}, moved {:.2} m while dead",
        u.position().norm()
    );
    assert!(
        u.position().norm() > 0.1,
        "the robot must move while the process is dead"
    );
    assert!(
        got.difference(&expect).amax() < 1e-6,
        "{got:?} vs {expect:?}"
    );
    assert_eq!(after.estimate.status(), before.estimate.status());
    assert_eq!(after.estimate.relocations, before.estimate.relocations);
    assert_eq!(after.estimate.planar_scans, before.estimate.planar_scans);
    assert!(after.estimate.header.seq > before.estimate.header.seq);
    // and it keeps relocating
    let mut end = after;
    for _ in 0..30 {
        end = rig.step(true).unwrap();
    }
    assert!(end.estimate.relocations > after.estimate.relocations);
}

/// Invalid samples are counted and skipped; SIGTERM then ends the process with 0.
#[test]
fn bad_input_is_counted_and_sigterm_exits_zero() {
    let ns = unique_namespace("term");
    let state = tempfile::tempdir().unwrap();
    let mut rig = Rig::new(&ns);
    let beats = Subscriber::<Heartbeat>::new(&rig.observer).unwrap();
    let mut proc = spawn(&ns, state.path(), &[]);
    wait_ready(&rig.observer);
    rig.odometry
        .send(|s| s.pose_odom.theta_rad = f64::NAN)
        .unwrap();
    rig.planar.send(|s| s.count = 5000).unwrap();
    for _ in 0..3 {
        rig.step(true).unwrap();
    }
    wait_for("no heartbeat counting the bad input", || {
        let mut seen = false;
        while let Some(hb) = beats.receive().unwrap() {
            let hb = hb.payload();
            seen |= hb.process_name() == "door-relocation"
                && hb.counters().any(|(n, v)| n == "bad_input" && v >= 2);
        }
        seen
    });
    // odometry stopped: the missed deadline is reported
    wait_for("no heartbeat reporting the missed deadline", || {
        let mut seen = false;
        while let Some(hb) = beats.receive().unwrap() {
            let hb = hb.payload();
            seen |= hb.process_name() == "door-relocation"
                && hb.state() == Some(ProcessState::Degraded)
                && hb.counters().any(|(n, v)| n == "missed_deadlines" && v > 0);
        }
        seen
    });
    // The vision fix saved the state already; with the odometry stopped nothing saves it again
    // but the shutdown.
    let file = state
        .path()
        .join(ns.as_str())
        .join("door-relocation")
        .join(door_relocation::STATE_KEY);
    std::fs::remove_file(&file).unwrap();
    let pid = nix::unistd::Pid::from_raw(proc.0.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = proc.0.try_wait().unwrap() {
            break s;
        }
        assert!(start.elapsed() < WATCHDOG, "did not exit on SIGTERM");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(status.code(), Some(0));
    // the state was saved on the way out
    let saved = runtime::state::JsonState::new(
        runtime::state::StateStore::at(file.parent().unwrap()),
        door_relocation::STATE_KEY,
        door_relocation::STATE_FORMAT,
        "",
    )
    .load::<door_relocation::Saved>()
    .expect("no state saved at the shutdown")
    .unwrap();
    assert_eq!(saved.planar_scans, 0);
}

#[test]
fn check_config_accepts_the_deploy_file_and_rejects_bad_ones() {
    let bin = env!("CARGO_BIN_EXE_door-relocation");
    testkit::check_config_accepts_the_deploy_file::<door_relocation::Config>(
        bin,
        "door-relocation.toml",
    );
    let file = testkit::deploy("config/door-relocation.toml");
    let out = Command::new(bin)
        .arg("--config")
        .arg(&file)
        .args(["--check-config", "--no-relocation"])
        .output()
        .unwrap();
    assert!(
        String::from_utf8(out.stdout)
            .unwrap()
            .contains("no_relocation = true")
    );
    for (text, needle) in [
        ("[relocation]\ngate_probability = 0.5\n", "gate_probability"),
        ("save_perod_ms = 3\n", "unknown field"),
        // The mount comes with each scan now (scan-correction's): an old file says so.
        ("[mount]\nx_m = 0.15\n", "unknown field `mount`"),
        ("odometry_deadline_ms = 0\n", "odometry_deadline_ms"),
        // Milliseconds times 10^6 must not overflow the nanosecond clock.
        (
            "max_observation_age_ms = 9000000000000000000\n",
            "max_observation_age_ms",
        ),
        ("max_planar_age_ms = 60001\n", "max_planar_age_ms"),
    ] {
        testkit::bad_config_is_one_line(bin, text, &[needle, "bad.toml"]);
    }
}

/// Not a check but a figure, so not in the suite: what one atomic state save costs (JSON +
/// write + rename), in the default state folder's file system and in /dev/shm (tmpfs).
/// `cargo test --release -p door-relocation --test relocation -- --ignored --nocapture state_save_cost`
#[test]
#[ignore]
fn state_save_cost() {
    let ns = unique_namespace("save");
    let mut r = door_relocation::Relocator::new(&door_relocation::Config {
        confirm_observations: 1,
        ..door_relocation::Config::default()
    })
    .unwrap();
    r.on_odometry(1, &Odometry::boxed_zeroed()).unwrap();
    r.observe(&stages::door_relocation::Observation {
        stamp_ns: 1,
        door_in_robot: Pose2::new(3.0, 0.1, 0.0),
        covariance: geometry::Matrix3::identity() * 0.01,
        width_m: 0.9,
    })
    .unwrap();
    let saved = r.saved().unwrap();
    for root in [std::env::temp_dir(), PathBuf::from("/dev/shm")] {
        let Ok(dir) = tempfile::tempdir_in(&root) else {
            continue;
        };
        let store = runtime::state::StateStore::at(dir.path().join(ns.as_str()));
        let mut state = runtime::state::JsonState::new(
            store.clone(),
            door_relocation::STATE_KEY,
            door_relocation::STATE_FORMAT,
            "",
        );
        let mut us = Vec::new();
        for _ in 0..200 {
            let t = Instant::now();
            state.save(&saved);
            us.push(t.elapsed().as_secs_f64() * 1e6);
        }
        us.sort_by(f64::total_cmp);
        eprintln!(
            "state save in {}: median {:.0} us, p99 {:.0} us ({} bytes)",
            root.display(),
            us[100],
            us[197],
            store.load(door_relocation::STATE_KEY).unwrap().len()
        );
        assert_eq!(state.errors, 0);
        assert_eq!(
            state.load::<door_relocation::Saved>(),
            Some(Ok(saved.clone()))
        );
    }
}
