//! Sensor, base and noise parameters: the optional `[lidar]`, `[odometry]`, `[camera]` and `[render]` tables
//! of a world file (and the optional base keys of `[robot]`). Every field has a documented
//! default; a table only lists what it overrides. Lengths in metres, angles in degrees (`_deg`),
//! times in seconds (`_s`), speeds in m/s.

use crate::error::{WorldError, WorldErrorKind};
use geometry::Pose2;
use serde::Deserialize;

/// The simulated scanning laser (a Hokuyo UTM-class SCIP 2.0 device).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarConfig {
    /// Number of beams. Default 1081.
    pub beams: usize,
    /// Angle of beam 0 in the laser frame: a whole number of angular steps (`360 /
    /// steps_per_rev`, see [`LidarConfig::step_deg`]) in `(-360, 0]`, because it is where the
    /// sensor's `AMIN` step lies from its `AFRT` step. Default -135.
    pub first_angle_deg: f64,
    /// Returns farther than this (or none) read as 0. Default 6.5.
    pub max_range: f64,
    /// Returns nearer than this read as 0. Default 0.02.
    pub min_range: f64,
    /// Gaussian range noise, 1 sigma. Default 0.025.
    pub range_sigma: f64,
    /// Probability that a beam returns a spurious short range instead of the true one. Default 0.002.
    pub spurious_rate: f64,
    /// Spurious returns are uniform in `[min_range, spurious_max_range]`, a range within
    /// `min_range..=max_range` (a world that lowers `max_range` below it must lower this too).
    /// Default 1.0.
    pub spurious_max_range: f64,
    /// One mirror revolution (SCAN at 600 rpm). Default 0.1.
    pub scan_period_s: f64,
    /// Angular steps per revolution (the sensor's `ARES`): beam `i` points at
    /// `first_angle_deg + i * 360 / steps_per_rev` and is measured at
    /// `t0 + i * scan_period_s / steps_per_rev`. The angular step is not a key of its own, so it
    /// cannot disagree with this. Default 1440 (0.25 degrees).
    pub steps_per_rev: u32,
    /// Mount pose of the laser on the robot `[x, y, theta_deg]` (`x_RL`). Default `[0.15, 0, 0]`.
    pub mount: [f64; 3],
    /// Height of the scan plane above the floor; obstacles lower than this are not seen. Default 0.3.
    pub height: f64,
}

impl Default for LidarConfig {
    fn default() -> Self {
        LidarConfig {
            beams: 1081,
            first_angle_deg: -135.0,
            max_range: 6.5,
            min_range: 0.02,
            range_sigma: 0.025,
            spurious_rate: 0.002,
            spurious_max_range: 1.0,
            scan_period_s: 0.1,
            steps_per_rev: 1440,
            mount: [0.15, 0.0, 0.0],
            height: 0.3,
        }
    }
}

impl LidarConfig {
    /// The laser pose in the robot frame.
    pub fn mount_pose(&self) -> Pose2 {
        Pose2::new(self.mount[0], self.mount[1], self.mount[2].to_radians())
    }

    /// Angular step between beams, `360 / steps_per_rev`.
    pub fn step_deg(&self) -> f64 {
        360.0 / f64::from(self.steps_per_rev)
    }

    /// Time between two consecutive beams.
    pub fn beam_dt_s(&self) -> f64 {
        self.scan_period_s / f64::from(self.steps_per_rev)
    }

    /// Angle of beam `i` in the laser frame, radians.
    pub fn beam_angle_rad(&self, i: usize) -> f64 {
        (self.first_angle_deg + i as f64 * self.step_deg()).to_radians()
    }

    /// The beam that points straight ahead (the sensor's `AFRT` when beam 0 is its `AMIN`
    /// step): `-first_angle_deg / step_deg`, a whole number once validated.
    pub fn front_beam(&self) -> u32 {
        (-self.first_angle_deg / self.step_deg())
            .round()
            .clamp(0.0, f64::from(self.steps_per_rev)) as u32
    }

