//! The paper's experiment in the test suite: the closed loop on simulated time is deterministic
//! per seed, passes the door with relocation, and does clearly worse without it.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use robotctl::experiment::{Robot, TrialConfig, run_trial, summarize};
use std::path::Path;

/// The robot of `deploy/config`, as the processes run it.
fn shipped() -> TrialConfig {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/config");
    TrialConfig::new(Robot::load(&dir, None).unwrap())
}

fn world(name: &str) -> sim::World {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../deploy/worlds")
        .join(name);
    sim::World::load(&p).unwrap()
}

/// Same seed, same trajectory, bit for bit (copper-rs style replay twice).
#[test]
fn same_seed_same_trajectory_bit_for_bit() {
    let w = world("paper-room.toml");
    let cfg = shipped();
    let a = run_trial(&w, 11, &cfg).unwrap();
    let b = run_trial(&w, 11, &cfg).unwrap();
    assert!(!a.trajectory.is_empty());
    assert_eq!(a.trajectory.len(), b.trajectory.len());
    for (p, q) in a.trajectory.iter().zip(&b.trajectory) {
        assert_eq!(p[0].to_bits(), q[0].to_bits());
        assert_eq!(p[1].to_bits(), q[1].to_bits());
    }
    assert_eq!(a.relocations, b.relocations);
    let c = run_trial(&w, 12, &cfg).unwrap();
    assert_ne!(
        a.trajectory, c.trajectory,
        "another seed drives another path"
    );
}

/// 20 seeds on paper-room: relocation passes the door (at least 18), the baseline passes at
/// most half as often, and the relocated door estimate is centimetre-accurate at the door line.
#[test]
fn short_monte_carlo_on_paper_room() {
    let w = world("paper-room.toml");
    let baseline = TrialConfig {
        relocation_enabled: false,
        ..shipped()
    };
    // Both halves in parallel: the debug build is slow and the machine has two cores.
    let (with, without) = std::thread::scope(|s| {
        let with = s.spawn(|| {
            (1..=20)
                .map(|seed| run_trial(&w, seed, &shipped()).unwrap())
                .collect::<Vec<_>>()
        });
        let without: Vec<_> = (1..=20)
            .map(|seed| run_trial(&w, seed, &baseline).unwrap())
            .collect();
        (with.join().unwrap(), without)
    });
    let (a, b) = (summarize(&with), summarize(&without));
    assert!(a.success >= 18, "with relocation: {a:?}");
    assert_eq!(a.collisions, 0, "{a:?}");
    assert!(
        b.success <= 12 && b.success + 6 <= a.success,
        "baseline {b:?} vs {a:?}"
    );
    assert!(a.relocations_per_run >= 5.0 && b.relocations_per_run == 0.0);
    assert!(a.median_door_error_m < 0.05, "{a:?}");
}

/// Vision runs only while door-relocation can use it. A trial that renders and detects every
/// camera frame gives the same record and trajectory, bit for bit, as one that skips the frames
/// taken while the door is tracked: door-relocation ignores those, and each frame's noise has
/// its own place in the run's stream.
#[test]
fn skipping_vision_while_the_door_is_tracked_changes_nothing() {
    let w = world("paper-room.toml");
    let skip = run_trial(&w, 3, &shipped()).unwrap();
    let every = run_trial(
        &w,
        3,
        &TrialConfig {
            every_frame: true,
            ..shipped()
        },
    )
    .unwrap();
    assert!(skip.success && skip.vision_fixes >= 1, "{skip:?}");
    assert!(
        every.vision_frames >= skip.vision_frames + 20,
        "{} frames with every frame, {} skipping",
        every.vision_frames,
        skip.vision_frames
    );
    let record = |r: &robotctl::experiment::TrialRecord| {
        let mut v = serde_json::to_value(r).unwrap();
        v["vision_frames"] = 0.into();
        v
    };
    assert_eq!(record(&skip), record(&every));
    assert_eq!(skip.trajectory, every.trajectory);
}

/// `robotctl experiment --json` writes the same bytes on one thread and on two: every trial
/// is deterministic on its own, and the records keep world and seed order.
#[test]
fn the_experiment_json_does_not_depend_on_the_threads() {
    let dir = tempfile::tempdir().unwrap();
    let deploy = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy");
    let run = |threads: &str| {
        let out = dir.path().join(format!("t{threads}.jsonl"));
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_robotctl"))
            .arg("experiment")
            .arg("--world")
            .arg(deploy.join("worlds/paper-room.toml"))
            .arg("--world")
            .arg(deploy.join("worlds/near-side-door-0.8.toml"))
            .args(["--seeds", "2", "--threads", threads, "--config-dir"])
            .arg(deploy.join("config"))
            .arg("--json")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read(&out).unwrap()
    };
    let (one, two) = (run("1"), run("2"));
    assert_eq!(String::from_utf8_lossy(&one).lines().count(), 4);
    assert!(one == two, "the JSON differs between 1 and 2 threads");
}

/// A config folder without the processes' files is refused, naming the file.
#[test]
fn a_missing_config_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let e = Robot::load(dir.path(), None).unwrap_err().to_string();
    assert!(e.contains("lidar-stream.toml"), "{e}");
}

/// A world's `[mission]` sets door-relocation's keys over the config folder's; an unknown key
/// or a bad value there is refused, named.
#[test]
fn a_world_mission_sets_door_relocation_keys() {
    use robotctl::experiment::{Expect, Mission};
    let base = shipped().robot.relocation;
    let w = world("two-doors-prior-0.9.toml");
    let m = Mission::of(&w).unwrap();
    assert_eq!(m.expect, Expect::Pass);
    let cfg = m.door_relocation(&base).unwrap();
    assert_eq!(cfg.exit.bearing_deg, Some(25.0));
    assert_eq!(cfg.exit.bearing_tolerance_deg, 15.0);
    assert_eq!(cfg.confirm_observations, base.confirm_observations);
    assert_eq!(
        Mission::of(&world("no-open-door.toml")).unwrap().expect,
        Expect::NoOpenDoor
    );
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds/two-doors-prior-0.9.toml"),
    )
    .unwrap();
    for (bad, named) in [
        ("bearing_deg = 25.0", "bearing_degs = 25.0"),
        (
            "bearing_tolerance_deg = 15.0",
            "bearing_tolerance_deg = 500.0",
        ),
    ] {
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, text.replace(bad, named)).unwrap();
        let w = sim::World::load(&path).unwrap();
        let e = Mission::of(&w)
            .and_then(|m| m.door_relocation(&base))
            .unwrap_err()
            .to_string();
        let key = named.split(' ').next().unwrap();
        assert!(e.contains(key), "{e}");
    }
}
