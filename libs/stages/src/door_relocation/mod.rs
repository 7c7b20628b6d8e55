//! door-relocation's step (DESIGN.md section 5, "Door EKF" and "Hole detector"; the paper's
//! relocation section): the door tracker with everything around it.
//!
//! Inputs:
//! - `door/vision` ([`Relocator::on_observation`]): while there is no tracker, or it is lost, an
//!   open door seen by vision (or the simulator's model) is a candidate, unless the mission's
//!   exit prior (`[exit]`) rules it out or it is a door the laser showed closed; once
//!   `confirm_observations` consecutive ones agree (see [`Relocator::observe`]) the tracker
//!   starts from the last, `x0 = door_in_robot`, `P0 = covariance`, placed at the odometry
//!   pose of its stamp and predicted to the newest odometry at once. While tracking,
//!   observations change nothing ([`Relocator::wants_observations`] says so, so a harness need
//!   not run vision then). Which door is taken among several: door-vision reports per frame the
//!   one with the lowest selection cost (its bearing plus half its view angle: the most
//!   frontal, squarest door), and the tracker starts from the first door that two consecutive
//!   observations agree on;
//! - `odometry` ([`Relocator::on_odometry`]): every sample predicts the tracker from the pose its
//!   state refers to, and gives a `door/estimate`;
//! - `scan/planar` ([`Relocator::on_planar`]): the hole detector runs on it with the predicted
//!   door (for its distance filter); each hole becomes a `DoorMeasurement` from its flanks,
//!   measured through the laser mount the scan names at the scan's robot pose and re-expressed
//!   in the robot frame of the latest odometry (the frame the EKF state is in); the chi-square
//!   gated update follows, with what the scan shows in the predicted opening (a surface across
//!   it, or beams through it: the tracker's open/closed evidence). A door found closed is
//!   published as closed (`closed_door = "stop"`: the navigator stops before it), or forgotten
//!   for good (`"search"`: no door is published, so the navigator looks for another). With
//!   `no_relocation` the scans are counted (and their holes) but never update the tracker.
//!
//! Output, one per odometry sample ([`Estimated::fill`]): the door in the robot frame,
//! covariance, goal beyond the door, status (tracker unknown -> `Predicted`, open, closed,
//! lost; `Unknown` with no pose while there is no tracker yet), the width (vision's until the
//! first relocation, then the accepted hole's), `last_mahalanobis_d2` (of the last accepted
//! hole, `f64::MAX` before one), and the planar scans, holes and relocations counted since the
//! first start (they survive restarts, through [`Saved`]). It carries the odometry sample's
//! trace plus this stage's `received` stamp, and `header.stamp_ns` is the odometry sample's.
//!
//! [`Relocator::saved`] and [`Relocator::restore`] carry the tracker state, with the odometry
//! pose it refers to, across a restart of the process.

pub mod config;

pub use config::{ClosedDoor, Config, ExitPrior};

use crate::config::ConfigError;
use crate::odometry::{OdomHistory, OdomSample};
use crate::poses::{odometry_jumped, pose, pose2};
use geometry::{Matrix3, Pose2, Vector2};
use ipc_types::{
    BeamMask, DoorEstimate, DoorObservation, DoorSource, DoorState, Header, Odometry, PlanarScan,
    Stage, TraceEvent,
};
use laser::{Beam, HoleDetector};
use relocation::{DoorMeasurement, DoorTracker, DoorView, EkfError, Flank, TrackerState};
use serde::{Deserialize, Serialize};

/// What is saved to resume after a restart (JSON through `runtime::state::JsonState`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Saved {
    /// The tracker: door in the robot frame at `robot_in_odom`, its covariance, status; `None`
    /// when there is none, the last door tracked having been found closed and forgotten.
    pub tracker: Option<TrackerState>,
    /// Centres (odom frame) of the doors the laser showed closed, forgotten under
    /// `closed_door = "search"`: vision's observations of them stay ignored after a restart.
    pub closed_doors: Vec<[f64; 2]>,
    /// The odometry pose (x, y, theta) the tracker state refers to.
    pub robot_in_odom: [f64; 3],
    /// The stamp of that odometry sample (CLOCK_MONOTONIC ns).
    pub odom_stamp_ns: u64,
    pub width_m: f64,
    /// `None` before the first relocation.
    pub last_mahalanobis_d2: Option<f64>,
    pub planar_scans: u32,
    pub holes_seen: u32,
    pub relocations: u32,
}

/// Why a saved state was not resumed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RestoreError {
    #[error("saved state is from before a reboot (its stamp is in the future)")]
    FromTheFuture,
    #[error("saved state is {age_s:.1} s old (limit {limit_s:.1} s)")]
    TooOld { age_s: f64, limit_s: f64 },
    #[error("saved state rejected: {0}")]
    Invalid(#[from] EkfError),
}

/// What a door observation did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObservationOutcome {
    /// The tracker starts from it.
    Initialised,
    /// The tracker was lost; it starts again from it.
    Reinitialised,
    /// No odometry yet: kept until the first sample, then used.
    Pending,
    /// Kept as the candidate until the next observations agree with it
    /// (`confirm_observations`).
    Unconfirmed,
    /// It disagreed with the candidate, which it replaces: a confirmation rejected (another
    /// opening seen, or the same one too far off).
    Replaced,
    /// Not used, with the reason.
    Ignored(&'static str),
}

/// A planar scan's ranges on the grid `first_rad + i * step_rad`: 0 is no return, unless the
/// beam is in `lost` (unknown, damaged on the line).
#[derive(Debug, Clone, Copy)]
pub struct Ranges<'a> {
    pub first_rad: f64,
    pub step_rad: f64,
    pub ranges: &'a [f32],
    pub lost: &'a BeamMask,
}

/// What a planar scan did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanarOutcome {
    /// The scan was not used, with the reason.
    pub skipped: Option<&'static str>,
    /// Holes of door width found.
    pub holes: usize,
    /// A hole passed the gate and relocated the door.
    pub relocated: bool,
    /// Smallest `D^2` among the holes.
    pub d2_min: Option<f64>,
    /// What the scan showed in the predicted opening (the open/closed evidence).
    pub view: Option<DoorView>,
    /// The door was found closed and, under `closed_door = "search"`, forgotten.
    pub forgot_closed_door: bool,
}

/// A door seen by vision: `door_in_robot` at `stamp_ns`, with its covariance `P0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub stamp_ns: u64,
    pub door_in_robot: Pose2,
    pub covariance: Matrix3<f64>,
    pub width_m: f64,
}

