//! Configuration: serde structs (`deny_unknown_fields`) with documented defaults, checked by
//! `validate()` without I/O.

use geometry::chi2::{self, Confidence};
use geometry::{Matrix3, Pose2, wrap_angle};
use serde::{Deserialize, Serialize};

/// A configuration value that cannot be used, with the field and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("{field}: must be finite, got {value}")]
    NotFinite { field: &'static str, value: f64 },
    #[error("{field}: {reason}")]
    OutOfRange {
        field: &'static str,
        reason: &'static str,
    },
}

fn finite(field: &'static str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ConfigError::NotFinite { field, value })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<f64, ConfigError> {
    let v = finite(field, value)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(ConfigError::OutOfRange {
            field,
            reason: "must be >= 0",
        })
    }
}

fn positive(field: &'static str, value: f64) -> Result<f64, ConfigError> {
    let v = finite(field, value)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(ConfigError::OutOfRange {
            field,
            reason: "must be > 0",
        })
    }
}

/// Odometry noise, the "alpha" model of Probabilistic Robotics (Thrun, Burgard, Fox, table 5.6)
/// extended with terms linear in the motion: an increment is decomposed into `rot1` (turn
/// towards the displacement), `trans` and `rot2`, each with an independent zero-mean error of
/// variance
///
/// ```text
/// var(rot1)  = rot_per_rot * rot1^2 + rot_per_trans * trans^2 + rot_walk_per_rad * |rot1| + rot_walk_per_m * |trans| / 2
/// var(trans) = trans_per_trans * trans^2 + trans_per_rot * (rot1^2 + rot2^2) + trans_walk_per_m * |trans|
/// var(rot2)  = rot_per_rot * rot2^2 + rot_per_trans * trans^2 + rot_walk_per_rad * |rot2| + rot_walk_per_m * |trans| / 2
/// ```
///
/// Why the linear terms carry the defaults: the quadratic (alpha) terms are per increment, so
/// the variance they accumulate over a motion depends on how finely it is cut (two half
/// increments give half the variance of one). The pipeline cuts odometry at every sample and
/// again at each scan's reference time (the experiment predicts 0.075 s then 0.025 s of every
/// 0.1 s scan), so alpha terms fitted at 10 Hz were 37 % optimistic. A linear term is a random
/// walk: the same variance per metre or radian however the motion is cut, which is what wheel
/// slip is (its variance grows with the distance each wheel rolls).
///
/// This is the *white* part of the odometry error only. The systematic part (UMBmark `Eb`,
/// `Ed`: a constant per robot, not white) is [`OdometryBias`], carried in the filter's state:
/// a white term fitted to it is right over one interval only, and after a long stretch without
/// a door sighting (turning in place, wall following) the heading error it leaves grows with
/// the rotation while a white variance grows with its square root, so the filter becomes
/// overconfident and gates the true door out (seeds 132 and 181 of paper-room did).
///
/// The defaults are derived from the simulated base (wheelbase `b` = 0.33 m, per-wheel slip
/// `s` = 2e-5 m^2 per metre); refit on the real base.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryNoise {
    /// rad^2 per rad^2 of rotation (alpha1; default 0: the rotation error is in
    /// `rot_walk_per_rad`).
    pub rot_per_rot: f64,
    /// rad^2 per m^2 of translation (alpha2; default 0: in `rot_walk_per_m`).
    pub rot_per_trans: f64,
    /// m^2 per m^2 of translation (alpha3; default 0.03^2: 3 % of the distance, a margin for
    /// floor and tyre effects the simulator does not model).
    pub trans_per_trans: f64,
    /// m^2 per rad^2 of rotation (alpha4; default 0.01^2: 1 cm per radian).
    pub trans_per_rot: f64,
    /// rad^2 per rad of rotation (default 6.1e-5): slip turning in place, `s / b`.
    pub rot_walk_per_rad: f64,
    /// rad^2 per metre of translation (default 3.67e-4): slip driving straight, `2 s / b^2`.
    pub rot_walk_per_m: f64,
    /// m^2 per metre of translation (default 1e-5: slip, `s / 2`).
    pub trans_walk_per_m: f64,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        OdometryNoise {
            rot_per_rot: 0.0,
            rot_per_trans: 0.0,
            trans_per_trans: 0.03 * 0.03,
            trans_per_rot: 0.01 * 0.01,
            rot_walk_per_rad: 6.1e-5,
            rot_walk_per_m: 3.67e-4,
            trans_walk_per_m: 1e-5,
        }
    }
}

