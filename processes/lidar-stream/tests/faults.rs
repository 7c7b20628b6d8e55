//! Fault tests of `lidar-stream` against a deliberately broken laser: a thread of this test
//! drives the simulator's SCIP device state machine (`sim::LaserDevice`) on a pseudo-terminal of
//! its own, and can make it hang (silent: no reply, no scan, port still open) or babble garbage.
//!
//! They prove that a device that stops sending while its port stays open (the read-timeout
//! path), and one that sends only garbage (the bad-frames-in-a-row path), each make the driver
//! give the connection up (`reconnects`, heartbeat degraded with the reason), publish nothing
//! meanwhile, and resume within 2 s once the device behaves again; that a laser an earlier
//! host left in time-adjust mode (it refuses everything but `TM`) is brought out of it at
//! start-up; and that a laser turning at a real UTM-30LX's 2400 rpm is still published at
//! 10 Hz, with the beam times of its real speed.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::*;
use ipc_types::{Heartbeat, LidarScan, ProcessState, Stage, TraceEvent};
use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::pty::openpty;
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use runtime::{Subscriber, clock};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::time::{Duration, Instant};

const NORMAL: u8 = 0;
const HUNG: u8 = 1;
const GARBAGE: u8 = 2;

/// The broken laser: a `sim::LaserDevice` on a pty reached through `link`.
struct FakeLaser {
    mode: Arc<AtomicU8>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl FakeLaser {
    fn start(link: &Path) -> FakeLaser {
        FakeLaser::start_with(link, sim::LidarConfig::default(), b"")
    }

    /// A laser of config `cfg` that has received `before` (command lines from an earlier host)
    /// before the driver opens the port.
    fn start_with(link: &Path, cfg: sim::LidarConfig, before: &'static [u8]) -> FakeLaser {
        let pty = openpty(None, None).unwrap();
        let mut t = tcgetattr(&pty.slave).unwrap();
        cfmakeraw(&mut t);
        tcsetattr(&pty.slave, SetArg::TCSANOW, &t).unwrap();
        let flags = OFlag::from_bits_truncate(fcntl(&pty.master, FcntlArg::F_GETFL).unwrap());
        fcntl(&pty.master, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK)).unwrap();
        std::os::unix::fs::symlink(nix::unistd::ttyname(&pty.slave).unwrap(), link).unwrap();
        let mode = Arc::new(AtomicU8::new(NORMAL));
        let stop = Arc::new(AtomicBool::new(false));
        let (m, s) = (Arc::clone(&mode), Arc::clone(&stop));
        let thread = std::thread::spawn(move || {
            let _slave = pty.slave;
            let master = pty.master;
            let mut device = sim::LaserDevice::new(&cfg, 4242);
            device.receive(before, 0.0);
            let _ = device.take_output();
            let ranges = vec![2.0; cfg.beams];
            let start = Instant::now();
            let mut next_scan = 0.0;
            let mut buf = [0u8; 4096];
            while !s.load(Ordering::Relaxed) {
                let now = start.elapsed().as_secs_f64();
                let mode = m.load(Ordering::Relaxed);
                while let Ok(n) = nix::unistd::read(&master, &mut buf) {
                    if n == 0 {
                        break;
                    }
                    if mode != HUNG {
                        device.receive(&buf[..n], now);
                    }
                }
                while now >= next_scan + cfg.scan_duration_s() {
                    if device.wants_scan() {
                        device.on_scan(next_scan, &ranges);
                    }
                    next_scan += cfg.scan_period_s;
                }
                let out = device.take_output();
                let out = match mode {
                    NORMAL => out,
                    HUNG => Vec::new(),
                    // Line noise that never verifies, at the scan rate's byte count.
                    _ if out.is_empty() => Vec::new(),
                    _ => b"MD0000108001000\n99b\n0000?\nnoise\n\n".repeat(out.len() / 34 + 1),
                };
                let mut rest = &out[..];
                while !rest.is_empty() {
                    match nix::unistd::write(&master, rest) {
                        Ok(n) => rest = &rest[n..],
                        Err(_) => break,
                    }
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        });
        FakeLaser {
            mode,
            stop,
            thread: Some(thread),
        }
    }

    fn set(&self, mode: u8) {
        self.mode.store(mode, Ordering::Relaxed);
    }
}

impl Drop for FakeLaser {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn acquired(s: &LidarScan) -> u64 {
    s.header
        .find(Stage::LidarStream, TraceEvent::Acquired)
        .unwrap()
}

/// Waits for the driver to give the connection up with a reason containing `why`.
fn wait_reconnect(health: &Subscriber<Heartbeat>, before: u64, why: &str) -> Heartbeat {
    let start = Instant::now();
    loop {
        let hb = heartbeat_of(health, lidar_stream::PROCESS);
        if counter(&hb, "reconnects") > before && hb.state() == Some(ProcessState::Degraded) {
            return hb;
        }
        assert!(
            start.elapsed() < WATCHDOG,
            "watchdog: the driver never gave up on the {why} device"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Scans published from `since_ns` on, waiting for at least one.
fn wait_scan_after(scans: &Subscriber<LidarScan>, since_ns: u64) -> LidarScan {
    let start = Instant::now();
    loop {
        while let Some(s) = scans.receive().unwrap() {
            if acquired(s.payload()) > since_ns {
                return *s.payload();
            }
        }
        assert!(
            start.elapsed() < WATCHDOG,
            "watchdog: no scan after the device recovered"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn a_hung_and_a_babbling_laser_are_given_up_and_resumed() {
    let ns = unique_namespace("faults");
    let ctx = probe(&ns);
    let scans = Subscriber::<LidarScan>::new(&ctx).unwrap();
    let health = Subscriber::<Heartbeat>::new(&ctx).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let link: PathBuf = dir.path().join("lidar");
    let laser = FakeLaser::start(&link);
    let _driver = Proc::spawn(
        Path::new(env!("CARGO_BIN_EXE_lidar-stream")),
        &["--port", link.to_str().unwrap(), "--namespace", ns.as_str()],
    );
    for _ in 0..3 {
        next(&scans, "scan from the fake laser");
    }

    for (mode, name) in [(HUNG, "hung"), (GARBAGE, "garbage")] {
        let before = counter(&heartbeat_of(&health, lidar_stream::PROCESS), "reconnects");
        let fault_ns = clock::now_ns();
        laser.set(mode);
        let hb = wait_reconnect(&health, before, name);
        // Keep the fault a while: the driver retries and must publish nothing.
        std::thread::sleep(Duration::from_millis(1200));
        let mut during = 0;
        while let Some(s) = scans.receive().unwrap() {
            // A scan completed before the fault began may still be in the buffer.
            if acquired(s.payload()) > fault_ns + 5_000_000 {
                during += 1;
            }
        }
        let healed_ns = clock::now_ns();
        laser.set(NORMAL);
        let first = wait_scan_after(&scans, healed_ns);
        let recovery_s = (acquired(&first) - healed_ns) as f64 * 1e-9;
        eprintln!(
            "{name} laser: gave up with \"{}\", data again {recovery_s:.3} s after it recovered",
            hb.reason_text()
        );
        assert_eq!(during, 0, "{during} scans published from the {name} device");
        assert!(
            recovery_s < 2.0,
            "{name}: data flowed again only {recovery_s:.3} s after the device recovered"
        );
        // Each fault takes its own path: a silent device the read timeout, garbage the count
        // of bad frames in a row (ten arrive within one scan's bytes, long before the timeout).
        let expect = if mode == HUNG {
            "nothing decodable"
        } else {
            "undecodable frames in a row"
        };
        let reasons = hb.reason_text();
        assert!(reasons.contains(expect), "{name}: reason {reasons:?}");
    }
    assert!(counter(&heartbeat_of(&health, lidar_stream::PROCESS), "bad_frames") > 0);
}

fn spawn_driver(link: &Path, ns: &runtime::Namespace) -> Proc {
    Proc::spawn(
        Path::new(env!("CARGO_BIN_EXE_lidar-stream")),
        &["--port", link.to_str().unwrap(), "--namespace", ns.as_str()],
    )
}

#[test]
fn a_laser_left_in_time_adjust_mode_is_brought_out_of_it() {
    let ns = unique_namespace("tm");
    let ctx = probe(&ns);
    let scans = Subscriber::<LidarScan>::new(&ctx).unwrap();
    let health = Subscriber::<Heartbeat>::new(&ctx).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let link: PathBuf = dir.path().join("lidar");
    // An earlier host entered time-adjust mode and went away without TM2: the sensor now
    // answers QT, SCIP2.0, VV, PP, BM and MD with 0E.
    let _laser = FakeLaser::start_with(&link, sim::LidarConfig::default(), b"TM0\n");
    let _driver = spawn_driver(&link, &ns);
    for _ in 0..3 {
        next(&scans, "scan from the laser left in time-adjust mode");
    }
    // Started on the first connection: never given up.
    let start = Instant::now();
    let hb = loop {
        let hb = heartbeat_of(&health, lidar_stream::PROCESS);
        if hb.state() == Some(ProcessState::Running) {
            break hb;
        }
        assert!(start.elapsed() < WATCHDOG, "watchdog: never running");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(counter(&hb, "reconnects"), 0, "{}", hb.reason_text());
}

#[test]
fn a_laser_at_2400_rpm_is_published_at_10_hz() {
    let ns = unique_namespace("rpm");
    let ctx = probe(&ns);
    let scans = Subscriber::<LidarScan>::new(&ctx).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let link: PathBuf = dir.path().join("lidar");
    // 25 ms a revolution, as a real UTM-30LX turns.
    let cfg = sim::LidarConfig {
        scan_period_s: 0.025,
        ..sim::LidarConfig::default()
    };
    let _laser = FakeLaser::start_with(&link, cfg, b"");
    let _driver = spawn_driver(&link, &ns);
    let first = next(&scans, "scan from the 2400 rpm laser");
    let start = Instant::now();
    let mut got = vec![first];
    while start.elapsed() < Duration::from_secs(2) {
        while let Some(s) = scans.receive().unwrap() {
            got.push(*s.payload());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    for s in &got {
        // The real rotation: 60 s / 2400 / 1440 = 17361 ns a step, 25 ms a revolution.
        assert_eq!(s.beam_dt_ns, 17_361);
        assert_eq!(s.scan_period_ns, 25_000_000);
        assert_eq!(s.count, 1081);
    }
    // One scan in four sent: 100 ms apart on the sensor's clock (within its 1 ms truncation),
    // none lost on a clean line.
    for w in got.windows(2) {
        let dev = protocols::scip::timestamp_delta_ms(w[0].device_stamp_ms, w[1].device_stamp_ms);
        assert!((99..=101).contains(&dev), "device stamps {dev} ms apart");
    }
    // The host stamps follow, once the clock estimate has settled: during its warm-up a scan
    // that arrived late (a loaded machine) may lower the offset by that lateness; after it, by
    // at most the 5 ms tolerance.
    for w in got.windows(2).skip(lidar_stream::clock::WARM_UP as usize) {
        let host = w[1].header.stamp_ns as i64 - w[0].header.stamp_ns as i64;
        assert!(
            host > 93_000_000 && host < 102_000_000,
            "host stamps {host} ns apart"
        );
    }
    assert!(
        got.len() > lidar_stream::clock::WARM_UP as usize + 2,
        "only {} scans in 2 s",
        got.len()
    );
    let span_ms = protocols::scip::timestamp_delta_ms(
        got[0].device_stamp_ms,
        got[got.len() - 1].device_stamp_ms,
    );
    let rate_hz = (got.len() - 1) as f64 / (f64::from(span_ms) * 1e-3);
    eprintln!(
        "2400 rpm laser: {} scans over {span_ms} ms of device time, {rate_hz:.2} Hz",
        got.len()
    );
    assert!(got.len() >= 15, "{} scans in 2 s", got.len());
    assert!((9.5..=10.5).contains(&rate_hz), "{rate_hz} Hz");
}
