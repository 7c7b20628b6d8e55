//! Mapping the sensor's 24-bit millisecond counter to `CLOCK_MONOTONIC` (DESIGN.md section 4).
//!
//! Each scan gives one observation: the device time `d` of its first beam and the host time
//! `h` of the read that completed the frame. The frame cannot be complete before its last beam
//! was measured, at `d + measured_for`, so `o = h - (d + measured_for)` is the clock offset
//! plus a latency that is never negative (USB or serial transfer, scheduling). The smallest
//! `o` over a sliding window of device time is the lowest-latency observation, so the estimate
//!
//! ```text
//! offset = min { o_i : d_i within the last `window` of device time }
//! host(d) = d + offset
//! ```
//!
//! is biased late by the smallest transfer latency of the window only (well under a
//! millisecond on USB), and not at all by jitter, which only ever adds latency. The minimum is
//! kept with a monotonic deque: O(1) amortised per scan, bounded memory.
//!
//! - Wrap: the counter wraps every 2^24 ms (4.66 h). Device times are unwrapped by adding the
//!   forward difference modulo 2^24 ([`protocols::scip::timestamp_delta_ms`]), so the mapping is
//!   continuous across the wrap.
//! - Drift: host and sensor crystals differ by up to ~100 ppm. The true offset then moves by
//!   `drift * t`; the window minimum lags it by at most `drift * window` (1 ms for 100 ppm over
//!   the default 10 s window, the counter's own resolution). A shorter window follows drift
//!   more closely; a longer one is more likely to contain a low-latency observation.
//! - Faults: a timestamp that does not move forward, or, once the estimate has settled (after
//!   [`WARM_UP`] observations, which may lower it freely: the very first one may have come late),
//!   one that implies the frame arrived more than `tolerance` before it was measured (a
//!   corrupt timestamp that slipped past the line sum) is rejected: the scan is not published.
//!   Three rejections in a row mean the sensor clock really jumped (a reboot): the estimator
//!   starts afresh from that observation.

use protocols::scip::{TIMESTAMP_MODULUS, timestamp_delta_ms};
use std::collections::VecDeque;
use std::time::Duration;

/// Why a timestamp was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ClockError {
    #[error("device timestamp {raw_ms} ms does not follow the previous {previous_ms} ms")]
    NotIncreasing { previous_ms: u32, raw_ms: u32 },
    #[error("device timestamp implies the frame arrived {early_us} us before it was measured")]
    Early { early_us: i64 },
}

/// Observations during which the estimate settles: any offset is accepted.
pub const WARM_UP: u32 = 10;

/// Rejections in a row after which the device clock is taken to have jumped.
const RESET_AFTER: u32 = 3;

/// The offset estimator of one device clock. See the module documentation.
#[derive(Debug, Clone)]
pub struct DeviceClock {
    window_ms: u64,
    tolerance_ns: i64,
    last_raw_ms: Option<u32>,
    unwrapped_ms: u64,
    /// `(unwrapped device ms, offset ns)`, offsets strictly increasing front to back: the
    /// front is the window's minimum.
    window: VecDeque<(u64, i64)>,
    rejected_in_row: u32,
    /// Observations accepted since the start (or the last reset).
    accepted: u32,
    resets: u64,
}

impl DeviceClock {
    pub fn new(window: Duration, tolerance: Duration) -> DeviceClock {
        DeviceClock {
            window_ms: window.as_millis().max(1) as u64,
            tolerance_ns: tolerance.as_nanos().min(i64::MAX as u128) as i64,
            last_raw_ms: None,
            unwrapped_ms: 0,
            window: VecDeque::new(),
            rejected_in_row: 0,
            accepted: 0,
            resets: 0,
        }
    }

    /// The current offset estimate (host ns minus device ns), once a timestamp was seen.
    pub fn offset_ns(&self) -> Option<i64> {
        self.window.front().map(|&(_, o)| o)
    }