/// An increment in the `(rot1, trans, rot2)` parameters of the alpha model. A backward
/// increment has a negative `trans` with `rot1` the turn towards the *opposite* of the
/// displacement, so backing up is not read as a half turn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotTransRot {
    pub rot1: f64,
    pub trans: f64,
    pub rot2: f64,
}

impl RotTransRot {
    /// Below this displacement `rot1` is undefined; it is taken as 0 (all rotation in `rot2`).
    const MIN_TRANS_M: f64 = 1e-6;

    pub fn from_increment(u: &Pose2) -> Self {
        let d = u.x.hypot(u.y);
        if d < Self::MIN_TRANS_M {
            return RotTransRot {
                rot1: 0.0,
                trans: 0.0,
                rot2: u.theta,
            };
        }
        let (rot1, trans) = if u.x >= 0.0 {
            (u.y.atan2(u.x), d)
        } else {
            ((-u.y).atan2(-u.x), -d)
        };
        RotTransRot {
            rot1,
            trans,
            rot2: wrap_angle(u.theta - rot1),
        }
    }

    pub fn to_increment(self) -> Pose2 {
        let (s, c) = self.rot1.sin_cos();
        Pose2::new(self.trans * c, self.trans * s, self.rot1 + self.rot2)
    }
}

impl OdometryNoise {
    pub fn validate(&self) -> Result<(), ConfigError> {
        non_negative("odometry.rot_per_rot", self.rot_per_rot)?;
        non_negative("odometry.rot_per_trans", self.rot_per_trans)?;
        non_negative("odometry.trans_per_trans", self.trans_per_trans)?;
        non_negative("odometry.trans_per_rot", self.trans_per_rot)?;
        non_negative("odometry.rot_walk_per_rad", self.rot_walk_per_rad)?;
        non_negative("odometry.rot_walk_per_m", self.rot_walk_per_m)?;
        non_negative("odometry.trans_walk_per_m", self.trans_walk_per_m)?;
        Ok(())
    }

    /// Variances of `(rot1, trans, rot2)` for the increment `m`.
    pub fn variances(&self, m: &RotTransRot) -> [f64; 3] {
        let (r1, t, r2) = (m.rot1 * m.rot1, m.trans * m.trans, m.rot2 * m.rot2);
        let (a1, at, a2) = (m.rot1.abs(), m.trans.abs(), m.rot2.abs());
        let rot_walk_half = self.rot_walk_per_m * at / 2.0;
        [
            self.rot_per_rot * r1
                + self.rot_per_trans * t
                + self.rot_walk_per_rad * a1
                + rot_walk_half,
            self.trans_per_trans * t + self.trans_per_rot * (r1 + r2) + self.trans_walk_per_m * at,
            self.rot_per_rot * r2
                + self.rot_per_trans * t
                + self.rot_walk_per_rad * a2
                + rot_walk_half,
        ]
    }

    /// `Q`: the covariance of the additive error of the increment `u = (x, y, theta)` (robot k+1
    /// in robot k), the model's diagonal covariance pushed through `u(rot1, trans, rot2)`.
    pub fn covariance(&self, u: &Pose2) -> Matrix3<f64> {
        let m = RotTransRot::from_increment(u);
        let v = self.variances(&m);
        let (s, c) = m.rot1.sin_cos();
        let j = Matrix3::new(-m.trans * s, c, 0.0, m.trans * c, s, 0.0, 1.0, 0.0, 1.0);
        j * Matrix3::from_diagonal(&v.into()) * j.transpose()
    }
}

