//! The navigator's step (DESIGN.md section 5, "Navigation"; the paper's reactive navigation
//! with wall following and door passing).
//!
//! Inputs: the newest `door/estimate` ([`Pilot::on_estimate`]) and `odometry`
//! ([`Pilot::on_odometry`]), kept; each `scan/sectors` sample ([`Pilot::on_sectors`], with the
//! time it was received) is a cycle: [`navigation::Navigator`] runs on its points (in the robot
//! frame) toward the door, and the cycle's `motor/command` ([`Command`]) is valid for
//! `command_validity_ms` from the scan's arrival and carries the scan's trace. A scan received
//! longer than `deadline_ms` after it was taken is not driven on ([`OnSectors::Stale`]): a
//! restarted navigator is handed the last one published, however old, and the caller's
//! deadline then runs on.
//!
//! The door estimate refers to the robot at its own odometry pose; the sector points to the
//! robot at the scan's. The door and the goal beyond it (door-relocation's `goal_in_robot`, the
//! one place its distance is configured) are re-expressed at the scan's pose through the two
//! odometry poses, so the command is computed in one consistent frame.
//!
//! No door yet (door-relocation's status `Unknown`), or the door lost (too uncertain to drive
//! to) for `search.lost_after_ms`: the robot searches ([`search`]: sweeps in steps with still
//! frames, explores, gives up after `search.give_up_s`), counting as still frames the
//! `door/vision` verdicts ([`Pilot::on_observation`]) on frames exposed at rest, until
//! door-relocation has a door again.
//!
//! Stop (zero velocities, [`StopReason`]) when there is no door estimate, it is stale, the door
//! is closed (door-relocation says so only when it is to be stopped at), its goal is not past
//! the door, the search gave up; while a lost door is held before the search; and on a missed
//! deadline ([`Pilot::on_missed_deadline`]). Such a stop is immediate; the navigation crate's
//! rate limiters then ramp up from it, and its stuck detector does not count the held cycles.
//! A search's turn in place is commanded at `search.turn_w_radps` from rest, as a turn of the
//! base is: the base ramps it within its own acceleration limit (the simulated one's
//! `max_wheel_accel`, a Pioneer's `RotAccel`); ramped here as well, every step would take
//! longer and fewer searches would find the door within `give_up_s`.

pub mod config;
pub mod search;

pub use config::{Config, SearchConfig};
pub use search::SearchStep;

use crate::poses::pose2;
use ipc_types::{
    DoorEstimate, DoorObservation, DoorStatus, Header, MAX_SECTOR_POINTS, MotorCommand, Odometry,
    SectorScan, Stage, TraceEvent,
};
use nalgebra::Vector2;
use navigation::{NavInputs, Navigator, Target};
use search::{Search, SearchCommand};

/// Why the navigator commands a stop this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopReason {
    MissedDeadline,
    NoEstimate,
    StaleEstimate,
    /// No door yet, and the search is off.
    DoorUnknown,
    DoorClosed,
    /// The door is lost; the search starts after `search.lost_after_ms`.
    DoorLost,
    /// The estimate is usable but its goal is not past the door (navigation's `InvalidTarget`).
    InvalidGoal,
    /// The search found no door in this many seconds.
    NoDoorFound {
        after_s: f64,
    },
}

impl StopReason {
    /// How the heartbeat reason of [`StopReason::NoDoorFound`] begins (then "N s").
    pub const NO_DOOR_FOUND: &'static str = "stopped: no door found after";
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::MissedDeadline => {
                f.write_str("stopped: no scan/sectors within the deadline")
            }
            StopReason::NoEstimate => f.write_str("stopped: no door estimate"),
            StopReason::StaleEstimate => f.write_str("stopped: door estimate stale"),
            StopReason::DoorUnknown => f.write_str("stopped: no door found yet"),
            StopReason::DoorClosed => f.write_str("stopped: door closed"),
            StopReason::DoorLost => f.write_str("stopped: door estimate lost"),
            StopReason::InvalidGoal => {
                f.write_str("stopped: the estimate's goal is not past the door")
            }
            StopReason::NoDoorFound { after_s } => {
                write!(f, "{} {after_s:.0} s", Self::NO_DOOR_FOUND)
            }
        }
    }
}

impl StopReason {
    pub fn counter(self) -> &'static str {
        match self {
            StopReason::MissedDeadline => "missed_deadlines",
            _ => "stops_no_goal",
        }
    }
}

