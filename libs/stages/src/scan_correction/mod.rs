//! scan-correction's step (DESIGN.md section 5, "Scan correction"): motion correction and
//! multi-scan integration of the laser.
//!
//! Inputs, in the order the process takes them on a wake: every `odometry` sample
//! ([`Correction::on_odometry`]) into a short [`OdomHistory`], then every `lidar/scan`
//! ([`Correction::on_scan`], with the time it was received). Per scan, the pose and twist at
//! the scan's reference time (its last beam) are interpolated from the history, or
//! extrapolated at constant twist past its ends; [`laser::ScanCorrector`] deskews the beams to
//! that instant and [`laser::ScanIntegrator`] sectors them together with the last scans.
//!
//! Outputs ([`Corrected`]): a `scan/sectors` sample for every corrected scan (the nearest point
//! per sector of the last `integration.scans` scans, in the current laser frame, with the
//! robot's odometry pose at the reference time and the laser mount `laser_in_robot`, from
//! `[mount]`: the one place it is configured), and a `scan/planar` sample every
//! `planar_every`-th one (the corrected scan resampled onto the device's angular grid, see
//! [`planar`]). Both carry the scan's trace plus this stage's `received` stamp, and
//! `header.stamp_ns` is the reference time of the corrected scan.
//!
//! A scan is not corrected ([`Skip`]) without odometry within `max_odometry_age_ms` of it (a
//! wrong correction would move obstacles), or with returns on fewer than `min_return_fraction`
//! of its known beams (a blinded or failing laser, which would otherwise read as free space).
//! Beams lost on the line (`LidarScan::lost`) give no sector point, like a no-return, and stay
//! lost in the planar scan, where the hole detector must not take them for an opening. After
//! `integration_reset_gap_ms` without a corrected scan, or when the odometry restarted, the
//! integrated history is dropped. The per-scan work reuses its buffers: no allocation.

pub mod config;
pub mod planar;

pub use config::Config;

use crate::config::ConfigError;
use crate::odometry::{LookupError, OdomHistory, OdomSample};
use crate::poses::pose;
use geometry::Pose2;
use ipc_types::{LidarScan, Odometry, PlanarScan, SectorScan, Stage, TraceEvent};
use laser::{Beam, ScanCorrector, ScanGeometry, ScanIntegrator, Twist};

/// Why a scan was not published.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Skip {
    #[error("{0}")]
    Odometry(#[from] LookupError),
    #[error("scan cannot be corrected: {0}")]
    Uncorrectable(String),
    #[error("only {returns} of {beams} beams returned (blinded or failing laser?)")]
    FewReturns { returns: usize, beams: usize },
}

impl Skip {
    /// A stable one-line reason for the heartbeat (the log line has the details).
    pub fn summary(&self) -> &'static str {
        match self {
            Skip::Odometry(LookupError::Empty) => "scans not published: no odometry yet",
            Skip::Odometry(LookupError::Stale { .. }) => "scans not published: odometry stale",
            Skip::Uncorrectable(_) => "scans not published: uncorrectable scan",
            Skip::FewReturns { .. } => "scans not published: too few laser returns",
        }
    }

    /// The heartbeat counter of this reason.
    pub fn counter(&self) -> &'static str {
        match self {
            Skip::Odometry(LookupError::Empty) => "no_odometry",
            Skip::Odometry(LookupError::Stale { .. }) => "stale_odometry",
            Skip::Uncorrectable(_) => "uncorrectable",
            Skip::FewReturns { .. } => "few_returns",
        }
    }
}

/// What one corrected scan gives, borrowed from the [`Correction`]'s buffers and the scan.
#[derive(Debug)]
pub struct Corrected<'a> {
    scan: &'a LidarScan,
    received_ns: u64,
    /// Reference time of the corrected scan (its last beam).
    pub stamp_ns: u64,
    /// Robot in the odom frame at `stamp_ns`.
    pub robot_in_odom: Pose2,
    /// The laser mount `x_RL`: the frame of `beams` and `sectors` in the robot frame.
    pub laser_in_robot: Pose2,
    pub twist: Twist,
    /// Every beam, corrected, in the laser frame at `stamp_ns`.
    pub beams: &'a [Beam],
    /// Nearest point per sector of the integrated scans, laser frame at `stamp_ns`.
    pub sectors: &'a laser::SectorScan,
    /// Scans integrated into `sectors`.
    pub scans: usize,
    /// Whether this scan is also due as a planar scan.
    pub planar_due: bool,
}

