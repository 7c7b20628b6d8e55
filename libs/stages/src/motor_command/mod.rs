//! motor-command's step (DESIGN.md sections 3, 4 and 6): what the driver of the P2OS base
//! decides, without its serial port.
//!
//! - Commands ([`BaseControl::on_command`]): the newest `motor/command` is obeyed while it is
//!   valid, speeds clamped to `max_v_mps` / `max_w_radps`, never longer than
//!   `max_command_validity_ms` after it arrived ([`deadman::Deadman`]); once it expires, or
//!   when none came, the base is commanded to stop.
//! - The velocity to write now ([`BaseControl::drive`]), in the wire's units
//!   ([`velocity_commands`]: `VEL` mm/s and `RVEL` deg/s), and the `motor/applied` sample it
//!   completes: a new command's (its trace with this stage's `received` stamp), or the expired
//!   command's for a deadman stop.
//! - Status packets ([`BaseControl::on_sip`]): each SIP is an `odometry` sample
//!   ([`odometry::OdometryTracker`]: pose unwrapped from the wrapping counters, `v` and `w` from
//!   the wheel speeds and `wheelbase_m`, flags, battery), stamped with the host time of the read
//!   that completed it. The `odom` frame continues across connections and restarts
//!   ([`odometry::Continuity`], which the process saves). A SIP that claims what the base
//!   cannot do ([`Implausible`]: wheel speeds, a pose or heading step beyond its limits) is
//!   not: it leaves the odometry as it was, and the next plausible one continues from the last
//!   plausible one.

pub mod config;
pub mod deadman;
pub mod odometry;

pub use config::Config;

use deadman::{Accepted, Deadman};
use ipc_types::{AppliedCommand, Header, MotorCommand, Odometry, Stage, TraceEvent};
use odometry::{Continuity, OdometryState, OdometryTracker};
use protocols::p2os::{Command, StandardSip};

/// `VEL` in mm/s and `RVEL` in deg/s, rounded to the wire's integers: what the base is sent
/// for the velocities `(v, w)`.
pub fn velocity_commands(v_mps: f64, w_radps: f64) -> [Command; 2] {
    let vel = (v_mps * 1000.0)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
    let rvel = w_radps
        .to_degrees()
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
    [Command::Vel(vel), Command::RotVel(rvel)]
}

/// The velocity to send now ([`BaseControl::drive`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    pub v_mps: f64,
    pub w_radps: f64,
    /// A command newer than the last drive is obeyed: send at once.
    pub fresh: bool,
    /// The command in force expired now: the deadman stop, send at once.
    pub stopped_now: bool,
    /// Write it now: it is fresh, a deadman stop, or a cycle (`cycle_ms`) has passed since the
    /// last write of this connection (the base's watchdog wants to hear from us).
    pub send: bool,
    /// The chain this write completes: the fresh command's trace, or the expired one's.
    applied: Option<Header>,
}

impl Drive {
    /// Writes the `motor/applied` sample of this write, done at `written_ns`, when it completes
    /// a chain (a fresh command or a deadman stop; a periodic resend completes none). Returns
    /// whether there is one.
    pub fn fill_applied(&self, a: &mut AppliedCommand, written_ns: u64) -> bool {
        let Some(trace) = &self.applied else {
            return false;
        };
        a.header.continue_trace(trace);
        a.header.stamp_ns = trace.stamp_ns;
        a.header
            .stamp(Stage::MotorCommand, TraceEvent::Written, written_ns);
        a.v_mps = self.v_mps;
        a.w_radps = self.w_radps;
        a.deadman = u8::from(self.stopped_now);
        true
    }

    /// Whether this write completes a chain ([`Self::fill_applied`]).
    pub fn completes_a_chain(&self) -> bool {
        self.applied.is_some()
    }
}

/// One SIP as an `odometry` sample ([`BaseControl::on_sip`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sip {
    rx_ns: u64,
    pub state: OdometryState,
}

