//! From the base's status packets to an `odom`-frame pose and twist: pure, step-shaped.
//!
//! The SIP carries 15-bit position counters (mm) and a 12-bit heading counter (4096 units per
//! revolution), all wrapping. Each SIP's change from the previous one is the shortest signed
//! difference ([`position_delta_mm`], [`theta_delta`]), accumulated into unbounded integers, so
//! the pose never jumps when a counter wraps (valid while the robot moves less than 16 m and
//! turns less than half a turn between two SIPs, i.e. at 100 ms, always).
//!
//! The first SIP of the first connection defines the pose as the base reports it (its counters
//! read as signed). After a reconnect the base may have rebooted and restarted its counters, so
//! the new connection's first SIP is anchored on the last pose published: the `odom` frame stays
//! continuous for the consumers (motion during the gap is unknown and taken as none; the base
//! stops on its watchdog while nobody talks to it).

use geometry::wrap_angle;
use ipc_types::base_flags;
use ipc_types::topics::Pose;
use protocols::p2os::{
    POSITION_MODULUS, StandardSip, THETA_UNITS_PER_REV, position_delta_mm, theta_delta,
};
use runtime::poses::{pose, pose2};
use std::f64::consts::TAU;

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
    /// `(pose published before the reconnect, base pose at the new connection's first SIP)`.
    anchor: Option<(Pose, Pose)>,
}

impl OdometryTracker {
    /// `continue_from`: the last pose published by a previous connection, if any.
    pub fn new(wheelbase_m: f64, continue_from: Option<Pose>) -> OdometryTracker {
        OdometryTracker {
            wheelbase_m,
            last_raw: None,
            counters: Counters {
                x_mm: 0,
                y_mm: 0,
                theta: 0,
            },
            anchor: continue_from.map(|p| (p, Pose::default())),
        }
    }

    pub fn update(&mut self, sip: &StandardSip) -> OdometryState {
        let raw = (sip.x_mm, sip.y_mm, sip.theta);
        match self.last_raw {
            None => {
                self.counters = Counters {
                    x_mm: signed_position(sip.x_mm),
                    y_mm: signed_position(sip.y_mm),
                    theta: i64::from(sip.theta % THETA_UNITS_PER_REV),
                };
                if let Some((_, base_at_anchor)) = &mut self.anchor {
                    *base_at_anchor = self.counters.pose();
                }
            }
            Some((x, y, th)) => {
                self.counters.x_mm += i64::from(position_delta_mm(x, sip.x_mm));
                self.counters.y_mm += i64::from(position_delta_mm(y, sip.y_mm));
                self.counters.theta += i64::from(theta_delta(th, sip.theta));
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
    let c = i64::from(counter % POSITION_MODULUS);
    if c >= i64::from(POSITION_MODULUS / 2) {
        c - i64::from(POSITION_MODULUS)
    } else {
        c
    }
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

    #[test]
    fn a_reconnect_continues_from_the_last_pose() {
        let before = Pose::new(1.0, 2.0, PI / 2.0);
        // The rebooted base restarts at (0, 0, 0) and drives 100 mm along its own x.
        let mut t = OdometryTracker::new(0.33, Some(before));
        let o = t.update(&sip(0, 0, 0, 0, 0));
        assert!((o.pose_odom.x_m - 1.0).abs() < 1e-12 && (o.pose_odom.y_m - 2.0).abs() < 1e-12);
        let o = t.update(&sip(100, 0, 0, 0, 0));
        // Heading +90 degrees in odom: the 100 mm go along odom +y.
        assert!(
            (o.pose_odom.x_m - 1.0).abs() < 1e-9 && (o.pose_odom.y_m - 2.1).abs() < 1e-9,
            "{:?}",
            o.pose_odom
        );
        assert!((o.pose_odom.theta_rad - PI / 2.0).abs() < 1e-9);
    }
}
