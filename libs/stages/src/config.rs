//! The one shape of a config error across the stages: the field named, with the reason, or the
//! algorithm crate's own error for its part of the file. Every stage's config is a serde struct
//! with `deny_unknown_fields` and documented defaults, then a `validate()` without I/O that
//! returns this (STYLE.md, "Errors and config").

/// A config value that cannot be used, naming the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("{field}: {reason}")]
    OutOfRange { field: &'static str, reason: String },
    #[error("laser: {0}")]
    Laser(#[from] laser::ConfigError),
    #[error("relocation: {0}")]
    Relocation(#[from] relocation::ConfigError),
    #[error("nav: {0}")]
    Nav(#[from] navigation::ConfigError),
    #[error("vision: {0}")]
    Vision(#[from] vision::VisionConfigError),
}

/// `Ok` when `ok`, else the field's error with `reason`.
pub(crate) fn require(
    ok: bool,
    field: &'static str,
    reason: impl Into<String>,
) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            field,
            reason: reason.into(),
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::ConfigError;
    use serde::{Serialize, de::DeserializeOwned};
    use std::fmt::Debug;

    /// `C`'s defaults validate, and survive TOML both ways: what `--check-config` prints reads
    /// back as the same config.
    fn round_trips<C>(validate: fn(C) -> Result<C, ConfigError>)
    where
        C: Default + Serialize + DeserializeOwned + PartialEq + Debug,
    {
        let c = validate(C::default()).unwrap();
        let back: C = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn every_stage_default_validates_and_round_trips() {
        round_trips(crate::lidar_stream::Config::validate);
        round_trips(crate::motor_command::Config::validate);
        round_trips(crate::camera_capture::Config::validate);
        round_trips(crate::door_vision::Config::validate);
        round_trips(crate::scan_correction::Config::validate);
        round_trips(crate::door_relocation::Config::validate);
        round_trips(crate::navigator::Config::validate);
    }
}