/// What a cycle did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Driving to the door, in this mode.
    Driving(navigation::Mode),
    /// Looking for a door.
    Searching(SearchStep),
    /// Stopped, for this reason.
    Stopped(StopReason),
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Outcome::Driving(mode) => f.write_str(mode.as_str()),
            Outcome::Searching(step) => f.write_str(step.as_str()),
            Outcome::Stopped(reason) => reason.fmt(f),
        }
    }
}

/// The navigation crate's clock: `CLOCK_MONOTONIC` in seconds.
fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// The command of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    pub v: f64,
    pub w: f64,
    pub outcome: Outcome,
}

impl Decision {
    pub fn stop(reason: StopReason) -> Self {
        Decision {
            v: 0.0,
            w: 0.0,
            outcome: Outcome::Stopped(reason),
        }
    }
}

/// A `motor/command` to publish: the decision, with the header it carries.
#[derive(Debug, Clone, Copy)]
pub struct Command<'a> {
    pub decision: Decision,
    /// The scan whose trace the command continues, and when it was received; none for a stop
    /// commanded without a scan.
    trigger: Option<(&'a Header, u64)>,
    stamp_ns: u64,
    valid_until_ns: u64,
}

impl Command<'_> {
    /// Writes the command into a (zeroed) `motor/command` sample.
    pub fn fill(&self, c: &mut MotorCommand) {
        if let Some((header, received_ns)) = self.trigger {
            c.header.continue_trace(header);
            c.header
                .stamp(Stage::Navigator, TraceEvent::Received, received_ns);
        }
        c.header.stamp_ns = self.stamp_ns;
        c.v_mps = self.decision.v;
        c.w_radps = self.decision.w;
        c.valid_until_ns = self.valid_until_ns;
    }
}

/// What a `scan/sectors` sample gave.
#[derive(Debug, Clone, Copy)]
pub enum OnSectors<'a> {
    /// The cycle's command (a stop of the navigator's own included).
    Command(Command<'a>),
    /// Received more than `deadline_ms` after it was taken: not a scan to drive on.
    Stale { age_ns: u64 },
}

/// The step of the navigator: sector points and the door estimate in, a command out.
#[derive(Debug)]
pub struct Pilot {
    cfg: Config,
    nav: Navigator,
    points: Vec<Vector2<f64>>,
    estimate: Option<DoorEstimate>,
    odometry: Option<Odometry>,
    search: Search,
    /// The door lost since (scan stamps).
    lost_since_ns: Option<u64>,
}

