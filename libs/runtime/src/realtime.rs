//! Real-time settings of a process: CPU affinity, a `SCHED_FIFO` priority, `mlockall` and a
//! bound on the CPUs' wake-up latency.
//!
//! One mechanism, one place for each fact. The manifest's `realtime` table of a process
//! ([`Settings`]) becomes the environment variables [`ENV_CPUS`], [`ENV_FIFO`], [`ENV_MLOCKALL`],
//! [`ENV_WAKE_LATENCY`] and [`ENV_MODE`] ([`Settings::to_env`]): the supervisor sets them for
//! the child, the generated systemd unit with `Environment=`. The process applies them itself at
//! start ([`apply`], called by [`crate::process`] from the main thread before its other threads
//! start, so they inherit them; the log writer, older, keeps the normal class on every CPU). systemd only *permits* them (`LimitRTPRIO=`,
//! `LimitMEMLOCK=infinity`); it does not set them a second way (no `CPUAffinity=` or
//! `CPUSchedulingPolicy=`).
//!
//! The wake-up latency bound is the kernel's PM QoS request (`/dev/cpu_dma_latency`): while a
//! process holds it open with a value, no idle CPU enters an idle state that takes longer to
//! leave. It is machine-wide (the lowest request wins), so a process holds it for its whole
//! life and the kernel drops it when the process exits.
//!
//! A setting that is not permitted fails the start with a message that says what to raise
//! (mode `required`, the default), or is reported in one warning and skipped (`best-effort`).

use nix::errno::Errno;
use nix::sched::{CpuSet, sched_getaffinity, sched_setaffinity};
use nix::sys::mman::{MlockAllFlags, mlockall};
use nix::sys::resource::{RLIM_INFINITY, Resource, getrlimit};
use nix::unistd::Pid;
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::Path;
use std::sync::OnceLock;

/// CPU indices, comma separated: `1` or `2,3`.
pub const ENV_CPUS: &str = "ROBOT_RT_CPUS";
/// The `SCHED_FIFO` priority, 1..=99.
pub const ENV_FIFO: &str = "ROBOT_RT_FIFO";
/// `1`: lock all current and future memory (`mlockall(MCL_CURRENT | MCL_FUTURE)`).
pub const ENV_MLOCKALL: &str = "ROBOT_RT_MLOCKALL";
/// The CPUs' wake-up latency bound, microseconds (PM QoS, [`CPU_DMA_LATENCY`]).
pub const ENV_WAKE_LATENCY: &str = "ROBOT_RT_WAKE_LATENCY_US";
/// `required` (default) or `best-effort`.
pub const ENV_MODE: &str = "ROBOT_RT_MODE";
/// Every variable of this module: the supervisor clears them for a child without settings.
pub const ENV_VARS: [&str; 5] = [ENV_CPUS, ENV_FIFO, ENV_MLOCKALL, ENV_WAKE_LATENCY, ENV_MODE];

/// The kernel's CPU wake-up latency request (PM QoS): write a binary `i32` of microseconds and
/// keep it open; reading it gives the machine's current bound.
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";
/// The largest bound the kernel takes (`S32_MAX`); its default, no bound, is 2000 s.
pub const MAX_WAKE_LATENCY_US: u32 = i32::MAX as u32;

/// `SCHED_FIFO` priorities on Linux.
pub const FIFO_PRIORITIES: std::ops::RangeInclusive<u8> = 1..=99;

/// What to do when a setting is not permitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Fail the start (exit 1) with the reason.
    #[default]
    Required,
    /// Warn once and run without it.
    BestEffort,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Required => "required",
            Mode::BestEffort => "best-effort",
        }
    }
}

/// The real-time settings of one process: `realtime = { cpus = [1], fifo_priority = 40,
/// mlockall = true, wake_latency_us = 0, mode = "required" }` in a manifest entry.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Pin the process to these CPUs (empty: no pinning).
    #[serde(default)]
    pub cpus: Vec<usize>,
    /// Run under `SCHED_FIFO` at this priority.
    pub fifo_priority: Option<u8>,
    /// Lock all current and future memory, so no page fault stalls a cycle.
    #[serde(default)]
    pub mlockall: bool,
    /// Keep every idle CPU in idle states it leaves within this many microseconds, while the
    /// process runs (0: idle CPUs poll, and a wake-up is a context switch, no idle exit).
    pub wake_latency_us: Option<u32>,
    #[serde(default)]
    pub mode: Mode,
}