    /// Times the estimator started afresh after a clock jump.
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// Takes the observation of one frame: device time `raw_ms` (24 bits) of its first beam,
    /// measured for `measured_for_ns` after it, completed by a read at host time
    /// `host_rx_ns`. Returns the host time of `raw_ms`.
    pub fn observe(
        &mut self,
        raw_ms: u32,
        measured_for_ns: u64,
        host_rx_ns: u64,
    ) -> Result<u64, ClockError> {
        let raw_ms = raw_ms % TIMESTAMP_MODULUS;
        let unwrapped = match self.last_raw_ms {
            None => u64::from(raw_ms),
            Some(previous_ms) => {
                let forward = timestamp_delta_ms(previous_ms, raw_ms);
                // A step of more than half the range is a step backwards.
                if forward == 0 || forward >= TIMESTAMP_MODULUS / 2 {
                    return self.reject(
                        ClockError::NotIncreasing {
                            previous_ms,
                            raw_ms,
                        },
                        raw_ms,
                        measured_for_ns,
                        host_rx_ns,
                    );
                }
                self.unwrapped_ms + u64::from(forward)
            }
        };
        let offset = offset_of(unwrapped, measured_for_ns, host_rx_ns);
        if let Some(estimate) = self.offset_ns()
            && self.accepted >= WARM_UP
            && offset < estimate - self.tolerance_ns
        {
            let early_us = (estimate - offset) / 1000;
            return self.reject(
                ClockError::Early { early_us },
                raw_ms,
                measured_for_ns,
                host_rx_ns,
            );
        }
        self.rejected_in_row = 0;
        Ok(self.accept(raw_ms, unwrapped, offset))
    }

    fn accept(&mut self, raw_ms: u32, unwrapped: u64, offset: i64) -> u64 {
        self.accepted = self.accepted.saturating_add(1);
        self.last_raw_ms = Some(raw_ms);
        self.unwrapped_ms = unwrapped;
        while self.window.back().is_some_and(|&(_, o)| o >= offset) {
            self.window.pop_back();
        }
        self.window.push_back((unwrapped, offset));
        let oldest = unwrapped.saturating_sub(self.window_ms);
        // The newest entry is never removed: it is within the window by construction.
        while self.window.len() > 1 && self.window.front().is_some_and(|&(d, _)| d < oldest) {
            self.window.pop_front();
        }
        let estimate = self.offset_ns().unwrap_or(offset);
        let host = i128::from(unwrapped) * 1_000_000 + i128::from(estimate);
        host.clamp(0, i128::from(u64::MAX)) as u64
    }

    fn reject(
        &mut self,
        why: ClockError,
        raw_ms: u32,
        measured_for_ns: u64,
        host_rx_ns: u64,
    ) -> Result<u64, ClockError> {
        self.rejected_in_row += 1;
        if self.rejected_in_row < RESET_AFTER {
            return Err(why);
        }
        // The sensor clock jumped for real: start afresh from this observation (the driver
        // sees `resets` rise, and says so).
        self.window.clear();
        self.rejected_in_row = 0;
        self.accepted = 0;
        self.resets += 1;
        let unwrapped = u64::from(raw_ms);
        Ok(self.accept(
            raw_ms,
            unwrapped,
            offset_of(unwrapped, measured_for_ns, host_rx_ns),
        ))
    }
}