    /// Duration from the first to the last beam of a scan.
    pub fn scan_duration_s(&self) -> f64 {
        self.beams.saturating_sub(1) as f64 * self.beam_dt_s()
    }

    pub(crate) fn validate(&self, origin: &str) -> Result<(), WorldError> {
        let e = |kind| Err(WorldError::new(origin, "lidar", kind));
        let c = Check::new(origin, "lidar");
        c.finite("first_angle_deg", &[self.first_angle_deg])?;
        c.finite("mount", &self.mount)?;
        c.positive("max_range", self.max_range)?;
        c.non_negative("min_range", self.min_range)?;
        c.non_negative("range_sigma", self.range_sigma)?;
        c.positive("spurious_max_range", self.spurious_max_range)?;
        c.positive("scan_period_s", self.scan_period_s)?;
        c.non_negative("height", self.height)?;
        if !(0.0..=1.0).contains(&self.spurious_rate) {
            return e(WorldErrorKind::OutOfRange {
                field: "spurious_rate",
                value: self.spurious_rate,
                expected: "a probability in [0, 1]",
            });
        }
        if self.min_range >= self.max_range {
            return e(WorldErrorKind::OutOfRange {
                field: "min_range",
                value: self.min_range,
                expected: "below max_range",
            });
        }
        // A spurious return is still a range the sensor can report.
        if !(self.min_range..=self.max_range).contains(&self.spurious_max_range) {
            return e(WorldErrorKind::OutOfRange {
                field: "spurious_max_range",
                value: self.spurious_max_range,
                expected: "within min_range..=max_range",
            });
        }
        if self.beams == 0 || self.beams > self.steps_per_rev as usize {
            return e(WorldErrorKind::OutOfRange {
                field: "beams",
                value: self.beams as f64,
                expected: "1 to steps_per_rev (the beams of a scan fit in one revolution)",
            });
        }
        // The PP reply gives the front step as a whole number of steps from beam 0.
        let first_steps = -self.first_angle_deg / self.step_deg();
        if (first_steps - first_steps.round()).abs() > 1e-6
            || first_steps.round() < 0.0
            || first_steps.round() >= f64::from(self.steps_per_rev)
        {
            return e(WorldErrorKind::OutOfRange {
                field: "first_angle_deg",
                value: self.first_angle_deg,
                expected: "a whole number of steps of 360 / steps_per_rev degrees, in (-360, 0]",
            });
        }
        Ok(())
    }
}

/// Encoder odometry errors, in the UMBmark sense (Borenstein & Feng 1996) plus wheel slip.
///
/// The base controls and reports its wheel speeds through the encoders, converted with the
/// *nominal* wheel diameter and wheelbase. The real wheels differ:
/// - `Ed = D_R / D_L` (actual right over left wheel diameter, their mean is nominal): commanded
///   straight motion curves, while odometry says straight.
/// - `Eb = b_actual / b_nominal`: every turn is misjudged by the factor `1/Eb`.
///
/// Each run draws `Ed ~ N(ed, ed_sigma^2)` and `Eb ~ N(eb, eb_sigma^2)` once (one uncalibrated
/// robot per seed), and each wheel slips by a random distance of variance
/// `slip_var_per_m * |distance travelled by the wheel|`, so the random error grows with distance
/// and rotation and does not depend on the step size.
///
/// The defaults make the dead-reckoning position error after a ~9 m drive with a few turns in the
/// paper room a few tens of centimetres (the `odometry_drift_at_the_door` test measures it),
/// enough to miss a 0.9 m door with a 0.6 m robot without relocation.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryConfig {
    /// Mean wheel-diameter ratio. Default 1.0.
    pub ed: f64,
    /// Per-run spread of `Ed`, 1 sigma. Default 0.002.
    pub ed_sigma: f64,
    /// Mean wheelbase ratio. Default 1.0.
    pub eb: f64,
    /// Per-run spread of `Eb`, 1 sigma. Default 0.02.
    pub eb_sigma: f64,
    /// Slip variance per wheel, m^2 per metre travelled. Default 2.0e-5 (4.5 mm after 1 m).
    pub slip_var_per_m: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        OdometryConfig {
            ed: 1.0,
            ed_sigma: 0.002,
            eb: 1.0,
            eb_sigma: 0.02,
            slip_var_per_m: 2.0e-5,
        }
    }
}

