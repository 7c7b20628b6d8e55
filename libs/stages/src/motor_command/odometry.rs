//! From the base's status packets to an `odom`-frame pose and twist: pure, step-shaped.
//!
//! The SIP carries 15-bit position counters (mm) and a 12-bit heading counter (4096 units per
//! revolution), all wrapping. Each SIP's change from the previous one is the shortest signed
//! difference ([`position_delta_mm`], [`theta_delta`]), accumulated into unbounded integers, so
//! the pose never jumps when a counter wraps (valid while the robot moves less than 16 m and
//! turns less than half a turn between two SIPs, i.e. at 100 ms, always).
//!
//! The very first SIP (no [`Continuity`]) defines the pose as the base reports it (its counters
//! read as signed). Every later connection, after a reconnect or a restart of the process (the
//! driver saves the [`Continuity`] of each SIP), continues the `odom` frame of the last SIP:
//! - a base that restarted its counters (a reboot; some firmware on every `OPEN`) reads near
//!   its origin at the new connection's first SIP (within [`ORIGIN_MM`] and [`ORIGIN_UNITS`]:
//!   a robot pushed a little before it). When the last SIP did not, that SIP is anchored on the
//!   last pose published, the motion during the gap unknown and taken as none (the base stops
//!   on its watchdog while nobody talks to it);
//! - otherwise the counters ran on and are continued, the motion while nobody listened
//!   counted (by the shortest signed difference, as between two SIPs).
//!
//! Either reading can be wrong. A base that kept its counters and came within the origin's
//! margin during the gap loses that motion, as every reconnect used to. A base that restarted
//! its counters and was pushed beyond the margin, or whose last counters were within it,
//! jumps by the pose its last counters read: within the margin in the second case, in the
//! first up to half the counters' range (16 m each way, half a turn).

use crate::poses::{pose, pose2};
use geometry::wrap_angle;
use ipc_types::base_flags;
use ipc_types::topics::Pose;
use protocols::p2os::{
    POSITION_MODULUS, StandardSip, THETA_UNITS_PER_REV, position_delta_mm, theta_delta,
};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Counters within this of the origin on both positions (mm) ...
pub const ORIGIN_MM: i64 = 100;
/// ... and within this on the heading (1/4096 turn: 0.05 rad) read the origin.
pub const ORIGIN_UNITS: i64 = 33;

/// Where the `odom` frame stood at a SIP: what a new connection continues from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Continuity {
    /// The SIP's raw counters: x, y (mm, 15 bits), heading (1/4096 turn).
    pub raw: [u16; 3],
    /// Those counters unwrapped: x and y mm, heading units.
    pub counters: [i64; 3],
    /// The pose published for it (x, y, theta).
    pub pose_odom: [f64; 3],
}

impl Continuity {
    /// Whether a loaded state can be continued: a pose and counters the robot can reach
    /// (within 1000 km and a million turns, a wrapped heading; any raw value is read modulo
    /// its counter's).
    pub fn is_sane(&self) -> bool {
        let [x, y, theta] = self.counters;
        let [px, py, pth] = self.pose_odom;
        let within = |v: f64, limit: f64| v.is_finite() && v.abs() <= limit;
        within(px, 1e6)
            && within(py, 1e6)
            && within(pth, std::f64::consts::PI)
            && x.unsigned_abs() <= 1_000_000_000
            && y.unsigned_abs() <= 1_000_000_000
            && theta.unsigned_abs() <= 1_000_000 * u64::from(THETA_UNITS_PER_REV)
    }
}

/// One SIP turned into odometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryState {
    pub pose_odom: Pose,
    pub v_mps: f64,
    pub w_radps: f64,
    pub battery_v: f32,
    pub flags: u32,
}

/// Pose and heading of the base's counters, unwrapped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Counters {
    x_mm: i64,
    y_mm: i64,
    theta: i64,
}

impl Counters {
    /// Raw counters read as they stand: positions signed, the heading within a turn.
    fn signed((x, y, theta): (u16, u16, u16)) -> Counters {
        Counters {
            x_mm: signed_position(x),
            y_mm: signed_position(y),
            theta: signed_heading(theta),
        }
    }

    fn pose(&self) -> Pose {
        let units = f64::from(THETA_UNITS_PER_REV);
        Pose::new(
            self.x_mm as f64 / 1000.0,
            self.y_mm as f64 / 1000.0,
            wrap_angle(self.theta as f64 * TAU / units),
        )
    }
}

/// The odometry of one connection.
#[derive(Debug, Clone)]
pub struct OdometryTracker {
    wheelbase_m: f64,
    last_raw: Option<(u16, u16, u16)>,
    counters: Counters,
    /// `(pose in odom, base pose of the counters at the same instant)`: the transform from the
    /// counters' frame to `odom` (none: the same frame).
    anchor: Option<(Pose, Pose)>,
    /// What the first SIP of this connection continues.
    continue_from: Option<Continuity>,
    /// The pose of the last SIP.
    last_pose: Pose,
}

