//! Trinocular door detection (DESIGN.md sections 1 and 5, "Vision"; the paper's vision
//! section): from the three gray images of the rig to the door pose `x0` and covariance `P0` in
//! the robot frame, the initial state of the door EKF.
//!
//! [`DoorDetector::detect`] runs, per `camera/trinocular` frame (on request or 1 Hz), as the
//! `door-vision` process publishes `door/vision`:
//!
//! 1. [`SegmentDetector`]: line segments in each image, LSD-style (Sobel gradient, pseudo-ordering
//!    by magnitude, region growing within an angle tolerance, rectangle, a-contrario NFA
//!    validation), each line refitted to sub-pixel accuracy from intensity profiles across the
//!    edge, with its offset and angle variances from the pixel noise (and the offset's from an
//!    asymmetric step, where the fit and the gradient's peak disagree, and both where they
//!    disagree differently along the line).
//! 2. [`TrinocularMatcher`]: epipolar matching with the camera pair most transverse to the
//!    segment, verification in the third camera, 3D segments from intersecting back-projected
//!    planes, endpoint covariance propagated from the line fits.
//! 3. [`DoorPattern`]: vertical jambs at door width with a lintel over them (Mahalanobis gates
//!    throughout); a bottom segment means closed; pose and `P0` from the jambs.
//!
//! Door frames have two vertical edges per side (the opening's and the casing's outer edge);
//! [`DoorEdges`] records which pair gave the pose: a lone edge on one side is classified by its
//! top, or the ambiguity is added to `P0`. Fragments of one edge are fused by information.
//!
//! Measured with `robotctl vision-eval --world deploy/worlds --poses 200` on the `libs/sim`
//! renderer, seeds 1 and 2 (2026-12-24). paper-room: 100 % of the fully visible views detected,
//! no false door, median depth / lateral error 1 mm / below 1 mm within 5 m, mean NEES of `P0`
//! 2.84 and 2.76. The 20 worlds pooled: 98.3 % detected on both seeds, 0.5 % and 0.8 % false
//! doors. 90 % or more on every world but decoy-same-wall (89.1 %, 87.2 %): two equal open
//! doors in one wall, nothing to choose the exit by; its false doors (9.0 %, 13.0 %) are all
//! the other door. pillar-hall (93.9 %, 92.9 %) misses most in views where a pillar's outline
//! runs beside a jamb, a few pixels off in every camera.
//!
//! False doors 2 % or less on every other world (hall-door 1.5 % on both seeds: its side
//! doorway, in views where the exit is hidden); median errors within 5 m 2 mm or less; mean
//! NEES 2-4 on all 20 (2.39-3.73 and 2.11-3.51). Seeds 3 and 4, first run on 2026-12-24 (no
//! value was chosen on them, but seed 4 is where the one-line lintel's misread and the
//! leaning line's offset term were found): 98.5 % and 98.4 % pooled, decoy-same-wall the only
//! world under 90 %, mean NEES 2-4 on 19 and 20 of 20 (corner-door 4.06 on seed 3).
//!
//! `cargo bench -p vision`: full detection 10.8-10.9 ms median (p99 12.5-12.9 ms) per
//! rendered paper-room triplet, matching 0.1 ms of it; two runs on 2026-12-24, interleaved
//! with two of the version before the leaning line's offset term (10.7-11.4 ms). The same
//! code had measured 9.6 ms in an earlier session on this machine.
//!
//! Pure: no I/O, no clock, no iceoryx2. Images of the wrong size are an error, never a panic;
//! each call is independent, so a missed frame is simply no observation.
#![forbid(unsafe_code)]

mod config;
mod door;
mod nfa;
mod segments;
mod stereo;
#[cfg(test)]
mod synth;
#[cfg(test)]
mod tests;

pub use config::{
    DoorConfig, Gates, MatchingConfig, SegmentConfig, VisionConfig, VisionConfigError,
};
pub use door::{
    Door, DoorEdges, DoorPattern, DoorState, Jamb, PatternResult, PatternStats, Rejected,
    Rejection, door_pose,
};
pub use segments::{PROFILE_CORRELATION, Segment2, SegmentDetector};
pub use stereo::{Matrix6, Segment3, TrinocularMatcher, triangulate_pair};

use geometry::camera::{RIG_CAMERAS, Rig};

/// An input the detector cannot use.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum VisionError {
    #[error("image {camera}: expected {expected} bytes ({width}x{height}), got {got}")]
    ImageSize {
        camera: usize,
        width: usize,
        height: usize,
        expected: usize,
        got: usize,
    },
}

