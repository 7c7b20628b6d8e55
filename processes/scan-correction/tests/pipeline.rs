//! End-to-end tests of the `scan-correction` binary: each test starts it in a namespace of its
//! own, plays the laser and the base from this process with scans and odometry from `sim`
//! (the paper room, the robot turning while it drives), and reads what it publishes.
//!
//! They prove that
//! - every scan gives one `scan/sectors` sample and every 10th one a `scan/planar`, each with
//!   the scan's trace carried on plus the stage's own `received` / `published` stamps, stamped
//!   at the corrected scan's reference time, with the odometry pose at that time;
//! - the points are where the room's walls are (checked against the simulator's true pose),
//!   while the same beams uncorrected are not: the correction does its job in the process;
//! - without odometry nothing is published and the heartbeat says why;
//! - `--check-config` accepts the deploy file and rejects a bad one with one line;
//! - SIGTERM ends the process with exit code 0.
//!
//! No wall-clock maximum is asserted: every wait is a generous watchdog.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use geometry::{Pose2, Vector2};
use ipc_types::*;
use runtime::{Context, Namespace, Publisher, Shutdown, Subscriber, clock, topic_ports};
use sim::{OdometryConfig, Sim, SimConfig, World, point_segment_distance_sq};
use stages::poses::pose2;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const WATCHDOG: Duration = Duration::from_secs(30);

/// The simulated laser's mount (x, y m, theta deg), off the 0.15 m default so that the process
/// must take it from its config file (written with it by [`spawn`]) into every sample.
const MOUNT: [f64; 3] = [0.25, 0.04, 3.0];

fn unique_namespace(tag: &str) -> Namespace {
    testkit::unique_namespace("sc", tag)
}

