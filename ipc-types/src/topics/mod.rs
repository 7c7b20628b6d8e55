//! One module per topic of DESIGN.md section 3.

/// Makes `$T` a [`Topic`] on `$service` with `$qos`; `validate()` checks the header, then the
/// type's own `check()`.
macro_rules! topic {
    ($T:ty, $service:literal, $qos:expr) => {
        impl $crate::Topic for $T {
            const SERVICE: &'static str = $service;
            const QOS: $crate::Qos = $qos;

            fn header(&self) -> &$crate::Header {
                &self.header
            }

            fn header_mut(&mut self) -> &mut $crate::Header {
                &mut self.header
            }

            fn validate(&self) -> Result<(), $crate::Invalid> {
                self.header.validate()?;
                self.check()
            }
        }
    };
}

mod door_estimate;
mod door_observation;
mod grabbed_frame;
mod ground_truth;
mod heartbeat;
mod lidar_scan;
mod motor_applied;
mod motor_command;
mod odometry;
mod planar_scan;
mod sector_scan;
mod supervisor_control;
mod trinocular_frame;

pub use door_estimate::{DoorEstimate, DoorStatus};
pub use door_observation::{DoorObservation, DoorSource, DoorState};
pub use grabbed_frame::{GrabbedFrame, RGB_BYTES, interleave_channels};
pub use ground_truth::GroundTruth;
pub use heartbeat::Counter;
pub use heartbeat::{Heartbeat, MAX_COUNTERS, MAX_NAME, MAX_REASON, ProcessState};
pub use lidar_scan::{BEAM_MASK_WORDS, BeamMask, LidarScan, MAX_BEAMS};
pub use motor_applied::AppliedCommand;
pub use motor_command::{MAX_V_MPS, MAX_W_RADPS, MotorCommand};
pub use odometry::{Odometry, base_flags};
pub use planar_scan::PlanarScan;
pub use sector_scan::{MAX_SCANS_INTEGRATED, MAX_SECTOR_POINTS, MAX_SECTORS, SectorScan};
pub use supervisor_control::{
    ControlQos, MAX_PROCESSES, ProcessEntry, RequestKind, ResponseStatus, SupervisedState,
    SupervisorRequest, SupervisorResponse,
};
pub use trinocular_frame::{CAMERAS, IMAGE_HEIGHT, IMAGE_PIXELS, IMAGE_WIDTH, TrinocularFrame};

use crate::validate::{Invalid, check_finite};
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// A planar pose `(x, y, theta)`: metres and radians, in the frame the field name gives.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
pub struct Pose {
    pub x_m: f64,
    pub y_m: f64,
    pub theta_rad: f64,
}

impl Pose {
    pub const fn new(x_m: f64, y_m: f64, theta_rad: f64) -> Self {
        Pose {
            x_m,
            y_m,
            theta_rad,
        }
    }

    pub(crate) fn validate(&self, field: &'static str) -> Result<(), Invalid> {
        check_finite(field, &[self.x_m, self.y_m, self.theta_rad])?;
        if self.theta_rad.abs() > core::f64::consts::PI + 1e-9 {
            return Err(Invalid::new(field, "angle not wrapped to (-pi, pi]"));
        }
        Ok(())
    }
}

/// A 2D point in metres, in the frame the field name gives.
#[repr(C)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
pub struct Point2 {
    pub x_m: f32,
    pub y_m: f32,
}

/// Checks a count against the capacity of its array.
pub(crate) fn check_count(field: &'static str, count: u32, max: usize) -> Result<usize, Invalid> {
    if count as usize > max {
        Err(Invalid::new(field, "count exceeds capacity"))
    } else {
        Ok(count as usize)
    }
}

/// Rejects NaN and infinities in `f32` data.
pub(crate) fn check_finite_f32(field: &'static str, values: &[f32]) -> Result<(), Invalid> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Invalid::new(field, "not finite"))
    }
}