impl Pilot {
    pub fn new(cfg: &Config) -> Self {
        Pilot {
            cfg: cfg.clone(),
            nav: Navigator::new(&cfg.nav),
            points: Vec::with_capacity(MAX_SECTOR_POINTS),
            estimate: None,
            odometry: None,
            search: Search::new(&cfg.search, cfg.nav.robot_radius_m),
            lost_since_ns: None,
        }
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The newest `door/estimate`, for the next cycles.
    pub fn on_estimate(&mut self, e: &DoorEstimate) {
        self.estimate = Some(*e);
    }

    /// The newest `odometry` (its measured speeds feed the rate limiters).
    pub fn on_odometry(&mut self, o: &Odometry) {
        self.odometry = Some(*o);
    }

    /// A `door/vision` sample: door-vision's verdict on the frame exposed at its stamp (an
    /// open door seen or not), which the search counts when the robot stood still for it.
    pub fn on_observation(&mut self, o: &DoorObservation) {
        let saw_door = o.source().is_some_and(|s| s != ipc_types::DoorSource::None)
            && o.state() == Some(ipc_types::DoorState::Open);
        self.search.on_verdict(o.header.stamp_ns, saw_door);
    }

    /// One cycle on a `scan/sectors` sample received at `received_ns`. A stop of the
    /// navigator's own (no usable estimate) is immediate; the navigator's rate limiters then
    /// continue from it.
    pub fn on_sectors<'a>(&mut self, received_ns: u64, sectors: &'a SectorScan) -> OnSectors<'a> {
        let age_ns = received_ns.saturating_sub(sectors.header.stamp_ns);
        if age_ns > self.cfg.deadline_ms * 1_000_000 {
            return OnSectors::Stale { age_ns };
        }
        let decision = self.decide(sectors);
        OnSectors::Command(Command {
            decision,
            trigger: Some((&sectors.header, received_ns)),
            stamp_ns: sectors.header.stamp_ns,
            valid_until_ns: self.valid_until(received_ns),
        })
    }

    /// No scan within the deadline at `now_ns`: stop now rather than let the last command run
    /// out.
    pub fn on_missed_deadline(&mut self, now_ns: u64) -> Command<'static> {
        self.nav.commanded(seconds(now_ns), 0.0, 0.0);
        self.stop(now_ns)
    }

    /// A stop commanded at `now_ns` that is no cycle (the last command before the process
    /// exits).
    pub fn stop(&self, now_ns: u64) -> Command<'static> {
        Command {
            decision: Decision::stop(StopReason::MissedDeadline),
            trigger: None,
            stamp_ns: now_ns,
            valid_until_ns: self.valid_until(now_ns),
        }
    }

    fn valid_until(&self, from_ns: u64) -> u64 {
        from_ns.saturating_add(self.cfg.command_validity_ms * 1_000_000)
    }

    /// The cycle's decision. A command that is not the navigation crate's own output (a stop,
    /// a turn of the sweep) is told to it, so its rate limiters continue from it.
    fn decide(&mut self, sectors: &SectorScan) -> Decision {
        let now_ns = sectors.header.stamp_ns;
        let decision = match self.plan(sectors) {
            Plan::Stop(reason) => Decision::stop(reason),
            Plan::Door { door, goal } => self.drive(sectors, Target::Door { door, goal }),
            Plan::Search => self.search(sectors),
        };
        if !matches!(
            decision.outcome,
            Outcome::Driving(_) | Outcome::Searching(SearchStep::Exploring)
        ) {
            self.nav.commanded(seconds(now_ns), decision.v, decision.w);
        }
        decision
    }

    /// What to do with the estimate in hand.
    fn plan(&mut self, sectors: &SectorScan) -> Plan {
        let now_ns = sectors.header.stamp_ns;
        let Some(est) = self.estimate else {
            return Plan::Stop(StopReason::NoEstimate);
        };
        let age_ns = now_ns.abs_diff(est.header.stamp_ns);
        if age_ns > self.cfg.max_estimate_age_ms * 1_000_000 {
            return Plan::Stop(StopReason::StaleEstimate);
        }
        let status = est.status();
        if status != Some(DoorStatus::Lost) {
            self.lost_since_ns = None;
        }
        match status {
            Some(DoorStatus::Predicted | DoorStatus::Open) => {}
            Some(DoorStatus::Closed) => {
                self.end_search();
                return Plan::Stop(StopReason::DoorClosed);
            }
            Some(DoorStatus::Lost) => {
                let since = *self.lost_since_ns.get_or_insert(now_ns);
                if now_ns.saturating_sub(since) < self.cfg.search.lost_after_ms * 1_000_000 {
                    return Plan::Stop(StopReason::DoorLost);
                }
                return self.search_plan();
            }
            Some(DoorStatus::Unknown) | None => return self.search_plan(),
        }
        self.end_search();
        // The door and its goal, re-expressed from the estimate's robot pose to the scan's.
        let robot_at_scan = pose2(&sectors.robot_in_odom);
        let estimate_in_scan = robot_at_scan.relative(&pose2(&est.robot_in_odom));
        Plan::Door {
            door: estimate_in_scan.compose(&pose2(&est.door_in_robot)),
            goal: estimate_in_scan
                .compose(&pose2(&est.goal_in_robot))
                .position(),
        }
    }

    fn search_plan(&self) -> Plan {
        if self.cfg.search.enabled {
            Plan::Search
        } else {
            Plan::Stop(StopReason::DoorUnknown)
        }
    }

    /// A door is known: the search (if any) ends, and the navigation crate forgets the
    /// exploring legs' goals.
    fn end_search(&mut self) {
        if self.search.active() {
            self.search.end();
            self.nav.reset();
        }
    }

    /// The obstacle points of `sectors` in the robot frame, into `self.points`. The sample
    /// names the laser frame its points are in: the mount is configured in scan-correction
    /// only.
    fn load_points(&mut self, sectors: &SectorScan) {
        let mount = pose2(&sectors.laser_in_robot);
        self.points.clear();
        self.points.extend(
            sectors
                .points()
                .iter()
                .map(|p| mount.transform_point(Vector2::new(f64::from(p.x_m), f64::from(p.y_m)))),
        );
    }

    fn measured(&self) -> (f64, f64) {
        self.odometry
            .as_ref()
            .map_or((0.0, 0.0), |o| (o.v_mps, o.w_radps))
    }

    /// One cycle of the navigation crate toward `target`.
    fn drive(&mut self, sectors: &SectorScan, target: Target) -> Decision {
        self.load_points(sectors);
        let (measured_v, measured_w) = self.measured();
        let out = self.nav.step(
            seconds(sectors.header.stamp_ns),
            &NavInputs {
                obstacles: &self.points,
                target,
                measured_v,
                measured_w,
            },
        );
        Decision {
            v: out.v,
            w: out.w,
            outcome: match out.reason {
                navigation::Reason::InvalidTarget => Outcome::Stopped(StopReason::InvalidGoal),
                _ => Outcome::Driving(out.mode),
            },
        }
    }

    /// One cycle of the search.
    fn search(&mut self, sectors: &SectorScan) -> Decision {
        let now_ns = sectors.header.stamp_ns;
        self.load_points(sectors);
        let (measured_v, measured_w) = self.measured();
        let robot = pose2(&sectors.robot_in_odom);
        let searching = |v, w, step| Decision {
            v,
            w,
            outcome: Outcome::Searching(step),
        };
        match self
            .search
            .step(now_ns, &robot, measured_v, measured_w, &self.points)
        {
            SearchCommand::Look => searching(0.0, 0.0, SearchStep::Looking),
            SearchCommand::Turn(w) => searching(0.0, w, SearchStep::Turning),
            SearchCommand::Explore(goal) => {
                let d = self.drive(sectors, Target::Goal(goal));
                if matches!(
                    d.outcome,
                    Outcome::Driving(navigation::Mode::Reached | navigation::Mode::Stopped)
                ) {
                    // At the leg's goal (or it cannot be driven to): sweep here, from scratch.
                    self.search.leg_done(now_ns);
                    self.nav.reset();
                }
                searching(d.v, d.w, SearchStep::Exploring)
            }
            SearchCommand::GaveUp { after_s } => {
                Decision::stop(StopReason::NoDoorFound { after_s })
            }
        }
    }
}