impl Observation {
    /// The observation of a (validated) `door/vision` sample; `None` when it saw no open door
    /// (door-vision reports only open ones: a closed door is nothing to drive to).
    pub fn from_sample(o: &DoorObservation) -> Option<Self> {
        let seen = matches!(o.source(), Some(DoorSource::Vision | DoorSource::Model));
        (seen && o.state() == Some(DoorState::Open)).then(|| Observation {
            stamp_ns: o.header.stamp_ns,
            door_in_robot: pose2(&o.door_in_robot),
            covariance: Matrix3::from_row_slice(&o.covariance),
            width_m: o.width_m,
        })
    }
}

/// The step of door-relocation: the door tracker with everything around it: the odometry it
/// refers to, the hole detector, the counters that go into `door/estimate`.
#[derive(Debug)]
pub struct Relocator {
    cfg: Config,
    detector: HoleDetector,
    beams: Vec<Beam>,
    /// Per beam of the planar scan: unknown (lost on the line).
    lost: Vec<bool>,
    measurements: Vec<DoorMeasurement>,
    widths: Vec<f64>,
    /// The last odometry samples, to place an observation at its own time.
    odometry: OdomHistory,
    tracker: Option<DoorTracker>,
    /// The odometry pose the tracker state refers to (without a tracker, the newest), and its
    /// stamp.
    tracker_pose: Pose2,
    tracker_stamp_ns: u64,
    pending: Option<Observation>,
    candidate: Option<Candidate>,
    /// Doors the laser showed closed, forgotten under `closed_door = "search"` (centres, odom
    /// frame).
    closed: Vec<Vector2<f64>>,
    width_m: f64,
    last_d2: Option<f64>,
    planar_scans: u32,
    holes_seen: u32,
    relocations: u32,
}

/// An observed door centred within this of a door found closed is that door: less than half
/// the spacing of two doorways side by side.
const SAME_CLOSED_DOOR_M: f64 = 0.6;

/// A vision observation waiting for confirmation: its door in the odom frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Candidate {
    door_in_odom: Pose2,
    covariance: Matrix3<f64>,
    /// Consecutive observations that agreed, this one included.
    agreeing: u32,
}

/// `m` measured in a frame `t` (expressed in the current robot frame), in the current frame:
/// `z' = t (+) z`, `R' = J R J^T` with `J = J2+(t)`. The uncertainty of `t` itself (odometry over
/// a fraction of a second) is neglected.
fn re_express(
    m: &DoorMeasurement,
    t: &Pose2,
) -> Result<DoorMeasurement, relocation::MeasurementError> {
    let j = t.j2_compose();
    DoorMeasurement::new(t.compose(&m.z), j * m.r * j.transpose())
}

/// The estimate one odometry sample gives ([`Relocator::on_odometry`]), to write into a
/// `door/estimate` sample.
#[derive(Debug)]
pub struct Estimated<'a> {
    relocator: &'a Relocator,
    trigger: &'a Header,
    received_ns: u64,
    /// Why the odometry was not continuous, if it was not: it went back in time (the history
    /// is dropped), or jumped (the tracker is re-anchored without a prediction).
    pub anomaly: Option<&'static str>,
}

impl Estimated<'_> {
    /// Writes the estimate into a (zeroed) `door/estimate` sample.
    pub fn fill(&self, e: &mut DoorEstimate) {
        e.header.continue_trace(self.trigger);
        e.header.stamp(
            Stage::DoorRelocation,
            TraceEvent::Received,
            self.received_ns,
        );
        e.header.stamp_ns = self.trigger.stamp_ns;
        self.relocator.fill(e);
    }
}

impl Relocator {
    pub fn new(cfg: &Config) -> Result<Self, ConfigError> {
        Ok(Relocator {
            cfg: cfg.clone(),
            detector: HoleDetector::new(&cfg.laser())?,
            beams: Vec::with_capacity(ipc_types::MAX_BEAMS),
            lost: Vec::with_capacity(ipc_types::MAX_BEAMS),
            measurements: Vec::with_capacity(16),
            widths: Vec::with_capacity(16),
            odometry: OdomHistory::new(cfg.odometry_history),
            tracker: None,
            tracker_pose: Pose2::IDENTITY,
            tracker_stamp_ns: 0,
            pending: None,
            candidate: None,
            closed: Vec::new(),
            width_m: 0.0,
            last_d2: None,
            planar_scans: 0,
            holes_seen: 0,
            relocations: 0,
        })
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }

    pub fn tracker(&self) -> Option<&DoorTracker> {
        self.tracker.as_ref()
    }

    /// Whether a vision observation can change anything now: only while there is no tracker
    /// or it is lost ([`Self::on_observation`] ignores them otherwise). A caller that must pay
    /// for each observation (rendering and detecting, in the harness) asks this first.
    pub fn wants_observations(&self) -> bool {
        self.tracker
            .as_ref()
            .is_none_or(|t| t.status() == relocation::DoorStatus::Lost)
    }

    /// The newest odometry sample (stamp, pose).
    pub fn newest_odometry(&self) -> Option<(u64, Pose2)> {
        self.odometry.newest().map(|s| (s.stamp_ns, s.pose))
    }

    /// Planar scans used, and those that relocated the door, since the first door.
    pub fn planar_counts(&self) -> (u32, u32) {
        (self.planar_scans, self.relocations.min(self.planar_scans))
    }

    /// The state to save, once there is one: a tracker, or a door found closed.
    pub fn saved(&self) -> Option<Saved> {
        if self.tracker.is_none() && self.closed.is_empty() {
            return None;
        }
        Some(Saved {
            tracker: self.tracker.as_ref().map(DoorTracker::state),
            closed_doors: self.closed.iter().map(|c| [c.x, c.y]).collect(),
            robot_in_odom: [
                self.tracker_pose.x,
                self.tracker_pose.y,
                self.tracker_pose.theta,
            ],
            odom_stamp_ns: self.tracker_stamp_ns,
            width_m: self.width_m,
            last_mahalanobis_d2: self.last_d2,
            planar_scans: self.planar_scans,
            holes_seen: self.holes_seen,
            relocations: self.relocations,
        })
    }

