//! Integration of the representative points of the last N scans in the current laser frame
//! (DESIGN.md section 5).

use crate::config::{ConfigError, IntegrationConfig, LaserConfig};
use crate::deskew::CorrectedScan;
use crate::sectors::{SectorLayout, SectorScan};
use geometry::{Pose2, Vector2};
use std::collections::VecDeque;

/// A pose the integrator cannot use.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("odometry pose is not finite: ({x}, {y}, {theta})")]
pub struct PoseError {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

#[derive(Debug, Clone)]
struct Stored {
    laser_in_odom: Pose2,
    points: Vec<Vector2<f64>>,
}

/// Step-shaped integrator: `ScanIntegrator::new(&cfg)`, then one `step` per corrected scan.
///
/// Each scan is sectored on its own (nearest point per sector, in its laser frame); the last
/// `scans` sets of representative points are kept with the laser's odometry pose and, on every
/// step, re-expressed in the current laser frame (`(-)x_OL_now (+) x_OL_k`) and sectored again.
/// Memory is bounded (`scans * sectors` points) and buffers are reused.
#[derive(Debug, Clone)]
pub struct ScanIntegrator {
    mount: Pose2,
    scans: usize,
    layout: SectorLayout,
    history: VecDeque<Stored>,
    current: SectorScan,
    out: SectorScan,
    isolated_return_m: f64,
}

impl ScanIntegrator {
    pub fn new(cfg: &LaserConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Self::with(cfg.mount.pose(), &cfg.integration))
    }

    fn with(mount: Pose2, cfg: &IntegrationConfig) -> Self {
        let layout = SectorLayout::new(cfg.sectors);
        ScanIntegrator {
            mount,
            scans: cfg.scans,
            layout,
            history: VecDeque::with_capacity(cfg.scans),
            current: SectorScan::new(layout),
            out: SectorScan::new(layout),
            isolated_return_m: cfg.isolated_return_m,
        }
    }

    /// Adds `scan` (motion corrected, in the laser frame at its reference time) taken when the
    /// robot was at `odom_pose` (robot in the odom frame, at the scan's reference time), and
    /// returns the nearest point per sector of the last `scans` scans, in the current laser
    /// frame. A non-finite pose is rejected and the history is left unchanged.
    pub fn step(
        &mut self,
        odom_pose: &Pose2,
        scan: &CorrectedScan,
    ) -> Result<&SectorScan, PoseError> {
        if !odom_pose.is_finite() {
            return Err(PoseError {
                x: odom_pose.x,
                y: odom_pose.y,
                theta: odom_pose.theta,
            });
        }
        let laser_now = odom_pose.compose(&self.mount);

        self.current.clear();
        let beams = &scan.beams;
        let gap = self.isolated_return_m;
        for (i, b) in beams.iter().enumerate().filter(|(_, b)| b.is_return()) {
            let near = |j: Option<usize>| {
                j.and_then(|j| beams.get(j))
                    .is_some_and(|n| n.is_return() && (n.rho_m - b.rho_m).abs() <= gap)
            };
            if gap > 0.0 && !near(i.checked_sub(1)) && !near(i.checked_add(1)) {
                continue;
            }
            self.current
                .insert_polar_with(b.rho_m, b.theta_rad, || b.point());
        }
        let mut stored = if self.history.len() >= self.scans {
            self.history.pop_front().unwrap_or_else(|| Stored {
                laser_in_odom: laser_now,
                points: Vec::new(),
            })
        } else {
            Stored {
                laser_in_odom: laser_now,
                points: Vec::with_capacity(self.layout.count()),
            }
        };
        stored.laser_in_odom = laser_now;
        stored.points.clear();
        stored.points.extend(self.current.points());
        self.history.push_back(stored);

        // the newest scan is already in the current frame
        self.out.clone_from(&self.current);
        let now_inv = laser_now.inverse();
        let older = self.history.len().saturating_sub(1);
        for s in self.history.iter().take(older) {
            let t = now_inv.compose(&s.laser_in_odom);
            for p in &s.points {
                self.out.insert(t.transform_point(*p));
            }
        }
        Ok(&self.out)
    }

