//! Configuration: serde structs (`deny_unknown_fields`, every key optional) with documented
//! defaults, checked by [`VisionConfig::validate`] without I/O. `deploy/config/door-vision.toml`
//! spells the defaults out.

use geometry::chi2::{self, Confidence};
use serde::{Deserialize, Serialize};

/// A configuration value that cannot be used, with the key and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VisionConfigError {
    #[error("{field}: must be finite, got {value}")]
    NotFinite { field: &'static str, value: f64 },
    #[error("{field}: {reason}")]
    OutOfRange {
        field: &'static str,
        reason: &'static str,
    },
}

fn check(ok: bool, field: &'static str, reason: &'static str) -> Result<(), VisionConfigError> {
    if ok {
        Ok(())
    } else {
        Err(VisionConfigError::OutOfRange { field, reason })
    }
}

fn finite(field: &'static str, value: f64) -> Result<f64, VisionConfigError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(VisionConfigError::NotFinite { field, value })
    }
}

fn positive(field: &'static str, value: f64) -> Result<f64, VisionConfigError> {
    finite(field, value)?;
    check(value > 0.0, field, "must be > 0")?;
    Ok(value)
}

/// Everything the door detector needs (the `door-vision` process loads it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionConfig {
    /// Standard deviation of the image noise, gray levels (default 2.0, the camera's and the
    /// renderer's). Every covariance starts from it.
    pub pixel_noise_sigma: f64,
    /// Factor on every propagated covariance (default 1.25). Calibrate it with the NEES of `P0`
    /// over a Monte-Carlo run: a mean NEES of 3 (3 dof) means honest. 1.25 is `robotctl
    /// vision-eval --world deploy/worlds --poses 100` on the `libs/sim` renderer, seed 1: every
    /// world's mean NEES within 2-4 (2.01-3.89), pooled mean 2.83 and median 2.03 (a chi-square
    /// of 3 dof: 3 and 2.37, so the bulk is still a little conservative and the tail heavy).
    /// Seed 2, not used to choose it: 20 of 20 within 2-4 (2.10-3.64), pooled mean 2.90. It was
    /// 1.35 when the line fits' variance had none of the skew and lean terms; with 1.35, 18 and
    /// 19 worlds (seeds 1 and 2) were within 2-4.
    pub covariance_scale: f64,
    /// Probability of the door pattern's Mahalanobis gates (default 0.99; 0.90, 0.95, 0.99 or
    /// 0.999, the levels `geometry::chi2` tabulates). The matcher's third-camera consistency
    /// gate stays at 0.99 whatever this is: it was tuned with vision-eval at that level.
    pub gate_probability: f64,
    pub segments: SegmentConfig,
    pub matching: MatchingConfig,
    pub door: DoorConfig,
}

impl Default for VisionConfig {
    fn default() -> Self {
        VisionConfig {
            pixel_noise_sigma: 2.0,
            covariance_scale: 1.25,
            gate_probability: 0.99,
            segments: SegmentConfig::default(),
            matching: MatchingConfig::default(),
            door: DoorConfig::default(),
        }
    }
}

