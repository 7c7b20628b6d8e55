use super::{
    BEAM_MASK_WORDS, BeamMask, Header, MAX_BEAMS, Pose, Qos, check_count, check_finite_f32,
};
use crate::validate::{Invalid, check_finite};
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// A fully motion-corrected scan in polar form, as if every beam had been measured at once from
/// the laser pose at `header.stamp_ns`. Published by scan-correction every N-th scan (1 Hz), for
/// the hole detector.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout,
)]
#[type_name("robot::PlanarScan/v3")]
pub struct PlanarScan {
    pub header: Header,
    /// Odometry pose of the robot at `header.stamp_ns`: relocation aligns the scan with its
    /// odometry-driven prediction through it.
    pub robot_in_odom: Pose,
    /// The laser frame the ranges are in, in the robot frame (the mount `x_RL` of
    /// scan-correction's config, the one place it is configured).
    pub laser_in_robot: Pose,
    pub count: u32,
    pub first_angle_rad: f32,
    pub angle_step_rad: f32,
    pub max_range_m: f32,
    /// Corrected range per beam, in the laser frame; 0 = no return, unless the beam is in
    /// `lost`.
    pub range_m: [f32; MAX_BEAMS],
    /// Beams in `lost`.
    pub lost_beams: u32,
    /// Beams whose range is unknown (range 0; see [`crate::LidarScan::lost`]): the hole
    /// detector must not take them as an opening.
    pub lost: BeamMask,
}

const _: () = assert!(
    core::mem::size_of::<PlanarScan>() == 280 + 48 + 16 + 4 * MAX_BEAMS + 4 + 8 * BEAM_MASK_WORDS
);
const _: () = assert!(core::mem::align_of::<PlanarScan>() == 8);

impl PlanarScan {
    pub fn ranges(&self) -> &[f32] {
        &self.range_m[..(self.count as usize).min(MAX_BEAMS)]
    }
}

topic!(PlanarScan, "scan/planar", Qos::STREAM);

impl PlanarScan {
    fn check(&self) -> Result<(), Invalid> {
        self.robot_in_odom.validate("robot_in_odom")?;
        self.laser_in_robot.validate("laser_in_robot")?;
        let n = check_count("count", self.count, MAX_BEAMS)?;
        if n == 0 {
            return Err(Invalid::new("count", "empty scan"));
        }
        check_finite(
            "geometry",
            &[
                self.first_angle_rad.into(),
                self.angle_step_rad.into(),
                self.max_range_m.into(),
            ],
        )?;
        if self.angle_step_rad == 0.0 || self.max_range_m <= 0.0 {
            return Err(Invalid::new("angle_step_rad", "degenerate scan geometry"));
        }
        check_finite_f32("range_m", &self.range_m[..n])?;
        if self.range_m[..n].iter().any(|&r| r < 0.0) {
            return Err(Invalid::new("range_m", "negative range"));
        }
        self.lost.check("lost", n, self.lost_beams)?;
        if (0..n).any(|i| self.lost.contains(i) && self.range_m[i] != 0.0) {
            return Err(Invalid::new("range_m", "a lost beam has a range"));
        }
        Ok(())
    }
}
