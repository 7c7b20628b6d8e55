//! Navigator configuration: a serde struct (step one) and its static validation (step two).

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Everything the navigator can be tuned with. Lengths in metres, angles in radians, times in
/// seconds. Every field has a default (see [`NavConfig::default`]), so a config file only names
/// what it changes; unknown fields are rejected.
///
/// "Gap" always means the distance from the robot's *surface* (a circle of
/// [`robot_radius_m`](Self::robot_radius_m) around the base centre) to an obstacle point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavConfig {
    // --- robot and its limits ---------------------------------------------------------------
    /// Radius of the circular robot footprint (0.30 m: the robot is 0.6 m wide).
    pub robot_radius_m: f64,
    /// Hard limit on the forward speed (1 m/s). The navigator never drives backwards.
    pub v_max_mps: f64,
    /// Speed in free space toward a far target (0.35 m/s; with the slow-downs near obstacles,
    /// at the door and at the goal, a run through the paper's room averages about the paper's
    /// 0.25 m/s).
    pub v_cruise_mps: f64,
    /// Hard limit on the turn rate (1.0 rad/s).
    pub w_max_radps: f64,
    /// Forward acceleration limit (0.5 m/s^2).
    pub accel_mps2: f64,
    /// Braking deceleration limit (1.0 m/s^2); also used to size the stopping distance.
    pub decel_mps2: f64,
    /// Angular acceleration limit (2.0 rad/s^2).
    pub alpha_radps2: f64,
    /// Nominal cycle (0.1 s): the time step used on the first call and after a clock jump, and
    /// the actuation latency accounted for in the stopping distance.
    pub period_s: f64,
    /// A gap between calls longer than this (0.5 s) is a discontinuity: the rate limiters
    /// restart from the measured velocities instead of the previous command.
    pub max_dt_s: f64,

    // --- potential field ---------------------------------------------------------------------
    /// Gain of the attractive force (1.0). Its magnitude is `k_att * min(1, dist / att_saturation_m)`.
    pub k_att: f64,
    /// Distance below which the attraction decreases linearly to zero (0.6 m), which slows the
    /// robot down when it arrives.
    pub att_saturation_m: f64,
    /// Gain `k` of the repulsion `k (1/d - 1/d0) / d^2` per angular bin (0.004).
    pub k_rep: f64,
    /// Influence gap `d0` of the repulsion (0.45 m from the robot's surface).
    pub d0_m: f64,
    /// Weight of the repulsion of a point straight behind, relative to one straight ahead; a
    /// point at angle `a` from the heading gets `rear + (1 - rear) (1 + cos a) / 2` (0.0: abeam
    /// points count half, points behind not at all). The robot only drives forward, so what is
    /// behind cannot be hit and would only brake it; in narrow aisles the isotropic field (1.0,
    /// the paper's formula as is) makes the robot oscillate between the two sides.
    pub rep_rear_weight: f64,
    /// Gaps below this are clamped (0.02 m) so the repulsion stays finite.
    pub d_min_m: f64,
    /// Turn rate per radian of heading error (1.5 1/s), before the `w_max_radps` clamp.
    pub k_w: f64,
    /// Above this heading error (1.0 rad) the robot turns in place.
    pub turn_in_place_rad: f64,
    /// In potential-field mode the speed is scaled by `min_gap / slow_gap_m` when the nearest
    /// obstacle is closer than this (0.3 m), but never below `min_slow_factor`.
    pub slow_gap_m: f64,
    /// Lower bound of the proximity speed factor (0.4).
    pub min_slow_factor: f64,
    /// Lateral margin (0.02 m) added to the robot radius for the swept corridor ahead that
    /// bounds the speed by the stopping distance.
    pub front_margin_m: f64,
    /// Gap ahead (0.05 m) at which the robot must be standing still.
    pub stop_gap_m: f64,
    /// Head-on deadlock breaker (0.6): when the repulsion points within `detour_cone_rad` of
    /// straight against the attraction (an obstacle right on the line to the target), a sideways
    /// force of this times the opposing repulsion is added, on a side kept while it lasts.
    /// 0 gives the plain field (the stuck detector and wall following then handle it, slower).
    pub detour_gain: f64,
    /// Half-angle of that cone (0.35 rad, 20 degrees).
    pub detour_cone_rad: f64,

    // --- door passing ------------------------------------------------------------------------
    /// Distance of the approach point before the door centre, on its normal (0.8 m).
    pub approach_distance_m: f64,
    /// The approach point counts as reached within this distance (0.2 m).
    pub approach_tolerance_m: f64,
    /// Before reaching the approach point, the robot is "aligned" and may start passing when it
    /// is on the door axis within this lateral offset (0.1 m)...
    pub align_lateral_m: f64,
    /// ...and its heading is within this angle of the door normal (0.5 rad).
    pub align_heading_rad: f64,
    /// Look-ahead of the pure-pursuit carrot on the door axis while passing (0.35 m).
    pub pass_lookahead_m: f64,
    /// Cruise speed while passing the door (0.25 m/s).
    pub pass_speed_mps: f64,
    /// Influence gap of the repulsion while passing (0.12 m): only points that nearly touch the
    /// robot push, and only sideways (across the door axis), so the jambs centre the robot but
    /// never stop it.
    pub pass_d0_m: f64,
    /// Largest sideways push while passing, relative to the unit attraction (0.5).
    pub pass_max_push: f64,
    /// Passing is abandoned (back to the approach point) if, still before the door plane, the
    /// robot gets this far from the axis (0.3 m).
    pub pass_abort_lateral_m: f64,
    /// The goal counts as reached within this distance (0.15 m); the navigator then stops and
    /// stays in `Reached` until [`crate::Navigator::reset`]. The goal itself comes with the
    /// door target (door-relocation's `goal_distance_m`), and a goal less than this beyond the
    /// door line is refused as an invalid target.
    pub goal_tolerance_m: f64,

    // --- stuck detector ----------------------------------------------------------------------
    /// Stuck when the best distance to the current target has not improved by
    /// `stuck_progress_m` for this long (5 s).
    pub stuck_window_s: f64,
    /// Progress that counts as progress (0.15 m).
    pub stuck_progress_m: f64,
    /// Also stuck when the resultant force stays below this magnitude (0.08)...
    pub stuck_force_min: f64,
    /// ...for this long (2 s).
    pub stuck_force_s: f64,
    /// Also stuck after turning this much (3 rad, about half a revolution, counted in absolute
    /// value) without progress: the field's dithering next to an obstacle, where it points
    /// back, the robot turns round, the obstacle drops out of the forward-weighted field, the
    /// robot turns back... Turning in place is where odometry drifts most (a 2% wheelbase error
    /// is 7 degrees per revolution), so the door estimate pays for every useless turn.
    pub stuck_turn_rad: f64,

    // --- wall following ----------------------------------------------------------------------
    /// Gap kept to the followed obstacle (0.3 m).
    pub wall_gap_m: f64,
    /// Steering toward the wall per metre of gap error (3.0 rad/m), clamped to +-1 rad.
    pub wall_gain_radpm: f64,
    /// Cruise speed while following (0.25 m/s).
    pub wall_speed_mps: f64,
    /// Obstacles with a gap beyond this (0.9 m) are not followed (the wall is "lost").
    pub wall_range_m: f64,
    /// Minimum time in wall following before it may be left (1.0 s).
    pub wall_min_s: f64,
    /// Leave when driving straight at the target through the free way the laser shows would
    /// bring the robot this much closer (0.2 m) than it has been since following started
    /// (DistBug)...
    pub leave_margin_m: f64,
    /// ...and that free way is at least this long (1.0 m, or the distance to the target if
    /// shorter).
    pub free_check_m: f64,
    /// Give up following after the wall has been lost this long (4 s).
    pub wall_lost_s: f64,
    /// Give up following after this long (90 s); the next follow takes the other side.
    pub wall_timeout_s: f64,
}

