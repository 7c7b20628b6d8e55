use super::{Header, Point2, Pose, Qos, check_count, check_finite_f32};
use crate::validate::Invalid;
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Sectors per scan, at most.
pub const MAX_SECTORS: usize = 180;
/// Scans whose representative points are integrated (the paper uses the last 10).
pub const MAX_SCANS_INTEGRATED: usize = 10;
pub const MAX_SECTOR_POINTS: usize = MAX_SECTORS * MAX_SCANS_INTEGRATED;

/// The obstacle points the navigator works on: the representative (nearest) points of the last
/// `scans` scans, each scan sectored on its own, motion corrected and re-expressed in the
/// current laser frame, then sectored again there (laser::ScanIntegrator): at most one point
/// per sector. Published by scan-correction for every scan (10 Hz).
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::SectorScan/v2")]
pub struct SectorScan {
    pub header: Header,
    /// Odometry pose of the robot at the reference time of the newest scan.
    pub robot_in_odom: Pose,
    /// The laser frame the points are in, in the robot frame (the mount `x_RL` of
    /// scan-correction's config, the one place it is configured).
    pub laser_in_robot: Pose,
    /// Sectors per scan.
    pub sectors: u32,
    /// Scans integrated into `point`.
    pub scans: u32,
    /// Points in use in `point`.
    pub count: u32,
    pub _reserved: u32,
    /// In the current laser frame.
    pub point: [Point2; MAX_SECTOR_POINTS],
}

const _: () = assert!(core::mem::size_of::<SectorScan>() == 280 + 48 + 16 + 8 * MAX_SECTOR_POINTS);
const _: () = assert!(core::mem::align_of::<SectorScan>() == 8);

impl SectorScan {
    pub fn points(&self) -> &[Point2] {
        &self.point[..(self.count as usize).min(MAX_SECTOR_POINTS)]
    }
}

topic!(SectorScan, "scan/sectors", Qos::STREAM);

impl SectorScan {
    fn check(&self) -> Result<(), Invalid> {
        self.robot_in_odom.validate("robot_in_odom")?;
        self.laser_in_robot.validate("laser_in_robot")?;
        check_count("sectors", self.sectors, MAX_SECTORS)?;
        check_count("scans", self.scans, MAX_SCANS_INTEGRATED)?;
        let n = check_count("count", self.count, MAX_SECTOR_POINTS)?;
        if n > (self.sectors * self.scans) as usize {
            return Err(Invalid::new(
                "count",
                "more points than sectors times scans",
            ));
        }
        for p in &self.point[..n] {
            check_finite_f32("point", &[p.x_m, p.y_m])?;
        }
        Ok(())
    }
}