    /// The last integrated output.
    pub fn last(&self) -> &SectorScan {
        &self.out
    }

    /// Scans currently integrated.
    pub fn len(&self) -> usize {
        self.history.len()
    }

    pub fn is_empty(&self) -> bool {
        self.history.is_empty()
    }

    /// Forgets the history (odometry reset, long gap).
    pub fn reset(&mut self) {
        self.history.clear();
        self.out.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ScanGeometry;
    use crate::deskew::{Beam, ScanCorrector, Twist};
    use crate::synth::{Segment, raycast, seg};

    fn scan_of(points: &[(f64, f64)]) -> CorrectedScan {
        CorrectedScan {
            stamp_ns: 0,
            beams: points
                .iter()
                .map(|&(x, y)| Beam {
                    rho_m: f64::hypot(x, y),
                    theta_rad: f64::atan2(y, x),
                })
                .collect(),
        }
    }

    fn cfg(scans: usize, sectors: usize, mount: Pose2) -> LaserConfig {
        let mut c = LaserConfig::default();
        c.integration.scans = scans;
        c.integration.sectors = sectors;
        // These scans are a few hand-placed points: no neighbours to tell speckle from objects.
        c.integration.isolated_return_m = 0.0;
        c.mount.x_m = mount.x;
        c.mount.y_m = mount.y;
        c.mount.theta_rad = mount.theta;
        c
    }

    /// A lone short return among wall returns is speckle, not the sector's nearest point; two
    /// adjacent returns at the same range are an object and stay.
    #[test]
    fn isolated_returns_are_not_representative_points() {
        let mut c = cfg(1, 8, Pose2::IDENTITY);
        c.integration.isolated_return_m = 0.15;
        let mut integ = ScanIntegrator::new(&c).unwrap();
        // A wall 3 m ahead seen by 21 beams over +-10 deg; beam 5 reads 0.4 m (speckle).
        let mut pts: Vec<(f64, f64)> = (-10..=10)
            .map(|d| {
                let a = f64::from(d).to_radians();
                (3.0 * a.cos(), 3.0 * a.sin())
            })
            .collect();
        let a = f64::from(-5).to_radians();
        pts[5] = (0.4 * a.cos(), 0.4 * a.sin());
        let out = integ.step(&Pose2::IDENTITY, &scan_of(&pts)).unwrap();
        let nearest = out.points().map(|p| p.norm()).fold(f64::INFINITY, f64::min);
        assert!(nearest > 2.9, "speckle kept: nearest {nearest}");
        // Two adjacent beams at 0.4 m: an object.
        let b = f64::from(-4).to_radians();
        pts[6] = (0.42 * b.cos(), 0.42 * b.sin());
        let out = integ.step(&Pose2::IDENTITY, &scan_of(&pts)).unwrap();
        let nearest = out.points().map(|p| p.norm()).fold(f64::INFINITY, f64::min);
        assert!(
            (nearest - 0.4).abs() < 1e-9,
            "object dropped: nearest {nearest}"
        );
    }

    /// Hand-computed: a point 2 m ahead at odom (0,0,0), after the robot moved to (1,0,pi/2),
    /// is at (0,-1) in the new frame.
    #[test]
    fn old_points_are_re_expressed_in_the_current_frame() {
        let mut it = ScanIntegrator::new(&cfg(10, 8, Pose2::IDENTITY)).unwrap();
        it.step(&Pose2::IDENTITY, &scan_of(&[(2.0, 0.0)])).unwrap();
        let out = it
            .step(
                &Pose2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2),
                &scan_of(&[]),
            )
            .unwrap();
        let pts: Vec<_> = out.points().collect();
        assert_eq!(pts.len(), 1);
        assert!((pts[0] - Vector2::new(0.0, -1.0)).norm() < 1e-12);
    }

