//! The deploy files: `deploy/sim.toml` and `deploy/robot.toml` are valid manifests whose
//! configs exist, the committed units in `deploy/systemd/` are exactly what the generator
//! writes now, `systemd-analyze verify` accepts them without a single warning, and
//! `systemd-analyze security` rates every unit's exposure at most 4.0.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::Command;
use supervisor::manifest::{Manifest, Role};

fn deploy() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy")
}

fn generate(out: &Path, install_dir: Option<&Path>) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_supervisor"));
    cmd.arg("systemd")
        .arg("--manifest")
        .arg(deploy().join("robot.toml"))
        .arg("--out")
        .arg(out);
    if let Some(d) = install_dir {
        cmd.arg("--install-dir").arg(d);
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn files(dir: &Path) -> Vec<(String, String)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read_to_string(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn manifests_are_valid_and_their_configs_exist() {
    let run = Path::new("/tmp/run");
    let sim = Manifest::load(&deploy().join("sim.toml"), Some("t"), run).unwrap();
    let names: Vec<_> = sim.processes.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "robot-sim",
            "camera-capture",
            "door-vision",
            "lidar-stream",
            "motor-command",
            "scan-correction",
            "door-relocation",
            "navigator"
        ]
    );
    assert_eq!(sim.get("robot-sim").unwrap().role, Some(Role::Sim));
    assert_eq!(sim.get("motor-command").unwrap().role, Some(Role::Base));
    assert!(
        sim.get("lidar-stream")
            .unwrap()
            .args
            .contains(&"/tmp/run/lidar".to_owned())
    );
    let stop: Vec<_> = sim
        .stop_order()
        .into_iter()
        .map(|i| sim.processes[i].name.as_str())
        .collect();
    assert_eq!(stop[0], "motor-command");
    assert_eq!(stop[stop.len() - 1], "robot-sim");
    let robot = Manifest::load(&deploy().join("robot.toml"), None, run).unwrap();
    for m in [&sim, &robot] {
        for p in &m.processes {
            for pair in p.args.windows(2) {
                if pair[0] == "--config" || pair[0] == "--world" {
                    assert!(
                        Path::new(&pair[1]).is_file(),
                        "{}: {} {} missing",
                        p.name,
                        pair[0],
                        pair[1]
                    );
                }
            }
        }
    }
    // The simulated loop runs with the robot's real-time settings, best-effort (sim.toml says
    // why); nothing else in either manifest has any.
    for p in &sim.processes {
        let mut expected = robot
            .get(&p.name)
            .map(|r| r.realtime.clone())
            .unwrap_or_default();
        if !expected.is_empty() {
            expected.mode = runtime::realtime::Mode::BestEffort;
        }
        assert_eq!(p.realtime, expected, "{}: sim.toml vs robot.toml", p.name);
    }
    // robot.toml and sim.toml differ only where a device is concerned: the value of the device
    // argument (--port, --source), the device access of the units, robot-sim as a dependency,
    // and real time (best-effort on the simulator, checked above).
    // (in one namespace: a namespace is where a pipeline runs, not what it is)
    let sim_in_robot_ns =
        Manifest::load(&deploy().join("sim.toml"), Some(&robot.namespace), run).unwrap();
    for p in &robot.processes {
        let q = sim_in_robot_ns
            .get(&p.name)
            .unwrap_or_else(|| panic!("{} is not in sim.toml", p.name));
        let device_free = |args: &[String]| -> Vec<String> {
            let mut out = args.to_vec();
            for i in 1..out.len() {
                if out[i - 1] == "--port" || out[i - 1] == "--source" {
                    out[i] = "DEVICE".into();
                }
            }
            out
        };
        assert_eq!(
            device_free(&p.args),
            device_free(&q.args),
            "{}: args",
            p.name
        );
        let sim_after: Vec<&String> = q.after.iter().filter(|d| *d != "robot-sim").collect();
        assert_eq!(
            p.after.iter().collect::<Vec<_>>(),
            sim_after,
            "{}: after",
            p.name
        );
        assert_eq!(
            (
                p.restart,
                p.heartbeat_deadline,
                p.role,
                p.binary.as_str(),
                &p.env,
                &p.ready
            ),
            (
                q.restart,
                q.heartbeat_deadline,
                q.role,
                q.binary.as_str(),
                &q.env,
                &q.ready
            ),
            "{}",
            p.name
        );
        assert_eq!(
            (
                p.backoff,
                p.backoff_max,
                p.restart_limit,
                p.start_timeout,
                p.stop_timeout
            ),
            (
                q.backoff,
                q.backoff_max,
                q.restart_limit,
                q.start_timeout,
                q.stop_timeout
            ),
            "{}",
            p.name
        );
        assert_eq!(p.stop_all_on_exit, q.stop_all_on_exit, "{}", p.name);
        assert!(
            q.devices.is_empty(),
            "{}: sim.toml restricts no device",
            p.name
        );
    }
    // and sim.toml has nothing else but the simulator
    for q in &sim.processes {
        assert!(
            q.name == "robot-sim" || robot.get(&q.name).is_some(),
            "{} is in sim.toml only",
            q.name
        );
    }
    // The robot's devices are the stable names the udev rules give them: the serial ones by USB
    // id, the frame grabber as the capture node of a V4L2 device.
    let rules = std::fs::read_to_string(deploy().join("udev/61-robot-devices.rules")).unwrap();
    for (process, flag, device, subsystem, selects) in [
        (
            "lidar-stream",
            "--port",
            "/dev/robot/lidar",
            "tty",
            "ATTRS{idVendor}==\"15d1\", ATTRS{idProduct}==\"0000\"",
        ),
        (
            "motor-command",
            "--port",
            "/dev/robot/base",
            "tty",
            "ATTRS{idVendor}==\"0403\", ATTRS{idProduct}==\"6001\"",
        ),
        (
            "camera-capture",
            "--source",
            "v4l2:/dev/robot/camera",
            "video4linux",
            "ATTR{index}==\"0\", ENV{ID_V4L_CAPABILITIES}==\"*:capture:*\"",
        ),
    ] {
        let args = &robot.get(process).unwrap().args;
        let value = args.windows(2).find(|w| w[0] == flag).map(|w| &w[1]);
        assert_eq!(value.map(String::as_str), Some(device), "{process}");
        let link = device
            .trim_start_matches("v4l2:")
            .trim_start_matches("/dev/");
        let rule = rules
            .lines()
            .find(|l| !l.starts_with('#') && l.contains(&format!("SYMLINK+=\"{link}\"")))
            .unwrap_or_else(|| panic!("no udev rule names /dev/{link}"));
        assert!(rule.contains(selects), "{rule}");
        assert!(
            rule.contains(&format!("SUBSYSTEM==\"{subsystem}\""))
                && rule.contains("GROUP=\"robot\""),
            "{rule}"
        );
    }
}

