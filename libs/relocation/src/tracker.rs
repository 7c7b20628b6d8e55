//! The door tracker: the EKF plus the open/closed/lost status, the goal beyond the door, and a
//! plain state for restart recovery.

use crate::config::RelocationConfig;
use crate::ekf::{DoorEkf, EkfError, Matrix5, UpdateOutcome};
use crate::measurement::DoorMeasurement;
use geometry::{Matrix3, Pose2, Vector2};
use serde::{Deserialize, Serialize};

/// What the relocation knows about the target door.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[repr(u8)]
pub enum DoorStatus {
    /// No laser evidence yet (only the vision fix).
    #[default]
    Unknown = 0,
    /// The last checkable planar scan had a matching hole.
    Open = 1,
    /// `misses_for_closed` consecutive planar scans without a matching hole, each showing a
    /// surface across the opening ([`DoorView::Blocked`]), while the door was checkable.
    Closed = 2,
    /// The position uncertainty grew past `lost_position_sigma_m`: a new vision fix is needed.
    Lost = 3,
}

/// Everything needed to resume after a restart, serde-able (e.g. a JSON file next to the
/// process, or the last `DoorEstimate` sample). Angles in radians, robot frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerState {
    /// `(x, y, phi)` of the door in the robot frame.
    pub door_in_robot: [f64; 3],
    /// Row-major covariance of `door_in_robot`.
    pub covariance: [[f64; 3]; 3],
    pub status: DoorStatus,
    pub consecutive_misses: u32,
    /// Planar scans processed and holes accepted since the vision fix (diagnostics).
    pub scans: u64,
    pub matches: u64,
    /// The odometry biases and the joint covariance.
    pub odometry_bias: BiasState,
}

/// The odometry-bias part of a [`TrackerState`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasState {
    /// `(b_rot, b_m)` of [`crate::OdometryBias`].
    pub bias: [f64; 2],
    /// Row-major covariance of `(x, y, phi, b_rot, b_m)`; its door block equals
    /// [`TrackerState::covariance`].
    pub covariance: [[f64; 5]; 5],
}

/// What a planar scan showed of the door's opening, besides its holes: the laser's own
/// open/closed evidence (the laser crate measures it, `HoleDetector::opening`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DoorView {
    /// A surface across the opening, on or before the door line.
    Blocked,
    /// The beams pass through the opening.
    Clear,
    /// Not enough of the opening in view to tell.
    Unseen,
}

/// What one planar scan did to the tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanOutcome {
    pub update: UpdateOutcome,
    /// Whether the door was near, in view and well enough known that a blocked opening
    /// without a hole counts as a miss.
    pub checkable: bool,
    pub status: DoorStatus,
}

/// Step-shaped door tracker: `new(x0, P0, &cfg)`, then `predict_odometry` per odometry sample and
/// `update` per planar scan (1 Hz).
#[derive(Debug, Clone)]
pub struct DoorTracker {
    ekf: DoorEkf,
    cfg: RelocationConfig,
    status: DoorStatus,
    consecutive_misses: u32,
    scans: u64,
    matches: u64,
}

impl DoorTracker {
    pub fn new(x0: Pose2, p0: Matrix3<f64>, cfg: &RelocationConfig) -> Result<Self, EkfError> {
        Ok(DoorTracker {
            ekf: DoorEkf::new(x0, p0, cfg)?,
            cfg: *cfg,
            status: DoorStatus::Unknown,
            consecutive_misses: 0,
            scans: 0,
            matches: 0,
        })
    }

    /// Resumes from a saved state; rejects a state whose pose or covariance is unusable.
    pub fn restore(state: &TrackerState, cfg: &RelocationConfig) -> Result<Self, EkfError> {
        let [x, y, phi] = state.door_in_robot;
        let p = Matrix3::from_fn(|i, j| state.covariance[i][j]);
        let mut t = Self::new(Pose2::new(x, y, phi), p, cfg)?;
        let b = &state.odometry_bias;
        let full = Matrix5::from_fn(|i, j| b.covariance[i][j]);
        if (full.fixed_view::<3, 3>(0, 0) - p).amax() > 1e-9 * p.amax().max(1.0) {
            return Err(EkfError::NotCovariance("saved covariance blocks disagree"));
        }
        t.ekf.restore(Pose2::new(x, y, phi), b.bias.into(), full)?;
        t.status = state.status;
        t.consecutive_misses = state.consecutive_misses;
        t.scans = state.scans;
        t.matches = state.matches;
        Ok(t)
    }

