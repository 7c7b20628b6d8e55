//! lidar-stream's config: serde structs with `deny_unknown_fields` and documented defaults,
//! then [`Config::validate`] without I/O.

use crate::config::{ConfigError, require};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// `deploy/config/lidar-stream.toml`. Every key is optional; the defaults are documented on
/// each field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Line speed (default 115200). USB sensors ignore it; RS-232 ones need the right value.
    pub baud_rate: u32,
    /// How long a start-up command waits for its reply before it is sent again (default
    /// 300 ms).
    pub reply_timeout_ms: u64,
    /// Times a start-up command is sent without a reply before the connection is given up
    /// (default 3); a corrupted reply is asked for again at once, up to 20 times, on top.
    pub startup_attempts: u32,
    /// Nothing decodable for this long (no scan, whole or with lost beams, and no other
    /// verified reply): the link is taken as lost and reopened (default 500 ms, five scan
    /// periods). A noisy line that still delivers is not reopened.
    pub scan_timeout_ms: u64,
    /// This many undecodable frames in a row (a garbage stream) also reopen the link (default
    /// 10: one second of scans).
    pub max_bad_frames_in_row: u32,
    /// A scan whose damaged data blocks leave fewer than this fraction of its beams is dropped
    /// (default 0.25). The lost beams of the others are flagged, never guessed: on a line with
    /// one bad byte in a hundred half of the beams survive, and the navigator integrates ten
    /// scans, so a direction lost in one is seen in the next.
    pub min_valid_fraction: f64,
    /// First delay before reopening a lost link (default 100 ms); it doubles per failed attempt.
    /// A port that is not there (unplugged) is looked for at this pace, without doubling.
    pub retry_initial_ms: u64,
    /// Longest delay between two reopening attempts (default 1000 ms).
    pub retry_max_ms: u64,
    /// Device-time window over which the clock offset is the minimum observed (default 10 s;
    /// see the `clock` module for the trade-off against drift).
    pub clock_window_s: f64,
    /// A timestamp implying the frame arrived more than this before it was measured is
    /// rejected (default 5 ms).
    pub clock_tolerance_ms: u64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            baud_rate: 115_200,
            reply_timeout_ms: 300,
            startup_attempts: 3,
            scan_timeout_ms: 500,
            max_bad_frames_in_row: 10,
            min_valid_fraction: 0.25,
            retry_initial_ms: 100,
            retry_max_ms: 1000,
            clock_window_s: 10.0,
            clock_tolerance_ms: 5,
        }
    }
}

impl Config {
    pub fn validate(self) -> Result<Self, ConfigError> {
        require(
            (1200..=12_000_000).contains(&self.baud_rate),
            "baud_rate",
            "must be 1200 to 12000000",
        )?;
        require(
            (10..=5000).contains(&self.reply_timeout_ms),
            "reply_timeout_ms",
            "must be 10 to 5000",
        )?;
        require(
            (1..=10).contains(&self.startup_attempts),
            "startup_attempts",
            "must be 1 to 10",
        )?;
        require(
            (100..=10_000).contains(&self.scan_timeout_ms),
            "scan_timeout_ms",
            "must be 100 to 10000",
        )?;
        require(
            (1..=1000).contains(&self.max_bad_frames_in_row),
            "max_bad_frames_in_row",
            "must be 1 to 1000",
        )?;
        require(
            self.min_valid_fraction.is_finite() && (0.0..=1.0).contains(&self.min_valid_fraction),
            "min_valid_fraction",
            "must be 0 to 1",
        )?;
        require(
            (10..=200).contains(&self.retry_initial_ms),
            "retry_initial_ms",
            "must be 10 to 200 (the first retry comes within 0.2 s)",
        )?;
        require(
            (self.retry_initial_ms..=1000).contains(&self.retry_max_ms),
            "retry_max_ms",
            "must be retry_initial_ms to 1000 (retries at most 1 s apart)",
        )?;
        require(
            self.clock_window_s.is_finite() && (0.5..=600.0).contains(&self.clock_window_s),
            "clock_window_s",
            "must be 0.5 to 600",
        )?;
        require(
            (1..=1000).contains(&self.clock_tolerance_ms),
            "clock_tolerance_ms",
            "must be 1 to 1000",
        )?;
        Ok(self)
    }

    pub fn reply_timeout(&self) -> Duration {
        Duration::from_millis(self.reply_timeout_ms)
    }

    pub fn scan_timeout(&self) -> Duration {
        Duration::from_millis(self.scan_timeout_ms)
    }

    pub fn clock_window(&self) -> Duration {
        Duration::from_secs_f64(self.clock_window_s)
    }

    pub fn clock_tolerance(&self) -> Duration {
        Duration::from_millis(self.clock_tolerance_ms)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn bad_values_are_named() {
        let e = |c: Config| c.validate().unwrap_err().to_string();
        assert!(
            e(Config {
                retry_initial_ms: 500,
                ..Config::default()
            })
            .contains("retry_initial_ms")
        );
        assert!(
            e(Config {
                retry_max_ms: 5000,
                ..Config::default()
            })
            .contains("retry_max_ms")
        );
        assert!(
            e(Config {
                clock_window_s: f64::NAN,
                ..Config::default()
            })
            .contains("clock_window_s")
        );
        assert!(toml::from_str::<Config>("baud = 9600").is_err());
        let partial: Config = toml::from_str("scan_timeout_ms = 800").unwrap();
        assert_eq!(partial.retry_max_ms, 1000);
    }
}