impl Corrected<'_> {
    /// Writes the integrated sectors into a (zeroed) `scan/sectors` sample.
    pub fn fill_sectors(&self, out: &mut SectorScan) {
        out.header.continue_trace(&self.scan.header);
        out.header.stamp(
            Stage::ScanCorrection,
            TraceEvent::Received,
            self.received_ns,
        );
        out.header.stamp_ns = self.stamp_ns;
        out.robot_in_odom = pose(&self.robot_in_odom);
        out.laser_in_robot = pose(&self.laser_in_robot);
        out.sectors = self.sectors.layout().count() as u32;
        out.scans = self.scans as u32;
        let mut n = 0;
        for (slot, p) in out.point.iter_mut().zip(self.sectors.points()) {
            slot.x_m = p.x as f32;
            slot.y_m = p.y as f32;
            n += 1;
        }
        out.count = n;
    }

    /// Writes the corrected scan into a (zeroed) `scan/planar` sample; returns the beams
    /// dropped off the grid.
    pub fn fill_planar(&self, out: &mut PlanarScan) -> usize {
        let scan = self.scan;
        out.header.continue_trace(&scan.header);
        out.header.stamp(
            Stage::ScanCorrection,
            TraceEvent::Received,
            self.received_ns,
        );
        out.header.stamp_ns = self.stamp_ns;
        out.robot_in_odom = pose(&self.robot_in_odom);
        out.laser_in_robot = pose(&self.laser_in_robot);
        let n = scan.ranges().len();
        out.count = n as u32;
        out.first_angle_rad = scan.first_angle_rad;
        out.angle_step_rad = scan.angle_step_rad;
        out.max_range_m = scan.max_range_m;
        let dropped = planar::resample(
            self.beams,
            &scan.lost,
            f64::from(scan.first_angle_rad),
            f64::from(scan.angle_step_rad),
            &mut out.range_m[..n],
            &mut out.lost,
        );
        out.lost_beams = out.lost.count();
        dropped
    }
}

/// The step of scan-correction: `on_odometry` for each odometry sample, `on_scan` for each
/// scan. The clock is not read: every time comes from the samples and the caller.
#[derive(Debug)]
pub struct Correction {
    cfg: Config,
    odom: OdomHistory,
    corrector: ScanCorrector,
    integrator: ScanIntegrator,
    corrected: u64,
    last_stamp_ns: Option<u64>,
}

impl Correction {
    pub fn new(cfg: &Config) -> Result<Self, ConfigError> {
        let laser = cfg.laser();
        Ok(Correction {
            cfg: cfg.clone(),
            odom: OdomHistory::new(cfg.odometry_history),
            corrector: ScanCorrector::from_config(&laser)?,
            integrator: ScanIntegrator::new(&laser)?,
            corrected: 0,
            last_stamp_ns: None,
        })
    }

    /// Adds an odometry sample (validated by the subscriber). Returns true when it showed the
    /// odometry restarted (time went backwards, or the pose jumped by more than
    /// `max_odometry_jump_m`): the history and the integration start over.
    pub fn on_odometry(&mut self, o: &Odometry) -> bool {
        let reset = self
            .odom
            .push(OdomSample::of(o), self.cfg.max_odometry_jump_m);
        if reset {
            self.integrator.reset();
        }
        reset
    }

    pub fn odometry(&self) -> &OdomHistory {
        &self.odom
    }

