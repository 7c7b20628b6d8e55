//! A frame's exposure time on the robot clock, from the driver's buffer timestamp.
//!
//! The robot clock is `CLOCK_MONOTONIC` (DESIGN.md section 4). A driver that flags its buffer
//! timestamps `V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC` (uvcvideo and most capture drivers) stamps on
//! that clock already, and the stamp is used as it is: the start of exposure for a driver that
//! flags `TSTAMP_SRC_SOE` (uvcvideo), the end of the frame for one that flags `TSTAMP_SRC_EOF`
//! (many PCI grabbers), later than the exposure by the frame's readout. The flag is not
//! corrected for: three cameras of one model stamp alike, and a frame grabber stamps its three
//! channels at once. A driver stamp on another clock
//! (`TIMESTAMP_COPY`, `UNKNOWN`), in the future, or older than `max_latency_ns` at dequeue
//! cannot be placed on the robot clock, and the dequeue time stands in for it (later than the
//! exposure by the transfer time): each such frame is counted.

/// Where a frame's stamp came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StampSource {
    Driver,
    Dequeue,
}

/// The exposure time of a frame dequeued at `dequeued_ns`, whose driver stamp is `driver_ns`
/// (`monotonic` when the driver says it is on `CLOCK_MONOTONIC`).
pub fn exposure_ns(
    driver_ns: u64,
    monotonic: bool,
    dequeued_ns: u64,
    max_latency_ns: u64,
) -> (u64, StampSource) {
    let plausible = monotonic
        && driver_ns > 0
        && driver_ns <= dequeued_ns
        && dequeued_ns - driver_ns <= max_latency_ns;
    if plausible {
        (driver_ns, StampSource::Driver)
    } else {
        (dequeued_ns, StampSource::Dequeue)
    }
}

/// A `timeval`'s seconds and microseconds in nanoseconds (0 for a negative one).
pub fn timeval_ns(sec: i64, usec: i64) -> u64 {
    u64::try_from(sec)
        .ok()
        .zip(u64::try_from(usec).ok())
        .map_or(0, |(s, u)| {
            s.saturating_mul(1_000_000_000).saturating_add(u * 1000)
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_monotonic_driver_stamp_is_the_exposure_time() {
        assert_eq!(
            exposure_ns(1000 * MS, true, 1030 * MS, 500 * MS),
            (1000 * MS, StampSource::Driver)
        );
    }

    #[test]
    fn stamps_not_on_the_robot_clock_fall_back_to_the_dequeue_time() {
        let fallback = (1030 * MS, StampSource::Dequeue);
        // another clock (a wall-clock copy), in the future, too old, missing
        assert_eq!(exposure_ns(1000 * MS, false, 1030 * MS, 500 * MS), fallback);
        assert_eq!(exposure_ns(1031 * MS, true, 1030 * MS, 500 * MS), fallback);
        assert_eq!(exposure_ns(500 * MS, true, 1030 * MS, 500 * MS), fallback);
        assert_eq!(exposure_ns(0, true, 1030 * MS, 500 * MS), fallback);
    }

    #[test]
    fn timevals_convert_and_negative_ones_do_not_wrap() {
        assert_eq!(timeval_ns(12, 345_678), 12_345_678_000);
        assert_eq!(timeval_ns(-1, 0), 0);
        assert_eq!(timeval_ns(0, -5), 0);
    }
}