/// Line-segment detection in each image (LSD-style region growing and sub-pixel refit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentConfig {
    /// Pixels whose gradient magnitude (3x3 Sobel / 8, gray levels per pixel) is below this
    /// take no part in region growing (default 3.0: 3.5 sigma of the gradient noise at a pixel
    /// noise of 2, and half the peak gradient of a 15-level edge blurred by 0.7 px).
    pub gradient_threshold: f64,
    /// Region growing: a pixel joins when its gradient direction is within this of the
    /// region's (default 22.5 deg, LSD's). Also the "aligned" tolerance of the NFA test.
    pub angle_tolerance_deg: f64,
    /// Shorter segments are dropped (default 15 px).
    pub min_length_px: f64,
    /// A region's rectangle is a segment when `log10(NFA) <= max_log10_nfa` (default 0, LSD's
    /// epsilon = 1: on average less than one false detection per image of pure noise).
    pub max_log10_nfa: f64,
    /// Regions filling less of their rectangle than this are re-grown once with half the angle
    /// tolerance (default 0.7, LSD's).
    pub min_density: f64,
    /// The sub-pixel fit's profile across the edge spans `2 * (this + 1) + 1` pixels centred
    /// on the pixel nearest the line (default 2: 7 pixels, +-3 px, which holds a 0.7 px
    /// blur's whole step wherever the edge falls within its pixel).
    pub fit_half_window_px: u32,
    /// Profiles whose contrast is below this many `pixel_noise_sigma` are not used by the fit
    /// (default 4).
    pub min_profile_contrast_sigmas: f64,
    /// Standard deviation of an endpoint along its segment, px (default 1.5). Only the extent
    /// of 3D segments depends on it, not the door pose.
    pub endpoint_sigma_px: f64,
    /// At most this many segments per image, the longest kept (default 1500).
    pub max_segments: usize,
}

impl Default for SegmentConfig {
    fn default() -> Self {
        SegmentConfig {
            gradient_threshold: 3.0,
            angle_tolerance_deg: 22.5,
            min_length_px: 15.0,
            max_log10_nfa: 0.0,
            min_density: 0.7,
            fit_half_window_px: 2,
            min_profile_contrast_sigmas: 4.0,
            endpoint_sigma_px: 1.5,
            max_segments: 1500,
        }
    }
}

/// Trinocular matching and 3D reconstruction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatchingConfig {
    /// Reconstructed points must lie this far along the ray from the camera (default 0.5 m to
    /// 15 m).
    pub min_depth_m: f64,
    pub max_depth_m: f64,
    /// Two image segments match when their extents, transferred through the candidate 3D line,
    /// overlap by at least this fraction of the shorter (default 0.5).
    pub min_overlap: f64,
    /// Third-camera check: the detected segment's endpoints must lie within this of the
    /// predicted line (default 2.0 px) ...
    pub verify_distance_px: f64,
    /// ... and its direction within this of the predicted one (default 3 deg).
    pub verify_angle_deg: f64,
    /// A pair of cameras triangulates a segment only if the sine of the angle between its
    /// baseline and the segment's back-projected plane is above this (default 0.15); the best
    /// pair of the three is always used.
    pub min_transversality: f64,
}

impl Default for MatchingConfig {
    fn default() -> Self {
        MatchingConfig {
            min_depth_m: 0.5,
            max_depth_m: 15.0,
            min_overlap: 0.5,
            verify_distance_px: 2.0,
            verify_angle_deg: 3.0,
            min_transversality: 0.15,
        }
    }
}

