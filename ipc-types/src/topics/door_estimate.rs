use super::{Header, Pose, Qos};
use crate::validate::{Invalid, check_covariance, check_finite};
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// The tracker's view of the target door.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DoorStatus {
    /// No initial observation yet: there is nothing to drive to.
    Unknown = 0,
    /// Initialised and predicted through odometry; not (recently) confirmed by the laser.
    Predicted = 1,
    /// The laser found the door's hole: relocated, and open.
    Open = 2,
    /// Close enough that the hole must be visible, and it is not: the door is closed.
    Closed = 3,
    /// The estimate's uncertainty grew past use (no relocation for too long): do not drive to it.
    Lost = 4,
}

impl DoorStatus {
    pub fn from_code(c: u8) -> Option<Self> {
        [
            Self::Unknown,
            Self::Predicted,
            Self::Open,
            Self::Closed,
            Self::Lost,
        ]
        .into_iter()
        .find(|s| *s as u8 == c)
    }
}

/// The door EKF's estimate, published by door-relocation on every odometry sample (10 Hz).
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::DoorEstimate/v1")]
pub struct DoorEstimate {
    pub header: Header,
    /// Door centre in the robot frame at `header.stamp_ns`; `theta_rad` is the crossing normal.
    pub door_in_robot: Pose,
    /// Row-major covariance of `door_in_robot`.
    pub covariance: [f64; 9],
    /// The goal beyond the door, in the robot frame.
    pub goal_in_robot: Pose,
    /// Odometry pose of the robot the estimate refers to.
    pub robot_in_odom: Pose,
    pub width_m: f64,
    /// Squared Mahalanobis distance of the last gated hole (`f64::MAX` before the first).
    pub last_mahalanobis_d2: f64,
    /// Planar scans processed.
    pub planar_scans: u32,
    /// Holes of door width seen, over all planar scans.
    pub holes_seen: u32,
    /// Planar scans whose best hole passed the gate and updated the estimate.
    pub relocations: u32,
    /// [`DoorStatus`] code.
    pub status: u8,
    pub _reserved: [u8; 3],
}

const _: () = assert!(core::mem::size_of::<DoorEstimate>() == 280 + 24 + 72 + 24 + 24 + 16 + 16);
const _: () = assert!(core::mem::align_of::<DoorEstimate>() == 8);

impl DoorEstimate {
    pub fn status(&self) -> Option<DoorStatus> {
        DoorStatus::from_code(self.status)
    }
}

topic!(DoorEstimate, "door/estimate", Qos::STREAM);

impl DoorEstimate {
    fn check(&self) -> Result<(), Invalid> {
        let status = self
            .status()
            .ok_or(Invalid::new("status", "unknown status code"))?;
        self.robot_in_odom.validate("robot_in_odom")?;
        if status == DoorStatus::Unknown {
            return Ok(());
        }
        self.door_in_robot.validate("door_in_robot")?;
        self.goal_in_robot.validate("goal_in_robot")?;
        check_covariance("covariance", &self.covariance)?;
        check_finite("width_m", &[self.width_m])?;
        if self.width_m < 0.0 {
            return Err(Invalid::new("width_m", "negative"));
        }
        if self.last_mahalanobis_d2.is_nan() || self.last_mahalanobis_d2 < 0.0 {
            return Err(Invalid::new("last_mahalanobis_d2", "negative or NaN"));
        }
        if self.relocations > self.planar_scans {
            return Err(Invalid::new(
                "relocations",
                "more relocations than planar scans",
            ));
        }
        Ok(())
    }
}
