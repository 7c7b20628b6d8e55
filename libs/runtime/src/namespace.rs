use crate::Error;
use std::fmt;

/// The prefix of every service name, so tests and several simulated robots never collide.
///
/// 1 to 48 characters of `[A-Za-z0-9_-]`, starting with a letter or digit: it becomes part of
/// iceoryx2 service and node names and of file names under `/tmp/iceoryx2`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Namespace(String);

impl Namespace {
    pub const DEFAULT: &'static str = "robot";
    pub const ENV: &'static str = "ROBOT_NAMESPACE";
    const MAX_LEN: usize = 48;

    pub fn new(ns: &str) -> Result<Self, Error> {
        let bad = |why| Err(Error::Namespace(ns.to_owned(), why));
        if ns.is_empty() {
            return bad("empty");
        }
        if ns.len() > Self::MAX_LEN {
            return bad("longer than 48 characters");
        }
        if !ns
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return bad("only letters, digits, '_' and '-' are allowed");
        }
        if !ns.starts_with(|c: char| c.is_ascii_alphanumeric()) {
            return bad("must start with a letter or a digit");
        }
        Ok(Namespace(ns.to_owned()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The full service name of `service` (e.g. `lidar/scan`) in this namespace.
    pub fn service(&self, service: &str) -> String {
        ipc_types::service_name(&self.0, service)
    }
}

impl fmt::Display for Namespace {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for Namespace {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        Namespace::new(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_and_rejects() {
        assert!(Namespace::new("robot").is_ok());
        assert!(Namespace::new("test-42_a").is_ok());
        for bad in ["", "-x", "a/b", "a b", "ns!", &"x".repeat(49), "é"] {
            assert!(Namespace::new(bad).is_err(), "{bad:?}");
        }
        let e = Namespace::new("a/b").unwrap_err().to_string();
        assert!(e.contains("a/b") && e.contains("allowed"), "{e}");
        assert_eq!(
            Namespace::new("ns1").unwrap().service("lidar/scan"),
            "ns1/lidar/scan"
        );
    }
}