struct Proc {
    child: Child,
    _state: tempfile::TempDir,
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts scan-correction with the deploy config, its `[mount]` set to [`MOUNT`].
fn spawn(ns: &Namespace) -> Proc {
    let state = tempfile::tempdir().unwrap();
    let shipped =
        std::fs::read_to_string(testkit::repo().join("deploy/config/scan-correction.toml"))
            .unwrap();
    let default_mount = "[mount]\nx_m = 0.15\ny_m = 0.0\ntheta_rad = 0.0\n";
    assert!(
        shipped.contains(default_mount),
        "the deploy file's [mount] changed"
    );
    let mount = format!(
        "[mount]\nx_m = {}\ny_m = {}\ntheta_rad = {}\n",
        MOUNT[0],
        MOUNT[1],
        MOUNT[2].to_radians()
    );
    let config = state.path().join("scan-correction.toml");
    std::fs::write(&config, shipped.replace(default_mount, &mount)).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_scan-correction"))
        .args(["--namespace", ns.as_str(), "--config"])
        .arg(&config)
        .env(runtime::state::ENV, state.path())
        .stdin(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    Proc {
        child,
        _state: state,
    }
}

fn wait_for(what: &str, done: impl FnMut() -> bool) {
    testkit::wait_for(what, WATCHDOG, done)
}

fn wait_subscribed<T: Topic>(ctx: &Context) {
    wait_for(
        &format!("scan-correction never subscribed to {}", T::SERVICE),
        || {
            topic_ports::<T>(ctx)
                .unwrap()
                .is_some_and(|(_, subs)| subs > 0)
        },
    );
}

/// The test's stand-ins for lidar-stream and motor-command, driven by a simulator.
struct Rig {
    sim: Sim,
    base_ns: u64,
    lidar: Publisher<LidarScan>,
    odometry: Publisher<Odometry>,
    acquired_ns: Vec<u64>,
    _contexts: (Context, Context),
}

impl Rig {
    fn new(ns: &Namespace) -> Rig {
        let world = World::load(testkit::repo().join("deploy/worlds/paper-room.toml")).unwrap();
        let mut cfg = SimConfig::from_world(&world);
        // Exact odometry and no spurious returns, so the geometry check can be tight: what it
        // tests is the correction, not the simulator's noise.
        cfg.odometry = OdometryConfig::perfect();
        cfg.lidar.spurious_rate = 0.0;
        cfg.lidar.mount = MOUNT;
        cfg.lidar.range_sigma = 0.01;
        let mut sim = Sim::new(world, 7, &cfg).unwrap();
        // Stamps are `base_ns + t`: start late enough that a scan's first beam is after t = 0.
        sim.step(0.5);
        let lidar_ctx = Context::new(
            ns.clone(),
            "fake-lidar",
            Some(Stage::LidarStream),
            Shutdown::manual(),
        )
        .unwrap();
        let base_ctx = Context::new(
            ns.clone(),
            "fake-base",
            Some(Stage::MotorCommand),
            Shutdown::manual(),
        )
        .unwrap();
        Rig {
            sim,
            base_ns: clock::now_ns(),
            lidar: Publisher::new(&lidar_ctx).unwrap(),
            odometry: Publisher::new(&base_ctx).unwrap(),
            acquired_ns: Vec::new(),
            _contexts: (lidar_ctx, base_ctx),
        }
    }

    fn ns_at(&self, t_s: f64) -> u64 {
        self.base_ns + (t_s * 1e9).round() as u64
    }

    fn beam_dt_ns(&self) -> u32 {
        (self.sim.laser().config().beam_dt_s() * 1e9).round() as u32
    }

    fn publish_odometry(&mut self) {
        let o = self.sim.odometry();
        let stamp = self.ns_at(o.t_s);
        self.odometry
            .send(|s| {
                s.header.stamp_ns = stamp;
                s.pose_odom = Pose::new(o.pose.x, o.pose.y, o.pose.theta);
                s.v_mps = o.v;
                s.w_radps = o.w;
                s.battery_v = 12.5;
                s.flags = base_flags::MOTORS_ENABLED;
            })
            .unwrap();
    }

    /// 0.1 s of simulated time with two odometry samples, then the scan whose last beam was
    /// 30 ms before the newest odometry sample (so the process interpolates). Returns the scan's
    /// reference time (its last beam) in sim seconds.
    fn cycle(&mut self, with_odometry: bool) -> f64 {
        for _ in 0..2 {
            self.sim.step(0.05);
            if with_odometry {
                self.publish_odometry();
            }
        }
        let lc = self.sim.laser().config().clone();
        let t_ref = self.sim.now() - 0.03;
        let t0 = t_ref - lc.scan_duration_s();
        let ranges = self.sim.scan(t0);
        let stamp = self.ns_at(t0);
        let acquired = self.ns_at(t_ref);
        let beam_dt_ns = self.beam_dt_ns();
        self.lidar
            .send(|s| {
                s.header.stamp_ns = stamp;
                s.header
                    .stamp(Stage::LidarStream, TraceEvent::Acquired, acquired);
                s.count = ranges.len() as u32;
                s.beam_dt_ns = beam_dt_ns;
                s.scan_period_ns = (lc.scan_period_s * 1e9) as u32;
                s.first_angle_rad = lc.first_angle_deg.to_radians() as f32;
                s.angle_step_rad = lc.step_deg().to_radians() as f32;
                s.min_range_m = lc.min_range as f32;
                s.max_range_m = lc.max_range as f32;
                for (r, v) in s.range_m.iter_mut().zip(&ranges) {
                    *r = *v as f32;
                }
            })
            .unwrap();
        self.acquired_ns.push(acquired);
        t_ref
    }

    /// Distance from a world point to the nearest obstacle of the room.
    fn distance_to_room(&self, p: Vector2<f64>) -> f64 {
        let o = self.sim.world().obstacles();
        let seg = o
            .segments
            .iter()
            .map(|s| point_segment_distance_sq(p, s.a, s.b).sqrt());
        let circ = o
            .circles
            .iter()
            .map(|c| ((p - c.center).norm() - c.radius).abs());
        seg.chain(circ).fold(f64::INFINITY, f64::min)
    }

    /// The laser in the world at sim time `t` (true pose).
    fn laser_in_world(&self, t: f64) -> Pose2 {
        self.sim
            .pose_at(t)
            .compose(&self.sim.laser().config().mount_pose())
    }
}

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p) as usize]
}

fn receive_one<T: Topic + Copy>(sub: &Subscriber<T>, what: &str) -> T {
    let mut got = None;
    wait_for(what, || {
        got = sub.receive().unwrap().map(|s| *s.payload());
        got.is_some()
    });
    got.unwrap()
}

