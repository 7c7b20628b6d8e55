//! The paper's experiment in the test suite: the closed loop on simulated time is deterministic
//! per seed, passes the door with relocation, and does clearly worse without it.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use robotctl::experiment::{TrialConfig, run_trial, summarize};
use std::path::Path;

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
    let cfg = TrialConfig::default();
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
        ..TrialConfig::default()
    };
    // Both halves in parallel: the debug build is slow and the machine has two cores.
    let (with, without) = std::thread::scope(|s| {
        let with = s.spawn(|| {
            (1..=20)
                .map(|seed| run_trial(&w, seed, &TrialConfig::default()).unwrap())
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
