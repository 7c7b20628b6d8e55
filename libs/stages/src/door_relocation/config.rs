//! door-relocation's config: serde structs with `deny_unknown_fields` and documented defaults,
//! then [`Config::validate`] without I/O.

use crate::config::{ConfigError, require};
use laser::{HoleConfig, LaserConfig};
use relocation::RelocationConfig;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// `deploy/config/door-relocation.toml`. Every key is optional; the defaults are documented on
/// each field.
///
/// The laser mount `x_RL` is not here: every `scan/planar` sample names it (`laser_in_robot`,
/// from scan-correction's config, the one place it is configured).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Predict with odometry but never correct with laser holes (the paper's baseline; also the
    /// `--no-relocation` flag). Default false.
    pub no_relocation: bool,
    /// An `odometry` sample must arrive within this, or the missed deadline is counted and the
    /// heartbeat says degraded (default 300 ms: three odometry periods).
    pub odometry_deadline_ms: u64,
    /// The tracker state is saved after every planar scan and at least this often while it is
    /// only predicted (default 1000 ms). 0 saves on every odometry sample.
    pub save_period_ms: u64,
    /// A saved state older than this at start is not resumed: the odometry it refers to is
    /// gone (default 30000 ms). A state from before a reboot is never resumed.
    pub max_restore_age_ms: u64,
    /// A door observation taken longer than this before the newest odometry is ignored
    /// (default 5000 ms).
    pub max_observation_age_ms: u64,
    /// Vision observations that must agree before the tracker starts from one (default 2): a
    /// door seen once may be another opening the detector took for the exit (paper-room's side
    /// doorway, when the exit was missed in that frame); two observations agree when their
    /// doors, placed in the odom frame through the odometry at their stamps, pass the EKF's
    /// chi-square gate (3 dof) on the sum of their covariances. 1 starts from the first.
    pub confirm_observations: u32,
    /// A planar scan whose time is farther than this from the newest odometry is skipped
    /// (default 1000 ms).
    pub max_planar_age_ms: u64,
    /// The tracker is re-anchored instead of predicted when the odometry pose moves farther than
    /// this plus 2 m per second between two samples, or turns by more than 0.5 rad plus 2 pi
    /// rad/s ([`crate::poses::odometry_jumped`]: faster than any motor command may drive): the
    /// odometry was reset (default 1.0 m).
    pub max_odometry_jump_m: f64,
    /// Odometry samples kept to place a door observation at its own time (default 64: 6.4 s at
    /// 10 Hz).
    pub odometry_history: usize,
    /// The hole detector (default: 0.3 m margin beyond the door line, median of 3, holes of
    /// 0.7 to 1.1 m).
    pub holes: HoleConfig,
    /// The door EKF: odometry and laser noise, chi-square gate, goal distance, status rules.
    pub relocation: RelocationConfig,
    /// What the robot does when the laser shows the tracked door closed (default `stop`).
    pub closed_door: ClosedDoor,
    /// What the mission knows of where the exit is (default: nothing; see [`ExitPrior`]).
    pub exit: ExitPrior,
}

/// `closed_door`: what a door the laser shows closed (the tracker's status `Closed`) becomes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClosedDoor {
    /// It is published as closed: the navigator stops before it ("door closed").
    #[default]
    Stop,
    /// It is forgotten and never taken again (observations of it are ignored), and no door is
    /// published: the navigator searches for another.
    Search,
}

/// `[exit]`: the exit as the mission knows it, in the odom frame. Its origin is where
/// motor-command began the frame: the robot's pose at the first connection to the base since
/// boot, since the frame survives restarts of the processes (motor-command's saved state), so a
/// prior holds for the first mission after a boot, or after that state is cleared. An observed
/// door that does not fit is not the exit and is ignored. Unset keys rule nothing out. The odom frame drifts, its
/// heading most when the robot turns in place: a search's full sweep can add several degrees
/// (about 7 with a 2 % wheelbase error), so the tolerance must cover the turning the robot
/// does before it sees the exit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExitPrior {
    /// The bearing of the exit's centre from the start, counter-clockwise from the start
    /// heading, deg.
    pub bearing_deg: Option<f64>,
    /// ... within this of `bearing_deg` (default 30 deg).
    pub bearing_tolerance_deg: f64,
    /// The exit's centre is at most this far from the start, m.
    pub max_distance_m: Option<f64>,
}

impl Default for ExitPrior {
    fn default() -> Self {
        ExitPrior {
            bearing_deg: None,
            bearing_tolerance_deg: 30.0,
            max_distance_m: None,
        }
    }
}

impl ExitPrior {
    /// Whether a door centred at `door_in_odom` may be the exit.
    pub fn admits(&self, door_in_odom: &geometry::Vector2<f64>) -> bool {
        let bearing_ok = self.bearing_deg.is_none_or(|b| {
            let off = geometry::wrap_angle(door_in_odom.y.atan2(door_in_odom.x) - b.to_radians());
            off.abs() <= self.bearing_tolerance_deg.to_radians()
        });
        let distance_ok = self.max_distance_m.is_none_or(|d| door_in_odom.norm() <= d);
        bearing_ok && distance_ok
    }

