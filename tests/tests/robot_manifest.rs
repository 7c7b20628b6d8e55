//! The shipped robot manifest is whole: every process of `deploy/robot.toml`, started by the
//! supervisor with exactly the robot's arguments but for its devices (the laser and the base on
//! robot-sim's pseudo-terminals instead of `/dev/robot/*`, the camera on robot-sim's grabber
//! instead of V4L2, the real-time settings best-effort as in `sim.toml`), comes up: each sends
//! a `running` heartbeat, and none exits. `robot.toml`'s own configs are used, through its
//! `{manifest_dir}`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::Pipeline;
use ipc_types::ProcessState;
use std::time::Duration;

/// What this machine lacks, replaced: (in robot.toml, here).
const DEVICES: [(&str, &str); 3] = [
    ("\"/dev/robot/lidar\"", "\"{run_dir}/lidar\""),
    ("\"/dev/robot/base\"", "\"{run_dir}/base\""),
    ("\"v4l2:/dev/robot/camera\"", "\"sim\""),
];

/// `robot.toml` on the simulator's links, with robot-sim's entry from `sim.toml` before it.
fn robot_on_sim() -> String {
    let deploy = common::deploy_dir();
    let robot = std::fs::read_to_string(deploy.join("robot.toml")).unwrap();
    let sim = std::fs::read_to_string(deploy.join("sim.toml")).unwrap();
    let start = sim.find("[[process]]\nname = \"robot-sim\"").unwrap();
    let len = sim[start + 1..].find("[[process]]").unwrap() + 1;
    let robot_sim = &sim[start..start + len];
    let mut text = robot.clone();
    for (device, here) in DEVICES {
        assert!(text.contains(device), "robot.toml no longer opens {device}");
        text = text.replace(device, here);
    }
    // Real time: as sim.toml has it, since this machine may refuse it (a robot does not).
    let rt = "wake_latency_us = 0 }";
    assert!(text.contains(rt));
    text = text.replace(rt, "wake_latency_us = 0, mode = \"best-effort\" }");
    let first = text.find("[[process]]").unwrap();
    text.insert_str(first, robot_sim);
    text
}

#[test]
fn every_process_of_the_robot_manifest_comes_up() {
    let _serial = common::serial();
    let dir = tempfile::tempdir().unwrap();
    let deploy = common::deploy_dir();
    for folder in ["config", "worlds"] {
        std::os::unix::fs::symlink(deploy.join(folder), dir.path().join(folder)).unwrap();
    }
    let manifest = dir.path().join("robot-on-sim.toml");
    std::fs::write(&manifest, robot_on_sim()).unwrap();

    let robot: toml::Table =
        toml::from_str(&std::fs::read_to_string(deploy.join("robot.toml")).unwrap()).unwrap();
    let names: Vec<String> = robot["process"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(names.len(), 7, "{names:?}");

    let mut p = Pipeline::start_manifest("robot-manifest", &manifest);
    let pids = p.wait_for(
        "a running heartbeat from every process of robot.toml",
        common::WATCHDOG,
        |p| {
            names
                .iter()
                .map(|n| {
                    let (_, beat) = p.last_beat(n)?;
                    (beat.state() == Some(ProcessState::Running)).then_some(beat.pid)
                })
                .collect::<Option<Vec<u32>>>()
        },
    );
    // They stay up: a second of heartbeats later, the same pids.
    p.idle(Duration::from_secs(1));
    for (name, pid) in names.iter().zip(&pids) {
        assert_eq!(p.pid_of(name), Some(*pid), "{name} restarted");
    }
    println!("robot.toml on the simulator's links: {names:?} up, pids {pids:?}");
    p.stop(Duration::from_secs(10));
}
