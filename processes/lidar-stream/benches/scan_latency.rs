//! Latency from the last byte of a scan read to the `LidarScan` published: the driver's own
//! path (checked `ReplyDecoder` -> `ScanStream` -> clock mapping -> `DecodedScan::fill` into a
//! loaned shared-memory sample -> iceoryx2 send and notify), minus the port.
//!
//! The scans are the recorded robot-sim scans of `tests/data/normal.bin`, re-encoded with
//! timestamps 100 ms apart (the clock rejects repeated timestamps), fed at synthetic host
//! times. Two cases:
//! - `whole scan in one read`: all 3393 bytes arrive in one read (the worst case: all the
//!   decoding happens after the read);
//! - `last 64 bytes`: the scan arrives in 64-byte USB packets, the timed read is the last one.
//!
//! Run with `cargo bench -p lidar-stream`. Target: p99 < 200 us.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::LidarScan;
use lidar_stream::clock::DeviceClock;
use lidar_stream::stream::{Frame, ScanGeometry, ScanStream, utm30lx_parameters};
use protocols::scip::device::continuous_scan_frame;
use runtime::{Context, Namespace, Publisher, Shutdown, Subscriber};
use std::time::{Duration, Instant};

const SCANS: usize = 3000;
const WARMUP: usize = 100;

fn recorded_codes(geometry: &ScanGeometry) -> Vec<Vec<u32>> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/normal.bin");
    let bytes = std::fs::read(path).unwrap();
    let mut s = ScanStream::expecting(
        geometry.clone(),
        DeviceClock::new(Duration::from_secs(10), Duration::from_millis(5)),
    );
    let mut t = 1_000_000_000_000u64;
    let mut codes = Vec::new();
    for chunk in bytes.chunks(3393) {
        t += 100_000_000;
        s.push(chunk, t);
        while let Some(f) = s.next_frame() {
            if let Frame::Scan(d) = f {
                codes.push(d.scan.ranges_mm.clone());
            }
        }
    }
    assert!(!codes.is_empty());
    codes
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn run(
    name: &str,
    split_last: Option<usize>,
    publisher: &mut Publisher<LidarScan>,
    sub: &Subscriber<LidarScan>,
) -> Vec<Duration> {
    let geometry = ScanGeometry::from_parameters(&utm30lx_parameters()).unwrap();
    let echo = geometry.request().line().unwrap();
    let codes = recorded_codes(&geometry);
    let frames: Vec<Vec<u8>> = (0..SCANS + WARMUP)
        .map(|k| {
            continuous_scan_frame(&echo, 0, 1000 + 100 * k as u32, &codes[k % codes.len()]).unwrap()
        })
        .collect();
    let mut stream = ScanStream::expecting(
        geometry,
        DeviceClock::new(Duration::from_secs(10), Duration::from_millis(5)),
    );
    let mut times = Vec::with_capacity(SCANS);
    for (k, frame) in frames.iter().enumerate() {
        let rx_ns = 1_000_000_000_000 + k as u64 * 100_000_000 + 76_000_000;
        let last = match split_last {
            Some(n) => {
                // The earlier USB packets of the scan, untimed.
                for chunk in frame[..frame.len() - n].chunks(64) {
                    stream.push(chunk, rx_ns);
                    assert!(stream.next_frame().is_none());
                }
                &frame[frame.len() - n..]
            }
            None => &frame[..],
        };
        let t0 = Instant::now();
        stream.push(last, rx_ns);
        let Some(Frame::Scan(scan)) = stream.next_frame() else {
            panic!("{name}: scan {k} did not decode")
        };
        publisher.send(|s| scan.fill(stream.geometry(), s)).unwrap();
        let dt = t0.elapsed();
        if k >= WARMUP {
            times.push(dt);
        }
        // A subscriber takes it, outside the timed region (the pipeline's consumer).
        while sub.receive().unwrap().is_some() {}
    }
    times
}

fn main() {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    let ns = Namespace::new(&format!("bench-ls-{}-{nanos}", std::process::id())).unwrap();
    let ctx = Context::new(
        ns.clone(),
        lidar_stream::PROCESS,
        Some(ipc_types::Stage::LidarStream),
        Shutdown::manual(),
    )
    .unwrap();
    let mut publisher = Publisher::<LidarScan>::new(&ctx).unwrap();
    let sub = Subscriber::<LidarScan>::new(&ctx).unwrap();
    println!(
        "last byte of a scan read -> LidarScan published ({SCANS} scans, 1081 beams, 3393 bytes each)"
    );
    println!(
        "{:<28} {:>9} {:>9} {:>9} {:>9}",
        "case", "p50 us", "p99 us", "max us", "mean us"
    );
    for (name, split) in [
        ("whole scan in one read", None),
        ("last 64 bytes", Some(64)),
    ] {
        let mut t = run(name, split, &mut publisher, &sub);
        t.sort();
        let mean = t.iter().sum::<Duration>() / t.len() as u32;
        let us = |d: Duration| d.as_secs_f64() * 1e6;
        println!(
            "{name:<28} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            us(percentile(&t, 0.5)),
            us(percentile(&t, 0.99)),
            us(*t.last().unwrap()),
            us(mean)
        );
    }
    // The sequence reservation file of this throw-away namespace, and its folder.
    let store = runtime::state::StateStore::new(&ns, lidar_stream::PROCESS);
    let _ = std::fs::remove_dir_all(store.dir().parent().unwrap_or(store.dir()));
}