    pub fn state(&self) -> TrackerState {
        let x = self.ekf.door();
        let p = self.ekf.covariance();
        let b = self.ekf.odometry_bias();
        let full = self.ekf.full_covariance();
        TrackerState {
            door_in_robot: [x.x, x.y, x.theta],
            covariance: std::array::from_fn(|i| std::array::from_fn(|j| p[(i, j)])),
            status: self.status,
            consecutive_misses: self.consecutive_misses,
            scans: self.scans,
            matches: self.matches,
            odometry_bias: BiasState {
                bias: [b.x, b.y],
                covariance: std::array::from_fn(|i| std::array::from_fn(|j| full[(i, j)])),
            },
        }
    }

    /// A new vision fix: the state is replaced and the status starts over.
    pub fn reinitialize(&mut self, x0: Pose2, p0: Matrix3<f64>) -> Result<(), EkfError> {
        self.ekf.reset(x0, p0)?;
        self.status = DoorStatus::Unknown;
        self.consecutive_misses = 0;
        self.scans = 0;
        self.matches = 0;
        Ok(())
    }

    pub fn predict(&mut self, u: &Pose2, q: &Matrix3<f64>) -> Result<(), EkfError> {
        self.ekf.predict(u, q)?;
        self.refresh_lost();
        Ok(())
    }

    pub fn predict_odometry(&mut self, prev: &Pose2, new: &Pose2) -> Result<(), EkfError> {
        self.ekf.predict_odometry(prev, new)?;
        self.refresh_lost();
        Ok(())
    }

    /// One planar scan's holes (as measurements; see [`DoorMeasurement::from_flanks`]) and
    /// what it showed in the predicted opening.
    ///
    /// A matched hole opens the door. Without one, a checkable door whose opening is
    /// [`DoorView::Blocked`] counts a miss, and `misses_for_closed` in a row close it; one
    /// whose opening is [`DoorView::Clear`] is open to the laser although no hole matched (a
    /// flank hidden, the prediction off), and the misses start over. Absence of a hole alone
    /// is no evidence: it is what an uncertain or oblique prediction gives too.
    pub fn update(&mut self, holes: &[DoorMeasurement], view: DoorView) -> ScanOutcome {
        let checkable = self.door_checkable();
        let update = self.ekf.update(holes);
        self.scans += 1;
        if update.matched.is_some() {
            self.matches += 1;
            self.consecutive_misses = 0;
            self.status = DoorStatus::Open;
        } else if checkable && view == DoorView::Blocked {
            self.consecutive_misses = self.consecutive_misses.saturating_add(1);
            if self.consecutive_misses >= self.cfg.status.misses_for_closed {
                self.status = DoorStatus::Closed;
            }
        } else if view == DoorView::Clear {
            self.consecutive_misses = 0;
        }
        self.refresh_lost();
        ScanOutcome {
            update,
            checkable,
            status: self.status,
        }
    }

    fn refresh_lost(&mut self) {
        if self.position_sigma_m() > self.cfg.status.lost_position_sigma_m {
            self.status = DoorStatus::Lost;
        } else if self.status == DoorStatus::Lost {
            self.status = DoorStatus::Unknown;
        }
    }

    /// Whether the door should be clearly visible as a hole now: its predicted centre is
    /// between `min_check_distance_m` and `check_distance_m` away and within
    /// `check_bearing_rad`, its position known to `max_check_sigma_m` (or the opening the
    /// laser is asked about may not be the door's), and the robot is on the near side (the
    /// normal, pointing away from the robot, points away from it).
    pub fn door_checkable(&self) -> bool {
        let d = self.ekf.door();
        let p = d.position();
        let s = &self.cfg.status;
        (s.min_check_distance_m..=s.check_distance_m).contains(&p.norm())
            && self.position_sigma_m() <= s.max_check_sigma_m
            && p.y.atan2(p.x).abs() <= s.check_bearing_rad
            && self.door_normal().dot(&p) > 0.0
    }