/// A setting asked for and not applied, or a malformed variable.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("realtime: {var}={value:?}: {reason}")]
    Env {
        var: &'static str,
        value: String,
        reason: String,
    },
    #[error("realtime: {0}")]
    Invalid(String),
    #[error("realtime: {}", .0.join("; "))]
    Refused(Vec<String>),
}

impl Settings {
    /// Whether nothing is asked for.
    pub fn is_empty(&self) -> bool {
        self.cpus.is_empty()
            && self.fifo_priority.is_none()
            && !self.mlockall
            && self.wake_latency_us.is_none()
    }

    /// Checks the values without I/O (the robot's CPUs are checked when the process starts
    /// there: a manifest is validated on a development machine too).
    pub fn validate(&self) -> Result<(), String> {
        if self.is_empty() {
            return Err(
                "sets nothing (give cpus, fifo_priority, mlockall or wake_latency_us)".into(),
            );
        }
        for (i, &cpu) in self.cpus.iter().enumerate() {
            if cpu >= CpuSet::count() {
                return Err(format!(
                    "CPU index {cpu} out of range (at most {})",
                    CpuSet::count() - 1
                ));
            }
            if self.cpus[..i].contains(&cpu) {
                return Err(format!("CPU {cpu} listed twice"));
            }
        }
        if let Some(p) = self.fifo_priority
            && !FIFO_PRIORITIES.contains(&p)
        {
            return Err(format!("fifo_priority {p} out of range 1..99"));
        }
        if let Some(us) = self.wake_latency_us
            && us > MAX_WAKE_LATENCY_US
        {
            return Err(format!(
                "wake_latency_us {us} out of range 0..{MAX_WAKE_LATENCY_US}"
            ));
        }
        Ok(())
    }

    /// The environment that carries these settings to the process; empty when nothing is
    /// asked for.
    pub fn to_env(&self) -> Vec<(&'static str, String)> {
        let mut env = Vec::new();
        if self.is_empty() {
            return env;
        }
        if !self.cpus.is_empty() {
            env.push((ENV_CPUS, cpu_list(&self.cpus)));
        }
        if let Some(p) = self.fifo_priority {
            env.push((ENV_FIFO, p.to_string()));
        }
        if self.mlockall {
            env.push((ENV_MLOCKALL, "1".into()));
        }
        if let Some(us) = self.wake_latency_us {
            env.push((ENV_WAKE_LATENCY, us.to_string()));
        }
        env.push((ENV_MODE, self.mode.name().into()));
        env
    }

    /// Reads the settings from the variables given by `get` (unset or empty: not asked for).
    pub fn from_vars(get: impl Fn(&str) -> Option<String>) -> Result<Settings, Error> {
        let var = |name: &'static str| get(name).filter(|v| !v.trim().is_empty());
        let bad = |var: &'static str, value: &str, reason: &str| Error::Env {
            var,
            value: value.to_owned(),
            reason: reason.to_owned(),
        };
        let mut s = Settings::default();
        if let Some(v) = var(ENV_CPUS) {
            for part in v.split(',') {
                let cpu = part
                    .trim()
                    .parse()
                    .map_err(|_| bad(ENV_CPUS, &v, "expected CPU indices like 1 or 2,3"))?;
                s.cpus.push(cpu);
            }
        }
        if let Some(v) = var(ENV_FIFO) {
            let p = v
                .trim()
                .parse()
                .map_err(|_| bad(ENV_FIFO, &v, "expected a priority 1..99"))?;
            s.fifo_priority = Some(p);
        }
        if let Some(v) = var(ENV_MLOCKALL) {
            s.mlockall = match v.trim() {
                "1" | "true" | "yes" => true,
                "0" | "false" | "no" => false,
                _ => return Err(bad(ENV_MLOCKALL, &v, "expected 1 or 0")),
            };
        }
        if let Some(v) = var(ENV_WAKE_LATENCY) {
            let us = v
                .trim()
                .parse()
                .map_err(|_| bad(ENV_WAKE_LATENCY, &v, "expected microseconds, like 0 or 20"))?;
            s.wake_latency_us = Some(us);
        }
        if let Some(v) = var(ENV_MODE) {
            s.mode = match v.trim() {
                "required" => Mode::Required,
                "best-effort" => Mode::BestEffort,
                _ => return Err(bad(ENV_MODE, &v, "expected required or best-effort")),
            };
        }
        if !s.is_empty() {
            s.validate().map_err(Error::Invalid)?;
        }
        Ok(s)
    }

    /// The settings of this process, from its environment.
    pub fn from_env() -> Result<Settings, Error> {
        Self::from_vars(|name| std::env::var(name).ok())
    }
}