/// The result of one triplet.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detection {
    /// The best open door, if any: the one nearest the course of a robot pointed at its exit
    /// ([`Door::selection_cost_rad`]: its bearing plus half its view angle). Not the nearest:
    /// a side doorway near the robot would win over the exit ahead. Two identical doors side by
    /// side in one wall, the robot pointed between them, cannot be told apart by any rule
    /// without a prior on the exit's direction: the more central one is reported.
    pub door: Option<Door>,
    /// Every door pattern found: open doors first, then closed ones, each by
    /// [`Door::selection_cost_rad`].
    pub doors: Vec<Door>,
    /// Pairs of jambs that are not doors, with the reason (at most `door.max_rejections`).
    pub rejected: Vec<Rejected>,
    /// Segments found in each image.
    pub segments: [usize; RIG_CAMERAS],
    /// 3D segments reconstructed.
    pub segments_3d: usize,
    pub pattern: PatternStats,
}

/// The whole pipeline for one rig; owns every buffer, so repeated calls allocate only the
/// (small) [`Detection`].
#[derive(Debug, Clone)]
pub struct DoorDetector {
    segmenters: [SegmentDetector; RIG_CAMERAS],
    matcher: TrinocularMatcher,
    pattern: DoorPattern,
}

impl DoorDetector {
    /// Validates `cfg` and sizes the buffers for `rig`'s images.
    pub fn new(rig: &Rig, cfg: &VisionConfig) -> Result<Self, VisionConfigError> {
        let cfg = cfg.validate()?;
        let gates = cfg.gates()?;
        let segmenters = std::array::from_fn(|i| {
            let k = rig.cameras[i].intrinsics;
            SegmentDetector::new(
                k.width as usize,
                k.height as usize,
                &cfg.segments,
                cfg.pixel_noise_sigma,
            )
        });
        Ok(DoorDetector {
            segmenters,
            matcher: TrinocularMatcher::new(
                rig,
                &cfg.matching,
                cfg.segments.endpoint_sigma_px,
                cfg.covariance_scale,
            ),
            pattern: DoorPattern::new(rig, &cfg.door, gates),
        })
    }

    /// Segments, 3D segments, door pattern: images are row-major 8-bit gray, camera `i` of
    /// the rig first.
    pub fn detect(&mut self, images: [&[u8]; RIG_CAMERAS]) -> Result<Detection, VisionError> {
        self.detect_segments(images)?;
        self.reconstruct();
        Ok(self.find_doors())
    }

    /// Stage 1: the segments of each image (see [`Self::segments`]).
    pub fn detect_segments(&mut self, images: [&[u8]; RIG_CAMERAS]) -> Result<(), VisionError> {
        for (camera, (s, img)) in self.segmenters.iter().zip(images).enumerate() {
            let expected = s.width() * s.height();
            if img.len() != expected {
                return Err(VisionError::ImageSize {
                    camera,
                    width: s.width(),
                    height: s.height(),
                    expected,
                    got: img.len(),
                });
            }
        }
        for (s, img) in self.segmenters.iter_mut().zip(images) {
            s.detect(img);
        }
        Ok(())
    }

    /// Stage 2: trinocular matching of the last segments.
    pub fn reconstruct(&mut self) -> &[Segment3] {
        let [a, b, c] = &self.segmenters;
        self.matcher
            .match_segments([a.segments(), b.segments(), c.segments()])
    }

    /// Stage 3: the door pattern on the last 3D segments.
    pub fn find_doors(&mut self) -> Detection {
        let [a, b, c] = &self.segmenters;
        let images = [a.segments(), b.segments(), c.segments()];
        let result = self.pattern.find(self.matcher.segments(), images);
        Detection {
            door: result
                .doors
                .first()
                .filter(|d| d.state == DoorState::Open)
                .copied(),
            segments: std::array::from_fn(|i| self.segmenters[i].segments().len()),
            segments_3d: self.matcher.segments().len(),
            pattern: result.stats,
            doors: result.doors,
            rejected: result.rejected,
        }
    }

    /// The segments of camera `camera` from the last detection.
    pub fn segments(&self, camera: usize) -> &[Segment2] {
        self.segmenters.get(camera).map_or(&[], |s| s.segments())
    }

    /// The 3D segments of the last detection.
    pub fn segments_3d(&self) -> &[Segment3] {
        self.matcher.segments()
    }

    /// The jambs (merged vertical 3D segments) of the last detection.
    pub fn jambs(&self) -> &[Jamb] {
        self.pattern.jambs()
    }
}
