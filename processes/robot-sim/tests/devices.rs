//! robot-sim seen from the host side of its serial lines, through the same codecs the drivers
//! use: a full `MD` scan matches the world geometry, and the P2OS handshake, `VEL` and the SIP
//! odometry move together with the ground truth. Each test runs its own robot-sim in its own
//! namespace and run folder.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::GroundTruth;
use protocols::p2os::{self, HostDecoder, ServerPacket};
use protocols::scip::{self, Command, RangeEncoding, Reply, ReplyDecoder, ScanMode, ScanRequest};
use runtime::{Context, Namespace, Shutdown, Subscriber};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process};
use std::time::{Duration, Instant};

const WATCHDOG: Duration = Duration::from_secs(30);

struct RobotSim {
    child: Child,
    dir: tempfile::TempDir,
    ns: Namespace,
}

impl RobotSim {
    fn start(tag: &str, extra: &[&str]) -> RobotSim {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .subsec_nanos();
        let ns = Namespace::new(&format!("t-{tag}-{}-{nanos}", std::process::id())).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let world =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds/paper-room.toml");
        let child = Process::new(env!("CARGO_BIN_EXE_robot-sim"))
            .arg("--world")
            .arg(&world)
            .arg("--run-dir")
            .arg(dir.path())
            .args(["--namespace", ns.as_str(), "--seed", "7"])
            .args(extra)
            .spawn()
            .unwrap();
        let sim = RobotSim { child, dir, ns };
        let t = Instant::now();
        while !(sim.link("lidar").exists() && sim.link("base").exists()) {
            assert!(t.elapsed() < WATCHDOG, "robot-sim never created its links");
            std::thread::sleep(Duration::from_millis(20));
        }
        sim
    }

    fn link(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn open(&self, name: &str) -> Box<dyn serialport::SerialPort> {
        serialport::new(self.link(name).to_string_lossy(), 115_200)
            .timeout(Duration::from_millis(50))
            .open()
            .unwrap()
    }
}

impl Drop for RobotSim {
    fn drop(&mut self) {
        let _ = nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(self.child.id() as i32),
            nix::sys::signal::Signal::SIGTERM,
        );
        let _ = self.child.wait();
    }
}

fn read_some(port: &mut dyn serialport::SerialPort, buf: &mut [u8]) -> usize {
    match port.read(buf) {
        Ok(n) => n,
        Err(e) if e.kind() == std::io::ErrorKind::TimedOut => 0,
        Err(e) => panic!("reading the port: {e}"),
    }
}

/// Sends a command and tells the (checked) decoder to expect its reply.
fn send(port: &mut dyn serialport::SerialPort, decoder: &mut ReplyDecoder, command: Command) {
    let request = scip::Request::new(command);
    decoder.expect(&request);
    port.write_all(&request.encode().unwrap()).unwrap();
}

/// Reads replies until `want` accepts one.
fn reply_where(
    port: &mut dyn serialport::SerialPort,
    decoder: &mut ReplyDecoder,
    mut want: impl FnMut(&Reply) -> bool,
) -> Reply {
    let t = Instant::now();
    let mut buf = [0u8; 4096];
    loop {
        while let Some(r) = decoder.next_reply() {
            let r = r.expect("a clean line must decode without error");
            if want(&r) {
                return r;
            }
        }
        assert!(t.elapsed() < WATCHDOG, "no matching reply");
        let n = read_some(port, &mut buf);
        decoder.push(&buf[..n]);
    }
}

/// With the robot standing at the paper-room start (0.7, 0.6, 10 deg; laser 0.15 m ahead), the
/// beams looking down at the wall y = 0 read the analytic distance, and the scan is complete.
#[test]
fn md_scan_matches_the_world_geometry() {
    let sim = RobotSim::start("scip", &[]);
    let mut port = sim.open("lidar");
    let mut decoder = ReplyDecoder::new();
    send(&mut *port, &mut decoder, Command::LaserOff);
    reply_where(&mut *port, &mut decoder, |r| {
        matches!(r, Reply::Status { .. })
    });
    send(&mut *port, &mut decoder, Command::Parameters);
    let Reply::Parameters { params, .. } = reply_where(&mut *port, &mut decoder, |r| {
        matches!(r, Reply::Parameters { .. })
    }) else {
        unreachable!()
    };
    assert_eq!(
        (params.first_step, params.last_step, params.front_step),
        (0, 1080, 540)
    );
    assert_eq!(
        (
            params.steps_per_revolution,
            params.scan_rpm,
            params.max_range_mm
        ),
        (1440, 600, 6500)
    );

    let md = Command::Scan(ScanRequest {
        encoding: RangeEncoding::ThreeChar,
        start_step: 0,
        end_step: 1080,
        cluster: 1,
        mode: ScanMode::Continuous {
            scan_interval: 0,
            scans: 2,
        },
    });
    send(&mut *port, &mut decoder, md);
    let Reply::Scan(scan) = reply_where(&mut *port, &mut decoder, |r| matches!(r, Reply::Scan(_)))
    else {
        unreachable!()
    };
    assert_eq!(scan.ranges_mm.len(), 1081);

    let step = std::f64::consts::TAU / f64::from(params.steps_per_revolution);
    let (th, ly) = (10f64.to_radians(), 0.6 + 0.15 * 10f64.to_radians().sin());
    let (mut checked, mut close) = (0, 0);
    for (i, &mm) in scan.ranges_mm.iter().enumerate() {
        let world_angle = th + (i as f64 - f64::from(params.front_step)) * step;
        // Beams between -120 and -60 degrees in the world hit the wall y = 0 near x = 1 m.
        if (-120f64.to_radians()..-60f64.to_radians()).contains(&world_angle) {
            let expected = ly / -world_angle.sin();
            checked += 1;
            if (f64::from(mm) / 1000.0 - expected).abs() < 0.1 {
                close += 1;
            }
        }
    }
    assert!(checked > 200, "{checked} beams checked");
    assert!(
        close as f64 >= 0.98 * checked as f64,
        "{close} of {checked} beams match the wall"
    );
    // Ahead along x the far wall of the next room is out of range or the exit wall: never short.
    let ahead = scan.ranges_mm[540 - 40] as f64 / 1000.0;
    assert!(ahead == 0.0 || ahead > 2.0, "beam ahead reads {ahead} m");
}

