//! The manifest: which processes to run, how, in which order, and what to do when they fail.
//!
//! Loaded in two steps (STYLE.md): TOML into [`RawManifest`] (`deny_unknown_fields`), then
//! [`RawManifest::validate`] with no I/O beyond what [`Manifest::resolve_binary`] does.
//! Every error names the file, the process entry and the reason.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

pub const DEFAULT_INSTALL_DIR: &str = "/usr/local/bin";
pub const DEFAULT_INSTALL_CONFIG_DIR: &str = "/etc/robot";

/// A manifest error: the file, the process entry (when one is at fault) and the reason.
#[derive(Debug, thiserror::Error)]
#[error("{}: {}{reason}", path.display(), entry.as_ref().map(|e| format!("process {e:?}: ")).unwrap_or_default())]
pub struct ManifestError {
    pub path: PathBuf,
    pub entry: Option<String>,
    pub reason: String,
}

/// Several manifest errors, one a line (`--check` reports every missing binary at once).
#[derive(Debug, thiserror::Error)]
#[error("{}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("\n"))]
pub struct ManifestErrors(pub Vec<ManifestError>);

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawManifest {
    /// Where relative `binary` paths are found (relative to the manifest's folder); default: the
    /// supervisor's own folder, so `target/debug/` binaries find each other.
    pub bin_dir: Option<PathBuf>,
    /// Where the binaries are installed on the robot (systemd units); default `/usr/local/bin`.
    pub install_dir: Option<PathBuf>,
    /// Where configs are installed on the robot: `{manifest_dir}` in the units; default `/etc/robot`.
    pub install_config_dir: Option<PathBuf>,
    /// The namespace of the systemd units (the supervisor takes `--namespace`); default `robot`.
    pub namespace: Option<String>,
    #[serde(default, rename = "process")]
    pub processes: Vec<RawProcess>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawProcess {
    pub name: String,
    /// Default: the name.
    pub binary: Option<String>,
    #[serde(default)]
    pub args: Vec<String>,
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    #[serde(default)]
    pub after: Vec<String>,
    #[serde(default)]
    pub ready: RawReady,
    #[serde(default)]
    pub restart: RestartPolicy,
    #[serde(default = "defaults::backoff_ms")]
    pub backoff_ms: u64,
    #[serde(default = "defaults::backoff_max_ms")]
    pub backoff_max_ms: u64,
    #[serde(default)]
    pub restart_limit: RestartLimit,
    /// 0: never treated as hung.
    #[serde(default)]
    pub heartbeat_deadline_ms: u64,
    /// A process not ready this long after its start (no first heartbeat, no ready path) is
    /// hung. 0: wait forever.
    #[serde(default = "defaults::start_timeout_ms")]
    pub start_timeout_ms: u64,
    #[serde(default = "defaults::stop_timeout_ms")]
    pub stop_timeout_ms: u64,
    pub role: Option<Role>,
    /// When this process ends and is not restarted, stop everything and exit with its exit
    /// code (robot-sim: a collision or the end of a timed run ends the whole run).
    #[serde(default)]
    pub stop_all_on_exit: bool,
    /// Real-time settings the process applies at start: `{ cpus = [1], fifo_priority = 40,
    /// mlockall = true, wake_latency_us = 0, mode = "required" | "best-effort" }` (see
    /// [`runtime::realtime`]).
    pub realtime: Option<runtime::realtime::Settings>,
    /// The devices the process opens, for the systemd unit's `DeviceAllow=` (every other device
    /// is closed to it): a node (`/dev/cpu_dma_latency`) or a kernel driver class
    /// (`char-ttyACM`, as in `/proc/devices`), which still matches after a replug gives the
    /// device another minor number. The supervisor itself does not restrict devices.
    #[serde(default)]
    pub devices: Vec<String>,
}

mod defaults {
    pub fn backoff_ms() -> u64 {
        100
    }
    pub fn backoff_max_ms() -> u64 {
        5000
    }
    pub fn start_timeout_ms() -> u64 {
        10_000
    }
    pub fn stop_timeout_ms() -> u64 {
        2000
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
pub enum RawReady {
    Keyword(String),
    Path { path: String },
}

impl Default for RawReady {
    fn default() -> Self {
        RawReady::Keyword("heartbeat".into())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Always,
    #[default]
    OnFailure,
    Never,
}

impl RestartPolicy {
    pub fn name(self) -> &'static str {
        match self {
            Self::Always => "always",
            Self::OnFailure => "on-failure",
            Self::Never => "never",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestartLimit {
    pub count: u32,
    pub window_s: u64,
}

impl Default for RestartLimit {
    fn default() -> Self {
        RestartLimit {
            count: 5,
            window_s: 60,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    /// Owns the motors: stopped first, so the base is brought to a stop before anything else.
    Base,
    /// The simulator: stopped last.
    Sim,
}

/// When a started process counts as ready (its dependents may start).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ready {
    /// Its first heartbeat on `health`, matched by process name and pid (a wrapper script
    /// must `exec` the binary, so that the heartbeat's pid is the child's).
    Heartbeat,
    /// At once (fixtures and tools without heartbeats).
    Started,
    /// When the path exists (robot-sim's device links); placeholders expanded.
    Path(PathBuf),
}

/// One validated process entry. Placeholders are expanded; `binary` is not resolved yet.
#[derive(Debug, Clone)]
pub struct Process {
    pub name: String,
    pub binary: String,
    pub args: Vec<String>,
    pub env: BTreeMap<String, String>,
    pub after: Vec<String>,
    pub ready: Ready,
    pub restart: RestartPolicy,
    pub backoff: Duration,
    pub backoff_max: Duration,
    pub restart_limit: RestartLimit,
    pub heartbeat_deadline: Option<Duration>,
    pub start_timeout: Option<Duration>,
    pub stop_timeout: Duration,
    pub role: Option<Role>,
    pub stop_all_on_exit: bool,
    /// Empty when the entry has no `realtime` table.
    pub realtime: runtime::realtime::Settings,
    /// `DeviceAllow=` of its systemd unit (see [`RawProcess::devices`]).
    pub devices: Vec<String>,
}

/// A validated manifest, processes in start order (dependencies first).
#[derive(Debug, Clone)]
pub struct Manifest {
    pub path: PathBuf,
    pub dir: PathBuf,
    pub bin_dir: Option<PathBuf>,
    pub install_dir: PathBuf,
    pub install_config_dir: PathBuf,
    pub namespace: String,
    pub processes: Vec<Process>,
}

/// The values of the placeholders in `args`, `env`, `binary` and `ready.path`.
#[derive(Debug, Clone)]
pub struct Placeholders {
    pub namespace: String,
    pub run_dir: PathBuf,
    pub manifest_dir: PathBuf,
}

/// Replaces `{namespace}`, `{run_dir}` and `{manifest_dir}`; `{{` and `}}` are literal braces.
pub fn expand(s: &str, p: &Placeholders) -> Result<String, String> {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find(['{', '}']) {
        out.push_str(&rest[..i]);
        let tail = &rest[i..];
        if let Some(t) = tail.strip_prefix("{{") {
            out.push('{');
            rest = t;
        } else if let Some(t) = tail.strip_prefix("}}") {
            out.push('}');
            rest = t;
        } else if tail.starts_with('}') {
            return Err(format!("unmatched '}}' in {s:?}"));
        } else {
            let end = tail
                .find('}')
                .ok_or_else(|| format!("unclosed '{{' in {s:?}"))?;
            let key = &tail[1..end];
            match key {
                "namespace" => out.push_str(&p.namespace),
                "run_dir" => out.push_str(&p.run_dir.to_string_lossy()),
                "manifest_dir" => out.push_str(&p.manifest_dir.to_string_lossy()),
                _ => {
                    return Err(format!(
                        "unknown placeholder {{{key}}} in {s:?} (known: {{namespace}}, {{run_dir}}, {{manifest_dir}})"
                    ));
                }
            }
            rest = &tail[end + 1..];
        }
    }
    out.push_str(rest);
    Ok(out)
}

fn valid_name(name: &str) -> Result<(), &'static str> {
    if name.is_empty() {
        return Err("empty name");
    }
    if name.len() >= ipc_types::MAX_NAME {
        return Err("name longer than 31 characters (it must fit a heartbeat)");
    }
    if !name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err("name may contain only letters, digits, '-' and '_'");
    }
    Ok(())
}

impl Manifest {
    /// Reads, parses and validates `path` with the placeholder values of `p` (its
    /// `manifest_dir` is replaced by the manifest's folder).
    pub fn load(
        path: &Path,
        namespace: Option<&str>,
        run_dir: &Path,
    ) -> Result<Manifest, ManifestError> {
        let text = std::fs::read_to_string(path).map_err(|e| ManifestError {
            path: path.to_owned(),
            entry: None,
            reason: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, path, namespace, run_dir)
    }

    pub fn parse(
        text: &str,
        path: &Path,
        namespace: Option<&str>,
        run_dir: &Path,
    ) -> Result<Manifest, ManifestError> {
        let raw: RawManifest = toml::from_str(text).map_err(|e| ManifestError {
            path: path.to_owned(),
            entry: None,
            reason: e.to_string().trim_end().replace('\n', " "),
        })?;
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_owned());
        raw.validate(path, &dir, namespace, run_dir, None)
    }

    /// Loads `path` as installed on the robot: `{manifest_dir}` is `install_config_dir`, where
    /// the install script puts the configs, and `{run_dir}` is `run_dir`.
    pub fn load_installed(path: &Path, run_dir: &Path) -> Result<Manifest, ManifestError> {
        let err = |reason: String| ManifestError {
            path: path.to_owned(),
            entry: None,
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read: {e}")))?;
        let raw: RawManifest =
            toml::from_str(&text).map_err(|e| err(e.to_string().trim_end().replace('\n', " ")))?;
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_owned());
        let config_dir = raw
            .install_config_dir
            .clone()
            .unwrap_or_else(|| PathBuf::from(DEFAULT_INSTALL_CONFIG_DIR));
        raw.validate(path, &dir, None, run_dir, Some(&config_dir))
    }

    /// The path of a process's binary: absolute as given, else in `bin_dir` (relative to the
    /// manifest), else in `exe_dir` (the supervisor's folder). Errors when it is not there.
    pub fn resolve_binary(&self, p: &Process, exe_dir: &Path) -> Result<PathBuf, ManifestError> {
        let given = Path::new(&p.binary);
        let path = if given.is_absolute() {
            given.to_owned()
        } else if let Some(b) = &self.bin_dir {
            self.dir.join(b).join(given)
        } else {
            exe_dir.join(given)
        };
        if path.is_file() {
            Ok(path)
        } else {
            Err(self.error(
                Some(&p.name),
                format!(
                    "binary {} not found (build it first, or set bin_dir)",
                    path.display()
                ),
            ))
        }
    }

    pub fn error(&self, entry: Option<&str>, reason: String) -> ManifestError {
        ManifestError {
            path: self.path.clone(),
            entry: entry.map(str::to_owned),
            reason,
        }
    }

    pub fn get(&self, name: &str) -> Option<&Process> {
        self.processes.iter().find(|p| p.name == name)
    }

    /// Indices of the processes in stop order: `role = "base"` first, then the others in
    /// reverse start order, `role = "sim"` last.
    pub fn stop_order(&self) -> Vec<usize> {
        let rank = |p: &Process| match p.role {
            Some(Role::Base) => 0,
            None => 1,
            Some(Role::Sim) => 2,
        };
        let mut order: Vec<usize> = (0..self.processes.len()).rev().collect();
        // A stable sort keeps the reverse start order within a rank.
        order.sort_by_key(|&i| rank(&self.processes[i]));
        order
    }
}

impl RawManifest {
    pub fn validate(
        self,
        path: &Path,
        dir: &Path,
        namespace: Option<&str>,
        run_dir: &Path,
        placeholder_dir: Option<&Path>,
    ) -> Result<Manifest, ManifestError> {
        let err = |entry: Option<&str>, reason: String| ManifestError {
            path: path.to_owned(),
            entry: entry.map(str::to_owned),
            reason,
        };
        let namespace = namespace
            .map(str::to_owned)
            .or(self.namespace.clone())
            .unwrap_or_else(|| runtime::Namespace::DEFAULT.to_owned());
        runtime::Namespace::new(&namespace).map_err(|e| err(None, e.to_string()))?;
        if self.processes.is_empty() {
            return Err(err(None, "no [[process]] entries".into()));
        }
        if self.processes.len() > ipc_types::MAX_PROCESSES {
            return Err(err(
                None,
                format!(
                    "{} processes; at most {} can be supervised",
                    self.processes.len(),
                    ipc_types::MAX_PROCESSES
                ),
            ));
        }
        let ph = Placeholders {
            namespace: namespace.clone(),
            run_dir: run_dir.to_owned(),
            manifest_dir: placeholder_dir.unwrap_or(dir).to_owned(),
        };
        let mut processes = Vec::with_capacity(self.processes.len());
        for (i, raw) in self.processes.into_iter().enumerate() {
            let name = raw.name.clone();
            let e = |reason: String| err(Some(&name), reason);
            valid_name(&name)
                .map_err(|r| err(Some(&format!("#{} {name}", i + 1)), r.to_owned()))?;
            if processes.iter().any(|p: &Process| p.name == name) {
                return Err(e("duplicate process name".into()));
            }
            let x = |s: &str, what: &str| expand(s, &ph).map_err(|r| e(format!("{what}: {r}")));
            let binary = x(raw.binary.as_deref().unwrap_or(&name), "binary")?;
            if binary.is_empty() {
                return Err(e("empty binary".into()));
            }
            let args = raw
                .args
                .iter()
                .map(|a| x(a, "args"))
                .collect::<Result<Vec<_>, _>>()?;
            let mut env = BTreeMap::new();
            for (k, v) in &raw.env {
                if k.is_empty() || k.contains('=') || k.contains('\0') {
                    return Err(e(format!("invalid environment variable name {k:?}")));
                }
                if runtime::realtime::ENV_VARS.contains(&k.as_str()) {
                    return Err(e(format!(
                        "env {k} is set from the realtime table: use realtime = {{ ... }}"
                    )));
                }
                env.insert(k.clone(), x(v, "env")?);
            }
            let ready = match &raw.ready {
                RawReady::Keyword(k) if k == "heartbeat" => Ready::Heartbeat,
                RawReady::Keyword(k) if k == "started" => Ready::Started,
                RawReady::Keyword(k) => {
                    return Err(e(format!(
                        "unknown ready condition {k:?} (expected \"heartbeat\", \"started\" or {{ path = \"...\" }})"
                    )));
                }
                RawReady::Path { path } => Ready::Path(PathBuf::from(x(path, "ready.path")?)),
            };
            if raw.backoff_ms == 0 || raw.backoff_max_ms < raw.backoff_ms {
                return Err(e(format!(
                    "backoff_ms must be positive and at most backoff_max_ms ({} > {})",
                    raw.backoff_ms, raw.backoff_max_ms
                )));
            }
            if raw.restart_limit.count == 0 || raw.restart_limit.window_s == 0 {
                return Err(e("restart_limit count and window_s must be positive".into()));
            }
            if raw.stop_timeout_ms == 0 {
                return Err(e("stop_timeout_ms must be positive".into()));
            }
            let realtime = raw.realtime.clone().unwrap_or_default();
            if raw.realtime.is_some() {
                realtime
                    .validate()
                    .map_err(|r| e(format!("realtime: {r}")))?;
            }
            if let Some(d) = raw.devices.iter().find(|d| {
                !(d.starts_with("/dev/") || d.starts_with("char-") || d.starts_with("block-"))
                    || d.contains(char::is_whitespace)
            }) {
                return Err(e(format!(
                    "devices: `{d}` is neither a /dev/ node nor a char-CLASS or block-CLASS"
                )));
            }
            let ms = Duration::from_millis;
            let nonzero = |v: u64| (v > 0).then(|| ms(v));
            processes.push(Process {
                name: name.clone(),
                binary,
                args,
                env,
                after: raw.after.clone(),
                ready,
                restart: raw.restart,
                backoff: ms(raw.backoff_ms),
                backoff_max: ms(raw.backoff_max_ms),
                restart_limit: raw.restart_limit,
                heartbeat_deadline: nonzero(raw.heartbeat_deadline_ms),
                start_timeout: nonzero(raw.start_timeout_ms),
                stop_timeout: ms(raw.stop_timeout_ms),
                role: raw.role,
                stop_all_on_exit: raw.stop_all_on_exit,
                realtime,
                devices: raw.devices.clone(),
            });
        }
        for p in &processes {
            for d in &p.after {
                if d == &p.name {
                    return Err(err(Some(&p.name), "depends on itself".into()));
                }
                if !processes.iter().any(|q| &q.name == d) {
                    return Err(err(
                        Some(&p.name),
                        format!("unknown dependency {d:?} in after"),
                    ));
                }
            }
        }
        let processes = start_order(processes).map_err(|cycle| {
            err(
                Some(&cycle[0]),
                format!("dependency cycle: {}", cycle.join(" -> ")),
            )
        })?;
        Ok(Manifest {
            path: path.to_owned(),
            dir: dir.to_owned(),
            bin_dir: self.bin_dir,
            install_dir: self
                .install_dir
                .unwrap_or_else(|| PathBuf::from(DEFAULT_INSTALL_DIR)),
            install_config_dir: self
                .install_config_dir
                .unwrap_or_else(|| PathBuf::from(DEFAULT_INSTALL_CONFIG_DIR)),
            namespace,
            processes,
        })
    }
}

/// Sorts dependencies first, keeping the manifest order among independent processes (Kahn's
/// algorithm, always taking the first ready entry). On a cycle, returns one cycle's names.
fn start_order(mut pending: Vec<Process>) -> Result<Vec<Process>, Vec<String>> {
    let mut ordered: Vec<Process> = Vec::with_capacity(pending.len());
    while !pending.is_empty() {
        let next = pending
            .iter()
            .position(|p| p.after.iter().all(|d| ordered.iter().any(|o| &o.name == d)));
        match next {
            Some(i) => ordered.push(pending.remove(i)),
            None => return Err(find_cycle(&pending)),
        }
    }
    Ok(ordered)
}

/// Every pending process has a pending dependency, so walking dependencies must revisit one.
fn find_cycle(pending: &[Process]) -> Vec<String> {
    let mut path: Vec<&str> = vec![&pending[0].name];
    loop {
        let last = path[path.len() - 1];
        let Some(p) = pending.iter().find(|p| p.name == last) else {
            return path.iter().map(|s| s.to_string()).collect();
        };
        let Some(dep) = p
            .after
            .iter()
            .find(|d| pending.iter().any(|q| &q.name == *d))
        else {
            return path.iter().map(|s| s.to_string()).collect();
        };
        if let Some(start) = path.iter().position(|n| n == dep) {
            let mut cycle: Vec<String> = path[start..].iter().map(|s| s.to_string()).collect();
            cycle.push(dep.clone());
            return cycle;
        }
        path.push(dep);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn parse(text: &str) -> Result<Manifest, String> {
        Manifest::parse(
            text,
            Path::new("/m/test.toml"),
            Some("ns1"),
            Path::new("/run/x"),
        )
        .map_err(|e| e.to_string())
    }

    #[test]
    fn placeholders() {
        let p = Placeholders {
            namespace: "ns".into(),
            run_dir: "/r".into(),
            manifest_dir: "/m".into(),
        };
        assert_eq!(expand("{run_dir}/lidar", &p).unwrap(), "/r/lidar");
        assert_eq!(
            expand("--config={manifest_dir}/c-{namespace}.toml", &p).unwrap(),
            "--config=/m/c-ns.toml"
        );
        assert_eq!(expand("{{literal}}", &p).unwrap(), "{literal}");
        assert!(
            expand("{nope}", &p)
                .unwrap_err()
                .contains("unknown placeholder {nope}")
        );
        assert!(expand("{run_dir", &p).unwrap_err().contains("unclosed"));
        assert!(expand("a}b", &p).unwrap_err().contains("unmatched"));
    }

    #[test]
    fn start_and_stop_order() {
        let m = parse(
            r#"
            [[process]]
            name = "nav"
            after = ["corr", "base"]
            [[process]]
            name = "sim"
            role = "sim"
            ready = { path = "{run_dir}/base" }
            [[process]]
            name = "corr"
            after = ["lidar"]
            [[process]]
            name = "lidar"
            after = ["sim"]
            args = ["--port", "{run_dir}/lidar", "--namespace", "{namespace}"]
            [[process]]
            name = "base"
            role = "base"
            after = ["sim"]
            "#,
        )
        .unwrap();
        let names: Vec<_> = m.processes.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["sim", "lidar", "corr", "base", "nav"]);
        let stop: Vec<_> = m
            .stop_order()
            .into_iter()
            .map(|i| m.processes[i].name.as_str())
            .collect();
        assert_eq!(stop, ["base", "nav", "corr", "lidar", "sim"]);
        let lidar = m.get("lidar").unwrap();
        assert_eq!(lidar.args, ["--port", "/run/x/lidar", "--namespace", "ns1"]);
        assert_eq!(
            m.get("sim").unwrap().ready,
            Ready::Path("/run/x/base".into())
        );
        assert_eq!(m.get("nav").unwrap().restart, RestartPolicy::OnFailure);
    }

    #[test]
    fn realtime_table() {
        let m = parse(
            "[[process]]\nname = \"a\"\nrealtime = { cpus = [1], fifo_priority = 40, mlockall = true }\n\
             [[process]]\nname = \"b\"\nrealtime = { fifo_priority = 10, wake_latency_us = 0, mode = \"best-effort\" }\n\
             [[process]]\nname = \"c\"\n",
        )
        .unwrap();
        let a = &m.get("a").unwrap().realtime;
        assert_eq!(a.cpus, [1]);
        assert_eq!(a.fifo_priority, Some(40));
        assert!(a.mlockall);
        assert_eq!(a.mode, runtime::realtime::Mode::Required);
        let b = &m.get("b").unwrap().realtime;
        assert_eq!(b.mode, runtime::realtime::Mode::BestEffort);
        assert!(!b.mlockall && b.cpus.is_empty());
        assert_eq!(b.wake_latency_us, Some(0));
        assert_eq!(a.wake_latency_us, None);
        assert!(m.get("c").unwrap().realtime.is_empty());
    }

    #[test]
    fn errors_name_file_entry_and_reason() {
        let cases = [
            (
                "[[process]]\nname = \"a\"\nbogus = 1\n",
                "unknown field `bogus`",
            ),
            (
                "[[process]]\nname = \"a\"\n[[process]]\nname = \"a\"\n",
                "process \"a\": duplicate",
            ),
            (
                "[[process]]\nname = \"a\"\nafter = [\"b\"]\n",
                "process \"a\": unknown dependency \"b\"",
            ),
            (
                "[[process]]\nname = \"a\"\nafter = [\"b\"]\n[[process]]\nname = \"b\"\nafter = [\"a\"]\n",
                "dependency cycle: a -> b -> a",
            ),
            (
                "[[process]]\nname = \"a\"\nargs = [\"{oops}\"]\n",
                "process \"a\": args: unknown placeholder {oops}",
            ),
            (
                "[[process]]\nname = \"a\"\nready = \"soon\"\n",
                "unknown ready condition",
            ),
            (
                "[[process]]\nname = \"a\"\nrestart = \"sometimes\"\n",
                "unknown variant `sometimes`",
            ),
            (
                "[[process]]\nname = \"a\"\nafter = [\"a\"]\n",
                "depends on itself",
            ),
            ("[[process]]\nname = \"a b\"\n", "only letters"),
            (
                "[[process]]\nname = \"a\"\ndevices = [\"ttyACM0\"]\n",
                "process \"a\": devices: `ttyACM0` is neither a /dev/ node nor a char-CLASS",
            ),
            (
                "[[process]]\nname = \"a\"\nrealtime = { fifo_priority = 100 }\n",
                "process \"a\": realtime: fifo_priority 100 out of range 1..99",
            ),
            (
                "[[process]]\nname = \"a\"\nrealtime = { cpus = [1, 1] }\n",
                "realtime: CPU 1 listed twice",
            ),
            (
                "[[process]]\nname = \"a\"\nrealtime = { cpus = [4096] }\n",
                "realtime: CPU index 4096 out of range",
            ),
            (
                "[[process]]\nname = \"a\"\nrealtime = { mode = \"best-effort\" }\n",
                "realtime: sets nothing",
            ),
            (
                "[[process]]\nname = \"a\"\nrealtime = { fifo = 40 }\n",
                "unknown field `fifo`",
            ),
            (
                "[[process]]\nname = \"a\"\nrealtime = { mlockall = true, mode = \"soft\" }\n",
                "unknown variant `soft`",
            ),
            (
                "[[process]]\nname = \"a\"\nenv = { ROBOT_RT_FIFO = \"40\" }\n",
                "env ROBOT_RT_FIFO is set from the realtime table",
            ),
            ("", "no [[process]] entries"),
        ];
        for (text, want) in cases {
            let e = parse(text).unwrap_err();
            assert!(e.starts_with("/m/test.toml: "), "{e}");
            assert!(e.contains(want), "{e:?} should contain {want:?}");
        }
        let m = parse("[[process]]\nname = \"a\"\nbinary = \"nope-not-here\"\n").unwrap();
        let e = m
            .resolve_binary(&m.processes[0], Path::new("/bin"))
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("process \"a\": binary /bin/nope-not-here not found"),
            "{e}"
        );
    }
}
