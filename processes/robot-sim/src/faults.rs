//! Fault injection on the serial lines, so driver tests can prove recovery: a device unplugged
//! for a while, and the rates of [`sim::LineNoise`] (corrupted and dropped bytes).

use std::str::FromStr;

/// Which serial device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Device {
    Lidar,
    Base,
}

impl Device {
    pub fn name(self) -> &'static str {
        match self {
            Device::Lidar => "lidar",
            Device::Base => "base",
        }
    }
}

/// `DEVICE@AT+FOR`: unplug `DEVICE` (`lidar` or `base`) `AT` seconds after the start for `FOR`
/// seconds, e.g. `lidar@5+1.5`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unplug {
    pub device: Device,
    pub at_s: f64,
    pub for_s: f64,
}

impl FromStr for Unplug {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("{s:?} is not DEVICE@AT+FOR (e.g. lidar@5+1.5)");
        let (device, times) = s.split_once('@').ok_or_else(bad)?;
        let (at, dur) = times.split_once('+').ok_or_else(bad)?;
        let device = match device {
            "lidar" => Device::Lidar,
            "base" => Device::Base,
            other => return Err(format!("unknown device {other:?}: lidar or base")),
        };
        let at_s: f64 = at.parse().map_err(|_| bad())?;
        let for_s: f64 = dur.parse().map_err(|_| bad())?;
        if !(at_s.is_finite() && at_s >= 0.0 && for_s.is_finite() && for_s > 0.0) {
            return Err(format!("{s:?}: times must be finite, AT >= 0 and FOR > 0"));
        }
        Ok(Unplug {
            device,
            at_s,
            for_s,
        })
    }
}

/// A probability in [0, 1], for clap.
pub fn parse_rate(s: &str) -> Result<f64, String> {
    let p: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(format!("{p} is not a rate between 0 and 1"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unplug_specs() {
        let u: Unplug = "lidar@5+1.5".parse().unwrap();
        assert_eq!(u.device, Device::Lidar);
        assert_eq!((u.at_s, u.for_s), (5.0, 1.5));
        assert!("base@1+0".parse::<Unplug>().is_err());
        assert!("camera@1+1".parse::<Unplug>().is_err());
        assert!("lidar5+1".parse::<Unplug>().is_err());
        assert!(parse_rate("0.01").is_ok());
        assert!(parse_rate("1.5").is_err());
    }
}
