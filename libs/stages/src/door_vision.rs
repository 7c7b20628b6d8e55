//! door-vision's step (DESIGN.md sections 1 and 5, "Vision"; the paper's section 3): the
//! trinocular door detector on one `camera/trinocular` frame.
//!
//! [`DoorVision::on_frame`] runs [`vision::DoorDetector`] (segments in each image, trinocular
//! matching, 3D segments, the door pattern) with the rig the frames were taken with, and gives
//! the frame's `door/vision` sample ([`Detected::fill`]):
//! - the best open door: its pose in the robot frame at the frame's exposure time
//!   (`header.stamp_ns`), `P0`, its width, `state = Open`, `source = Vision`;
//! - no open door: `source = None` (door-relocation keeps what it has).
//!
//! The sample carries the frame's trace plus this stage's `received` stamp.

use crate::config::{ConfigError, require};
use crate::poses::pose;
use geometry::camera::Rig;
use geometry::{Matrix3, Pose2};
use ipc_types::{DoorObservation, DoorSource, DoorState, Stage, TraceEvent, TrinocularFrame};
use serde::{Deserialize, Serialize};
use std::time::Duration;
use vision::{Detection, DoorDetector, Rejection, VisionConfig, VisionError};

/// `deploy/config/door-vision.toml`. Every key is optional; the defaults are documented on each
/// field and in [`vision::VisionConfig`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// A frame must arrive within this, or the missed deadline is counted and the heartbeat
    /// says degraded (default 3000 ms: three frame periods at 1 Hz).
    pub frame_deadline_ms: u64,
    /// The detector (segments, matching, door pattern).
    pub vision: VisionConfig,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            frame_deadline_ms: 3000,
            vision: VisionConfig::default(),
        }
    }
}

impl Config {
    pub fn validate(self) -> Result<Self, ConfigError> {
        require(
            (100..=60_000).contains(&self.frame_deadline_ms),
            "frame_deadline_ms",
            "must be 100 to 60000",
        )?;
        let vision = self.vision.validate()?;
        Ok(Config { vision, ..self })
    }

    pub fn frame_deadline(&self) -> Duration {
        Duration::from_millis(self.frame_deadline_ms)
    }
}

/// What one frame gave.
#[derive(Debug)]
pub struct Detected<'a> {
    frame: &'a TrinocularFrame,
    received_ns: u64,
    pub detection: Detection,
}

impl Detected<'_> {
    /// Writes the frame's outcome into a (zeroed) `door/vision` sample.
    pub fn fill(&self, out: &mut DoorObservation) {
        out.header.continue_trace(&self.frame.header);
        out.header
            .stamp(Stage::DoorVision, TraceEvent::Received, self.received_ns);
        out.header.stamp_ns = self.frame.header.stamp_ns;
        match &self.detection.door {
            Some(door) => fill_door(
                out,
                &door.pose,
                &door.covariance,
                door.width_m,
                DoorSource::Vision,
            ),
            None => {
                out.state = DoorState::Unknown as u8;
                out.source = DoorSource::None as u8;
            }
        }
    }

    /// One line on what the frame gave: the door (or none) and the rejected pairs counted by
    /// reason.
    pub fn describe(&self) -> String {
        let d = &self.detection;
        let found = match &d.door {
            Some(door) => format!(
                "open door {:.2} m wide at ({:.2}, {:.2}) m, {:.1} deg",
                door.width_m,
                door.pose.x,
                door.pose.y,
                door.pose.theta.to_degrees()
            ),
            None => "no open door".to_owned(),
        };
        let mut reasons: Vec<(&'static str, usize)> = Vec::new();
        for r in &d.rejected {
            let kind = reason_kind(&r.reason);
            match reasons.iter_mut().find(|(k, _)| *k == kind) {
                Some((_, n)) => *n += 1,
                None => reasons.push((kind, 1)),
            }
        }
        let reasons: Vec<String> = reasons.iter().map(|(k, n)| format!("{k} {n}")).collect();
        format!(
            "{found}; segments {:?}, 3D {}, pairs rejected {} ({})",
            d.segments,
            d.segments_3d,
            d.pattern.rejected,
            reasons.join(", ")
        )
    }
}

/// An open door in a `door/vision` sample: its pose in the robot frame, `P0`, width, source.
fn fill_door(
    out: &mut DoorObservation,
    door_in_robot: &Pose2,
    covariance: &Matrix3<f64>,
    width_m: f64,
    source: DoorSource,
) {
    out.door_in_robot = pose(door_in_robot);
    // Row-major, and symmetric to the last bit (validate() checks it).
    let p = (covariance + covariance.transpose()) * 0.5;
    out.covariance.copy_from_slice(p.transpose().as_slice());
    out.width_m = width_m;
    out.state = DoorState::Open as u8;
    out.source = source as u8;
}

/// Writes a door seen at `stamp_ns` by the simulator's vision error model (robot-sim's
/// `--door-hint`, `robotctl experiment --vision model`) into a (zeroed) `door/vision` sample,
/// `source = Model`: what door-relocation takes like a detection.
pub fn fill_model_observation(
    out: &mut DoorObservation,
    stamp_ns: u64,
    door_in_robot: &Pose2,
    covariance: &Matrix3<f64>,
    width_m: f64,
) {
    out.header.stamp_ns = stamp_ns;
    fill_door(out, door_in_robot, covariance, width_m, DoorSource::Model);
}

fn reason_kind(r: &Rejection) -> &'static str {
    match r {
        Rejection::Width { .. } => "width",
        Rejection::Oblique { .. } => "oblique",
        Rejection::NoLintel { .. } => "no lintel",
        Rejection::JambTops { .. } => "jamb tops",
        Rejection::Closed { .. } => "closed",
        Rejection::Duplicate => "duplicate",
    }
}

/// The step of door-vision: frames in, door observations out. Each frame is detected on its
/// own; the detector keeps only its buffers between frames.
#[derive(Debug)]
pub struct DoorVision {
    detector: DoorDetector,
}

impl DoorVision {
    /// The detector for frames of `rig` (the rig they were taken with).
    pub fn new(cfg: &Config, rig: &Rig) -> Result<Self, ConfigError> {
        Ok(DoorVision {
            detector: DoorDetector::new(rig, &cfg.vision)?,
        })
    }

    /// Detects the door in a frame (validated by the subscriber) received at `received_ns`. An
    /// error is a frame the detector cannot use (its images are not the rig's size).
    pub fn on_frame<'a>(
        &mut self,
        received_ns: u64,
        frame: &'a TrinocularFrame,
    ) -> Result<Detected<'a>, VisionError> {
        let images = [
            &frame.image[0][..],
            &frame.image[1][..],
            &frame.image[2][..],
        ];
        let detection = self.detector.detect(images)?;
        Ok(Detected {
            frame,
            received_ns,
            detection,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn defaults_are_valid_and_a_bad_deadline_is_named() {
        Config::default().validate().unwrap();
        let bad = Config {
            frame_deadline_ms: 5,
            ..Config::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("frame_deadline_ms")
        );
    }
}