/// The main end-to-end test: 30 scans while the robot drives and turns at up to 0.6 rad/s.
#[test]
fn corrects_integrates_and_traces_every_scan() {
    let ns = unique_namespace("pipe");
    let ctx = Context::new(ns.clone(), "observer", None, Shutdown::manual()).unwrap();
    let sectors = Subscriber::<SectorScan>::new(&ctx).unwrap();
    let planar = Subscriber::<PlanarScan>::new(&ctx).unwrap();
    let mut rig = Rig::new(&ns);
    let _proc = spawn(&ns);
    wait_subscribed::<LidarScan>(&ctx);
    wait_subscribed::<Odometry>(&ctx);

    rig.sim.set_command(0.15, 0.6);
    let beams = rig.sim.laser().config().beams;
    let mut planar_seen = Vec::new();
    let (mut corrected_err, mut raw_err, mut sector_err) = (Vec::new(), Vec::new(), Vec::new());
    let mut stage_us = Vec::new();
    for k in 0..30 {
        let t_ref = rig.cycle(true);
        let s = receive_one(&sectors, &format!("scan/sectors for scan {k}"));
        // Trace: the scan's stamps carried on, then the stage's own, in order.
        let h = &s.header;
        assert_eq!(
            h.find(Stage::LidarStream, TraceEvent::Acquired),
            Some(rig.acquired_ns[k])
        );
        let lidar_pub = h.find(Stage::LidarStream, TraceEvent::Published).unwrap();
        let rx = h.find(Stage::ScanCorrection, TraceEvent::Received).unwrap();
        let tx = h
            .find(Stage::ScanCorrection, TraceEvent::Published)
            .unwrap();
        assert!(lidar_pub <= rx && rx <= tx, "{:?}", h.stamps());
        stage_us.push((tx - rx) as f64 * 1e-3);
        assert_eq!(h.stamps().len(), 4);
        // Stamped at the reference time, the last beam; with the pose at that time.
        // (the device's beam period is whole nanoseconds: 480 ns short of the sim's 75 ms span)
        let scan_stamp = rig.ns_at(t_ref - rig.sim.laser().config().scan_duration_s());
        let expect = scan_stamp + (beams as u64 - 1) * u64::from(rig.beam_dt_ns());
        assert!(
            h.stamp_ns.abs_diff(expect) <= 2,
            "scan {k}: {} vs {expect}",
            h.stamp_ns
        );
        let odom_truth = rig
            .sim
            .world()
            .robot()
            .start
            .relative(&rig.sim.pose_at(t_ref));
        let p = pose2(&s.robot_in_odom);
        assert!(
            p.difference(&odom_truth).amax() < 5e-3,
            "scan {k}: {p:?} vs {odom_truth:?}"
        );
        // The mount the points are in: scan-correction's config, set to the simulated robot's.
        let mount = rig.sim.laser().config().mount_pose();
        let named = pose2(&s.laser_in_robot);
        assert!(
            named.difference(&mount).amax() < 1e-12,
            "{named:?} vs {mount:?}"
        );
        assert_eq!(s.sectors, 72);
        assert_eq!(s.scans as usize, (k + 1).min(10));
        assert!(s.count > 30, "scan {k}: only {} sector points", s.count);
        let laser = rig.laser_in_world(t_ref);
        for q in s.points() {
            let w = laser.transform_point(Vector2::new(q.x_m.into(), q.y_m.into()));
            sector_err.push(rig.distance_to_room(w));
        }

        if (k + 1) % 10 == 0 {
            let pl = receive_one(&planar, &format!("scan/planar after scan {k}"));
            assert_eq!(pl.header.stamp_ns, h.stamp_ns);
            assert_eq!(pl.header.seq, planar_seen.len() as u64);
            assert_eq!(
                pl.header.find(Stage::LidarStream, TraceEvent::Acquired),
                Some(rig.acquired_ns[k])
            );
            assert!(
                pl.header
                    .find(Stage::ScanCorrection, TraceEvent::Received)
                    .is_some()
            );
            assert!(
                pl.header
                    .find(Stage::ScanCorrection, TraceEvent::Published)
                    .is_some()
            );
            assert_eq!(pl.robot_in_odom, s.robot_in_odom);
            assert_eq!(pl.laser_in_robot, s.laser_in_robot);
            assert_eq!(pl.count as usize, beams);
            for (i, &r) in pl.ranges().iter().enumerate() {
                if r > 0.0 {
                    let a = f64::from(pl.first_angle_rad) + i as f64 * f64::from(pl.angle_step_rad);
                    let w = laser.transform_point(Vector2::new(
                        f64::from(r) * a.cos(),
                        f64::from(r) * a.sin(),
                    ));
                    corrected_err.push(rig.distance_to_room(w));
                }
            }
            planar_seen.push(pl);
        } else {
            assert!(planar.receive().unwrap().is_none(), "planar after scan {k}");
        }
    }
    // The same beams taken as if measured at once from the reference pose (no correction),
    // for the last scan: the turn smears them by decimetres at range.
    {
        let lc = rig.sim.laser().config().clone();
        let mut probe = rig.sim.clone();
        let t_ref = probe.now() - 0.03;
        let ranges = probe.scan(t_ref - lc.scan_duration_s());
        let laser = rig.laser_in_world(t_ref);
        for (i, &r) in ranges.iter().enumerate() {
            if r > 0.0 {
                let a = lc.beam_angle_rad(i);
                raw_err.push(rig.distance_to_room(
                    laser.transform_point(Vector2::new(r * a.cos(), r * a.sin())),
                ));
            }
        }
    }
    assert_eq!(planar_seen.len(), 3);
    let c90 = percentile(corrected_err.clone(), 0.9);
    let r90 = percentile(raw_err.clone(), 0.9);
    let s90 = percentile(sector_err.clone(), 0.9);
    eprintln!(
        "p90 distance to the room: corrected planar {c90:.4} m ({} points), uncorrected {r90:.4} m, sectors {s90:.4} m",
        corrected_err.len()
    );
    // a figure for the profile, not an assertion: received -> published inside the process
    eprintln!(
        "scan-correction stage time (trace received -> published): median {:.0} us, max {:.0} us",
        percentile(stage_us.clone(), 0.5),
        percentile(stage_us, 1.0)
    );
    assert!(c90 < 0.03, "corrected planar p90 {c90}");
    assert!(s90 < 0.05, "sector points p90 {s90}");
    assert!(
        r90 > 2.0 * c90 && r90 > 0.03,
        "uncorrected p90 {r90} vs {c90}"
    );
}