impl Default for NavConfig {
    fn default() -> Self {
        NavConfig {
            robot_radius_m: 0.30,
            v_max_mps: 1.0,
            v_cruise_mps: 0.35,
            w_max_radps: 1.0,
            accel_mps2: 0.5,
            decel_mps2: 1.0,
            alpha_radps2: 2.0,
            period_s: 0.1,
            max_dt_s: 0.5,

            k_att: 1.0,
            att_saturation_m: 0.6,
            k_rep: 0.004,
            d0_m: 0.45,
            rep_rear_weight: 0.0,
            d_min_m: 0.02,
            k_w: 1.5,
            turn_in_place_rad: 1.0,
            slow_gap_m: 0.3,
            min_slow_factor: 0.4,
            front_margin_m: 0.02,
            stop_gap_m: 0.05,
            detour_gain: 0.6,
            detour_cone_rad: 0.35,

            approach_distance_m: 0.8,
            approach_tolerance_m: 0.2,
            align_lateral_m: 0.1,
            align_heading_rad: 0.5,
            pass_lookahead_m: 0.35,
            pass_speed_mps: 0.25,
            pass_d0_m: 0.12,
            pass_max_push: 0.5,
            pass_abort_lateral_m: 0.3,
            goal_tolerance_m: 0.15,

            stuck_window_s: 5.0,
            stuck_progress_m: 0.15,
            stuck_force_min: 0.08,
            stuck_force_s: 2.0,
            stuck_turn_rad: 3.0,

            wall_gap_m: 0.3,
            wall_gain_radpm: 3.0,
            wall_speed_mps: 0.25,
            wall_range_m: 0.9,
            wall_min_s: 1.0,
            leave_margin_m: 0.2,
            free_check_m: 1.0,
            wall_lost_s: 4.0,
            wall_timeout_s: 90.0,
        }
    }
}

