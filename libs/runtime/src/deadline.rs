//! An input's deadline, kept by the process from the samples it takes.
//!
//! iceoryx2's WaitSet has deadline attachments, but one is restarted only by a notification
//! the WaitSet itself sees. A process with several inputs drains each one's notifications when
//! it takes its samples ([`crate::Subscriber::receive`]), so a sample that arrived while it was
//! awake for another input restarted nothing, and the deadline fired although the input had
//! kept its rate. door-relocation (odometry, planar scans, vision) counted 8 missed odometry
//! deadlines in a 10-minute soak while all 6001 odometry samples reached it, at most 3.3 ms
//! after they were read; the navigator would have stopped the robot for such a miss.
//!
//! So the deadline restarts when the process takes a sample ([`Deadline::met`]), the time left
//! bounds the wait ([`Deadline::remaining`]), and [`Deadline::missed`] is true once per
//! `limit` without a sample.

use std::time::Duration;

/// The deadline of one input, on [`crate::clock::now_ns`] time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Deadline {
    limit_ns: u64,
    due_ns: u64,
}

impl Deadline {
    /// The first sample is due `limit` after `now_ns` (the start of the loop).
    pub fn new(limit: Duration, now_ns: u64) -> Self {
        let limit_ns = u64::try_from(limit.as_nanos()).unwrap_or(u64::MAX);
        Deadline {
            limit_ns,
            due_ns: now_ns.saturating_add(limit_ns),
        }
    }

    /// A sample was taken at `now_ns`: the next is due `limit` later.
    pub fn met(&mut self, now_ns: u64) {
        self.due_ns = now_ns.saturating_add(self.limit_ns);
    }

    /// The longest the process may wait at `now_ns` without passing the deadline unnoticed:
    /// zero once it is due. (The WaitSet rounds a timeout up to whole milliseconds, so a wait
    /// for it never wakes early.)
    pub fn remaining(&self, now_ns: u64) -> Duration {
        Duration::from_nanos(self.due_ns.saturating_sub(now_ns))
    }

    /// True when the deadline has passed at `now_ns` without a sample; it then restarts, so a
    /// silent input counts one miss per `limit`.
    pub fn missed(&mut self, now_ns: u64) -> bool {
        if now_ns < self.due_ns {
            return false;
        }
        self.met(now_ns);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_sample_before_the_deadline_restarts_it() {
        let mut d = Deadline::new(Duration::from_millis(150), 0);
        assert_eq!(d.remaining(0), Duration::from_millis(150));
        assert!(!d.missed(149 * MS));
        d.met(100 * MS);
        // Due at 250 ms now, not at 150 ms.
        assert!(!d.missed(200 * MS));
        assert_eq!(d.remaining(200 * MS), Duration::from_millis(50));
        assert!(d.missed(250 * MS));
    }

    #[test]
    fn a_silent_input_counts_one_miss_per_limit() {
        let mut d = Deadline::new(Duration::from_millis(100), 0);
        let misses = (0..=350).filter(|ms| d.missed(ms * MS)).count();
        // At 100, 200 and 300 ms.
        assert_eq!(misses, 3);
        assert_eq!(d.remaining(350 * MS), Duration::from_millis(50));
    }

    #[test]
    fn remaining_stops_at_zero_and_saturates() {
        let d = Deadline::new(Duration::from_millis(10), 0);
        assert_eq!(d.remaining(9 * MS + 1), Duration::from_nanos(MS - 1));
        assert_eq!(d.remaining(10 * MS), Duration::ZERO);
        assert_eq!(d.remaining(u64::MAX), Duration::ZERO);
        let never = Deadline::new(Duration::MAX, 5);
        assert!(never.remaining(5) > Duration::from_secs(1 << 30));
    }
}