impl OdometryConfig {
    /// No systematic and no random error: odometry equals the truth (up to rounding).
    pub fn perfect() -> Self {
        OdometryConfig {
            ed: 1.0,
            ed_sigma: 0.0,
            eb: 1.0,
            eb_sigma: 0.0,
            slip_var_per_m: 0.0,
        }
    }

    pub(crate) fn validate(&self, origin: &str) -> Result<(), WorldError> {
        let c = Check::new(origin, "odometry");
        c.positive("ed", self.ed)?;
        c.positive("eb", self.eb)?;
        c.non_negative("ed_sigma", self.ed_sigma)?;
        c.non_negative("eb_sigma", self.eb_sigma)?;
        c.non_negative("slip_var_per_m", self.slip_var_per_m)?;
        for (field, sigma) in [("ed_sigma", self.ed_sigma), ("eb_sigma", self.eb_sigma)] {
            if sigma > 0.2 {
                return Err(WorldError::new(
                    origin,
                    "odometry",
                    WorldErrorKind::OutOfRange {
                        field,
                        value: sigma,
                        expected: "at most 0.2 (a ratio spread, not a percentage)",
                    },
                ));
            }
        }
        Ok(())
    }
}

/// The vision error model standing in for the trinocular door detector: the door pose error is
/// Gaussian, `depth_sigma` along the viewing ray from the camera to the door centre,
/// `lateral_sigma` across it, and `angle_sigma_deg` on the door orientation (the paper's
/// figures), and the door is seen only within the field of view and range.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Error along the viewing ray, 1 sigma. Default 0.10.
    pub depth_sigma: f64,
    /// Error across the viewing ray, 1 sigma. Default 0.04.
    pub lateral_sigma: f64,
    /// Door orientation error, 1 sigma. Default 3.
    pub angle_sigma_deg: f64,
    /// Camera rig pose on the robot `[x, y, theta_deg]`. Default `[0.1, 0, 0]`.
    pub mount: [f64; 3],
    /// Horizontal field of view. Default 70.
    pub fov_deg: f64,
    /// Farthest door centre the detector finds. Default 12.
    pub max_range: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            depth_sigma: 0.10,
            lateral_sigma: 0.04,
            angle_sigma_deg: 3.0,
            mount: [0.1, 0.0, 0.0],
            fov_deg: 70.0,
            max_range: 12.0,
        }
    }
}

impl CameraConfig {
    /// The camera rig pose in the robot frame.
    pub fn mount_pose(&self) -> Pose2 {
        Pose2::new(self.mount[0], self.mount[1], self.mount[2].to_radians())
    }

    pub(crate) fn validate(&self, origin: &str) -> Result<(), WorldError> {
        let c = Check::new(origin, "camera");
        c.finite("mount", &self.mount)?;
        c.non_negative("depth_sigma", self.depth_sigma)?;
        c.non_negative("lateral_sigma", self.lateral_sigma)?;
        c.non_negative("angle_sigma_deg", self.angle_sigma_deg)?;
        c.positive("fov_deg", self.fov_deg)?;
        c.positive("max_range", self.max_range)?;
        Ok(())
    }
}

