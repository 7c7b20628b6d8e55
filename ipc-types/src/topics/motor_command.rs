use super::{Header, Qos};
use crate::validate::{Invalid, check_finite};
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// A velocity command for the base, published by the navigator each cycle (10 Hz).
///
/// motor-command obeys it until `valid_until_ns` (`CLOCK_MONOTONIC`), then stops the base
/// (deadman), so a dead or late navigator can never leave the robot driving.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::MotorCommand/v1")]
pub struct MotorCommand {
    pub header: Header,
    pub v_mps: f64,
    pub w_radps: f64,
    pub valid_until_ns: u64,
}

const _: () = assert!(core::mem::size_of::<MotorCommand>() == 280 + 24);
const _: () = assert!(core::mem::align_of::<MotorCommand>() == 8);

/// Speeds above these are never a valid command for this class of base. motor-command's own
/// limits (`max_v_mps`, `max_w_radps`) must lie within them, so they also bound how fast the
/// base can really move: consumers of `odometry` take larger motion as a reset.
pub const MAX_V_MPS: f64 = 2.0;
/// See [`MAX_V_MPS`].
pub const MAX_W_RADPS: f64 = 2.0 * core::f64::consts::PI;

topic!(
    MotorCommand,
    "motor/command",
    Qos {
        // Only the newest command counts.
        subscriber_buffer: 2,
        ..Qos::STREAM
    }
);

impl MotorCommand {
    fn check(&self) -> Result<(), Invalid> {
        check_finite("velocity", &[self.v_mps, self.w_radps])?;
        if self.v_mps.abs() > MAX_V_MPS {
            return Err(Invalid::new("v_mps", "beyond any base's speed"));
        }
        if self.w_radps.abs() > MAX_W_RADPS {
            return Err(Invalid::new("w_radps", "beyond any base's turn rate"));
        }
        Ok(())
    }
}