fn offset_of(unwrapped_ms: u64, measured_for_ns: u64, host_rx_ns: u64) -> i64 {
    let measured_end = i128::from(unwrapped_ms) * 1_000_000 + i128::from(measured_for_ns);
    (i128::from(host_rx_ns) - measured_end).clamp(i128::from(i64::MIN), i128::from(i64::MAX)) as i64
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A deterministic latency generator: 0.2 ms floor plus up to 8 ms of jitter, with an
    /// occasional 40 ms stall.
    fn latency_ns(k: u64) -> u64 {
        let x = k
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let jitter = (x >> 33) % 8_000_000;
        200_000 + jitter + if k % 37 == 5 { 40_000_000 } else { 0 }
    }

    const MEASURED_FOR: u64 = 75_000_000;

    /// Runs `scans` scans at 100 ms of host time from host time `h0`, with a device clock
    /// ticking `1 + drift` times as fast and starting at `d0` ms; returns the worst error of the
    /// mapped first-beam time against the truth after the first window.
    fn run(d0: u32, drift: f64, scans: u64) -> (i64, i64) {
        let mut clock = DeviceClock::new(Duration::from_secs(10), Duration::from_millis(5));
        let h0: u64 = 5_000_000_000_000;
        let (mut worst_late, mut worst_early) = (0i64, 0i64);
        for k in 0..scans {
            let t_first_ns = k * 100_000_000; // host time of the first beam, since h0
            let device_ms =
                (f64::from(d0) + (t_first_ns as f64 * (1.0 + drift)) / 1e6).floor() as u64;
            let raw = (device_ms % u64::from(TIMESTAMP_MODULUS)) as u32;
            let rx = h0 + t_first_ns + MEASURED_FOR + latency_ns(k);
            let mapped = clock.observe(raw, MEASURED_FOR, rx).unwrap();
            let error = mapped as i64 - (h0 + t_first_ns) as i64;
            if k >= 100 {
                worst_late = worst_late.max(error);
                worst_early = worst_early.min(error);
            }
        }
        (worst_early, worst_late)
    }

    #[test]
    fn jitter_does_not_move_the_estimate() {
        let (early, late) = run(1_000, 0.0, 600);
        // Error within the counter's 1 ms resolution plus the 0.2 ms latency floor.
        assert!(early >= -1_000_000 && late <= 1_300_000, "{early} {late}");
    }

    #[test]
    fn continuous_across_the_24_bit_wrap() {
        // Starts 20 s before the wrap and runs 60 s past it.
        let d0 = TIMESTAMP_MODULUS - 20_000;
        let (early, late) = run(d0, 0.0, 800);
        assert!(early >= -1_000_000 && late <= 1_300_000, "{early} {late}");
    }

    #[test]
    fn drift_is_followed_within_drift_times_window() {
        for drift in [100e-6, -100e-6] {
            // 1000 s: the true offset moves by 100 ms; the estimate must follow.
            let (early, late) = run(TIMESTAMP_MODULUS - 500_000, drift, 10_000);
            // Bound: 1 ms resolution + 0.2 ms floor + drift * window (1 ms) + 0.1 ms per scan.
            assert!(
                early >= -2_200_000 && late <= 2_300_000,
                "drift {drift}: {early} {late}"
            );
        }
    }

    #[test]
    fn impossible_timestamps_are_rejected_then_a_real_jump_is_accepted() {
        let mut c = DeviceClock::new(Duration::from_secs(10), Duration::from_millis(5));
        // Device time d ms is host time h + d ms.
        let h = 10_000_000_000u64;
        let at = |d: u64| h + d * 1_000_000;
        // The first observation came 30 ms late; the next ones lower the estimate freely.
        assert_eq!(c.observe(100, 0, at(130)).unwrap(), at(130));
        for k in 2..=u64::from(WARM_UP) {
            assert_eq!(
                c.observe(100 * k as u32, 0, at(100 * k)).unwrap(),
                at(100 * k)
            );
        }
        assert_eq!(c.offset_ns(), Some(h as i64));
        assert_eq!(c.observe(1100, 0, at(1100)).unwrap(), at(1100));
        // Same timestamp again: not increasing.
        assert!(matches!(
            c.observe(1100, 0, at(1200)),
            Err(ClockError::NotIncreasing { .. })
        ));
        // A corrupt timestamp 1 s ahead would mean the frame arrived before it was measured.
        assert!(matches!(
            c.observe(2200, 0, at(1200)),
            Err(ClockError::Early { .. })
        ));
        assert_eq!(c.observe(1200, 0, at(1200)).unwrap(), at(1200));
        // A reboot: the counter restarts at 5; accepted on the third observation in a row.
        assert!(c.observe(5, 0, at(1300)).is_err());
        assert!(c.observe(105, 0, at(1400)).is_err());
        assert_eq!(c.observe(205, 0, at(1500)).unwrap(), at(1500));
        assert_eq!(c.resets(), 1);
        assert_eq!(c.observe(305, 0, at(1600)).unwrap(), at(1600));
    }

    #[test]
    fn first_observation_maps_to_receive_time_minus_measurement() {
        let mut c = DeviceClock::new(Duration::from_secs(10), Duration::from_millis(5));
        assert_eq!(
            c.observe(42, MEASURED_FOR, 1_000_000_000).unwrap(),
            1_000_000_000 - MEASURED_FOR
        );
        assert_eq!(
            c.offset_ns(),
            Some(1_000_000_000 - MEASURED_FOR as i64 - 42_000_000)
        );
    }
}