#[test]
fn committed_units_are_what_the_generator_writes() {
    let tmp = tempfile::tempdir().unwrap();
    generate(tmp.path(), None);
    let committed = deploy().join("systemd");
    assert_eq!(
        files(&committed),
        files(tmp.path()),
        "deploy/systemd is stale: run `supervisor systemd --manifest deploy/robot.toml --out deploy/systemd`"
    );
    for (name, text) in files(tmp.path()) {
        let directives: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
        for forbidden in ["PrivateTmp", "DynamicUser", "RemoveIPC=yes"] {
            assert!(
                !directives.iter().any(|l| l.starts_with(forbidden)),
                "{name}: {forbidden}"
            );
        }
        if name.ends_with(".service") {
            for required in [
                "Type=notify",
                "PartOf=robot.target",
                "User=robot",
                "SupplementaryGroups=dialout",
                "LimitMEMLOCK=infinity",
                "Environment=ROBOT_NAMESPACE=robot",
                "Environment=ROBOT_STATE_DIR=/run/robot/state",
                "RuntimeDirectory=robot",
                "RuntimeDirectoryPreserve=yes",
                "Restart=always",
                "RestartPreventExitStatus=2",
                "RestartSec=100ms",
                "StartLimitIntervalSec=60",
                "StartLimitBurst=5",
                "WantedBy=robot.target",
            ] {
                assert!(directives.contains(&required), "{name} lacks {required}");
            }
            // motor-command's hang must be found well before the base's own 2 s watchdog.
            let watchdog = if name == "motor-command.service" {
                "WatchdogSec=300ms"
            } else {
                "WatchdogSec=2000ms"
            };
            assert!(directives.contains(&watchdog), "{name} lacks {watchdog}");
            let exec = directives
                .iter()
                .find(|l| l.starts_with("ExecStart=/usr/local/bin/"))
                .unwrap();
            assert!(exec.contains(&name.replace(".service", "")), "{exec}");
            // The control loop runs real-time (deploy/robot.toml): the process applies the
            // settings from its environment, the unit permits them.
            let realtime = [
                "lidar-stream.service",
                "scan-correction.service",
                "navigator.service",
                "motor-command.service",
            ]
            .contains(&name.as_str());
            for required in [
                "Environment=ROBOT_RT_CPUS=1",
                "Environment=ROBOT_RT_MLOCKALL=1",
                "Environment=ROBOT_RT_MODE=required",
            ] {
                assert_eq!(
                    directives.contains(&required),
                    realtime,
                    "{name}: {required}"
                );
            }
            let fifo = directives
                .iter()
                .find(|l| l.starts_with("Environment=ROBOT_RT_FIFO="));
            let limit = directives.iter().find(|l| l.starts_with("LimitRTPRIO="));
            assert_eq!(fifo.is_some(), realtime, "{name}");
            assert_eq!(
                fifo.map(|l| l.trim_start_matches("Environment=ROBOT_RT_FIFO=")),
                limit.map(|l| l.trim_start_matches("LimitRTPRIO=")),
                "{name}: LimitRTPRIO= must permit the priority"
            );
            for forbidden in [
                "CPUAffinity=",
                "CPUSchedulingPolicy=",
                "CPUSchedulingPriority=",
            ] {
                assert!(
                    !directives.iter().any(|l| l.starts_with(forbidden)),
                    "{name}: {forbidden}: the process applies its settings, one mechanism"
                );
            }
        }
    }
}

