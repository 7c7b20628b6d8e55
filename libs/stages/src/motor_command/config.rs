//! motor-command's config: serde structs with `deny_unknown_fields` and documented defaults,
//! then [`Config::validate`] without I/O.

use crate::config::{ConfigError, require};
use ipc_types::{MAX_V_MPS, MAX_W_RADPS};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// `deploy/config/motor-command.toml`. Every key is optional; the defaults are documented on
/// each field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Line speed (default 9600, the Pioneer's; the simulator's pseudo-terminal ignores it).
    pub baud_rate: u32,
    /// Distance between the wheels, for the turn rate from the wheel speeds (default 0.33 m, a
    /// Pioneer 3-DX, as the simulator's base).
    pub wheelbase_m: f64,
    /// The control cycle: the velocities are sent at least this often (default 50 ms), and at
    /// once when a new command arrives or the deadman stops the base.
    pub cycle_ms: u64,
    /// `PULSE` keep-alives at least this often (default 500 ms; the base's watchdog is ~2 s).
    pub pulse_ms: u64,
    /// No status packet (SIP) for this long: the link is taken as lost (default 500 ms).
    pub sip_timeout_ms: u64,
    /// This many bad or implausible packets in a row (a garbage stream, a confused base) also
    /// reopen the link (default 10).
    pub max_bad_packets_in_row: u32,
    /// How long each SYNC step waits for its echo (default 200 ms).
    pub sync_timeout_ms: u64,
    /// Attempts of the whole SYNC0/1/2 handshake per connection (default 4).
    pub sync_attempts: u32,
    /// First delay before reopening a lost link (default 100 ms); doubles per failed attempt.
    pub retry_initial_ms: u64,
    /// Longest delay between two reopening attempts (default 1000 ms).
    pub retry_max_ms: u64,
    /// Commands beyond these are clamped (default 1.0 m/s, the paper's robot limit, and
    /// 1.75 rad/s, 100 deg/s).
    pub max_v_mps: f64,
    pub max_w_radps: f64,
    /// No command is obeyed longer than this after it arrived, whatever its `valid_until_ns`
    /// says (default 1000 ms; the navigator's commands are valid for a few 100 ms cycles).
    pub max_command_validity_ms: u64,
    /// What the base can physically do; a status packet beyond it (valid checksum, nonsense
    /// content) is dropped, not published: wheel speeds beyond `max_wheel_mps` (default 2.0,
    /// above a Pioneer 3-DX's 1.2 m/s top speed), a turn rate from the wheel speeds beyond
    /// `max_turn_radps`, or a pose step since the last packet
    /// longer than `max_wheel_mps`, or a heading step faster than `max_turn_radps` (default
    /// 2 pi rad/s, above the Pioneer's 300 deg/s), over the time between the two packets, at
    /// least the base's packet period `sip_period_ms` (default 100 ms: packets read together
    /// were sent that far apart).
    pub max_wheel_mps: f64,
    pub max_turn_radps: f64,
    pub sip_period_ms: u64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            baud_rate: 9600,
            wheelbase_m: 0.33,
            cycle_ms: 50,
            pulse_ms: 500,
            sip_timeout_ms: 500,
            max_bad_packets_in_row: 10,
            sync_timeout_ms: 200,
            sync_attempts: 4,
            retry_initial_ms: 100,
            retry_max_ms: 1000,
            max_v_mps: 1.0,
            max_w_radps: 1.75,
            max_command_validity_ms: 1000,
            max_wheel_mps: 2.0,
            max_turn_radps: 2.0 * std::f64::consts::PI,
            sip_period_ms: 100,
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
            self.wheelbase_m.is_finite() && (0.05..=5.0).contains(&self.wheelbase_m),
            "wheelbase_m",
            "must be 0.05 to 5 m",
        )?;
        require(
            (10..=200).contains(&self.cycle_ms),
            "cycle_ms",
            "must be 10 to 200",
        )?;
        require(
            (self.cycle_ms..=1000).contains(&self.pulse_ms),
            "pulse_ms",
            "must be cycle_ms to 1000 (keep-alives at least every second)",
        )?;
        require(
            (150..=10_000).contains(&self.sip_timeout_ms),
            "sip_timeout_ms",
            "must be 150 to 10000",
        )?;
        require(
            (1..=1000).contains(&self.max_bad_packets_in_row),
            "max_bad_packets_in_row",
            "must be 1 to 1000",
        )?;
        require(
            (10..=5000).contains(&self.sync_timeout_ms),
            "sync_timeout_ms",
            "must be 10 to 5000",
        )?;
        require(
            (1..=20).contains(&self.sync_attempts),
            "sync_attempts",
            "must be 1 to 20",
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
        // Within what a motor/command may carry (well inside the wire's i16 mm/s and deg/s).
        require(
            self.max_v_mps.is_finite() && self.max_v_mps > 0.0 && self.max_v_mps <= MAX_V_MPS,
            "max_v_mps",
            "must be in (0, 2]",
        )?;
        require(
            self.max_w_radps.is_finite()
                && self.max_w_radps > 0.0
                && self.max_w_radps <= MAX_W_RADPS,
            "max_w_radps",
            "must be in (0, 2 pi]",
        )?;
        require(
            (self.cycle_ms..=10_000).contains(&self.max_command_validity_ms),
            "max_command_validity_ms",
            "must be cycle_ms to 10000",
        )?;
        // Odometry's own validation refuses twice the command limits (ipc-types).
        require(
            self.max_wheel_mps.is_finite()
                && self.max_wheel_mps >= self.max_v_mps
                && self.max_wheel_mps <= 2.0 * MAX_V_MPS,
            "max_wheel_mps",
            "must be max_v_mps to 4",
        )?;
        require(
            self.max_turn_radps.is_finite()
                && self.max_turn_radps >= self.max_w_radps
                && self.max_turn_radps <= 2.0 * MAX_W_RADPS,
            "max_turn_radps",
            "must be max_w_radps to 4 pi",
        )?;
        require(
            (10..=1000).contains(&self.sip_period_ms),
            "sip_period_ms",
            "must be 10 to 1000",
        )?;
        Ok(self)
    }

    pub fn cycle(&self) -> Duration {
        Duration::from_millis(self.cycle_ms)
    }

    pub fn pulse(&self) -> Duration {
        Duration::from_millis(self.pulse_ms)
    }

    pub fn sip_timeout(&self) -> Duration {
        Duration::from_millis(self.sip_timeout_ms)
    }

    pub fn sync_timeout(&self) -> Duration {
        Duration::from_millis(self.sync_timeout_ms)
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
                wheelbase_m: -1.0,
                ..Config::default()
            })
            .contains("wheelbase_m")
        );
        assert!(
            e(Config {
                pulse_ms: 1500,
                ..Config::default()
            })
            .contains("pulse_ms")
        );
        assert!(
            e(Config {
                max_v_mps: f64::INFINITY,
                ..Config::default()
            })
            .contains("max_v_mps")
        );
        assert!(toml::from_str::<Config>("wheel_base = 0.3").is_err());
        let partial: Config = toml::from_str("cycle_ms = 100").unwrap();
        assert_eq!(partial.wheelbase_m, 0.33);
    }
}