    fn validate(&self) -> Result<(), ConfigError> {
        require(
            self.bearing_deg
                .is_none_or(|b| b.is_finite() && b.abs() <= 360.0),
            "exit.bearing_deg",
            "must be -360 to 360",
        )?;
        require(
            self.bearing_tolerance_deg.is_finite()
                && (0.0..=180.0).contains(&self.bearing_tolerance_deg),
            "exit.bearing_tolerance_deg",
            "must be 0 to 180",
        )?;
        require(
            self.max_distance_m.is_none_or(|d| d.is_finite() && d > 0.0),
            "exit.max_distance_m",
            "must be > 0",
        )
    }
}

impl Default for Config {
    fn default() -> Self {
        Config {
            no_relocation: false,
            odometry_deadline_ms: 300,
            save_period_ms: 1000,
            max_restore_age_ms: 30_000,
            max_observation_age_ms: 5000,
            confirm_observations: 2,
            max_planar_age_ms: 1000,
            max_odometry_jump_m: 1.0,
            odometry_history: 64,
            holes: HoleConfig::default(),
            relocation: RelocationConfig::default(),
            closed_door: ClosedDoor::default(),
            exit: ExitPrior::default(),
        }
    }
}

impl Config {
    pub fn validate(self) -> Result<Self, ConfigError> {
        self.laser().validate()?;
        self.relocation.validate()?;
        self.exit.validate()?;
        require(
            (10..=10_000).contains(&self.odometry_deadline_ms),
            "odometry_deadline_ms",
            "must be 10 to 10000",
        )?;
        require(
            self.save_period_ms <= 60_000,
            "save_period_ms",
            "must be at most 60000",
        )?;
        require(
            (1..=60_000).contains(&self.max_observation_age_ms),
            "max_observation_age_ms",
            "must be 1 to 60000",
        )?;
        require(
            (1..=10).contains(&self.confirm_observations),
            "confirm_observations",
            "must be 1 to 10",
        )?;
        require(
            (1..=60_000).contains(&self.max_planar_age_ms),
            "max_planar_age_ms",
            "must be 1 to 60000",
        )?;
        require(
            self.max_odometry_jump_m.is_finite() && self.max_odometry_jump_m > 0.0,
            "max_odometry_jump_m",
            "must be > 0",
        )?;
        require(
            (2..=10_000).contains(&self.odometry_history),
            "odometry_history",
            "must be 2 to 10000",
        )?;
        // An older observation would be placed at the oldest pose kept, not at its own.
        require(
            self.max_observation_age_ms
                <= (self.odometry_history as u64 - 1) * (ipc_types::CONTROL_PERIOD_NS / 1_000_000),
            "max_observation_age_ms",
            "must be at most (odometry_history - 1) x 100 ms (the odometry kept, at 10 Hz)",
        )?;
        require(
            self.max_restore_age_ms <= 3_600_000,
            "max_restore_age_ms",
            "must be at most 3600000",
        )?;
        Ok(self)
    }

    /// The laser crate's config (its integration part is unused here, and the hole detector's
    /// mount is set from each scan's `laser_in_robot`).
    pub fn laser(&self) -> LaserConfig {
        LaserConfig {
            holes: self.holes,
            ..LaserConfig::default()
        }
    }

    pub fn odometry_deadline(&self) -> Duration {
        Duration::from_millis(self.odometry_deadline_ms)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn bad_values_are_named() {
        let e = |c: Config| c.validate().unwrap_err().to_string();
        let mut c = Config::default();
        c.relocation.gate_probability = 0.5;
        assert!(e(c).contains("gate_probability"));
        c = Config::default();
        c.holes.median_window = 2;
        assert!(e(c).contains("holes.median_window"));
        c = Config {
            odometry_deadline_ms: 0,
            ..Config::default()
        };
        assert!(e(c).contains("odometry_deadline_ms"));
        // 10 s of observation age, 6.4 s of odometry kept.
        c = Config {
            max_observation_age_ms: 10_000,
            ..Config::default()
        };
        assert!(e(c).contains("max_observation_age_ms"));
        c = Config::default();
        c.relocation.goal_distance_m = 0.0;
        assert!(e(c).contains("goal_distance_m"));
        assert!(toml::from_str::<Config>("no_relocaton = true").is_err());
        let partial: Config =
            toml::from_str("no_relocation = true\n[relocation]\ngoal_distance_m = 2.0\n").unwrap();
        assert!(partial.no_relocation);
        assert_eq!(partial.relocation.goal_distance_m, 2.0);
        assert_eq!(partial.relocation.gate_probability, 0.99);
    }
}