    /// The largest position standard deviation (square root of the largest eigenvalue of the
    /// position block).
    pub fn position_sigma_m(&self) -> f64 {
        let p = self.ekf.covariance().fixed_view::<2, 2>(0, 0).into_owned();
        p.symmetric_eigenvalues().amax().max(0.0).sqrt()
    }

    pub fn status(&self) -> DoorStatus {
        self.status
    }

    pub fn ekf(&self) -> &DoorEkf {
        &self.ekf
    }

    /// Door pose in the current robot frame.
    pub fn door(&self) -> Pose2 {
        self.ekf.door()
    }

    pub fn covariance(&self) -> &Matrix3<f64> {
        self.ekf.covariance()
    }

    /// Unit normal of the door in the robot frame, pointing through the door (away from the
    /// robot when it was measured).
    pub fn door_normal(&self) -> Vector2<f64> {
        door_normal(&self.ekf.door())
    }

    /// The goal `goal_distance_m` beyond the door centre along its normal, robot frame.
    pub fn goal(&self) -> Pose2 {
        point_on_normal(&self.ekf.door(), self.cfg.goal_distance_m)
    }
}

/// Unit normal of a door pose.
pub fn door_normal(door: &Pose2) -> Vector2<f64> {
    Vector2::new(door.theta.cos(), door.theta.sin())
}

