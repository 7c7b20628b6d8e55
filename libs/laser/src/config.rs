//! Configuration: serde structs (`deny_unknown_fields`) with documented defaults, checked by
//! `validate()` without I/O.

use geometry::Pose2;
use serde::{Deserialize, Serialize};

/// A configuration value that cannot be used, with the field and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("{field}: must be finite, got {value}")]
    NotFinite { field: &'static str, value: f64 },
    #[error("{field}: {reason}")]
    OutOfRange {
        field: &'static str,
        reason: &'static str,
    },
}

pub(crate) fn finite(field: &'static str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ConfigError::NotFinite { field, value })
    }
}

pub(crate) fn require(
    ok: bool,
    field: &'static str,
    reason: &'static str,
) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange { field, reason })
    }
}

/// Angular and timing layout of one scan, as the device reports it (it travels with every
/// `LidarScan` sample, so it is a per-call input rather than fixed config).
///
/// Beam `i` points at `first_angle_rad + i * angle_step_rad` in the laser frame and was measured
/// at `stamp + i * beam_dt_s`, where the stamp is the time of beam 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScanGeometry {
    /// Angle of beam 0 (default -135 deg).
    pub first_angle_rad: f64,
    /// Angle between consecutive beams, counter-clockwise positive (default 0.25 deg).
    pub angle_step_rad: f64,
    /// Time between consecutive beams (default 25 ms / 1440 steps, a UTM-30LX).
    pub beam_dt_s: f64,
    /// Returns closer than this are treated as no return (default 0.02 m).
    pub min_range_m: f64,
    /// Returns farther than this are treated as no return (default 30 m).
    pub max_range_m: f64,
}

impl Default for ScanGeometry {
    fn default() -> Self {
        ScanGeometry {
            first_angle_rad: (-135.0f64).to_radians(),
            angle_step_rad: 0.25f64.to_radians(),
            beam_dt_s: 0.025 / 1440.0,
            min_range_m: 0.02,
            max_range_m: 30.0,
        }
    }
}

impl ScanGeometry {
    pub fn validate(&self) -> Result<(), ConfigError> {
        finite("first_angle_rad", self.first_angle_rad)?;
        let step = finite("angle_step_rad", self.angle_step_rad)?;
        require(
            step.abs() > 1e-9 && step.abs() < 0.5,
            "angle_step_rad",
            "must be non-zero and below 0.5 rad",
        )?;
        let dt = finite("beam_dt_s", self.beam_dt_s)?;
        require(
            (0.0..0.01).contains(&dt),
            "beam_dt_s",
            "must be in [0, 10 ms)",
        )?;
        let lo = finite("min_range_m", self.min_range_m)?;
        let hi = finite("max_range_m", self.max_range_m)?;
        require(lo >= 0.0, "min_range_m", "must be >= 0")?;
        require(hi > lo, "max_range_m", "must exceed min_range_m")?;
        Ok(())
    }

    /// Whether `range_m` is a return: finite, positive (0 is the scan's "no return") and in
    /// `[min_range_m, max_range_m]`.
    pub fn is_return(&self, range_m: f64) -> bool {
        range_m.is_finite()
            && range_m > 0.0
            && (self.min_range_m..=self.max_range_m).contains(&range_m)
    }

    /// Angle of beam `i` in the laser frame.
    pub fn beam_angle(&self, i: usize) -> f64 {
        self.first_angle_rad + i as f64 * self.angle_step_rad
    }
}

/// The fixed laser mount `x_RL`: the laser frame expressed in the robot frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaserMount {
    /// Default 0.15 m forward of the base centre.
    pub x_m: f64,
    pub y_m: f64,
    pub theta_rad: f64,
}

impl Default for LaserMount {
    fn default() -> Self {
        LaserMount {
            x_m: 0.15,
            y_m: 0.0,
            theta_rad: 0.0,
        }
    }
}

impl LaserMount {
    pub fn validate(&self) -> Result<(), ConfigError> {
        finite("mount.x_m", self.x_m)?;
        finite("mount.y_m", self.y_m)?;
        finite("mount.theta_rad", self.theta_rad)?;
        Ok(())
    }

    /// `x_RL` as a pose.
    pub fn pose(&self) -> Pose2 {
        Pose2::new(self.x_m, self.y_m, self.theta_rad)
    }
}