    /// Resumes from a saved state at `now_ns`. The next odometry sample predicts from the saved
    /// odometry pose to its own, so the estimate continues where it was.
    pub fn restore(&mut self, s: &Saved, now_ns: u64) -> Result<(), RestoreError> {
        if s.odom_stamp_ns > now_ns {
            return Err(RestoreError::FromTheFuture);
        }
        let age_s = (now_ns - s.odom_stamp_ns) as f64 * 1e-9;
        let limit_s = self.cfg.max_restore_age_ms as f64 * 1e-3;
        if age_s > limit_s {
            return Err(RestoreError::TooOld { age_s, limit_s });
        }
        let [x, y, theta] = s.robot_in_odom;
        let p = Pose2::new(x, y, theta);
        if !p.is_finite() || !s.width_m.is_finite() {
            return Err(RestoreError::Invalid(EkfError::NotFinite(
                "saved odometry pose",
            )));
        }
        let closed: Vec<Vector2<f64>> = s
            .closed_doors
            .iter()
            .map(|&[x, y]| Vector2::new(x, y))
            .collect();
        if closed.iter().any(|c| !c.iter().all(|v| v.is_finite())) {
            return Err(RestoreError::Invalid(EkfError::NotFinite(
                "saved closed door",
            )));
        }
        self.tracker = s
            .tracker
            .as_ref()
            .map(|t| DoorTracker::restore(t, &self.cfg.relocation))
            .transpose()?;
        self.closed = closed;
        self.tracker_pose = p;
        self.tracker_stamp_ns = s.odom_stamp_ns;
        self.width_m = s.width_m;
        self.last_d2 = s.last_mahalanobis_d2.filter(|d| d.is_finite() && *d >= 0.0);
        self.planar_scans = s.planar_scans;
        self.holes_seen = s.holes_seen;
        self.relocations = s.relocations.min(s.planar_scans);
        Ok(())
    }

