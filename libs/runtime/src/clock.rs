//! `CLOCK_MONOTONIC` in nanoseconds: the time base of every stamp (DESIGN.md section 4).

use nix::time::{ClockId, clock_gettime};

/// Now, in `CLOCK_MONOTONIC` nanoseconds.
pub fn now_ns() -> u64 {
    // clock_gettime(CLOCK_MONOTONIC) cannot fail on Linux: its errors are an invalid clock id
    // or pointer, neither possible here. The 0 is only there to avoid a panic path; no caller
    // gives it a meaning.
    clock_gettime(ClockId::CLOCK_MONOTONIC)
        .map(|t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
        .unwrap_or(0)
}

/// Seconds between two stamps, negative when `later` is earlier.
pub fn seconds_between(earlier_ns: u64, later_ns: u64) -> f64 {
    (later_ns as i128 - earlier_ns as i128) as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic() {
        let a = now_ns();
        let b = now_ns();
        assert!(a > 0 && b >= a);
        assert!((seconds_between(2_000_000_000, 1_000_000_000) + 1.0).abs() < 1e-12);
    }
}
