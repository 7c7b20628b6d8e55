use super::{Header, MAX_V_MPS, MAX_W_RADPS, Pose, Qos};
use crate::validate::{Invalid, check_finite};
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Bits of [`Odometry::flags`], from the base's status packet.
pub mod base_flags {
    pub const MOTORS_ENABLED: u32 = 1 << 0;
    pub const LEFT_STALL: u32 = 1 << 1;
    pub const RIGHT_STALL: u32 = 1 << 2;
    pub const BUMPER: u32 = 1 << 3;
    /// The base reports its wheels stopped.
    pub const STOPPED: u32 = 1 << 4;
    pub const ALL: u32 = MOTORS_ENABLED | LEFT_STALL | RIGHT_STALL | BUMPER | STOPPED;
}

/// Integrated wheel odometry of the base, published by motor-command per status packet (10 Hz).
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::Odometry/v1")]
pub struct Odometry {
    pub header: Header,
    /// Pose of the robot in the `odom` frame (unwrapped from the base's wrapping counters).
    pub pose_odom: Pose,
    /// Forward velocity.
    pub v_mps: f64,
    /// Angular velocity, counter-clockwise positive.
    pub w_radps: f64,
    pub battery_v: f32,
    /// [`base_flags`] bits.
    pub flags: u32,
}

const _: () = assert!(core::mem::size_of::<Odometry>() == 280 + 24 + 16 + 8);
const _: () = assert!(core::mem::align_of::<Odometry>() == 8);

impl Odometry {
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }
}

topic!(
    Odometry,
    "odometry",
    Qos {
        // Stages that integrate motion between two samples must not lose one in a burst.
        subscriber_buffer: 16,
        ..Qos::STREAM
    }
);

impl Odometry {
    fn check(&self) -> Result<(), Invalid> {
        self.pose_odom.validate("pose_odom")?;
        check_finite(
            "velocity",
            &[self.v_mps, self.w_radps, self.battery_v.into()],
        )?;
        // Twice what any command may ask of this class of base: beyond it is no base's motion
        // (motor-command drops such status packets before they get here).
        if self.v_mps.abs() > 2.0 * MAX_V_MPS {
            return Err(Invalid::new("v_mps", "faster than any base of this class"));
        }
        if self.w_radps.abs() > 2.0 * MAX_W_RADPS {
            return Err(Invalid::new(
                "w_radps",
                "turning faster than any base of this class",
            ));
        }
        if self.battery_v < 0.0 {
            return Err(Invalid::new("battery_v", "negative battery voltage"));
        }
        if self.flags & !base_flags::ALL != 0 {
            return Err(Invalid::new("flags", "unknown flag bits"));
        }
        Ok(())
    }
}