/// The systematic odometry errors (UMBmark, Borenstein and Feng 1996), constant for a given
/// base and carried in the door EKF's state as considered parameters (see [`crate::DoorEkf`]). With `Eb` the ratio of
/// the true to the nominal wheelbase and `Ed` the ratio of the wheel diameters, an odometry
/// increment of rotation `theta` and signed translation `trans` really turns
///
/// ```text
/// theta_true = theta * (1 + rotation_scale) + trans * rotation_per_m
/// rotation_scale = 1 / Eb - 1 ~ -(Eb - 1),   rotation_per_m = (Ed - 1) / b
/// ```
///
/// (the translation errors they cause are second order). Both start at 0 with these standard
/// deviations; the filter carries them so that the heading error they cause is correlated over
/// time as it is in reality: after a net rotation `R` without a sighting its standard deviation
/// is `rotation_scale_sigma * |R|`, not a random walk's `sqrt(R)`. Zero standard deviations
/// remove them (the filter is then exactly the 3-state filter of DESIGN.md section 5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryBias {
    /// One sigma of the rotation scale error (default 0.02: the simulated base's 2 % `Eb`).
    pub rotation_scale_sigma: f64,
    /// One sigma of the heading drift per metre driven, rad/m (default 0.00606: the simulated
    /// base's 0.2 % `Ed` over its 0.33 m wheelbase).
    pub rotation_per_m_sigma: f64,
}

impl Default for OdometryBias {
    fn default() -> Self {
        OdometryBias {
            rotation_scale_sigma: 0.02,
            rotation_per_m_sigma: 0.00606,
        }
    }
}

impl OdometryBias {
    /// Both standard deviations zero: no bias states (the 3-state filter of DESIGN.md).
    pub const NONE: OdometryBias = OdometryBias {
        rotation_scale_sigma: 0.0,
        rotation_per_m_sigma: 0.0,
    };

    pub fn validate(&self) -> Result<(), ConfigError> {
        non_negative(
            "odometry_bias.rotation_scale_sigma",
            self.rotation_scale_sigma,
        )?;
        non_negative(
            "odometry_bias.rotation_per_m_sigma",
            self.rotation_per_m_sigma,
        )?;
        Ok(())
    }
}

/// Noise of the laser flank points that make a door measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaserNoise {
    /// Range noise, one sigma (default 0.025 m, DESIGN.md section 5).
    pub range_sigma_m: f64,
    /// Angle between beams (default 0.25 deg). A jamb lies anywhere between the flank beam and
    /// the first no-return beam, so each flank's bearing error is taken as uniform over one
    /// step: sigma = step / sqrt(12). (The flanks are biased outwards by half a step each; the
    /// biases cancel in the midpoint and in the normal, and only shorten the width.)
    pub angle_step_rad: f64,
}

impl Default for LaserNoise {
    fn default() -> Self {
        LaserNoise {
            range_sigma_m: 0.025,
            angle_step_rad: 0.25f64.to_radians(),
        }
    }
}

impl LaserNoise {
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("laser.range_sigma_m", self.range_sigma_m)?;
        non_negative("laser.angle_step_rad", self.angle_step_rad)?;
        Ok(())
    }

    pub fn bearing_sigma_rad(&self) -> f64 {
        self.angle_step_rad / 12f64.sqrt()
    }
}

/// When the door is judged open or closed, and when the estimate is lost.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatusConfig {
    /// The door must give a hole when its predicted centre is nearer than this (default 3.0 m:
    /// at 0.25 deg per beam a 0.9 m door is still ~70 beams wide there) ...
    pub check_distance_m: f64,
    /// ... and not nearer than this (default 1.0 m). Closer, the robot is passing the door: the
    /// laser, ahead of the base centre, reaches the door line and the opening stops being a
    /// hole between two flanks, so misses there say nothing about a closed door: they
    /// would stop a robot in the doorway as "door closed".
    pub min_check_distance_m: f64,
    /// ... and only while the door's position is known to this (largest position standard
    /// deviation, default 0.2 m: under a quarter of the narrowest door, so the middle half of
    /// the predicted opening, where the laser looks, lies in the real one).
    pub max_check_sigma_m: f64,
    /// ... and within this bearing of the robot's heading (default 1.2 rad, well inside the
    /// laser's 135 deg half field of view), and the robot is in front of the door.
    pub check_bearing_rad: f64,
    /// Consecutive planar scans without a matching hole, while checkable, before the door is
    /// declared closed (default 3, three seconds at 1 Hz).
    pub misses_for_closed: u32,
    /// The estimate is `Lost` when the largest position standard deviation exceeds this
    /// (default 1.0 m: holes can no longer be told apart from other gaps).
    pub lost_position_sigma_m: f64,
}