/// The camera image renderer ([`crate::Renderer`]): the optional `[render]` table of a world
/// file. Gray levels are 0-255; an albedo of 150 renders as about 150 under the default lighting.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// Sensor noise, 1 sigma, gray levels (a sum of four uniforms: Gaussian to within 3.4 sigma).
    /// Default 2.0.
    pub noise_sigma: f64,
    /// Optical blur: Gaussian sigma in pixels, 0 for none, at most 2. Default 0.7.
    pub blur_sigma_px: f64,
    /// Frame-to-frame exposure variation: the gain of a frame is `exp(N(0, sigma^2))`, shared by
    /// the three cameras, clamped to `[0.6, 1.6]`. Default 0.08.
    pub exposure_sigma: f64,
    /// Per-camera exposure jitter within a frame (independent auto-exposure), log sigma.
    /// Default 0.02.
    pub camera_exposure_sigma: f64,
    /// Fixed per-camera gain mismatch: each camera's gain is uniform in `1 +- gain_spread`,
    /// drawn once per scene. Default 0.03.
    pub gain_spread: f64,
    /// Ceiling height in metres; absent: the tallest wall's height.
    pub ceiling_height: Option<f64>,
    /// Width of a door frame's trim strip on the wall face around the opening, metres. Default 0.07.
    pub trim_width: f64,
    /// Trim albedo minus wall albedo, in gray levels, drawn per door and wall side uniformly in
    /// `[min, max]` with a random sign. Default `[15, 50]`.
    pub trim_contrast: [f64; 2],
    /// Closed-door leaf albedo minus floor albedo, gray levels, `[min, max]` with a random sign.
    /// Default `[30, 60]`.
    pub leaf_contrast: [f64; 2],
    /// Height of the baseboard along the bottom of walls, metres (0 for none). Default 0.08.
    pub baseboard_height: f64,
    /// Relative amplitude of the procedural surface texture. Default 0.04.
    pub texture_amplitude: f64,
    /// Relative brightness change of a vertical surface with its orientation to the (fixed,
    /// per-scene) light direction: `1 + shading * cos(normal, light)`. Default 0.15.
    pub shading: f64,
    /// Brightness falls as `1 / (1 + falloff_per_m * distance)`. Default 0.02.
    pub falloff_per_m: f64,
    /// Seed of the scene's albedos, textures and light direction, mixed with the world's name,
    /// so a world always looks the same. Default 0.
    pub scene_seed: u64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig {
            noise_sigma: 2.0,
            blur_sigma_px: 0.7,
            exposure_sigma: 0.08,
            camera_exposure_sigma: 0.02,
            gain_spread: 0.03,
            ceiling_height: None,
            trim_width: 0.07,
            trim_contrast: [15.0, 50.0],
            leaf_contrast: [30.0, 60.0],
            baseboard_height: 0.08,
            texture_amplitude: 0.04,
            shading: 0.15,
            falloff_per_m: 0.02,
            scene_seed: 0,
        }
    }
}

impl RenderConfig {
    /// No noise, no blur, no exposure variation: for tests that measure geometry in the images.
    pub fn noise_free() -> Self {
        RenderConfig {
            noise_sigma: 0.0,
            blur_sigma_px: 0.0,
            exposure_sigma: 0.0,
            camera_exposure_sigma: 0.0,
            ..RenderConfig::default()
        }
    }