    /// With a mount offset the same holds in the laser frame: laser 0.2 m ahead, the robot
    /// drives 0.5 m straight, a point 2 m ahead of the first laser pose is 1.5 m ahead now.
    #[test]
    fn mount_offset_is_applied() {
        let mount = Pose2::new(0.2, 0.0, 0.0);
        let mut it = ScanIntegrator::new(&cfg(10, 8, mount)).unwrap();
        it.step(&Pose2::new(3.0, 1.0, 0.0), &scan_of(&[(2.0, 0.0)]))
            .unwrap();
        let out = it.step(&Pose2::new(3.5, 1.0, 0.0), &scan_of(&[])).unwrap();
        let p = out.points().next().unwrap();
        assert!((p - Vector2::new(1.5, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn history_is_bounded_and_nearest_wins() {
        let mut it = ScanIntegrator::new(&cfg(3, 8, Pose2::IDENTITY)).unwrap();
        // scan 0 sees something very close ahead; 3 scans later it is forgotten
        it.step(&Pose2::IDENTITY, &scan_of(&[(0.5, 0.0)])).unwrap();
        for _ in 0..2 {
            let out = it.step(&Pose2::IDENTITY, &scan_of(&[(2.0, 0.0)])).unwrap();
            assert!((out.range_m(4).unwrap() - 0.5).abs() < 1e-12);
        }
        assert_eq!(it.len(), 3);
        let out = it.step(&Pose2::IDENTITY, &scan_of(&[(2.0, 0.0)])).unwrap();
        assert!((out.range_m(4).unwrap() - 2.0).abs() < 1e-12);
        assert_eq!(it.len(), 3);
        assert!(
            it.step(&Pose2::new(f64::NAN, 0.0, 0.0), &scan_of(&[]))
                .is_err()
        );
        assert_eq!(it.len(), 3);
        it.reset();
        assert!(it.is_empty());
    }

    /// Driving along a corridor past a pillar: once the pillar is behind the laser's 270 deg
    /// field of view, the integrated scan still holds it, at the right place.
    #[test]
    fn obstacle_left_behind_stays_in_the_integrated_scan() {
        let world: Vec<Segment> = vec![
            seg([-5.0, -1.0], [20.0, -1.0]),
            seg([-5.0, 1.0], [20.0, 1.0]),
            // pillar face, 0.2 m wide, right of the path
            seg([1.0, -0.6], [1.2, -0.6]),
        ];
        let geom = ScanGeometry::default();
        let mut corr = ScanCorrector::new(Pose2::IDENTITY);
        let mut it = ScanIntegrator::new(&cfg(10, 72, Pose2::IDENTITY)).unwrap();
        let mut last = None;
        for k in 0..10 {
            let robot = Pose2::new(0.3 * k as f64, 0.0, 0.0);
            let ranges: Vec<f32> = (0..1081)
                .map(|i| raycast(&world, &robot, geom.beam_angle(i), 30.0) as f32)
                .collect();
            let scan = corr.correct(0, &geom, &ranges, Twist::default()).unwrap();
            last = Some((robot, it.step(&robot, scan).unwrap().clone()));
        }
        let (robot, out) = last.unwrap();
        // Robot at x = 2.7: the pillar is at bearing -158 to -161 deg, outside the 270 deg field
        // of view, so only remembered points can be there; they must lie on the pillar face.
        for corner in [Vector2::new(1.15, -0.6), Vector2::new(1.1, -0.6)] {
            let c = robot.inverse_transform_point(corner);
            let bearing = c.y.atan2(c.x);
            assert!(bearing.abs() > 135f64.to_radians());
            let p = out.sectors()[out.layout().index(bearing)].unwrap();
            let w = robot.transform_point(p);
            assert!(
                (w.y + 0.6).abs() < 1e-6 && (0.99..=1.21).contains(&w.x),
                "sector point {w:?} is not on the pillar"
            );
        }
    }
}