/// The door pattern (DESIGN.md section 5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DoorConfig {
    /// Accepted door widths, the opening's jamb to jamb (default 0.70 to 1.10 m), tested with
    /// the width's standard deviation (a pair is rejected when the interval is out of its
    /// gate). A pair of casing edges, up to `2 * casing_max_m` wider, is tested on its
    /// opening's width (the pair's less twice the casing width the lintel shows).
    pub width_min_m: f64,
    pub width_max_m: f64,
    /// Accepted lintel heights above the floor (default 1.8 to 2.3 m).
    pub height_min_m: f64,
    pub height_max_m: f64,
    /// Shorter vertical 3D segments are not jambs (default 0.6 m).
    pub min_jamb_length_m: f64,
    /// Image segments shorter than this on the door plane are neither lintels nor bottoms
    /// (default 0.15 m).
    pub min_horizontal_length_m: f64,
    /// How far from vertical a real jamb may be, one sigma: added to the reconstruction
    /// covariance in the jambs' verticality test (default 0.5 deg). Lintels and bottoms have
    /// only the hard limit `max_tilt_deg`.
    pub tilt_sigma_deg: f64,
    /// Hard limit on the tilt of lintels and bottoms on the door plane, and the tilt up to which
    /// a jamb is taken as reconstructed (default 6 deg).
    pub max_tilt_deg: f64,
    /// Hard limit on the tilt of jambs, at least `max_tilt_deg`. Unset (the default), it follows
    /// `max_tilt_deg`: [`DoorConfig::JAMB_TILT_MARGIN_DEG`] more, 9 deg at the defaults, so that
    /// a site file that sets only `max_tilt_deg` (written when it was the jambs' limit too) is
    /// neither refused nor left with jambs at 9 deg; `--check-config` then prints no value for
    /// it. A vertical
    /// leaning more than `max_tilt_deg` is still a jamb up to this, but its lean is taken for a
    /// bias of the reconstruction (an edge partly hidden, or merged with a neighbour, in one
    /// image; common from 5 m on, where a pixel of disparity is 20-30 cm of depth): its
    /// position gets one sigma of half the horizontal distance between its ends, along it. The
    /// term starts at `max_tilt_deg` whole, not gradually: without it, or with only the lean
    /// beyond `max_tilt_deg`, vision-eval's `P0` was overconfident (door-clutter-0.8, seed 2,
    /// mean NEES 5.1 either way; 3.3 with it).
    pub max_jamb_tilt_deg: Option<f64>,
    /// A jamb's visible top may end this far below the lintel (default 0.6 m: what is seen
    /// through the door changes behind the jamb's edge and breaks it) ...
    pub jamb_top_below_m: f64,
    /// ... and this far above it (default 0.2 m: the trim's outer edge).
    pub jamb_top_above_m: f64,
    /// Lintel and bottom segments may lie this far out of the jambs' plane, one sigma, beyond
    /// their covariance (default 0.04 m: a trim strip, a recessed leaf).
    pub plane_sigma_m: f64,
    /// Fraction of the door width the lintel segments must cover (default 0.5).
    pub lintel_min_coverage: f64,
    /// A horizontal segment in the door plane between the jambs, lower than this, is the
    /// bottom edge of a closed leaf (default 0.25 m) ...
    pub bottom_max_height_m: f64,
    /// ... when it covers this fraction of the width (default 0.5).
    pub bottom_min_coverage: f64,
    /// Added to each jamb's floor position, one sigma per axis: the frame's own imperfection
    /// (default 0: the renderer's frames are exact, and the propagated covariance alone is
    /// consistent there; 0.01 m made the near NEES 0.01-0.1). Which edge of the frame a jamb
    /// is, is resolved (or its ambiguity added to `P0`) by the casing logic, not by this.
    pub jamb_model_sigma_m: f64,
    /// Bias sigma of a vertical's image line when another vertical edge runs within 3 px of it
    /// in that image (default 0.35 px), falling by a factor e per 0.67 px more separation and
    /// zero from 5 px: the sub-pixel fit's profile window (`+-(fit_half_window_px + 1)` px)
    /// then takes in part of the other edge's step (a 7 cm casing far away or seen
    /// obliquely). Added to the jamb's covariance through its two image columns, correlated
    /// 0.9 between the cameras. Measured with `robotctl vision-eval` over the 20 worlds of
    /// `deploy/worlds/` (robust sigma of the lateral error: 0.35 px at 2.5-3.5 px separation,
    /// 0.17 at 3.5, 0.08 at 4, 0.03 at 4.5, the propagated 0.01-0.02 px from 5 px on). 0
    /// turns the term off.
    pub close_edge_sigma_px: f64,
    /// Doors whose normal is more than this from the line of sight are not accepted (default
    /// 65 deg). Seen more obliquely, a doorway is in a wall along the robot's course, not the
    /// exit it is pointed at, and its far jamb hides behind the near one. 65 is the envelope
    /// `robotctl vision-eval` measures (views within 60 deg of the exit's normal) plus the
    /// pose's angle error: in 2 x 4000 views no exit was estimated beyond 60.6 deg, and the
    /// doors it reported at 65-75 deg were all side doorways (hall-door).
    pub max_view_angle_deg: f64,
    /// Two door candidates whose centres are closer than this are the same door (trim edges);
    /// the narrowest pair is kept (default 0.3 m).
    pub same_door_m: f64,
    /// A vertical on the door line 2 cm to this far outside a jamb is the outer edge of the
    /// frame's casing (default 0.2 m) ...
    pub casing_max_m: f64,
    /// ... and the casing's top must end at least this far above the opening's for the two
    /// kinds of edge to be told apart by their tops (default 0.03 m).
    pub casing_top_min_m: f64,
    /// At most this many rejected candidates are listed in a detection (default 32).
    pub max_rejections: usize,
}