    /// Corrects and integrates one scan (validated by the subscriber), received at
    /// `received_ns`.
    pub fn on_scan<'a>(
        &'a mut self,
        received_ns: u64,
        scan: &'a LidarScan,
    ) -> Result<Corrected<'a>, Skip> {
        let geometry = ScanGeometry {
            first_angle_rad: f64::from(scan.first_angle_rad),
            angle_step_rad: f64::from(scan.angle_step_rad),
            beam_dt_s: f64::from(scan.beam_dt_ns) * 1e-9,
            min_range_m: f64::from(scan.min_range_m),
            max_range_m: f64::from(scan.max_range_m),
        };
        geometry
            .validate()
            .map_err(|e| Skip::Uncorrectable(e.to_string()))?;
        let ranges = scan.ranges();
        let returns = ranges
            .iter()
            .filter(|&&r| geometry.is_return(f64::from(r)))
            .count();
        // Of the beams known: those lost on the line (range 0) are not a blinded laser.
        let known = ranges.len().saturating_sub(scan.lost_beams as usize);
        if (returns as f64) < self.cfg.min_return_fraction * known as f64 {
            return Err(Skip::FewReturns {
                returns,
                beams: known,
            });
        }
        let span_ns = ranges.len().saturating_sub(1) as u64 * u64::from(scan.beam_dt_ns);
        let t_ref = scan.header.stamp_ns.saturating_add(span_ns);
        let max_age = self.cfg.max_odometry_age_ms * 1_000_000;
        let (pose, twist) = self.odom.at(t_ref, max_age)?;
        if self.last_stamp_ns.is_some_and(|last| {
            t_ref < last || t_ref - last > self.cfg.integration_reset_gap_ms * 1_000_000
        }) {
            self.integrator.reset();
        }
        self.corrector
            .correct(scan.header.stamp_ns, &geometry, ranges, twist)
            .map_err(|e| Skip::Uncorrectable(e.to_string()))?;
        let corrected = self.corrector.last();
        self.integrator
            .step(&pose, corrected)
            .map_err(|e| Skip::Uncorrectable(e.to_string()))?;
        self.last_stamp_ns = Some(t_ref);
        self.corrected += 1;
        Ok(Corrected {
            scan,
            received_ns,
            stamp_ns: corrected.stamp_ns,
            robot_in_odom: pose,
            laser_in_robot: self.cfg.mount.pose(),
            twist,
            beams: &corrected.beams,
            sectors: self.integrator.last(),
            scans: self.integrator.len(),
            planar_due: self
                .corrected
                .is_multiple_of(u64::from(self.cfg.planar_every)),
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]
    use super::*;

    fn odometry(stamp_ns: u64) -> Box<Odometry> {
        let mut o = <Odometry as ipc_types::Topic>::boxed_zeroed();
        o.header.stamp_ns = stamp_ns;
        o.battery_v = 12.0;
        o
    }

    /// 681 beams over 240 degrees at 10 Hz; `returned` of them at 2 m, the rest no return.
    fn scan(stamp_ns: u64, returned: usize) -> Box<LidarScan> {
        let mut s = <LidarScan as ipc_types::Topic>::boxed_zeroed();
        s.header.stamp_ns = stamp_ns;
        s.count = 681;
        s.beam_dt_ns = 97_000;
        s.scan_period_ns = 100_000_000;
        s.first_angle_rad = -2.094;
        s.angle_step_rad = 0.006_16;
        s.min_range_m = 0.02;
        s.max_range_m = 5.6;
        s.range_m[..returned].fill(2.0);
        s
    }

    /// A blinded laser (returns on under 10 % of the beams) is not read as free space: the scan
    /// is skipped with its own reason, and a normal one is corrected again after it.
    #[test]
    fn a_scan_of_almost_no_returns_is_not_published() {
        let mut c = Correction::new(&Config::default().validate().unwrap()).unwrap();
        for k in 0..5 {
            c.on_odometry(&odometry(k * 100_000_000));
        }
        let blinded = scan(300_000_000, 60);
        match c.on_scan(0, &blinded) {
            Err(
                e @ Skip::FewReturns {
                    returns: 60,
                    beams: 681,
                },
            ) => {
                assert_eq!(e.counter(), "few_returns");
            }
            other => panic!("{other:?}"),
        }
        let normal = scan(310_000_000, 70);
        assert!(c.on_scan(0, &normal).is_ok());
    }

    /// The outputs carry the scan's trace, this stage's received stamp and the reference time,
    /// and a planar scan is due every `planar_every`-th scan.
    #[test]
    fn outputs_continue_the_trace_and_planar_scans_come_every_nth() {
        let cfg = Config {
            planar_every: 3,
            ..Config::default()
        };
        let mut c = Correction::new(&cfg.validate().unwrap()).unwrap();
        for k in 0..40 {
            c.on_odometry(&odometry(k * 100_000_000));
        }
        let mut due = Vec::new();
        for k in 0..6u64 {
            let mut s = scan(1_000_000_000 + k * 100_000_000, 681);
            s.header.stamp(Stage::LidarStream, TraceEvent::Acquired, 5);
            let out = c.on_scan(2_000_000_000 + k, &s).unwrap();
            let mut sectors = <SectorScan as ipc_types::Topic>::boxed_zeroed();
            out.fill_sectors(&mut sectors);
            assert_eq!(sectors.header.stamps().len(), 2);
            assert_eq!(
                sectors
                    .header
                    .find(Stage::ScanCorrection, TraceEvent::Received),
                Some(2_000_000_000 + k)
            );
            assert_eq!(
                sectors.header.stamp_ns,
                s.header.stamp_ns + 680 * u64::from(s.beam_dt_ns)
            );
            due.push(out.planar_due);
        }
        assert_eq!(due, [false, false, true, false, false, true]);
    }
}