/// `1,2,3`.
fn cpu_list(cpus: &[usize]) -> String {
    cpus.iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(",")
}

/// Applies `settings` to the calling thread (and so to every thread it starts later).
///
/// Every refused setting is reported: with [`Mode::Required`] as the error, with
/// [`Mode::BestEffort`] in one warning (the others still apply). What was applied is logged.
pub fn apply(settings: &Settings) -> Result<(), Error> {
    if settings.is_empty() {
        return Ok(());
    }
    let mut applied = Vec::new();
    let mut refused = Vec::new();
    if !settings.cpus.is_empty() {
        match set_affinity(&settings.cpus) {
            Ok(()) => applied.push(format!("cpus {}", cpu_list(&settings.cpus))),
            Err(why) => refused.push(why),
        }
    }
    if let Some(p) = settings.fifo_priority {
        match set_fifo(p) {
            Ok(()) => applied.push(format!("SCHED_FIFO {p}")),
            Err(why) => refused.push(why),
        }
    }
    if settings.mlockall {
        match lock_memory() {
            Ok(()) => applied.push("mlockall".to_owned()),
            Err(why) => refused.push(why),
        }
    }
    if let Some(us) = settings.wake_latency_us {
        match WakeLatency::request(Path::new(CPU_DMA_LATENCY), us) {
            Ok(held) => {
                // Held until the process exits: the kernel drops the request with the file.
                // (`apply` runs once per process; a second call's request would end here.)
                let _ = WAKE_LATENCY.set(held);
                applied.push(format!("wake-up latency <= {us} us"));
            }
            Err(why) => refused.push(why),
        }
    }
    if !applied.is_empty() {
        tracing::info!(applied = %applied.join(", "), "realtime settings applied");
    }
    if refused.is_empty() {
        return Ok(());
    }
    match settings.mode {
        Mode::Required => Err(Error::Refused(refused)),
        Mode::BestEffort => {
            tracing::warn!(
                refused = %refused.join("; "),
                "realtime settings not applied (best-effort: running without them)"
            );
            Ok(())
        }
    }
}

fn set_affinity(cpus: &[usize]) -> Result<(), String> {
    // In ascending order, as the kernel's answer is read back (a manifest may list `[1, 0]`).
    let mut sorted = cpus.to_vec();
    sorted.sort_unstable();
    let want = cpu_list(&sorted);
    let mut set = CpuSet::new();
    for &cpu in cpus {
        set.set(cpu)
            .map_err(|e| format!("CPU affinity {want}: CPU {cpu}: {}", errno_name(e)))?;
    }
    let available = allowed_cpus().unwrap_or_else(|| "unknown".into());
    sched_setaffinity(Pid::from_raw(0), &set).map_err(|e| match e {
        Errno::EINVAL => format!(
            "CPU affinity {want} not possible (EINVAL): none of these CPUs is available to this \
             process (allowed: {available})"
        ),
        e => format!("CPU affinity {want} failed ({})", errno_name(e)),
    })?;
    // The kernel keeps only the CPUs the process may use (its cpuset): a partial pinning is
    // not what was asked for.
    let got = allowed_cpus().unwrap_or_default();
    if got != want {
        return Err(format!(
            "CPU affinity {want} not possible: only {got} of them available to this process \
             (allowed before: {available})"
        ));
    }
    Ok(())
}

