//! The deadman: the base drives only while the newest command is valid. Pure, clock passed in.
//!
//! A command is obeyed until its `valid_until_ns`; from then on, or when no command ever came,
//! the output is zero velocity, whatever else happens. Each change from obeying a command to
//! the deadman stop is reported once (the driver counts `deadman_stops`). A command that is
//! already expired when it arrives (a stale sample, a navigator whose clock is off) never moves
//! the robot; speeds beyond the configured limits are clamped; and no command is obeyed longer
//! than `max_validity` after it arrived, whatever its `valid_until_ns` says (a navigator that
//! dies right after sending a command valid for an hour must not leave the robot driving).

/// The velocity to send now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    pub v_mps: f64,
    pub w_radps: f64,
    /// True exactly once per expiry of an obeyed command.
    pub stopped_now: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Active {
    v_mps: f64,
    w_radps: f64,
    valid_until_ns: u64,
}

#[derive(Debug, Clone)]
pub struct Deadman {
    max_v_mps: f64,
    max_w_radps: f64,
    max_validity_ns: u64,
    active: Option<Active>,
}

/// What became of a received command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accepted {
    Yes,
    /// Speeds beyond the limits were clamped.
    Clamped,
    /// Already expired: ignored.
    Expired,
}

impl Deadman {
    /// Speeds beyond `max_v_mps` / `max_w_radps` are clamped; no command lasts longer than
    /// `max_validity_ns` after its arrival.
    pub fn new(max_v_mps: f64, max_w_radps: f64, max_validity_ns: u64) -> Deadman {
        Deadman {
            max_v_mps,
            max_w_radps,
            max_validity_ns,
            active: None,
        }
    }

    /// The newest command. It replaces the previous one, even one that is still valid.
    pub fn command(
        &mut self,
        v_mps: f64,
        w_radps: f64,
        valid_until_ns: u64,
        now_ns: u64,
    ) -> Accepted {
        if valid_until_ns <= now_ns {
            return Accepted::Expired;
        }
        let v = v_mps.clamp(-self.max_v_mps, self.max_v_mps);
        let w = w_radps.clamp(-self.max_w_radps, self.max_w_radps);
        let valid_until_ns = valid_until_ns.min(now_ns.saturating_add(self.max_validity_ns));
        self.active = Some(Active {
            v_mps: v,
            w_radps: w,
            valid_until_ns,
        });
        if v != v_mps || w != w_radps {
            Accepted::Clamped
        } else {
            Accepted::Yes
        }
    }

    pub fn output(&mut self, now_ns: u64) -> Output {
        match self.active {
            Some(a) if now_ns < a.valid_until_ns => Output {
                v_mps: a.v_mps,
                w_radps: a.w_radps,
                stopped_now: false,
            },
            Some(_) => {
                self.active = None;
                Output {
                    v_mps: 0.0,
                    w_radps: 0.0,
                    stopped_now: true,
                }
            }
            None => Output {
                v_mps: 0.0,
                w_radps: 0.0,
                stopped_now: false,
            },
        }
    }

    /// Nanoseconds until the command in force expires, so the loop wakes exactly then.
    pub fn expires_in_ns(&self, now_ns: u64) -> Option<u64> {
        self.active.map(|a| a.valid_until_ns.saturating_sub(now_ns))
    }

    /// Drops the command in force (the link was lost: a new connection starts stopped).
    pub fn clear(&mut self) {
        self.active = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obeys_until_valid_until_then_stops_once() {
        let mut d = Deadman::new(1.0, 2.0, 10_000);
        assert_eq!(
            d.output(0),
            Output {
                v_mps: 0.0,
                w_radps: 0.0,
                stopped_now: false
            }
        );
        assert_eq!(d.command(0.3, -0.2, 1000, 10), Accepted::Yes);
        assert_eq!(d.expires_in_ns(400), Some(600));
        assert_eq!(
            d.output(999),
            Output {
                v_mps: 0.3,
                w_radps: -0.2,
                stopped_now: false
            }
        );
        assert_eq!(
            d.output(1000),
            Output {
                v_mps: 0.0,
                w_radps: 0.0,
                stopped_now: true
            }
        );
        assert_eq!(
            d.output(1001),
            Output {
                v_mps: 0.0,
                w_radps: 0.0,
                stopped_now: false
            }
        );
        assert_eq!(d.expires_in_ns(1001), None);
    }

    #[test]
    fn newer_commands_replace_and_stale_ones_never_move() {
        let mut d = Deadman::new(1.0, 2.0, 10_000);
        assert_eq!(d.command(0.3, 0.0, 100, 100), Accepted::Expired);
        assert_eq!(d.output(100).v_mps, 0.0);
        assert_eq!(d.command(0.3, 0.0, 500, 100), Accepted::Yes);
        assert_eq!(d.command(0.1, 0.0, 300, 200), Accepted::Yes);
        // The newest wins, also its shorter validity.
        assert_eq!(d.output(299).v_mps, 0.1);
        assert!(d.output(300).stopped_now);
        assert_eq!(d.command(5.0, -9.0, 1000, 400), Accepted::Clamped);
        let o = d.output(500);
        assert_eq!((o.v_mps, o.w_radps), (1.0, -2.0));
        d.clear();
        assert_eq!(
            d.output(600),
            Output {
                v_mps: 0.0,
                w_radps: 0.0,
                stopped_now: false
            }
        );
        // Valid "forever": obeyed for max_validity after its arrival only.
        assert_eq!(d.command(0.2, 0.0, u64::MAX, 1000), Accepted::Yes);
        assert_eq!(d.expires_in_ns(1000), Some(10_000));
        assert_eq!(d.output(10_999).v_mps, 0.2);
        assert!(d.output(11_000).stopped_now);
    }
}
