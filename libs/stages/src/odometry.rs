//! A short history of odometry samples and the pose and twist at any time near it: the one
//! odometry history of the stages (scan-correction places each scan at its reference time with
//! it, door-relocation each vision observation at its exposure time).

use crate::poses::{odometry_jumped, pose2};
use geometry::Pose2;
use ipc_types::Odometry;
use laser::{Twist, extrapolate};

/// One odometry sample: robot in the odom frame, body twist, at `stamp_ns`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdomSample {
    pub stamp_ns: u64,
    pub pose: Pose2,
    pub twist: Twist,
}

impl OdomSample {
    /// The sample an `odometry` topic sample carries.
    pub fn of(o: &Odometry) -> OdomSample {
        OdomSample {
            stamp_ns: o.header.stamp_ns,
            pose: pose2(&o.pose_odom),
            twist: Twist::new(o.v_mps, o.w_radps),
        }
    }
}

/// Why no pose can be given for a time.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum LookupError {
    #[error("no odometry received yet")]
    Empty,
    #[error("odometry is {age_ms:.0} ms away from the scan time (limit {limit_ms:.0} ms)")]
    Stale { age_ms: f64, limit_ms: f64 },
}

/// A bounded ring of odometry samples in stamp order. Fixed capacity: pushing never allocates.
#[derive(Debug, Clone)]
pub struct OdomHistory {
    ring: Vec<OdomSample>,
    /// Index of the oldest sample.
    head: usize,
    len: usize,
}

fn secs(from_ns: u64, to_ns: u64) -> f64 {
    (to_ns as i128 - from_ns as i128) as f64 * 1e-9
}