    pub(crate) fn validate(&self, origin: &str) -> Result<(), WorldError> {
        let c = Check::new(origin, "render");
        let range = |field: &'static str, value: f64, max: f64, expected: &'static str| {
            c.non_negative(field, value)?;
            if value > max {
                return Err(c.err(WorldErrorKind::OutOfRange {
                    field,
                    value,
                    expected,
                }));
            }
            Ok(())
        };
        range(
            "noise_sigma",
            self.noise_sigma,
            50.0,
            "at most 50 gray levels",
        )?;
        range("blur_sigma_px", self.blur_sigma_px, 2.0, "at most 2 pixels")?;
        range("exposure_sigma", self.exposure_sigma, 0.5, "at most 0.5")?;
        range(
            "camera_exposure_sigma",
            self.camera_exposure_sigma,
            0.5,
            "at most 0.5",
        )?;
        range("gain_spread", self.gain_spread, 0.5, "at most 0.5")?;
        if let Some(h) = self.ceiling_height {
            c.positive("ceiling_height", h)?;
        }
        range("trim_width", self.trim_width, 0.5, "at most 0.5 m")?;
        for (field, [lo, hi]) in [
            ("trim_contrast", self.trim_contrast),
            ("leaf_contrast", self.leaf_contrast),
        ] {
            range(
                field,
                lo,
                200.0,
                "[min, max] gray levels, 0 <= min <= max <= 200",
            )?;
            range(
                field,
                hi,
                200.0,
                "[min, max] gray levels, 0 <= min <= max <= 200",
            )?;
            if lo > hi {
                return Err(c.err(WorldErrorKind::OutOfRange {
                    field,
                    value: lo,
                    expected: "[min, max] gray levels with min <= max",
                }));
            }
        }
        range(
            "baseboard_height",
            self.baseboard_height,
            1.0,
            "at most 1 m",
        )?;
        range(
            "texture_amplitude",
            self.texture_amplitude,
            0.3,
            "at most 0.3",
        )?;
        range("shading", self.shading, 0.5, "at most 0.5")?;
        range(
            "falloff_per_m",
            self.falloff_per_m,
            1.0,
            "at most 1 per metre",
        )?;
        Ok(())
    }
}

/// The differential-drive base: the optional base keys of the `[robot]` table.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseConfig {
    /// Nominal distance between the wheels. Default 0.33 (a Pioneer 3-DX).
    pub wheelbase: f64,
    /// Wheel speed limit. Default 1.0.
    pub max_wheel_speed: f64,
    /// Wheel acceleration limit, m/s^2. Default 0.5.
    pub max_wheel_accel: f64,
}

impl Default for BaseConfig {
    fn default() -> Self {
        BaseConfig {
            wheelbase: 0.33,
            max_wheel_speed: 1.0,
            max_wheel_accel: 0.5,
        }
    }
}

impl BaseConfig {
    pub(crate) fn validate(&self, origin: &str) -> Result<(), WorldError> {
        let c = Check::new(origin, "robot");
        c.positive("wheelbase", self.wheelbase)?;
        c.positive("max_wheel_speed", self.max_wheel_speed)?;
        c.positive("max_wheel_accel", self.max_wheel_accel)?;
        Ok(())
    }
}

/// Field checks that name the file and the entry.
pub(crate) struct Check<'a> {
    origin: &'a str,
    entry: &'a str,
}

impl<'a> Check<'a> {
    pub(crate) fn new(origin: &'a str, entry: &'a str) -> Self {
        Check { origin, entry }
    }

    pub(crate) fn err(&self, kind: WorldErrorKind) -> WorldError {
        WorldError::new(self.origin, self.entry, kind)
    }

    pub(crate) fn finite(&self, field: &'static str, values: &[f64]) -> Result<(), WorldError> {
        if values.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(self.err(WorldErrorKind::NotFinite { field }))
        }
    }

    pub(crate) fn positive(&self, field: &'static str, value: f64) -> Result<(), WorldError> {
        self.finite(field, &[value])?;
        if value > 0.0 {
            Ok(())
        } else {
            Err(self.err(WorldErrorKind::NotPositive { field, value }))
        }
    }

    pub(crate) fn non_negative(&self, field: &'static str, value: f64) -> Result<(), WorldError> {
        self.finite(field, &[value])?;
        if value >= 0.0 {
            Ok(())
        } else {
            Err(self.err(WorldErrorKind::OutOfRange {
                field,
                value,
                expected: "zero or more",
            }))
        }
    }
}