impl Sip {
    /// Writes the `odometry` sample into a (zeroed) sample.
    pub fn fill(&self, s: &mut Odometry) {
        s.header.stamp_ns = self.rx_ns;
        s.header
            .stamp(Stage::MotorCommand, TraceEvent::Acquired, self.rx_ns);
        s.pose_odom = self.state.pose_odom;
        s.v_mps = self.state.v_mps;
        s.w_radps = self.state.w_radps;
        s.battery_v = self.state.battery_v;
        s.flags = self.state.flags;
    }
}

/// A status packet beyond what the base can do (see [`Config`]'s `max_wheel_mps`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Implausible {
    /// What is beyond the limit: `left wheel speed`, `right wheel speed`, `turn rate` (from
    /// the wheel speeds), `pose step`, `heading step`.
    pub what: &'static str,
    /// Its value (m/s, m, rad) and the limit.
    pub value: f64,
    pub limit: f64,
}

impl std::fmt::Display for Implausible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {:.3} beyond the base's {:.3}",
            self.what, self.value, self.limit
        )
    }
}

/// The step of motor-command: commands to velocities under the deadman, status packets to
/// odometry.
#[derive(Debug, Clone)]
pub struct BaseControl {
    wheelbase_m: f64,
    deadman: Deadman,
    tracker: OdometryTracker,
    /// The `odom` frame at the last SIP: what the next connection continues.
    last: Option<Continuity>,
    /// The trace of the command in force (with this stage's `received` stamp), for the
    /// `motor/applied` sample of its deadman stop.
    obeyed: Option<Header>,
    /// The trace of a command obeyed since the last [`Self::drive`].
    fresh: Option<Header>,
    cycle_ns: u64,
    /// When [`Self::drive`] last said to write, on this connection.
    last_send_ns: Option<u64>,
    max_wheel_mps: f64,
    max_turn_radps: f64,
    sip_period_ns: u64,
    /// When the last plausible SIP of this connection was read.
    last_sip_ns: Option<u64>,
}

impl BaseControl {
    /// `continue_from`: the saved [`Continuity`] of the last SIP of an earlier process, if any.
    pub fn new(cfg: &Config, continue_from: Option<Continuity>) -> Self {
        BaseControl {
            wheelbase_m: cfg.wheelbase_m,
            deadman: Deadman::new(
                cfg.max_v_mps,
                cfg.max_w_radps,
                cfg.max_command_validity_ms * 1_000_000,
            ),
            tracker: OdometryTracker::new(cfg.wheelbase_m, continue_from),
            last: continue_from,
            obeyed: None,
            fresh: None,
            cycle_ns: cfg.cycle_ms * 1_000_000,
            last_send_ns: None,
            max_wheel_mps: cfg.max_wheel_mps,
            max_turn_radps: cfg.max_turn_radps,
            sip_period_ns: cfg.sip_period_ms * 1_000_000,
            last_sip_ns: None,
        }
    }

    /// A new connection to the base: it starts stopped (no command in force), and its first
    /// SIP continues the `odom` frame of the last one.
    pub fn connected(&mut self) {
        self.tracker = OdometryTracker::new(self.wheelbase_m, self.last);
        self.deadman.clear();
        self.obeyed = None;
        self.fresh = None;
        self.last_send_ns = None;
        self.last_sip_ns = None;
    }

    /// A `motor/command` (validated by the subscriber) received at `received_ns`: the newest
    /// replaces the one in force, unless it already expired.
    pub fn on_command(&mut self, received_ns: u64, c: &MotorCommand) -> Accepted {
        let accepted = self
            .deadman
            .command(c.v_mps, c.w_radps, c.valid_until_ns, received_ns);
        if accepted != Accepted::Expired {
            let mut h = c.header;
            h.stamp(Stage::MotorCommand, TraceEvent::Received, received_ns);
            self.fresh = Some(h);
            self.obeyed = Some(h);
        }
        accepted
    }