impl OdomHistory {
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(2);
        OdomHistory {
            ring: vec![
                OdomSample {
                    stamp_ns: 0,
                    pose: Pose2::IDENTITY,
                    twist: Twist::default(),
                };
                capacity
            ],
            head: 0,
            len: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn clear(&mut self) {
        self.len = 0;
        self.head = 0;
    }

    fn get(&self, k: usize) -> OdomSample {
        self.ring[(self.head + k) % self.ring.len()]
    }

    pub fn newest(&self) -> Option<OdomSample> {
        (self.len > 0).then(|| self.get(self.len - 1))
    }

    /// Adds a sample. A sample older than the newest one, or one that jumped from it
    /// ([`crate::poses::odometry_jumped`] with `max_jump_m`), means the odometry source
    /// restarted (or a clock stepped): the history is dropped and starts again from it. Returns
    /// whether the history was reset.
    pub fn push(&mut self, s: OdomSample, max_jump_m: f64) -> bool {
        let reset = self.newest().is_some_and(|n| {
            s.stamp_ns < n.stamp_ns
                || odometry_jumped(
                    &n.pose,
                    &s.pose,
                    (s.stamp_ns - n.stamp_ns) as f64 * 1e-9,
                    max_jump_m,
                )
        });
        if reset {
            self.clear();
        }
        let cap = self.ring.len();
        if self.len == cap {
            self.ring[self.head] = s;
            self.head = (self.head + 1) % cap;
        } else {
            self.ring[(self.head + self.len) % cap] = s;
            self.len += 1;
        }
        reset
    }

    /// The robot pose and twist at `t_ns`.
    ///
    /// Between two samples the pose is interpolated along the relative motion between them
    /// (components scaled linearly, exact for straight lines and pure turns, and within
    /// millimetres for a 0.1 s arc), the twist linearly. Outside the history the nearest sample is
    /// extrapolated at its constant twist ([`laser::extrapolate`]). The nearest sample must be
    /// within `max_age_ns` of `t_ns`.
    pub fn at(&self, t_ns: u64, max_age_ns: u64) -> Result<(Pose2, Twist), LookupError> {
        let Some(newest) = self.newest() else {
            return Err(LookupError::Empty);
        };
        // first sample with stamp > t
        let after = (0..self.len)
            .find(|&k| self.get(k).stamp_ns > t_ns)
            .unwrap_or(self.len);
        let nearest_age = |s: &OdomSample| s.stamp_ns.abs_diff(t_ns);
        let stale = |age: u64| LookupError::Stale {
            age_ms: age as f64 * 1e-6,
            limit_ms: max_age_ns as f64 * 1e-6,
        };
        if after == self.len {
            let age = nearest_age(&newest);
            if age > max_age_ns {
                return Err(stale(age));
            }
            let tau = secs(newest.stamp_ns, t_ns);
            return Ok((extrapolate(&newest.pose, newest.twist, tau), newest.twist));
        }
        let b = self.get(after);
        if after == 0 {
            let age = nearest_age(&b);
            if age > max_age_ns {
                return Err(stale(age));
            }
            let tau = secs(b.stamp_ns, t_ns);
            return Ok((extrapolate(&b.pose, b.twist, tau), b.twist));
        }
        let a = self.get(after - 1);
        let age = nearest_age(&a).min(nearest_age(&b));
        if age > max_age_ns {
            return Err(stale(age));
        }
        let span = secs(a.stamp_ns, b.stamp_ns);
        let f = if span > 0.0 {
            (secs(a.stamp_ns, t_ns) / span).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let pose = a.pose.interpolate(&b.pose, f);
        let twist = Twist::new(
            a.twist.v_mps + f * (b.twist.v_mps - a.twist.v_mps),
            a.twist.w_radps + f * (b.twist.w_radps - a.twist.w_radps),
        );
        Ok((pose, twist))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const MS: u64 = 1_000_000;

    fn sample(t_ms: u64, x: f64, theta: f64, v: f64, w: f64) -> OdomSample {
        OdomSample {
            stamp_ns: t_ms * MS,
            pose: Pose2::new(x, 0.0, theta),
            twist: Twist::new(v, w),
        }
    }

    #[test]
    fn interpolates_between_and_extrapolates_beyond() {
        let mut h = OdomHistory::new(4);
        assert_eq!(h.at(0, MS), Err(LookupError::Empty));
        h.push(sample(100, 0.0, 0.0, 1.0, 0.0), 1.0);
        h.push(sample(200, 0.1, 0.0, 1.0, 0.0), 1.0);
        let (p, t) = h.at(150 * MS, 300 * MS).unwrap();
        assert!((p.x - 0.05).abs() < 1e-12 && p.y.abs() < 1e-12);
        assert_eq!(t, Twist::new(1.0, 0.0));
        // beyond the newest: constant twist
        let (p, _) = h.at(250 * MS, 300 * MS).unwrap();
        assert!((p.x - 0.15).abs() < 1e-12);
        // before the oldest: backwards
        let (p, _) = h.at(50 * MS, 300 * MS).unwrap();
        assert!((p.x + 0.05).abs() < 1e-12);
        assert!(matches!(
            h.at(600 * MS, 300 * MS),
            Err(LookupError::Stale { .. })
        ));
    }

    /// A pure turn interpolates the angle, and the arc extrapolation matches the closed form.
    #[test]
    fn turning() {
        let mut h = OdomHistory::new(4);
        h.push(sample(0, 1.0, 0.0, 0.0, 1.0), 1.0);
        h.push(sample(100, 1.0, 0.1, 0.0, 1.0), 1.0);
        let (p, t) = h.at(40 * MS, 300 * MS).unwrap();
        assert!((p.theta - 0.04).abs() < 1e-12 && (p.x - 1.0).abs() < 1e-12);
        assert_eq!(t.w_radps, 1.0);
        let (p, _) = h.at(200 * MS, 300 * MS).unwrap();
        assert!((p.theta - 0.2).abs() < 1e-12);
    }

    #[test]
    fn ring_is_bounded_and_resets_when_time_goes_back() {
        let mut h = OdomHistory::new(3);
        for k in 0..10 {
            assert!(!h.push(sample(100 * k, k as f64 * 0.1, 0.0, 0.0, 0.0), 1.0));
        }
        assert_eq!(h.len(), 3);
        assert_eq!(h.newest().unwrap().stamp_ns, 900 * MS);
        // the oldest kept is 700 ms: 650 ms is extrapolated from it
        let (p, _) = h.at(650 * MS, 300 * MS).unwrap();
        assert!((p.x - 0.7).abs() < 1e-12);
        assert!(h.push(sample(5, 0.0, 0.0, 0.0, 0.0), 1.0));
        assert_eq!(h.len(), 1);
        assert!(!h.push(sample(100, 0.5, 0.0, 0.0, 0.0), 1.0));
        assert!(
            h.push(sample(200, 2.0, 0.0, 0.0, 0.0), 1.0),
            "a 1.5 m jump is a reset"
        );
        assert_eq!(h.len(), 1);
        assert!(
            h.push(sample(300, 2.0, 1.2, 0.0, 0.0), 1.0),
            "a 1.2 rad turn in 0.1 s is a reset"
        );
        assert!(!h.push(sample(400, 2.0, 1.3, 0.0, 0.0), 1.0));
    }
}