impl Default for StatusConfig {
    fn default() -> Self {
        StatusConfig {
            check_distance_m: 3.0,
            min_check_distance_m: 1.0,
            max_check_sigma_m: 0.2,
            check_bearing_rad: 1.2,
            misses_for_closed: 3,
            lost_position_sigma_m: 1.0,
        }
    }
}

impl StatusConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("status.check_distance_m", self.check_distance_m)?;
        if !(self.min_check_distance_m >= 0.0 && self.min_check_distance_m < self.check_distance_m)
        {
            return Err(ConfigError::OutOfRange {
                field: "status.min_check_distance_m",
                reason: "must be at least 0 and below check_distance_m",
            });
        }
        positive("status.check_bearing_rad", self.check_bearing_rad)?;
        positive("status.max_check_sigma_m", self.max_check_sigma_m)?;
        if self.misses_for_closed == 0 {
            return Err(ConfigError::OutOfRange {
                field: "status.misses_for_closed",
                reason: "must be >= 1",
            });
        }
        positive("status.lost_position_sigma_m", self.lost_position_sigma_m)?;
        Ok(())
    }
}

/// Everything the door EKF and tracker need (the door-relocation process's config).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RelocationConfig {
    pub odometry: OdometryNoise,
    pub odometry_bias: OdometryBias,
    pub laser: LaserNoise,
    /// Probability of the chi-square gate, 3 dof: one of 0.90, 0.95, 0.99, 0.999 (default 0.99,
    /// D^2 <= 11.345). At 1 Hz, 0.95 would throw away one true door sighting in twenty; the
    /// wrong holes this gate must reject (another gap, a door seen 30 deg off) lie at D^2 in
    /// the hundreds, so the wider gate costs nothing.
    pub gate_probability: f64,
    /// The goal is this far beyond the door centre along its normal (default 1.0 m). The
    /// navigator drives to this goal (`door/estimate`'s `goal_in_robot`) and refuses one that is
    /// not farther than its `goal_tolerance_m` past the door line.
    pub goal_distance_m: f64,
    pub status: StatusConfig,
}

impl Default for RelocationConfig {
    fn default() -> Self {
        RelocationConfig {
            odometry: OdometryNoise::default(),
            odometry_bias: OdometryBias::default(),
            laser: LaserNoise::default(),
            gate_probability: 0.99,
            goal_distance_m: 1.0,
            status: StatusConfig::default(),
        }
    }
}

