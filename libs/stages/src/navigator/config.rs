//! The navigator's config: serde structs with `deny_unknown_fields` and documented defaults,
//! then [`Config::validate`] without I/O.

use crate::config::{ConfigError, require};
use navigation::NavConfig;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// `deploy/config/navigator.toml`. Every key is optional.
///
/// The laser mount `x_RL` is not here: every `scan/sectors` sample names it (`laser_in_robot`,
/// from scan-correction's config, the one place it is configured).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// A `scan/sectors` must arrive within this, or the navigator commands a stop (default
    /// 150 ms: one and a half scan periods). One stamped longer ago than this when it arrives
    /// is ignored (counter `stale_scans`), so keep it well above the latency from the end of
    /// a scan to the navigator (under 1 ms in the simulated pipeline): below it, every scan
    /// would be ignored and the robot would never move.
    pub deadline_ms: u64,
    /// Each command is valid this long (`valid_until_ns`); motor-command stops the base when it
    /// expires (default 300 ms: three cycles).
    pub command_validity_ms: u64,
    /// A door estimate older than this (relative to the scan) is stale: stop (default 500 ms).
    pub max_estimate_age_ms: u64,
    /// The potential field, wall following and door passing (see `navigation::NavConfig`).
    pub nav: NavConfig,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            deadline_ms: 150,
            command_validity_ms: 300,
            max_estimate_age_ms: 500,
            nav: NavConfig::default(),
        }
    }
}

impl Config {
    pub fn validate(mut self) -> Result<Self, ConfigError> {
        require(
            (10..=10_000).contains(&self.deadline_ms),
            "deadline_ms",
            "must be 10 to 10000",
        )?;
        require(
            (10..=10_000).contains(&self.command_validity_ms),
            "command_validity_ms",
            "must be 10 to 10000",
        )?;
        require(
            (10..=60_000).contains(&self.max_estimate_age_ms),
            "max_estimate_age_ms",
            "must be 10 to 60000",
        )?;
        self.nav = self.nav.validate()?;
        Ok(self)
    }

    pub fn deadline(&self) -> Duration {
        Duration::from_millis(self.deadline_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_values_are_named() {
        assert!(Config::default().validate().is_ok());
        let c = Config {
            command_validity_ms: 0,
            ..Config::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("command_validity_ms")
        );
        let e = toml::from_str::<Config>("deadline = 3")
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field"), "{e}");
    }
}
