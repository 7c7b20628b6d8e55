//! Replays byte streams recorded from robot-sim's laser (`tests/data/*.bin`: everything the
//! sensor sent after the `MD0000108001000` command) through the driver's own decoding path
//! ([`ScanStream`] and [`DecodedScan::fill`], exactly as `lidar-stream` runs them, minus the
//! port), and compares the outcome with the recorded expectations (`*.expected`).
//!
//! - `normal.bin`: 6 intact scans. Every frame decodes; the wall beams read the analytic
//!   distances from the robot's start pose (an independent check of the decoded ranges).
//! - `corrupted.bin`: 12 scans with 3e-4 of the bytes bit-flipped (robot-sim
//!   `--corrupt-rate 0.0003`). Every damage is in a data line: every scan is published, those
//!   with a damaged line with its beams flagged lost, and every beam that is not is correct.
//! - `dropped.bin`: 12 scans with 3e-4 of the bytes lost (`--drop-rate 0.0003`): the same.
//! - `truncated.bin`: `normal.bin` cut in the middle of its fourth scan: the partial scan is
//!   never emitted, the three before it are exactly those of `normal.bin`.
//!
//! The stream is pushed in 512-byte reads at synthetic host times, paced as the sensor sends
//! (one 3393-byte scan per 100 ms), so stamps are deterministic. Re-record with `cargo test -p lidar-stream --test replay -- --ignored record`
//! (needs robot-sim built); rewrite the expectations after a deliberate change of the decoder with
//! `REGENERATE_EXPECTED=1 cargo test -p lidar-stream --test replay`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use ipc_types::Topic;
use lidar_stream::clock::DeviceClock;
use lidar_stream::stream::{Frame, ScanGeometry, ScanStream, blank_scan, utm30lx_parameters};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Duration;

const BASE_NS: u64 = 1_000_000_000_000;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// One line per frame: what the driver would publish, or why it dropped the frame.
fn replay(bytes: &[u8]) -> (String, Vec<Box<ipc_types::LidarScan>>) {
    let geometry = ScanGeometry::from_parameters(&utm30lx_parameters()).unwrap();
    let mut stream = ScanStream::expecting(
        geometry,
        DeviceClock::new(Duration::from_secs(10), Duration::from_millis(5)),
    );
    let mut text = String::new();
    let mut scans = Vec::new();
    let mut end = 0u64;
    for chunk in bytes.chunks(512) {
        // Paced as the sensor sends: one 3393-byte scan per 100 ms.
        end += chunk.len() as u64;
        stream.push(chunk, BASE_NS + end * 100_000_000 / 3393);
        while let Some(frame) = stream.next_frame() {
            match frame {
                Frame::Scan(d) => {
                    let mut s = blank_scan();
                    d.fill(stream.geometry(), &mut s);
                    assert!(s.validate().is_ok());
                    let sum_mm: u64 = s.ranges().iter().map(|r| (r * 1000.0).round() as u64).sum();
                    let zeros = s.ranges().iter().filter(|r| **r == 0.0).count();
                    writeln!(
                        text,
                        "scan device_ms={} stamp_ns={} acquired_ns={} count={} lost={} zeros={zeros} sum_mm={sum_mm} r0={} r140={} r540={} r860={} r1080={}",
                        s.device_stamp_ms, s.header.stamp_ns, d.acquired_ns, s.count, s.lost_beams,
                        s.range_m[0], s.range_m[140], s.range_m[540], s.range_m[860], s.range_m[1080]
                    )
                    .unwrap();
                    scans.push(s);
                }
                Frame::Bad(why) => writeln!(text, "bad {why}").unwrap(),
                Frame::Other(reply) => writeln!(
                    text,
                    "other {} {}",
                    reply.request().command.name(),
                    reply.status()
                )
                .unwrap(),
            }
        }
    }
    (text, scans)
}

/// Frames in a recording: data frames start with the echo and status `99`.
fn frames_in(bytes: &[u8]) -> usize {
    bytes
        .windows(20)
        .filter(|w| w == b"MD0000108001000\n99b\n")
        .count()
}

/// The wall beams of a scan taken at the start pose (0.7, 0.6, 10 deg), laser 0.15 m ahead:
/// beams 20..=380 see the bottom wall, whose distance along world angle phi is
/// `-y_laser / sin(phi)`. Returns the fraction within 0.1 m.
fn bottom_wall_fraction(s: &ipc_types::LidarScan) -> f64 {
    let th = 10f64.to_radians();
    let ly = 0.6 + th.sin() * 0.15;
    let known: Vec<usize> = (20..=380).filter(|&i| !s.lost.contains(i)).collect();
    let ok = known
        .iter()
        .filter(|&&i| {
            let phi = th + f64::from(s.first_angle_rad) + i as f64 * f64::from(s.angle_step_rad);
            (f64::from(s.range_m[i]) + ly / phi.sin()).abs() < 0.1
        })
        .count();
    ok as f64 / known.len().max(1) as f64
}