impl OdometryTracker {
    /// `continue_from`: the last SIP's [`Continuity`], from an earlier connection or process.
    pub fn new(wheelbase_m: f64, continue_from: Option<Continuity>) -> OdometryTracker {
        OdometryTracker {
            wheelbase_m,
            last_raw: None,
            counters: Counters {
                x_mm: 0,
                y_mm: 0,
                theta: 0,
            },
            anchor: None,
            continue_from,
            last_pose: Pose::default(),
        }
    }

    /// Adds the change from the raw counters `last` to `raw` (shortest signed differences).
    fn advance(&mut self, last: (u16, u16, u16), raw: (u16, u16, u16)) {
        let ((x, y, th), (nx, ny, nth)) = (last, raw);
        self.counters.x_mm += i64::from(position_delta_mm(x, nx));
        self.counters.y_mm += i64::from(position_delta_mm(y, ny));
        self.counters.theta += i64::from(theta_delta(th, nth));
    }

    /// How far the base's counters moved from the last SIP of this connection to `sip`: the
    /// distance (m) and the heading change (rad), or `None` for its first SIP.
    pub fn step(&self, sip: &StandardSip) -> Option<(f64, f64)> {
        let (x, y, th) = self.last_raw?;
        let dx = f64::from(position_delta_mm(x, sip.x_mm)) / 1000.0;
        let dy = f64::from(position_delta_mm(y, sip.y_mm)) / 1000.0;
        let dth = f64::from(theta_delta(th, sip.theta)) * TAU / f64::from(THETA_UNITS_PER_REV);
        Some((dx.hypot(dy), dth.abs()))
    }

    /// The state of the last SIP ([`Self::update`]), for the next connection.
    pub fn continuity(&self) -> Option<Continuity> {
        let (x, y, th) = self.last_raw?;
        let (c, p) = (&self.counters, &self.last_pose);
        Some(Continuity {
            raw: [x, y, th],
            counters: [c.x_mm, c.y_mm, c.theta],
            pose_odom: [p.x_m, p.y_m, p.theta_rad],
        })
    }

    pub fn update(&mut self, sip: &StandardSip) -> OdometryState {
        let raw = (sip.x_mm, sip.y_mm, sip.theta);
        match (self.last_raw, self.continue_from.take()) {
            (Some(last), _) => self.advance(last, raw),
            (None, None) => self.counters = Counters::signed(raw),
            (None, Some(c)) => {
                let [x, y, th] = c.raw;
                let [x_mm, y_mm, theta] = c.counters;
                let then = Counters { x_mm, y_mm, theta };
                let at = if reads_origin(raw) && !reads_origin((x, y, th)) {
                    // The base restarted its counters: this SIP is where the last pose was.
                    self.counters = Counters::signed(raw);
                    self.counters.pose()
                } else {
                    self.counters = then;
                    self.advance((x, y, th), raw);
                    then.pose()
                };
                let [px, py, pth] = c.pose_odom;
                self.anchor = Some((Pose::new(px, py, pth), at));
            }
        }
        self.last_raw = Some(raw);
        let base_pose = self.counters.pose();
        let pose_odom = match &self.anchor {
            None => base_pose,
            Some((published, base_at_anchor)) => {
                pose(&pose2(published).compose(&pose2(base_at_anchor).relative(&pose2(&base_pose))))
            }
        };
        self.last_pose = pose_odom;
        let (l, r) = (
            f64::from(sip.left_vel_mm_s) / 1000.0,
            f64::from(sip.right_vel_mm_s) / 1000.0,
        );
        let mut flags = 0;
        if sip.motors_enabled() {
            flags |= base_flags::MOTORS_ENABLED;
        }
        if sip.left_stall {
            flags |= base_flags::LEFT_STALL;
        }
        if sip.right_stall {
            flags |= base_flags::RIGHT_STALL;
        }
        if sip.front_bumpers != 0 || sip.rear_bumpers != 0 {
            flags |= base_flags::BUMPER;
        }
        if !sip.moving {
            flags |= base_flags::STOPPED;
        }
        let battery_dv = sip
            .arcos
            .map_or(u16::from(sip.battery_dv), |a| a.battery_dv);
        OdometryState {
            pose_odom,
            v_mps: (l + r) / 2.0,
            w_radps: (r - l) / self.wheelbase_m,
            battery_v: f32::from(battery_dv) / 10.0,
            flags,
        }
    }
}

/// A 15-bit counter read as a signed position: the base starts near 0, and small negative
/// positions are just below the modulus.
fn signed_position(counter: u16) -> i64 {
    signed(counter, POSITION_MODULUS)
}