/// Whether `systemd-analyze` can check the units here; CI must, so there its absence fails.
fn have_systemd_analyze() -> bool {
    if Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_ok()
    {
        return true;
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "systemd-analyze is not installed, and CI must verify the units"
    );
    eprintln!("SKIPPED: systemd-analyze is not installed");
    false
}

/// The sandbox of every committed unit, as `systemd-analyze security` rates it (0 is the best,
/// 10 the worst): at most 4.0.
#[test]
fn every_unit_is_exposed_at_most_4() {
    if !have_systemd_analyze() {
        return;
    }
    for (name, _) in files(&deploy().join("systemd")) {
        if !name.ends_with(".service") {
            continue;
        }
        let o = Command::new("systemd-analyze")
            .args(["security", "--offline=true", "--no-pager"])
            .arg(deploy().join("systemd").join(&name))
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        let level: f64 = out
            .lines()
            .find_map(|l| {
                l.split_once("Overall exposure level for ")?
                    .1
                    .split_once(": ")
            })
            .and_then(|(_, rest)| rest.split_whitespace().next()?.parse().ok())
            .unwrap_or_else(|| panic!("{name}: no exposure level in\n{out}"));
        eprintln!("{name}: exposure {level}");
        assert!(level <= 4.0, "{name}: exposure {level} > 4.0\n{out}");
    }
}

/// Runs `systemd-analyze verify` on units pointing at existing executables (stand-ins copied
/// into a temp dir, as the real binaries are not installed here); any output is a failure.
#[test]
fn units_pass_systemd_analyze_verify() {
    if !have_systemd_analyze() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let bin = tmp.path().join("bin");
    let units = tmp.path().join("units");
    std::fs::create_dir_all(&bin).unwrap();
    let robot =
        Manifest::load(&deploy().join("robot.toml"), None, Path::new("/run/robot")).unwrap();
    for p in &robot.processes {
        std::fs::copy("/bin/true", bin.join(&p.binary)).unwrap();
    }
    generate(&units, Some(&bin));
    let mut cmd = Command::new("systemd-analyze");
    cmd.arg("verify");
    for (name, _) in files(&units) {
        cmd.arg(units.join(name));
    }
    let o = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && stderr.trim().is_empty() && stdout.trim().is_empty(),
        "systemd-analyze verify:\n{stdout}{stderr}"
    );
}