/// What a cycle is for.
#[derive(Debug, Clone, Copy)]
enum Plan {
    Stop(StopReason),
    Door {
        door: geometry::Pose2,
        goal: Vector2<f64>,
    },
    Search,
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]
    use super::*;
    use crate::poses::pose;
    use ipc_types::Topic;
    use ipc_types::topics::Pose;

    fn zeroed_sectors() -> Box<SectorScan> {
        let mut s = SectorScan::boxed_zeroed();
        s.laser_in_robot = Pose::new(0.15, 0.0, 0.0);
        s.sectors = 72;
        s.scans = 1;
        s.header.stamp_ns = 1_000_000_000;
        s
    }

    /// An estimate whose goal is 1 m beyond the door, as door-relocation ships it.
    fn estimate(status: DoorStatus, stamp_ns: u64, door: Pose, robot: Pose) -> DoorEstimate {
        let goal = pose2(&door).compose(&geometry::Pose2::new(1.0, 0.0, 0.0));
        DoorEstimate {
            header: ipc_types::Header {
                stamp_ns,
                ..Default::default()
            },
            door_in_robot: door,
            covariance: [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.001],
            goal_in_robot: pose(&goal),
            robot_in_odom: robot,
            width_m: 0.9,
            last_mahalanobis_d2: f64::MAX,
            planar_scans: 0,
            holes_seen: 0,
            relocations: 0,
            status: status as u8,
            _reserved: [0; 3],
        }
    }

    /// The cycle's decision on a scan received as it was taken.
    fn cycle(p: &mut Pilot, s: &SectorScan, e: Option<&DoorEstimate>) -> Decision {
        if let Some(e) = e {
            p.on_estimate(e);
        }
        match p.on_sectors(s.header.stamp_ns, s) {
            OnSectors::Command(c) => c.decision,
            stale => panic!("{stale:?}"),
        }
    }

    /// The navigator's config with the search off: no door means a stop.
    fn no_search() -> Config {
        let mut cfg = Config::default();
        cfg.search.enabled = false;
        cfg.validate().unwrap()
    }

    #[test]
    fn stops_without_a_usable_door() {
        let mut p = Pilot::new(&no_search());
        let s = zeroed_sectors();
        assert_eq!(
            cycle(&mut p, &s, None),
            Decision::stop(StopReason::NoEstimate)
        );
        let door = Pose::new(3.0, 0.0, 0.0);
        for (status, reason) in [
            (DoorStatus::Unknown, StopReason::DoorUnknown),
            (DoorStatus::Closed, StopReason::DoorClosed),
        ] {
            let e = estimate(status, s.header.stamp_ns, door, Pose::default());
            assert_eq!(cycle(&mut p, &s, Some(&e)), Decision::stop(reason));
        }
        // Lost: held (the search starts after search.lost_after_ms).
        let e = estimate(DoorStatus::Lost, s.header.stamp_ns, door, Pose::default());
        assert_eq!(
            cycle(&mut p, &s, Some(&e)),
            Decision::stop(StopReason::DoorLost)
        );
        let old = estimate(DoorStatus::Open, 0, door, Pose::default());
        assert_eq!(
            cycle(&mut p, &s, Some(&old)),
            Decision::stop(StopReason::StaleEstimate)
        );
    }

    /// The command continues the scan's trace, is valid for `command_validity_ms` from the
    /// scan's arrival, and a scan older than the deadline on arrival gives none; a missed
    /// deadline gives a stop of its own.
    #[test]
    fn commands_carry_the_trace_and_stale_scans_give_none() {
        let cfg = Config::default().validate().unwrap();
        let mut p = Pilot::new(&cfg);
        let mut s = zeroed_sectors();
        s.header
            .stamp(Stage::ScanCorrection, TraceEvent::Published, 999_000_000);
        let received = s.header.stamp_ns + 2_000_000;
        let OnSectors::Command(c) = p.on_sectors(received, &s) else {
            panic!("a fresh scan is a cycle");
        };
        let mut m = MotorCommand::boxed_zeroed();
        c.fill(&mut m);
        assert_eq!(m.header.stamps().len(), 2);
        assert_eq!(
            m.header.find(Stage::Navigator, TraceEvent::Received),
            Some(received)
        );
        assert_eq!(m.header.stamp_ns, s.header.stamp_ns);
        assert_eq!(m.valid_until_ns, received + 300_000_000);
        let late = s.header.stamp_ns + 151_000_000;
        assert!(matches!(
            p.on_sectors(late, &s),
            OnSectors::Stale {
                age_ns: 151_000_000
            }
        ));
        let mut stop = MotorCommand::boxed_zeroed();
        p.on_missed_deadline(late).fill(&mut stop);
        assert_eq!((stop.v_mps, stop.w_radps), (0.0, 0.0));
        assert_eq!(stop.header.stamp_ns, late);
        assert_eq!(stop.header.stamps().len(), 0);
    }

    /// The door straight ahead of the estimate's pose is to the left of a robot that has since
    /// turned right: the navigator turns left toward it.
    #[test]
    fn the_door_is_re_expressed_at_the_scan_pose() {
        let cfg = Config::default().validate().unwrap();
        let mut p = Pilot::new(&cfg);
        let mut s = zeroed_sectors();
        s.robot_in_odom = Pose::new(0.0, 0.0, -0.5);
        let e = estimate(
            DoorStatus::Open,
            s.header.stamp_ns,
            Pose::new(4.0, 0.0, 0.0),
            Pose::new(0.0, 0.0, 0.0),
        );
        let d = cycle(&mut p, &s, Some(&e));
        assert!(matches!(d.outcome, Outcome::Driving(_)), "{d:?}");
        assert!(d.w > 0.0, "turns left toward the door: {d:?}");
    }

    /// The goal is the estimate's, re-expressed at the scan pose like the door: 0.3 m ahead of
    /// the estimate's pose is where the robot now stands, so it has arrived.
    #[test]
    fn the_goal_comes_from_the_estimate() {
        let cfg = Config::default().validate().unwrap();
        let mut p = Pilot::new(&cfg);
        let mut s = zeroed_sectors();
        s.robot_in_odom = Pose::new(0.3, 0.0, 0.0);
        let mut e = estimate(
            DoorStatus::Open,
            s.header.stamp_ns,
            Pose::new(-0.2, 0.0, 0.0),
            Pose::new(0.0, 0.0, 0.0),
        );
        e.goal_in_robot = Pose::new(0.3, 0.0, 0.0);
        let d = cycle(&mut p, &s, Some(&e));
        assert_eq!(
            d.outcome,
            Outcome::Driving(navigation::Mode::Reached),
            "{d:?}"
        );
        // A goal on the door line is refused, with its own reason.
        e.goal_in_robot = Pose::new(-0.2, 0.0, 0.0);
        let d = cycle(&mut p, &s, Some(&e));
        assert_eq!(
            d.outcome,
            Outcome::Stopped(StopReason::InvalidGoal),
            "{d:?}"
        );
    }

    /// After a stop of its own (a stale estimate for one scan) the navigator ramps up again from
    /// zero within the acceleration limit, not back to the speed before the stop.
    #[test]
    fn driving_resumes_from_a_stop_within_the_acceleration_limit() {
        let cfg = Config::default().validate().unwrap();
        let mut p = Pilot::new(&cfg);
        let mut s = zeroed_sectors();
        let door = Pose::new(4.0, 0.0, 0.0);
        let mut at = |k: u64, p: &mut Pilot, estimate_stamp: Option<u64>| {
            s.header.stamp_ns = 1_000_000_000 + k * 100_000_000;
            let stamp = estimate_stamp.unwrap_or(s.header.stamp_ns);
            let e = estimate(DoorStatus::Open, stamp, door, Pose::default());
            cycle(p, &s, Some(&e))
        };
        // Within the stuck window (50 cycles of driving; the pose never changes here).
        let cruise =
            |range: std::ops::Range<u64>,
             p: &mut Pilot,
             at: &mut dyn FnMut(u64, &mut Pilot, Option<u64>) -> Decision| {
                let v = range.map(|k| at(k, p, None).v).last().unwrap_or(0.0);
                assert!(v > 0.3, "cruising: {v}");
            };
        let ramp = cfg.nav.accel_mps2 * cfg.nav.period_s;
        let one_cycle_from_zero = |d: Decision| {
            assert!(
                d.v > 0.0 && d.v <= ramp + 1e-9,
                "{} after the stop, limit {ramp}",
                d.v
            );
        };
        cruise(0..10, &mut p, &mut at);
        // One stale scan...
        let d = at(10, &mut p, Some(0));
        assert_eq!(
            (d.v, d.outcome),
            (0.0, Outcome::Stopped(StopReason::StaleEstimate))
        );
        one_cycle_from_zero(at(11, &mut p, None));
        cruise(12..20, &mut p, &mut at);
        // ...four (still within max_dt_s of the last step)...
        for k in 20..24 {
            assert_eq!(at(k, &mut p, Some(0)).v, 0.0);
        }
        one_cycle_from_zero(at(24, &mut p, None));
        cruise(25..33, &mut p, &mut at);
        // ...and a missed deadline's stop.
        p.on_missed_deadline(1_000_000_000 + 33 * 100_000_000);
        one_cycle_from_zero(at(34, &mut p, None));
    }

    /// Short holds between driving cycles do not switch the stuck detector off: a robot that
    /// makes no progress (its pose never changes here) while every other scan is held still
    /// starts wall following, once it has driven for the stuck window.
    #[test]
    fn short_holds_do_not_switch_the_stuck_detector_off() {
        let cfg = no_search();
        let mut p = Pilot::new(&cfg);
        let mut s = zeroed_sectors();
        let door = Pose::new(6.0, 0.0, 0.0);
        let mut first = None;
        for k in 0..300u64 {
            s.header.stamp_ns = 1_000_000_000 + k * 100_000_000;
            let status = if k % 2 == 0 {
                DoorStatus::Open
            } else {
                DoorStatus::Unknown
            };
            let e = estimate(status, s.header.stamp_ns, door, Pose::default());
            if cycle(&mut p, &s, Some(&e)).outcome == Outcome::Driving(navigation::Mode::WallFollow)
            {
                first = first.or(Some(k));
            }
        }
        // 5 s of driving cycles in every other scan: about 10 s in.
        let window = (cfg.nav.stuck_window_s / cfg.nav.period_s) as u64;
        assert!(
            first.is_some_and(|k| (2 * window - 4..=2 * window + 4).contains(&k)),
            "first wall following at scan {first:?}"
        );
    }

    /// A hold longer than the stuck window (the door unknown for 6 s, as while vision looks for
    /// it again) does not count as lack of progress: the robot resumes its approach instead of
    /// starting to follow a wall in free space.
    #[test]
    fn a_long_hold_is_not_taken_for_being_stuck() {
        let cfg = no_search();
        assert!(cfg.nav.stuck_window_s < 6.0);
        let mut p = Pilot::new(&cfg);
        let mut s = zeroed_sectors();
        let door = Pose::new(6.0, 0.0, 0.0);
        let mut at = |k: u64, p: &mut Pilot, status: DoorStatus| {
            s.header.stamp_ns = 1_000_000_000 + k * 100_000_000;
            let e = estimate(status, s.header.stamp_ns, door, Pose::default());
            cycle(p, &s, Some(&e))
        };
        for k in 0..20 {
            assert_eq!(
                at(k, &mut p, DoorStatus::Open).outcome,
                Outcome::Driving(navigation::Mode::GoToApproach)
            );
        }
        for k in 20..80 {
            let d = at(k, &mut p, DoorStatus::Unknown);
            assert_eq!(d.outcome, Outcome::Stopped(StopReason::DoorUnknown));
        }
        let d = at(80, &mut p, DoorStatus::Open);
        assert_eq!(
            d.outcome,
            Outcome::Driving(navigation::Mode::GoToApproach),
            "{d:?}"
        );
    }

    /// A robot on a plane, driven by the pilot's commands (a perfect base and odometry) in an
    /// empty room, with door-vision judging a frame every second: what it knows of the door is
    /// scripted per cycle.
    struct Drill {
        p: Pilot,
        robot: geometry::Pose2,
        v: f64,
        w: f64,
        k: u64,
    }

    impl Drill {
        fn new(cfg: &Config) -> Self {
            Drill {
                p: Pilot::new(cfg),
                robot: geometry::Pose2::IDENTITY,
                v: 0.0,
                w: 0.0,
                k: 0,
            }
        }

        fn t_ns(&self) -> u64 {
            1_000_000_000 + self.k * 100_000_000
        }

        /// One 100 ms cycle; `door` is the estimate's status and the door in the odom frame.
        fn cycle(&mut self, door: Option<(DoorStatus, geometry::Pose2)>) -> Decision {
            let t = self.t_ns();
            let robot = pose(&self.robot);
            let mut o = Odometry::boxed_zeroed();
            o.header.stamp_ns = t;
            o.pose_odom = robot;
            (o.v_mps, o.w_radps) = (self.v, self.w);
            self.p.on_odometry(&o);
            let e = match door {
                Some((status, d)) => estimate(status, t, pose(&self.robot.relative(&d)), robot),
                None => estimate(DoorStatus::Unknown, t, Pose::default(), robot),
            };
            self.p.on_estimate(&e);
            if self.k.is_multiple_of(10) {
                let mut v = DoorObservation::boxed_zeroed();
                v.header.stamp_ns = t;
                self.p.on_observation(&v);
            }
            let mut s = zeroed_sectors();
            s.header.stamp_ns = t;
            s.robot_in_odom = robot;
            let d = cycle(&mut self.p, &s, None);
            (self.v, self.w) = (d.v, d.w);
            let (c, sn) = (self.robot.theta.cos(), self.robot.theta.sin());
            self.robot = geometry::Pose2::new(
                self.robot.x + d.v * 0.1 * c,
                self.robot.y + d.v * 0.1 * sn,
                geometry::wrap_angle(self.robot.theta + d.w * 0.1),
            );
            self.k += 1;
            d
        }
    }

    /// No door at all: the robot first looks (standing still for a still frame), then turns
    /// in steps with a stop at each, through a full turn; it then explores (drives), sweeps
    /// again, and after `give_up_s` stops for good, saying so.
    #[test]
    fn no_door_sweep_explore_then_give_up() {
        let cfg = Config::default().validate().unwrap();
        let mut d = Drill::new(&cfg);
        let first = d.cycle(None);
        assert_eq!(
            first,
            Decision {
                v: 0.0,
                w: 0.0,
                outcome: Outcome::Searching(SearchStep::Looking)
            }
        );
        let (mut turned, mut explored_at, mut stops, mut last) = (0.0, None, 0, first.outcome);
        let mut heading = d.robot.theta;
        while d.k < 1300 {
            let dec = d.cycle(None);
            match dec.outcome {
                Outcome::Searching(SearchStep::Turning) => {
                    assert_eq!((dec.v, dec.w), (0.0, cfg.search.turn_w_radps));
                }
                Outcome::Searching(SearchStep::Looking) => {
                    assert_eq!((dec.v, dec.w), (0.0, 0.0));
                    if last != dec.outcome {
                        stops += 1;
                    }
                }
                Outcome::Searching(SearchStep::Exploring) => {
                    explored_at.get_or_insert(d.k);
                }
                Outcome::Stopped(StopReason::NoDoorFound { after_s }) => {
                    assert_eq!(after_s, 120.0);
                    assert_eq!((dec.v, dec.w), (0.0, 0.0));
                    break;
                }
                other => panic!("{other:?} at cycle {}", d.k),
            }
            if explored_at.is_none() {
                turned += geometry::wrap_angle(d.robot.theta - heading).abs();
            }
            heading = d.robot.theta;
            last = dec.outcome;
        }
        let explored_at = explored_at.expect("explores after a sweep");
        assert!(turned >= std::f64::consts::TAU - 1e-6, "turned {turned}");
        assert!(stops >= 9, "{stops} stops in the first sweep");
        assert!(d.robot.position().norm() > 1.0, "explored: {:?}", d.robot);
        // gave up 120 s after the search started, at the first cycle
        assert_eq!(d.k, 1201, "explored at {explored_at}");
        assert_eq!(
            Outcome::Stopped(StopReason::NoDoorFound { after_s: 120.0 }).to_string(),
            "stopped: no door found after 120 s"
        );
    }

    /// A door that door-relocation finds in the middle of a sweep ends the search: the robot
    /// drives to it at once.
    #[test]
    fn a_door_found_mid_sweep_ends_the_search() {
        let cfg = Config::default().validate().unwrap();
        let mut d = Drill::new(&cfg);
        while d.robot.theta < 1.5 {
            assert!(matches!(d.cycle(None).outcome, Outcome::Searching(_)));
            assert!(d.k < 200, "the sweep turns");
        }
        let door = Some((DoorStatus::Predicted, geometry::Pose2::new(0.0, 3.0, 1.57)));
        let dec = d.cycle(door);
        assert!(matches!(dec.outcome, Outcome::Driving(_)), "{dec:?}");
        assert!(!d.p.search.active());
    }

    /// A door seen only after the robot moved (found while exploring) ends the search too.
    #[test]
    fn a_door_found_while_exploring() {
        let cfg = Config::default().validate().unwrap();
        let mut d = Drill::new(&cfg);
        while d.robot.position().norm() < 1.0 {
            assert!(matches!(d.cycle(None).outcome, Outcome::Searching(_)));
            assert!(d.k < 600, "explores");
        }
        let ahead = d.robot.compose(&geometry::Pose2::new(3.0, 0.0, 0.0));
        let dec = d.cycle(Some((DoorStatus::Predicted, ahead)));
        assert_eq!(
            dec.outcome,
            Outcome::Driving(navigation::Mode::GoToApproach)
        );
    }

    /// A door lost is held for `lost_after_ms`, then searched for; when door-relocation has it
    /// again, the robot drives to it.
    #[test]
    fn a_lost_door_is_searched_for_and_found() {
        let cfg = Config::default().validate().unwrap();
        let mut d = Drill::new(&cfg);
        let door = geometry::Pose2::new(4.0, 0.0, 0.0);
        for _ in 0..5 {
            assert!(matches!(
                d.cycle(Some((DoorStatus::Open, door))).outcome,
                Outcome::Driving(_)
            ));
        }
        for _ in 0..10 {
            assert_eq!(
                d.cycle(Some((DoorStatus::Lost, door))).outcome,
                Outcome::Stopped(StopReason::DoorLost)
            );
        }
        let dec = d.cycle(Some((DoorStatus::Lost, door)));
        assert_eq!(dec.outcome, Outcome::Searching(SearchStep::Looking));
        for _ in 0..30 {
            assert!(matches!(
                d.cycle(Some((DoorStatus::Lost, door))).outcome,
                Outcome::Searching(_)
            ));
        }
        let dec = d.cycle(Some((DoorStatus::Predicted, door)));
        assert!(matches!(dec.outcome, Outcome::Driving(_)), "{dec:?}");
    }

    /// A door door-relocation says is closed is stopped at, with the reason; no search.
    #[test]
    fn a_closed_door_is_stopped_at() {
        let cfg = Config::default().validate().unwrap();
        let mut d = Drill::new(&cfg);
        let door = geometry::Pose2::new(2.0, 0.0, 0.0);
        for _ in 0..20 {
            assert_eq!(
                d.cycle(Some((DoorStatus::Closed, door))),
                Decision::stop(StopReason::DoorClosed)
            );
        }
        assert_eq!(
            Outcome::Stopped(StopReason::DoorClosed).to_string(),
            "stopped: door closed"
        );
    }
}