/// The pose `offset_m` along the door normal from its centre (negative: in front of the
/// door, e.g. the navigator's approach point), heading along the normal: `door (+) (d, 0, 0)`.
pub fn point_on_normal(door: &Pose2, offset_m: f64) -> Pose2 {
    door.compose(&Pose2::new(offset_m, 0.0, 0.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Flank, LaserNoise};
    use geometry::Vector3;

    fn hole(z: Pose2) -> DoorMeasurement {
        let half = Pose2::new(0.0, 0.45, 0.0);
        let a = z.compose(&half).position();
        let b = z.compose(&half.inverse()).position();
        DoorMeasurement::from_flanks(
            Flank::new(a.norm(), a.y.atan2(a.x)),
            Flank::new(b.norm(), b.y.atan2(b.x)),
            &Pose2::IDENTITY,
            &LaserNoise::default(),
        )
        .unwrap()
    }

    fn tracker(x0: Pose2) -> DoorTracker {
        DoorTracker::new(
            x0,
            Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.003)),
            &RelocationConfig::default(),
        )
        .unwrap()
    }

    #[test]
    fn open_then_closed_after_consecutive_misses_when_close() {
        let door = Pose2::new(2.0, 0.1, 0.0);
        let mut t = tracker(door);
        assert_eq!(t.status(), DoorStatus::Unknown);
        assert_eq!(
            t.update(&[hole(door)], DoorView::Clear).status,
            DoorStatus::Open
        );
        // the door is 2 m ahead and the laser sees a surface across it: misses count
        for k in 1..3 {
            let out = t.update(&[], DoorView::Blocked);
            assert!(out.checkable);
            assert_eq!(out.status, DoorStatus::Open, "after {k} misses");
        }
        // one scan that sees through it (no hole matched) starts the count over
        t.update(&[], DoorView::Clear);
        assert_eq!(t.state().consecutive_misses, 0);
        for _ in 0..2 {
            t.update(&[], DoorView::Blocked);
        }
        // an unseen opening counts nothing
        assert_eq!(t.update(&[], DoorView::Unseen).status, DoorStatus::Open);
        assert_eq!(t.update(&[], DoorView::Blocked).status, DoorStatus::Closed);
        // a matching hole reopens it and resets the count
        assert_eq!(
            t.update(&[hole(door)], DoorView::Clear).status,
            DoorStatus::Open
        );
        assert_eq!(t.state().consecutive_misses, 0);
    }

    #[test]
    fn misses_far_away_or_out_of_view_do_not_close_the_door() {
        for door in [
            Pose2::new(6.0, 0.0, 0.0),                         // too far
            Pose2::new(-1.5, 0.5, std::f64::consts::PI),       // behind
            Pose2::new(0.2, 2.0, std::f64::consts::FRAC_PI_2), // beside, > 1.2 rad
            Pose2::new(0.5, 0.05, 0.0),                        // being passed, < 1 m
        ] {
            let mut t = tracker(door);
            for _ in 0..10 {
                assert!(!t.update(&[], DoorView::Blocked).checkable);
            }
            assert_eq!(t.status(), DoorStatus::Unknown, "{door:?}");
        }
        // Too uncertain: the opening the laser looks at may not be the door's.
        let mut t = DoorTracker::new(
            Pose2::new(2.0, 0.1, 0.0),
            Matrix3::from_diagonal(&Vector3::new(0.09, 0.09, 0.01)),
            &RelocationConfig::default(),
        )
        .unwrap();
        for _ in 0..10 {
            assert!(!t.update(&[], DoorView::Blocked).checkable);
        }
        assert_eq!(t.status(), DoorStatus::Unknown);
    }

    #[test]
    fn uncertainty_growth_means_lost() {
        let mut t = tracker(Pose2::new(3.0, 0.0, 0.0));
        let q = Matrix3::from_diagonal(&Vector3::new(0.1, 0.1, 0.0));
        for _ in 0..9 {
            t.predict(&Pose2::IDENTITY, &q).unwrap();
        }
        assert_ne!(t.status(), DoorStatus::Lost);
        for _ in 0..2 {
            t.predict(&Pose2::IDENTITY, &q).unwrap();
        }
        assert_eq!(t.status(), DoorStatus::Lost);
        assert!(t.position_sigma_m() > 1.0);
    }

    #[test]
    fn goal_is_beyond_the_door_on_its_normal() {
        let cfg = RelocationConfig {
            goal_distance_m: 1.5,
            ..RelocationConfig::default()
        };
        let t = DoorTracker::new(
            Pose2::new(3.0, 1.0, std::f64::consts::FRAC_PI_2),
            Matrix3::identity() * 0.01,
            &cfg,
        )
        .unwrap();
        let g = t.goal();
        assert!(
            g.difference(&Pose2::new(3.0, 2.5, std::f64::consts::FRAC_PI_2))
                .amax()
                < 1e-12
        );
        let approach = point_on_normal(&t.door(), -0.8);
        assert!((approach.position() - Vector2::new(3.0, 0.2)).norm() < 1e-12);
        assert!((t.door_normal() - Vector2::new(0.0, 1.0)).norm() < 1e-12);
    }

    #[test]
    fn state_round_trips_through_serde_and_restore() {
        let door = Pose2::new(2.0, 0.1, 0.05);
        let mut t = tracker(door);
        t.predict_odometry(&Pose2::IDENTITY, &Pose2::new(0.1, 0.0, 0.02))
            .unwrap();
        t.update(&[hole(Pose2::new(1.9, 0.1, 0.03))], DoorView::Clear);
        t.update(&[], DoorView::Blocked);
        let s = t.state();
        let json = serde_json::to_string(&s).unwrap();
        let back: TrackerState = serde_json::from_str(&json).unwrap();
        assert_eq!(back, s);
        let r = DoorTracker::restore(&back, &RelocationConfig::default()).unwrap();
        assert_eq!(r.state(), s);
        assert_eq!(r.door(), t.door());
        // a corrupt saved state is refused, not resumed
        let mut bad = s;
        bad.covariance[0][1] = 5.0;
        assert!(DoorTracker::restore(&bad, &RelocationConfig::default()).is_err());
        bad = s;
        bad.door_in_robot[2] = f64::NAN;
        assert!(DoorTracker::restore(&bad, &RelocationConfig::default()).is_err());
    }
}