fn check(name: &str) -> (String, Vec<Box<ipc_types::LidarScan>>, Vec<u8>) {
    let bytes = std::fs::read(data(&format!("{name}.bin"))).unwrap();
    let (text, scans) = replay(&bytes);
    if std::env::var_os("REGENERATE_EXPECTED").is_some() {
        std::fs::write(data(&format!("{name}.expected")), &text).unwrap();
    }
    let expected = std::fs::read_to_string(data(&format!("{name}.expected"))).unwrap();
    assert_eq!(
        text, expected,
        "{name}: replay differs from the recorded expectation"
    );
    for s in &scans {
        assert!(
            bottom_wall_fraction(s) > 0.97,
            "{name}: a published scan does not see the wall"
        );
    }
    (text, scans, bytes)
}

#[test]
fn normal_stream_decodes_every_scan() {
    let (text, scans, bytes) = check("normal");
    assert_eq!(scans.len(), frames_in(&bytes));
    assert_eq!(scans.len(), 6);
    assert!(!text.contains("bad"), "{text}");
    assert!(
        text.starts_with("other MD 00"),
        "the acknowledgement comes first"
    );
}

#[test]
fn corrupted_streams_lose_only_the_damaged_beams() {
    for name in ["corrupted", "dropped"] {
        let (text, scans, bytes) = check(name);
        let bad = text.lines().filter(|l| l.starts_with("bad")).count();
        let partial = scans.iter().filter(|s| s.lost_beams > 0).count();
        eprintln!(
            "{name}: {} scans ({partial} with lost beams), {bad} bad frames, {} frames recorded",
            scans.len(),
            frames_in(&bytes)
        );
        // Every damaged line of these recordings is a data line: no scan is lost.
        assert_eq!((scans.len(), bad), (frames_in(&bytes), 0), "{name}");
        assert!(
            partial > 0,
            "{name}: the recording should hold damaged scans"
        );
    }
}

#[test]
fn truncated_stream_never_emits_the_partial_scan() {
    let (text, scans, _) = check("truncated");
    let (normal, _) = replay(&std::fs::read(data("normal.bin")).unwrap());
    assert_eq!(scans.len(), 3);
    // The same three scans as the full recording, byte for byte.
    let first: Vec<&str> = normal.lines().take(4).collect();
    assert_eq!(text.lines().collect::<Vec<_>>(), first);
}

/// Re-records the fixtures from a running robot-sim (not part of the normal run).
#[test]
#[ignore]
fn record() {
    let cases: [(&str, &[&str], usize); 3] = [
        ("normal", &[], 6),
        ("corrupted", &["--corrupt-rate", "0.0003"], 12),
        ("dropped", &["--drop-rate", "0.0003"], 12),
    ];
    for (name, args, scans) in cases {
        let ns = common::unique_namespace("rec");
        let rig = common::SimRig::start(&ns, args);
        let mut port =
            runtime::serial::Port::open(&rig.link("lidar"), 115_200, Duration::from_millis(50))
                .unwrap();
        port.write_all(b"QT\nBM\n").unwrap();
        std::thread::sleep(Duration::from_millis(200));
        port.discard_input();
        port.write_all(b"MD0000108001000\n").unwrap();
        let mut bytes = Vec::new();
        let mut buf = [0u8; 4096];
        let start = std::time::Instant::now();
        while start.elapsed() < Duration::from_millis(100 * scans as u64 + 300) {
            if let Ok(n) = port.read(&mut buf) {
                bytes.extend_from_slice(&buf[..n]);
            }
        }
        // Exactly `scans` frames: cut where the next one starts, else after the last whole one.
        let next_start = bytes
            .windows(20)
            .enumerate()
            .filter(|(_, w)| *w == b"MD0000108001000\n99b\n")
            .map(|(i, _)| i)
            .nth(scans);
        let end = next_start.unwrap_or_else(|| {
            bytes
                .windows(2)
                .rposition(|w| w == b"\n\n")
                .map_or(0, |i| i + 2)
        });
        bytes.truncate(end);
        std::fs::write(data(&format!("{name}.bin")), &bytes).unwrap();
        std::fs::write(data(&format!("{name}.expected")), replay(&bytes).0).unwrap();
        if name == "normal" {
            // Cut in the middle of the fourth data frame (and of one of its lines).
            let starts: Vec<usize> = bytes
                .windows(20)
                .enumerate()
                .filter(|(_, w)| *w == b"MD0000108001000\n99b\n")
                .map(|(i, _)| i)
                .collect();
            let cut = starts[3] + 1700;
            std::fs::write(data("truncated.bin"), &bytes[..cut]).unwrap();
            std::fs::write(data("truncated.expected"), replay(&bytes[..cut]).0).unwrap();
        }
    }
}