    /// The velocity at `now_ns`, and whether to write it now ([`Drive::send`]; the caller
    /// does, or the link is down and a new connection starts over).
    pub fn drive(&mut self, now_ns: u64) -> Drive {
        let out = self.deadman.output(now_ns);
        let fresh = self.fresh.take();
        let applied = if out.stopped_now {
            self.obeyed.take()
        } else {
            fresh
        };
        let cycle_due = self
            .last_send_ns
            .is_none_or(|t| now_ns.saturating_sub(t) >= self.cycle_ns);
        let send = fresh.is_some() || out.stopped_now || cycle_due;
        if send {
            self.last_send_ns = Some(now_ns);
        }
        Drive {
            v_mps: out.v_mps,
            w_radps: out.w_radps,
            fresh: fresh.is_some(),
            stopped_now: out.stopped_now,
            send,
            applied,
        }
    }

    /// Nanoseconds until the command in force expires, so the caller wakes exactly then.
    pub fn expires_in_ns(&self, now_ns: u64) -> Option<u64> {
        self.deadman.expires_in_ns(now_ns)
    }

    /// One standard SIP, completed by the read at `rx_ns`: the `odometry` sample, unless it
    /// is implausible (then nothing changes).
    pub fn on_sip(&mut self, rx_ns: u64, sip: &StandardSip) -> Result<Sip, Implausible> {
        self.check(rx_ns, sip)?;
        let state = self.tracker.update(sip);
        self.last = self.tracker.continuity();
        self.last_sip_ns = Some(rx_ns);
        Ok(Sip { rx_ns, state })
    }

    fn check(&self, rx_ns: u64, sip: &StandardSip) -> Result<(), Implausible> {
        let beyond = |what, value: f64, limit: f64| {
            if value > limit {
                Err(Implausible { what, value, limit })
            } else {
                Ok(())
            }
        };
        let mps = |v: i16| f64::from(v).abs() / 1000.0;
        beyond(
            "left wheel speed",
            mps(sip.left_vel_mm_s),
            self.max_wheel_mps,
        )?;
        beyond(
            "right wheel speed",
            mps(sip.right_vel_mm_s),
            self.max_wheel_mps,
        )?;
        let turn_radps = f64::from(i32::from(sip.right_vel_mm_s) - i32::from(sip.left_vel_mm_s))
            .abs()
            / 1000.0
            / self.wheelbase_m;
        beyond("turn rate", turn_radps, self.max_turn_radps)?;
        if let (Some((distance, turn)), Some(last_ns)) = (self.tracker.step(sip), self.last_sip_ns)
        {
            let dt = rx_ns.saturating_sub(last_ns).max(self.sip_period_ns) as f64 * 1e-9;
            // The counters' resolution: 1 mm each, 1/4096 turn.
            beyond("pose step", distance, self.max_wheel_mps * dt + 0.002)?;
            beyond("heading step", turn, self.max_turn_radps * dt + 0.002)?;
        }
        Ok(())
    }

