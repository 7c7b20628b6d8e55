use super::{Header, Pose, Qos};
use crate::validate::{Invalid, check_covariance, check_finite};
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Whether an observed door is open.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DoorState {
    Unknown = 0,
    Open = 1,
    Closed = 2,
}

impl DoorState {
    pub fn from_code(c: u8) -> Option<Self> {
        [Self::Unknown, Self::Open, Self::Closed]
            .into_iter()
            .find(|s| *s as u8 == c)
    }
}

/// Where an observation comes from.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DoorSource {
    /// No door found in this frame: the pose fields are meaningless.
    None = 0,
    /// The trinocular vision pipeline.
    Vision = 1,
    /// Drawn from the vision system's error model around the simulator's truth.
    Model = 2,
}

impl DoorSource {
    pub fn from_code(c: u8) -> Option<Self> {
        [Self::None, Self::Vision, Self::Model]
            .into_iter()
            .find(|s| *s as u8 == c)
    }
}

/// A door seen by vision: the initial `x0`, `P0` of the door EKF. Published per frame.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::DoorObservation/v1")]
pub struct DoorObservation {
    pub header: Header,
    /// Door centre in the robot frame at `header.stamp_ns`; `theta_rad` is the door normal
    /// pointing away from the robot (the direction in which to cross).
    pub door_in_robot: Pose,
    /// Row-major covariance of `door_in_robot` (m^2, m rad, rad^2).
    pub covariance: [f64; 9],
    pub width_m: f64,
    /// [`DoorState`] code.
    pub state: u8,
    /// [`DoorSource`] code.
    pub source: u8,
    pub _reserved: [u8; 6],
}

const _: () = assert!(core::mem::size_of::<DoorObservation>() == 280 + 24 + 72 + 8 + 8);
const _: () = assert!(core::mem::align_of::<DoorObservation>() == 8);

impl DoorObservation {
    pub fn source(&self) -> Option<DoorSource> {
        DoorSource::from_code(self.source)
    }

    pub fn state(&self) -> Option<DoorState> {
        DoorState::from_code(self.state)
    }
}

topic!(
    DoorObservation,
    "door/vision",
    Qos {
        // A door found once must reach a relocation process started later.
        history: 4,
        ..Qos::STREAM
    }
);

impl DoorObservation {
    fn check(&self) -> Result<(), Invalid> {
        let source = self
            .source()
            .ok_or(Invalid::new("source", "unknown source code"))?;
        self.state()
            .ok_or(Invalid::new("state", "unknown state code"))?;
        if source == DoorSource::None {
            return Ok(());
        }
        self.door_in_robot.validate("door_in_robot")?;
        check_covariance("covariance", &self.covariance)?;
        check_finite("width_m", &[self.width_m])?;
        if self.width_m <= 0.0 {
            return Err(Invalid::new("width_m", "not positive"));
        }
        Ok(())
    }
}