/// Why a [`NavConfig`] was rejected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    #[error("navigation config: `{field}` is {value}, it must be finite and > 0")]
    NotPositive { field: &'static str, value: f64 },
    #[error("navigation config: `{field}` is {value}, it must be finite and >= 0")]
    Negative { field: &'static str, value: f64 },
    #[error("navigation config: {what}")]
    Inconsistent { what: &'static str },
}

impl NavConfig {
    /// Checks the values (no I/O) and returns the config unchanged if it can be used.
    pub fn validate(self) -> Result<NavConfig, ConfigError> {
        let positive = [
            ("robot_radius_m", self.robot_radius_m),
            ("v_max_mps", self.v_max_mps),
            ("v_cruise_mps", self.v_cruise_mps),
            ("w_max_radps", self.w_max_radps),
            ("accel_mps2", self.accel_mps2),
            ("decel_mps2", self.decel_mps2),
            ("alpha_radps2", self.alpha_radps2),
            ("period_s", self.period_s),
            ("max_dt_s", self.max_dt_s),
            ("k_att", self.k_att),
            ("att_saturation_m", self.att_saturation_m),
            ("d0_m", self.d0_m),
            ("d_min_m", self.d_min_m),
            ("k_w", self.k_w),
            ("turn_in_place_rad", self.turn_in_place_rad),
            ("slow_gap_m", self.slow_gap_m),
            ("min_slow_factor", self.min_slow_factor),
            ("approach_distance_m", self.approach_distance_m),
            ("approach_tolerance_m", self.approach_tolerance_m),
            ("align_lateral_m", self.align_lateral_m),
            ("align_heading_rad", self.align_heading_rad),
            ("pass_lookahead_m", self.pass_lookahead_m),
            ("pass_speed_mps", self.pass_speed_mps),
            ("pass_d0_m", self.pass_d0_m),
            ("pass_abort_lateral_m", self.pass_abort_lateral_m),
            ("goal_tolerance_m", self.goal_tolerance_m),
            ("stuck_window_s", self.stuck_window_s),
            ("stuck_progress_m", self.stuck_progress_m),
            ("stuck_force_s", self.stuck_force_s),
            ("stuck_turn_rad", self.stuck_turn_rad),
            ("wall_gap_m", self.wall_gap_m),
            ("wall_gain_radpm", self.wall_gain_radpm),
            ("wall_speed_mps", self.wall_speed_mps),
            ("wall_range_m", self.wall_range_m),
            ("free_check_m", self.free_check_m),
            ("wall_lost_s", self.wall_lost_s),
            ("wall_timeout_s", self.wall_timeout_s),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::NotPositive { field, value });
            }
        }
        let non_negative = [
            ("k_rep", self.k_rep),
            ("rep_rear_weight", self.rep_rear_weight),
            ("front_margin_m", self.front_margin_m),
            ("stop_gap_m", self.stop_gap_m),
            ("pass_max_push", self.pass_max_push),
            ("detour_gain", self.detour_gain),
            ("stuck_force_min", self.stuck_force_min),
            ("wall_min_s", self.wall_min_s),
            ("leave_margin_m", self.leave_margin_m),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ConfigError::Negative { field, value });
            }
        }
        let inconsistent = |what| Err(ConfigError::Inconsistent { what });
        if self.v_cruise_mps > self.v_max_mps
            || self.pass_speed_mps > self.v_max_mps
            || self.wall_speed_mps > self.v_max_mps
        {
            return inconsistent("cruise, pass and wall speeds must not exceed v_max_mps");
        }
        if self.rep_rear_weight > 1.0 {
            return inconsistent("rep_rear_weight must be <= 1");
        }
        if self.min_slow_factor > 1.0 {
            return inconsistent("min_slow_factor must be <= 1");
        }
        if self.d_min_m >= self.d0_m || self.d_min_m >= self.pass_d0_m {
            return inconsistent("d_min_m must be smaller than d0_m and pass_d0_m");
        }
        if !(self.detour_cone_rad.is_finite()
            && self.detour_cone_rad > 0.0
            && self.detour_cone_rad < std::f64::consts::FRAC_PI_2)
        {
            return inconsistent("detour_cone_rad must be in (0, pi/2)");
        }
        if self.turn_in_place_rad > std::f64::consts::PI {
            return inconsistent("turn_in_place_rad must be <= pi");
        }
        if self.approach_tolerance_m >= self.approach_distance_m {
            return inconsistent("approach_tolerance_m must be smaller than approach_distance_m");
        }
        if self.max_dt_s < self.period_s {
            return inconsistent("max_dt_s must be >= period_s");
        }
        if self.wall_gap_m >= self.wall_range_m {
            return inconsistent("wall_gap_m must be smaller than wall_range_m");
        }
        if self.align_lateral_m >= self.pass_abort_lateral_m {
            return inconsistent("align_lateral_m must be smaller than pass_abort_lateral_m");
        }
        Ok(self)
    }
}