    /// One `odometry` sample (validated by the subscriber), received at `received_ns`: predicts
    /// the tracker from the pose its state refers to and gives the estimate to publish. An
    /// error (the EKF refused the prediction) publishes nothing.
    pub fn on_odometry<'a>(
        &'a mut self,
        received_ns: u64,
        o: &'a Odometry,
    ) -> Result<Estimated<'a>, EkfError> {
        let anomaly = self.odometry_at(OdomSample::of(o))?;
        Ok(Estimated {
            relocator: self,
            trigger: &o.header,
            received_ns,
            anomaly,
        })
    }

    /// One odometry sample: predicts the tracker from the pose its state refers to.
    ///
    /// Returns a reason when the odometry was not continuous: it went back in time or jumped
    /// (the history is dropped), and a jump farther than the base can drive or turn in the
    /// time since the tracker's pose ([`crate::poses::odometry_jumped`]: an odometry reset)
    /// re-anchors the tracker at the new pose without a prediction, i.e. the robot is taken not
    /// to have moved; the next planar scans correct what that assumption gets wrong.
    fn odometry_at(&mut self, sample: OdomSample) -> Result<Option<&'static str>, EkfError> {
        let (stamp_ns, new) = (sample.stamp_ns, sample.pose);
        let went_back = self
            .odometry
            .newest()
            .is_some_and(|n| stamp_ns < n.stamp_ns);
        let reset = self.odometry.push(sample, self.cfg.max_odometry_jump_m);
        let mut anomaly = (reset && went_back).then_some("odometry went back in time");
        if let Some(pending) = self.pending.take() {
            // Observed before any odometry: taken as seen from this first pose.
            if stamp_ns.saturating_sub(pending.stamp_ns)
                <= self.cfg.max_observation_age_ms * 1_000_000
                && self.ruled_out(&pending, &new).is_none()
                && self.confirmed(&pending, new).is_ok()
            {
                self.start(&pending, new, stamp_ns)?;
            }
            return Ok(anomaly);
        }
        if let Some(t) = &mut self.tracker {
            let dt_s = stamp_ns.saturating_sub(self.tracker_stamp_ns) as f64 * 1e-9;
            if odometry_jumped(&self.tracker_pose, &new, dt_s, self.cfg.max_odometry_jump_m) {
                anomaly = Some("odometry jumped (reset?): tracker re-anchored without prediction");
            } else {
                t.predict_odometry(&self.tracker_pose, &new)?;
            }
        }
        self.tracker_pose = new;
        self.tracker_stamp_ns = stamp_ns;
        Ok(anomaly)
    }

    /// Whether `o`, seen from the odometry pose `at`, completes `confirm_observations`
    /// consecutive observations of one door: each agrees with the previous one when their doors
    /// in the odom frame pass the EKF's gate on the sum of their covariances (the odometry
    /// between them, a second or two, is neglected). Otherwise `o` becomes the candidate
    /// (returned: `Unconfirmed`, or `Replaced` when it disagreed with the one before).
    fn confirmed(&mut self, o: &Observation, at: Pose2) -> Result<(), ObservationOutcome> {
        let j = at.j2_compose();
        let door_in_odom = at.compose(&o.door_in_robot);
        let covariance = j * o.covariance * j.transpose();
        let agrees = self.candidate.is_some_and(|c| {
            let e = geometry::Vector3::new(
                door_in_odom.x - c.door_in_odom.x,
                door_in_odom.y - c.door_in_odom.y,
                geometry::wrap_angle(door_in_odom.theta - c.door_in_odom.theta),
            );
            let gate = self.cfg.relocation.gate().unwrap_or(f64::INFINITY);
            (covariance + c.covariance)
                .try_inverse()
                .is_some_and(|inv| (e.transpose() * inv * e)[0] <= gate)
        });
        let agreeing = match self.candidate {
            Some(c) if agrees => c.agreeing + 1,
            _ => 1,
        };
        let replaced = self.candidate.is_some() && !agrees;
        if agreeing >= self.cfg.confirm_observations {
            self.candidate = None;
            return Ok(());
        }
        self.candidate = Some(Candidate {
            door_in_odom,
            covariance,
            agreeing,
        });
        Err(if replaced {
            ObservationOutcome::Replaced
        } else {
            ObservationOutcome::Unconfirmed
        })
    }

    /// Why `o`, seen from the odometry pose `at`, is not a door to track, if it is not: the
    /// exit prior rules it out, or it is a door the laser showed closed.
    fn ruled_out(&self, o: &Observation, at: &Pose2) -> Option<&'static str> {
        let centre = at.compose(&o.door_in_robot).position();
        if !self.cfg.exit.admits(&centre) {
            Some("not where the exit prior says the exit is")
        } else if self
            .closed
            .iter()
            .any(|c| (c - centre).norm() <= SAME_CLOSED_DOOR_M)
        {
            Some("a door the laser showed closed")
        } else {
            None
        }
    }

    fn start(&mut self, o: &Observation, at: Pose2, stamp_ns: u64) -> Result<(), EkfError> {
        let (x0, p0) = (o.door_in_robot, o.covariance);
        match &mut self.tracker {
            Some(t) => t.reinitialize(x0, p0)?,
            None => self.tracker = Some(DoorTracker::new(x0, p0, &self.cfg.relocation)?),
        }
        self.tracker_pose = at;
        self.tracker_stamp_ns = stamp_ns;
        self.width_m = o.width_m;
        self.last_d2 = None;
        Ok(())
    }

    /// One `door/vision` sample (validated by the subscriber): an open door seen is an
    /// [`Observation`] ([`Self::observe`]); anything else is ignored.
    pub fn on_observation(&mut self, o: &DoorObservation) -> Result<ObservationOutcome, EkfError> {
        match Observation::from_sample(o) {
            Some(obs) => self.observe(&obs),
            None => Ok(ObservationOutcome::Ignored("no open door seen")),
        }
    }

    /// A door observation. Used when there is no tracker yet, or when it is lost, once
    /// `confirm_observations` consecutive observations agree (see [`Self::confirmed`]);
    /// ignored while tracking (the laser relocates a tracked door better than a new fix would,
    /// and a fix of another door would throw the track away).
    ///
    /// The observation describes the door at its own stamp; the robot has moved since. The
    /// tracker starts at the odometry pose of that stamp (interpolated in the history) and is
    /// predicted to the newest odometry pose at once.
    pub fn observe(&mut self, o: &Observation) -> Result<ObservationOutcome, EkfError> {
        if !self.wants_observations() {
            return Ok(ObservationOutcome::Ignored("already tracking"));
        }
        let lost = self.tracker.is_some();
        let Some((newest_ns, newest)) = self.newest_odometry() else {
            self.pending = Some(*o);
            return Ok(ObservationOutcome::Pending);
        };
        let max_age_ns = self.cfg.max_observation_age_ms * 1_000_000;
        if newest_ns.saturating_sub(o.stamp_ns) > max_age_ns {
            return Ok(ObservationOutcome::Ignored(
                "older than max_observation_age_ms",
            ));
        }
        let at = self
            .odometry
            .at(o.stamp_ns, max_age_ns)
            .map_or(newest, |(p, _)| p);
        if let Some(why) = self.ruled_out(o, &at) {
            return Ok(ObservationOutcome::Ignored(why));
        }
        if let Err(outcome) = self.confirmed(o, at) {
            return Ok(outcome);
        }
        self.start(o, at, o.stamp_ns)?;
        if let Some(t) = &mut self.tracker {
            t.predict_odometry(&at, &newest)?;
        }
        self.tracker_pose = newest;
        self.tracker_stamp_ns = newest_ns;
        Ok(if lost {
            ObservationOutcome::Reinitialised
        } else {
            ObservationOutcome::Initialised
        })
    }

    /// One planar scan: holes at the scan pose, re-expressed in the robot frame the tracker state
    /// refers to (the latest odometry pose) through the odometry between the two, then the
    /// gated update (unless relocation is off).
    pub fn on_planar(&mut self, scan: &PlanarScan) -> PlanarOutcome {
        self.on_scan(
            scan.header.stamp_ns,
            pose2(&scan.robot_in_odom),
            pose2(&scan.laser_in_robot),
            Ranges {
                first_rad: f64::from(scan.first_angle_rad),
                step_rad: f64::from(scan.angle_step_rad),
                ranges: scan.ranges(),
                lost: &scan.lost,
            },
        )
    }

    /// [`Self::on_planar`] on the scan's fields: `scan` in the laser frame `laser_in_robot`
    /// (the mount the scan names), taken at `stamp_ns` from `robot_in_odom`.
    pub fn on_scan(
        &mut self,
        stamp_ns: u64,
        robot_in_odom: Pose2,
        laser_in_robot: Pose2,
        scan: Ranges<'_>,
    ) -> PlanarOutcome {
        let Ranges {
            first_rad: first,
            step_rad: step,
            ranges,
            lost,
        } = scan;
        let mut out = PlanarOutcome::default();
        let Some(tracker) = &mut self.tracker else {
            out.skipped = Some("no door to relocate yet");
            return out;
        };
        let max_age = self.cfg.max_planar_age_ms * 1_000_000;
        if stamp_ns.abs_diff(self.tracker_stamp_ns) > max_age {
            out.skipped = Some("too far in time from the odometry");
            return out;
        }
        self.planar_scans = self.planar_scans.saturating_add(1);
        // the scan's robot pose in the tracker's robot frame
        let scan_in_robot = self.tracker_pose.relative(&robot_in_odom);
        let predicted_at_scan = scan_in_robot.inverse().compose(&tracker.door());
        self.beams.clear();
        self.beams
            .extend(ranges.iter().enumerate().map(|(i, &r)| Beam {
                rho_m: f64::from(r),
                theta_rad: first + i as f64 * step,
            }));
        self.lost.clear();
        self.lost
            .extend((0..ranges.len()).map(|i| lost.contains(i)));
        self.detector.set_mount(laser_in_robot);
        let holes = self
            .detector
            .detect(&self.beams, &self.lost, Some(&predicted_at_scan));
        out.holes = holes.len();
        self.holes_seen = self.holes_seen.saturating_add(holes.len() as u32);
        if self.cfg.no_relocation {
            return out;
        }
        self.measurements.clear();
        self.widths.clear();
        for h in holes {
            let m = DoorMeasurement::from_flanks(
                Flank::new(h.start.rho_m, h.start.theta_rad),
                Flank::new(h.end.rho_m, h.end.theta_rad),
                &laser_in_robot,
                &self.cfg.relocation.laser,
            )
            .and_then(|m| re_express(&m, &scan_in_robot));
            if let Ok(m) = m {
                self.measurements.push(m);
                self.widths.push(h.width_m);
            }
        }
        let view =
            match self
                .detector
                .opening(&self.beams, &self.lost, &predicted_at_scan, self.width_m)
            {
                laser::Opening::Blocked => DoorView::Blocked,
                laser::Opening::Clear => DoorView::Clear,
                laser::Opening::Unseen => DoorView::Unseen,
            };
        out.view = Some(view);
        let outcome = tracker.update(&self.measurements, view);
        out.d2_min = outcome.update.d2_min;
        if let Some(i) = outcome.update.matched {
            out.relocated = true;
            self.relocations = self.relocations.saturating_add(1);
            self.last_d2 = outcome.update.d2_min;
            if let Some(w) = self.widths.get(i) {
                self.width_m = *w;
            }
        }
        if outcome.status == relocation::DoorStatus::Closed
            && self.cfg.closed_door == ClosedDoor::Search
        {
            self.closed
                .push(self.tracker_pose.compose(&tracker.door()).position());
            self.tracker = None;
            self.candidate = None;
            out.forgot_closed_door = true;
        }
        out
    }

    /// Writes the estimate (everything but the header) into a `door/estimate` sample.
    fn fill(&self, e: &mut DoorEstimate) {
        if let Some((_, p)) = self.newest_odometry() {
            e.robot_in_odom = pose(&p);
        }
        let Some(t) = &self.tracker else {
            e.status = ipc_types::DoorStatus::Unknown as u8;
            return;
        };
        e.robot_in_odom = pose(&self.tracker_pose);
        e.door_in_robot = pose(&t.door());
        let c = t.covariance();
        for (k, v) in e.covariance.iter_mut().enumerate() {
            *v = c[(k / 3, k % 3)];
        }
        e.goal_in_robot = pose(&t.goal());
        e.width_m = self.width_m;
        e.last_mahalanobis_d2 = self.last_d2.unwrap_or(f64::MAX);
        e.planar_scans = self.planar_scans;
        e.holes_seen = self.holes_seen;
        e.relocations = self.relocations.min(self.planar_scans);
        e.status = status(t.status()) as u8;
    }
}