/// The CPUs the calling thread may run on, as `0,1`.
pub fn allowed_cpus() -> Option<String> {
    let set = sched_getaffinity(Pid::from_raw(0)).ok()?;
    let cpus: Vec<usize> = (0..CpuSet::count())
        .filter(|&c| set.is_set(c).unwrap_or(false))
        .collect();
    Some(cpu_list(&cpus))
}

/// Takes the calling thread out of the realtime class its process was given (back to
/// SCHED_OTHER, at the lowest priority, nice 19): for a helper thread of a realtime process,
/// which must never delay the loop (a thread inherits its creator's policy, priority and CPUs;
/// under SCHED_FIFO a woken thread of the loop's priority would wait for it to finish).
/// Lowering a priority needs no privilege; a failure is returned.
pub fn background() -> Result<(), String> {
    use thread_priority::{
        NormalThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Min,
        ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Other),
    )
    .map_err(|e| format!("back to SCHED_OTHER failed: {e}"))
}

fn set_fifo(priority: u8) -> Result<(), String> {
    use thread_priority::{
        RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    let value = ThreadPriorityValue::try_from(priority)
        .map_err(|e| format!("SCHED_FIFO priority {priority}: {e}"))?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| match e {
        thread_priority::Error::OS(code) if Errno::from_raw(code) == Errno::EPERM => format!(
            "SCHED_FIFO priority {priority} not permitted (EPERM): raise RLIMIT_RTPRIO (it is {}; \
             systemd LimitRTPRIO=) or run with CAP_SYS_NICE",
            limit_text(Resource::RLIMIT_RTPRIO, "")
        ),
        thread_priority::Error::OS(code) => format!(
            "SCHED_FIFO priority {priority} failed ({})",
            errno_name(Errno::from_raw(code))
        ),
        e => format!("SCHED_FIFO priority {priority} failed: {e}"),
    })
}

/// CAP_IPC_LOCK, from linux/capability.h.
const CAP_IPC_LOCK: u32 = 14;

fn lock_memory() -> Result<(), String> {
    // With MCL_FUTURE every later mapping (the iceoryx2 shared memory, a 900 KiB camera
    // sample, a thread stack) is locked too and counts against RLIMIT_MEMLOCK: under a finite
    // limit mlockall succeeds now and a mapping fails later, far from the cause. So a finite
    // limit is refused here, up front.
    let (soft, _) = getrlimit(Resource::RLIMIT_MEMLOCK).unwrap_or((0, 0));
    if soft != RLIM_INFINITY && !has_capability(CAP_IPC_LOCK) {
        return Err(format!(
            "mlockall not permitted: RLIMIT_MEMLOCK is {} and every later mapping (the iceoryx2 \
             shared memory) would count against it: set it unlimited (systemd \
             LimitMEMLOCK=infinity, ulimit -l unlimited) or run with CAP_IPC_LOCK",
            limit_text(Resource::RLIMIT_MEMLOCK, " bytes")
        ));
    }
    mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE)
        .map_err(|e| format!("mlockall failed ({})", errno_name(e)))
}

/// This process's wake-up latency request, held for its life.
static WAKE_LATENCY: OnceLock<WakeLatency> = OnceLock::new();

/// A held PM QoS request on the CPUs' wake-up latency: in force while this value lives.
#[derive(Debug)]
pub struct WakeLatency {
    /// The open device: closing it ends the request.
    _request: File,
}

impl WakeLatency {
    /// Requests that idle CPUs wake within `us` microseconds, through the PM QoS device `dev`
    /// ([`CPU_DMA_LATENCY`]).
    pub fn request(dev: &Path, us: u32) -> Result<WakeLatency, String> {
        let what = format!("wake-up latency {us} us ({})", dev.display());
        let value = i32::try_from(us)
            .map_err(|_| format!("{what}: out of range 0..{MAX_WAKE_LATENCY_US}"))?;
        let mut file = OpenOptions::new()
            .write(true)
            .open(dev)
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::PermissionDenied => format!(
                    "{what} not permitted ({e}): the device is root's; give the robot's group \
                     write access (deploy/udev/60-robot-wake-latency.rules) or run as root"
                ),
                std::io::ErrorKind::NotFound => {
                    format!("{what} not available ({e}): a kernel without PM QoS")
                }
                _ => format!("{what} failed ({e})"),
            })?;
        file.write_all(&value.to_ne_bytes())
            .map_err(|e| format!("{what}: write failed ({e})"))?;
        Ok(WakeLatency { _request: file })
    }

    /// The machine's current bound, microseconds (the lowest request held), from `dev`.
    pub fn current(dev: &Path) -> std::io::Result<i32> {
        let mut b = [0u8; 4];
        File::open(dev)?.read_exact(&mut b)?;
        Ok(i32::from_ne_bytes(b))
    }
}