#[cfg(test)]
// Exact comparisons are intended: defaults and sentinels are copied, not computed.
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;
    use serde::de::IntoDeserializer;
    use serde::de::value::{Error as ValueError, MapDeserializer};

    fn from_pairs(pairs: &[(&'static str, f64)]) -> Result<NavConfig, ValueError> {
        let map = MapDeserializer::new(pairs.iter().map(|&(k, v)| (k, v.into_deserializer())));
        NavConfig::deserialize(map)
    }

    #[test]
    fn defaults_are_valid() {
        assert!(NavConfig::default().validate().is_ok());
    }

    #[test]
    fn partial_config_keeps_defaults_and_unknown_fields_are_rejected() {
        let cfg = from_pairs(&[("v_cruise_mps", 0.2)]).unwrap();
        assert_eq!(cfg.v_cruise_mps, 0.2);
        assert_eq!(cfg.d0_m, NavConfig::default().d0_m);
        let err = from_pairs(&[("v_cruise", 0.2)]).unwrap_err();
        assert!(err.to_string().contains("unknown field"), "{err}");
    }

    #[test]
    fn bad_values_are_named() {
        let cfg = NavConfig {
            d0_m: f64::NAN,
            ..NavConfig::default()
        };
        assert_eq!(
            cfg.validate().unwrap_err().to_string(),
            "navigation config: `d0_m` is NaN, it must be finite and > 0"
        );
        let cfg = NavConfig {
            k_rep: -1.0,
            ..NavConfig::default()
        };
        assert!(matches!(
            cfg.validate(),
            Err(ConfigError::Negative { field: "k_rep", .. })
        ));
        let cfg = NavConfig {
            v_cruise_mps: 2.0,
            ..NavConfig::default()
        };
        assert!(matches!(
            cfg.validate(),
            Err(ConfigError::Inconsistent { .. })
        ));
    }
}