impl RelocationConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.odometry.validate()?;
        self.odometry_bias.validate()?;
        self.laser.validate()?;
        self.gate()?;
        positive("goal_distance_m", self.goal_distance_m)?;
        self.status.validate()?;
        Ok(())
    }

    /// The gate threshold `chi2(3, gate_probability)`.
    pub fn gate(&self) -> Result<f64, ConfigError> {
        Confidence::from_probability(self.gate_probability)
            .and_then(|c| chi2::quantile(3, c))
            .ok_or(ConfigError::OutOfRange {
                field: "gate_probability",
                reason: "must be one of 0.90, 0.95, 0.99, 0.999",
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_gate_is_tabulated() {
        let c = RelocationConfig::default();
        c.validate().unwrap();
        assert!((c.gate().unwrap() - 11.344_867).abs() < 1e-6);
        let c95 = RelocationConfig {
            gate_probability: 0.95,
            ..c
        };
        assert!((c95.gate().unwrap() - 7.814_728).abs() < 1e-6);
    }

    #[test]
    fn bad_values_are_named() {
        let mut c = RelocationConfig {
            gate_probability: 0.5,
            ..RelocationConfig::default()
        };
        assert!(matches!(
            c.validate(),
            Err(ConfigError::OutOfRange {
                field: "gate_probability",
                ..
            })
        ));
        c = RelocationConfig::default();
        c.odometry.trans_per_trans = -1.0;
        assert!(c.validate().is_err());
        c = RelocationConfig::default();
        c.laser.range_sigma_m = f64::NAN;
        assert!(matches!(c.validate(), Err(ConfigError::NotFinite { .. })));
        c = RelocationConfig::default();
        c.odometry_bias.rotation_scale_sigma = -0.01;
        assert!(c.validate().is_err());
        c = RelocationConfig::default();
        c.status.misses_for_closed = 0;
        assert!(c.validate().is_err());
    }

    #[test]
    fn config_rejects_unknown_fields_and_fills_defaults() {
        let c: RelocationConfig =
            serde_json::from_str(r#"{"gate_probability": 0.95, "status": {"check_distance_m": 2.0, "min_check_distance_m": 0.5, "max_check_sigma_m": 0.1, "check_bearing_rad": 1.0, "misses_for_closed": 5, "lost_position_sigma_m": 0.8}}"#)
                .unwrap();
        assert_eq!(c.status.misses_for_closed, 5);
        assert_eq!(c.odometry, OdometryNoise::default());
        assert!(serde_json::from_str::<RelocationConfig>(r#"{"gate": 0.95}"#).is_err());
    }

    #[test]
    fn rot_trans_rot_round_trips_forward_and_backward() {
        for u in [
            Pose2::new(0.3, 0.05, 0.2),
            Pose2::new(-0.2, 0.01, -0.1),
            Pose2::new(0.0, 0.0, 0.5),
            Pose2::new(0.0, -0.1, 3.0),
        ] {
            let m = RotTransRot::from_increment(&u);
            assert!(m.to_increment().difference(&u).amax() < 1e-12, "{u:?}");
            assert!(m.rot1.abs() <= std::f64::consts::FRAC_PI_2 + 1e-12);
        }
    }

    /// The default model accumulates the same heading variance however a motion is cut into
    /// increments (a turn in place, a straight drive): the experiment and the pipeline cut
    /// odometry at scan reference times. The translation variance does depend on the cut
    /// (`trans_per_trans` is quadratic: 0.3 m in one increment gives 2.8 times the variance
    /// of three 0.1 m ones); that term is a margin, see [`OdometryNoise`].
    #[test]
    fn default_heading_variance_does_not_depend_on_increment_size() {
        let noise = OdometryNoise::default();
        for (whole, n) in [
            (Pose2::new(0.0, 0.0, 0.8), 8),
            (Pose2::new(0.3, 0.0, 0.0), 3),
        ] {
            let one = noise.variances(&RotTransRot::from_increment(&whole));
            let part = Pose2::new(whole.x / n as f64, 0.0, whole.theta / n as f64);
            let parts = noise.variances(&RotTransRot::from_increment(&part));
            let heading = |v: [f64; 3]| v[0] + v[2];
            let cut = heading(parts) * n as f64;
            assert!(
                (cut - heading(one)).abs() < 1e-12,
                "{whole:?}: {cut} vs {}",
                heading(one)
            );
        }
    }

    /// `Q` against a Monte-Carlo of the model itself: sample (rot1, trans, rot2) errors, rebuild
    /// the increment, take the sample covariance.
    #[test]
    fn odometry_covariance_matches_sampling() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let noise = OdometryNoise::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for u in [Pose2::new(0.5, 0.1, 0.3), Pose2::new(-0.3, 0.0, 0.1)] {
            let m = RotTransRot::from_increment(&u);
            let sd = noise.variances(&m).map(f64::sqrt);
            let n = 100_000;
            let mut samples = Vec::with_capacity(n);
            for _ in 0..n {
                let e: [f64; 3] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
                let s = RotTransRot {
                    rot1: m.rot1 + sd[0] * e[0],
                    trans: m.trans + sd[1] * e[1],
                    rot2: m.rot2 + sd[2] * e[2],
                }
                .to_increment();
                samples.push(s.difference(&u));
            }
            let mean = samples.iter().sum::<geometry::Vector3<f64>>() / n as f64;
            let cov = samples
                .iter()
                .map(|d| (d - mean) * (d - mean).transpose())
                .sum::<Matrix3<f64>>()
                / (n - 1) as f64;
            let q = noise.covariance(&u);
            let rel = (cov - q).amax() / q.amax();
            assert!(rel < 0.03, "u {u:?}: sample {cov} vs model {q}");
        }
        // no motion, no noise
        assert_eq!(noise.covariance(&Pose2::IDENTITY), Matrix3::zeros());
    }
}