impl DoorConfig {
    /// How much more than `max_tilt_deg` a jamb may lean when `max_jamb_tilt_deg` is unset.
    pub const JAMB_TILT_MARGIN_DEG: f64 = 3.0;

    /// The jambs' tilt limit: `max_jamb_tilt_deg`, or `max_tilt_deg` plus
    /// [`Self::JAMB_TILT_MARGIN_DEG`] when it is unset.
    pub fn jamb_tilt_limit_deg(&self) -> f64 {
        self.max_jamb_tilt_deg
            .unwrap_or(self.max_tilt_deg + Self::JAMB_TILT_MARGIN_DEG)
    }
}

impl Default for DoorConfig {
    fn default() -> Self {
        DoorConfig {
            width_min_m: 0.70,
            width_max_m: 1.10,
            height_min_m: 1.8,
            height_max_m: 2.3,
            min_jamb_length_m: 0.6,
            min_horizontal_length_m: 0.15,
            tilt_sigma_deg: 0.5,
            max_tilt_deg: 6.0,
            max_jamb_tilt_deg: None,
            jamb_top_below_m: 0.6,
            jamb_top_above_m: 0.2,
            plane_sigma_m: 0.04,
            lintel_min_coverage: 0.5,
            bottom_max_height_m: 0.25,
            bottom_min_coverage: 0.5,
            jamb_model_sigma_m: 0.0,
            close_edge_sigma_px: 0.35,
            max_view_angle_deg: 65.0,
            same_door_m: 0.3,
            casing_max_m: 0.2,
            casing_top_min_m: 0.03,
            max_rejections: 32,
        }
    }
}

/// Chi-square gates derived from [`VisionConfig::gate_probability`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gates {
    pub chi2_1: f64,
    pub chi2_2: f64,
}