    /// The `odom` frame at the last SIP, to save.
    pub fn continuity(&self) -> Option<Continuity> {
        self.last
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use ipc_types::Topic;

    fn command(v: f64, valid_until_ns: u64) -> Box<MotorCommand> {
        let mut c = MotorCommand::boxed_zeroed();
        c.v_mps = v;
        c.valid_until_ns = valid_until_ns;
        c.header.stamp_ns = 7;
        c.header.stamp(Stage::Navigator, TraceEvent::Published, 8);
        c
    }

    /// A new command is sent at once and completes its chain; resends complete none; its
    /// expiry is the deadman stop, which completes the expired command's chain.
    #[test]
    fn commands_drive_until_they_expire() {
        let mut b = BaseControl::new(&Config::default(), None);
        b.connected();
        assert_eq!(b.on_command(100, &command(0.3, 1000)), Accepted::Yes);
        let d = b.drive(110);
        assert!(d.fresh && !d.stopped_now && d.v_mps == 0.3);
        let mut a = AppliedCommand::boxed_zeroed();
        assert!(d.fill_applied(&mut a, 120));
        assert_eq!(a.header.stamps().len(), 3);
        assert_eq!(
            a.header.find(Stage::MotorCommand, TraceEvent::Received),
            Some(100)
        );
        let resend = b.drive(500);
        assert!(!resend.fresh && !resend.completes_a_chain() && resend.v_mps == 0.3);
        let stop = b.drive(1000);
        assert!(stop.stopped_now && stop.v_mps == 0.0);
        let mut a = AppliedCommand::boxed_zeroed();
        assert!(stop.fill_applied(&mut a, 1001));
        assert_eq!(a.deadman, 1);
        assert_eq!(a.header.stamp_ns, 7);
        // an expired command never moves the base
        assert_eq!(b.on_command(2000, &command(0.3, 2000)), Accepted::Expired);
        assert_eq!(b.drive(2001).v_mps, 0.0);
        // a new connection starts stopped
        b.on_command(3000, &command(0.3, 9000));
        b.connected();
        assert_eq!(b.drive(3001).v_mps, 0.0);
    }

    fn sip(x_mm: i64, theta: i64, wheel_mm_s: i16) -> StandardSip {
        StandardSip {
            x_mm: protocols::p2os::wrap_position_mm(x_mm),
            theta: protocols::p2os::wrap_theta(theta),
            left_vel_mm_s: wheel_mm_s,
            right_vel_mm_s: wheel_mm_s,
            ..StandardSip::default()
        }
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn status_packets_beyond_the_base_are_dropped_and_leave_the_odometry_as_it_was() {
        let mut b = BaseControl::new(&Config::default(), None);
        b.connected();
        b.on_sip(0, &sip(0, 0, 200)).unwrap();
        b.on_sip(100 * MS, &sip(20, 0, 200)).unwrap();
        let what = |r: Result<Sip, Implausible>| r.unwrap_err().what;
        // wheel speeds, as a confused base reports them
        assert_eq!(
            what(b.on_sip(200 * MS, &sip(40, 0, 32_767))),
            "left wheel speed"
        );
        // a pose step: 2 m in 100 ms
        assert_eq!(what(b.on_sip(200 * MS, &sip(2020, 0, 200))), "pose step");
        // wheels each within their limit, turning the base faster than it can
        let spin = StandardSip {
            left_vel_mm_s: -1500,
            right_vel_mm_s: 1500,
            ..sip(40, 0, 0)
        };
        assert_eq!(what(b.on_sip(200 * MS, &spin)), "turn rate");
        // a heading step: a quarter turn in 100 ms
        assert_eq!(
            what(b.on_sip(200 * MS, &sip(40, 1024, 200))),
            "heading step"
        );
        // the next good packet continues from the last good one
        let ok = b.on_sip(200 * MS, &sip(40, 0, 200)).unwrap();
        assert!((ok.state.pose_odom.x_m - 0.040).abs() < 1e-9);
        // two packets read together were sent a SIP period apart: 20 mm in no host time is fine
        b.on_sip(200 * MS, &sip(60, 0, 200)).unwrap();
        // after a gap of 2 s, 1 m is possible
        b.on_sip(2200 * MS, &sip(1060, 0, 200)).unwrap();
        // a new connection's first packet is not compared with the last connection's
        b.connected();
        b.on_sip(2300 * MS, &sip(9000, 0, 0)).unwrap();
    }

    #[test]
    fn wire_velocities_round_to_mm_and_degrees() {
        assert_eq!(
            velocity_commands(0.2504, -0.5),
            [Command::Vel(250), Command::RotVel(-29)]
        );
        assert_eq!(
            velocity_commands(100.0, 1e9),
            [Command::Vel(i16::MAX), Command::RotVel(i16::MAX)]
        );
    }
}
