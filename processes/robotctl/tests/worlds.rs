//! The benchmark worlds in the test suite: every world file in deploy/worlds parses and has a
//! valid vision start, a short Monte-Carlo run over the whole set (one seed per world) does
//! what each world's mission expects in at least 90% of the trials without a collision, and
//! `robotctl mission-config` gives the supervised pipeline a world's mission keys. The full figure (50 seeds
//! per world, at least 95%) is `robotctl experiment --world deploy/worlds --seeds 50`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use robotctl::experiment::{Robot, TrialConfig, run_trial, summarize, world_files};
use std::path::{Path, PathBuf};

/// The robot of `deploy/config`, as the processes run it.
fn shipped() -> TrialConfig {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/config");
    TrialConfig::new(Robot::load(&dir, None).unwrap())
}

fn worlds_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/worlds")
}

/// The folder expands to every world file, sorted; each parses, its target door is 0.8-1.0 m
/// wide, and a trial starts in it.
#[test]
fn every_world_file_parses_and_starts() {
    let files = world_files(&[worlds_dir()]).unwrap();
    assert!(files.len() >= 20, "{} worlds", files.len());
    let mut sorted = files.clone();
    sorted.sort();
    assert_eq!(files, sorted);
    let mut names = std::collections::HashSet::new();
    for path in &files {
        let w = sim::World::load(path).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            names.insert(w.name().to_owned()),
            "duplicate name {}",
            w.name()
        );
        let width = w.target().width;
        assert!(
            (0.8 - 1e-9..=1.0 + 1e-9).contains(&width),
            "{}: door {width}",
            path.display()
        );
        let text = std::fs::read_to_string(path).unwrap();
        assert!(
            text.lines().next().is_some_and(|l| l.starts_with("# ")),
            "{}: the first line must say what the world tests",
            path.display()
        );
        let cfg = TrialConfig {
            time_limit_s: 1.0,
            ..shipped()
        };
        run_trial(&w, 1, &cfg).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}

/// One seed on every world, the robot as shipped (vision in the loop, the search for a door
/// included): at least 90% success (what each world's mission expects), no collision.
#[test]
fn short_monte_carlo_over_the_benchmark_worlds() {
    let worlds: Vec<_> = world_files(&[worlds_dir()])
        .unwrap()
        .iter()
        .map(|p| sim::World::load(p).unwrap())
        .collect();
    let cfg = shipped();
    // Two threads: the debug build is slow and the machine has two cores.
    let (even, odd): (Vec<_>, Vec<_>) = worlds.iter().enumerate().partition(|(i, _)| i % 2 == 0);
    let run = |set: Vec<(usize, &sim::World)>| {
        let mut records = Vec::new();
        for (_, w) in set {
            for seed in 1..=1 {
                let r = run_trial(w, seed, &cfg).unwrap();
                if !r.success {
                    eprintln!("{} seed {seed}: {} ({})", w.name(), r.final_mode, r.time_s);
                }
                records.push(r);
            }
        }
        records
    };
    let records = std::thread::scope(|s| {
        let a = s.spawn(|| run(even));
        let mut b = run(odd);
        b.extend(a.join().unwrap());
        b
    });
    let sum = summarize(&records);
    assert_eq!(sum.collisions, 0, "{sum:?}");
    assert!(
        10 * sum.success >= 9 * sum.trials,
        "{} of {} trials passed: {sum:?}",
        sum.success,
        sum.trials
    );
}

/// `robotctl mission-config`: the config folder with the world's `[mission.door-relocation]`
/// keys over door-relocation's, every other file as it was.
#[test]
fn mission_config_writes_the_worlds_mission_keys() {
    use robotctl::mission_config::{MissionConfigArgs, run};
    use stages::door_relocation::{ClosedDoor, Config};
    let config_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/config");
    let out = tempfile::tempdir().unwrap();
    run(&MissionConfigArgs {
        world: worlds_dir().join("closed-door-search-0.9.toml"),
        config_dir: config_dir.clone(),
        out: out.path().to_path_buf(),
    })
    .unwrap();
    let read = |dir: &Path, name: &str| std::fs::read_to_string(dir.join(name)).unwrap();
    let cfg: Config = toml::from_str(&read(out.path(), "door-relocation.toml")).unwrap();
    let cfg = cfg.validate().unwrap();
    assert_eq!(cfg.closed_door, ClosedDoor::Search);
    let shipped: Config = toml::from_str(&read(&config_dir, "door-relocation.toml")).unwrap();
    assert_eq!(
        Config {
            closed_door: shipped.closed_door,
            ..cfg
        },
        shipped.validate().unwrap()
    );
    for name in ["navigator.toml", "cameras.toml", "motor-command.toml"] {
        assert_eq!(read(out.path(), name), read(&config_dir, name), "{name}");
    }
}