impl VisionConfig {
    /// Checks every value; the door detector calls it too.
    pub fn validate(self) -> Result<Self, VisionConfigError> {
        positive("pixel_noise_sigma", self.pixel_noise_sigma)?;
        positive("covariance_scale", self.covariance_scale)?;
        finite("gate_probability", self.gate_probability)?;
        self.gates()?;

        let s = &self.segments;
        positive("segments.gradient_threshold", s.gradient_threshold)?;
        let tol = finite("segments.angle_tolerance_deg", s.angle_tolerance_deg)?;
        check(
            (5.0..=45.0).contains(&tol),
            "segments.angle_tolerance_deg",
            "must be in 5..=45",
        )?;
        let len = finite("segments.min_length_px", s.min_length_px)?;
        check(len >= 5.0, "segments.min_length_px", "must be >= 5")?;
        finite("segments.max_log10_nfa", s.max_log10_nfa)?;
        let d = finite("segments.min_density", s.min_density)?;
        check(
            (0.0..=1.0).contains(&d),
            "segments.min_density",
            "must be in 0..=1",
        )?;
        check(
            (1..=4).contains(&s.fit_half_window_px),
            "segments.fit_half_window_px",
            "must be in 1..=4",
        )?;
        positive(
            "segments.min_profile_contrast_sigmas",
            s.min_profile_contrast_sigmas,
        )?;
        positive("segments.endpoint_sigma_px", s.endpoint_sigma_px)?;
        check(
            (1..=100_000).contains(&s.max_segments),
            "segments.max_segments",
            "must be in 1..=100000",
        )?;

        let m = &self.matching;
        let lo = positive("matching.min_depth_m", m.min_depth_m)?;
        let hi = finite("matching.max_depth_m", m.max_depth_m)?;
        check(hi > lo, "matching.max_depth_m", "must exceed min_depth_m")?;
        let o = finite("matching.min_overlap", m.min_overlap)?;
        check(
            o > 0.0 && o <= 1.0,
            "matching.min_overlap",
            "must be in (0, 1]",
        )?;
        positive("matching.verify_distance_px", m.verify_distance_px)?;
        let a = positive("matching.verify_angle_deg", m.verify_angle_deg)?;
        check(a < 45.0, "matching.verify_angle_deg", "must be below 45")?;
        let t = finite("matching.min_transversality", m.min_transversality)?;
        check(
            (0.0..1.0).contains(&t),
            "matching.min_transversality",
            "must be in [0, 1)",
        )?;

        let g = &self.door;
        let wlo = positive("door.width_min_m", g.width_min_m)?;
        let whi = finite("door.width_max_m", g.width_max_m)?;
        check(whi > wlo, "door.width_max_m", "must exceed width_min_m")?;
        let hlo = positive("door.height_min_m", g.height_min_m)?;
        let hhi = finite("door.height_max_m", g.height_max_m)?;
        check(hhi > hlo, "door.height_max_m", "must exceed height_min_m")?;
        positive("door.min_jamb_length_m", g.min_jamb_length_m)?;
        positive("door.min_horizontal_length_m", g.min_horizontal_length_m)?;
        finite("door.tilt_sigma_deg", g.tilt_sigma_deg)?;
        check(
            g.tilt_sigma_deg >= 0.0,
            "door.tilt_sigma_deg",
            "must be >= 0",
        )?;
        let mt = positive("door.max_tilt_deg", g.max_tilt_deg)?;
        check(mt < 45.0, "door.max_tilt_deg", "must be below 45")?;
        match g.max_jamb_tilt_deg {
            Some(mj) => check(
                (mt..45.0).contains(&finite("door.max_jamb_tilt_deg", mj)?),
                "door.max_jamb_tilt_deg",
                "must be at least max_tilt_deg and below 45",
            )?,
            None => check(
                g.jamb_tilt_limit_deg() < 45.0,
                "door.max_tilt_deg",
                "must leave the jambs' limit (it plus JAMB_TILT_MARGIN_DEG while max_jamb_tilt_deg is unset) below 45",
            )?,
        }
        positive("door.jamb_top_below_m", g.jamb_top_below_m)?;
        positive("door.jamb_top_above_m", g.jamb_top_above_m)?;
        finite("door.plane_sigma_m", g.plane_sigma_m)?;
        check(g.plane_sigma_m >= 0.0, "door.plane_sigma_m", "must be >= 0")?;
        for (field, v) in [
            ("door.lintel_min_coverage", g.lintel_min_coverage),
            ("door.bottom_min_coverage", g.bottom_min_coverage),
        ] {
            let v = finite(field, v)?;
            check(v > 0.0 && v <= 1.0, field, "must be in (0, 1]")?;
        }
        let b = finite("door.bottom_max_height_m", g.bottom_max_height_m)?;
        check(
            b >= 0.0 && b < hlo,
            "door.bottom_max_height_m",
            "must be >= 0 and below height_min_m",
        )?;
        finite("door.jamb_model_sigma_m", g.jamb_model_sigma_m)?;
        check(
            g.jamb_model_sigma_m >= 0.0,
            "door.jamb_model_sigma_m",
            "must be >= 0",
        )?;
        finite("door.close_edge_sigma_px", g.close_edge_sigma_px)?;
        check(
            g.close_edge_sigma_px >= 0.0,
            "door.close_edge_sigma_px",
            "must be >= 0",
        )?;
        let v = positive("door.max_view_angle_deg", g.max_view_angle_deg)?;
        check(v < 90.0, "door.max_view_angle_deg", "must be below 90")?;
        finite("door.same_door_m", g.same_door_m)?;
        check(g.same_door_m >= 0.0, "door.same_door_m", "must be >= 0")?;
        let c = finite("door.casing_max_m", g.casing_max_m)?;
        check(c > 0.02, "door.casing_max_m", "must exceed 0.02")?;
        finite("door.casing_top_min_m", g.casing_top_min_m)?;
        check(
            g.casing_top_min_m >= 0.0,
            "door.casing_top_min_m",
            "must be >= 0",
        )?;
        Ok(self)
    }

