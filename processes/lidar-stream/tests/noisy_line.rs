//! The scans of a noisy line, compared beam by beam with what the sensor sent: robot-sim's line
//! noise ([`sim::LineNoise`], one bit flipped or one byte lost at a rate, per byte) on `MD`
//! frames of known ranges, decoded by the driver's own path ([`ScanStream`] and
//! `DecodedScan::fill`).
//!
//! Every published beam is flagged lost or is the range that was sent, with one exception the
//! protocol makes: a data block's sum is 6 bits, so two bit errors in one block that cancel
//! (the same bit of two characters, flipped opposite ways) pass it. Those are counted, and each
//! must come from a block that really has two or more damaged bytes: the decoder adds no error
//! of its own. Lost bytes are always caught (a block's length is exact). The share of scans
//! delivered is what the issue asks of a noisy line.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use ipc_types::Topic;
use lidar_stream::clock::DeviceClock;
use lidar_stream::stream::{Frame, ScanGeometry, ScanStream, blank_scan, utm30lx_parameters};
use protocols::scip::ContinuousScan;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::LineNoise;
use std::time::Duration;

/// What came out of `scans` frames sent over a line with the given noise.
#[derive(Debug, Default)]
struct Outcome {
    sent: usize,
    delivered: usize,
    beams: usize,
    lost: usize,
    /// Published beams not flagged lost whose range differs from the one sent...
    wrong: usize,
    /// ...of which in a block with two or more damaged bytes whose sum still matched.
    past_the_sum: usize,
}

/// Bytes before the first data block of an `MD` frame: the echo, the status, the timestamp.
const HEADER_BYTES: usize = 16 + 4 + 6;
/// A data block's line: 64 characters, the sum, the LF.
const BLOCK_BYTES: usize = 66;

/// Whether block `b` of a frame came with two or more damaged bytes and a sum that still
/// matched (same length only: corruption, no loss).
fn past_the_sum(sent: &[u8], got: &[u8], b: usize) -> bool {
    let at = HEADER_BYTES + b * BLOCK_BYTES;
    let (Some(s), Some(g)) = (sent.get(at..at + 65), got.get(at..at + 65)) else {
        return false;
    };
    let damaged = s.iter().zip(g).filter(|(a, b)| a != b).count();
    let sum = |l: &[u8]| (l.iter().fold(0u8, |a, &c| a.wrapping_add(c)) & 0x3f) + 0x30;
    let last = g.len() - 1;
    sent.len() == got.len() && damaged >= 2 && sum(&g[..last]) == g[last]
}

/// Ranges a room gives: walls (smooth runs), openings (no return, 0) and clutter.
fn room_codes(rng: &mut ChaCha8Rng) -> Vec<u32> {
    let mut codes = Vec::with_capacity(1081);
    let mut r = rng.random_range(500..6000) as f64;
    while codes.len() < 1081 {
        let run = rng.random_range(5..120);
        let slope = rng.random_range(-20.0..20.0);
        let open = rng.random_bool(0.1);
        for _ in 0..run {
            r = (r + slope + rng.random_range(-25.0..25.0)).clamp(20.0, 6500.0);
            codes.push(if open { 0 } else { r as u32 });
        }
        r = rng.random_range(300..6500) as f64;
    }
    codes.truncate(1081);
    codes
}

fn run(corrupt: f64, drop: f64, scans: usize, seed: u64) -> Outcome {
    let geometry = ScanGeometry::from_parameters(&utm30lx_parameters()).unwrap();
    let echo = geometry.request().line().unwrap();
    let mut stream = ScanStream::expecting(
        geometry,
        DeviceClock::new(Duration::from_secs(10), Duration::from_millis(5)),
    );
    let (mut device, _ack) = ContinuousScan::start(&echo).unwrap();
    let mut noise = LineNoise::new(corrupt, drop, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sent = std::collections::HashMap::new();
    let mut out = Outcome::default();
    let mut sample = blank_scan();
    for k in 0..scans {
        let codes = room_codes(&mut rng);
        let t_ms = 1000 + 100 * k as u32;
        let mut bytes = device.on_scan(t_ms, &codes).unwrap().unwrap();
        let clean = bytes.clone();
        out.sent += 1;
        noise.apply(&mut bytes);
        sent.insert(t_ms, (codes, clean, bytes.clone()));
        // Paced as the sensor sends: the frame is complete 100 ms after the previous one.
        stream.push(
            &bytes,
            1_000_000_000_000 + u64::from(t_ms) * 1_000_000 + 99_000_000,
        );
        while let Some(frame) = stream.next_frame() {
            let Frame::Scan(d) = frame else { continue };
            d.fill(stream.geometry(), &mut sample);
            assert!(sample.validate().is_ok());
            // The timestamp line is summed: a delivered scan is one that was sent.
            let (codes, clean, noisy) = &sent[&sample.device_stamp_ms];
            out.delivered += 1;
            for (i, (&r, &code)) in sample.ranges().iter().zip(codes).enumerate() {
                out.beams += 1;
                if sample.lost.contains(i) {
                    out.lost += 1;
                } else if r != code as f32 / 1000.0 {
                    out.wrong += 1;
                    let blocks = [3 * i / 64, (3 * i + 2) / 64];
                    if blocks.iter().any(|&b| past_the_sum(clean, noisy, b)) {
                        out.past_the_sum += 1;
                    } else {
                        eprintln!("scan {t_ms}: beam {i} published {r}, sent {code}");
                    }
                }
            }
        }
    }
    out
}

fn report(name: &str, o: &Outcome) {
    eprintln!(
        "{name}: {}/{} scans delivered ({:.1} %), {:.1} % of their beams lost, {} of {} \
         published beams wrong ({} past the 6-bit sum)",
        o.delivered,
        o.sent,
        100.0 * o.delivered as f64 / o.sent as f64,
        100.0 * o.lost as f64 / o.beams.max(1) as f64,
        o.wrong,
        o.beams - o.lost,
        o.past_the_sum,
    );
}

#[test]
fn one_bad_byte_in_a_thousand_costs_few_scans_and_no_beam_the_sum_can_see() {
    let o = run(0.001, 0.0, 2000, 1);
    report("corrupt 0.001", &o);
    assert!(o.delivered as f64 >= 0.95 * o.sent as f64, "{o:?}");
    assert_eq!(o.wrong, o.past_the_sum, "{o:?}");
}

#[test]
fn one_bad_or_lost_byte_in_a_hundred_still_delivers_scans() {
    let o = run(0.01, 0.0, 2000, 2);
    report("corrupt 0.01", &o);
    assert!(o.delivered as f64 >= 0.6 * o.sent as f64, "{o:?}");
    assert_eq!(o.wrong, o.past_the_sum, "{o:?}");
    let o = run(0.0, 0.01, 2000, 3);
    report("drop 0.01", &o);
    assert!(o.delivered as f64 >= 0.6 * o.sent as f64, "{o:?}");
    assert_eq!(o.wrong, 0, "a lost byte is always seen: {o:?}");
}