/// The tracker's status on the topic: "unknown" there means no door at all, so the tracker's
/// "no laser evidence yet" is `Predicted`.
pub fn status(s: relocation::DoorStatus) -> ipc_types::DoorStatus {
    match s {
        relocation::DoorStatus::Unknown => ipc_types::DoorStatus::Predicted,
        relocation::DoorStatus::Open => ipc_types::DoorStatus::Open,
        relocation::DoorStatus::Closed => ipc_types::DoorStatus::Closed,
        relocation::DoorStatus::Lost => ipc_types::DoorStatus::Lost,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use geometry::Vector3;
    use ipc_types::topics::Pose;

    const MS: u64 = 1_000_000;

    /// A relocator that starts from the first observation (the confirmation has its own test).
    fn relocator() -> Relocator {
        Relocator::new(&Config {
            confirm_observations: 1,
            ..Config::default()
        })
        .unwrap()
    }

    #[test]
    fn the_tracker_starts_once_two_observations_agree() {
        let mut r = Relocator::new(&Config::default()).unwrap();
        drive(&mut r, 0, 3000);
        // The robot drives at 1 m/s along x: a door at x = 5 in the odom frame is seen at
        // 5 - t. One observation is only a candidate; another opening seen next replaces it.
        let side = observation(1000, Pose2::new(2.0, 2.5, 1.5));
        assert_eq!(r.observe(&side).unwrap(), ObservationOutcome::Unconfirmed);
        let exit = observation(2000, Pose2::new(3.0, 0.0, 0.0));
        assert_eq!(r.observe(&exit).unwrap(), ObservationOutcome::Replaced);
        assert!(r.tracker().is_none());
        // The same door again, 0.02 m off (within the gate): the tracker starts from it.
        let again = observation(2500, Pose2::new(2.52, 0.01, 0.01));
        assert_eq!(r.observe(&again).unwrap(), ObservationOutcome::Initialised);
        let door = r.tracker().unwrap().door();
        // Predicted to the newest odometry pose (x = 3): the door is 2 m ahead.
        assert!(
            (door.x - 2.02).abs() < 1e-6 && door.y.abs() < 0.02,
            "{door:?}"
        );
    }

    fn observation(stamp_ms: u64, door: Pose2) -> Observation {
        Observation {
            stamp_ns: stamp_ms * MS,
            door_in_robot: door,
            covariance: Matrix3::from_diagonal(&Vector3::new(0.01, 0.004, 0.003)),
            width_m: 0.9,
        }
    }

    /// An `odometry` sample of the robot at `pose`, standing still.
    fn odometry(stamp_ns: u64, pose: Pose) -> Box<Odometry> {
        let mut o = <Odometry as ipc_types::Topic>::boxed_zeroed();
        o.header.stamp_ns = stamp_ns;
        o.pose_odom = pose;
        o
    }

    /// Driving straight at 1 m/s: odometry pose at t is (t, 0, 0).
    fn drive(r: &mut Relocator, from_ms: u64, to_ms: u64) {
        for t in (from_ms..=to_ms).step_by(100) {
            r.on_odometry(
                t * MS,
                &odometry(t * MS, Pose::new(t as f64 * 1e-3, 0.0, 0.0)),
            )
            .unwrap();
        }
    }

    #[test]
    fn status_mapping() {
        use ipc_types::DoorStatus as D;
        use relocation::DoorStatus as T;
        assert_eq!(status(T::Unknown), D::Predicted);
        assert_eq!(status(T::Open), D::Open);
        assert_eq!(status(T::Closed), D::Closed);
        assert_eq!(status(T::Lost), D::Lost);
    }

    /// An observation 3 m ahead taken at t = 0.45 s, used at t = 1.0 s: the robot has driven
    /// 0.55 m since, so the door is 2.45 m ahead.
    #[test]
    fn observation_is_predicted_from_its_own_time() {
        let mut r = relocator();
        drive(&mut r, 0, 1000);
        let out = r
            .observe(&observation(450, Pose2::new(3.0, 0.2, 0.0)))
            .unwrap();
        assert_eq!(out, ObservationOutcome::Initialised);
        let d = r.tracker().unwrap().door();
        assert!(
            d.difference(&Pose2::new(2.45, 0.2, 0.0)).amax() < 1e-9,
            "{d:?}"
        );
        // while tracking, a new fix is ignored
        let again = r
            .observe(&observation(1000, Pose2::new(1.0, 0.0, 0.0)))
            .unwrap();
        assert!(matches!(again, ObservationOutcome::Ignored(_)));
        // and one older than the limit too, for a fresh relocator
        let mut late = relocator();
        drive(&mut late, 0, 9000);
        let old = late
            .observe(&observation(1000, Pose2::new(1.0, 0.0, 0.0)))
            .unwrap();
        assert!(matches!(old, ObservationOutcome::Ignored(_)));
        assert!(late.tracker().is_none());
    }

    #[test]
    fn observation_before_any_odometry_waits_for_it() {
        let mut r = relocator();
        let out = r
            .observe(&observation(0, Pose2::new(3.0, 0.0, 0.0)))
            .unwrap();
        assert_eq!(out, ObservationOutcome::Pending);
        assert!(r.tracker().is_none());
        drive(&mut r, 0, 500);
        // started at the first sample (t = 0, x = 0), predicted to x = 0.5
        let d = r.tracker().unwrap().door();
        assert!((d.x - 2.5).abs() < 1e-9);
    }

    /// Saved at some point, restored by a new relocator that then sees only the newest
    /// odometry: the mean is exactly the one the first relocator predicted step by step.
    #[test]
    fn restored_state_continues_the_estimate() {
        let mut a = relocator();
        drive(&mut a, 0, 500);
        a.observe(&observation(500, Pose2::new(4.0, -0.3, 0.1)))
            .unwrap();
        drive(&mut a, 600, 1500);
        let saved = a.saved().unwrap();
        drive(&mut a, 1600, 2300);

        let mut b = relocator();
        b.restore(&saved, 2300 * MS).unwrap();
        b.on_odometry(2300 * MS, &odometry(2300 * MS, Pose::new(2.3, 0.0, 0.0)))
            .unwrap();
        let (da, db) = (a.tracker().unwrap().door(), b.tracker().unwrap().door());
        assert!(da.difference(&db).amax() < 1e-9, "{da:?} vs {db:?}");
        // One long increment instead of seven short ones: the alpha model's variance grows with
        // the square of an increment, so the restored covariance is larger (conservative), and
        // of the same order of magnitude.
        let (pa, pb) = (
            a.tracker().unwrap().covariance(),
            b.tracker().unwrap().covariance(),
        );
        for i in 0..3 {
            assert!(pb[(i, i)] >= pa[(i, i)] * 0.99, "{pa} vs {pb}");
            assert!(pb[(i, i)] <= pa[(i, i)] * 10.0, "{pa} vs {pb}");
        }

        // too old, from the future, or invalid: refused
        let mut c = relocator();
        assert!(matches!(
            c.restore(&saved, 60_000 * MS),
            Err(RestoreError::TooOld { .. })
        ));
        assert_eq!(c.restore(&saved, MS), Err(RestoreError::FromTheFuture));
        let mut bad = saved.clone();
        if let Some(t) = &mut bad.tracker {
            t.covariance[0][1] = 3.0;
        }
        assert!(matches!(
            c.restore(&bad, 2000 * MS),
            Err(RestoreError::Invalid(_))
        ));
        assert!(c.tracker().is_none());
    }

    /// A lost tracker takes the next vision fix; a tracked one does not.
    #[test]
    fn lost_tracker_is_reinitialised_by_the_next_observation() {
        let mut cfg = Config {
            confirm_observations: 1,
            ..Config::default()
        };
        cfg.relocation.odometry.trans_per_trans = 4.0; // 2 m per metre: lost within a few metres
        let mut r = Relocator::new(&cfg).unwrap();
        drive(&mut r, 0, 100);
        r.observe(&observation(100, Pose2::new(8.0, 0.0, 0.0)))
            .unwrap();
        drive(&mut r, 200, 3000);
        assert_eq!(r.tracker().unwrap().status(), relocation::DoorStatus::Lost);
        let out = r
            .observe(&observation(3000, Pose2::new(5.0, 0.1, 0.0)))
            .unwrap();
        assert_eq!(out, ObservationOutcome::Reinitialised);
        assert_ne!(r.tracker().unwrap().status(), relocation::DoorStatus::Lost);
        assert!((r.tracker().unwrap().door().x - 5.0).abs() < 1e-12);
    }

    /// Only an open door seen by vision (or the simulator's model) is an observation.
    #[test]
    fn an_observation_is_an_open_door_seen() {
        let sample = |state: DoorState, source: DoorSource| DoorObservation {
            header: ipc_types::Header::default(),
            door_in_robot: Pose::new(3.0, 0.0, 0.0),
            covariance: [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.001],
            width_m: 0.9,
            state: state as u8,
            source: source as u8,
            _reserved: [0; 6],
        };
        assert!(Observation::from_sample(&sample(DoorState::Open, DoorSource::Vision)).is_some());
        assert!(Observation::from_sample(&sample(DoorState::Open, DoorSource::Model)).is_some());
        assert!(Observation::from_sample(&sample(DoorState::Closed, DoorSource::Vision)).is_none());
        assert!(
            Observation::from_sample(&sample(DoorState::Unknown, DoorSource::Vision)).is_none()
        );
        assert!(Observation::from_sample(&sample(DoorState::Open, DoorSource::None)).is_none());
    }

    /// A reset of the odometry to the origin mid-run is not taken as a 5 m drive backwards, nor
    /// a heading reset as a turn.
    #[test]
    fn odometry_jump_re_anchors_instead_of_predicting() {
        let mut r = relocator();
        drive(&mut r, 0, 5000);
        r.observe(&observation(5000, Pose2::new(3.0, 0.0, 0.0)))
            .unwrap();
        let out = r
            .on_odometry(5100 * MS, &odometry(5100 * MS, Pose::new(0.0, 0.0, 0.0)))
            .unwrap()
            .anomaly;
        assert!(out.is_some());
        assert!((r.tracker().unwrap().door().x - 3.0).abs() < 1e-12);
        // and continues from the new origin
        assert_eq!(
            r.on_odometry(5200 * MS, &odometry(5200 * MS, Pose::new(0.1, 0.0, 0.0)))
                .unwrap()
                .anomaly,
            None
        );
        assert!((r.tracker().unwrap().door().x - 2.9).abs() < 1e-9);
        // a long gap (a restart) allows a longer move
        assert_eq!(
            r.on_odometry(9200 * MS, &odometry(9200 * MS, Pose::new(3.0, 0.0, 0.0)))
                .unwrap()
                .anomaly,
            None
        );
        assert!(r.tracker().unwrap().door().x.abs() < 1e-9);
        // a heading reset alone is a jump too, not a turn of the door around the robot
        let before = r.tracker().unwrap().door();
        assert!(
            r.on_odometry(9300 * MS, &odometry(9300 * MS, Pose::new(3.0, 0.0, 1.5)))
                .unwrap()
                .anomaly
                .is_some()
        );
        assert_eq!(r.tracker().unwrap().door(), before);
    }

    /// The hole detector and the measurement place the holes through the mount the scan names
    /// (scan-correction's, the one configured): a scan of a door 3 m ahead taken by a laser
    /// 0.4 m forward (not the 0.15 m default the detector starts with) relocates the door when
    /// it says so, and not when it names a mount 0.5 m off.
    #[test]
    fn holes_are_placed_through_the_mount_the_scan_names() {
        let (first, step) = (-1.4, 0.005);
        let laser_x = 0.4;
        // A wall 3 m ahead of the robot from y = -3 to 3 m with a 0.9 m opening at its middle.
        let ranges: Vec<f32> = (0..560)
            .map(|i| {
                let a: f64 = first + i as f64 * step;
                let d = (3.0 - laser_x) / a.cos();
                let y = d * a.sin();
                if y.abs() <= 0.45 || y.abs() > 3.0 {
                    0.0
                } else {
                    d as f32
                }
            })
            .collect();
        let scan = |mount_x: f64| {
            let mut r = relocator();
            drive(&mut r, 0, 1000);
            r.observe(&observation(1000, Pose2::new(3.0, 0.0, 0.0)))
                .unwrap();
            let out = r.on_scan(
                1000 * MS,
                Pose2::new(1.0, 0.0, 0.0),
                Pose2::new(mount_x, 0.0, 0.0),
                Ranges {
                    first_rad: first,
                    step_rad: step,
                    ranges: &ranges,
                    lost: &BeamMask::default(),
                },
            );
            (out, r.tracker().unwrap().door())
        };
        let (named, door) = scan(laser_x);
        assert_eq!(named.holes, 1, "{named:?}");
        assert!(named.relocated, "{named:?}");
        assert!(
            (door.x - 3.0).abs() < 0.01 && door.y.abs() < 0.01,
            "{door:?}"
        );
        // Through a mount 0.5 m forward the wall lies 0.5 m beyond the predicted door line, and
        // the distance filter drops all of it: no hole.
        let (off, _) = scan(laser_x + 0.5);
        assert_eq!(off.holes, 0, "{off:?}");
        assert!(!off.relocated, "{off:?}");
    }

    /// A planar scan (first angle, step, ranges) of a wall `ahead` m in front of a robot whose
    /// laser is 0.15 m forward, across y = -3 to 3 m, with an opening of `opening` m at its
    /// middle (0: a closed door).
    fn wall(ahead: f64, opening: f64) -> (f64, f64, Vec<f32>) {
        let (first, step) = (-1.4, 0.005);
        let ranges = (0..560)
            .map(|i| {
                let a: f64 = first + i as f64 * step;
                let d = (ahead - 0.15) / a.cos();
                let y = d * a.sin();
                if y.abs() <= opening / 2.0 || y.abs() > 3.0 {
                    0.0
                } else {
                    d as f32
                }
            })
            .collect();
        (first, step, ranges)
    }

    /// The robot stands at x = 1 (odometry), a door tracked 2 m ahead (x = 3 in the odom
    /// frame), and `scans` planar scans of `ranges` are taken.
    fn closed_door_run(cfg: Config, scans: usize) -> (Relocator, Vec<PlanarOutcome>) {
        let mut r = Relocator::new(&Config {
            confirm_observations: 1,
            ..cfg
        })
        .unwrap();
        drive(&mut r, 0, 1000);
        r.observe(&observation(1000, Pose2::new(2.0, 0.0, 0.0)))
            .unwrap();
        let (first, step, ranges) = wall(2.0, 0.0);
        let outs = (0..scans)
            .map(|k| {
                let t = 1000 + 10 * k as u64;
                r.on_odometry(t * MS, &odometry(t * MS, Pose::new(1.0, 0.0, 0.0)))
                    .unwrap();
                r.on_scan(
                    t * MS,
                    Pose2::new(1.0, 0.0, 0.0),
                    Pose2::new(0.15, 0.0, 0.0),
                    Ranges {
                        first_rad: first,
                        step_rad: step,
                        ranges: &ranges,
                        lost: &BeamMask::default(),
                    },
                )
            })
            .collect();
        (r, outs)
    }

    /// A wall where the tracked door should be: each scan sees the opening blocked, and the
    /// third in a row closes it; `closed_door = "stop"` publishes it closed.
    #[test]
    fn a_door_the_laser_shows_blocked_is_closed() {
        let (r, outs) = closed_door_run(Config::default(), 3);
        assert!(
            outs.iter()
                .all(|o| o.view == Some(DoorView::Blocked) && o.holes == 0)
        );
        assert!(outs.iter().all(|o| !o.forgot_closed_door));
        let mut e = <DoorEstimate as ipc_types::Topic>::boxed_zeroed();
        r.fill(&mut e);
        assert_eq!(e.status(), Some(ipc_types::DoorStatus::Closed));
        assert!(!r.wants_observations());
        // An open doorway of door width instead: clear, and relocated.
        let mut r = relocator();
        drive(&mut r, 0, 1000);
        r.observe(&observation(1000, Pose2::new(2.0, 0.0, 0.0)))
            .unwrap();
        let (first, step, ranges) = wall(2.0, 0.9);
        let out = r.on_scan(
            1000 * MS,
            Pose2::new(1.0, 0.0, 0.0),
            Pose2::new(0.15, 0.0, 0.0),
            Ranges {
                first_rad: first,
                step_rad: step,
                ranges: &ranges,
                lost: &BeamMask::default(),
            },
        );
        assert!(
            out.relocated && out.view == Some(DoorView::Clear),
            "{out:?}"
        );
        // The same doorway with every beam lost on the line: no hole, nothing seen.
        let mut r = relocator();
        drive(&mut r, 0, 1000);
        r.observe(&observation(1000, Pose2::new(2.0, 0.0, 0.0)))
            .unwrap();
        let mut all_lost = BeamMask::default();
        all_lost.insert_range(0..ranges.len());
        let out = r.on_scan(
            1000 * MS,
            Pose2::new(1.0, 0.0, 0.0),
            Pose2::new(0.15, 0.0, 0.0),
            Ranges {
                first_rad: first,
                step_rad: step,
                ranges: &ranges,
                lost: &all_lost,
            },
        );
        assert!(
            out.holes == 0 && !out.relocated && out.view == Some(DoorView::Unseen),
            "{out:?}"
        );
    }

    /// `closed_door = "search"`: the closed door is forgotten (no door published, so the
    /// navigator searches), vision's later sightings of it are ignored, and another door is
    /// taken.
    #[test]
    fn a_closed_door_is_forgotten_and_another_taken_under_search() {
        let (mut r, outs) = closed_door_run(
            Config {
                closed_door: ClosedDoor::Search,
                ..Config::default()
            },
            3,
        );
        assert!(outs[2].forgot_closed_door, "{outs:?}");
        assert!(r.tracker().is_none() && r.wants_observations());
        let mut e = <DoorEstimate as ipc_types::Topic>::boxed_zeroed();
        r.fill(&mut e);
        assert_eq!(e.status(), Some(ipc_types::DoorStatus::Unknown));
        // the same door again (odom x = 3, seen from x = 1): ignored, after a restart too
        let saved = r.saved().expect("a closed door is state to save");
        assert!(saved.tracker.is_none() && saved.closed_doors.len() == 1);
        let mut restarted = Relocator::new(r.config()).unwrap();
        restarted.restore(&saved, 1030 * MS).unwrap();
        restarted
            .on_odometry(1030 * MS, &odometry(1030 * MS, Pose::new(1.0, 0.0, 0.0)))
            .unwrap();
        for r in [&mut r, &mut restarted] {
            let again = r
                .observe(&observation(1020, Pose2::new(2.1, 0.05, 0.0)))
                .unwrap();
            assert!(matches!(again, ObservationOutcome::Ignored(_)), "{again:?}");
        }
        // another door, to the left
        let other = r
            .observe(&observation(1020, Pose2::new(1.0, 2.5, 1.5)))
            .unwrap();
        assert_eq!(other, ObservationOutcome::Initialised);
    }

    /// Two doors in view, each frame reporting one of them (door-vision's rule picks one per
    /// frame): without a prior the tracker starts from the first door seen twice in a row;
    /// with a prior naming the other, that one is taken and the first ignored.
    #[test]
    fn two_doors_with_and_without_the_prior() {
        let ahead = Pose2::new(4.0, 0.0, 0.0);
        let left = Pose2::new(3.0, 2.5, 0.5);
        let run = |cfg: Config, seen: &[Pose2]| {
            let mut r = Relocator::new(&cfg).unwrap();
            drive(&mut r, 0, 100);
            let outcomes: Vec<ObservationOutcome> = seen
                .iter()
                .map(|d| r.observe(&observation(100, *d)).unwrap())
                .collect();
            (outcomes, r.tracker().map(|t| t.door()))
        };
        let (outcomes, door) = run(Config::default(), &[ahead, left, ahead, ahead]);
        assert_eq!(
            outcomes,
            [
                ObservationOutcome::Unconfirmed,
                ObservationOutcome::Replaced,
                ObservationOutcome::Replaced,
                ObservationOutcome::Initialised
            ]
        );
        assert!((door.unwrap().x - 4.0).abs() < 1e-9, "{door:?}");
        let prior = Config {
            exit: ExitPrior {
                bearing_deg: Some(40.0),
                ..ExitPrior::default()
            },
            ..Config::default()
        };
        let (outcomes, door) = run(prior, &[ahead, left, ahead, left]);
        assert!(matches!(outcomes[0], ObservationOutcome::Ignored(_)));
        assert_eq!(outcomes[1], ObservationOutcome::Unconfirmed);
        assert!(matches!(outcomes[2], ObservationOutcome::Ignored(_)));
        assert_eq!(outcomes[3], ObservationOutcome::Initialised);
        assert!((door.unwrap().y - 2.5).abs() < 1e-9, "{door:?}");
    }

    /// With an exit prior, doors it rules out are ignored: a bearing of 90 deg (to the left of
    /// the start heading) within 30 deg, at most 4 m.
    #[test]
    fn doors_outside_the_exit_prior_are_ignored() {
        let cfg = Config {
            confirm_observations: 1,
            exit: ExitPrior {
                bearing_deg: Some(90.0),
                bearing_tolerance_deg: 30.0,
                max_distance_m: Some(4.0),
            },
            ..Config::default()
        };
        let mut r = Relocator::new(&cfg).unwrap();
        drive(&mut r, 0, 100);
        // ahead (bearing 0 from the start)
        let ahead = r
            .observe(&observation(100, Pose2::new(3.0, 0.0, 0.0)))
            .unwrap();
        assert!(matches!(ahead, ObservationOutcome::Ignored(_)), "{ahead:?}");
        // left, but 5 m away
        let far = r
            .observe(&observation(100, Pose2::new(0.5, 5.0, 1.57)))
            .unwrap();
        assert!(matches!(far, ObservationOutcome::Ignored(_)), "{far:?}");
        // left, 3 m away, 20 deg off the prior's bearing: the exit
        let (x, y) = (
            3.0 * 70f64.to_radians().cos(),
            3.0 * 70f64.to_radians().sin(),
        );
        let exit = r
            .observe(&observation(100, Pose2::new(x - 0.1, y, 1.2)))
            .unwrap();
        assert_eq!(exit, ObservationOutcome::Initialised);
        // seen before any odometry, kept until the first sample: the prior applies then
        for (door, tracking) in [
            (Pose2::new(3.0, 0.0, 0.0), false),
            (Pose2::new(x, y, 1.2), true),
        ] {
            let mut r = Relocator::new(&cfg).unwrap();
            let pending = r.observe(&observation(0, door)).unwrap();
            assert_eq!(pending, ObservationOutcome::Pending);
            drive(&mut r, 0, 0);
            assert_eq!(r.tracker().is_some(), tracking, "{door:?}");
        }
    }

    /// A hole measured from an older robot pose lands, re-expressed, where the door is in the
    /// current frame.
    #[test]
    fn measurements_are_re_expressed_in_the_current_frame() {
        let door_at_scan = Pose2::new(3.0, 0.5, 0.1);
        let m = DoorMeasurement::new(
            door_at_scan,
            Matrix3::from_diagonal(&Vector3::new(0.01, 0.0001, 0.001)),
        )
        .unwrap();
        // the scan was taken 0.2 m behind and 0.1 rad to the right of the current pose
        let scan_in_robot = Pose2::new(-0.2, 0.0, -0.1);
        let now = re_express(&m, &scan_in_robot).unwrap();
        let truth = scan_in_robot.compose(&door_at_scan);
        assert!(now.z.difference(&truth).amax() < 1e-12);
        // the depth variance rotates with the frame
        assert!(now.r[(0, 1)].abs() > 1e-5 && (now.r.trace() - m.r.trace()).abs() < 1e-12);
    }
}
