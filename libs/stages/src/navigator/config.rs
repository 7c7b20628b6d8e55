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
    /// Finding a door when none is known, or the one tracked is lost (see [`SearchConfig`]).
    pub search: SearchConfig,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            deadline_ms: 150,
            command_validity_ms: 300,
            max_estimate_age_ms: 500,
            nav: NavConfig::default(),
            search: SearchConfig::default(),
        }
    }
}

/// An exploring leg shorter than this is not worth driving (m): the least
/// `search.explore_distance_m`.
pub const EXPLORE_MIN_M: f64 = 0.5;

/// `[search]`: what the robot does while it knows no door (DESIGN.md section 1, "Finding the
/// door"): sweeps, turning in place in steps with a stop at each for the cameras' still frames,
/// then explores, and gives up after `give_up_s`. Every key is optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    /// Search at all (default true); false: stop until a door is found ("no door found yet").
    pub enabled: bool,
    /// Each turn of a sweep (default 40 deg). The cameras see about 70 deg: a door up to 30
    /// deg wide (1 m at 2 m) is whole in one of the views.
    pub step_deg: f64,
    /// Turn rate of the sweep (default 0.8 rad/s).
    pub turn_w_radps: f64,
    /// The base is at rest when odometry reads less than this speed ... (default 0.01 m/s)
    pub rest_v_mps: f64,
    /// ... and turn rate (default 0.02 rad/s).
    pub rest_w_radps: f64,
    /// A frame exposed this long after the base came to rest is a still frame (default 200 ms).
    pub settle_ms: u64,
    /// Still frames door-vision must have judged at each stop before the robot moves on when
    /// it saw a door in them (default 2: door-relocation confirms a door from two
    /// observations); one still frame without a door ends a stop.
    pub frames_per_stop: u32,
    /// A stop ends after this even without its frames (door-vision down; default 4000 ms).
    pub max_stop_ms: u64,
    /// After a sweep without a door the robot drives this far toward the most open direction
    /// away from where it swept before, then sweeps again (default 3.0 m).
    pub explore_distance_m: f64,
    /// An exploring leg ends after this (default 20000 ms).
    pub explore_timeout_ms: u64,
    /// A door lost (too uncertain to drive to) this long is searched for (default 1000 ms);
    /// until then the robot holds.
    pub lost_after_ms: u64,
    /// No door after this much searching: the base stops and the heartbeat says "no door found
    /// after N s" (default 120 s).
    pub give_up_s: f64,
}

impl Default for SearchConfig {
    fn default() -> Self {
        SearchConfig {
            enabled: true,
            step_deg: 40.0,
            turn_w_radps: 0.8,
            rest_v_mps: 0.01,
            rest_w_radps: 0.02,
            settle_ms: 200,
            frames_per_stop: 2,
            max_stop_ms: 4000,
            explore_distance_m: 3.0,
            explore_timeout_ms: 20_000,
            lost_after_ms: 1000,
            give_up_s: 120.0,
        }
    }
}

impl SearchConfig {
    fn validate(&self, nav: &NavConfig) -> Result<(), ConfigError> {
        let within = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
        require(
            within(self.step_deg, 5.0, 180.0),
            "search.step_deg",
            "must be 5 to 180",
        )?;
        require(
            within(self.turn_w_radps, 0.05, nav.w_max_radps),
            "search.turn_w_radps",
            "must be 0.05 to nav.w_max_radps",
        )?;
        require(
            within(self.rest_v_mps, 0.0, 0.2),
            "search.rest_v_mps",
            "must be 0 to 0.2 m/s",
        )?;
        require(
            within(self.rest_w_radps, 0.0, 0.5),
            "search.rest_w_radps",
            "must be 0 to 0.5 rad/s",
        )?;
        require(
            self.settle_ms < self.max_stop_ms,
            "search.settle_ms",
            "must be less than search.max_stop_ms (no frame of a stop would be still)",
        )?;
        require(
            (1..=20).contains(&self.frames_per_stop),
            "search.frames_per_stop",
            "must be 1 to 20",
        )?;
        require(
            (100..=60_000).contains(&self.max_stop_ms),
            "search.max_stop_ms",
            "must be 100 to 60000",
        )?;
        require(
            within(self.explore_distance_m, EXPLORE_MIN_M, 20.0),
            "search.explore_distance_m",
            "must be 0.5 (the shortest leg worth driving) to 20 m",
        )?;
        require(
            (1000..=600_000).contains(&self.explore_timeout_ms),
            "search.explore_timeout_ms",
            "must be 1000 to 600000",
        )?;
        require(
            self.lost_after_ms <= 60_000,
            "search.lost_after_ms",
            "must be at most 60000",
        )?;
        require(
            within(self.give_up_s, 1.0, 86_400.0),
            "search.give_up_s",
            "must be 1 to 86400 s",
        )?;
        Ok(())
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
        self.search.validate(&self.nav)?;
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
        let bad = |search: SearchConfig| {
            Config {
                search,
                ..Config::default()
            }
            .validate()
            .unwrap_err()
            .to_string()
        };
        let d = SearchConfig::default();
        let e = bad(SearchConfig {
            rest_w_radps: -1.0,
            ..d.clone()
        });
        assert!(e.contains("search.rest_w_radps"), "{e}");
        let e = bad(SearchConfig {
            settle_ms: d.max_stop_ms,
            ..d.clone()
        });
        assert!(e.contains("search.settle_ms"), "{e}");
        let e = bad(SearchConfig {
            explore_distance_m: 0.4,
            ..d
        });
        assert!(e.contains("search.explore_distance_m"), "{e}");
        let e = toml::from_str::<Config>("deadline = 3")
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field"), "{e}");
    }
}