pub use crate::{Header, Qos, Topic};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Stage, TraceEvent};

    fn zeroed<T: Topic>() -> Box<T> {
        T::boxed_zeroed()
    }

    fn reason<T: Topic>(s: &T) -> &'static str {
        s.validate().map(|_| "ok").unwrap_or_else(|e| e.reason)
    }

    #[test]
    fn lidar_scan_validation() {
        let mut s = zeroed::<LidarScan>();
        assert_eq!(reason(&*s), "empty scan");
        s.count = 3;
        s.angle_step_rad = 0.01;
        s.max_range_m = 6.5;
        s.range_m[..3].copy_from_slice(&[1.0, 0.0, 2.0]);
        assert_eq!(reason(&*s), "zero time between beams");
        s.beam_dt_ns = 97_656;
        assert_eq!(reason(&*s), "zero scan period");
        s.scan_period_ns = 100_000_000;
        assert_eq!(reason(&*s), "ok");
        s.min_range_m = 0.02;
        s.range_m[2] = 6.5;
        assert_eq!(reason(&*s), "ok");
        s.range_m[2] = 6.6;
        assert_eq!(reason(&*s), "range outside the sensor's limits");
        s.range_m[2] = 0.01;
        assert_eq!(reason(&*s), "range outside the sensor's limits");
        s.range_m[2] = 2.0;
        s.range_m[1] = f32::INFINITY;
        assert_eq!(reason(&*s), "not finite");
        s.range_m[1] = -1.0;
        assert_eq!(reason(&*s), "negative range");
        s.range_m[1] = 1.0;
        s.count = MAX_BEAMS as u32 + 1;
        assert_eq!(reason(&*s), "count exceeds capacity");
        s.count = 3;
        s.min_range_m = 7.0;
        assert_eq!(reason(&*s), "range limits out of order");
        s.min_range_m = 0.0;
        s.header.stamp(Stage::LidarStream, TraceEvent::Acquired, 1);
        s.header.trace[0].event = 77;
        assert_eq!(reason(&*s), "unknown event code");
    }

    #[test]
    fn odometry_and_command_validation() {
        let mut o = zeroed::<Odometry>();
        assert_eq!(reason(&*o), "ok");
        o.pose_odom.theta_rad = 4.0;
        assert_eq!(reason(&*o), "angle not wrapped to (-pi, pi]");
        o.pose_odom.theta_rad = 0.0;
        o.flags = 1 << 20;
        assert_eq!(reason(&*o), "unknown flag bits");
        o.flags = base_flags::MOTORS_ENABLED;
        o.battery_v = -0.1;
        assert_eq!(reason(&*o), "negative battery voltage");
        o.battery_v = 12.5;
        o.v_mps = f64::NAN;
        assert_eq!(reason(&*o), "not finite");
        // what a confused base's packet claims: 32.767 m/s, 198.6 rad/s
        o.v_mps = 32.767;
        assert_eq!(reason(&*o), "faster than any base of this class");
        o.v_mps = -1.2;
        o.w_radps = 198.6;
        assert_eq!(reason(&*o), "turning faster than any base of this class");
        o.w_radps = 5.0;
        assert_eq!(reason(&*o), "ok");

        let mut c = zeroed::<MotorCommand>();
        assert_eq!(reason(&*c), "ok");
        c.v_mps = 5.0;
        assert_eq!(reason(&*c), "beyond any base's speed");
        c.v_mps = 0.0;
        c.w_radps = f64::NEG_INFINITY;
        assert_eq!(reason(&*c), "not finite");

        let mut a = zeroed::<AppliedCommand>();
        assert_eq!(reason(&*a), "ok");
        a.deadman = 1;
        assert_eq!(reason(&*a), "ok", "a deadman stop writes zero velocity");
        a.v_mps = 0.1;
        assert_eq!(reason(&*a), "deadman stop with a non-zero velocity");
        a.deadman = 2;
        assert_eq!(reason(&*a), "flag is neither 0 nor 1");
        a.deadman = 0;
        a.w_radps = f64::NAN;
        assert_eq!(reason(&*a), "not finite");
    }

    #[test]
    fn door_validation() {
        let mut d = zeroed::<DoorObservation>();
        assert_eq!(reason(&*d), "ok", "source none carries no pose");
        d.source = DoorSource::Vision as u8;
        d.covariance = [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.001];
        assert_eq!(reason(&*d), "not positive");
        d.width_m = 0.9;
        assert_eq!(reason(&*d), "ok");
        d.covariance[1] = 0.5;
        assert_eq!(reason(&*d), "covariance not symmetric");
        d.covariance[3] = 0.5;
        assert_eq!(reason(&*d), "covariance not positive semi-definite");
        d.source = 9;
        assert_eq!(reason(&*d), "unknown source code");

        let mut e = zeroed::<DoorEstimate>();
        assert_eq!(reason(&*e), "ok");
        e.status = DoorStatus::Open as u8;
        e.width_m = -0.9;
        assert_eq!(reason(&*e), "negative");
        e.width_m = 0.9;
        assert_eq!(reason(&*e), "ok");
        e.relocations = 3;
        assert_eq!(reason(&*e), "more relocations than planar scans");
        e.planar_scans = 3;
        e.last_mahalanobis_d2 = -1.0;
        assert_eq!(reason(&*e), "negative or NaN");
        e.status = 42;
        assert_eq!(reason(&*e), "unknown status code");
    }

    #[test]
    fn scan_products_validation() {
        let mut s = zeroed::<SectorScan>();
        assert_eq!(reason(&*s), "ok");
        s.sectors = 72;
        s.scans = 1;
        s.count = 73;
        assert_eq!(reason(&*s), "more points than sectors times scans");
        s.count = 2;
        s.point[1].x_m = f32::NAN;
        assert_eq!(reason(&*s), "not finite");
        s.point[1].x_m = 1.0;
        s.laser_in_robot.theta_rad = 4.0;
        assert_eq!(reason(&*s), "angle not wrapped to (-pi, pi]");

        let mut p = zeroed::<PlanarScan>();
        assert_eq!(reason(&*p), "empty scan");
        p.count = 2;
        assert_eq!(reason(&*p), "degenerate scan geometry");
        p.angle_step_rad = 0.004;
        p.max_range_m = 6.5;
        p.range_m[0] = -0.5;
        assert_eq!(reason(&*p), "negative range");
        p.range_m[0] = 0.5;
        p.laser_in_robot.x_m = f64::NAN;
        assert_eq!(reason(&*p), "not finite");

        let mut g = zeroed::<GroundTruth>();
        assert_eq!(reason(&*g), "ok");
        g.flags = 8;
        assert_eq!(reason(&*g), "unknown flag bits");

        let mut f = zeroed::<TrinocularFrame>();
        assert_eq!(reason(&*f), "image size is not 640x480");
        f.width = 640;
        f.height = 480;
        assert_eq!(reason(&*f), "ok");
    }

    /// A sample read back from its bytes is the sample; bytes of another length are refused.
    #[test]
    fn a_sample_is_its_bytes() {
        let mut s = zeroed::<PlanarScan>();
        s.header.seq = 7;
        s.header
            .stamp(Stage::ScanCorrection, TraceEvent::Published, 99);
        s.count = 2;
        s.range_m[1] = 2.5;
        s.laser_in_robot = Pose::new(0.15, 0.0, 0.0);
        assert_eq!(s.bytes().len(), core::mem::size_of::<PlanarScan>());
        let back = PlanarScan::boxed_from_bytes(s.bytes()).unwrap();
        assert_eq!(*back, *s);
        assert!(PlanarScan::boxed_from_bytes(&s.bytes()[1..]).is_none());
    }

    #[test]
    fn service_names_are_unique() {
        let mut names = crate::ALL_SERVICES.to_vec();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), crate::ALL_SERVICES.len());
    }
}