fn limit_text(resource: Resource, unit: &str) -> String {
    match getrlimit(resource) {
        Ok((soft, _)) if soft == RLIM_INFINITY => "unlimited".into(),
        Ok((soft, _)) => format!("{soft}{unit}"),
        Err(e) => format!("unknown: {}", errno_name(e)),
    }
}

fn errno_name(e: Errno) -> String {
    format!("{e:?}: {}", e.desc())
}

/// Whether the effective capability set holds `cap` (from `/proc/self/status`; false when it
/// cannot be read).
fn has_capability(cap: u32) -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|status| effective_capabilities(&status))
        .is_some_and(|caps| caps & (1 << cap) != 0)
}

/// The `CapEff:` mask of a `/proc/PID/status` text.
fn effective_capabilities(status: &str) -> Option<u64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|hex| u64::from_str_radix(hex.trim(), 16).ok())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use std::collections::HashMap;

    fn from(vars: &[(&str, &str)]) -> Result<Settings, Error> {
        let map: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        Settings::from_vars(|k| map.get(k).cloned())
    }

    #[test]
    fn a_background_thread_runs_at_the_lowest_normal_priority() {
        use thread_priority::{
            NormalThreadSchedulePolicy, ThreadSchedulePolicy, thread_schedule_policy,
        };
        let (policy, stat) = std::thread::spawn(|| {
            background().unwrap();
            let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
            (thread_schedule_policy().unwrap(), stat)
        })
        .join()
        .unwrap();
        assert_eq!(
            policy,
            ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Other)
        );
        // Field 19 of the thread's stat is its nice value; fields count from 3 after the
        // parenthesised command.
        let fields: Vec<&str> = stat
            .rsplit(')')
            .next()
            .unwrap()
            .split_whitespace()
            .collect();
        assert_eq!(fields[19 - 3], "19", "{stat}");
    }

    #[test]
    fn settings_round_trip_through_the_environment() {
        let s = Settings {
            cpus: vec![1, 3],
            fifo_priority: Some(40),
            mlockall: true,
            wake_latency_us: Some(0),
            mode: Mode::BestEffort,
        };
        let env = s.to_env();
        assert_eq!(
            env,
            [
                (ENV_CPUS, "1,3".to_owned()),
                (ENV_FIFO, "40".to_owned()),
                (ENV_MLOCKALL, "1".to_owned()),
                (ENV_WAKE_LATENCY, "0".to_owned()),
                (ENV_MODE, "best-effort".to_owned()),
            ]
        );
        let pairs: Vec<(&str, &str)> = env.iter().map(|(k, v)| (*k, v.as_str())).collect();
        assert_eq!(from(&pairs).unwrap(), s);
        assert!(Settings::default().to_env().is_empty());
        assert!(from(&[]).unwrap().is_empty());
        assert_eq!(from(&[(ENV_FIFO, "")]).unwrap(), Settings::default());
    }

    #[test]
    fn bad_values_are_refused_with_the_variable() {
        for (vars, want) in [
            (
                vec![(ENV_FIFO, "high")],
                "ROBOT_RT_FIFO=\"high\": expected a priority",
            ),
            (
                vec![(ENV_FIFO, "100")],
                "fifo_priority 100 out of range 1..99",
            ),
            (vec![(ENV_FIFO, "0")], "fifo_priority 0 out of range"),
            (
                vec![(ENV_CPUS, "1,x")],
                "ROBOT_RT_CPUS=\"1,x\": expected CPU indices",
            ),
            (vec![(ENV_CPUS, "1,1")], "CPU 1 listed twice"),
            (vec![(ENV_CPUS, "5000")], "CPU index 5000 out of range"),
            (vec![(ENV_MLOCKALL, "maybe")], "expected 1 or 0"),
            (
                vec![(ENV_WAKE_LATENCY, "-1")],
                "ROBOT_RT_WAKE_LATENCY_US=\"-1\": expected microseconds",
            ),
            (
                vec![(ENV_WAKE_LATENCY, "3000000000")],
                "wake_latency_us 3000000000 out of range",
            ),
            (vec![(ENV_MODE, "soft")], "expected required or best-effort"),
        ] {
            let e = from(&vars).unwrap_err().to_string();
            assert!(e.starts_with("realtime: "), "{e}");
            assert!(e.contains(want), "{e:?} should contain {want:?}");
        }
    }

    #[test]
    fn validation_of_manifest_values() {
        let ok = Settings {
            cpus: vec![0],
            ..Default::default()
        };
        assert!(ok.validate().is_ok());
        assert!(
            Settings::default()
                .validate()
                .unwrap_err()
                .contains("sets nothing")
        );
        let s = Settings {
            fifo_priority: Some(0),
            ..Default::default()
        };
        assert!(s.validate().unwrap_err().contains("out of range 1..99"));
    }

    /// The kernel reports the pinning in ascending order; one listed otherwise is the same.
    #[test]
    fn cpus_listed_out_of_order_are_the_same_pinning() {
        let allowed = allowed_cpus().unwrap();
        let mut cpus: Vec<usize> = allowed.split(',').map(|c| c.parse().unwrap()).collect();
        cpus.reverse();
        // On this test's own thread: affinity is per thread, so no other test is moved.
        std::thread::spawn(move || {
            set_affinity(&cpus).unwrap();
            assert_eq!(allowed_cpus().unwrap(), allowed);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn capability_bits_are_read_from_proc() {
        let status = "Name:\tnavigator\nCapPrm:\t0000000000800000\nCapEff:\t0000000000800000\n";
        assert_eq!(effective_capabilities(status), Some(1 << 23));
        assert_eq!(effective_capabilities("Name:\tx\n"), None);
        assert_eq!(effective_capabilities("CapEff:\tzz\n"), None);
        // This process's own status has the line.
        let own = std::fs::read_to_string("/proc/self/status").unwrap();
        assert!(effective_capabilities(&own).is_some(), "{own}");
        // Bit 63 is no capability on any kernel: never held.
        assert!(!has_capability(63));
    }

    /// The request is the kernel's format: one native-endian `i32` of microseconds, which is
    /// also what reading the device gives (here through a plain file standing in for it).
    #[test]
    fn a_wake_latency_request_writes_the_microseconds_as_the_kernel_reads_them() {
        let dir = tempfile::tempdir().unwrap();
        let dev = dir.path().join("cpu_dma_latency");
        std::fs::write(&dev, b"").unwrap();
        let held = WakeLatency::request(&dev, 20).unwrap();
        assert_eq!(WakeLatency::current(&dev).unwrap(), 20);
        drop(held);
        let e = WakeLatency::request(&dir.path().join("missing"), 0).unwrap_err();
        assert!(e.contains("not available") && e.contains("PM QoS"), "{e}");
    }

    /// On this machine's kernel: while the request is held, the machine's bound is at most
    /// the value asked for (other processes may hold lower ones). Needs write access to the
    /// device (root, as in CI); skipped without.
    #[test]
    fn a_held_wake_latency_request_bounds_the_machines_latency() {
        let dev = Path::new(CPU_DMA_LATENCY);
        let held = match WakeLatency::request(dev, 7) {
            Ok(held) => held,
            Err(e) if e.contains("not permitted") || e.contains("not available") => {
                eprintln!("SKIPPED: {e}");
                return;
            }
            Err(e) => panic!("{e}"),
        };
        let now = WakeLatency::current(dev).unwrap();
        assert!((0..=7).contains(&now), "bound {now} us while 7 us is held");
        drop(held);
    }
}
