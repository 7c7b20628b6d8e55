//! scan-correction's config: serde structs with `deny_unknown_fields` and documented defaults,
//! then [`Config::validate`] without I/O.

use crate::config::{ConfigError, require};
use ipc_types::{MAX_SCANS_INTEGRATED, MAX_SECTORS};
use laser::{IntegrationConfig, LaserConfig, LaserMount};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// `deploy/config/scan-correction.toml`. Every key is optional; the defaults are documented on
/// each field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// A `lidar/scan` must arrive within this; otherwise the missed deadline is counted and the
    /// heartbeat says degraded (default 150 ms: one and a half scan periods).
    pub scan_deadline_ms: u64,
    /// The odometry sample nearest to a scan's reference time must be at most this far from it,
    /// or the scan is not published (default 300 ms: three odometry periods).
    pub max_odometry_age_ms: u64,
    /// A `scan/planar` is published for every N-th corrected scan (default 10: 1 Hz at 10 Hz).
    pub planar_every: u32,
    /// Consecutive odometry samples farther apart than this plus 2 m per second, or turned by
    /// more than 0.5 rad plus 2 pi rad/s ([`crate::poses::odometry_jumped`]: faster than any
    /// motor command may drive), mean the odometry was reset (a restarted base): the history and
    /// the integration start over (default 1.0 m).
    pub max_odometry_jump_m: f64,
    /// Odometry samples kept to look up the pose and twist at a scan's time (default 32: 3.2 s
    /// at 10 Hz; the lookup needs only the last few).
    pub odometry_history: usize,
    /// When no scan was corrected for this long, the integrated history is dropped: its
    /// obstacles may have moved (default 1000 ms, at most 60000).
    pub integration_reset_gap_ms: u64,
    /// A scan with returns on fewer than this fraction of its beams is not published (default
    /// 0.1). Indoors nearly every beam hits something; a scan of no returns is a blinded or
    /// failing laser, which would otherwise read as free space. The navigator then stops on its
    /// missed deadline.
    pub min_return_fraction: f64,
    /// The laser mount `x_RL` (default 0.15 m forward). The one place it is configured: every
    /// `scan/sectors` and `scan/planar` sample carries it (`laser_in_robot`) to the navigator
    /// and door-relocation.
    pub mount: LaserMount,
    /// Sectors per scan and scans integrated (default 72 sectors, 10 scans). At most
    /// `MAX_SECTORS` (180) sectors and `MAX_SCANS_INTEGRATED` (10) scans: what `SectorScan` holds.
    pub integration: IntegrationConfig,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            scan_deadline_ms: 150,
            max_odometry_age_ms: 300,
            planar_every: 10,
            max_odometry_jump_m: 1.0,
            odometry_history: 32,
            integration_reset_gap_ms: 1000,
            min_return_fraction: 0.1,
            mount: LaserMount::default(),
            integration: IntegrationConfig::default(),
        }
    }
}

impl Config {
    pub fn validate(self) -> Result<Self, ConfigError> {
        self.laser().validate()?;
        require(
            (10..=10_000).contains(&self.scan_deadline_ms),
            "scan_deadline_ms",
            "must be 10 to 10000",
        )?;
        require(
            (1..=10_000).contains(&self.max_odometry_age_ms),
            "max_odometry_age_ms",
            "must be 1 to 10000",
        )?;
        require(
            (1..=1000).contains(&self.planar_every),
            "planar_every",
            "must be 1 to 1000",
        )?;
        require(
            self.max_odometry_jump_m.is_finite() && self.max_odometry_jump_m > 0.0,
            "max_odometry_jump_m",
            "must be > 0",
        )?;
        require(
            (2..=1024).contains(&self.odometry_history),
            "odometry_history",
            "must be 2 to 1024",
        )?;
        require(
            (self.scan_deadline_ms..=60_000).contains(&self.integration_reset_gap_ms),
            "integration_reset_gap_ms",
            "must be scan_deadline_ms to 60000",
        )?;
        require(
            (0.0..=1.0).contains(&self.min_return_fraction),
            "min_return_fraction",
            "must be 0 to 1",
        )?;
        require(
            self.integration.sectors <= MAX_SECTORS,
            "integration.sectors",
            format!("at most {MAX_SECTORS} (the capacity of SectorScan)"),
        )?;
        require(
            self.integration.scans <= MAX_SCANS_INTEGRATED,
            "integration.scans",
            format!("at most {MAX_SCANS_INTEGRATED} (the capacity of SectorScan)"),
        )?;
        Ok(self)
    }

    /// The laser crate's config (the hole detector's part is unused here).
    pub fn laser(&self) -> LaserConfig {
        LaserConfig {
            mount: self.mount,
            integration: self.integration,
            ..LaserConfig::default()
        }
    }

    pub fn scan_deadline(&self) -> Duration {
        Duration::from_millis(self.scan_deadline_ms)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn bad_values_are_named() {
        let e = |c: Config| c.validate().unwrap_err().to_string();
        let mut c = Config {
            planar_every: 0,
            ..Config::default()
        };
        assert!(e(c.clone()).contains("planar_every"));
        c = Config::default();
        c.integration.sectors = 360;
        assert!(e(c.clone()).contains("integration.sectors"), "{}", e(c));
        c = Config::default();
        c.mount.x_m = f64::NAN;
        assert!(e(c).contains("mount.x_m"));
        // In milliseconds, then nanoseconds: unbounded, it overflowed at the second scan.
        c = Config {
            integration_reset_gap_ms: 20_000_000_000_000,
            ..Config::default()
        };
        assert!(e(c).contains("integration_reset_gap_ms"));
        c = Config {
            min_return_fraction: 1.5,
            ..Config::default()
        };
        assert!(e(c).contains("min_return_fraction"));
        assert!(toml::from_str::<Config>("planar_evry = 3").is_err());
        let partial: Config = toml::from_str("planar_every = 5").unwrap();
        assert_eq!(partial.scan_deadline_ms, 150);
    }
}