fn wait_packet(
    port: &mut dyn serialport::SerialPort,
    decoder: &mut HostDecoder,
    mut want: impl FnMut(&ServerPacket) -> bool,
) -> ServerPacket {
    let t = Instant::now();
    let mut buf = [0u8; 1024];
    loop {
        while let Some(p) = decoder.next_packet() {
            let p = p.expect("a clean line must decode without error");
            if want(&p) {
                return p;
            }
        }
        assert!(t.elapsed() < WATCHDOG, "no matching packet");
        let n = read_some(port, &mut buf);
        decoder.push(&buf[..n]);
    }
}

/// SYNC0/1/2 (with the robot's name), OPEN, ENABLE, then VEL 300: the SIP odometry and the
/// ground truth both move forward about as far.
#[test]
fn p2os_handshake_vel_and_sip_odometry() {
    let sim = RobotSim::start("p2os", &[]);
    let ctx = Context::new(sim.ns.clone(), "test", None, Shutdown::manual()).unwrap();
    let truth = Subscriber::<GroundTruth>::new(&ctx).unwrap();
    let mut port = sim.open("base");
    let mut decoder = HostDecoder::new();
    for (step, cmd) in [p2os::Command::Sync0, p2os::Command::Sync1]
        .into_iter()
        .enumerate()
    {
        port.write_all(&cmd.encode().unwrap()).unwrap();
        let echo = wait_packet(&mut *port, &mut decoder, |p| {
            matches!(p, ServerPacket::SyncEcho(_))
        });
        assert_eq!(echo, ServerPacket::SyncEcho(step as u8));
    }
    port.write_all(&p2os::Command::Sync2.encode().unwrap())
        .unwrap();
    let ServerPacket::Identity(id) = wait_packet(&mut *port, &mut decoder, |p| {
        matches!(p, ServerPacket::Identity(_))
    }) else {
        unreachable!()
    };
    assert_eq!(id.class, "Pioneer");
    for cmd in [p2os::Command::Open, p2os::Command::Enable(true)] {
        port.write_all(&cmd.encode().unwrap()).unwrap();
    }
    let first = |d: &mut HostDecoder, port: &mut dyn serialport::SerialPort| match wait_packet(
        port,
        d,
        |p| matches!(p, ServerPacket::Sip(_)),
    ) {
        ServerPacket::Sip(s) => s,
        _ => unreachable!(),
    };
    let start_sip = first(&mut decoder, &mut *port);
    let start_truth = loop {
        if let Some(g) = truth.latest().unwrap() {
            break *g.payload();
        }
        std::thread::sleep(Duration::from_millis(20));
    };

    // Drive 1 s at 0.3 m/s, keeping the base's watchdog fed.
    let t = Instant::now();
    while t.elapsed() < Duration::from_millis(1000) {
        port.write_all(&p2os::Command::Vel(300).encode().unwrap())
            .unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    port.write_all(&p2os::Command::Vel(0).encode().unwrap())
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    port.clear(serialport::ClearBuffer::Input).unwrap();
    let mut fresh = HostDecoder::new();
    let end_sip = first(&mut fresh, &mut *port);
    let end_truth = *truth.latest().unwrap().expect("ground truth").payload();

    let odom_m = f64::from(p2os::position_delta_mm(start_sip.x_mm, end_sip.x_mm)).hypot(f64::from(
        p2os::position_delta_mm(start_sip.y_mm, end_sip.y_mm),
    )) / 1000.0;
    let truth_m = (end_truth.robot_in_world.x_m - start_truth.robot_in_world.x_m)
        .hypot(end_truth.robot_in_world.y_m - start_truth.robot_in_world.y_m);
    // 1 s at 0.3 m/s with the base's acceleration ramp: somewhat under 0.3 m.
    assert!((0.1..0.4).contains(&truth_m), "truth moved {truth_m} m");
    assert!(
        (odom_m - truth_m).abs() < 0.03,
        "odometry {odom_m} m vs truth {truth_m} m"
    );
    assert!(end_sip.motors_enabled());
}

/// Unplugging removes the link; the device comes back at the same path on a new terminal.
#[test]
fn unplug_and_replug_a_device() {
    let sim = RobotSim::start("unplug", &["--unplug", "lidar@0.5+1"]);
    let t = Instant::now();
    while sim.link("lidar").exists() {
        assert!(t.elapsed() < WATCHDOG, "the lidar was never unplugged");
        std::thread::sleep(Duration::from_millis(10));
    }
    while !sim.link("lidar").exists() {
        assert!(t.elapsed() < WATCHDOG, "the lidar never came back");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(sim.link("base").exists(), "the base stays plugged in");
    // The replugged sensor answers, and starts with its laser off, as after a power cycle.
    let mut port = sim.open("lidar");
    let mut decoder = ReplyDecoder::new();
    send(&mut *port, &mut decoder, Command::State);
    let Reply::State { state, .. } = reply_where(&mut *port, &mut decoder, |r| {
        matches!(r, Reply::State { .. })
    }) else {
        unreachable!()
    };
    assert!(!state.laser_on());
}

/// Bad arguments and a bad world exit non-zero with one line naming the problem.
#[test]
fn bad_arguments_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bad_world = dir.path().join("bad.toml");
    std::fs::write(
        &bad_world,
        "name = \"x\"\n[robot]\nstart = [0, 0, 0]\nradius = 0.3\n",
    )
    .unwrap();
    let out = Process::new(env!("CARGO_BIN_EXE_robot-sim"))
        .arg("--world")
        .arg(&bad_world)
        .arg("--run-dir")
        .arg(dir.path())
        .args(["--namespace", "t-badworld"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml"), "{err}");
    let out = Process::new(env!("CARGO_BIN_EXE_robot-sim"))
        .args([
            "--world",
            "x.toml",
            "--run-dir",
            "/tmp",
            "--unplug",
            "camera@1+1",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown device"));
}

/// The frame grabber: `sim/frame_grabber` delivers interleaved RGB frames, one camera per
/// channel, stamped at exposure, in order; the three cameras differ (they stand apart), and
/// each is a real picture of the room (not flat). A rig that cannot be rendered (a tilted
/// camera) and a bad frame rate are refused at start.
#[test]
fn the_grabber_delivers_the_three_cameras_as_rgb_channels() {
    use ipc_types::{GrabbedFrame, IMAGE_PIXELS, Topic};
    let sim = RobotSim::start("grab", &["--frame-rate", "5"]);
    let ctx = Context::new(sim.ns.clone(), "fixture", None, Shutdown::manual()).unwrap();
    let frames = Subscriber::<GrabbedFrame>::new(&ctx).unwrap();
    let mut got = Vec::new();
    let t = Instant::now();
    while got.len() < 2 {
        assert!(
            t.elapsed() < WATCHDOG,
            "no frames on {}",
            GrabbedFrame::SERVICE
        );
        if let Some(f) = frames.receive().unwrap() {
            let f = f.payload();
            let channels: Vec<Vec<u8>> = (0..3)
                .map(|c| f.rgb.iter().skip(c).step_by(3).copied().collect())
                .collect();
            got.push((f.frame_index, f.header.stamp_ns, channels));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        got[1].0 > got[0].0 && got[1].1 > got[0].1,
        "frames out of order"
    );
    let channels = &got[0].2;
    for c in channels {
        assert_eq!(c.len(), IMAGE_PIXELS);
        let mean = c.iter().map(|&v| f64::from(v)).sum::<f64>() / c.len() as f64;
        let var = c
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / c.len() as f64;
        assert!(var.sqrt() > 10.0, "a flat image: sd {}", var.sqrt());
    }
    assert_ne!(channels[0], channels[1]);
    assert_ne!(channels[0], channels[2]);

    let dir = tempfile::tempdir().unwrap();
    let tilted = dir.path().join("cameras.toml");
    let rig = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/config/cameras.toml"),
    )
    .unwrap()
    .replacen("pitch_deg = 0.0", "pitch_deg = 10.0", 1);
    std::fs::write(&tilted, rig).unwrap();
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds/paper-room.toml");
    let out = Process::new(env!("CARGO_BIN_EXE_robot-sim"))
        .arg("--world")
        .arg(&world)
        .arg("--run-dir")
        .arg(dir.path())
        .arg("--cameras")
        .arg(&tilted)
        .args(["--namespace", "t-tilted"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("camera rig") && err.contains("level"), "{err}");
    let out = Process::new(env!("CARGO_BIN_EXE_robot-sim"))
        .arg("--world")
        .arg(&world)
        .args(["--run-dir", "/tmp", "--frame-rate=-1"])
        .output()
        .unwrap();
    assert_ne!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--frame-rate"));
}