    /// The chi-square gates of [`Self::gate_probability`].
    pub fn gates(&self) -> Result<Gates, VisionConfigError> {
        let c = Confidence::from_probability(self.gate_probability).ok_or(
            VisionConfigError::OutOfRange {
                field: "gate_probability",
                reason: "must be 0.90, 0.95, 0.99 or 0.999",
            },
        )?;
        match (chi2::quantile(1, c), chi2::quantile(2, c)) {
            (Some(chi2_1), Some(chi2_2)) => Ok(Gates { chi2_1, chi2_2 }),
            _ => Err(VisionConfigError::OutOfRange {
                field: "gate_probability",
                reason: "no chi-square quantile",
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_deployed_file() {
        let d = VisionConfig::default().validate().unwrap();
        // The detector's part of door-vision's config: its `[vision]` tables.
        #[derive(Deserialize)]
        struct DoorVisionFile {
            vision: VisionConfig,
        }
        let text = include_str!("../../../deploy/config/door-vision.toml");
        let file: DoorVisionFile = toml::from_str(text).unwrap();
        assert_eq!(file.vision, d);
        let g = d.gates().unwrap();
        assert!((g.chi2_1 - 6.634_897).abs() < 1e-6 && (g.chi2_2 - 9.210_340).abs() < 1e-6);
    }

    #[test]
    fn unknown_keys_are_rejected_and_missing_ones_default() {
        let c: VisionConfig = toml::from_str("[door]\nwidth_max_m = 1.2\n").unwrap();
        assert_eq!(c.door.width_max_m, 1.2);
        assert_eq!(c.segments, SegmentConfig::default());
        assert!(toml::from_str::<VisionConfig>("[door]\nwidth = 1.2\n").is_err());
        assert!(toml::from_str::<VisionConfig>("sigma = 1\n").is_err());
    }

    #[test]
    fn bad_values_are_named() {
        let mut c = VisionConfig::default();
        c.door.width_max_m = 0.5;
        assert!(matches!(
            c.validate(),
            Err(VisionConfigError::OutOfRange {
                field: "door.width_max_m",
                ..
            })
        ));
        let c = VisionConfig {
            gate_probability: 0.5,
            ..VisionConfig::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("gate_probability")
        );
        // A file that sets max_tilt_deg alone (written when it was the jambs' limit too) moves
        // the jambs' limit with it; one set below the lintels' is refused by name.
        let mut c: VisionConfig = toml::from_str("[door]\nmax_tilt_deg = 10.0").unwrap();
        assert_eq!(c.door.jamb_tilt_limit_deg(), 13.0);
        c.validate().unwrap();
        c.door.max_jamb_tilt_deg = Some(8.0);
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("max_jamb_tilt_deg")
        );
        // Unset, the derived limit's bound is max_tilt_deg's, named as such.
        let mut c = VisionConfig::default();
        c.door.max_tilt_deg = 43.0;
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("door.max_tilt_deg") && e.contains("unset"),
            "{e}"
        );
        let c = VisionConfig {
            pixel_noise_sigma: f64::NAN,
            ..VisionConfig::default()
        };
        assert!(matches!(
            c.validate(),
            Err(VisionConfigError::NotFinite { .. })
        ));
    }
}