/// The heading counter read as signed, in [-half a turn, half a turn).
fn signed_heading(counter: u16) -> i64 {
    signed(counter, THETA_UNITS_PER_REV)
}

fn signed(counter: u16, modulus: u16) -> i64 {
    let c = i64::from(counter % modulus);
    if c >= i64::from(modulus / 2) {
        c - i64::from(modulus)
    } else {
        c
    }
}

/// Whether raw counters read near the base's origin (a base that restarted its counters).
fn reads_origin(raw: (u16, u16, u16)) -> bool {
    let (x, y, theta) = raw;
    signed_position(x).abs() <= ORIGIN_MM
        && signed_position(y).abs() <= ORIGIN_MM
        && signed_heading(theta).abs() <= ORIGIN_UNITS
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use protocols::p2os::{wrap_position_mm, wrap_theta};
    use std::f64::consts::PI;

    fn sip(x_mm: i64, y_mm: i64, theta: i64, l: i16, r: i16) -> StandardSip {
        StandardSip {
            moving: l != 0 || r != 0,
            x_mm: wrap_position_mm(x_mm),
            y_mm: wrap_position_mm(y_mm),
            theta: wrap_theta(theta),
            left_vel_mm_s: l,
            right_vel_mm_s: r,
            battery_dv: 128,
            flags: protocols::p2os::FLAG_MOTORS_ENABLED,
            ..StandardSip::default()
        }
    }

    #[test]
    fn no_jump_when_the_counters_wrap() {
        let mut t = OdometryTracker::new(0.33, None);
        // Start 100 mm below the positive wrap of x (16383 is the largest signed value) and
        // drive +x at 40 mm per SIP for 10 SIPs while y goes negative through 0 and the
        // heading passes through 0 (4096 units) backwards.
        let mut last = None;
        for k in 0..10i64 {
            let s = sip(16_283 + 40 * k, 20 - 10 * k, 4 - k, 400, 400);
            let o = t.update(&s);
            if let Some(prev) = last {
                let prev: OdometryState = prev;
                assert!(
                    (o.pose_odom.x_m - prev.pose_odom.x_m - 0.040).abs() < 1e-9,
                    "step {k}"
                );
                assert!(
                    (o.pose_odom.y_m - prev.pose_odom.y_m + 0.010).abs() < 1e-9,
                    "step {k}"
                );
                let dth = wrap_angle(o.pose_odom.theta_rad - prev.pose_odom.theta_rad);
                assert!((dth + TAU / 4096.0).abs() < 1e-9, "step {k}");
            }
            last = Some(o);
        }
        let o = last.unwrap();
        // 16283 + 360 = 16643 mm: past the 15-bit signed range, unwrapped.
        assert!((o.pose_odom.x_m - 16.643).abs() < 1e-9);
        assert!((o.pose_odom.y_m + 0.070).abs() < 1e-9);
        assert!((o.pose_odom.theta_rad + 5.0 * TAU / 4096.0).abs() < 1e-9);
        assert!((o.v_mps - 0.4).abs() < 1e-12 && o.w_radps == 0.0);
        assert_eq!(o.flags, base_flags::MOTORS_ENABLED);
        assert!((o.battery_v - 12.8).abs() < 1e-6);
    }

    #[test]
    fn twist_and_flags_from_the_wheels() {
        let mut t = OdometryTracker::new(0.33, None);
        let mut s = sip(0, 0, 0, -100, 230);
        s.left_stall = true;
        s.front_bumpers = 2;
        let o = t.update(&s);
        assert!((o.v_mps - 0.065).abs() < 1e-12);
        assert!((o.w_radps - 0.330 / 0.33).abs() < 1e-12);
        assert_eq!(
            o.flags,
            base_flags::MOTORS_ENABLED | base_flags::LEFT_STALL | base_flags::BUMPER
        );
        let o = t.update(&sip(0, 0, 0, 0, 0));
        assert_eq!(o.flags, base_flags::MOTORS_ENABLED | base_flags::STOPPED);
        // Negative counters at the start read as small negative positions.
        let mut t = OdometryTracker::new(0.33, None);
        let o = t.update(&sip(-5, -7, -1, 0, 0));
        assert!((o.pose_odom.x_m + 0.005).abs() < 1e-12 && (o.pose_odom.y_m + 0.007).abs() < 1e-12);
        assert!(o.pose_odom.theta_rad < 0.0);
    }

    /// The continuity of a previous connection whose last SIP read `raw` (its counters as
    /// read) and was published at `pose_odom`.
    fn left_at(raw: (i64, i64, i64), pose_odom: Pose) -> Continuity {
        let mut t = OdometryTracker::new(0.33, None);
        let o = t.update(&sip(raw.0, raw.1, raw.2, 0, 0));
        let c = t.continuity().unwrap();
        assert_eq!(
            c.pose_odom,
            [o.pose_odom.x_m, o.pose_odom.y_m, o.pose_odom.theta_rad]
        );
        Continuity {
            pose_odom: [pose_odom.x_m, pose_odom.y_m, pose_odom.theta_rad],
            ..c
        }
    }

    fn assert_pose(o: &OdometryState, x: f64, y: f64, theta: f64) {
        let p = o.pose_odom;
        assert!(
            (p.x_m - x).abs() < 1e-9
                && (p.y_m - y).abs() < 1e-9
                && wrap_angle(p.theta_rad - theta).abs() < 1e-9,
            "{p:?} vs ({x}, {y}, {theta})"
        );
    }

    #[test]
    fn a_base_that_restarted_its_counters_is_anchored_on_the_last_pose() {
        // The last connection ended with the counters at (3000, -500, 1024) (a quarter turn),
        // published at (1, 2, pi/2) in odom. The rebooted base reads the origin, then drives
        // 100 mm along its own x.
        let before = Pose::new(1.0, 2.0, PI / 2.0);
        let mut t = OdometryTracker::new(0.33, Some(left_at((3000, -500, 1024), before)));
        assert_pose(&t.update(&sip(0, 0, 0, 0, 0)), 1.0, 2.0, PI / 2.0);
        // Heading +90 degrees in odom: the 100 mm go along odom +y.
        assert_pose(&t.update(&sip(100, 0, 0, 0, 0)), 1.0, 2.1, PI / 2.0);
        // Pushed up to 100 mm and 33 units (0.05 rad) before the first SIP: still the origin.
        let mut t = OdometryTracker::new(0.33, Some(left_at((3000, -500, 1024), before)));
        assert_pose(&t.update(&sip(-100, 60, -33, 0, 0)), 1.0, 2.0, PI / 2.0);
    }

    #[test]
    fn a_base_that_kept_its_counters_continues_them_with_the_gap_motion() {
        // Published at (1, 2, pi/2) in odom (an anchor of an earlier restart) while the counters
        // read (3000, -500, 1024): both frames head a quarter turn, so they are parallel. While
        // nobody listened the base coasted 150 mm along the counters' x (odom +x) and turned
        // 1/64 turn: the new connection's first SIP counts it.
        let before = Pose::new(1.0, 2.0, PI / 2.0);
        let mut t = OdometryTracker::new(0.33, Some(left_at((3000, -500, 1024), before)));
        let turn = TAU / 64.0;
        assert_pose(
            &t.update(&sip(3150, -500, 1088, 0, 0)),
            1.15,
            2.0,
            PI / 2.0 + turn,
        );
        assert_pose(&t.update(&sip(3150, -500, 1024, 0, 0)), 1.15, 2.0, PI / 2.0);
        // Counters that wrapped meanwhile are still continued (16383 -> -16384 is 1 mm along
        // the counters' x, odom +y: the frames are a quarter turn apart).
        let mut t = OdometryTracker::new(0.33, Some(left_at((16_383, 0, 0), before)));
        assert_pose(&t.update(&sip(16_384, 0, 0, 0, 0)), 1.0, 2.001, PI / 2.0);
        // A base near its origin that stays there continues too (nothing to tell apart).
        let origin = Pose::new(0.0, 0.0, 0.0);
        let mut t = OdometryTracker::new(0.33, Some(left_at((0, 0, 0), origin)));
        assert_pose(&t.update(&sip(50, 0, 0, 0, 0)), 0.05, 0.0, 0.0);
        // One that came within the margin meanwhile is taken for a restart: the gap's
        // 150 mm are lost, as on every reconnect before the counters were continued.
        let mut t = OdometryTracker::new(0.33, Some(left_at((200, 0, 0), before)));
        assert_pose(&t.update(&sip(50, 0, 0, 0, 0)), 1.0, 2.0, PI / 2.0);
    }

    #[test]
    fn the_continuity_is_saved_and_read_back_exactly() {
        let c = left_at((-123, 4567, 4000), Pose::new(0.1 + 0.2, -1e-17, 3.0));
        let json = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<Continuity>(&json).unwrap(), c);
        assert!(serde_json::from_str::<Continuity>("{\"raw\": [1, 2, 3]}").is_err());
        assert!(c.is_sane());
        for bad in [
            Continuity {
                counters: [i64::MAX, 0, 0],
                ..c
            },
            Continuity {
                counters: [0, i64::MIN, 0],
                ..c
            },
            Continuity {
                pose_odom: [0.0, 1e17, 0.0],
                ..c
            },
            Continuity {
                pose_odom: [f64::NAN, 0.0, 0.0],
                ..c
            },
        ] {
            assert!(!bad.is_sane(), "{bad:?}");
        }
    }
}