/// Sectoring and multi-scan integration (the navigator's obstacle input).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegrationConfig {
    /// Sectors over the full circle around the laser; sector 0 starts at -pi (default 72, 5 deg).
    pub sectors: usize,
    /// Scans whose representative points are integrated, the current one included (default 10,
    /// one second at 10 Hz, as in the paper).
    pub scans: usize,
    /// A return whose two neighbouring beams both miss it by more than this (or are no-returns)
    /// is an isolated spurious return and is not a sector's representative point (default
    /// 0.15 m; 0 keeps every return). Without it, one speckle near the robot is the nearest
    /// point of its sector for ten scans and pushes the navigator off its path.
    #[serde(default = "default_isolated_return_m")]
    pub isolated_return_m: f64,
}

fn default_isolated_return_m() -> f64 {
    0.15
}

impl Default for IntegrationConfig {
    fn default() -> Self {
        IntegrationConfig {
            sectors: 72,
            scans: 10,
            isolated_return_m: default_isolated_return_m(),
        }
    }
}

impl IntegrationConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        require(
            (4..=4096).contains(&self.sectors),
            "integration.sectors",
            "must be in 4..=4096",
        )?;
        require(
            (1..=100).contains(&self.scans),
            "integration.scans",
            "must be in 1..=100",
        )?;
        require(
            self.isolated_return_m.is_finite() && self.isolated_return_m >= 0.0,
            "integration.isolated_return_m",
            "must be finite and >= 0",
        )?;
        Ok(())
    }
}

/// The hole detector of DESIGN.md section 5.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HoleConfig {
    /// Returns farther than this beyond the predicted door line (the line through the predicted
    /// door edges) are dropped (default 0.3 m: a few sigma of the door's predicted position
    /// plus wall thickness); and an opening whose beams mostly return within this of the line
    /// is blocked ([`crate::Opening::Blocked`]).
    pub edge_margin_m: f64,
    /// Median window on `rho`, odd, 1 (off) to 7 (default 3: removes isolated returns).
    pub median_window: usize,
    /// Accepted hole widths, flank to flank (default 0.7 to 1.1 m).
    pub min_width_m: f64,
    pub max_width_m: f64,
}

impl Default for HoleConfig {
    fn default() -> Self {
        HoleConfig {
            edge_margin_m: 0.3,
            median_window: 3,
            min_width_m: 0.7,
            max_width_m: 1.1,
        }
    }
}

impl HoleConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let m = finite("holes.edge_margin_m", self.edge_margin_m)?;
        require(m >= 0.0, "holes.edge_margin_m", "must be >= 0")?;
        require(
            self.median_window % 2 == 1 && self.median_window <= 7,
            "holes.median_window",
            "must be odd, 1 to 7",
        )?;
        let lo = finite("holes.min_width_m", self.min_width_m)?;
        let hi = finite("holes.max_width_m", self.max_width_m)?;
        require(lo > 0.0, "holes.min_width_m", "must be > 0")?;
        require(hi > lo, "holes.max_width_m", "must exceed min_width_m")?;
        Ok(())
    }
}

/// Everything the laser algorithms need, as the scan-correction and door-relocation processes
/// load it (e.g. a `[laser]` table).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaserConfig {
    pub mount: LaserMount,
    pub integration: IntegrationConfig,
    pub holes: HoleConfig,
}

impl LaserConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.mount.validate()?;
        self.integration.validate()?;
        self.holes.validate()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        LaserConfig::default().validate().unwrap();
        ScanGeometry::default().validate().unwrap();
    }

    #[test]
    fn bad_values_are_named() {
        let mut c = LaserConfig::default();
        c.holes.median_window = 4;
        assert!(matches!(
            c.validate(),
            Err(ConfigError::OutOfRange {
                field: "holes.median_window",
                ..
            })
        ));
        let mut c = LaserConfig::default();
        c.mount.x_m = f64::NAN;
        assert!(matches!(c.validate(), Err(ConfigError::NotFinite { .. })));
        let mut c = LaserConfig::default();
        c.holes.max_width_m = 0.5;
        assert!(c.validate().is_err());
        let g = ScanGeometry {
            angle_step_rad: 0.0,
            ..ScanGeometry::default()
        };
        assert!(g.validate().is_err());
    }

    #[test]
    fn config_rejects_unknown_fields_and_fills_defaults() {
        let c: LaserConfig =
            serde_json::from_str(r#"{"mount": {"x_m": 0.2, "y_m": 0.0, "theta_rad": 0.0}}"#)
                .unwrap();
        assert_eq!(c.mount.x_m, 0.2);
        assert_eq!(c.holes, HoleConfig::default());
        assert!(serde_json::from_str::<LaserConfig>(r#"{"hole": {}}"#).is_err());
        assert!(
            serde_json::from_str::<LaserConfig>(
                r#"{"integration": {"sectors": 72, "scans": 10, "extra": 1}}"#
            )
            .is_err()
        );
    }
}
