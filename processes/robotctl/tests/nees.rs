//! Consistency of the door EKF in the closed loop on paper-room (DESIGN.md section 5: "average
//! NEES inside the chi-square bounds over a Monte-Carlo run"), against the simulator's own error
//! model (systematic UMBmark `Ed`/`Eb` drawn per run, wheel slip), not the filter's.
//!
//! The statistic is the standard one (Bar-Shalom, Li, Kirubarajan, section 5.4.2): at each time
//! step `k` the NEES is averaged over the `N` runs, `eps_k = (1/N) sum_i nees_i(k)`, so
//! `N * eps_k ~ chi2(3 N)` for a consistent filter; the `eps_k` are then averaged over time.
//! Runs end when the robot reaches its goal, so the average is taken over the common horizon,
//! the steps every run has (about 40 s of 10 Hz steps on paper-room): every `eps_k` is then
//! an average over the same `N` runs and the bound is `nees_bounds(3, N, P95)`, the 95 % band
//! of `chi2(3 N) / N` ([2.67, 3.35] for N = 200, [2.19, 3.94] for N = 30). The pooled mean over
//! all steps of all runs, tails included, is printed as well.
//!
//! The 200-run version is `#[ignore]`d (about 1 s per trial in a debug build); run it with
//! `cargo test --release -p robotctl --test nees -- --ignored --nocapture`. Status with the
//! default model (white slip terms plus the two odometry-bias states of
//! `relocation::OdometryBias`): 30 runs 3.40 ([2.19, 3.94]); 200 runs 3.20 ([2.670, 3.349]),
//! 200/200 successes. Before the bias states (white rotation terms matched to one relocation
//! interval) two runs (seeds 132 and 181, with
//! the navigator of the time) turned through about one net turn before the door came within
//! laser range; the systematic wheelbase error left a heading error of 13-18 deg against a
//! believed 5-6 deg (prior NEES 20-36), the gate rejected the true door for up to 17 s, and
//! then accepted a hole the distance filter had cut out of a wall along the wrong predicted
//! door line (NEES in the thousands; ensemble 8.03).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use geometry::chi2::{Confidence, nees_bounds};
use robotctl::experiment::{Robot, TrialConfig, TrialRecord, run_trial};
use std::path::Path;

fn world(name: &str) -> sim::World {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../deploy/worlds")
        .join(name);
    sim::World::load(&p).unwrap()
}

/// The robot of `deploy/config`, as the processes run it.
fn shipped() -> TrialConfig {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/config");
    TrialConfig::new(Robot::load(&dir, None).unwrap())
}

/// Seeds `1..=n` on two threads (odd and even seeds), in seed order.
fn trials(w: &sim::World, n: u64) -> Vec<TrialRecord> {
    trials_with(w, n, &shipped())
}

fn trials_with(w: &sim::World, n: u64, cfg: &TrialConfig) -> Vec<TrialRecord> {
    let run = |parity: u64| {
        (1..=n)
            .filter(|s| s % 2 == parity)
            .map(|seed| run_trial(w, seed, cfg).unwrap())
            .collect::<Vec<_>>()
    };
    let (odd, even) = std::thread::scope(|s| {
        let odd = s.spawn(|| run(1));
        let even = run(0);
        (odd.join().unwrap(), even)
    });
    let mut all: Vec<_> = odd.into_iter().chain(even).collect();
    all.sort_by_key(|r| r.seed);
    all
}

#[derive(Debug)]
struct EnsembleNees {
    runs: usize,
    /// Steps every run has.
    horizon: usize,
    /// Mean over the horizon of the per-step mean over runs: the tested figure.
    mean: f64,
    /// The largest per-step mean over runs within the horizon.
    max_step: f64,
    /// Mean over every step of every run, tails included.
    pooled: f64,
}

fn ensemble_nees(records: &[TrialRecord]) -> EnsembleNees {
    let horizon = records.iter().map(|r| r.nees.len()).min().unwrap_or(0);
    let n = records.len() as f64;
    let per_step: Vec<f64> = (0..horizon)
        .map(|k| records.iter().map(|r| r.nees[k]).sum::<f64>() / n)
        .collect();
    let all: Vec<f64> = records
        .iter()
        .flat_map(|r| r.nees.iter().copied())
        .collect();
    EnsembleNees {
        runs: records.len(),
        horizon,
        mean: per_step.iter().sum::<f64>() / horizon.max(1) as f64,
        max_step: per_step.iter().copied().fold(f64::NAN, f64::max),
        pooled: all.iter().sum::<f64>() / all.len().max(1) as f64,
    }
}

fn check(records: &[TrialRecord]) {
    assert!(records.iter().all(|r| r.nees.iter().all(|e| e.is_finite())));
    let e = ensemble_nees(records);
    let (lo, hi) = nees_bounds(3, e.runs, Confidence::P95);
    println!(
        "{} runs: ensemble NEES {:.3} over {} steps (95% bounds [{lo:.3}, {hi:.3}]), \
         largest step {:.2}, pooled over all steps {:.3}",
        e.runs, e.mean, e.horizon, e.max_step, e.pooled
    );
    assert!(e.horizon >= 300, "runs shorter than 30 s: {e:?}");
    assert!(
        (lo..=hi).contains(&e.mean),
        "time-averaged ensemble NEES {:.3} outside [{lo:.3}, {hi:.3}]: {e:?}",
        e.mean
    );
}

/// 30 runs in the normal suite, with the correspondingly wider bounds.
#[test]
fn door_ekf_is_consistent_on_paper_room_30_runs() {
    check(&trials(&world("paper-room.toml"), 30));
}

/// The figure: 200 runs.
#[test]
#[ignore = "200 closed-loop trials: run in release, see the module doc"]
fn door_ekf_is_consistent_on_paper_room_200_runs() {
    let w = world("paper-room.toml");
    let with = trials(&w, 200);
    let baseline = TrialConfig {
        relocation_enabled: false,
        ..shipped()
    };
    let without = trials_with(&w, 200, &baseline);
    let ok = |r: &[TrialRecord]| r.iter().filter(|t| t.success).count();
    println!(
        "success over 200 seeds: {} with relocation, {} without",
        ok(&with),
        ok(&without)
    );
    assert!(ok(&with) >= 196 && ok(&without) <= 100);
    check(&with);
}

/// Writes every run's NEES series and door estimates as JSON lines to `$NEES_DUMP` (for
/// looking at the outliers); does nothing without it.
#[test]
#[ignore = "diagnostic dump"]
fn dump_nees_series() {
    let Some(path) = std::env::var_os("NEES_DUMP") else {
        return;
    };
    let n = std::env::var("NEES_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let records = trials(&world("paper-room.toml"), n);
    let mut out = String::new();
    for r in &records {
        let line = serde_json::json!({
            "seed": r.seed, "success": r.success, "relocations": r.relocations,
            "nees": r.nees, "estimates": r.estimates, "trajectory": r.trajectory,
        });
        out.push_str(&line.to_string());
        out.push('\n');
    }
    std::fs::write(path, out).unwrap();
    println!("{:?}", ensemble_nees(&records));
}