/// Without odometry nothing is published, and the heartbeat says degraded with the counter.
#[test]
fn no_odometry_no_output_and_degraded() {
    let ns = unique_namespace("noodom");
    let ctx = Context::new(ns.clone(), "observer", None, Shutdown::manual()).unwrap();
    let sectors = Subscriber::<SectorScan>::new(&ctx).unwrap();
    let beats = Subscriber::<Heartbeat>::new(&ctx).unwrap();
    let mut rig = Rig::new(&ns);
    let _proc = spawn(&ns);
    wait_subscribed::<LidarScan>(&ctx);
    let mut seen = false;
    let start = Instant::now();
    while !seen {
        assert!(start.elapsed() < WATCHDOG, "no degraded heartbeat");
        rig.cycle(false);
        std::thread::sleep(Duration::from_millis(20));
        while let Some(hb) = beats.receive().unwrap() {
            let hb = hb.payload();
            if hb.process_name() == "scan-correction"
                && hb.state() == Some(ProcessState::Degraded)
                && hb.counters().any(|(n, v)| n == "no_odometry" && v > 0)
            {
                seen = true;
            }
        }
    }
    assert!(sectors.receive().unwrap().is_none());
}

#[test]
fn check_config_accepts_the_deploy_file_and_rejects_bad_ones() {
    let bin = env!("CARGO_BIN_EXE_scan-correction");
    testkit::check_config_accepts_the_deploy_file::<scan_correction::Config>(
        bin,
        "scan-correction.toml",
    );
    for (text, needle) in [
        ("planar_every = 0\n", "planar_every"),
        ("planar_evry = 3\n", "unknown field"),
        (
            "[integration]\nsectors = 720\nscans = 10\n",
            "integration.sectors",
        ),
    ] {
        testkit::bad_config_is_one_line(bin, text, &[needle, "bad.toml"]);
    }
}

/// No scan at all: the missed deadline shows in the heartbeat; then SIGTERM ends it with 0.
#[test]
fn missed_deadline_is_reported_and_sigterm_exits_zero() {
    let ns = unique_namespace("term");
    let ctx = Context::new(ns.clone(), "observer", None, Shutdown::manual()).unwrap();
    let beats = Subscriber::<Heartbeat>::new(&ctx).unwrap();
    let mut proc = spawn(&ns);
    wait_subscribed::<LidarScan>(&ctx);
    wait_for("no heartbeat reporting the missed deadline", || {
        let mut seen = false;
        while let Some(hb) = beats.receive().unwrap() {
            let hb = hb.payload();
            seen |= hb.process_name() == "scan-correction"
                && hb.state() == Some(ProcessState::Degraded)
                && hb.reason_text().contains("lidar/scan")
                && hb.counters().any(|(n, v)| n == "missed_deadlines" && v > 0);
        }
        seen
    });
    let pid = nix::unistd::Pid::from_raw(proc.child.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = proc.child.try_wait().unwrap() {
            break s;
        }
        assert!(start.elapsed() < WATCHDOG, "did not exit on SIGTERM");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(status.code(), Some(0));
}
