use super::{Header, Pose, Qos};
use crate::validate::{Invalid, check_finite};
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// The simulator's truth, for evaluation only: no pipeline process may subscribe to it.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::GroundTruth/v1")]
pub struct GroundTruth {
    pub header: Header,
    pub robot_in_world: Pose,
    /// The target door's centre in the world frame, `theta_rad` its crossing normal.
    pub door_in_world: Pose,
    pub v_mps: f64,
    pub w_radps: f64,
    /// Simulated time since the start of the run.
    pub sim_time_ns: u64,
    /// [`GroundTruth::COLLISION`] and [`GroundTruth::PASSED_DOOR`] bits.
    pub flags: u32,
    pub _reserved: u32,
}

const _: () = assert!(core::mem::size_of::<GroundTruth>() == 280 + 48 + 16 + 16);
const _: () = assert!(core::mem::align_of::<GroundTruth>() == 8);

impl GroundTruth {
    pub const COLLISION: u32 = 1;
    pub const PASSED_DOOR: u32 = 2;
}

topic!(GroundTruth, "sim/ground_truth", Qos::STREAM);

impl GroundTruth {
    fn check(&self) -> Result<(), Invalid> {
        self.robot_in_world.validate("robot_in_world")?;
        self.door_in_world.validate("door_in_world")?;
        check_finite("velocity", &[self.v_mps, self.w_radps])?;
        if self.flags & !(Self::COLLISION | Self::PASSED_DOOR) != 0 {
            return Err(Invalid::new("flags", "unknown flag bits"));
        }
        Ok(())
    }
}
